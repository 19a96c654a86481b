//! The IBVS law u = -K J^-1 (s - s*) (the paper's eq. 29), a PD variant, and
//! velocity saturation that keeps the twist's direction.

use crate::moments::{Alpha, MomentError};
use nalgebra::{Matrix6, SVD, U6, Vector6};
use thiserror::Error;

/// Why the controller could not produce a command.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    #[error(transparent)]
    Moments(#[from] MomentError),
    #[error(transparent)]
    Alpha(#[from] Alpha),
    #[error("the interaction matrix is singular or ill-conditioned (cond of J scaled by the tolerances = {cond:.3e} > {max:.1e})")]
    IllConditioned { cond: f64, max: f64 },
    #[error("a feature or the interaction matrix is not finite")]
    NotFinite,
    #[error("no invariant number {0}: the pair's indices run from 1 to 14 (c1..c10, S_x, S_y, P_x, P_y)")]
    NoSuchInvariant(usize),
}

/// Most sweeps of the SVD's implicit QR iteration. nalgebra's `SVD::new`
/// iterates without a bound, and on a matrix with a NaN it never ends; a
/// 6 x 6 matrix of finite entries converges in a few dozen.
const SVD_MAX_ITERATIONS: usize = 10_000;

/// J = U diag(sigma) V^T, or `None` where J is not finite or the iteration
/// does not converge within [`SVD_MAX_ITERATIONS`].
fn svd(j: &Matrix6<f64>, vectors: bool) -> Option<SVD<f64, U6, U6>> {
    if !j.iter().all(|x| x.is_finite()) {
        return None;
    }
    SVD::try_new(*j, vectors, vectors, f64::EPSILON, SVD_MAX_ITERATIONS)
}

/// cond(J) = sigma_max / sigma_min (infinite when singular, NaN when J is
/// not finite or its SVD does not converge).
pub fn condition_number(j: &Matrix6<f64>) -> f64 {
    let Some(d) = svd(j, false) else { return f64::NAN };
    let (mx, mn) = d.singular_values.iter().fold((0.0f64, f64::INFINITY), |(a, b), &s| (a.max(s), b.min(s)));
    if mn > 0.0 { mx / mn } else { f64::INFINITY }
}

/// J^+ = V diag(1/sigma_i if sigma_i > threshold sigma_max, else 0) U^T
/// with J = U diag(sigma) V^T: the Moore-Penrose pseudo-inverse with the
/// singular values below `threshold` times the largest one dropped (as
/// `vpMatrix::pseudoInverse(svThreshold)`). The zero matrix for J = 0;
/// `None` where J is not finite or its SVD does not converge.
pub fn truncated_pseudo_inverse(j: &Matrix6<f64>, threshold: f64) -> Option<Matrix6<f64>> {
    let d = svd(j, true)?;
    // nalgebra's pseudo-inverse zeroes every singular value <= eps.
    let eps = (threshold * d.singular_values.max()).max(0.0);
    d.pseudo_inverse(eps).ok()
}

/// cond(T^-1 J), T = diag(tol): the condition number of J with each row
/// divided by its feature's convergence tolerance, so that it no longer
/// depends on the units of the features. A row in raw units (x_n in metres,
/// an invariant without a unit, alpha in radians) can be orders of magnitude
/// apart from another, which makes cond(J) large where the law is perfectly
/// well posed; scaled, every row counts in tolerances per unit twist.
pub fn scaled_condition_number(j: &Matrix6<f64>, tol: &Vector6<f64>) -> f64 {
    let mut js = *j;
    for r in 0..6 {
        js.row_mut(r).scale_mut(1.0 / tol[r]);
    }
    condition_number(&js)
}

/// The conditioning of one step: cond(J) in raw units (logged, as in
/// docs/explanation/paper.md) and of J scaled by the tolerances (the stop rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditioning {
    pub raw: f64,
    pub scaled: f64,
}

/// How the law inverts J.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Inverse {
    /// u = -J^-1 (K e), J^-1 by LU with partial pivoting: the paper's eq. 29.
    /// A J whose scaled condition number exceeds [`Law::max_condition`] is
    /// refused (`ill_conditioned`).
    #[default]
    Exact,
    /// u = -J^+ (K e) with the truncated Moore-Penrose pseudo-inverse
    /// J^+ = V diag(1/sigma_i if sigma_i > threshold sigma_max, else 0) U^T,
    /// J = U diag(sigma) V^T, judged on J in raw units. This is ViSP's
    /// vpServo (`vpMatrix::pseudoInverse` with its default threshold 1e-6,
    /// [`Inverse::VISP`]): near a singularity of the features the weakest
    /// direction is dropped rather than amplified, and no J is refused.
    Truncated { threshold: f64 },
}

impl Inverse {
    /// ViSP's vpServo: the pseudo-inverse with singular values below 1e-6
    /// sigma_max dropped.
    pub const VISP: Inverse = Inverse::Truncated { threshold: 1e-6 };

    /// The name on the command line: `lu` or `pinv` (ViSP's threshold).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "lu" | "exact" => Some(Inverse::Exact),
            "pinv" => Some(Inverse::VISP),
            _ => None,
        }
    }
}

/// Gains and limits of the law.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Law {
    /// Proportional gain K (1/s); the paper's 0.6.
    pub gain: f64,
    /// Derivative gain K_d (dimensionless); 0 gives the paper's P law.
    #[serde(default)]
    pub derivative_gain: f64,
    /// Largest linear speed of the camera, m/s.
    pub max_linear_m_s: f64,
    /// Largest angular speed of the camera, rad/s.
    pub max_angular_rad_s: f64,
    /// Largest condition number accepted, of J scaled by the feature
    /// tolerances ([`scaled_condition_number`]). The default, 1e10, refuses
    /// only a numerically singular J: f64 rounding (1e-16) then still leaves
    /// the solution of J u = -K e six correct digits. A law that crosses a
    /// singularity of its features passes through it, saturated, as ViSP's
    /// vpServo does.
    pub max_condition: f64,
    /// How J is inverted ([`Inverse`]); the paper's J^-1 by default.
    #[serde(default)]
    pub inverse: Inverse,
}

impl Default for Law {
    fn default() -> Self {
        Self { gain: 0.6, derivative_gain: 0.0, max_linear_m_s: 0.1, max_angular_rad_s: 0.8, max_condition: 1e10, inverse: Inverse::Exact }
    }
}

impl Law {
    /// u = -J^-1 (K e + K_d de/dt) (or J^+ with [`Inverse::Truncated`]), de/dt by the backward difference (e - e_prev)/dt,
    /// then scaled down as a whole so |v| <= max_linear and |w| <= max_angular
    /// (the direction is kept, so the straight-line behaviour of a decoupled
    /// law survives saturation). Returns the twist [v; w] of the camera in its
    /// own frame, and its conditioning. `tol` holds each feature's
    /// convergence tolerance, in the units of e: the law refuses when
    /// cond(diag(tol)^-1 J) exceeds `max_condition` ([`scaled_condition_number`]).
    pub fn twist(
        &self,
        j: &Matrix6<f64>,
        e: &Vector6<f64>,
        e_prev: Option<&Vector6<f64>>,
        dt_s: f64,
        tol: &Vector6<f64>,
    ) -> Result<(Vector6<f64>, Conditioning), ControlError> {
        if !(j.iter().all(|x| x.is_finite()) && e.iter().all(|x| x.is_finite())) {
            return Err(ControlError::NotFinite);
        }
        let cond = scaled_condition_number(j, tol);
        if self.inverse == Inverse::Exact && !(cond <= self.max_condition) {
            return Err(ControlError::IllConditioned { cond, max: self.max_condition });
        }
        let conditioning = Conditioning { raw: condition_number(j), scaled: cond };
        let mut drive = e * self.gain;
        if let (Some(p), true) = (e_prev, self.derivative_gain != 0.0 && dt_s > 0.0) {
            drive += (e - p) * (self.derivative_gain / dt_s);
        }
        let u = match self.inverse {
            Inverse::Exact => -j.lu().solve(&drive).ok_or(ControlError::IllConditioned { cond, max: self.max_condition })?,
            Inverse::Truncated { threshold } => -truncated_pseudo_inverse(j, threshold).ok_or(ControlError::NotFinite)? * drive,
        };
        if !u.iter().all(|x| x.is_finite()) {
            return Err(ControlError::NotFinite);
        }
        Ok((self.saturate(u), conditioning))
    }

    /// Scales u as a whole into the speed limits: u min(1, v_max/|v|,
    /// w_max/|w|). Infinite limits saturate nothing (ViSP's vpServo has no
    /// saturation).
    pub fn saturate(&self, u: Vector6<f64>) -> Vector6<f64> {
        let v = u.fixed_rows::<3>(0).norm();
        let w = u.fixed_rows::<3>(3).norm();
        let k = |max: f64, x: f64| if x > 0.0 { max / x } else { f64::INFINITY };
        u * k(self.max_linear_m_s, v).min(k(self.max_angular_rad_s, w)).min(1.0)
    }

    /// The law without speed limits (v_max = w_max = infinity).
    pub fn unsaturated(self) -> Self {
        Self { max_linear_m_s: f64::INFINITY, max_angular_rad_s: f64::INFINITY, ..self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoupled_law_is_exponential_decrease() {
        let j = -Matrix6::identity();
        let e = Vector6::new(0.01, -0.02, 0.0, 0.05, 0.0, 0.1);
        let (u, cond) = Law::default().twist(&j, &e, None, 0.05, &Vector6::repeat(1.0)).unwrap();
        assert_eq!((cond.raw, cond.scaled), (1.0, 1.0));
        // ė = J u = -K e
        assert!((j * u + e * 0.6).norm() < 1e-15);
    }

    #[test]
    fn saturation_keeps_direction() {
        let law = Law { max_linear_m_s: 0.01, ..Law::default() };
        let u = law.saturate(Vector6::new(0.1, 0.0, 0.0, 0.0, 0.2, 0.0));
        assert!((u[0] - 0.01).abs() < 1e-15 && (u[4] - 0.02).abs() < 1e-15);
    }

    #[test]
    fn singular_and_nan_are_errors() {
        let mut j = Matrix6::identity();
        j[(5, 5)] = 0.0;
        let e = Vector6::repeat(0.1);
        let tol = Vector6::repeat(1.0);
        assert!(matches!(Law::default().twist(&j, &e, None, 0.05, &tol), Err(ControlError::IllConditioned { .. })));
        let mut e2 = e;
        e2[2] = f64::NAN;
        assert_eq!(Law::default().twist(&Matrix6::identity(), &e2, None, 0.05, &tol), Err(ControlError::NotFinite));
    }

    /// Rows of very different units: raw cond(J) is 1e12, but with each row
    /// in units of its tolerance the matrix is the identity and the law runs.
    #[test]
    fn conditioning_is_judged_without_units() {
        let j = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, 1e-12, 1.0, 1.0));
        let tol = Vector6::new(1.0, 1.0, 1.0, 1e-12, 1.0, 1.0);
        assert!((condition_number(&j) / 1e12 - 1.0).abs() < 1e-9);
        let (_, c) = Law::default().twist(&j, &Vector6::repeat(1e-13), None, 0.05, &tol).unwrap();
        assert!((c.scaled - 1.0).abs() < 1e-12 && c.raw > 1e11);
        // The same J judged in raw units (every tolerance 1) is refused.
        assert!(Law::default().twist(&j, &Vector6::repeat(1e-13), None, 0.05, &Vector6::repeat(1.0)).is_err());
    }

    /// With a well-conditioned J the truncated pseudo-inverse is J^-1; near
    /// a singularity it drops the weak direction that LU amplifies, and a
    /// singular J is not refused.
    #[test]
    fn truncated_pseudo_inverse_drops_weak_directions() {
        let j = Matrix6::new(
            -1.0, 0.2, 0.0, 0.1, 0.0, 0.0, //
            0.0, -1.0, 0.3, 0.0, 0.2, 0.0, //
            0.1, 0.0, -2.0, 0.0, 0.0, 0.5, //
            0.0, 0.0, 0.0, 1.0, 0.1, 0.0, //
            0.3, 0.0, 0.0, 0.0, 0.7, 0.0, //
            0.0, 0.1, 0.0, 0.2, 0.0, -1.5,
        );
        let p = truncated_pseudo_inverse(&j, 1e-6).unwrap();
        assert!((p * j - Matrix6::identity()).amax() < 1e-12);
        // diag(1, 1, 1, 1, 1, 1e-8): the last direction is below 1e-6 sigma_max.
        let weak = Matrix6::from_diagonal(&Vector6::new(1.0, 2.0, 1.0, 1.0, 1.0, 1e-8));
        let p = truncated_pseudo_inverse(&weak, 1e-6).unwrap();
        assert_eq!(p[(5, 5)], 0.0);
        assert!((p[(1, 1)] - 0.5).abs() < 1e-15);
        let law = Law { inverse: Inverse::VISP, ..Law::default() };
        let e = Vector6::repeat(1e-3);
        let (u, c) = law.twist(&weak, &e, None, 0.05, &Vector6::repeat(1.0)).unwrap();
        assert!(c.scaled > 1e7 && u[5] == 0.0 && (u[0] + 0.6e-3).abs() < 1e-15);
        let mut singular = Matrix6::identity();
        singular[(2, 2)] = 0.0;
        assert!(law.twist(&singular, &e, None, 0.05, &Vector6::repeat(1.0)).is_ok());
        assert!(Law::default().twist(&singular, &e, None, 0.05, &Vector6::repeat(1.0)).is_err());
        assert_eq!(truncated_pseudo_inverse(&Matrix6::zeros(), 1e-6), Some(Matrix6::zeros()));
        assert_eq!(Inverse::parse("pinv"), Some(Inverse::VISP));
        assert_eq!(Inverse::parse("lu"), Some(Inverse::Exact));
        assert_eq!(Inverse::parse("qr"), None);
    }

    /// A J with a NaN (a depth estimate gone NaN) is answered at once:
    /// nalgebra's unbounded SVD never returns on it, and the loop logs
    /// cond(J) even for a step whose law failed.
    #[test]
    fn a_nan_interaction_matrix_is_refused_not_iterated() {
        let mut j = -Matrix6::identity();
        j[(0, 2)] = f64::NAN;
        assert!(condition_number(&j).is_nan());
        assert!(scaled_condition_number(&j, &Vector6::repeat(1e-3)).is_nan());
        assert_eq!(truncated_pseudo_inverse(&j, 1e-6), None);
        let e = Vector6::repeat(1e-3);
        for law in [Law::default(), Law { inverse: Inverse::VISP, ..Law::default() }] {
            assert_eq!(law.twist(&j, &e, None, 0.05, &Vector6::repeat(1.0)), Err(ControlError::NotFinite));
        }
    }

    #[test]
    fn unsaturated_law_keeps_large_twists() {
        let u = Vector6::new(3.0, 0.0, 0.0, 0.0, 5.0, 0.0);
        assert_eq!(Law::default().unsaturated().saturate(u), u);
        assert_eq!(Law::default().unsaturated().saturate(Vector6::zeros()), Vector6::zeros());
    }
}
