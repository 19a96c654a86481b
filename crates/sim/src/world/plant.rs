//! The simulated PUMA 260 as a servo plant: a camera twist becomes joint
//! velocities through damped least squares IK on the f64 model, held on the
//! rapier motors for one control period; everything reported back is read
//! from rapier's joint state.

use super::SimWorld;
use moment_servo_core::robot::IkOptions;
use moment_servo_core::servo::{Plant, PlantError, joint_velocity_for};
use nalgebra::{DVector, Isometry3, Vector6};

/// The arm in the loop. Camera path and pose are in the world frame.
pub struct RobotPlant {
    pub sim: SimWorld,
    pub ik: IkOptions,
}

impl RobotPlant {
    pub fn new(sim: SimWorld) -> Self {
        Self { sim, ik: IkOptions::default() }
    }
}

impl Plant for RobotPlant {
    fn c_t_o(&self) -> Isometry3<f64> {
        self.sim.c_t_o()
    }

    fn b_t_c(&self) -> Isometry3<f64> {
        self.sim.w_t_c()
    }

    fn joints(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let s = self.sim.joint_state();
        Some((s.q.iter().copied().collect(), s.qd.iter().copied().collect()))
    }

    fn clearance_m(&self) -> Option<f64> {
        self.sim.clearance().map(|c| c.distance_m)
    }

    /// Holds the joint velocities of `u` for one control period; a period
    /// that ends with a moving link touching the table or the card
    /// ([`SimWorld::clearance`] = 0) is a [`PlantError::Collision`].
    fn apply(&mut self, u: &Vector6<f64>, dt_s: f64) -> Result<(), PlantError> {
        let q = self.sim.joint_state().q;
        let qd = joint_velocity_for(&self.sim.robot, self.ik, &q, u, dt_s)?;
        self.sim.step_control_period(&qd).map_err(|e| PlantError::Other(e.to_string()))?;
        match self.sim.clearance() {
            Some(c) if c.distance_m <= 0.0 => {
                Err(PlantError::Collision { link: c.link, obstacle: c.obstacle.to_string(), clearance_m: c.distance_m })
            }
            _ => Ok(()),
        }
    }

    fn stop(&mut self) {
        let n = self.sim.robot.dof();
        // Zero velocity is always within limits; a failure here leaves the
        // last command unheld at the next period anyway.
        let _ = self.sim.step_control_period(&DVector::zeros(n));
    }
}
