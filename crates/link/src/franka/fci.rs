//! FCI, the Franka Control Interface, sans I/O: the byte layouts of server
//! protocol version 10 (libfranka 0.15 and later, the FR3), little-endian and
//! packed.
//!
//! TCP (port 1337), every message a header then a payload:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | command, u32 ([`Command`]) |
//! | 4 | 4 | command id, u32, chosen by the client and echoed by the answer |
//! | 8 | 4 | size of the whole message, u32, header included |
//!
//! Payloads: Connect asks with version u16 and the client's UDP port u16 and
//! is answered status u8 and the server's version u16; Move asks with the
//! controller mode u32, the motion generator mode u32 and two deviations
//! (translation, rotation, elbow: 3 f64 each) and is answered status u8
//! ([`MoveStatus`]) once on start and again when the motion ends; StopMove
//! and AutomaticErrorRecovery have no request payload and answer status u8.
//! A server may pad an answer; only its first bytes are read.
//!
//! UDP: the robot sends a [`RobotState`] every millisecond to the client's
//! port; the client answers each one with a [`RobotCommand`] carrying the
//! state's message id, sent back to the port the state came from.

use thiserror::Error;

/// The protocol version this client speaks.
pub const VERSION: u16 = 10;
/// The robot's TCP command port.
pub const COMMAND_PORT: u16 = 1337;
/// Bytes of a message header.
pub const HEADER_LEN: usize = 12;
/// Bytes of a robot state (version 10, f32 fields).
pub const STATE_LEN: usize = 1377;
/// Bytes of a robot command: id, the motion generator command (q_c, dq_c,
/// O_T_EE_c, O_dP_EE_c, elbow_c as f64, valid_elbow and
/// motion_generation_finished as u8), the controller command (tau_J_d as
/// f64, torque_command_finished as u8).
pub const COMMAND_LEN: usize = 8 + (7 + 7 + 16 + 6 + 2) * 8 + 2 + 7 * 8 + 1;
/// Joints of the arm.
pub const JOINTS: usize = 7;
/// Entries of the error and reflex-reason arrays of a state.
pub const ERROR_COUNT: usize = 41;

/// The TCP commands of version 10.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Command {
    Connect = 0,
    Move = 1,
    StopMove = 2,
    SetCollisionBehavior = 3,
    SetJointImpedance = 4,
    SetCartesianImpedance = 5,
    SetGuidingMode = 6,
    SetEEToK = 7,
    SetNEToEE = 8,
    SetLoad = 9,
    AutomaticErrorRecovery = 10,
    GetRobotModel = 11,
}

impl Command {
    /// The command of a header's first field.
    pub fn from_u32(v: u32) -> Option<Self> {
        use Command::*;
        [
            Connect,
            Move,
            StopMove,
            SetCollisionBehavior,
            SetJointImpedance,
            SetCartesianImpedance,
            SetGuidingMode,
            SetEEToK,
            SetNEToEE,
            SetLoad,
            AutomaticErrorRecovery,
            GetRobotModel,
        ]
        .into_iter()
        .find(|c| *c as u32 == v)
    }
}

/// Move's controller modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ControllerMode {
    JointImpedance = 0,
    CartesianImpedance = 1,
    ExternalController = 2,
}

/// Move's motion generator modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum MotionGeneratorMode {
    JointPosition = 0,
    JointVelocity = 1,
    CartesianPosition = 2,
    CartesianVelocity = 3,
    None = 4,
}

/// Move's answers (version 10), by value.
pub const MOVE_STATUS: [&str; 12] = [
    "Success",
    "MotionStarted",
    "Preempted",
    "PreemptedDueToActivatedSafetyFunctions",
    "CommandRejectedDueToActivatedSafetyFunctions",
    "CommandNotPossibleRejected",
    "StartAtSingularPoseRejected",
    "InvalidArgumentRejected",
    "ReflexAborted",
    "EmergencyAborted",
    "InputErrorAborted",
    "Aborted",
];

/// Move's status byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MoveStatus(pub u8);

impl MoveStatus {
    pub const SUCCESS: MoveStatus = MoveStatus(0);
    pub const MOTION_STARTED: MoveStatus = MoveStatus(1);
    /// The status's name, or `status N` for a value version 10 does not define.
    pub fn name(self) -> String {
        MOVE_STATUS.get(usize::from(self.0)).map_or_else(|| format!("status {}", self.0), |s| s.to_string())
    }
}

/// The robot modes of a state's `robot_mode` byte.
pub const ROBOT_MODES: [&str; 7] = ["Other", "Idle", "Move", "Guiding", "Reflex", "UserStopped", "AutomaticErrorRecovery"];
/// `robot_mode` of a reflex (the robot's own stop).
pub const MODE_REFLEX: u8 = 4;
/// `robot_mode` with the external activation device (or e-stop) pressed.
pub const MODE_USER_STOPPED: u8 = 5;

/// The name of a robot mode.
pub fn robot_mode_name(mode: u8) -> String {
    ROBOT_MODES.get(usize::from(mode)).map_or_else(|| format!("mode {mode}"), |s| s.to_string())
}

/// The names of the entries of a state's `errors` and `reflex_reason`, as
/// libfranka's `getErrorName` spells them, in the order of
/// `research_interface::robot::Error`.
pub const ERROR_NAMES: [&str; ERROR_COUNT] = [
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame_flag",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_J_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
];

/// The names of the set entries of an error array, comma-separated.
pub fn error_names(flags: &[bool; ERROR_COUNT]) -> String {
    let v: Vec<&str> = flags.iter().zip(ERROR_NAMES).filter(|(f, _)| **f).map(|(_, n)| n).collect();
    v.join(", ")
}

/// Errors of decoding.
#[derive(Debug, Error, PartialEq)]
pub enum FciError {
    #[error("a {what} of {got} bytes; version 10 has {want}")]
    Length { what: &'static str, got: usize, want: usize },
    #[error("unknown command {0} in a message header")]
    UnknownCommand(u32),
    #[error("a message header says {0} bytes, fewer than its own 12")]
    ShortMessage(u32),
}

/// A TCP message header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub command: Command,
    pub command_id: u32,
    /// Bytes of the whole message.
    pub size: u32,
}

impl Header {
    /// command u32, command id u32, size u32.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0..4].copy_from_slice(&(self.command as u32).to_le_bytes());
        b[4..8].copy_from_slice(&self.command_id.to_le_bytes());
        b[8..12].copy_from_slice(&self.size.to_le_bytes());
        b
    }

    /// The inverse of [`Header::encode`]; a size below 12 is an error.
    pub fn decode(b: &[u8; HEADER_LEN]) -> Result<Self, FciError> {
        let u = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let command = Command::from_u32(u(0)).ok_or(FciError::UnknownCommand(u(0)))?;
        let size = u(8);
        if (size as usize) < HEADER_LEN {
            return Err(FciError::ShortMessage(size));
        }
        Ok(Self { command, command_id: u(4), size })
    }

    /// Bytes of the payload that follows.
    pub fn payload_len(&self) -> usize {
        self.size as usize - HEADER_LEN
    }
}

/// A whole request: header (size = 12 + payload) then payload.
pub fn request(command: Command, command_id: u32, payload: &[u8]) -> Vec<u8> {
    let h = Header { command, command_id, size: (HEADER_LEN + payload.len()) as u32 };
    let mut v = h.encode().to_vec();
    v.extend_from_slice(payload);
    v
}

/// Connect's payload: version u16, the client's UDP port u16.
pub fn connect_payload(udp_port: u16) -> [u8; 4] {
    let mut b = [0u8; 4];
    b[0..2].copy_from_slice(&VERSION.to_le_bytes());
    b[2..4].copy_from_slice(&udp_port.to_le_bytes());
    b
}

/// Connect's answer: status u8 (0 success, 1 incompatible version), the server's version u16.
pub fn decode_connect_answer(p: &[u8]) -> Result<(u8, u16), FciError> {
    if p.len() < 3 {
        return Err(FciError::Length { what: "Connect answer", got: p.len(), want: 3 });
    }
    Ok((p[0], u16::from_le_bytes([p[1], p[2]])))
}

/// Move's payload: controller mode u32, motion generator mode u32, the
/// largest path deviation and the largest goal pose deviation (translation
/// m, rotation rad, elbow rad; f64 each).
pub fn move_payload(controller: ControllerMode, generator: MotionGeneratorMode, path: [f64; 3], goal: [f64; 3]) -> Vec<u8> {
    let mut v = Vec::with_capacity(56);
    v.extend_from_slice(&(controller as u32).to_le_bytes());
    v.extend_from_slice(&(generator as u32).to_le_bytes());
    for x in path.iter().chain(&goal) {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v
}

/// The status byte that starts an answer (Move, StopMove, AutomaticErrorRecovery).
pub fn decode_status(p: &[u8]) -> Result<u8, FciError> {
    p.first().copied().ok_or(FciError::Length { what: "status answer", got: 0, want: 1 })
}

/// What the client reads of a robot state.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    pub message_id: u64,
    /// Measured joint positions and velocities, rad and rad/s.
    pub q: [f64; JOINTS],
    pub dq: [f64; JOINTS],
    /// The last command the robot applied: q_d, dq_d, ddq_d.
    pub q_d: [f64; JOINTS],
    pub dq_d: [f64; JOINTS],
    pub ddq_d: [f64; JOINTS],
    /// Measured joint torques, N m.
    pub tau_j: [f64; JOINTS],
    pub motion_generator_mode: u8,
    pub controller_mode: u8,
    pub errors: [bool; ERROR_COUNT],
    pub reflex_reason: [bool; ERROR_COUNT],
    pub robot_mode: u8,
    /// Fraction of the last 100 commands that arrived in time.
    pub control_command_success_rate: f64,
}

/// Byte offsets in a version-10 state: message_id u64; O_T_EE, O_T_EE_d,
/// F_T_EE, EE_T_K, F_T_NE, NE_T_EE (16 f32 each); m_ee, I_ee, F_x_Cee,
/// m_load, I_load, F_x_Cload (1 + 9 + 3 f32, twice); elbow, elbow_d (2 f32
/// each); tau_J, tau_J_d, dtau_J, q, q_d, dq, dq_d, ddq_d (7 f32 each);
/// contacts, collisions, external torques and forces, O_dP_EE_d, O_ddP_O,
/// elbow_c and its derivatives, O_T_EE_c, O_dP_EE_c, O_ddP_EE_c, theta,
/// dtheta, two accelerometers (f32); motion_generator_mode u8,
/// controller_mode u8, errors and reflex_reason (41 u8 each), robot_mode u8,
/// control_command_success_rate f32.
mod state_offsets {
    pub const TAU_J: usize = 8 + 6 * 64 + 2 * 52 + 16;
    pub const Q: usize = TAU_J + 3 * 28;
    pub const Q_D: usize = Q + 28;
    pub const DQ: usize = Q_D + 28;
    pub const DQ_D: usize = DQ + 28;
    pub const DDQ_D: usize = DQ_D + 28;
    pub const MODES: usize = 1288;
    pub const ERRORS: usize = MODES + 2;
    pub const REFLEX: usize = ERRORS + super::ERROR_COUNT;
    pub const ROBOT_MODE: usize = REFLEX + super::ERROR_COUNT;
    pub const SUCCESS_RATE: usize = ROBOT_MODE + 1;
}

impl RobotState {
    /// Decodes a version-10 state (exactly [`STATE_LEN`] bytes; layout in
    /// `state_offsets`).
    pub fn decode(b: &[u8]) -> Result<Self, FciError> {
        use state_offsets::*;
        if b.len() != STATE_LEN {
            return Err(FciError::Length { what: "robot state", got: b.len(), want: STATE_LEN });
        }
        let f = |at: usize| f64::from(f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]));
        let arr = |at: usize| std::array::from_fn::<f64, JOINTS, _>(|i| f(at + 4 * i));
        let flags = |at: usize| std::array::from_fn::<bool, ERROR_COUNT, _>(|i| b[at + i] != 0);
        let mut id = [0u8; 8];
        id.copy_from_slice(&b[0..8]);
        Ok(Self {
            message_id: u64::from_le_bytes(id),
            q: arr(Q),
            dq: arr(DQ),
            q_d: arr(Q_D),
            dq_d: arr(DQ_D),
            ddq_d: arr(DDQ_D),
            tau_j: arr(TAU_J),
            motion_generator_mode: b[MODES],
            controller_mode: b[MODES + 1],
            errors: flags(ERRORS),
            reflex_reason: flags(REFLEX),
            robot_mode: b[ROBOT_MODE],
            control_command_success_rate: f(SUCCESS_RATE),
        })
    }

    /// Encodes the fields [`RobotState`] holds into a version-10 state, the
    /// others zero (for tests and fakes of the robot).
    pub fn encode(&self) -> Vec<u8> {
        use state_offsets::*;
        let mut b = vec![0u8; STATE_LEN];
        b[0..8].copy_from_slice(&self.message_id.to_le_bytes());
        let mut put = |at: usize, v: &[f64; JOINTS]| {
            for (i, x) in v.iter().enumerate() {
                b[at + 4 * i..at + 4 * i + 4].copy_from_slice(&(*x as f32).to_le_bytes());
            }
        };
        put(TAU_J, &self.tau_j);
        put(Q, &self.q);
        put(Q_D, &self.q_d);
        put(DQ, &self.dq);
        put(DQ_D, &self.dq_d);
        put(DDQ_D, &self.ddq_d);
        b[MODES] = self.motion_generator_mode;
        b[MODES + 1] = self.controller_mode;
        for i in 0..ERROR_COUNT {
            b[ERRORS + i] = u8::from(self.errors[i]);
            b[REFLEX + i] = u8::from(self.reflex_reason[i]);
        }
        b[ROBOT_MODE] = self.robot_mode;
        b[SUCCESS_RATE..SUCCESS_RATE + 4].copy_from_slice(&(self.control_command_success_rate as f32).to_le_bytes());
        b
    }

    /// A state at rest at `q`, idle, no error.
    pub fn at_rest(message_id: u64, q: [f64; JOINTS]) -> Self {
        Self {
            message_id,
            q,
            dq: [0.0; JOINTS],
            q_d: q,
            dq_d: [0.0; JOINTS],
            ddq_d: [0.0; JOINTS],
            tau_j: [0.0; JOINTS],
            motion_generator_mode: 0,
            controller_mode: 0,
            errors: [false; ERROR_COUNT],
            reflex_reason: [false; ERROR_COUNT],
            robot_mode: 1,
            control_command_success_rate: 1.0,
        }
    }
}

/// A joint velocity command: the answer to state `message_id`, with dq_c,
/// and `finished` set on the last one of a motion (dq_c zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotCommand {
    pub message_id: u64,
    pub dq_c: [f64; JOINTS],
    pub finished: bool,
}

impl RobotCommand {
    /// Offsets: message_id u64 at 0; q_c at 8, dq_c at 64, O_T_EE_c at 120,
    /// O_dP_EE_c at 248, elbow_c at 296 (f64); valid_elbow u8 at 312,
    /// motion_generation_finished u8 at 313; tau_J_d at 314 (f64),
    /// torque_command_finished u8 at 370.
    const DQ_C: usize = 64;
    const FINISHED: usize = 313;

    /// Encodes the command ([`COMMAND_LEN`] bytes; the fields it does not hold zero).
    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        b[0..8].copy_from_slice(&self.message_id.to_le_bytes());
        for (i, v) in self.dq_c.iter().enumerate() {
            b[Self::DQ_C + 8 * i..Self::DQ_C + 8 * i + 8].copy_from_slice(&v.to_le_bytes());
        }
        b[Self::FINISHED] = u8::from(self.finished);
        b
    }

    /// The inverse of [`RobotCommand::encode`].
    pub fn decode(b: &[u8]) -> Result<Self, FciError> {
        if b.len() != COMMAND_LEN {
            return Err(FciError::Length { what: "robot command", got: b.len(), want: COMMAND_LEN });
        }
        let mut id = [0u8; 8];
        id.copy_from_slice(&b[0..8]);
        let dq_c = std::array::from_fn(|i| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[Self::DQ_C + 8 * i..Self::DQ_C + 8 * i + 8]);
            f64::from_le_bytes(x)
        });
        Ok(Self { message_id: u64::from_le_bytes(id), dq_c, finished: b[Self::FINISHED] != 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_version_10s() {
        assert_eq!(COMMAND_LEN, 371);
        assert_eq!(state_offsets::Q, 596);
        assert_eq!(state_offsets::DQ, 652);
        assert_eq!(state_offsets::SUCCESS_RATE + 4, STATE_LEN);
    }

    #[test]
    fn a_state_round_trips_and_names_its_errors() {
        let mut s = RobotState::at_rest(42, [0.1, -0.2, 0.3, -1.5, 0.0, 1.6, 0.7]);
        s.dq[3] = 0.25;
        s.robot_mode = MODE_REFLEX;
        s.errors[15] = true;
        s.reflex_reason[25] = true;
        let b = s.encode();
        let back = RobotState::decode(&b).unwrap();
        assert_eq!(back.message_id, 42);
        assert!((back.q[3] + 1.5).abs() < 1e-6 && (back.dq[3] - 0.25).abs() < 1e-7);
        assert_eq!(error_names(&back.errors), "joint_motion_generator_acceleration_discontinuity");
        assert_eq!(error_names(&back.reflex_reason), "communication_constraints_violation");
        assert_eq!(robot_mode_name(back.robot_mode), "Reflex");
        assert!(matches!(RobotState::decode(&b[..100]), Err(FciError::Length { got: 100, .. })));
    }

    #[test]
    fn requests_and_commands_have_the_layout() {
        let r = request(Command::Connect, 7, &connect_payload(40_000));
        assert_eq!(r.len(), 16);
        assert_eq!(&r[0..4], &0u32.to_le_bytes());
        assert_eq!(&r[4..8], &7u32.to_le_bytes());
        assert_eq!(&r[8..12], &16u32.to_le_bytes());
        assert_eq!(&r[12..14], &10u16.to_le_bytes());
        assert_eq!(&r[14..16], &40_000u16.to_le_bytes());
        let h = Header::decode(&r[..12].try_into().unwrap()).unwrap();
        assert_eq!((h.command, h.command_id, h.payload_len()), (Command::Connect, 7, 4));
        let m = move_payload(ControllerMode::JointImpedance, MotionGeneratorMode::JointVelocity, [10.0, 3.12, 6.0], [1.0, 2.0, 3.0]);
        assert_eq!(m.len(), 56);
        assert_eq!(&m[4..8], &1u32.to_le_bytes());
        let c = RobotCommand { message_id: 9, dq_c: [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, -0.25], finished: true };
        let b = c.encode();
        assert_eq!(&b[64..72], &0.5f64.to_le_bytes());
        assert_eq!(b[313], 1);
        assert_eq!(RobotCommand::decode(&b).unwrap(), c);
        assert_eq!(MoveStatus(8).name(), "ReflexAborted");
        assert_eq!(MoveStatus(40).name(), "status 40");
        let mut bad = [0u8; 12];
        bad[0] = 99;
        assert_eq!(Header::decode(&bad), Err(FciError::UnknownCommand(99)));
        bad[0] = 1;
        assert_eq!(Header::decode(&bad), Err(FciError::ShortMessage(0)));
    }
}
