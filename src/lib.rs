//! moment-servo: the command-line testbed and hardware runner over the
//! workspace's crates.
//!
//! - `moment_servo_core`: the method: moments, invariants, interaction
//!   matrices, the tilt estimator, the law, the robot's kinematics and the
//!   servo loop;
//! - `moment_servo_vision`: frames, segmentation, the lens, the sensor
//!   model and calibration files;
//! - `moment_servo_workbench`: scenes, sweeps, the training grid, training
//!   and evaluation, the data compiled in;
//! - `moment_servo_sim` (feature `sim`, default): the rapier world and the
//!   renderers;
//! - `moment_servo_link`: the wire protocol, the key and the arm-side safety
//!   server;
//! - `moment_servo_arm`: the controller's client (feature `hardware`) and
//!   camera sources.
//!
//! This crate adds what a user runs: [`cli`], the subcommands, [`report`],
//! the files and plots of a run, [`ros2`], the ROS 2 messages, bags and
//! (feature `ros2`) the servo node, and `cell` (feature `sim`), the simulated
//! cell behind the arm's wire protocol that `serve-sim` runs.

#[cfg(feature = "sim")]
pub mod cell;
pub mod cli;
pub mod report;
pub mod ros2;
