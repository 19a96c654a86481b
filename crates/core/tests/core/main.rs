//! The core crate's integration tests, one binary (it links no renderer,
//! physics engine or file format beyond the network's): finite differences
//! of the interaction rows and the law, invariance of the invariants, and
//! the robot models against their makers' DH tables and the IK.

#[path = "../common/mod.rs"]
mod common;

mod control_fd;
mod interaction_fd;
mod invariance;
mod robot;
mod servo_clock;
