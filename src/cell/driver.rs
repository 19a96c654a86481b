//! The rapier simulation as the arm server's joint driver (`serve-sim`): each
//! servo cycle reads rapier's joints and holds the supervisor's output on the
//! simulated motors for one cycle of physics, so the simulated arm moves in
//! step with the server's clock, as a real one would.

use moment_servo_link::driver::{DriverError, JointDriver, JointReading};
use moment_servo_sim::world::SimWorld;
use nalgebra::DVector;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The simulated PUMA 260 behind the arm server. The world is shared with
/// the simulated camera, which images the target at the arm's current pose.
pub struct SimDriver {
    world: Arc<Mutex<SimWorld>>,
    period: Duration,
    steps: usize,
    joints: usize,
}

impl SimDriver {
    /// A driver with the servo `period` (a whole number of the world's
    /// physics steps, at least one).
    pub fn new(world: Arc<Mutex<SimWorld>>, period: Duration) -> Result<Self, DriverError> {
        let (dt, joints) = {
            let w = world.lock().map_err(|_| DriverError::Other("the simulation lock is poisoned".into()))?;
            (w.config.physics_dt_s, w.robot.dof())
        };
        let ratio = period.as_secs_f64() / dt;
        let steps = ratio.round() as usize;
        if steps == 0 || (ratio - steps as f64).abs() > 1e-9 {
            return Err(DriverError::Other(format!("the servo period {period:?} is not a whole number of {dt} s physics steps")));
        }
        Ok(Self { world, period, steps, joints })
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, SimWorld>, DriverError> {
        self.world.lock().map_err(|_| DriverError::Other("the simulation lock is poisoned".into()))
    }
}

impl JointDriver for SimDriver {
    fn joint_count(&self) -> usize {
        self.joints
    }

    fn period(&self) -> Duration {
        self.period
    }

    /// The simulated encoders: always homed (absolute), no e-stop.
    fn read(&mut self) -> Result<JointReading, DriverError> {
        let s = self.lock()?.joint_state();
        Ok(JointReading { q_rad: s.q.iter().copied().collect(), qd_rad_s: s.qd.iter().copied().collect(), homed: true, estop: false })
    }

    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        let steps = self.steps;
        let qd = DVector::from_column_slice(qd_rad_s);
        self.lock()?.hold(&qd, steps).map(|_| ()).map_err(|e| DriverError::Other(e.to_string()))
    }
}
