//! moment-servo-sim: the simulated cell of moment-servo.
//!
//! - [`world`]: the rapier world (the PUMA 260 from its URDF, the table and
//!   the target card) and the arm as the loop's [`moment_servo_core::servo::Plant`];
//! - [`render`]: the camera's images, from wgpu or its CPU twin, and the
//!   realistic camera (the sensor model of `moment_servo_vision::sensor`
//!   rendered, then segmented as a real frame), each a
//!   [`moment_servo_core::source::MomentSource`];
//! - [`assemble`]: one way to assemble a simulated run from a scene, a
//!   method, the imaging and a network.
//!
//! The simulated cell behind the real arm's interfaces (`serve-sim`) is the
//! binary's, so that this crate, which the Python package links, carries no
//! arm link.

pub mod assemble;
pub mod render;
pub mod world;
