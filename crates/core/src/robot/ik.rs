//! Differential inverse kinematics by damped least squares, within joint
//! position and velocity limits; and pose inverse kinematics built on it.
//!
//! The task is always a body twist of the tip (the camera): [c_v; c_w] in the
//! tip frame, as the visual servoing law produces it.

use super::RobotError;
use super::kinematics::Robot;
use super::se3;
use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Vector6};

/// Settings of the damped least squares solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Damping switches on when the smallest singular value of J falls
    /// below this (units of J: m/rad and 1).
    pub singular_threshold: f64,
    /// Largest damping factor lambda, reached at a singularity.
    pub max_damping: f64,
    /// Gauss-Newton refinements of one control step (see [`DiffIk::solve`]).
    pub refinements: usize,
    /// Stop refining when the remaining body error is below this (m and rad).
    pub tolerance: f64,
    /// Gain k of the null-space motion of a redundant arm (more joints than
    /// the twist's 6), rad^2/s: each step also asks for
    /// z = -k dt grad H(q), H(q) = 1/2 sum_i ((q_i - c_i)/h_i)^2 with c_i the
    /// middle of joint i's range and h_i its half-width (Liegeois 1977), and
    /// the damped least squares keeps of z only what does not change the
    /// twist. Unused with 6 joints or fewer.
    pub null_space_gain: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self { singular_threshold: 0.02, max_damping: 0.02, refinements: 3, tolerance: 1e-12, null_space_gain: 1.0 }
    }
}

/// What [`DiffIk`] produced for one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint velocities to hold during the step, rad/s.
    pub qd: DVector<f64>,
    /// The fraction of the asked twist that is realized (1: all of it; < 1
    /// when the clamped solver scaled the twist down to respect velocity limits).
    pub twist_scale: f64,
    /// Joints held at a bound (position or velocity) by the clamped solver.
    pub clamped: Vec<usize>,
    /// Norm of the remaining body error at the end of the step (m and rad,
    /// summed as one 6-vector), after the refinements.
    pub residual: f64,
}

/// Damped least squares differential IK for one robot.
#[derive(Debug, Clone)]
pub struct DiffIk<'a> {
    pub robot: &'a Robot,
    pub options: IkOptions,
}

/// The damping of the damped least squares solution for smallest singular
/// value `s_min`: lambda^2 = (1 - (s_min/eps)^2) lambda_max^2 below eps, 0
/// above (Nakamura and Hanafusa 1986; Chiaverini, Siciliano, Egeland 1994).
fn damping_sq(s_min: f64, opts: &IkOptions) -> f64 {
    if s_min >= opts.singular_threshold {
        0.0
    } else {
        let r = s_min / opts.singular_threshold;
        (1.0 - r * r) * opts.max_damping * opts.max_damping
    }
}

/// Damped least squares solution of J x = e with x_i held at `fixed[i]` where
/// `Some`, nearest to the preferred step `z` (zero when `None`):
/// x_free = z_f + J_f^T (J_f J_f^T + lambda^2 I)^-1 (e - J_c x_c - J_f z_f),
/// the minimiser of |J x - e|^2 + lambda^2 |x - z|^2. For lambda -> 0 this is
/// J^+ e + (I - J^+ J) z: z moves the joints only in the null space of J.
fn dls(j: &DMatrix<f64>, e: &Vector6<f64>, fixed: &[Option<f64>], z: Option<&DVector<f64>>, opts: &IkOptions) -> DVector<f64> {
    let n = j.ncols();
    let mut jf = j.clone();
    let mut rhs = DVector::from_column_slice(e.as_slice());
    for (i, f) in fixed.iter().enumerate() {
        if let Some(v) = f {
            rhs -= j.column(i) * *v;
            jf.column_mut(i).fill(0.0);
        }
    }
    if let Some(z) = z {
        rhs -= &jf * z;
    }
    let jjt: Matrix6<f64> = (&jf * jf.transpose()).fixed_view::<6, 6>(0, 0).into_owned();
    // Singular values of J_f are the square roots of the eigenvalues of J_f J_f^T.
    let s_min = jjt.symmetric_eigenvalues().iter().copied().fold(f64::INFINITY, f64::min).max(0.0).sqrt();
    let a = jjt + Matrix6::identity() * (damping_sq(s_min, opts) + 1e-15);
    let y = a.cholesky().map(|c| c.solve(&Vector6::from_column_slice(rhs.as_slice()))).unwrap_or_else(|| {
        // Numerically singular even with damping: fall back to the pseudo-inverse.
        a.pseudo_inverse(1e-12).map(|p| p * Vector6::from_column_slice(rhs.as_slice())).unwrap_or_else(|_| Vector6::zeros())
    });
    let mut x = jf.transpose() * DVector::from_column_slice(y.as_slice());
    if let Some(z) = z {
        x += z;
    }
    for (i, f) in fixed.iter().enumerate() {
        if let Some(v) = f {
            x[i] = *v;
        }
    }
    debug_assert_eq!(x.len(), n);
    x
}

/// Damped least squares with box bounds lo <= x <= hi, by clamping: solve,
/// hold the joint that overshoots its bound the most at that bound, solve for
/// the others, until none overshoots (at most n rounds). `z` is the preferred
/// step of [`dls`].
fn dls_bounded(
    j: &DMatrix<f64>,
    e: &Vector6<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
    z: Option<&DVector<f64>>,
    opts: &IkOptions,
) -> (DVector<f64>, Vec<usize>) {
    let n = j.ncols();
    let mut fixed: Vec<Option<f64>> = vec![None; n];
    let mut clamped = Vec::new();
    loop {
        let x = dls(j, e, &fixed, z, opts);
        let mut worst: Option<(usize, f64, f64)> = None;
        for i in 0..n {
            if fixed[i].is_some() {
                continue;
            }
            let (over, bound) = if x[i] > hi[i] {
                (x[i] - hi[i], hi[i])
            } else if x[i] < lo[i] {
                (lo[i] - x[i], lo[i])
            } else {
                continue;
            };
            if worst.is_none_or(|w| over > w.1) {
                worst = Some((i, over, bound));
            }
        }
        match worst {
            None => return (x, clamped),
            Some((i, _, bound)) => {
                fixed[i] = Some(bound);
                clamped.push(i);
                if clamped.len() == n {
                    let x = dls(j, e, &fixed, z, opts);
                    return (x, clamped);
                }
            }
        }
    }
}

impl<'a> DiffIk<'a> {
    pub fn new(robot: &'a Robot) -> Self {
        Self { robot, options: IkOptions::default() }
    }

    fn check_inputs(&self, q: &DVector<f64>, twist: &Vector6<f64>, dt: f64) -> Result<(), RobotError> {
        self.robot.check_configuration(q)?;
        if let Some(i) = twist.iter().position(|v| !v.is_finite()) {
            return Err(RobotError::BadTwist { index: i, value: twist[i] });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(RobotError::BadPeriod { dt_s: dt });
        }
        Ok(())
    }

    /// Joint displacement dq over one step so that the tip reaches
    /// b_T_c(q) exp(dt [twist]) (the pose a constant body twist reaches in dt),
    /// within lo <= dq <= hi. Gauss-Newton on the body error
    /// e = log(b_T_c(q + dq)^-1 b_T_target), each increment a bounded damped
    /// least squares solve of c_J(q + dq) delta = e. The first increment alone is
    /// the classic q_dot = J^+ twist; the refinements remove the O(dt^2) error
    /// of holding q_dot constant while J changes. On a redundant arm (n > 6)
    /// the first increment also carries the null-space step
    /// z = -k dt grad H(q) of [`IkOptions::null_space_gain`]; the refinements
    /// are minimum-norm corrections, so they keep it.
    fn step(
        &self,
        q: &DVector<f64>,
        target: &Isometry3<f64>,
        lo: &DVector<f64>,
        hi: &DVector<f64>,
        dt: f64,
    ) -> (DVector<f64>, Vec<usize>, f64) {
        let n = q.len();
        let mut dq = DVector::zeros(n);
        let mut clamped = Vec::new();
        let null = (n > 6).then(|| self.null_space_step(q, dt));
        for k in 0..self.options.refinements.max(1) {
            let qc = q + &dq;
            let (t, j) = self.robot.jacobian_tip(&qc);
            let e = se3::log(&(t.inverse() * target));
            if e.norm() < self.options.tolerance {
                break;
            }
            let z = if k == 0 { null.as_ref() } else { None };
            let (delta, c) = dls_bounded(&j, &e, &(lo - &dq), &(hi - &dq), z, &self.options);
            dq += delta;
            for i in c {
                if !clamped.contains(&i) {
                    clamped.push(i);
                }
            }
        }
        let t = self.robot.fk(&(q + &dq));
        let residual = se3::log(&(t.inverse() * target)).norm();
        (dq, clamped, residual)
    }

    /// The null-space step towards mid-range over `dt`:
    /// z_i = -k dt (q_i - c_i) / h_i^2, the gradient of
    /// H(q) = 1/2 sum_i ((q_i - c_i)/h_i)^2 (c_i the middle of joint i's
    /// range, h_i its half-width) scaled by -k dt.
    fn null_space_step(&self, q: &DVector<f64>, dt: f64) -> DVector<f64> {
        let k = self.options.null_space_gain;
        DVector::from_iterator(
            q.len(),
            self.robot.limits().iter().zip(q.iter()).map(|(l, &qi)| {
                let (c, h) = (0.5 * (l.upper + l.lower), 0.5 * (l.upper - l.lower));
                if h.is_finite() && h > 0.0 { -k * dt * (qi - c) / (h * h) } else { 0.0 }
            }),
        )
    }

    /// Bounds on dq over a step of `dt`: the position limits and +-v_max dt.
    fn bounds(&self, q: &DVector<f64>, dt: f64) -> (DVector<f64>, DVector<f64>) {
        let l = self.robot.limits();
        let lo = DVector::from_iterator(q.len(), (0..q.len()).map(|i| (l[i].lower - q[i]).max(-l[i].velocity * dt).min(0.0)));
        let hi = DVector::from_iterator(q.len(), (0..q.len()).map(|i| (l[i].upper - q[i]).min(l[i].velocity * dt).max(0.0)));
        (lo, hi)
    }

    /// Checked variant: the joint velocities that realize the tip body twist
    /// `twist` ([c_v; c_w], tip frame) over one control step of `dt` seconds,
    /// or an error naming the first joint that would leave its position range
    /// or exceed its velocity limit. No bound is applied, so the result is
    /// the damped least squares solution itself.
    pub fn solve(&self, q: &DVector<f64>, twist: &Vector6<f64>, dt: f64) -> Result<IkSolution, RobotError> {
        self.check_inputs(q, twist, dt)?;
        self.robot.check_limits(q)?;
        let target = self.robot.fk(q) * se3::exp(&(twist * dt));
        let n = q.len();
        let inf = DVector::from_element(n, f64::INFINITY);
        let (dq, _, residual) = self.step(q, &target, &(-&inf), &inf, dt);
        let qd = dq / dt;
        let names = self.robot.joint_names();
        for (i, l) in self.robot.limits().iter().enumerate() {
            if qd[i].abs() > l.velocity {
                return Err(RobotError::VelocityLimit { joint: names[i].into(), value: qd[i], limit: l.velocity });
            }
            let next = q[i] + qd[i] * dt;
            if !l.contains(next) {
                return Err(RobotError::PositionLimit { joint: names[i].into(), value: next, lower: l.lower, upper: l.upper });
            }
        }
        Ok(IkSolution { qd, twist_scale: 1.0, clamped: Vec::new(), residual })
    }

    /// Clamped variant: never fails on limits. If the unbounded solution
    /// exceeds a velocity limit, the whole twist is scaled down by the factor
    /// that brings the worst joint to its limit (the camera keeps its
    /// direction of motion, only slower); then any joint that would still
    /// leave its position range or exceed its speed is held at the bound and
    /// the others solve for the rest of the twist. A joint already outside its
    /// range may stay where it is or move back in, not further out.
    pub fn solve_clamped(&self, q: &DVector<f64>, twist: &Vector6<f64>, dt: f64) -> Result<IkSolution, RobotError> {
        self.check_inputs(q, twist, dt)?;
        let n = q.len();
        let t0 = self.robot.fk(q);
        let inf = DVector::from_element(n, f64::INFINITY);
        let (dq_free, _, _) = self.step(q, &(t0 * se3::exp(&(twist * dt))), &(-&inf), &inf, dt);
        let mut scale: f64 = 1.0;
        for (i, l) in self.robot.limits().iter().enumerate() {
            let v = (dq_free[i] / dt).abs();
            if v > l.velocity {
                scale = scale.min(l.velocity / v);
            }
        }
        let (lo, hi) = self.bounds(q, dt);
        let target = t0 * se3::exp(&(twist * (dt * scale)));
        let (dq, clamped, residual) = self.step(q, &target, &lo, &hi, dt);
        Ok(IkSolution { qd: dq / dt, twist_scale: scale, clamped, residual })
    }
}

/// Settings of the pose inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseIkOptions {
    pub max_iterations: usize,
    /// Converged when the body error is below this (m and rad).
    pub tolerance: f64,
    /// Largest change of any joint per iteration, rad.
    pub max_step: f64,
}

impl Default for PoseIkOptions {
    fn default() -> Self {
        Self { max_iterations: 500, tolerance: 1e-10, max_step: 0.2 }
    }
}

impl Robot {
    /// Inverse kinematics of a pose: q within the position limits with
    /// b_T_tip(q) = `b_t_target`, found from `seed` by Gauss-Newton on the body
    /// error with the bounded damped least squares step of [`DiffIk`] (each
    /// step at most `max_step` per joint). The branch (elbow, wrist, shoulder)
    /// is the seed's. Errors with [`RobotError::Unreachable`] and the
    /// remaining error when it does not converge.
    pub fn inverse_kinematics(
        &self,
        b_t_target: &Isometry3<f64>,
        seed: &DVector<f64>,
        opts: &PoseIkOptions,
    ) -> Result<DVector<f64>, RobotError> {
        self.check_configuration(seed)?;
        let ik = DiffIk { robot: self, options: IkOptions { refinements: 1, ..IkOptions::default() } };
        let mut q = self.clamp_to_limits(seed);
        let l = self.limits();
        for _ in 0..opts.max_iterations {
            let (t, j) = self.jacobian_tip(&q);
            let err = se3::log(&(t.inverse() * b_t_target));
            if err.norm() < opts.tolerance {
                return Ok(q);
            }
            let lo = DVector::from_iterator(q.len(), (0..q.len()).map(|i| (l[i].lower - q[i]).max(-opts.max_step)));
            let hi = DVector::from_iterator(q.len(), (0..q.len()).map(|i| (l[i].upper - q[i]).min(opts.max_step)));
            // Levenberg-Marquardt-like: damping no larger than the error, so the
            // last iterations are Gauss-Newton steps even near a singularity.
            let o = IkOptions { max_damping: ik.options.max_damping.min(err.norm()), ..ik.options };
            let (mut dq, _) = dls_bounded(&j, &err, &lo, &hi, None, &o);
            // Keep the direction if a step is too long (damped Newton).
            let m = dq.amax();
            if m > opts.max_step {
                dq *= opts.max_step / m;
            }
            q += dq;
            q = self.clamp_to_limits(&q);
        }
        let (t, _) = self.jacobian_tip(&q);
        let err = se3::log(&(t.inverse() * b_t_target));
        if err.norm() < opts.tolerance * 10.0 {
            return Ok(q);
        }
        Err(RobotError::Unreachable { position_error_m: err.fixed_rows::<3>(0).norm(), rotation_error_rad: err.fixed_rows::<3>(3).norm() })
    }
}
