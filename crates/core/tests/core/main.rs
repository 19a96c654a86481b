//! The core crate's integration tests, one binary (it links no renderer,
//! physics engine or file format beyond the network's): finite differences
//! of the interaction rows and the law, and invariance of the invariants.

#[path = "../common/mod.rs"]
mod common;

mod control_fd;
mod interaction_fd;
mod invariance;
mod servo_clock;
