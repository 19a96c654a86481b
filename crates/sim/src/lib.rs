//! moment-servo-sim: the simulated cell of moment-servo.
//!
//! - [`world`]: the rapier world (the PUMA 260 from its URDF, the table and
//!   the target card) and the arm as the loop's [`moment_servo_core::servo::Plant`];
//! - [`render`]: the camera's images, from wgpu or its CPU twin, as a
//!   [`moment_servo_core::source::MomentSource`];
//! - [`serve`]: the simulated cell behind the real arm's interfaces (the arm
//!   server of `moment_servo_arm` over a rapier joint driver, and a TCP camera).

pub mod render;
pub mod serve;
pub mod world;
