//! The rapier simulation as the arm server's joint driver (`serve-sim`): each
//! servo cycle reads rapier's joints and holds the supervisor's output on the
//! simulated motors for one cycle of physics, so the simulated arm moves in
//! step with the server's clock, as a real one would. Each cycle it also
//! records the camera's pose, with the time, for the simulated camera.

use super::camera::PoseHistory;
use moment_servo_link::driver::{DriverError, JointDriver, JointReading};
use moment_servo_sim::world::SimWorld;
use nalgebra::DVector;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The simulated PUMA 260 behind the arm server. The world is shared with
/// the simulated camera, which images the target at the arm's current pose.
pub struct SimDriver {
    world: Arc<Mutex<SimWorld>>,
    period: Duration,
    steps: usize,
    joints: usize,
    history: Option<Arc<Mutex<PoseHistory>>>,
    /// The simulated e-stop opens this long after the arm first moves.
    estop_after: Option<Duration>,
    moving_since: Option<Instant>,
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
        Ok(Self { world, period, steps, joints, history: None, estop_after: None, moving_since: None })
    }

    /// Records the camera's pose c_T_o after every cycle into `history`,
    /// stamped with the host's clock (and once now, the arm at rest).
    pub fn recording(mut self, history: Arc<Mutex<PoseHistory>>) -> Result<Self, DriverError> {
        let pose = self.lock()?.c_t_o();
        history.lock().map_err(|_| DriverError::Other("the pose history lock is poisoned".into()))?.push(Instant::now(), pose);
        self.history = Some(history);
        Ok(self)
    }

    /// Opens the simulated e-stop chain `after` the first non-zero velocity
    /// the drives are given (a hand on the e-stop button mid-move), for the
    /// tests of what a fault does to a move, a grid or a run.
    pub fn estop_after(mut self, after: Option<Duration>) -> Self {
        self.estop_after = after;
        self
    }

    fn estop(&self) -> bool {
        self.estop_after.zip(self.moving_since).is_some_and(|(d, t)| t.elapsed() >= d)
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

    /// The simulated encoders: always homed (absolute); the e-stop open
    /// once [`SimDriver::estop_after`] has run out.
    fn read(&mut self) -> Result<JointReading, DriverError> {
        let s = self.lock()?.joint_state();
        let estop = self.estop();
        Ok(JointReading { q_rad: s.q.iter().copied().collect(), qd_rad_s: s.qd.iter().copied().collect(), homed: true, estop })
    }

    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        if self.moving_since.is_none() && qd_rad_s.iter().any(|v| *v != 0.0) {
            self.moving_since = Some(Instant::now());
        }
        let steps = self.steps;
        let qd = DVector::from_column_slice(qd_rad_s);
        let mut world = self.lock()?;
        world.hold(&qd, steps).map_err(|e| DriverError::Other(e.to_string()))?;
        if let Some(h) = &self.history {
            let pose = world.c_t_o();
            drop(world);
            h.lock().map_err(|_| DriverError::Other("the pose history lock is poisoned".into()))?.push(Instant::now(), pose);
        }
        Ok(())
    }
}
