//! The seam under the arm server: whatever reads the joints and takes joint
//! velocity setpoints. A real PUMA 260 retrofit (a Galil-class motion
//! controller, amplifiers, quadrature encoders), a UR e-Series over RTDE
//! ([`crate::ur::driver::UrDriver`]), the rapier simulation (`serve-sim`),
//! or the [`KinematicDriver`] of the tests.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use thiserror::Error;

/// One reading of the joints and of the hardware inputs the server must see.
#[derive(Debug, Clone, PartialEq)]
pub struct JointReading {
    /// Joint positions, rad.
    pub q_rad: Vec<f64>,
    /// Measured joint velocities, rad/s.
    pub qd_rad_s: Vec<f64>,
    /// Positions are referenced (index pulses found).
    pub homed: bool,
    /// The e-stop chain is open (the drives are already unpowered by hardware;
    /// the server only reports it and latches a fault).
    pub estop: bool,
}

/// A driver failure; the server latches [`crate::FaultCode::Driver`].
#[derive(Debug, Error)]
pub enum DriverError {
    #[error("driver I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("driver: {0}")]
    Other(String),
}

/// What the arm server drives, once per cycle: `read`, then `write_velocity`.
///
/// The server owns the clock: it calls `read` and `write_velocity` once per
/// `period`, from its own thread, and never blocks on the network in between.
/// Implementations must not block longer than a small part of the period.
pub trait JointDriver: Send {
    /// Number of joints.
    fn joint_count(&self) -> usize;

    /// The servo period the driver is built for (2-4 ms for 250-500 Hz).
    fn period(&self) -> Duration;

    /// Reads the joints and the hardware inputs.
    fn read(&mut self) -> Result<JointReading, DriverError>;

    /// Sets the joint velocities for the next period, rad/s. The server has
    /// already applied every limit; the driver applies them again if it can.
    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError>;

    /// Starts homing. Must not block: a real index search moves the arm over many
    /// cycles and reports completion through [`JointReading::homed`]. The
    /// default is for drivers with absolute positions, which are always homed.
    fn home(&mut self) -> Result<(), DriverError> {
        Ok(())
    }
}

/// An e-stop input shared with a [`KinematicDriver`], for tests: `press` opens
/// the chain, `release` closes it.
#[derive(Debug, Clone, Default)]
pub struct EStopInput(Arc<AtomicBool>);

impl EStopInput {
    pub fn press(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    pub fn release(&self) {
        self.0.store(false, Ordering::SeqCst);
    }
    pub fn is_pressed(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Ideal joints with a first-order velocity lag: per call of `write_velocity`,
/// qd += (qd_cmd - qd) (1 - exp(-dt / tau)), then q += qd dt, with dt the
/// nominal period. Integrating by the nominal period (not the wall clock) makes
/// the driver's motion a function of the command sequence alone, so tests can
/// check decelerations exactly; the server counts late cycles separately.
#[derive(Debug, Clone)]
pub struct KinematicDriver {
    q_rad: Vec<f64>,
    qd_rad_s: Vec<f64>,
    period: Duration,
    tau_s: f64,
    homed: bool,
    estop: EStopInput,
}

impl KinematicDriver {
    /// `n` joints at `q0_rad`, at rest, not homed (as an arm with incremental
    /// encoders powers up); `tau_s` = 0 follows the command exactly.
    pub fn new(q0_rad: Vec<f64>, period: Duration, tau_s: f64) -> Self {
        let n = q0_rad.len();
        KinematicDriver { q_rad: q0_rad, qd_rad_s: vec![0.0; n], period, tau_s: tau_s.max(0.0), homed: false, estop: EStopInput::default() }
    }

    /// The same, already homed.
    pub fn homed(mut self) -> Self {
        self.homed = true;
        self
    }

    /// The e-stop input of this driver.
    pub fn estop_input(&self) -> EStopInput {
        self.estop.clone()
    }
}

impl JointDriver for KinematicDriver {
    fn joint_count(&self) -> usize {
        self.q_rad.len()
    }

    fn period(&self) -> Duration {
        self.period
    }

    fn read(&mut self) -> Result<JointReading, DriverError> {
        Ok(JointReading { q_rad: self.q_rad.clone(), qd_rad_s: self.qd_rad_s.clone(), homed: self.homed, estop: self.estop.is_pressed() })
    }

    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        if qd_rad_s.len() != self.q_rad.len() {
            return Err(DriverError::Other(format!("{} velocities for {} joints", qd_rad_s.len(), self.q_rad.len())));
        }
        let dt = self.period.as_secs_f64();
        let k = if self.tau_s > 0.0 { 1.0 - (-dt / self.tau_s).exp() } else { 1.0 };
        // A pressed e-stop cuts the amplifiers: the joints coast to rest with
        // the lag (a real arm brakes; the sim does not need to be kinder).
        let estop = self.estop.is_pressed();
        for ((q, qd), &cmd) in self.q_rad.iter_mut().zip(self.qd_rad_s.iter_mut()).zip(qd_rad_s) {
            let cmd = if estop { 0.0 } else { cmd };
            *qd += (cmd - *qd) * k;
            *q += *qd * dt;
        }
        Ok(())
    }

    fn home(&mut self) -> Result<(), DriverError> {
        self.homed = true;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinematic_driver_integrates_with_a_first_order_lag() {
        let dt = Duration::from_millis(2);
        let mut d = KinematicDriver::new(vec![0.0, 1.0], dt, 0.01);
        for _ in 0..500 {
            d.write_velocity(&[0.5, -0.5]).unwrap();
        }
        let r = d.read().unwrap();
        // After 1 s = 100 tau the lag is gone; position lags by about v tau.
        assert!((r.qd_rad_s[0] - 0.5).abs() < 1e-12);
        assert!((r.q_rad[0] - (0.5 - 0.5 * 0.01)).abs() < 2e-3, "{}", r.q_rad[0]);
        assert!((r.q_rad[1] - (1.0 - 0.5 + 0.5 * 0.01)).abs() < 2e-3);
        assert!(!r.homed);
        d.home().unwrap();
        assert!(d.read().unwrap().homed);
        assert!(d.write_velocity(&[0.0]).is_err());
    }

    #[test]
    fn pressed_estop_coasts_to_rest() {
        let mut d = KinematicDriver::new(vec![0.0], Duration::from_millis(2), 0.0).homed();
        d.write_velocity(&[1.0]).unwrap();
        d.estop_input().press();
        assert!(d.read().unwrap().estop);
        d.write_velocity(&[1.0]).unwrap();
        assert_eq!(d.read().unwrap().qd_rad_s[0], 0.0);
    }
}
