//! The joint velocity command the FR3 gets every millisecond, from the arm
//! server's setpoints every 2 ms: interpolated between the last two
//! setpoints, then shaped so that velocity, acceleration and jerk stay within
//! Franka's published FR3 limits (FCI aborts a motion with a discontinuity
//! reflex otherwise), and slowed near a position limit so the joint can stop
//! before it.

use super::fci::JOINTS;

/// Franka's published FR3 joint limits ("Robot and interface
/// specifications"): position, velocity, acceleration and jerk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fr3Limits {
    pub q_min: [f64; JOINTS],
    pub q_max: [f64; JOINTS],
    pub qd_max: [f64; JOINTS],
    pub qdd_max: [f64; JOINTS],
    pub qddd_max: [f64; JOINTS],
}

/// The FR3's limits: rad, rad/s, rad/s^2 and rad/s^3.
pub const FR3: Fr3Limits = Fr3Limits {
    q_min: [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159],
    q_max: [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159],
    qd_max: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26],
    qdd_max: [10.0; JOINTS],
    qddd_max: [5000.0; JOINTS],
};

/// The fraction of the velocity limit the shaper uses: a 10 % margin.
pub const MARGIN: f64 = 0.9;

/// The fraction of the acceleration and jerk limits the shaper uses. The
/// robot differences the commands it applies; where one arrives too late
/// for its cycle, the robot extrapolates and the next difference it takes
/// spans two commands, so acceleration and jerk must stay under half their
/// limits: 0.4 leaves 20 % for a doubled difference (measured on
/// franka-sim: at 0.9 a late command gave 9000 rad/s^3 against 5000).
pub const MARGIN_RATE: f64 = 0.4;

/// The command shaper: the last commanded velocity v and acceleration a
/// per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    pub limits: Fr3Limits,
    /// The fraction of the velocity limit allowed (1: all of it; 0.1 for a
    /// first motion at 10 % speed).
    pub speed: f64,
    v: [f64; JOINTS],
    a: [f64; JOINTS],
}

impl Shaper {
    /// At rest.
    pub fn new(limits: Fr3Limits, speed: f64) -> Self {
        Self { limits, speed: speed.clamp(0.0, 1.0), v: [0.0; JOINTS], a: [0.0; JOINTS] }
    }

    /// The last command.
    pub fn velocity(&self) -> [f64; JOINTS] {
        self.v
    }

    /// At rest: v = 0 and a = 0.
    pub fn at_rest(&self) -> bool {
        self.v.iter().chain(&self.a).all(|x| *x == 0.0)
    }

    /// The velocity bound of joint i at position q: the joint must be able to
    /// stop before its limit at the deceleration d = MARGIN_RATE qdd_max / 2
    /// (half, because the jerk limit takes time to build it), so
    /// v_hi = min(s MARGIN qd_max, sqrt(2 d (q_max - q))) and
    /// v_lo = -min(s MARGIN qd_max, sqrt(2 d (q - q_min))), 0 beyond a limit.
    pub fn bounds(&self, i: usize, q: f64) -> (f64, f64) {
        let l = &self.limits;
        let vmax = self.speed * MARGIN * l.qd_max[i];
        let d = MARGIN_RATE * l.qdd_max[i] / 2.0;
        let hi = vmax.min((2.0 * d * (l.q_max[i] - q).max(0.0)).sqrt());
        let lo = -vmax.min((2.0 * d * (q - l.q_min[i]).max(0.0)).sqrt());
        (lo, hi)
    }

    /// One millisecond-step of `dt` towards `target` at joint positions `q`:
    /// the target clamped to [`Shaper::bounds`]; dv = target - v; the
    /// acceleration wanted a* = sign(dv) min(|dv| / dt, a_s, A), where
    /// a_s = sqrt((j dt / 2)^2 + 2 j |dv|) - j dt / 2 is the largest from which
    /// the acceleration can fall back to 0 in steps of j dt while v covers
    /// no more than dv (a^2 / 2j + a dt / 2 = |dv|): no overshoot; then
    /// a <- a + clamp(a* - a, -j dt, j dt), clamped to +-A; v <- v + a dt, with
    /// A = MARGIN_RATE qdd_max and j = MARGIN_RATE qddd_max. Below 1e-9 rad/s of the
    /// target with a below j dt, v and a snap to it (exactly at rest at 0).
    /// Non-finite targets count as 0.
    pub fn step(&mut self, target: &[f64; JOINTS], q: &[f64; JOINTS], dt: f64) -> [f64; JOINTS] {
        for i in 0..JOINTS {
            let (lo, hi) = self.bounds(i, q[i]);
            let t = if target[i].is_finite() { target[i].clamp(lo, hi) } else { 0.0 };
            let amax = MARGIN_RATE * self.limits.qdd_max[i];
            let j = MARGIN_RATE * self.limits.qddd_max[i];
            let dv = t - self.v[i];
            if dv.abs() < 1e-9 && self.a[i].abs() <= j * dt {
                self.v[i] = t;
                self.a[i] = 0.0;
                continue;
            }
            let h = j * dt / 2.0;
            let a_s = (h * h + 2.0 * j * dv.abs()).sqrt() - h;
            let want = dv.signum() * (dv.abs() / dt).min(a_s).min(amax);
            let a = (self.a[i] + (want - self.a[i]).clamp(-j * dt, j * dt)).clamp(-amax, amax);
            self.a[i] = a;
            self.v[i] += a * dt;
        }
        self.v
    }
}

/// The arm server's setpoints, interpolated: the target at time t (s) is
/// prev + (latest - prev) min(1, (t - t_latest) / T) for the setpoint period
/// T, so a 500 Hz step becomes a 2 ms ramp; 0 once the latest setpoint is
/// older than `stale_s` (the server stopped sending: stop the arm).
#[derive(Debug, Clone, PartialEq)]
pub struct Setpoints {
    pub period_s: f64,
    pub stale_s: f64,
    prev: [f64; JOINTS],
    latest: [f64; JOINTS],
    t_latest: Option<f64>,
}

impl Setpoints {
    pub fn new(period_s: f64, stale_s: f64) -> Self {
        Self { period_s, stale_s, prev: [0.0; JOINTS], latest: [0.0; JOINTS], t_latest: None }
    }

    /// A new setpoint at time t: the interpolation restarts from where it is now.
    pub fn push(&mut self, t: f64, qd: [f64; JOINTS]) {
        self.prev = self.target(t);
        self.latest = qd;
        self.t_latest = Some(t);
    }

    /// The target at time t (s).
    pub fn target(&self, t: f64) -> [f64; JOINTS] {
        let Some(t0) = self.t_latest else { return [0.0; JOINTS] };
        if t - t0 > self.stale_s {
            return [0.0; JOINTS];
        }
        let s = ((t - t0) / self.period_s).clamp(0.0, 1.0);
        std::array::from_fn(|i| self.prev[i] + (self.latest[i] - self.prev[i]) * s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Shapes `targets` at 1 kHz from rest at q (moving q with v) and
    /// returns the largest |v|/qd_max, |a|/qdd_max and |jerk|/qddd_max seen,
    /// differenced as FCI does.
    fn worst(targets: impl Iterator<Item = [f64; JOINTS]>, speed: f64) -> (f64, f64, f64, [f64; JOINTS]) {
        let dt = 1e-3;
        let mut s = Shaper::new(FR3, speed);
        let mut q = [0.0, 0.0, 0.0, -1.6, 0.0, 2.5, 0.0];
        let (mut v0, mut a0) = ([0.0; JOINTS], [0.0; JOINTS]);
        let (mut rv, mut ra, mut rj) = (0.0f64, 0.0f64, 0.0f64);
        for t in targets {
            let v = s.step(&t, &q, dt);
            for i in 0..JOINTS {
                let a = (v[i] - v0[i]) / dt;
                rv = rv.max(v[i].abs() / FR3.qd_max[i]);
                ra = ra.max(a.abs() / FR3.qdd_max[i]);
                rj = rj.max(((a - a0[i]) / dt).abs() / FR3.qddd_max[i]);
                a0[i] = a;
                q[i] += v[i] * dt;
            }
            v0 = v;
        }
        (rv, ra, rj, v0)
    }

    #[test]
    fn steps_and_reversals_stay_within_frankas_limits() {
        // Full-speed steps of every sign, reversals, and back to rest.
        let seq = (0..6000).map(|k| {
            let s = match k / 500 {
                0 => 1.0,
                1 => -1.0,
                2 => 0.3,
                3 => -0.7,
                4 => 1.0,
                5 => 0.0,
                6 => -1.0,
                _ => 0.0,
            };
            std::array::from_fn(|i| s * FR3.qd_max[i] * 2.0)
        });
        let (v, a, j, last) = worst(seq, 1.0);
        // Acceleration and jerk within the margin; the velocity overshoots a
        // moving bound by less than 0.1 % of the limit.
        assert!(v <= MARGIN + 1e-3 && a <= MARGIN_RATE + 1e-9 && j <= MARGIN_RATE + 1e-6, "{v} {a} {j}");
        assert!(last.iter().all(|x| *x == 0.0), "not at rest: {last:?}");
        // At 10 % speed the velocity stays under 10 % of the limit.
        let (v, _, _, _) = worst((0..500).map(|_| FR3.qd_max), 0.1);
        assert!(v <= 0.1 * MARGIN + 1e-3, "{v}");
    }

    #[test]
    fn a_step_is_met_without_overshoot() {
        let mut s = Shaper::new(FR3, 1.0);
        let q = [0.0, 0.0, 0.0, -1.6, 0.0, 2.5, 0.0];
        let target = [0.5; JOINTS];
        let mut peak = 0.0f64;
        for _ in 0..1000 {
            peak = peak.max(s.step(&target, &q, 1e-3)[0]);
        }
        assert!((s.velocity()[0] - 0.5).abs() < 1e-9 && peak <= 0.5 + 1e-3, "{:?} {peak}", s.velocity());
    }

    #[test]
    fn a_joint_slows_before_its_limit() {
        let s = Shaper::new(FR3, 1.0);
        let (lo, hi) = s.bounds(0, FR3.q_max[0] - 0.01);
        // sqrt(2 * 2 * 0.01) = 0.2 rad/s.
        assert!((hi - 0.2).abs() < 1e-12 && lo < -2.0, "{lo} {hi}");
        assert_eq!(s.bounds(0, FR3.q_max[0] + 0.1).1, 0.0);
    }

    #[test]
    fn setpoints_ramp_over_one_period_and_go_stale() {
        let mut p = Setpoints::new(0.002, 0.05);
        assert_eq!(p.target(0.0), [0.0; JOINTS]);
        p.push(1.0, [1.0; JOINTS]);
        assert!((p.target(1.001)[0] - 0.5).abs() < 1e-12);
        assert_eq!(p.target(1.003)[0], 1.0);
        p.push(1.003, [0.0; JOINTS]);
        assert!((p.target(1.004)[0] - 0.5).abs() < 1e-9);
        assert_eq!(p.target(1.1), [0.0; JOINTS]);
    }
}
