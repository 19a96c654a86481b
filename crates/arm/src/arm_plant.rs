//! Any [`Arm`] as the loop's [`Plant`]: the camera twist becomes joint
//! velocities by the same checked IK as the simulated arm
//! ([`moment_servo_core::servo::joint_velocity_for`]) on the f64 model of the arm's URDF,
//! and is sent at once. Poses are the forward kinematics of the measured joints
//! (with the target where the scene says it is): on hardware they are what
//! the logs call truth, as good as the cell's calibration.
//!
//! **The clock.** The plant keeps a fixed grid of periods on the host's
//! monotonic clock, t_n = t_0 + n T, from the loop's first step. The step
//! that starts at t_n owns the slot [t_n, t_n + T): its command must leave
//! before t_n + T, its deadline. It then waits for the next slot. A step
//! whose work overran its slot misses its deadline: the slots it overran
//! are skipped (the next step starts at the first t_m after the command
//! left) and it is counted ([`ArmPlant::deadline_misses`]), never made up
//! for by a shorter wait. The loop stamps each step with this clock
//! ([`Plant::clock_s`]), so a twist is a velocity held for the time it
//! really applies, and the path does not depend on how long a step took.
//!
//! Each command is valid until the next one is due: to the next slot, plus
//! the work this step took, plus a period of margin (2 T for a step on
//! time), at most 4 T; a loop that stalls longer stops the arm.

use crate::{Arm, ArmError, ArmState};
use moment_servo_core::robot::{IkOptions, Robot};
use moment_servo_core::servo::joint_velocity_for;
use moment_servo_core::servo::plant::CommandTiming;
use moment_servo_core::servo::{Plant, PlantError};
use nalgebra::{DVector, Isometry3, Vector6};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub struct ArmPlant {
    arm: Box<dyn Arm>,
    pub robot: Robot,
    pub ik: IkOptions,
    /// The robot base in the world, and the target in the world.
    w_t_b: Isometry3<f64>,
    w_t_o: Isometry3<f64>,
    state: ArmState,
    /// The origin of the plant's clock and of its grid of slots: the loop's
    /// first look at the clock (or its first command).
    origin: OnceLock<Instant>,
    /// The start of the current step's slot.
    slot_start: Option<Instant>,
    last_command: Option<CommandTiming>,
    /// Commands that left after their deadline.
    pub deadline_misses: u64,
}

/// The longest validity of a command, in periods.
const MAX_VALIDITY_PERIODS: u32 = 4;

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
        Ok(Self {
            arm,
            robot,
            ik: IkOptions::default(),
            w_t_b,
            w_t_o,
            state,
            origin: OnceLock::new(),
            slot_start: None,
            last_command: None,
            deadline_misses: 0,
        })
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

    fn origin(&self) -> Instant {
        *self.origin.get_or_init(Instant::now)
    }
}

/// The schedule of a command sent at `now` by the step whose slot began at
/// `slot_start`, for the period `t`: whether it missed its deadline
/// (now > slot_start + T), the start of the next step's slot (the first
/// slot_start + n T, n >= 1, not before `now`), and its validity: until the
/// next slot, plus this step's work (now - slot_start), plus T, within
/// [2 T, 4 T] (2 T for a step on time).
pub fn schedule(slot_start: Instant, now: Instant, t: Duration) -> (bool, Instant, Duration) {
    let work = now.saturating_duration_since(slot_start);
    let missed = work > t;
    let n = if missed { work.as_nanos().div_ceil(t.as_nanos().max(1)) as u32 } else { 1 };
    let next = slot_start + t * n.max(1);
    let validity = (next.saturating_duration_since(now) + work + t).clamp(2 * t, MAX_VALIDITY_PERIODS * t);
    (missed, next, validity)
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
        let slot_start = self.slot_start.unwrap_or_else(|| self.origin());
        let (missed, next, validity) = schedule(slot_start, Instant::now(), dt);
        self.arm.command_joint_velocity(qd.as_slice(), validity).map_err(plant_err)?;
        self.last_command = Some(CommandTiming { sent: Instant::now(), deadline_missed: missed });
        self.deadline_misses += u64::from(missed);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        self.slot_start = Some(next);
        self.state = self.arm.state().map_err(plant_err)?;
        Ok(())
    }

    fn clock_s(&self) -> Option<f64> {
        Some(self.origin().elapsed().as_secs_f64())
    }

    fn last_command(&self) -> Option<CommandTiming> {
        self.last_command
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

#[cfg(test)]
mod tests {
    use super::schedule;
    use std::time::{Duration, Instant};

    #[test]
    fn a_step_on_time_waits_for_its_slot_and_a_late_one_skips_the_slots_it_overran() {
        let (t0, t) = (Instant::now(), Duration::from_millis(50));
        let ms = Duration::from_millis;
        // 20 ms of work: on time, the next slot at 50 ms, valid for 2 T.
        assert_eq!(schedule(t0, t0 + ms(20), t), (false, t0 + ms(50), ms(100)));
        // Exactly at the deadline: still on time.
        assert_eq!(schedule(t0, t0 + ms(50), t), (false, t0 + ms(50), ms(100)));
        // 80 ms: missed, the slot at 50 ms skipped, the next at 100 ms; valid
        // to it (20 ms), plus the work (80), plus T: 150 ms.
        assert_eq!(schedule(t0, t0 + ms(80), t), (true, t0 + ms(100), ms(150)));
        // 190 ms: the next at 200 ms, the validity capped at 4 T.
        assert_eq!(schedule(t0, t0 + ms(190), t), (true, t0 + ms(200), ms(200)));
    }
}
