//! The arm-side supervisor: every safety rule of the arm, as a deterministic
//! state machine over the arm's clock (no sockets, no threads), so each rule is
//! unit-tested with exact times.
//!
//! Per cycle the server calls [`Supervisor::tick`] with the joint reading and
//! gets the velocity to send to the drives; between cycles it hands every
//! decoded command to [`Supervisor::on_command`], which accepts it or says why
//! not (each reason is a counter).
//!
//! The rules and why they are so:
//! - **Enable and homing.** Motion only when enabled (an explicit request, never
//!   a command) and homed (incremental encoders mean nothing before homing).
//!   Valid commands otherwise are counted `not_ready` and not followed.
//! - **One command per state, in order, fresh.** A command names the state it
//!   answers. A second one for the same state is a duplicate, an older one is out
//!   of order (both rejected: after a reorder the newer command already holds),
//!   one for a state more than `max_command_age` cycles old is stale, and one
//!   arriving after its validity (from its state's send time, capped at
//!   `max_validity`) is expired. This is KUKA RSI's IPOC echo and ABB EGM's
//!   seqno with a deadline.
//! - **Validity.** A command is followed until it expires, then the arm stops
//!   (at the acceleration limit, no fault): a live but stalled controller
//!   cannot keep a velocity forever (the failure of ros2_control's forward
//!   velocity controller).
//! - **Watchdog.** Once a command has been accepted, no accepted command for
//!   `watchdog` latches [`FaultCode::Watchdog`] and ramps to zero at the stop
//!   deceleration (UR stops after a 20 ms read timeout; Franka after 20 lost
//!   packets). Rejected packets do not feed the watchdog, so a stream of garbage
//!   stops the arm like silence does. A graceful disconnect or disable disarms it.
//! - **Velocity limit: reject, not clamp.** A command above a joint's velocity
//!   limit is rejected whole and counted (as UR ignores targets over 20 rad/s and
//!   Franka rejects them): the controller saturates its own law, so such a
//!   command is a bug or corruption, and clamping one joint would silently bend
//!   the Cartesian path, which can take the target out of view.
//! - **Acceleration limit: shape, not reject.** The output ramps toward the
//!   commanded velocity at the acceleration limit. A visual servo at camera rate
//!   sends a step every frame, so rejecting steps (Franka's choice at 1 kHz with
//!   smooth trajectories) would make the arm unusable. The ramp scales the
//!   velocity change of all joints by one factor, so the direction of the change
//!   is kept and the joints finish their ramps together.
//! - **Soft limits: brake before them.** A joint moving toward its soft limit may
//!   go at most sqrt(2 a d) (a its acceleration limit, d the distance left less a
//!   margin and one cycle of travel), so it can always stop before the limit. The
//!   whole command is scaled by the most restrictive joint: the arm stops along
//!   its path instead of sliding along the limit. Motion away from a limit is
//!   free, also from outside it.
//! - **Stops keep the path.** Every stop (fault, disable, expiry) ramps all joints
//!   to zero by one common factor, so they stop together along the path.
//! - **Faults latch.** Watchdog, e-stop and driver faults hold until an explicit
//!   reset; a reset needs the e-stop closed and leaves the arm disabled.

use crate::driver::JointReading;
use crate::protocol::{CommandMsg, ProtocolError, RequestResult};
use crate::{ArmCounters, ArmStatus, FaultCode};
use std::collections::VecDeque;
use std::time::Duration;
use thiserror::Error;

/// Limits of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub soft_min_rad: f64,
    pub soft_max_rad: f64,
    /// Commands above this are rejected.
    pub max_velocity_rad_s: f64,
    /// The output ramps at most this fast in normal motion.
    pub max_accel_rad_s2: f64,
    /// The deceleration of fault stops and soft-limit braking (>= max_accel).
    pub stop_decel_rad_s2: f64,
}

/// The supervisor's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyConfig {
    /// The servo period (the driver's).
    pub period: Duration,
    /// No accepted command for this long latches a watchdog fault.
    pub watchdog: Duration,
    /// Validities above this are cut to it.
    pub max_validity: Duration,
    /// Commands for states more than this many cycles old are stale.
    pub max_command_age: u64,
    /// Braking aims this far inside each soft limit, rad.
    pub soft_limit_margin_rad: f64,
    pub joints: Vec<JointLimits>,
}

impl SafetyConfig {
    /// A PUMA 260 at `period`. The joint limits are conservative placeholders
    /// (about +-150 deg on joints 1-3, +-166 deg on 4-6; 1 and 2 rad/s) until the
    /// URDF in `robots/` is their source; the watchdog is UR's 20 ms.
    pub fn puma260(period: Duration) -> Self {
        let j = |lim: f64, v: f64| JointLimits {
            soft_min_rad: -lim,
            soft_max_rad: lim,
            max_velocity_rad_s: v,
            max_accel_rad_s2: 4.0,
            stop_decel_rad_s2: 10.0,
        };
        SafetyConfig {
            period,
            watchdog: Duration::from_millis(20),
            max_validity: Duration::from_millis(100),
            max_command_age: 5,
            soft_limit_margin_rad: 0.01,
            joints: vec![j(2.6, 1.0), j(2.6, 1.0), j(2.6, 1.0), j(2.9, 2.0), j(2.9, 2.0), j(2.9, 2.0)],
        }
    }

    /// The limits of a robot model (its URDF), one `[lower, upper, velocity]`
    /// per joint (rad, rad/s): soft limits at the joint ranges, velocity
    /// limits at the URDF's, acceleration 4 rad/s^2 and stop deceleration
    /// 10 rad/s^2 (a URDF has neither), watchdog 20 ms. A continuous joint
    /// (an infinite range) gets +-4 pi (the supervisor needs a finite range).
    pub fn from_joint_ranges(ranges: &[[f64; 3]], period: Duration) -> Self {
        let finite = |x: f64, dflt: f64| if x.is_finite() { x } else { dflt };
        let joints = ranges
            .iter()
            .map(|&[lower, upper, velocity]| JointLimits {
                soft_min_rad: finite(lower, -4.0 * std::f64::consts::PI),
                soft_max_rad: finite(upper, 4.0 * std::f64::consts::PI),
                max_velocity_rad_s: velocity,
                max_accel_rad_s2: 4.0,
                stop_decel_rad_s2: 10.0,
            })
            .collect();
        SafetyConfig { joints, ..Self::puma260(period) }
    }

    /// Checks every field; the server refuses to start on a bad configuration.
    pub fn validate(&self, joints: usize) -> Result<(), ConfigError> {
        if self.joints.len() != joints {
            return Err(ConfigError::JointCount { expected: joints, found: self.joints.len() });
        }
        if self.period.is_zero() || self.period > Duration::from_millis(100) {
            return Err(ConfigError::Timing { field: "period", value: self.period, expected: "in (0, 100 ms]" });
        }
        if self.watchdog < 2 * self.period {
            return Err(ConfigError::Timing { field: "watchdog", value: self.watchdog, expected: "at least two periods" });
        }
        if self.max_validity < self.period {
            return Err(ConfigError::Timing { field: "max_validity", value: self.max_validity, expected: "at least one period" });
        }
        if !(self.soft_limit_margin_rad.is_finite() && self.soft_limit_margin_rad >= 0.0) {
            return Err(ConfigError::Limit { joint: 0, field: "soft_limit_margin_rad", value: self.soft_limit_margin_rad });
        }
        for (joint, l) in self.joints.iter().enumerate() {
            for (field, value) in [
                ("max_velocity_rad_s", l.max_velocity_rad_s),
                ("max_accel_rad_s2", l.max_accel_rad_s2),
                ("stop_decel_rad_s2", l.stop_decel_rad_s2),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ConfigError::Limit { joint, field, value });
                }
            }
            if l.stop_decel_rad_s2 < l.max_accel_rad_s2 {
                return Err(ConfigError::Limit { joint, field: "stop_decel_rad_s2 (below max_accel_rad_s2)", value: l.stop_decel_rad_s2 });
            }
            if !(l.soft_min_rad.is_finite()
                && l.soft_max_rad.is_finite()
                && l.soft_min_rad + 2.0 * self.soft_limit_margin_rad < l.soft_max_rad)
            {
                return Err(ConfigError::Limit { joint, field: "soft_min_rad .. soft_max_rad", value: l.soft_max_rad - l.soft_min_rad });
            }
        }
        Ok(())
    }

    /// The longest a stop after the last accepted command can take on the
    /// arm's side: the watchdog, then a ramp from the fastest allowed velocity at
    /// the stop deceleration, plus two cycles of quantization. A driver's own lag
    /// comes on top.
    pub fn stop_bound(&self) -> Duration {
        let ramp = self.joints.iter().map(|l| l.max_velocity_rad_s / l.stop_decel_rad_s2).fold(0.0, f64::max);
        self.watchdog + Duration::from_secs_f64(ramp) + 2 * self.period
    }
}

/// A configuration the server refuses.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("limits for {found} joints, the driver has {expected}")]
    JointCount { expected: usize, found: usize },
    #[error("joint {joint}: `{field}` = {value} is out of range")]
    Limit { joint: usize, field: &'static str, value: f64 },
    #[error("`{field}` = {value:?} must be {expected}")]
    Timing { field: &'static str, value: Duration, expected: &'static str },
}

/// Why a decoded command was not followed. Each is one counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    WrongJointCount,
    NonFinite,
    FutureSequence,
    Duplicate,
    OutOfOrder,
    Stale,
    Expired,
    OverVelocityLimit { joint: usize },
    NotReady,
}

#[derive(Debug, Clone)]
struct Active {
    qd_rad_s: Vec<f64>,
    expires_at: Duration,
}

/// How many sent states the supervisor remembers (for their send times).
const HISTORY: usize = 256;

/// The arm-side safety state machine. See the module doc for its rules.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SafetyConfig,
    enabled: bool,
    homed: bool,
    estop: bool,
    fault: Option<FaultCode>,
    sent: VecDeque<(u64, Duration)>,
    last_sent: u64,
    last_accepted: u64,
    active: Option<Active>,
    last_valid_at: Duration,
    watchdog_armed: bool,
    qd_out: Vec<f64>,
    soft_limited: bool,
    last_latency: Option<Duration>,
    counters: ArmCounters,
}

/// Adds one to a saturating counter.
pub(crate) fn bump(c: &mut u32) {
    *c = c.saturating_add(1);
}

impl Supervisor {
    /// A disabled, unfaulted supervisor for `cfg`.
    pub fn new(cfg: SafetyConfig) -> Result<Self, ConfigError> {
        cfg.validate(cfg.joints.len())?;
        if cfg.joints.is_empty() || cfg.joints.len() > crate::protocol::MAX_JOINTS {
            return Err(ConfigError::JointCount { expected: crate::protocol::MAX_JOINTS, found: cfg.joints.len() });
        }
        let n = cfg.joints.len();
        Ok(Supervisor {
            cfg,
            enabled: false,
            homed: false,
            estop: false,
            fault: None,
            sent: VecDeque::with_capacity(HISTORY),
            last_sent: 0,
            last_accepted: 0,
            active: None,
            last_valid_at: Duration::ZERO,
            watchdog_armed: false,
            qd_out: vec![0.0; n],
            soft_limited: false,
            last_latency: None,
            counters: ArmCounters::default(),
        })
    }

    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    pub fn joint_count(&self) -> usize {
        self.cfg.joints.len()
    }

    pub fn counters(&self) -> &ArmCounters {
        &self.counters
    }

    pub fn counters_mut(&mut self) -> &mut ArmCounters {
        &mut self.counters
    }

    /// The velocity sent to the drives in the last tick.
    pub fn qd_out(&self) -> &[f64] {
        &self.qd_out
    }

    pub fn fault(&self) -> Option<FaultCode> {
        self.fault
    }

    /// State sequence of the last accepted command (0 none).
    pub fn last_accepted(&self) -> u64 {
        self.last_accepted
    }

    /// Round trip of the last accepted command: its state's send to its receipt.
    pub fn last_latency(&self) -> Option<Duration> {
        self.last_latency
    }

    /// The status flags; `connected` is the server's to tell.
    pub fn status(&self, connected: bool) -> ArmStatus {
        ArmStatus {
            enabled: self.enabled,
            homed: self.homed,
            fault: self.fault,
            estop: self.estop,
            command_active: self.active.is_some(),
            soft_limited: self.soft_limited,
            connected,
        }
    }

    fn ready(&self) -> bool {
        self.enabled && self.homed && self.fault.is_none() && !self.estop
    }

    /// Notes that state `sequence` was sent at arm time `at`.
    pub fn record_sent(&mut self, sequence: u64, at: Duration) {
        if self.sent.len() == HISTORY {
            self.sent.pop_front();
        }
        self.sent.push_back((sequence, at));
        self.last_sent = sequence;
        bump(&mut self.counters.states_sent);
    }

    /// Counts a datagram that did not decode.
    pub fn count_decode_error(&mut self, e: &ProtocolError) {
        let c = &mut self.counters;
        bump(match e {
            ProtocolError::Truncated { .. } => &mut c.truncated,
            ProtocolError::BadMagic { .. } => &mut c.bad_magic,
            ProtocolError::UnsupportedVersion { .. } => &mut c.bad_version,
            ProtocolError::BadLength { .. } => &mut c.bad_length,
            ProtocolError::BadMac => &mut c.bad_mac,
            ProtocolError::Malformed { .. } => &mut c.malformed,
            ProtocolError::NonFinite { .. } => &mut c.non_finite,
        });
    }

    /// Judges a decoded command received at arm time `now`; follows it if valid.
    pub fn on_command(&mut self, cmd: &CommandMsg, now: Duration) -> Result<(), Reject> {
        let r = self.judge(cmd, now);
        let c = &mut self.counters;
        match r {
            Ok(()) => bump(&mut c.commands_accepted),
            Err(Reject::WrongJointCount) => bump(&mut c.wrong_joint_count),
            Err(Reject::NonFinite) => bump(&mut c.non_finite),
            Err(Reject::FutureSequence) => bump(&mut c.future_sequence),
            Err(Reject::Duplicate) => bump(&mut c.duplicate),
            Err(Reject::OutOfOrder) => bump(&mut c.out_of_order),
            Err(Reject::Stale) => bump(&mut c.stale),
            Err(Reject::Expired) => bump(&mut c.expired),
            Err(Reject::OverVelocityLimit { .. }) => bump(&mut c.over_velocity_limit),
            Err(Reject::NotReady) => bump(&mut c.not_ready),
        }
        r
    }

    fn judge(&mut self, cmd: &CommandMsg, now: Duration) -> Result<(), Reject> {
        if cmd.qd_rad_s.len() != self.joint_count() {
            return Err(Reject::WrongJointCount);
        }
        if cmd.qd_rad_s.iter().any(|v| !v.is_finite()) {
            return Err(Reject::NonFinite);
        }
        let s = cmd.state_sequence;
        if s == 0 || s > self.last_sent {
            return Err(Reject::FutureSequence);
        }
        if self.last_accepted != 0 {
            if s == self.last_accepted {
                return Err(Reject::Duplicate);
            }
            if s < self.last_accepted {
                return Err(Reject::OutOfOrder);
            }
        }
        if self.last_sent - s > self.cfg.max_command_age {
            return Err(Reject::Stale);
        }
        let Some(&(_, sent_at)) = self.sent.iter().rev().find(|(q, _)| *q == s) else {
            return Err(Reject::Stale);
        };
        let validity = Duration::from_micros(cmd.validity_us.into()).min(self.cfg.max_validity);
        let expires_at = sent_at + validity;
        if now >= expires_at {
            return Err(Reject::Expired);
        }
        if let Some(joint) = cmd.qd_rad_s.iter().zip(&self.cfg.joints).position(|(v, l)| v.abs() > l.max_velocity_rad_s) {
            return Err(Reject::OverVelocityLimit { joint });
        }
        if !self.ready() {
            return Err(Reject::NotReady);
        }
        self.last_accepted = s;
        self.last_valid_at = now;
        self.watchdog_armed = true;
        self.last_latency = Some(now.saturating_sub(sent_at));
        self.active = Some(Active { qd_rad_s: cmd.qd_rad_s.clone(), expires_at });
        Ok(())
    }

    /// One cycle at arm time `now` with the joints as read: updates e-stop,
    /// homing, watchdog and expiry, and returns the velocity for the drives.
    pub fn tick(&mut self, now: Duration, reading: &JointReading) -> &[f64] {
        let n = self.joint_count();
        self.homed = reading.homed;
        self.estop = reading.estop;
        if reading.estop {
            self.latch(FaultCode::EStop);
        }
        if self.watchdog_armed && now.saturating_sub(self.last_valid_at) > self.cfg.watchdog {
            bump(&mut self.counters.watchdog_trips);
            self.latch(FaultCode::Watchdog);
        }
        if self.active.as_ref().is_some_and(|a| now >= a.expires_at) {
            self.active = None;
        }
        if !self.ready() {
            self.active = None;
        }
        let mut stop_rate = self.fault.is_some() || self.estop;
        let mut target = match &self.active {
            Some(a) => a.qd_rad_s.clone(),
            None => vec![0.0; n],
        };

        // Soft limits: the most restrictive joint scales the whole command.
        let dt = self.cfg.period.as_secs_f64();
        let mut scale: f64 = 1.0;
        let readable = reading.q_rad.len() == n && reading.qd_rad_s.len() == n;
        if readable {
            for (i, l) in self.cfg.joints.iter().enumerate() {
                let v = target[i];
                let q = reading.q_rad[i];
                let d = if v > 0.0 {
                    l.soft_max_rad - self.cfg.soft_limit_margin_rad - q
                } else if v < 0.0 {
                    q - (l.soft_min_rad + self.cfg.soft_limit_margin_rad)
                } else {
                    continue;
                };
                let d = d - reading.qd_rad_s[i].abs() * dt;
                let allowed = if d > 0.0 { (2.0 * l.max_accel_rad_s2 * d).sqrt() } else { 0.0 };
                if v.abs() > allowed {
                    scale = scale.min(allowed / v.abs());
                }
            }
        }
        self.soft_limited = scale < 1.0;
        if self.soft_limited {
            bump(&mut self.counters.soft_limit_cycles);
            target.iter_mut().for_each(|v| *v *= scale);
            stop_rate = true;
        }

        let limited = ramp_toward(
            &mut self.qd_out,
            &target,
            self.cfg.joints.iter().map(|l| if stop_rate { l.stop_decel_rad_s2 } else { l.max_accel_rad_s2 } * dt),
        );
        if limited && !stop_rate {
            bump(&mut self.counters.accel_limited_cycles);
        }
        &self.qd_out
    }

    fn latch(&mut self, f: FaultCode) {
        if self.fault.is_none() {
            self.fault = Some(f);
        }
        self.enabled = false;
        self.watchdog_armed = false;
        self.active = None;
    }

    /// Latches a driver fault (the server calls this on a driver error).
    pub fn driver_fault(&mut self) {
        self.latch(FaultCode::Driver);
    }

    /// Enables, unless a fault is latched or the e-stop is open.
    pub fn enable(&mut self) -> RequestResult {
        if self.estop {
            return RequestResult::RefusedEStop;
        }
        if self.fault.is_some() {
            return RequestResult::RefusedFault;
        }
        self.enabled = true;
        RequestResult::Ok
    }

    /// Disables (the arm ramps to rest at the acceleration limit); disarms the watchdog.
    pub fn disable(&mut self) -> RequestResult {
        self.enabled = false;
        self.disarm();
        RequestResult::Ok
    }

    /// Ends commanding gracefully: drops the active command and disarms the
    /// watchdog, without a fault (a controller that says goodbye).
    pub fn disarm(&mut self) {
        self.watchdog_armed = false;
        self.active = None;
    }

    /// Clears the latched fault if its cause is gone; stays disabled.
    pub fn reset(&mut self) -> RequestResult {
        if self.estop {
            return RequestResult::RefusedEStop;
        }
        self.fault = None;
        self.enabled = false;
        self.disarm();
        RequestResult::Ok
    }

    /// Whether homing may start now (drives enabled, no fault).
    pub fn may_home(&self) -> RequestResult {
        if self.estop {
            RequestResult::RefusedEStop
        } else if self.fault.is_some() {
            RequestResult::RefusedFault
        } else if !self.enabled {
            RequestResult::RefusedNotEnabled
        } else {
            RequestResult::Ok
        }
    }
}

/// Moves `current` toward `target` by at most `max_step[i]` per joint, scaling
/// the whole change by one factor so its direction is kept. Returns whether the
/// step was limited.
pub fn ramp_toward(current: &mut [f64], target: &[f64], max_step: impl IntoIterator<Item = f64>) -> bool {
    let mut s: f64 = 1.0;
    for ((c, t), m) in current.iter().zip(target).zip(max_step) {
        let d = (t - c).abs();
        if d > m {
            s = s.min(m / d);
        }
    }
    for (c, t) in current.iter_mut().zip(target) {
        *c += s * (t - *c);
    }
    s < 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: Duration = Duration::from_millis(2);

    fn cfg() -> SafetyConfig {
        SafetyConfig::puma260(P)
    }

    fn reading(q: &[f64], homed: bool) -> JointReading {
        JointReading { q_rad: q.to_vec(), qd_rad_s: vec![0.0; q.len()], homed, estop: false }
    }

    /// A supervisor enabled and homed, with states 1..=k sent at k P.
    fn ready(k: u64) -> Supervisor {
        let mut s = Supervisor::new(cfg()).unwrap();
        s.tick(Duration::ZERO, &reading(&[0.0; 6], true));
        assert_eq!(s.enable(), RequestResult::Ok);
        for q in 1..=k {
            s.record_sent(q, P * q as u32);
        }
        s
    }

    fn cmd(seq: u64, qd: f64) -> CommandMsg {
        CommandMsg { state_sequence: seq, validity_us: 20_000, qd_rad_s: vec![qd; 6] }
    }

    #[test]
    fn sequence_rules_reject_by_kind() {
        let mut s = ready(10);
        let t = P * 10;
        assert_eq!(s.on_command(&cmd(11, 0.1), t), Err(Reject::FutureSequence));
        assert_eq!(s.on_command(&cmd(0, 0.1), t), Err(Reject::FutureSequence));
        assert_eq!(s.on_command(&cmd(4, 0.1), t), Err(Reject::Stale)); // 6 cycles old
        assert_eq!(s.on_command(&cmd(9, 0.1), t), Ok(()));
        assert_eq!(s.on_command(&cmd(9, 0.1), t), Err(Reject::Duplicate));
        assert_eq!(s.on_command(&cmd(8, 0.1), t), Err(Reject::OutOfOrder));
        let mut late = cmd(10, 0.1);
        late.validity_us = 1_000; // sent at 20 ms, valid to 21 ms
        assert_eq!(s.on_command(&late, t + Duration::from_millis(1)), Err(Reject::Expired));
        assert_eq!(s.on_command(&cmd(10, 1.5), t), Err(Reject::OverVelocityLimit { joint: 0 }));
        let mut short = cmd(10, 0.1);
        short.qd_rad_s.pop();
        assert_eq!(s.on_command(&short, t), Err(Reject::WrongJointCount));
        let c = s.counters();
        assert_eq!(
            (
                c.future_sequence,
                c.stale,
                c.commands_accepted,
                c.duplicate,
                c.out_of_order,
                c.expired,
                c.over_velocity_limit,
                c.wrong_joint_count
            ),
            (2, 1, 1, 1, 1, 1, 1, 1)
        );
        assert_eq!(s.last_latency(), Some(Duration::from_millis(2)));
    }

    #[test]
    fn no_motion_unless_enabled_and_homed() {
        let mut s = Supervisor::new(cfg()).unwrap();
        s.record_sent(1, P);
        s.tick(P, &reading(&[0.0; 6], false));
        assert_eq!(s.on_command(&cmd(1, 0.5), P), Err(Reject::NotReady));
        assert_eq!(s.may_home(), RequestResult::RefusedNotEnabled);
        s.enable();
        s.record_sent(2, 2 * P);
        assert_eq!(s.on_command(&cmd(2, 0.5), 2 * P), Err(Reject::NotReady)); // not homed
        for k in 3..50 {
            assert!(s.tick(P * k, &reading(&[0.0; 6], false)).iter().all(|&v| v == 0.0));
        }
        s.tick(P * 50, &reading(&[0.0; 6], true));
        s.record_sent(51, P * 51);
        assert_eq!(s.on_command(&cmd(51, 0.5), P * 51), Ok(()));
        assert!(s.tick(P * 52, &reading(&[0.0; 6], true))[0] > 0.0);
        assert_eq!(s.counters().not_ready, 2);
    }

    #[test]
    fn acceleration_is_ramped_with_direction_kept() {
        let mut s = ready(1);
        let mut c = cmd(1, 0.0);
        c.qd_rad_s = vec![0.8, -0.4, 0.0, 0.0, 0.0, 0.0];
        c.validity_us = 100_000;
        s.on_command(&c, P).unwrap();
        let out = s.tick(2 * P, &reading(&[0.0; 6], true)).to_vec();
        // 4 rad/s^2 * 2 ms = 8 mrad/s on the larger joint, the other in proportion.
        assert!((out[0] - 0.008).abs() < 1e-12 && (out[1] + 0.004).abs() < 1e-12, "{out:?}");
        for k in 3..200u32 {
            s.record_sent(k as u64, P * k);
            c.state_sequence = k as u64;
            s.on_command(&c, P * k).unwrap();
            s.tick(P * k, &reading(&[0.0; 6], true));
        }
        assert!((s.qd_out()[0] - 0.8).abs() < 1e-12);
        assert!(s.counters().accel_limited_cycles >= 99);
    }

    #[test]
    fn expiry_stops_without_fault_and_watchdog_latches() {
        let mut s = ready(1);
        let mut c = cmd(1, 0.5);
        c.validity_us = 10_000;
        s.on_command(&c, P).unwrap();
        let mut t = P;
        for _ in 0..4 {
            t += P;
            s.tick(t, &reading(&[0.0; 6], true));
        }
        assert!(s.status(true).command_active);
        // Expired at 12 ms: command dropped, no fault yet (watchdog 20 ms after 2 ms).
        s.tick(Duration::from_millis(12), &reading(&[0.0; 6], true));
        assert!(!s.status(true).command_active);
        assert_eq!(s.fault(), None);
        s.tick(Duration::from_millis(22), &reading(&[0.0; 6], true));
        assert_eq!(s.fault(), None);
        s.tick(Duration::from_millis(22) + Duration::from_micros(1), &reading(&[0.0; 6], true));
        assert_eq!(s.fault(), Some(FaultCode::Watchdog));
        assert_eq!(s.counters().watchdog_trips, 1);
        assert!(!s.status(true).enabled);
        // Latched: enable refused until reset; reset leaves it disabled.
        assert_eq!(s.enable(), RequestResult::RefusedFault);
        assert_eq!(s.reset(), RequestResult::Ok);
        assert!(!s.status(true).enabled);
        assert_eq!(s.enable(), RequestResult::Ok);
    }

    #[test]
    fn fault_stop_ramps_at_the_stop_deceleration_along_the_path() {
        let mut s = ready(1);
        let mut c = cmd(1, 0.0);
        c.qd_rad_s = vec![1.0, -0.5, 0.0, 0.0, 0.0, 0.0];
        c.validity_us = 100_000;
        s.on_command(&c, P).unwrap();
        let mut t = P;
        for _ in 0..10 {
            t += P;
            s.tick(t, &reading(&[0.0; 6], true));
        } // ramping up, 20 ms, still well below the watchdog
        for _ in 0..200 {
            t += P;
            s.tick(t, &reading(&[0.0; 6], true));
            if s.fault().is_some() {
                break;
            }
        }
        assert_eq!(s.fault(), Some(FaultCode::Watchdog));
        let mut prev = s.qd_out().to_vec();
        let mut cycles = 0;
        while s.qd_out()[0] != 0.0 && cycles < 100 {
            t += P;
            let out = s.tick(t, &reading(&[0.0; 6], true)).to_vec();
            assert!((prev[0] - out[0]) <= 10.0 * 0.002 + 1e-12);
            assert!((out[1] / out[0] + 0.5).abs() < 1e-9 || out[0] == 0.0, "path kept");
            prev = out;
            cycles += 1;
        }
        assert!(cycles <= 1 + (prev[0].max(0.2) / 0.02) as usize + 5);
    }

    #[test]
    fn soft_limit_brakes_before_the_limit() {
        let mut s = ready(0);
        let mut q = vec![0.0; 6];
        q[0] = 2.3;
        let mut qd = vec![0.0; 6];
        let dt = P.as_secs_f64();
        let mut seq = 0;
        let mut max_q: f64 = 0.0;
        for k in 1..2000u32 {
            let t = P * k;
            seq += 1;
            s.record_sent(seq, t);
            s.on_command(&CommandMsg { state_sequence: seq, validity_us: 20_000, qd_rad_s: vec![0.9, 0.0, 0.0, 0.0, 0.0, 0.0] }, t)
                .unwrap();
            let out = s.tick(t, &JointReading { q_rad: q.clone(), qd_rad_s: qd.clone(), homed: true, estop: false }).to_vec();
            qd.copy_from_slice(&out);
            q.iter_mut().zip(&out).for_each(|(q, v)| *q += v * dt);
            max_q = max_q.max(q[0]);
        }
        assert!(max_q < 2.6 - 0.005, "max q {max_q}");
        assert!(max_q > 2.6 - 0.02, "stopped too early: {max_q}");
        assert!(qd[0].abs() < 1e-9);
        assert!(s.status(true).soft_limited);
        // Moving away is free.
        s.record_sent(seq + 1, P * 2001);
        s.on_command(&CommandMsg { state_sequence: seq + 1, validity_us: 20_000, qd_rad_s: vec![-0.5, 0.0, 0.0, 0.0, 0.0, 0.0] }, P * 2001)
            .unwrap();
        let out = s.tick(P * 2002, &JointReading { q_rad: q, qd_rad_s: qd, homed: true, estop: false }).to_vec();
        assert!(out[0] < 0.0);
    }

    #[test]
    fn estop_latches_and_reset_needs_it_closed() {
        let mut s = ready(1);
        let mut r = reading(&[0.0; 6], true);
        r.estop = true;
        s.tick(P, &r);
        assert_eq!(s.fault(), Some(FaultCode::EStop));
        assert!(s.status(true).estop);
        assert_eq!(s.reset(), RequestResult::RefusedEStop);
        assert_eq!(s.enable(), RequestResult::RefusedEStop);
        r.estop = false;
        s.tick(2 * P, &r);
        assert_eq!(s.fault(), Some(FaultCode::EStop), "still latched after release");
        assert_eq!(s.reset(), RequestResult::Ok);
        assert_eq!(s.fault(), None);
    }

    #[test]
    fn bad_configurations_are_refused() {
        let mut c = cfg();
        c.joints[2].max_accel_rad_s2 = f64::NAN;
        assert!(matches!(Supervisor::new(c), Err(ConfigError::Limit { joint: 2, .. })));
        let mut c = cfg();
        c.watchdog = P;
        assert!(matches!(Supervisor::new(c), Err(ConfigError::Timing { field: "watchdog", .. })));
        let mut c = cfg();
        c.joints[0].stop_decel_rad_s2 = 1.0;
        assert!(Supervisor::new(c).is_err());
        assert!(cfg().validate(5).is_err());
        assert_eq!(cfg().stop_bound(), Duration::from_millis(20 + 200 + 4));
    }
}
