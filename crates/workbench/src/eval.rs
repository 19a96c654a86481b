//! Evaluation of a tilt estimator at views not used in training: the
//! half-degree grid (beta, gamma = k + 1/2, the paper's Table 2 and Fig. 9),
//! and views off the training manifold (target off-centre, other depths).

use moment_servo_core::estimator::pose::{Tilt, view_pose};
use moment_servo_core::estimator::{EstimateError, TiltEstimator, View};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{MomentSource, SourceError};
use moment_servo_core::target::{Target, project_polygon};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use thiserror::Error;

/// Errors of an evaluation.
#[derive(Debug, Error)]
pub enum EvalError {
    #[error("view (beta, gamma) = ({beta_deg}, {gamma_deg}) deg at ({x_px}, {y_px}) px, depth {depth_m} m: {source}")]
    Render { beta_deg: f64, gamma_deg: f64, x_px: f64, y_px: f64, depth_m: f64, source: SourceError },
    #[error("view (beta, gamma) = ({beta_deg}, {gamma_deg}) deg: {source}")]
    Estimate { beta_deg: f64, gamma_deg: f64, source: EstimateError },
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
}

/// Where the target is seen: its centre at (x_px, y_px) pixels from the
/// principal point, at depth `depth_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Placement {
    pub x_px: f64,
    pub y_px: f64,
    pub depth_m: f64,
}

/// One evaluated view, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EvalPoint {
    pub beta_deg: f64,
    pub gamma_deg: f64,
    pub beta_hat_deg: f64,
    pub gamma_hat_deg: f64,
    /// Part of the target's outline falls outside the image (its moments are
    /// those of the visible part).
    pub clipped: bool,
}

impl EvalPoint {
    /// Delta beta = beta - beta_hat (the paper's Table 2 sign), degrees.
    pub fn d_beta_deg(&self) -> f64 {
        self.beta_deg - self.beta_hat_deg
    }
    pub fn d_gamma_deg(&self) -> f64 {
        self.gamma_deg - self.gamma_hat_deg
    }
}

/// Max and RMS of |Delta beta|, |Delta gamma|, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    pub n: usize,
    pub max_beta_deg: f64,
    pub max_gamma_deg: f64,
    pub rms_beta_deg: f64,
    pub rms_gamma_deg: f64,
}

impl ErrorStats {
    pub fn of(points: &[EvalPoint]) -> Self {
        let n = points.len().max(1) as f64;
        let mut s = Self { n: points.len(), max_beta_deg: 0.0, max_gamma_deg: 0.0, rms_beta_deg: 0.0, rms_gamma_deg: 0.0 };
        for p in points {
            s.max_beta_deg = s.max_beta_deg.max(p.d_beta_deg().abs());
            s.max_gamma_deg = s.max_gamma_deg.max(p.d_gamma_deg().abs());
            s.rms_beta_deg += p.d_beta_deg().powi(2);
            s.rms_gamma_deg += p.d_gamma_deg().powi(2);
        }
        s.rms_beta_deg = (s.rms_beta_deg / n).sqrt();
        s.rms_gamma_deg = (s.rms_gamma_deg / n).sqrt();
        s
    }
}

/// The half-step axis inside [-range, range]: -range + step/2, ..., range - step/2.
pub fn half_step_axis(range_deg: f64, step_deg: f64) -> Vec<f64> {
    let n = (2.0 * range_deg / step_deg).round() as usize;
    (0..n).map(|k| -range_deg + (k as f64 + 0.5) * step_deg).collect()
}

/// Evaluates `est` at every (beta, gamma) of `axis` x `axis` (beta-major),
/// the target placed as `at` with the view's orientation (see
/// [`view_pose`]), in parallel; `tick` once per view.
pub fn evaluate(
    est: &dyn TiltEstimator,
    target: &Target,
    source: &dyn MomentSource,
    axis: &[f64],
    at: Placement,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<EvalPoint>, EvalError> {
    let cam = *source.intrinsics();
    let n = axis.len();
    (0..n * n)
        .into_par_iter()
        .map(|k| {
            let (b, g) = (axis[k / n], axis[k % n]);
            let pose = view_pose(Tilt::from_deg(b, g), at.x_px / cam.px, at.y_px / cam.py, at.depth_m);
            let render = |source: SourceError| EvalError::Render {
                beta_deg: b,
                gamma_deg: g,
                x_px: at.x_px,
                y_px: at.y_px,
                depth_m: at.depth_m,
                source,
            };
            let m = source.moments(target, &pose, est.moment_order()).map_err(render)?;
            let mu = CentralMoments::from_raw(&m).map_err(|e| render(SourceError::Moments(e)))?;
            let t = est.estimate(&View { mu: &mu, c_t_o: Some(&pose) }).map_err(|source| EvalError::Estimate {
                beta_deg: b,
                gamma_deg: g,
                source,
            })?;
            tick();
            let clipped = match project_polygon(&pose, target.polygon().unwrap_or(&[])) {
                Ok(img) => img.iter().any(|q| {
                    let p = cam.to_pixel(*q);
                    !(p.u >= -0.5 && p.u <= cam.width as f64 - 0.5 && p.v >= -0.5 && p.v <= cam.height as f64 - 0.5)
                }),
                Err(_) => true,
            };
            Ok(EvalPoint { beta_deg: b, gamma_deg: g, beta_hat_deg: t.beta.to_degrees(), gamma_hat_deg: t.gamma.to_degrees(), clipped })
        })
        .collect()
}

/// The points as CSV: beta_deg, gamma_deg, beta_hat_deg, gamma_hat_deg,
/// d_beta_deg, d_gamma_deg.
pub fn points_csv(points: &[EvalPoint]) -> String {
    let mut s = String::from("beta_deg,gamma_deg,beta_hat_deg,gamma_hat_deg,d_beta_deg,d_gamma_deg\n");
    for p in points {
        let _ = writeln!(
            s,
            "{:?},{:?},{:?},{:?},{:?},{:?}",
            p.beta_deg,
            p.gamma_deg,
            p.beta_hat_deg,
            p.gamma_hat_deg,
            p.d_beta_deg(),
            p.d_gamma_deg()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_step_axis_is_the_papers() {
        let a = half_step_axis(40.0, 1.0);
        assert_eq!(a.len(), 80);
        assert_eq!((a[0], a[79]), (-39.5, 39.5));
    }

    #[test]
    fn stats_are_max_and_rms() {
        let p = |b: f64, bh: f64| EvalPoint { beta_deg: b, gamma_deg: 0.0, beta_hat_deg: bh, gamma_hat_deg: 0.0, clipped: false };
        let s = ErrorStats::of(&[p(1.0, 1.3), p(2.0, 1.6)]);
        assert!((s.max_beta_deg - 0.4).abs() < 1e-12);
        assert!((s.rms_beta_deg - (0.125f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_gamma_deg, 0.0);
    }
}
