//! What the loop moves: a plant takes camera twists and reports the truth the
//! simulation knows (for images, logs and pose errors). The free-flying camera
//! here; the simulated PUMA 260 in the sim crate, a real arm in the arm crate,
//! both turning twists into joint velocities by [`joint_velocity_for`].

use crate::robot::{DiffIk, IkOptions, Robot, RobotError, se3};
use nalgebra::{DVector, Isometry3, Vector6};
use thiserror::Error;

/// Why a plant refused or stopped a motion.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    #[error("joint {joint} would leave its limits ({value:.4} rad outside [{lower:.4}, {upper:.4}])")]
    JointLimit { joint: String, value: f64, lower: f64, upper: f64 },
    #[error("the arm is at a singular configuration (cond = {cond:.3e})")]
    Singular { cond: f64 },
    #[error("the arm touches the {obstacle} (link `{link}`, clearance {clearance_m:.4} m)")]
    Collision { link: String, obstacle: String, clearance_m: f64 },
    #[error("plant failure: {0}")]
    Other(String),
}

/// A plant driven by camera twists.
pub trait Plant {
    /// The target's pose in the camera frame, c_T_o (truth).
    fn c_t_o(&self) -> Isometry3<f64>;
    /// The camera's pose in the plant's fixed frame (truth): the world frame
    /// for the arm plants (w_T_b b_T_c), the free camera's own reference
    /// frame for [`FreeCamera`]. The logs' cam_* columns and the camera-path
    /// plots are in this frame.
    fn b_t_c(&self) -> Isometry3<f64>;
    /// Joint positions and velocities, if the plant has joints.
    fn joints(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        None
    }
    /// The smallest distance, metres, from the arm's moving links to the
    /// table and the target card ([`PlantError::Collision`] at 0), if the
    /// plant knows it: the simulated arm does; the free camera and a real
    /// arm do not.
    fn clearance_m(&self) -> Option<f64> {
        None
    }
    /// Applies the camera twist u = [v; w] (camera frame) for `dt_s` seconds.
    fn apply(&mut self, u: &Vector6<f64>, dt_s: f64) -> Result<(), PlantError>;
    /// Commands zero velocity (end of run, or a safe stop).
    fn stop(&mut self);
    /// A plant that moves in real time (a real arm): its clock, seconds
    /// since an origin of its own. The loop then stamps each step with this
    /// clock (t_k = clock at the step's start - clock at the run's start)
    /// instead of counting periods (t_k = k T), so that its time, and the
    /// velocity it commands, are those the arm integrates whatever each step
    /// took. `None` (the default): the plant's time is the loop's count of
    /// periods (the simulations, whose time is simulated).
    fn clock_s(&self) -> Option<f64> {
        None
    }
    /// What the last [`Plant::apply`] measured of its command: when it was
    /// handed to the arm and whether that was after the step's deadline.
    /// `None` (the default) for a plant with no real clock.
    fn last_command(&self) -> Option<CommandTiming> {
        None
    }
}

/// When a command left, on a plant with a real clock ([`Plant::last_command`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandTiming {
    /// The moment the command was handed to the arm's link.
    pub sent: std::time::Instant,
    /// The command left after its step's slot had ended: the step took longer
    /// than the period, and the slots it overran were skipped.
    pub deadline_missed: bool,
}

/// A camera that moves exactly as commanded (ViSP's free-flying camera): the
/// reference plant for testing the control law alone.
#[derive(Debug, Clone)]
pub struct FreeCamera {
    pub b_t_c: Isometry3<f64>,
    pub b_t_o: Isometry3<f64>,
}

impl Plant for FreeCamera {
    fn c_t_o(&self) -> Isometry3<f64> {
        self.b_t_c.inverse() * self.b_t_o
    }
    fn b_t_c(&self) -> Isometry3<f64> {
        self.b_t_c
    }
    fn apply(&mut self, u: &Vector6<f64>, dt_s: f64) -> Result<(), PlantError> {
        if !u.iter().all(|x| x.is_finite()) {
            return Err(PlantError::Other("non-finite twist".into()));
        }
        self.b_t_c *= se3::exp(&(u * dt_s));
        Ok(())
    }
    fn stop(&mut self) {}
}

/// The joint velocities that move the camera (at joints `q`) by the twist `u`
/// for `dt_s`: the checked damped least squares IK first, where a joint that
/// would leave its range stops the run (a joint limit is a failure of the
/// method, not something to hide); a velocity limit alone scales the twist
/// down and keeps its direction. Shared by the simulated arm and the
/// hardware plant, so both turn a twist into the same command.
pub fn joint_velocity_for(robot: &Robot, ik: IkOptions, q: &DVector<f64>, u: &Vector6<f64>, dt_s: f64) -> Result<DVector<f64>, PlantError> {
    let ik = DiffIk { robot, options: ik };
    let sol = match ik.solve(q, u, dt_s) {
        Ok(s) => s,
        Err(RobotError::VelocityLimit { .. }) => ik.solve_clamped(q, u, dt_s).map_err(|e| PlantError::Other(e.to_string()))?,
        Err(RobotError::PositionLimit { joint, value, lower, upper }) => {
            return Err(PlantError::JointLimit { joint, value, lower, upper });
        }
        Err(e) => return Err(PlantError::Other(e.to_string())),
    };
    Ok(sol.qd)
}
