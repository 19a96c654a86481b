//! Universal Robots e-Series arms (the UR5e and its kin) behind the arm
//! server: a native RTDE client ([`rtde`], protocol version 2), the URScript
//! program that turns RTDE input registers into `speedj` motion with its own
//! watchdog ([`script`]), a dashboard client ([`dashboard`]: power, brakes,
//! play and stop, robot and safety mode), and [`driver::UrDriver`], the
//! [`crate::driver::JointDriver`] over the three. The arm server's
//! supervisor, key and limits still own safety; the driver reports how the
//! controller failed.
//!
//! The byte layouts are UR's (the RTDE guide, the dashboard server's and
//! URScript's manuals); `serve-sim --emulate ur` puts the simulator behind
//! the same ports, and a test holds it to SDU's `ur_rtde` client.

pub mod dashboard;
pub mod driver;
pub mod rtde;
pub mod script;
