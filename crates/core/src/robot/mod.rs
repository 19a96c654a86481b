//! The arm: URDF loading (urdf-rs) and validation, f64 forward kinematics and
//! geometric Jacobians of the camera frame, and damped least squares
//! differential inverse kinematics within joint limits.
//!
//! Frames: b the robot base (the URDF root link), e the flange, c the camera
//! (the chain's tip link). Joint vectors are `DVector<f64>` in the order of
//! [`Robot::joint_names`], radians. Twists are `Vector6<f64>` [v; w] in the
//! interaction matrices' column order; each function says its frame:
//! [`Robot::jacobian_base`] gives [b_v; b_w] (base frame), [`Robot::jacobian_tip`]
//! gives [c_v; c_w] (camera frame, what visual servoing commands).
//!
//! ```
//! use moment_servo_core::robot::{puma260_urdf_path, DiffIk, Robot};
//! use nalgebra::{DVector, Vector6};
//! let robot = Robot::from_urdf_file(&puma260_urdf_path(), "camera").unwrap();
//! let q = DVector::from_vec(vec![0.2, 0.5, -0.9, -0.3, 1.2, -0.4]);
//! // 1 cm/s along the optical axis, expressed in the camera frame.
//! let twist = Vector6::new(0.0, 0.0, 0.01, 0.0, 0.0, 0.0);
//! let step = DiffIk::new(&robot).solve(&q, &twist, 0.05).unwrap();
//! let (_, c_j) = robot.jacobian_tip(&q);
//! approx::assert_relative_eq!(c_j * &step.qd, DVector::from_column_slice(twist.as_slice()), epsilon = 1e-4);
//! ```

mod ik;
mod kinematics;
mod model;
pub mod se3;

pub use ik::{DiffIk, IkOptions, IkSolution, PoseIkOptions};
pub use kinematics::Robot;
pub use model::{Joint, JointKind, JointLimits, Link, RobotModel};

use std::path::PathBuf;
use thiserror::Error;

/// The shipped PUMA 260 model, robots/puma260.urdf.
pub fn puma260_urdf_path() -> PathBuf {
    crate::data_dir().join("robots/puma260.urdf")
}

/// The shipped UR5e model, robots/ur5e.urdf (UR's DH table; the flange is
/// the controller's default TCP).
pub fn ur5e_urdf_path() -> PathBuf {
    crate::data_dir().join("robots/ur5e.urdf")
}

/// The shipped FR3 model, robots/fr3.urdf (Franka's DH table, Craig's
/// convention; the flange is FCI's O_T_EE with no end effector set).
pub fn fr3_urdf_path() -> PathBuf {
    crate::data_dir().join("robots/fr3.urdf")
}

/// Errors of robot models, kinematics and inverse kinematics.
#[derive(Debug, Error)]
pub enum RobotError {
    #[error("cannot read URDF {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("URDF {path} is malformed: {message}")]
    Malformed { path: String, message: String },
    #[error("URDF {path} has no link")]
    NoLinks { path: String },
    #[error("URDF {path}: two {kind}s are called `{name}`")]
    Duplicate { path: String, kind: &'static str, name: String },
    #[error("URDF {path}: joint `{joint}` field `{field}` names link `{link}`, which does not exist")]
    MissingLink { path: String, joint: String, field: &'static str, link: String },
    #[error("URDF {path}: joint `{joint}` closes a kinematic loop at link `{link}` (a URDF must be a tree)")]
    Loop { path: String, joint: String, link: String },
    #[error("URDF {path}: links {links:?} have no parent joint; a tree has exactly one root, so a joint is missing")]
    Disconnected { path: String, links: Vec<String> },
    #[error("URDF {path}: {element} field `{field}` must be {expected}, got {value}")]
    BadValue { path: String, element: String, field: &'static str, value: f64, expected: &'static str },
    #[error("URDF {path}: joint `{joint}` is {joint_type}; only fixed, revolute and continuous joints are supported")]
    UnsupportedJoint { path: String, joint: String, joint_type: &'static str },
    #[error("URDF {path}: no link `{link}` to end the chain at")]
    MissingTipLink { path: String, link: String },
    #[error("URDF {path}: movable joint `{joint}` is not on the chain to `{tip}`")]
    OffChainJoint { path: String, joint: String, tip: String },
    #[error("expected {expected} joint values, got {got}")]
    WrongDof { expected: usize, got: usize },
    #[error("joint `{joint}` value is not finite: {value}")]
    NonFinite { joint: String, value: f64 },
    #[error("twist entry {index} is not finite: {value}")]
    BadTwist { index: usize, value: f64 },
    #[error("control period must be finite and > 0 s, got {dt_s}")]
    BadPeriod { dt_s: f64 },
    #[error("joint `{joint}` at {value:.6} rad is outside its range [{lower:.6}, {upper:.6}]")]
    PositionLimit { joint: String, value: f64, lower: f64, upper: f64 },
    #[error("joint `{joint}` would move at {value:.4} rad/s, over its limit {limit:.4} rad/s")]
    VelocityLimit { joint: String, value: f64, limit: f64 },
    #[error("pose unreachable within the joint limits: {position_error_m:.3e} m and {rotation_error_rad:.3e} rad remain")]
    Unreachable { position_error_m: f64, rotation_error_rad: f64 },
}
