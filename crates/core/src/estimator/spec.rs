//! What a tilt network records of its making: the grid it was trained on
//! ([`GridSpec`]) and how ([`TrainConfig`], [`TrainReport`]). The network
//! file ([`super::netfile`]) carries them; the grid's generation and the
//! training itself are the workbench's.

use crate::camera::Intrinsics;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A grid specification that cannot be sampled; the text says which field
/// and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{0}")]
pub struct SpecError(pub String);

/// What a grid samples.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridSpec {
    /// Target name (`star`, `whale`, or a polygon file's stem).
    pub target: String,
    pub camera: Intrinsics,
    /// beta and gamma run over [-range, range], degrees.
    pub range_deg: f64,
    /// Spacing of the grid, degrees.
    pub step_deg: f64,
    /// Z_d, metres.
    pub depth_m: f64,
    /// Which moment source made it (`exact`, `cpu`, `wgpu`).
    pub renderer: String,
    /// Whether the features are of the views re-centred by a virtual rotation.
    #[serde(default)]
    pub recentred: bool,
    /// Further depths rendered, metres (on the `extra_step_deg` grid).
    #[serde(default)]
    pub extra_depths_m: Vec<f64>,
    /// Spacing of the extra depths' grid, degrees.
    #[serde(default = "default_extra_step")]
    pub extra_step_deg: f64,
    /// The extra depths' grid runs over [-extra_range, extra_range], degrees
    /// (wider than `range_deg`: re-centred off-centre views tilt further).
    #[serde(default)]
    pub extra_range_deg: f64,
}

fn default_extra_step() -> f64 {
    2.0
}

impl GridSpec {
    /// The paper's grid of `target` (Section 3): beta, gamma over +-40 deg at
    /// 1 deg, Z_d = 0.1 m, raw views from the exact camera, no extra depths.
    pub fn paper(target: &str, camera: Intrinsics) -> Self {
        GridSpec {
            target: target.into(),
            camera,
            range_deg: 40.0,
            step_deg: 1.0,
            depth_m: 0.1,
            renderer: "exact".into(),
            recentred: false,
            extra_depths_m: Vec::new(),
            extra_step_deg: default_extra_step(),
            extra_range_deg: 40.0,
        }
    }

    /// Points per axis: 2 round(range / step) + 1. Errors unless range >= 0,
    /// step > 0, range a multiple of step, and the grid has at most 1001 points
    /// per axis.
    pub fn points_per_axis(&self) -> Result<usize, SpecError> {
        let (r, s) = (self.range_deg, self.step_deg);
        if !(r.is_finite() && (0.0..90.0).contains(&r)) {
            return Err(SpecError(format!("range must be in [0, 90) degrees, got {r}")));
        }
        if !(s.is_finite() && s > 0.0) {
            return Err(SpecError(format!("step must be > 0 degrees, got {s}")));
        }
        let n = r / s;
        if (n - n.round()).abs() > 1e-9 || n.round() > 500.0 {
            return Err(SpecError(format!("range {r} must be a multiple of step {s}, at most 500 steps")));
        }
        if !(self.depth_m.is_finite() && self.depth_m > 0.0) {
            return Err(SpecError(format!("depth must be > 0 metres, got {}", self.depth_m)));
        }
        if let Some(z) = self.extra_depths_m.iter().find(|z| !(z.is_finite() && **z > 0.0)) {
            return Err(SpecError(format!("extra depths must be > 0 metres, got {z}")));
        }
        if !self.extra_depths_m.is_empty() {
            let er = self.extra_range_deg;
            let m = er / self.extra_step_deg;
            if !(self.extra_step_deg > 0.0 && (0.0..90.0).contains(&er)) || (m - m.round()).abs() > 1e-9 || m.round() > 500.0 {
                return Err(SpecError(format!(
                    "extra range {er} must be in [0, 90) and a multiple of the extra step {}",
                    self.extra_step_deg
                )));
            }
        }
        Ok(2 * n.round() as usize + 1)
    }

    /// Number of views: the Z_d grid and the extra depths' grids.
    pub fn n_views(&self) -> Result<usize, SpecError> {
        let n = self.points_per_axis()?;
        let m = if self.extra_depths_m.is_empty() { 0 } else { 2 * (self.extra_range_deg / self.extra_step_deg).round() as usize + 1 };
        Ok(n * n + self.extra_depths_m.len() * m * m)
    }

    /// Every view of the grid, in row order: (beta_deg, gamma_deg, depth_m).
    pub fn views(&self) -> Result<Vec<(f64, f64, f64)>, SpecError> {
        let axis = self.axis_deg()?;
        let mut v: Vec<(f64, f64, f64)> = axis.iter().flat_map(|&b| axis.iter().map(move |&g| (b, g, self.depth_m))).collect();
        if !self.extra_depths_m.is_empty() {
            let m = (self.extra_range_deg / self.extra_step_deg).round() as i64;
            let ax: Vec<f64> = (-m..=m).map(|k| k as f64 * self.extra_step_deg).collect();
            for &z in &self.extra_depths_m {
                v.extend(ax.iter().flat_map(|&b| ax.iter().map(move |&g| (b, g, z))));
            }
        }
        Ok(v)
    }

    /// The angles of the axis, degrees: -range + k step.
    pub fn axis_deg(&self) -> Result<Vec<f64>, SpecError> {
        let n = self.points_per_axis()?;
        let half = (n / 2) as f64;
        Ok((0..n).map(|k| (k as f64 - half) * self.step_deg).collect())
    }
}

/// Training settings. `Default` is the paper's 40 hidden units with trainlm's
/// defaults (1000 epochs, max_fail 6), a 15 % validation split and seed 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub hidden: usize,
    pub seed: u64,
    /// Fraction of the samples held out for validation.
    pub validation_fraction: f64,
    pub max_epochs: usize,
    /// Stop after this many epochs without a new best validation error.
    pub max_fail: usize,
    /// Initial damping.
    pub mu: f64,
    pub mu_max: f64,
    /// Stop when the training RMS (normalized units) falls below this.
    pub goal_rms: f64,
    /// Wall-clock budget, seconds (a run stops at the first epoch past it).
    pub time_limit_s: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            hidden: 40,
            seed: 1,
            validation_fraction: 0.15,
            max_epochs: 1000,
            max_fail: 6,
            mu: 1e-3,
            mu_max: 1e10,
            goal_rms: 0.0,
            time_limit_s: 50.0,
        }
    }
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub epochs: usize,
    pub best_epoch: usize,
    /// RMS error of the outputs on the training and validation sets, in the
    /// outputs' own units (per output).
    pub train_rms: Vec<f64>,
    pub validation_rms: Vec<f64>,
    pub n_train: usize,
    pub n_validation: usize,
    pub stop_reason: String,
    pub seconds: f64,
}
