//! Any [`Arm`] as the loop's [`Plant`]: the camera twist becomes joint
//! velocities by the same checked IK as the simulated arm
//! ([`moment_servo_core::servo::joint_velocity_for`]) on the f64 model of the arm's URDF,
//! is sent with a validity of two control periods, and the plant then waits
//! out the period on the host clock, so the loop runs at its period whatever
//! its compute time. Poses are the forward kinematics of the measured joints
//! (with the target where the scene says it is): on hardware they are what
//! the logs call truth, as good as the cell's calibration.

use crate::{Arm, ArmError, ArmState};
use moment_servo_core::robot::{IkOptions, Robot};
use moment_servo_core::servo::joint_velocity_for;
use moment_servo_core::servo::{Plant, PlantError};
use nalgebra::{DVector, Isometry3, Vector6};
use std::time::{Duration, Instant};

pub struct ArmPlant {
    arm: Box<dyn Arm>,
    pub robot: Robot,
    pub ik: IkOptions,
    /// The robot base in the world, and the target in the world.
    w_t_b: Isometry3<f64>,
    w_t_o: Isometry3<f64>,
    state: ArmState,
    /// When the current control period ends.
    period_end: Option<Instant>,
}

fn plant_err(e: ArmError) -> PlantError {
    PlantError::Other(format!("arm: {e}"))
}

impl ArmPlant {
    /// Reads the arm's first state and checks its joint count against the model.
    pub fn new(mut arm: Box<dyn Arm>, robot: Robot, w_t_b: Isometry3<f64>, w_t_o: Isometry3<f64>) -> Result<Self, ArmError> {
        let state = arm.state()?;
        if state.joint_count() != robot.dof() {
            return Err(ArmError::JointCount { expected: robot.dof(), found: state.joint_count() });
        }
        Ok(Self { arm, robot, ik: IkOptions::default(), w_t_b, w_t_o, state, period_end: None })
    }

    /// The arm's link report ([`Arm::link_report`]).
    pub fn link_report(&self) -> Option<String> {
        self.arm.link_report()
    }

    /// The latest state read.
    pub fn state(&self) -> &ArmState {
        &self.state
    }

    fn q(&self) -> DVector<f64> {
        DVector::from_column_slice(&self.state.q_rad)
    }
}

impl Plant for ArmPlant {
    fn c_t_o(&self) -> Isometry3<f64> {
        self.b_t_c().inverse() * self.w_t_o
    }

    fn b_t_c(&self) -> Isometry3<f64> {
        self.w_t_b * self.robot.fk(&self.q())
    }

    fn joints(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        Some((self.state.q_rad.clone(), self.state.qd_rad_s.clone()))
    }

    fn apply(&mut self, u: &Vector6<f64>, dt_s: f64) -> Result<(), PlantError> {
        self.state = self.arm.state().map_err(plant_err)?;
        if !self.state.status.ready() {
            return Err(PlantError::Other(format!("arm: not ready to move ({})", self.state.status)));
        }
        let qd = joint_velocity_for(&self.robot, self.ik, &self.q(), u, dt_s)?;
        let dt = Duration::from_secs_f64(dt_s);
        self.arm.command_joint_velocity(qd.as_slice(), 2 * dt).map_err(plant_err)?;
        let end = self.period_end.map_or(Instant::now(), |e| e.max(Instant::now())) + dt;
        std::thread::sleep(end.saturating_duration_since(Instant::now()));
        self.period_end = Some(end);
        self.state = self.arm.state().map_err(plant_err)?;
        Ok(())
    }

    fn stop(&mut self) {
        // The arm ramps to zero at its own deceleration limit; if the link is
        // gone its watchdog does the same.
        let _ = self.arm.stop();
        if let Ok(s) = self.arm.state() {
            self.state = s;
        }
    }
}
