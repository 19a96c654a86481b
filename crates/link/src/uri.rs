//! Joint drivers by URI, so the arm server's program takes its arm as text
//! (`serve-arm --driver ur://192.168.1.10`) and a further arm is one more
//! scheme here:
//!
//! | URI | driver |
//! |---|---|
//! | `ur://HOST[?rtde=P&dashboard=P&script=P]` | [`crate::ur::driver::UrDriver`]: a UR e-Series over RTDE |
//! | `franka://HOST[?speed=F&recover=1&port=P]` | [`crate::franka::driver::FrankaDriver`]: a Franka Research 3 over FCI |
//!
//! A boxed driver is itself a [`JointDriver`], so the server takes either.

use crate::driver::{DriverError, JointDriver, JointReading};
use std::time::Duration;

impl JointDriver for Box<dyn JointDriver> {
    fn joint_count(&self) -> usize {
        (**self).joint_count()
    }
    fn period(&self) -> Duration {
        (**self).period()
    }
    fn read(&mut self) -> Result<JointReading, DriverError> {
        (**self).read()
    }
    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        (**self).write_velocity(qd_rad_s)
    }
    fn home(&mut self) -> Result<(), DriverError> {
        (**self).home()
    }
}

/// The schemes [`scheme`] knows.
pub const SCHEMES: [&str; 2] = ["ur", "franka"];

/// The scheme of a driver URI, if it is one of [`SCHEMES`].
pub fn scheme(uri: &str) -> Option<&'static str> {
    let s = uri.split_once("://")?.0;
    SCHEMES.iter().copied().find(|k| *k == s)
}
