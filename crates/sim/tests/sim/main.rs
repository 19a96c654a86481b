//! The sim crate's integration tests, one binary: the arm's kinematics
//! against rapier, joint tracking, the scenes, and the closed loop on the
//! simulated PUMA 260 (every task and method against its golden outcome,
//! the four tasks with the realistic camera against theirs, and the four
//! tasks on the simulated UR5e against theirs).

#[path = "../../../core/tests/common/mod.rs"]
mod common;

mod realistic;
mod robot_kinematics;
mod scenes;
mod servo_golden;
mod servo_golden_fr3;
mod servo_golden_jai;
mod servo_golden_ur5e;
mod servo_tasks;
mod sim_tracking;
