//! A supervised joint-space move of any [`Arm`]: from where the arm stands
//! to a goal configuration, every joint on one time-scaled trapezoid, at a
//! capped fraction of its speed limit, watched every cycle and stopped on
//! the first thing wrong.
//!
//! The path is the straight line in joint space, q_ref(t) = q_0 + s(t) dq
//! with dq = q_goal - q_0 and s a trapezoidal profile from 0 to 1: s'' = A
//! for t_a, s' = V, then s'' = -A for t_a. V and A are the largest the
//! joints allow together, V = min_j v_j / |dq_j| and A = min_j a_j /
//! |dq_j|, so the joint that needs longest sets the time and every joint
//! arrives together. The command is the path's velocity with a
//! proportional correction, qd = s'(t) dq + k_p (q_ref(t) - q), cut to
//! each joint's cap v_j.
//!
//! The move stops, commanding zero velocity, on a fault or an open e-stop
//! reported by the arm, on a disabled arm, on a state that does not come
//! (the link lost), on a tracking error beyond [`MoveLimits::max_tracking_rad`],
//! and when it has not settled within [`MoveLimits::settle`] after the
//! path's end.

use crate::{Arm, ArmError, ArmState};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The caps of a move.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveLimits {
    /// Each joint's speed cap v_j, rad/s (> 0).
    pub velocity_rad_s: Vec<f64>,
    /// Each joint's acceleration cap a_j, rad/s^2 (> 0).
    pub accel_rad_s2: Vec<f64>,
    /// The move has arrived when every joint is this close to the goal, rad.
    pub tolerance_rad: f64,
    /// The move stops when a joint lags its reference by more than this, rad.
    pub max_tracking_rad: f64,
    /// How long after the path's end the arm may take to arrive.
    pub settle: Duration,
    /// The command period (the loop sleeps between commands).
    pub period: Duration,
    /// k_p of the correction, 1/s.
    pub gain_per_s: f64,
}

impl MoveLimits {
    /// `fraction` (0 < f <= 1) of each joint's speed limit `velocity_rad_s`
    /// and of 4 rad/s^2, arriving within 0.05 deg, stopping beyond 3 deg of
    /// lag, settling within 5 s, commanding every 10 ms with k_p = 4 /s.
    pub fn fraction_of(velocity_rad_s: &[f64], fraction: f64) -> Self {
        MoveLimits {
            velocity_rad_s: velocity_rad_s.iter().map(|v| v * fraction).collect(),
            accel_rad_s2: velocity_rad_s.iter().map(|_| 4.0 * fraction).collect(),
            tolerance_rad: 0.05f64.to_radians(),
            max_tracking_rad: 3f64.to_radians(),
            settle: Duration::from_secs(5),
            period: Duration::from_millis(10),
            gain_per_s: 4.0,
        }
    }
}

/// A time-scaled straight line in joint space (the module's doc).
#[derive(Debug, Clone, PartialEq)]
pub struct JointPath {
    pub q0: Vec<f64>,
    pub dq: Vec<f64>,
    /// V, A: the profile's largest s' (1/s) and s'' (1/s^2).
    v: f64,
    a: f64,
    /// t_a: the time spent accelerating (and decelerating), s.
    t_a: f64,
    /// The path's duration T, s.
    pub duration_s: f64,
}

impl JointPath {
    /// The path from `q0` to `goal` under `limits`: a trapezoid when the
    /// profile reaches V (V^2 / A < 1: t_a = V / A, T = 1 / V + V / A), a
    /// triangle otherwise (t_a = sqrt(1 / A), T = 2 t_a).
    pub fn new(q0: &[f64], goal: &[f64], limits: &MoveLimits) -> Result<Self, MoveError> {
        let n = q0.len();
        if goal.len() != n || limits.velocity_rad_s.len() != n || limits.accel_rad_s2.len() != n {
            return Err(MoveError::JointCount { arm: n, goal: goal.len(), limits: limits.velocity_rad_s.len() });
        }
        if let Some(j) = (0..n).find(|&j| !(limits.velocity_rad_s[j] > 0.0 && limits.accel_rad_s2[j] > 0.0)) {
            return Err(MoveError::BadCap { joint: j + 1 });
        }
        if let Some(j) = (0..n).find(|&j| !goal[j].is_finite()) {
            return Err(MoveError::NonFiniteGoal { joint: j + 1 });
        }
        let dq: Vec<f64> = (0..n).map(|j| goal[j] - q0[j]).collect();
        let (mut v, mut a) = (f64::INFINITY, f64::INFINITY);
        for j in 0..n {
            if dq[j] != 0.0 {
                v = v.min(limits.velocity_rad_s[j] / dq[j].abs());
                a = a.min(limits.accel_rad_s2[j] / dq[j].abs());
            }
        }
        if !v.is_finite() {
            return Ok(JointPath { q0: q0.to_vec(), dq, v: 0.0, a: 0.0, t_a: 0.0, duration_s: 0.0 });
        }
        let (t_a, duration_s, v) =
            if v * v / a < 1.0 { (v / a, 1.0 / v + v / a, v) } else { ((1.0 / a).sqrt(), 2.0 * (1.0 / a).sqrt(), (a).sqrt()) };
        Ok(JointPath { q0: q0.to_vec(), dq, v, a, t_a, duration_s })
    }

    /// s(t) and s'(t) of the profile, clamped to [0, T].
    pub fn profile(&self, t: f64) -> (f64, f64) {
        let (ta, big_t) = (self.t_a, self.duration_s);
        if big_t == 0.0 || t >= big_t {
            return (1.0, 0.0);
        }
        let t = t.max(0.0);
        if t < ta {
            (0.5 * self.a * t * t, self.a * t)
        } else if t <= big_t - ta {
            (0.5 * self.a * ta * ta + self.v * (t - ta), self.v)
        } else {
            let r = big_t - t;
            (1.0 - 0.5 * self.a * r * r, self.a * r)
        }
    }

    /// q_ref(t) and q_ref'(t).
    pub fn at(&self, t: f64) -> (Vec<f64>, Vec<f64>) {
        let (s, sd) = self.profile(t);
        (self.q0.iter().zip(&self.dq).map(|(q, d)| q + s * d).collect(), self.dq.iter().map(|d| sd * d).collect())
    }
}

/// Why a move stopped short of its goal.
#[derive(Debug, Error)]
pub enum MoveError {
    #[error("the goal has {goal} joints and the caps {limits}, the arm {arm}")]
    JointCount { arm: usize, goal: usize, limits: usize },
    #[error("joint {joint}'s speed or acceleration cap is not positive")]
    BadCap { joint: usize },
    #[error("joint {joint} of the goal is not a number")]
    NonFiniteGoal { joint: usize },
    /// The arm latched a fault or its e-stop opened.
    #[error("the arm reported {what} {at_s:.2} s into the move")]
    Fault { what: String, at_s: f64 },
    /// The arm is not ready (disabled, not homed).
    #[error("the arm is not ready to move ({status}) {at_s:.2} s into the move")]
    NotReady { status: String, at_s: f64 },
    /// The link failed: no fresh state, or a command that could not go.
    #[error("the link to the arm failed {at_s:.2} s into the move: {source}")]
    Link { source: ArmError, at_s: f64 },
    /// A joint fell behind its reference by more than the bound.
    #[error(
        "joint {joint} lagged its path by {lag_deg:.2} deg (at most {bound_deg:.2}) {at_s:.2} s into the move: the arm does not follow"
    )]
    Tracking { joint: usize, lag_deg: f64, bound_deg: f64, at_s: f64 },
    /// The arm did not come within the tolerance in the settling time.
    #[error("the arm did not settle within {settle_s:.1} s of the path's end: joint {joint} is {off_deg:.3} deg from the goal")]
    Settle { joint: usize, off_deg: f64, settle_s: f64 },
    /// The caller asked it to stop (Ctrl-C).
    #[error("interrupted {at_s:.2} s into the move")]
    Interrupted { at_s: f64 },
}

/// How a move ended: where the arm stands, how far from the goal, how long it took.
#[derive(Debug)]
pub struct MoveOutcome {
    /// The arm's last state read, if any.
    pub last: Option<ArmState>,
    /// The largest |q_goal - q| over the joints at the end, rad.
    pub largest_error_rad: f64,
    /// The path's planned duration T, s.
    pub planned_s: f64,
    /// The time from the first command to the end, s.
    pub elapsed_s: f64,
    /// `None` when the arm arrived; why it stopped otherwise.
    pub stopped: Option<MoveError>,
}

/// Moves `arm` to `goal` under `limits` (the module's doc). Returns the
/// outcome whether the move arrived or stopped (it stops the arm first);
/// an error only for a goal or caps it cannot plan. `interrupted` is
/// polled every cycle.
pub fn move_to(arm: &mut dyn Arm, goal: &[f64], limits: &MoveLimits, interrupted: &dyn Fn() -> bool) -> Result<MoveOutcome, MoveError> {
    let start = Instant::now();
    let first = arm.state().map_err(|source| MoveError::Link { source, at_s: 0.0 })?;
    let path = JointPath::new(&first.q_rad, goal, limits)?;
    let n = goal.len();
    let validity = limits.period * 5;
    let mut last = Some(first);
    let end = |arm: &mut dyn Arm, last: Option<ArmState>, stopped: Option<MoveError>| {
        let _ = arm.stop();
        let largest_error_rad =
            last.as_ref().map_or(f64::NAN, |s| s.q_rad.iter().zip(goal).map(|(q, g)| (g - q).abs()).fold(0.0, f64::max));
        MoveOutcome { last, largest_error_rad, planned_s: path.duration_s, elapsed_s: start.elapsed().as_secs_f64(), stopped }
    };
    loop {
        let t = start.elapsed().as_secs_f64();
        if interrupted() {
            return Ok(end(arm, last, Some(MoveError::Interrupted { at_s: t })));
        }
        let s = match arm.state() {
            Ok(s) => s,
            Err(source) => return Ok(end(arm, last, Some(MoveError::Link { source, at_s: t }))),
        };
        if let Some(f) = s.status.fault {
            return Ok(end(arm, Some(s), Some(MoveError::Fault { what: format!("a fault ({f})"), at_s: t })));
        }
        if s.status.estop {
            return Ok(end(arm, Some(s), Some(MoveError::Fault { what: "its e-stop open".into(), at_s: t })));
        }
        if !s.status.ready() {
            let status = s.status.to_string();
            return Ok(end(arm, Some(s), Some(MoveError::NotReady { status, at_s: t })));
        }
        let (q_ref, qd_ref) = path.at(t);
        let lag = (0..n).map(|j| (q_ref[j] - s.q_rad[j]).abs()).enumerate().max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((j, d)) = lag
            && d > limits.max_tracking_rad
        {
            let e = MoveError::Tracking { joint: j + 1, lag_deg: d.to_degrees(), bound_deg: limits.max_tracking_rad.to_degrees(), at_s: t };
            return Ok(end(arm, Some(s), Some(e)));
        }
        if t >= path.duration_s {
            let off = (0..n).map(|j| (goal[j] - s.q_rad[j]).abs()).enumerate().max_by(|a, b| a.1.total_cmp(&b.1));
            match off {
                Some((_, d)) if d <= limits.tolerance_rad => return Ok(end(arm, Some(s), None)),
                None => return Ok(end(arm, Some(s), None)),
                Some((j, d)) if t > path.duration_s + limits.settle.as_secs_f64() => {
                    let e = MoveError::Settle { joint: j + 1, off_deg: d.to_degrees(), settle_s: limits.settle.as_secs_f64() };
                    return Ok(end(arm, Some(s), Some(e)));
                }
                Some(_) => {}
            }
        }
        let qd: Vec<f64> = (0..n)
            .map(|j| {
                let cap = limits.velocity_rad_s[j];
                (qd_ref[j] + limits.gain_per_s * (q_ref[j] - s.q_rad[j])).clamp(-cap, cap)
            })
            .collect();
        if let Err(source) = arm.command_joint_velocity(&qd, validity) {
            return Ok(end(arm, Some(s), Some(MoveError::Link { source, at_s: t })));
        }
        last = Some(s);
        std::thread::sleep(limits.period);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ArmCounters, ArmStatus, FaultCode};

    /// An arm that integrates its commands exactly, faulting at `fault_at_s`.
    struct Integrator {
        q: Vec<f64>,
        qd: Vec<f64>,
        at: Instant,
        seq: u64,
        fault_at_s: Option<f64>,
        peak_qd: Vec<f64>,
    }

    impl Arm for Integrator {
        fn joint_count(&self) -> usize {
            self.q.len()
        }
        fn state(&mut self) -> Result<ArmState, ArmError> {
            let dt = self.at.elapsed().as_secs_f64();
            self.at = Instant::now();
            for j in 0..self.q.len() {
                self.q[j] += self.qd[j] * dt;
            }
            self.seq += 1;
            let fault = self.fault_at_s.filter(|_| self.seq > 20).map(|_| FaultCode::EStop);
            let status = ArmStatus { enabled: true, homed: true, fault, connected: true, ..ArmStatus::default() };
            Ok(ArmState {
                sequence: self.seq,
                arm_time: Duration::ZERO,
                host_time: Instant::now(),
                q_rad: self.q.clone(),
                qd_rad_s: self.qd.clone(),
                qd_out_rad_s: self.qd.clone(),
                status,
                counters: ArmCounters::default(),
                last_command_latency: None,
            })
        }
        fn command_joint_velocity(&mut self, qd: &[f64], _: Duration) -> Result<(), ArmError> {
            for j in 0..qd.len() {
                self.peak_qd[j] = self.peak_qd[j].max(qd[j].abs());
            }
            self.qd = qd.to_vec();
            Ok(())
        }
        fn stop(&mut self) -> Result<(), ArmError> {
            self.qd = vec![0.0; self.q.len()];
            Ok(())
        }
    }

    fn limits() -> MoveLimits {
        MoveLimits { period: Duration::from_millis(2), ..MoveLimits::fraction_of(&[1.0, 2.0], 0.5) }
    }

    #[test]
    fn the_profile_is_continuous_and_ends_at_one() {
        let l = limits();
        for goal in [[0.3, -0.1], [0.001, 0.0], [2.0, 3.0]] {
            let p = JointPath::new(&[0.0, 0.0], &goal, &l).unwrap();
            let mut prev = (0.0, 0.0);
            let k = 2000;
            for i in 0..=k {
                let t = p.duration_s * f64::from(i) / f64::from(k);
                let (s, sd) = p.profile(t);
                let dt = p.duration_s / f64::from(k);
                assert!(s >= prev.0 - 1e-12 && s - prev.0 <= p.v * dt + 1e-12, "{goal:?} t {t} s {s}");
                assert!((sd - prev.1).abs() <= p.a * dt * (1.0 + 1e-9) + 1e-12, "{goal:?} t {t}");
                let (_, qd) = p.at(t);
                for j in 0..2 {
                    assert!(qd[j].abs() <= l.velocity_rad_s[j] + 1e-12, "{goal:?} joint {j} at {t}: {}", qd[j]);
                }
                prev = (s, sd);
            }
            assert_eq!(p.profile(p.duration_s), (1.0, 0.0));
        }
        assert_eq!(JointPath::new(&[1.0, 2.0], &[1.0, 2.0], &l).unwrap().duration_s, 0.0);
        assert!(matches!(JointPath::new(&[0.0], &[1.0, 2.0], &l), Err(MoveError::JointCount { .. })));
        assert!(matches!(JointPath::new(&[0.0, 0.0], &[1.0, f64::NAN], &l), Err(MoveError::NonFiniteGoal { joint: 2 })));
    }

    #[test]
    fn an_arm_that_follows_arrives_within_the_caps_and_a_fault_stops_it() {
        let mut arm =
            Integrator { q: vec![0.0, 0.5], qd: vec![0.0; 2], at: Instant::now(), seq: 0, fault_at_s: None, peak_qd: vec![0.0; 2] };
        let l = limits();
        let out = move_to(&mut arm, &[0.2, 0.3], &l, &|| false).unwrap();
        assert!(out.stopped.is_none(), "{:?}", out.stopped);
        assert!(out.largest_error_rad <= l.tolerance_rad, "{}", out.largest_error_rad);
        for j in 0..2 {
            assert!(arm.peak_qd[j] <= l.velocity_rad_s[j] + 1e-12, "{:?}", arm.peak_qd);
        }
        arm.fault_at_s = Some(0.0);
        arm.seq = 0;
        let out = move_to(&mut arm, &[0.0, 0.5], &l, &|| false).unwrap();
        assert!(matches!(out.stopped, Some(MoveError::Fault { .. })), "{:?}", out.stopped);
        assert_eq!(arm.qd, vec![0.0, 0.0], "stopped");
        assert!(out.largest_error_rad > 0.1);
    }
}
