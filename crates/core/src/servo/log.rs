//! The files of a run: `log.csv` written row by row as the run goes (a killed
//! run leaves a valid prefix), and the summary.

use super::{Method, Outcome, Step};
use nalgebra::{Isometry3, Vector3, Vector6};
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

const FEATURES: [&str; 6] = ["s1", "s2", "s3", "s4", "s5", "s6"];

/// The CSV header: one column per logged number.
pub fn header(n_joints: usize) -> Vec<String> {
    let mut h = vec!["t_s".to_string()];
    for p in ["s", "s_star", "e"] {
        h.extend(FEATURES.iter().map(|f| format!("{p}_{}", &f[1..])));
    }
    h.extend(["u_vx", "u_vy", "u_vz", "u_wx", "u_wy", "u_wz"].map(String::from));
    h.extend((1..=n_joints).map(|k| format!("q{k}_rad")));
    h.extend((1..=n_joints).map(|k| format!("qd{k}_rad_s")));
    h.extend(["cam_x_m", "cam_y_m", "cam_z_m", "cam_qw", "cam_qx", "cam_qy", "cam_qz"].map(String::from));
    h.extend(
        [
            "beta_true_deg",
            "gamma_true_deg",
            "beta_est_deg",
            "gamma_est_deg",
            "z_true_m",
            "z_est_m",
            "a_true",
            "b_true",
            "c_true",
            "a_est",
            "b_est",
            "c_est",
            "cond_j",
            "border_px",
        ]
        .map(String::from),
    );
    h
}

fn row(s: &Step, n_joints: usize) -> Vec<f64> {
    let mut r = vec![s.t_s];
    r.extend(s.s.iter());
    r.extend(s.s_star.iter());
    r.extend(s.e.iter());
    r.extend(s.u.iter());
    match &s.joints {
        Some((q, qd)) => {
            r.extend(q.iter().take(n_joints));
            r.extend(qd.iter().take(n_joints));
        }
        None => r.extend(std::iter::repeat_n(f64::NAN, 2 * n_joints)),
    }
    let t = s.b_t_c.translation.vector;
    let q = s.b_t_c.rotation;
    r.extend([t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
    r.extend([
        s.beta_true.to_degrees(),
        s.gamma_true.to_degrees(),
        s.beta_est.to_degrees(),
        s.gamma_est.to_degrees(),
        s.z_true,
        s.z_est,
        s.plane_true.a,
        s.plane_true.b,
        s.plane_true.c,
        s.plane_est.a,
        s.plane_est.b,
        s.plane_est.c,
        s.cond,
        s.border_px,
    ]);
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
    pub max_cond_j: f64,
    pub cond_j_final: f64,
    pub max_beta_error_deg: f64,
    pub max_gamma_error_deg: f64,
    pub max_depth_error_m: f64,
    /// Rate lambda (1/s) and R^2 of the fit ||e|| ~ exp(-lambda t).
    pub exp_fit_rate_per_s: Option<f64>,
    pub exp_fit_r2: Option<f64>,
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
            max_cond_j: fold_max(&|s| s.cond),
            cond_j_final: steps.last().map_or(f64::NAN, |s| s.cond),
            max_beta_error_deg: fold_max(&|s| (s.beta_est - s.beta_true).abs().to_degrees()),
            max_gamma_error_deg: fold_max(&|s| (s.gamma_est - s.gamma_true).abs().to_degrees()),
            max_depth_error_m: fold_max(&|s| (s.z_est - s.z_true).abs()),
            exp_fit_rate_per_s: fit.map(|f| f.0),
            exp_fit_r2: fit.map(|f| f.1),
        }
    }
}
