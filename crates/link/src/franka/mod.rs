//! The Franka Research 3 behind the arm server, over FCI: [`fci`], the byte
//! layouts of server protocol version 10 (sans I/O); [`shaping`], the joint
//! velocity command at 1 kHz from the server's 500 Hz setpoints, within
//! Franka's velocity, acceleration and jerk limits; and
//! [`driver::FrankaDriver`], the [`crate::driver::JointDriver`] over them,
//! with the 1 kHz loop on its own thread.
//!
//! The layouts are those libfranka's research interface declares for
//! version 10; `tools/franka-sim` holds the driver to franka-sim, a MuJoCo
//! FCI server written by others.

pub mod driver;
pub mod fci;
pub mod shaping;
