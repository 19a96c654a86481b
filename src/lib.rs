//! moment-servo: the command-line testbed and hardware runner over the
//! workspace's layers.
//!
//! - `moment_servo_core`: moments, invariants, interaction matrices, the tilt
//!   estimator, the law, the robot's kinematics and the servo loop;
//! - `moment_servo_sim` (feature `sim`, default): the rapier world and the
//!   renderers;
//! - `moment_servo_arm`: the wire protocol, the arm-side safety server, the
//!   controller's client (feature `hardware`) and camera sources.
//!
//! This crate adds what a user runs: [`cli`], the subcommands, and
//! [`report`], the files and plots of a run.

pub mod cli;
pub mod report;
