//! `serve-sim --emulate ur`: the simulated arm of a scene (a UR5e) behind a
//! UR e-Series controller's own interfaces, at its own ports on one
//! loopback address: RTDE (30004, protocol version 2, outputs at up to
//! 500 Hz), the dashboard server (29999) and the script ports (30002,
//! 30003). What a client written against a real UR does, it can do here.
//!
//! The controller's cycle (2 ms): the emulated program takes its step, the
//! commanded joint velocities ramp toward its target under `speedj`'s
//! acceleration of the leading joint (all joints scaled by one factor, as
//! UR's `speedj` does), the rapier arm follows them for the cycle's physics
//! steps, and every started RTDE client gets a data package of its output
//! recipe when its rate divides the cycle count.
//!
//! What it emulates and how:
//!
//! - **RTDE.** Version negotiation (2 only), the controller version
//!   ([`UrEmulatorConfig::version`], an e-Series), output and input
//!   recipes: an unknown name answers `NOT_FOUND`, an input register another
//!   client already writes `IN_USE`, a rate outside (0, 500] Hz refuses the
//!   recipe (id 0) with a text message, as a controller does; start, pause,
//!   data packages. The output names are UR's ([`output_type`]); what the
//!   simulation has (joints, the flange pose and speed, the modes, the
//!   registers) is the simulated arm's, the rest (currents, temperatures,
//!   voltages, I/O) reads as fixed plausible values or zero. The TCP is the
//!   flange, a UR's default until a program sets one.
//! - **Programs.** A UR runs any URScript; this emulator runs the two that
//!   moment-servo sends ([`moment_servo_link::ur::script`]): the speedj
//!   program, recognised by its marker and its parameters, whose watchdog
//!   it runs as the program would (and then, more strictly than a real
//!   controller, it also enters a protective stop, so that nothing moves
//!   the arm until it is unlocked), and the stop program. Any other program
//!   stops the running one and is reported, not run.
//! - **Dashboard.** power on / off, brake release, play, stop, robotmode,
//!   safetystatus, safetymode, programState, is in remote control, unlock
//!   protective stop, close safety popup, PolyscopeVersion, quit.
//! - **Safety.** A joint past its range or a velocity past its limit is a
//!   protective stop (the arm ramps to rest at 10 rad/s^2 and stays there),
//!   as are the faults a test injects ([`UrEmulatorHandle::protective_stop`]).
//!
//! Every socket binds the configured address, which must be a loopback
//! address; every thread ends when the handle is dropped (each waits at
//! most 50 ms at a time).

use moment_servo_core::robot::Robot;
use moment_servo_link::ur::dashboard::{RobotMode, SafetyMode};
use moment_servo_link::ur::rtde::{self, Direction, Framer, Packet, Recipe, RtdeType, Value, kind};
use moment_servo_link::ur::script::{self, SpeedjProgram};
use moment_servo_sim::world::SimWorld;
use nalgebra::DVector;
use std::collections::HashMap;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Where the emulated controller listens and what it says it is.
#[derive(Debug, Clone, PartialEq)]
pub struct UrEmulatorConfig {
    /// A loopback address (127.0.0.0/8); UR's ports are taken on it.
    pub bind: IpAddr,
    pub rtde_port: u16,
    pub dashboard_port: u16,
    pub secondary_port: u16,
    pub realtime_port: u16,
    /// The controller cycle (2 ms on an e-Series).
    pub period: Duration,
    /// The URControl version RTDE reports.
    pub version: (u32, u32, u32, u32),
    /// The arm starts powered off with its brakes on, as a controller boots
    /// (false: RUNNING at once).
    pub start_powered_off: bool,
    /// Whether the pendant is in remote control (the dashboard's answer).
    pub remote_control: bool,
    /// Where the simulated arm stands at power-on: the scene's initial
    /// configuration, or its desired one.
    pub start: super::Start,
}

impl UrEmulatorConfig {
    /// UR's own ports on `bind`, 2 ms, PolyScope 5.11, powered off, remote control.
    pub fn new(bind: IpAddr) -> Self {
        Self {
            bind,
            rtde_port: rtde::RTDE_PORT,
            dashboard_port: moment_servo_link::ur::dashboard::DASHBOARD_PORT,
            secondary_port: script::SECONDARY_PORT,
            realtime_port: script::REALTIME_PORT,
            period: Duration::from_millis(2),
            version: (5, 11, 1, 108318),
            start_powered_off: true,
            remote_control: true,
            start: super::Start::Initial,
        }
    }
}

/// Errors of starting the emulator.
#[derive(Debug, thiserror::Error)]
pub enum UrEmulatorError {
    #[error("the emulated UR binds loopback addresses only (127.0.0.0/8), not {0}")]
    NotLoopback(IpAddr),
    #[error("the emulated UR's {what} port {addr}: {source}")]
    Bind { what: &'static str, addr: SocketAddr, source: std::io::Error },
    #[error("the emulated UR: {0}")]
    Robot(String),
}

/// Deceleration of a protective stop, rad/s^2.
const PROTECTIVE_STOP_DECEL: f64 = 10.0;
/// Registers of each kind.
const REGISTERS: usize = 48;
/// Most recipes per RTDE connection (ids are one byte, 0 is "refused").
const RECIPES_MAX: usize = 255;

/// A program the emulated controller runs.
#[derive(Debug, Clone, PartialEq)]
enum Program {
    /// moment-servo's speedj loop: its parameters, the last counter seen and
    /// how many cycles it has been the same.
    Speedj { p: SpeedjProgram, last: i32, stale: u32 },
    /// `stopj(a)`, then the program ends.
    Stop { decel: f64 },
}

/// One RTDE client as the controller cycle sees it.
struct RtdeConn {
    id: u64,
    writer: Arc<Mutex<TcpStream>>,
    output: Option<(Recipe, u64)>,
    started: bool,
    closed: bool,
}

/// The controller's state, shared by its threads.
struct State {
    cfg: UrEmulatorConfig,
    robot_mode: RobotMode,
    safety_mode: SafetyMode,
    /// The running program.
    program: Option<Program>,
    /// The last speedj program, which `play` restarts.
    loaded: Option<SpeedjProgram>,
    in_int: [i32; REGISTERS],
    in_double: [f64; REGISTERS],
    out_int: [i32; REGISTERS],
    out_double: [f64; REGISTERS],
    /// Which connection writes each input name.
    input_owner: HashMap<String, u64>,
    /// The velocity commanded to the joints this cycle, and its target.
    qd_cmd: [f64; 6],
    /// The arm's measured joints, rad and rad/s.
    q: [f64; 6],
    qd: [f64; 6],
    /// The flange's pose and speed in the base, UR's pose vectors.
    tcp_pose: [f64; 6],
    tcp_speed: [f64; 6],
    target_tcp_pose: [f64; 6],
    ticks: u64,
    conns: Vec<RtdeConn>,
    /// Faults a test injects.
    streaming_paused: bool,
    /// Events in words (what the controller's log would show).
    log: Vec<String>,
}

impl State {
    fn timestamp(&self) -> f64 {
        self.ticks as f64 * self.cfg.period.as_secs_f64()
    }

    fn protective_stop(&mut self, why: &str) {
        if self.safety_mode != SafetyMode::ProtectiveStop {
            self.safety_mode = SafetyMode::ProtectiveStop;
            self.program = None;
            self.note(format!("protective stop: {why}"));
        }
    }

    fn note(&mut self, what: String) {
        eprintln!("emulated UR at {}: {what}", self.cfg.bind);
        if self.log.len() < 10_000 {
            self.log.push(what);
        }
    }
}

/// The type of RTDE output `name`, as a UR e-Series (PolyScope 5.x) gives it;
/// `None` for a name the controller does not know.
pub fn output_type(name: &str) -> Option<RtdeType> {
    use RtdeType::*;
    let register = |prefix: &str| name.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).filter(|&n| n < REGISTERS);
    if register("output_int_register_").is_some() || register("input_int_register_").is_some() {
        return Some(Int32);
    }
    if register("output_double_register_").is_some() || register("input_double_register_").is_some() {
        return Some(Double);
    }
    // The single bit registers are numbered 64 to 127 (0 to 63 are the 32-bit words' bits).
    let bit = |prefix: &str| name.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).filter(|n| (64..128).contains(n));
    if bit("output_bit_register_").or_else(|| bit("input_bit_register_")).is_some() {
        return Some(Bool);
    }
    Some(match name {
        "timestamp"
        | "actual_execution_time"
        | "speed_scaling"
        | "target_speed_fraction"
        | "actual_momentum"
        | "actual_main_voltage"
        | "actual_robot_voltage"
        | "actual_robot_current"
        | "standard_analog_input0"
        | "standard_analog_input1"
        | "standard_analog_output0"
        | "standard_analog_output1"
        | "io_current"
        | "tool_analog_input0"
        | "tool_analog_input1"
        | "tool_output_current"
        | "tool_temperature"
        | "payload"
        | "joint_position_deviation_ratio"
        | "collision_detection_ratio" => Double,
        "target_q"
        | "target_qd"
        | "target_qdd"
        | "target_current"
        | "target_moment"
        | "actual_q"
        | "actual_qd"
        | "actual_current"
        | "actual_current_window"
        | "joint_control_output"
        | "actual_TCP_pose"
        | "actual_TCP_speed"
        | "actual_TCP_force"
        | "target_TCP_pose"
        | "target_TCP_speed"
        | "joint_temperatures"
        | "actual_joint_voltage"
        | "actual_current_as_torque"
        | "ft_raw_wrench"
        | "tcp_offset"
        | "payload_inertia" => Vector6d,
        "actual_tool_accelerometer" | "elbow_position" | "elbow_velocity" | "payload_cog" => Vector3d,
        "actual_digital_input_bits" | "actual_digital_output_bits" => Uint64,
        "robot_mode" | "safety_mode" | "safety_status" | "tool_output_voltage" => Int32,
        "joint_mode" => Vector6Int32,
        "runtime_state"
        | "robot_status_bits"
        | "safety_status_bits"
        | "analog_io_types"
        | "tool_mode"
        | "tool_analog_input_types"
        | "output_bit_registers0_to_31"
        | "output_bit_registers32_to_63"
        | "input_bit_registers0_to_31"
        | "input_bit_registers32_to_63"
        | "script_control_line"
        | "euromap67_input_bits"
        | "euromap67_output_bits" => Uint32,
        _ => return None,
    })
}

/// The type of RTDE input `name`; `None` for a name the controller does not take.
pub fn input_type(name: &str) -> Option<RtdeType> {
    use RtdeType::*;
    let register = |prefix: &str| name.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).filter(|&n| n < REGISTERS);
    if register("input_int_register_").is_some() {
        return Some(Int32);
    }
    if register("input_double_register_").is_some() {
        return Some(Double);
    }
    Some(match name {
        "speed_slider_mask" | "input_bit_registers0_to_31" | "input_bit_registers32_to_63" => Uint32,
        "speed_slider_fraction" | "standard_analog_output_0" | "standard_analog_output_1" => Double,
        "standard_digital_output_mask"
        | "standard_digital_output"
        | "configurable_digital_output_mask"
        | "configurable_digital_output"
        | "tool_digital_output_mask"
        | "tool_digital_output"
        | "standard_analog_output_mask"
        | "standard_analog_output_type" => Uint8,
        _ => return None,
    })
}

/// The value of output `name` (of type [`output_type`]) in state `s`.
fn output_value(name: &str, t: RtdeType, s: &State) -> Value {
    let register = |prefix: &str| name.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).filter(|&n| n < REGISTERS);
    if let Some(n) = register("output_int_register_") {
        return Value::Int32(s.out_int[n]);
    }
    if let Some(n) = register("input_int_register_") {
        return Value::Int32(s.in_int[n]);
    }
    if let Some(n) = register("output_double_register_") {
        return Value::Double(s.out_double[n]);
    }
    if let Some(n) = register("input_double_register_") {
        return Value::Double(s.in_double[n]);
    }
    let running = matches!(s.program, Some(Program::Speedj { .. }));
    let powered = matches!(s.robot_mode, RobotMode::Idle | RobotMode::Running);
    match name {
        "timestamp" => Value::Double(s.timestamp()),
        "actual_q" => Value::Vector6d(s.q),
        "target_q" => Value::Vector6d(s.q),
        "actual_qd" => Value::Vector6d(s.qd),
        "target_qd" => Value::Vector6d(s.qd_cmd),
        "actual_TCP_pose" => Value::Vector6d(s.tcp_pose),
        "target_TCP_pose" => Value::Vector6d(s.target_tcp_pose),
        "actual_TCP_speed" | "target_TCP_speed" => Value::Vector6d(s.tcp_speed),
        "robot_mode" => Value::Int32(s.robot_mode.code()),
        "safety_mode" | "safety_status" => Value::Int32(s.safety_mode.code()),
        // JOINT_RUNNING_MODE (253) when powered, JOINT_POWER_OFF_MODE (239) else.
        "joint_mode" => Value::Vector6Int32([if powered { 253 } else { 239 }; 6]),
        // STOPPED 1, PLAYING 2.
        "runtime_state" => Value::Uint32(if running { 2 } else { 1 }),
        // Bits: 0 power on, 1 program running.
        "robot_status_bits" => Value::Uint32(u32::from(powered) | (u32::from(running) << 1)),
        // Bits: 0 normal mode, 1 reduced, 2 protective stopped.
        "safety_status_bits" => Value::Uint32(match s.safety_mode {
            SafetyMode::Normal => 1,
            SafetyMode::Reduced => 2,
            SafetyMode::ProtectiveStop => 4,
            _ => 0,
        }),
        "speed_scaling" | "target_speed_fraction" => Value::Double(1.0),
        "actual_execution_time" => Value::Double(0.05),
        "actual_main_voltage" | "actual_robot_voltage" => Value::Double(if powered { 48.0 } else { 0.0 }),
        "actual_joint_voltage" => Value::Vector6d([if powered { 48.0 } else { 0.0 }; 6]),
        "joint_temperatures" => Value::Vector6d([30.0; 6]),
        "actual_tool_accelerometer" => Value::Vector3d([0.0, 0.0, -9.81]),
        _ => Value::zero(t),
    }
}

/// A rotation as UR's pose vector does: axis times angle.
fn rotation_vector(r: &nalgebra::UnitQuaternion<f64>) -> [f64; 3] {
    let v = r.scaled_axis();
    [v.x, v.y, v.z]
}

/// The running emulator. Dropping it stops every thread.
pub struct UrEmulatorHandle {
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// Controller cycles that overran their deadline.
    overruns: Arc<AtomicU64>,
    pub bind: IpAddr,
}

impl UrEmulatorHandle {
    /// Latches a protective stop, as the controller's safety system would.
    pub fn protective_stop(&self, why: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.protective_stop(why);
        }
    }

    /// Closes every RTDE connection, as a controller that reboots or loses its network.
    pub fn drop_connections(&self) {
        if let Ok(mut s) = self.state.lock() {
            for c in s.conns.iter_mut() {
                if let Ok(w) = c.writer.lock() {
                    let _ = w.shutdown(std::net::Shutdown::Both);
                }
                c.closed = true;
            }
            s.note("closed every RTDE connection".into());
        }
    }

    /// Stops (or resumes) sending data packages, keeping the connections open.
    pub fn pause_streaming(&self, paused: bool) {
        if let Ok(mut s) = self.state.lock() {
            s.streaming_paused = paused;
        }
    }

    /// The robot and safety modes and the program's status register.
    pub fn modes(&self) -> Option<(RobotMode, SafetyMode, i32)> {
        self.state.lock().ok().map(|s| (s.robot_mode, s.safety_mode, s.out_int[script::REGISTER_BASE as usize]))
    }

    /// The arm's joints, rad.
    pub fn q(&self) -> Option<[f64; 6]> {
        self.state.lock().ok().map(|s| s.q)
    }

    /// The events the controller logged, in words.
    pub fn events(&self) -> Vec<String> {
        self.state.lock().map(|s| s.log.clone()).unwrap_or_default()
    }

    /// Controller cycles that overran their deadline (the host was late).
    pub fn overruns(&self) -> u64 {
        self.overruns.load(Ordering::Relaxed)
    }
}

impl Drop for UrEmulatorHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Ok(s) = self.state.lock() {
            for c in &s.conns {
                if let Ok(w) = c.writer.lock() {
                    let _ = w.shutdown(std::net::Shutdown::Both);
                }
            }
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn listener(addr: SocketAddr, what: &'static str) -> Result<TcpListener, UrEmulatorError> {
    let l = TcpListener::bind(addr).map_err(|source| UrEmulatorError::Bind { what, addr, source })?;
    l.set_nonblocking(true).map_err(|source| UrEmulatorError::Bind { what, addr, source })?;
    Ok(l)
}

/// Accepts connections on `l` until `stop`, handing each to `serve` on a thread of its own.
fn accept_loop(l: TcpListener, stop: Arc<AtomicBool>, serve: impl Fn(TcpStream) + Send + Sync + 'static) {
    let serve = Arc::new(serve);
    let mut children: Vec<JoinHandle<()>> = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match l.accept() {
            Ok((s, _)) => {
                let _ = s.set_nonblocking(false);
                let _ = s.set_read_timeout(Some(Duration::from_millis(50)));
                let serve = serve.clone();
                if let Ok(h) = std::thread::Builder::new().name("ur-emu-conn".into()).spawn(move || serve(s)) {
                    children.push(h);
                }
                children.retain(|h| !h.is_finished());
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    for h in children {
        let _ = h.join();
    }
}

/// Starts the emulated controller over `world` (a six-joint arm; the TCP is
/// the link `flange` of its URDF).
pub fn spawn_ur_emulator(
    world: Arc<Mutex<SimWorld>>,
    history: Arc<Mutex<super::camera::PoseHistory>>,
    cfg: UrEmulatorConfig,
) -> Result<UrEmulatorHandle, UrEmulatorError> {
    let is_loopback = match cfg.bind {
        IpAddr::V4(a) => a.is_loopback(),
        IpAddr::V6(a) => a.is_loopback(),
    };
    if !is_loopback {
        return Err(UrEmulatorError::NotLoopback(cfg.bind));
    }
    let (flange, steps, q0) = {
        let w = world.lock().map_err(|_| UrEmulatorError::Robot("the simulation lock is poisoned".into()))?;
        if w.robot.dof() != 6 {
            return Err(UrEmulatorError::Robot(format!("a UR has 6 joints; the scene's robot has {}", w.robot.dof())));
        }
        let flange = Robot::new(w.robot.model.clone(), "flange").map_err(|e| UrEmulatorError::Robot(e.to_string()))?;
        let ratio = cfg.period.as_secs_f64() / w.config.physics_dt_s;
        let steps = ratio.round() as usize;
        if steps == 0 || (ratio - steps as f64).abs() > 1e-9 {
            return Err(UrEmulatorError::Robot(format!("the cycle {:?} is not a whole number of physics steps", cfg.period)));
        }
        let q0: [f64; 6] = std::array::from_fn(|i| w.joint_state().q[i]);
        (flange, steps, q0)
    };
    let at = |port| SocketAddr::new(cfg.bind, port);
    let listeners = [
        (listener(at(cfg.rtde_port), "RTDE")?, 0),
        (listener(at(cfg.dashboard_port), "dashboard")?, 1),
        (listener(at(cfg.secondary_port), "secondary")?, 2),
        (listener(at(cfg.realtime_port), "real-time")?, 2),
    ];
    let mut s = State {
        robot_mode: if cfg.start_powered_off { RobotMode::PowerOff } else { RobotMode::Running },
        safety_mode: SafetyMode::Normal,
        program: None,
        loaded: None,
        in_int: [0; REGISTERS],
        in_double: [0.0; REGISTERS],
        out_int: [0; REGISTERS],
        out_double: [0.0; REGISTERS],
        input_owner: HashMap::new(),
        qd_cmd: [0.0; 6],
        q: q0,
        qd: [0.0; 6],
        tcp_pose: [0.0; 6],
        tcp_speed: [0.0; 6],
        target_tcp_pose: [0.0; 6],
        ticks: 0,
        conns: Vec::new(),
        streaming_paused: false,
        log: Vec::new(),
        cfg: cfg.clone(),
    };
    update_tcp(&mut s, &flange);
    let state = Arc::new(Mutex::new(s));
    let stop = Arc::new(AtomicBool::new(false));
    let overruns = Arc::new(AtomicU64::new(0));
    let next_id = Arc::new(AtomicU64::new(1));
    let mut threads = Vec::new();
    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new().name(name.into()).spawn(f).map_err(|e| UrEmulatorError::Robot(e.to_string()))
    };
    {
        let (state, stop, overruns) = (state.clone(), stop.clone(), overruns.clone());
        threads.push(spawn("ur-emu-cycle", Box::new(move || controller(world, history, flange, steps, state, stop, overruns)))?);
    }
    for (l, what) in listeners {
        let (state, stop2) = (state.clone(), stop.clone());
        let next_id = next_id.clone();
        let stop3 = stop.clone();
        threads.push(spawn(
            "ur-emu-accept",
            Box::new(move || match what {
                0 => accept_loop(l, stop2, move |s| serve_rtde(s, next_id.fetch_add(1, Ordering::Relaxed), &state, &stop3)),
                1 => accept_loop(l, stop2, move |s| serve_dashboard(s, &state, &stop3)),
                _ => accept_loop(l, stop2, move |s| serve_script(s, &state, &stop3)),
            }),
        )?);
    }
    Ok(UrEmulatorHandle { state, stop, threads, overruns, bind: cfg.bind })
}

fn update_tcp(s: &mut State, flange: &Robot) {
    let q = DVector::from_column_slice(&s.q);
    let (pose, j) = flange.jacobian_base(&q);
    let t = pose.translation.vector;
    let r = rotation_vector(&pose.rotation);
    s.tcp_pose = [t.x, t.y, t.z, r[0], r[1], r[2]];
    s.target_tcp_pose = s.tcp_pose;
    let v = j * DVector::from_column_slice(&s.qd);
    s.tcp_speed = std::array::from_fn(|i| v[i]);
}

/// The controller cycle thread. See the module doc.
fn controller(
    world: Arc<Mutex<SimWorld>>,
    history: Arc<Mutex<super::camera::PoseHistory>>,
    flange: Robot,
    steps: usize,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    overruns: Arc<AtomicU64>,
) {
    let (period, limits) = match state.lock() {
        Ok(s) => (s.cfg.period, flange.limits().to_vec()),
        Err(_) => return,
    };
    let dt = period.as_secs_f64();
    let mut next = Instant::now();
    let mut out = Vec::with_capacity(512);
    while !stop.load(Ordering::Relaxed) {
        let qd_cmd = {
            let Ok(mut s) = state.lock() else { return };
            program_step(&mut s, dt, &limits);
            s.qd_cmd
        };
        // The camera images the arm where it was when a frame was captured:
        // the camera's pose after every cycle, stamped with the host's clock.
        let measured =
            world.lock().ok().and_then(|mut w| w.hold(&DVector::from_column_slice(&qd_cmd), steps).ok().map(|js| (js, w.c_t_o())));
        let measured = measured.map(|(js, pose)| {
            if let Ok(mut h) = history.lock() {
                h.push(Instant::now(), pose);
            }
            js
        });
        let Ok(mut s) = state.lock() else { return };
        match measured {
            Some(js) => {
                s.q = std::array::from_fn(|i| js.q[i]);
                s.qd = std::array::from_fn(|i| js.qd[i]);
            }
            None => s.protective_stop("the simulated joints refused the command"),
        }
        s.ticks += 1;
        update_tcp(&mut s, &flange);
        for (i, l) in limits.iter().enumerate() {
            if !l.contains(s.q[i]) {
                let why = format!("joint {} at {:.3} rad is outside [{:.3}, {:.3}]", i + 1, s.q[i], l.lower, l.upper);
                s.protective_stop(&why);
            }
        }
        stream(&mut s, &mut out);
        drop(s);
        next += period;
        let now = Instant::now();
        if now > next + period {
            overruns.fetch_add(1, Ordering::Relaxed);
            next = now;
        } else if next > now {
            std::thread::sleep(next - now);
        }
    }
}

/// The emulated program's step and the velocity shaping of one cycle.
fn program_step(s: &mut State, dt: f64, limits: &[moment_servo_core::robot::JointLimits]) {
    let b = script::REGISTER_BASE as usize;
    let (mut target, mut accel) = ([0.0; 6], PROTECTIVE_STOP_DECEL);
    let moving = s.robot_mode == RobotMode::Running && s.safety_mode.allows_motion();
    if !moving {
        s.program = None;
    }
    match s.program.clone() {
        Some(Program::Speedj { p, mut last, mut stale }) => {
            let counter = s.in_int[b];
            if counter != last {
                last = counter;
                stale = 0;
            } else {
                stale += 1;
            }
            if stale > p.watchdog_cycles {
                s.out_int[b] = script::status::WATCHDOG;
                s.note(format!("the speedj program's watchdog fired: the counter stayed {counter} for {stale} cycles; stopj"));
                s.protective_stop("the external control program stopped on its watchdog");
                accel = p.stop_deceleration;
            } else {
                target = std::array::from_fn(|i| s.in_double[b + i]);
                accel = p.acceleration;
                s.out_int[b + 1] = counter;
                s.program = Some(Program::Speedj { p, last, stale });
                if let Some(i) = (0..6).find(|&i| !(target[i].abs() <= limits[i].velocity)) {
                    let why = format!("speedj asked joint {} for {} rad/s, over its {:.3} rad/s", i + 1, target[i], limits[i].velocity);
                    s.protective_stop(&why);
                    target = [0.0; 6];
                    accel = PROTECTIVE_STOP_DECEL;
                }
            }
        }
        Some(Program::Stop { decel }) => {
            accel = decel;
            if s.qd_cmd.iter().all(|v| *v == 0.0) {
                s.program = None;
            }
        }
        None => {}
    }
    if s.robot_mode != RobotMode::Running {
        // Brakes on: nothing moves.
        s.qd_cmd = [0.0; 6];
        return;
    }
    // speedj: the leading joint ramps at `accel`, the others in proportion.
    let delta: [f64; 6] = std::array::from_fn(|i| target[i] - s.qd_cmd[i]);
    let lead = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let k = if lead > accel * dt { accel * dt / lead } else { 1.0 };
    for i in 0..6 {
        s.qd_cmd[i] = (s.qd_cmd[i] + k * delta[i]).clamp(-limits[i].velocity, limits[i].velocity);
    }
}

/// Sends each started client its data package, at its recipe's rate. A
/// client that cannot take one within a millisecond is closed (a partial
/// packet would break its framing).
fn stream(s: &mut State, out: &mut Vec<u8>) {
    if s.streaming_paused {
        return;
    }
    let ticks = s.ticks;
    let mut packages: Vec<(usize, Vec<u8>)> = Vec::new();
    for (ci, c) in s.conns.iter().enumerate() {
        let Some((recipe, divisor)) = c.output.as_ref().filter(|_| c.started && !c.closed) else { continue };
        if !ticks.is_multiple_of(*divisor) {
            continue;
        }
        let values: Vec<Value> = recipe.names.iter().zip(&recipe.types).map(|(n, &t)| output_value(n, t, s)).collect();
        out.clear();
        if let Ok(p) = recipe.pack(&values) {
            p.encode_into(out);
            packages.push((ci, out.clone()));
        }
    }
    for (ci, bytes) in packages {
        let c = &mut s.conns[ci];
        let ok = c.writer.lock().map(|mut w| w.write_all(&bytes).is_ok()).unwrap_or(false);
        if !ok {
            c.closed = true;
            if let Ok(w) = c.writer.lock() {
                let _ = w.shutdown(std::net::Shutdown::Both);
            }
        }
    }
}

/// One RTDE connection: answers its requests until it closes or the emulator stops.
fn serve_rtde(stream: TcpStream, conn: u64, state: &Arc<Mutex<State>>, stop: &AtomicBool) {
    let Ok(w) = stream.try_clone() else { return };
    let _ = w.set_write_timeout(Some(Duration::from_millis(1)));
    let _ = stream.set_nodelay(true);
    let writer = Arc::new(Mutex::new(w));
    if let Ok(mut s) = state.lock() {
        s.conns.push(RtdeConn { id: conn, writer: writer.clone(), output: None, started: false, closed: false });
    }
    let mut framer = Framer::default();
    let mut reader = stream;
    let mut buf = [0u8; 4096];
    let mut version_ok = false;
    let mut inputs: HashMap<u8, Recipe> = HashMap::new();
    let mut next_recipe: usize = 1;
    let send = |p: Packet| writer.lock().map(|mut w| w.write_all(&p.encode()).is_ok()).unwrap_or(false);
    let text = |msg: &str, level: u8| send(Packet::Text { message: msg.into(), source: "RTDE".into(), level });
    'conn: while !stop.load(Ordering::Relaxed) {
        if state.lock().map(|s| s.conns.iter().any(|c| c.id == conn && c.closed)).unwrap_or(true) {
            break;
        }
        match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => framer.push(&buf[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(_) => break,
        }
        loop {
            let bytes = match framer.next_packet() {
                Ok(Some(b)) => b,
                Ok(None) => break,
                Err(e) => {
                    text(&format!("lost the framing: {e}"), rtde::level::ERROR);
                    break 'conn;
                }
            };
            let packet = match Packet::decode(&bytes, Direction::ToController) {
                Ok(p) => p,
                Err(e) => {
                    text(&format!("{e}"), rtde::level::ERROR);
                    continue;
                }
            };
            let ok = match packet {
                Packet::RequestProtocolVersion { version } => {
                    version_ok = version == rtde::PROTOCOL_VERSION;
                    send(Packet::ProtocolVersionAccepted { accepted: version_ok })
                }
                _ if !version_ok => text("negotiate the protocol version first (V)", rtde::level::ERROR),
                Packet::GetControllerVersion => {
                    let (major, minor, bugfix, build) = state.lock().map(|s| s.cfg.version).unwrap_or_default();
                    send(Packet::ControllerVersion { major, minor, bugfix, build })
                }
                Packet::Text { message, source, level } => {
                    if let Ok(mut s) = state.lock() {
                        s.note(format!("client message ({source}, level {level}): {message}"));
                    }
                    true
                }
                Packet::SetupOutputs { frequency_hz, names } => {
                    let types: Vec<String> =
                        names.iter().map(|n| output_type(n).map_or("NOT_FOUND".to_string(), |t| t.name().to_string())).collect();
                    let hz_ok = frequency_hz > 0.0 && frequency_hz <= rtde::E_SERIES_HZ;
                    let fits = next_recipe <= RECIPES_MAX && !names.is_empty();
                    let id = if hz_ok && fits && types.iter().all(|t| t != "NOT_FOUND") { next_recipe as u8 } else { 0 };
                    if !hz_ok {
                        text(&format!("output frequency {frequency_hz} Hz is outside (0, 500]"), rtde::level::ERROR);
                    }
                    if id != 0 {
                        next_recipe += 1;
                        let divisor = (rtde::E_SERIES_HZ / frequency_hz).round().max(1.0) as u64;
                        if let (Ok(r), Ok(mut s)) = (Recipe::from_answer(&names, id, &types), state.lock())
                            && let Some(c) = s.conns.iter_mut().find(|c| c.id == conn)
                        {
                            c.output = Some((r, divisor));
                        }
                    }
                    send(Packet::SetupAnswer { setup: kind::SETUP_OUTPUTS, recipe_id: id, types })
                }
                Packet::SetupInputs { names } => {
                    let mut types: Vec<String> =
                        names.iter().map(|n| input_type(n).map_or("NOT_FOUND".to_string(), |t| t.name().to_string())).collect();
                    let mut id = 0u8;
                    if let Ok(mut s) = state.lock() {
                        for (n, t) in names.iter().zip(types.iter_mut()) {
                            if t != "NOT_FOUND" && s.input_owner.get(n).is_some_and(|&o| o != conn) {
                                *t = "IN_USE".into();
                            }
                        }
                        if next_recipe <= RECIPES_MAX && !names.is_empty() && types.iter().all(|t| t != "NOT_FOUND" && t != "IN_USE") {
                            id = next_recipe as u8;
                            next_recipe += 1;
                            for n in &names {
                                s.input_owner.insert(n.clone(), conn);
                            }
                        }
                    }
                    if let Ok(r) = Recipe::from_answer(&names, id, &types) {
                        inputs.insert(id, r);
                    }
                    send(Packet::SetupAnswer { setup: kind::SETUP_INPUTS, recipe_id: id, types })
                }
                Packet::Start => {
                    let accepted = state
                        .lock()
                        .map(|mut s| match s.conns.iter_mut().find(|c| c.id == conn) {
                            Some(c) if c.output.is_some() || !inputs.is_empty() => {
                                c.started = true;
                                true
                            }
                            _ => false,
                        })
                        .unwrap_or(false);
                    send(Packet::Accepted { of: kind::START, accepted })
                }
                Packet::Pause => {
                    if let Ok(mut s) = state.lock()
                        && let Some(c) = s.conns.iter_mut().find(|c| c.id == conn)
                    {
                        c.started = false;
                    }
                    send(Packet::Accepted { of: kind::PAUSE, accepted: true })
                }
                Packet::Data { recipe_id, payload } => match inputs.get(&recipe_id) {
                    Some(r) => match r.unpack(&payload) {
                        Ok(values) => {
                            if let Ok(mut s) = state.lock() {
                                for (n, v) in r.names.iter().zip(values) {
                                    set_input(&mut s, n, v);
                                }
                            }
                            true
                        }
                        Err(e) => text(&e.to_string(), rtde::level::ERROR),
                    },
                    None => {
                        text(&format!("a data package of recipe {recipe_id}, which is no input recipe of this client"), rtde::level::ERROR)
                    }
                },
                Packet::ProtocolVersionAccepted { .. }
                | Packet::ControllerVersion { .. }
                | Packet::SetupAnswer { .. }
                | Packet::Accepted { .. } => text("a controller's answer sent to the controller", rtde::level::ERROR),
            };
            if !ok {
                break 'conn;
            }
        }
    }
    if let Ok(mut s) = state.lock() {
        s.conns.retain(|c| c.id != conn);
        s.input_owner.retain(|_, o| *o != conn);
    }
}

/// Writes input `name` (checked by [`input_type`]) from a client's data package.
fn set_input(s: &mut State, name: &str, v: Value) {
    let register = |prefix: &str| name.strip_prefix(prefix).and_then(|n| n.parse::<usize>().ok()).filter(|&n| n < REGISTERS);
    match v {
        Value::Int32(x) => {
            if let Some(n) = register("input_int_register_") {
                s.in_int[n] = x;
            }
        }
        Value::Double(x) => {
            if let Some(n) = register("input_double_register_") {
                s.in_double[n] = x;
            }
        }
        // The speed slider and the I/O are taken and not modelled.
        _ => {}
    }
}

/// Starts a speedj program (the robot must be RUNNING in NORMAL mode, as a
/// controller requires); its status register says RUNNING from its first line.
fn start_program(s: &mut State, p: SpeedjProgram) -> bool {
    if s.robot_mode != RobotMode::Running || !s.safety_mode.allows_motion() {
        let (rm, sm) = (s.robot_mode.name(), s.safety_mode.name());
        s.note(format!("cannot start the program: robot mode {rm}, safety mode {sm}"));
        return false;
    }
    let b = script::REGISTER_BASE as usize;
    s.out_int[b] = script::status::RUNNING;
    s.program = Some(Program::Speedj { p, last: s.in_int[b], stale: 0 });
    s.loaded = Some(p);
    s.note(format!("started the speedj program (watchdog {} cycles, a = {} rad/s^2)", p.watchdog_cycles, p.acceleration));
    true
}

/// One dashboard connection: a greeting, then one answer line per command line.
fn serve_dashboard(stream: TcpStream, state: &Arc<Mutex<State>>, stop: &AtomicBool) {
    let Ok(mut w) = stream.try_clone() else { return };
    let _ = w.set_write_timeout(Some(Duration::from_millis(200)));
    if w.write_all(b"Connected: Universal Robots Dashboard Server\n").is_err() {
        return;
    }
    let mut r = BufReader::new(stream);
    let mut line = String::new();
    while !stop.load(Ordering::Relaxed) {
        line.clear();
        match r.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                // A line cut by the timeout stays in `line`; wait for the rest.
                continue;
            }
            Err(_) => return,
        }
        let cmd = line.trim().to_string();
        if cmd.is_empty() {
            continue;
        }
        let Ok(mut s) = state.lock() else { return };
        let answer = match cmd.as_str() {
            "power on" => {
                if s.robot_mode == RobotMode::PowerOff {
                    s.robot_mode = RobotMode::Idle;
                }
                "Powering on".to_string()
            }
            "power off" => {
                s.robot_mode = RobotMode::PowerOff;
                s.program = None;
                "Powering off".to_string()
            }
            "brake release" => {
                if s.robot_mode == RobotMode::Idle {
                    s.robot_mode = RobotMode::Running;
                }
                "Brake releasing".to_string()
            }
            "play" => {
                let loaded = s.loaded.filter(|_| s.program.is_none());
                match loaded {
                    Some(p) if start_program(&mut s, p) => "Starting program".to_string(),
                    _ => "Failed to execute: play".to_string(),
                }
            }
            "stop" => {
                if s.program.take().is_some() {
                    "Stopped".to_string()
                } else {
                    "Failed to execute: stop".to_string()
                }
            }
            "pause" => "Failed to execute: pause".to_string(),
            "robotmode" => format!("Robotmode: {}", s.robot_mode.name()),
            "safetystatus" => format!("Safetystatus: {}", s.safety_mode.name()),
            "safetymode" => format!("Safetymode: {}", s.safety_mode.name()),
            "programState" => match s.program {
                Some(Program::Speedj { .. }) => "PLAYING ms_speedj".to_string(),
                _ => "STOPPED ms_speedj".to_string(),
            },
            "is in remote control" => s.cfg.remote_control.to_string(),
            "unlock protective stop" => {
                if s.safety_mode == SafetyMode::ProtectiveStop {
                    s.safety_mode = SafetyMode::Normal;
                    s.note("protective stop unlocked".into());
                }
                "Protective stop releasing".to_string()
            }
            "close safety popup" => "closing safety popup".to_string(),
            "PolyscopeVersion" => {
                let (a, b, c, d) = s.cfg.version;
                format!("URSoftware {a}.{b}.{c}.{d} (emulated by moment-servo)")
            }
            "quit" => {
                drop(s);
                let _ = w.write_all(b"Disconnected\n");
                return;
            }
            other => format!("could not understand: '{other}'"),
        };
        drop(s);
        if w.write_all(format!("{answer}\n").as_bytes()).is_err() {
            return;
        }
    }
}

/// One script connection: the program text until the client closes its side
/// (or 2 s pass), then run as the module doc says.
fn serve_script(mut stream: TcpStream, state: &Arc<Mutex<State>>, stop: &AtomicBool) {
    let mut text = Vec::new();
    let until = Instant::now() + Duration::from_secs(2);
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) && Instant::now() < until && text.len() < 1 << 20 {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => text.extend_from_slice(&buf[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
    }
    let text = String::from_utf8_lossy(&text).into_owned();
    if text.trim().is_empty() {
        return;
    }
    let Ok(mut s) = state.lock() else { return };
    if let Some(p) = SpeedjProgram::parse(&text) {
        start_program(&mut s, p);
    } else if let Some(decel) = text.lines().find_map(|l| l.trim().strip_prefix("stopj(")?.strip_suffix(')')?.trim().parse::<f64>().ok()) {
        if s.program.is_some() {
            s.note(format!("stopj({decel}): the running program is replaced"));
        }
        s.program = Some(Program::Stop { decel: decel.max(0.1) });
    } else {
        s.program = None;
        let lines = text.lines().count();
        s.note(format!("runs only moment-servo's speedj and stop programs; stopped the running program and ignored one of {lines} lines"));
    }
}

/// A running emulated UR cell: the controller, the simulator's camera, and
/// the world they share. Dropping it stops both.
pub struct UrServe {
    pub ur: UrEmulatorHandle,
    pub camera: super::camera::SimCameraHandle,
    pub world: Arc<Mutex<SimWorld>>,
}

/// Errors of [`serve_ur`].
#[derive(Debug, thiserror::Error)]
pub enum UrServeError {
    #[error(transparent)]
    Sim(#[from] moment_servo_sim::world::SimError),
    #[error(transparent)]
    Emulator(#[from] UrEmulatorError),
    #[error("the sim camera: {0}")]
    Camera(#[from] moment_servo_arm::CameraError),
    #[error("the sim camera's renderer: {0}")]
    Render(#[from] moment_servo_sim::render::RenderError),
}

/// Serves `scene` (its arm at its initial configuration) behind the
/// emulated UR of `cfg`, and the simulator's camera at `camera_bind`:
/// through the scene's camera model, or with `ideal_camera` the ideal one
/// (the CPU rasterizer at `supersample`).
pub fn serve_ur(
    scene: &moment_servo_workbench::scene::Scene,
    cfg: &UrEmulatorConfig,
    camera_bind: SocketAddr,
    supersample: u32,
    ideal_camera: bool,
) -> Result<UrServe, UrServeError> {
    use moment_servo_vision::sensor::CameraModel;
    use moment_servo_workbench::resolve::{self, Imaging};
    let mut world = SimWorld::for_scene(scene, moment_servo_sim::world::SimConfig::default())?;
    if cfg.start == super::Start::Desired {
        world.set_configuration(&scene.desired.q)?;
    }
    let world = Arc::new(Mutex::new(world));
    let timing = super::camera::CameraTiming::default();
    let span = timing.latency + timing.jitter + Duration::from_secs(1);
    let history = Arc::new(Mutex::new(super::camera::PoseHistory::new(span)));
    if let Ok(w) = world.lock()
        && let Ok(mut h) = history.lock()
    {
        h.push(Instant::now(), w.c_t_o());
    }
    let ur = spawn_ur_emulator(world.clone(), history.clone(), cfg.clone())?;
    // The scene's camera model, as serve-sim's camera images it.
    let imaging = match resolve::camera_model(scene, Imaging::Cpu, ideal_camera) {
        CameraModel::Realistic(m) => super::camera::SimImaging::Realistic(Box::new(moment_servo_sim::render::RealisticCamera::new(
            scene.camera,
            m,
            scene.period_s,
            &scene.target,
        )?)),
        CameraModel::Ideal => super::camera::SimImaging::Ideal(Box::new(super::camera::sim_camera_renderer(scene.camera, supersample)?)),
    };
    let camera = super::camera::spawn_sim_camera(world.clone(), history, scene.target.clone(), imaging, timing, camera_bind)?;
    Ok(UrServe { ur, camera, world })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// UR's names and types, as its RTDE guide lists them.
    #[test]
    fn outputs_and_inputs_have_urs_types() {
        use RtdeType::*;
        for (name, t) in [
            ("timestamp", Some(Double)),
            ("actual_q", Some(Vector6d)),
            ("actual_TCP_pose", Some(Vector6d)),
            ("robot_mode", Some(Int32)),
            ("joint_mode", Some(Vector6Int32)),
            ("actual_digital_input_bits", Some(Uint64)),
            ("runtime_state", Some(Uint32)),
            ("actual_tool_accelerometer", Some(Vector3d)),
            ("output_int_register_47", Some(Int32)),
            ("output_int_register_48", None),
            ("output_double_register_24", Some(Double)),
            ("output_bit_register_64", Some(Bool)),
            ("output_bit_register_63", None),
            ("input_int_register_24", Some(Int32)),
            ("actual_qq", None),
        ] {
            assert_eq!(output_type(name), t, "{name}");
        }
        assert_eq!(input_type("input_double_register_29"), Some(Double));
        assert_eq!(input_type("speed_slider_fraction"), Some(Double));
        assert_eq!(input_type("actual_q"), None);
    }
}
