//! The files of a run: `log.csv` written row by row as the run goes (a killed
//! run leaves a valid prefix), and the summary.

use super::{Method, Outcome, Step};
use nalgebra::{Isometry3, Vector3, Vector6};
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// A step's value read for the log.
type Read<T> = fn(&Step) -> T;

/// A six-vector's columns: prefix, the columns' suffixes, and how the
/// vector is read from a step.
type VectorColumns = (&'static str, [&'static str; 6], Read<Vector6<f64>>);

/// The six-vector columns before the joints.
const VECTORS: [VectorColumns; 4] = [
    ("s", FEATURES, |s| s.s),
    ("s_star", FEATURES, |s| s.s_star),
    ("e", FEATURES, |s| s.e),
    ("u", ["vx", "vy", "vz", "wx", "wy", "wz"], |s| s.u),
];

const FEATURES: [&str; 6] = ["1", "2", "3", "4", "5", "6"];

/// The scalar columns after the joints, each with how it is read from a step.
const SCALARS: [(&str, Read<f64>); 25] = [
    ("cam_x_m", |s| s.b_t_c.translation.vector.x),
    ("cam_y_m", |s| s.b_t_c.translation.vector.y),
    ("cam_z_m", |s| s.b_t_c.translation.vector.z),
    ("cam_qw", |s| s.b_t_c.rotation.w),
    ("cam_qx", |s| s.b_t_c.rotation.i),
    ("cam_qy", |s| s.b_t_c.rotation.j),
    ("cam_qz", |s| s.b_t_c.rotation.k),
    ("beta_true_deg", |s| s.beta_true.to_degrees()),
    ("gamma_true_deg", |s| s.gamma_true.to_degrees()),
    ("beta_est_deg", |s| s.beta_est.to_degrees()),
    ("gamma_est_deg", |s| s.gamma_est.to_degrees()),
    ("z_true_m", |s| s.z_true),
    ("z_est_m", |s| s.z_est),
    ("a_true", |s| s.plane_true.a),
    ("b_true", |s| s.plane_true.b),
    ("c_true", |s| s.plane_true.c),
    ("a_est", |s| s.plane_est.a),
    ("b_est", |s| s.plane_est.b),
    ("c_est", |s| s.plane_est.c),
    ("cond_j", |s| s.cond),
    ("cond_j_scaled", |s| s.cond_scaled),
    ("border_px", |s| s.border_px),
    ("step_s", |s| s.step_s),
    ("latency_s", |s| s.latency_s),
    ("deadline_missed", |s| if s.deadline_missed { 1.0 } else { 0.0 }),
];

/// The CSV header: one column per logged number, in the order of `VECTORS`,
/// the joints and `SCALARS`, as `row` writes them.
pub fn header(n_joints: usize) -> Vec<String> {
    let mut h = vec!["t_s".to_string()];
    for (prefix, suffixes, _) in VECTORS {
        h.extend(suffixes.iter().map(|x| format!("{prefix}_{x}")));
    }
    h.extend((1..=n_joints).map(|k| format!("q{k}_rad")));
    h.extend((1..=n_joints).map(|k| format!("qd{k}_rad_s")));
    h.extend(SCALARS.iter().map(|(name, _)| name.to_string()));
    h
}

/// One step's numbers, one per column of [`header`] (the joints NaN when the
/// plant has none): the values `log.csv` writes, unrounded.
pub fn row(s: &Step, n_joints: usize) -> Vec<f64> {
    let mut r = vec![s.t_s];
    for (_, _, read) in VECTORS {
        r.extend(read(s).iter());
    }
    match &s.joints {
        Some((q, qd)) => {
            r.extend(q.iter().take(n_joints));
            r.extend(qd.iter().take(n_joints));
        }
        None => r.extend(std::iter::repeat_n(f64::NAN, 2 * n_joints)),
    }
    r.extend(SCALARS.iter().map(|(_, read)| read(s)));
    r
}

/// `log.csv`, flushed after every row.
pub struct CsvLog {
    out: BufWriter<File>,
    n_joints: usize,
}

impl CsvLog {
    pub fn create(path: &Path, n_joints: usize) -> std::io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{}", header(n_joints).join(","))?;
        out.flush()?;
        Ok(Self { out, n_joints })
    }

    /// Appends one step as one complete line and flushes it.
    pub fn write(&mut self, s: &Step) -> std::io::Result<()> {
        let line: Vec<String> =
            row(s, self.n_joints).iter().map(|v| if v.is_nan() { String::new() } else { format!("{v:.10e}") }).collect();
        writeln!(self.out, "{}", line.join(","))?;
        self.out.flush()
    }
}

/// Pose error of the camera against the desired camera: translation (mm) and
/// rotation angle (degrees) of c_T_o against cd_T_o.
pub fn pose_error(c_t_o: &Isometry3<f64>, cd_t_o: &Isometry3<f64>) -> (f64, f64) {
    // cd_T_c = cd_T_o o_T_c: the current camera in the desired camera's frame.
    let cd_t_c = cd_t_o * c_t_o.inverse();
    (cd_t_c.translation.vector.norm() * 1e3, cd_t_c.rotation.angle().to_degrees())
}

/// Least-squares fit of log ||e(t)|| = log e0 - lambda t over the run while the
/// error is above 1e-3 of its start: lambda (1/s) and R^2. A law with
/// J^-1 = J^-1 exactly gives lambda = K and R^2 = 1.
pub fn exponential_fit(t: &[f64], norm: &[f64]) -> Option<(f64, f64)> {
    let n0 = *norm.first()?;
    let pts: Vec<(f64, f64)> = t.iter().zip(norm).filter(|(_, n)| **n > 1e-3 * n0 && **n > 0.0).map(|(&t, &n)| (t, n.ln())).collect();
    if pts.len() < 3 {
        return None;
    }
    let m = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / m, sy / m);
    let (sxx, sxy, syy) =
        pts.iter().fold((0.0, 0.0, 0.0), |(a, b, c), p| (a + (p.0 - mx).powi(2), b + (p.0 - mx) * (p.1 - my), c + (p.1 - my).powi(2)));
    if sxx == 0.0 || syy == 0.0 {
        return None;
    }
    Some((-sxy / sxx, sxy * sxy / (sxx * syy)))
}

/// The median of the finite values: the middle one of the n sorted, or the
/// mean of the two middle ones for even n; NaN when there are none.
pub fn median(values: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub method: Method,
    pub scene: String,
    pub outcome: &'static str,
    pub reason: super::StopReason,
    pub detail: String,
    pub steps: usize,
    pub time_s: f64,
    pub final_feature_error: [f64; 6],
    pub final_pose_error_mm: f64,
    pub final_pose_error_deg: f64,
    pub path_length_m: f64,
    pub straight_distance_m: f64,
    pub path_ratio: f64,
    pub min_border_distance_px: f64,
    /// Smallest clearance of the arm to the table and the card over the
    /// run, metres; `null` for a plant that does not know it.
    pub min_clearance_m: Option<f64>,
    pub max_cond_j: f64,
    pub cond_j_final: f64,
    /// Largest cond(J) with each row in units of its tolerance (the stop rule's measure).
    pub max_cond_j_scaled: f64,
    pub max_beta_error_deg: f64,
    pub max_gamma_error_deg: f64,
    pub max_depth_error_m: f64,
    /// Rate lambda (1/s) and R^2 of the fit ||e|| ~ exp(-lambda t).
    pub exp_fit_rate_per_s: Option<f64>,
    pub exp_fit_r2: Option<f64>,
    /// The longest step, t_k - t_(k-1), seconds: the period in simulation.
    pub max_step_s: f64,
    /// The median and the largest latency from a frame's capture to its
    /// command, seconds, over the steps ([`super::Step::latency_s`]; 0 in
    /// simulation).
    pub latency_median_s: f64,
    pub latency_max_s: f64,
    /// Steps whose command left after its deadline ([`super::Step::deadline_missed`]).
    pub deadline_misses: usize,
}

impl Summary {
    pub fn new(
        method: Method,
        scene: &str,
        outcome: &Outcome,
        steps: &[Step],
        final_c_t_o: &Isometry3<f64>,
        cd_t_o: &Isometry3<f64>,
        scaled_norms: &[f64],
    ) -> Self {
        let pos: Vec<Vector3<f64>> = steps.iter().map(|s| s.b_t_c.translation.vector).collect();
        let path: f64 = pos.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        // Straight distance from the start to the desired camera, b_T_cd =
        // b_T_c c_T_o (cd_T_o)^-1 at the last step (the target does not move).
        let straight = match (steps.last(), pos.first()) {
            (Some(last), Some(p0)) => {
                let b_t_cd = last.b_t_c * (final_c_t_o * cd_t_o.inverse());
                (b_t_cd.translation.vector - p0).norm()
            }
            _ => 0.0,
        };
        let (pe_mm, pe_deg) = pose_error(final_c_t_o, cd_t_o);
        let fold_max = |f: &dyn Fn(&Step) -> f64| steps.iter().map(f).filter(|v| v.is_finite()).fold(0.0f64, f64::max);
        let t: Vec<f64> = steps.iter().map(|s| s.t_s).collect();
        let fit = exponential_fit(&t, scaled_norms);
        Self {
            method,
            scene: scene.to_string(),
            outcome: if outcome.reason.is_success() { "converged" } else { "failed" },
            reason: outcome.reason,
            detail: outcome.detail.clone(),
            steps: outcome.steps,
            time_s: outcome.t_s,
            final_feature_error: steps.last().map(|s| s.e).unwrap_or_else(Vector6::zeros).into(),
            final_pose_error_mm: pe_mm,
            final_pose_error_deg: pe_deg,
            path_length_m: path,
            straight_distance_m: straight,
            path_ratio: if straight > 0.0 { path / straight } else { f64::NAN },
            min_border_distance_px: steps.iter().map(|s| s.border_px).fold(f64::INFINITY, f64::min),
            // A collision ends the run inside the period after the last
            // logged step, at clearance 0.
            min_clearance_m: if outcome.reason == super::StopReason::Collision {
                Some(0.0)
            } else {
                steps.iter().map(|s| s.clearance_m).filter(|c| !c.is_nan()).reduce(f64::min)
            },
            max_cond_j: fold_max(&|s| s.cond),
            cond_j_final: steps.last().map_or(f64::NAN, |s| s.cond),
            max_cond_j_scaled: fold_max(&|s| s.cond_scaled),
            max_beta_error_deg: fold_max(&|s| (s.beta_est - s.beta_true).abs().to_degrees()),
            max_gamma_error_deg: fold_max(&|s| (s.gamma_est - s.gamma_true).abs().to_degrees()),
            max_depth_error_m: fold_max(&|s| (s.z_est - s.z_true).abs()),
            exp_fit_rate_per_s: fit.map(|f| f.0),
            exp_fit_r2: fit.map(|f| f.1),
            max_step_s: fold_max(&|s| s.step_s),
            latency_median_s: median(steps.iter().map(|s| s.latency_s)),
            latency_max_s: fold_max(&|s| s.latency_s),
            deadline_misses: steps.iter().filter(|s| s.deadline_missed).count(),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_median_skips_non_finite_values_and_averages_the_middle_pair() {
        assert_eq!(super::median([3.0, 1.0, f64::NAN, 2.0].into_iter()), 2.0);
        assert_eq!(super::median([4.0, 1.0, 3.0, 2.0].into_iter()), 2.5);
        assert!(super::median(std::iter::empty()).is_nan());
    }
}
