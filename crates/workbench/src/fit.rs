//! A network file from a grid: what `moment-servo train` and the Python
//! package's `train` both do. The inputs x are the grid's columns of the
//! chosen features, the targets t its (beta_v, gamma_v) in degrees (the
//! tilt the network must read: beta_v = beta on a raw grid), and the
//! network minimizes Σ |net(x) - t|^2 ([`crate::train::train`]); the file
//! records the grid's spec, its SHA-256 and the desired view's area a_d
//! (the row at beta = gamma = 0, Z = Z_d), which the `sa` input and the
//! depth of eq. 23 are scaled by.

use crate::grid::{Grid, GridError};
use crate::train::{TrainConfig, TrainError, min_samples, train_with};
use moment_servo_core::estimator::Feature;
use moment_servo_core::estimator::netfile::{NetFile, Provenance, Training};
use moment_servo_core::estimator::nn::NnTilt;
use thiserror::Error;

/// Why a grid gave no network file. Each variant names the grid.
#[derive(Debug, Error)]
pub enum FitError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("training on {path}: {source}")]
    Train { path: String, source: TrainError },
    #[error("{path}: no row at beta = gamma = 0 (the desired view)")]
    NoDesiredView { path: String },
}

/// Why a network file got no reference table ([`add_table`]).
#[derive(Debug, Error)]
pub enum AddTableError {
    /// The table's step is not in (0, 10] degrees.
    #[error("the table step must lie in (0, 10] degrees, got {0}")]
    Step(f64),
    /// The file's network does not make an estimator.
    #[error(transparent)]
    Estimator(moment_servo_core::estimator::NnTiltError),
    /// The estimator could not tabulate its reference views.
    #[error(transparent)]
    Tabulate(moment_servo_core::estimator::reference::TableError),
}

/// Trains the network of `inputs` on `grid` and wraps it in a network file
/// (no reference table: [`add_table`]). `path` names the grid in errors and
/// `grid_file` in the file, `grid_sha256` is the SHA-256 of its bytes and
/// `trained_by` the program and version that trained it.
pub fn fit_grid(
    grid: &Grid,
    path: &str,
    grid_file: &str,
    grid_sha256: &str,
    inputs: Vec<Feature>,
    cfg: &TrainConfig,
    trained_by: &str,
) -> Result<NetFile, FitError> {
    fit_grid_with(grid, path, grid_file, grid_sha256, inputs, cfg, trained_by, &|_, _| {})
}

/// As [`fit_grid`], with `on_epoch` called after each epoch ([`crate::train::train_with`]).
#[allow(clippy::too_many_arguments)]
pub fn fit_grid_with(
    grid: &Grid,
    path: &str,
    grid_file: &str,
    grid_sha256: &str,
    inputs: Vec<Feature>,
    cfg: &TrainConfig,
    trained_by: &str,
    on_epoch: &dyn Fn(usize, f64),
) -> Result<NetFile, FitError> {
    let names: Vec<String> = inputs.iter().map(|f| f.to_string()).collect();
    let x = grid.select(&names, path)?;
    let t = grid.select(&["beta_v_deg".into(), "gamma_v_deg".into()], path)?;
    let pose = grid.select(&["beta_deg".into(), "gamma_deg".into(), "depth_m".into()], path)?;
    let need = min_samples(inputs.len(), cfg.hidden, 2, cfg.validation_fraction.clamp(0.0, 0.9));
    if x.len() < need {
        return Err(GridError::TooFewRows { path: path.into(), got: x.len(), need }.into());
    }
    let area = grid.select(&["area_px".into()], path)?;
    let centre = pose.iter().position(|r| r[0] == 0.0 && r[1] == 0.0 && r[2] == grid.spec.depth_m);
    let desired_area_px = area[centre.ok_or_else(|| FitError::NoDesiredView { path: path.into() })?][0];
    let (net, report) = train_with(&x, &t, cfg, on_epoch).map_err(|source| FitError::Train { path: path.into(), source })?;
    Ok(NetFile::new(
        inputs,
        net,
        Provenance {
            grid: grid.spec.clone(),
            grid_sha256: grid_sha256.into(),
            grid_file: grid_file.into(),
            desired_area_px,
            trained_by: trained_by.into(),
        },
        Training { config: cfg.clone(), report },
    ))
}

/// Stores in `file` its estimator's reference table at `step_deg` degrees
/// ([`NnTilt::tabulate`]), replacing any. Errors unless 0 < step <= 10, or
/// when the table cannot be made; the file is then left as it was.
pub fn add_table(file: &mut NetFile, step_deg: f64) -> Result<(), AddTableError> {
    if !(step_deg.is_finite() && step_deg > 0.0 && step_deg <= 10.0) {
        return Err(AddTableError::Step(step_deg));
    }
    let nn = NnTilt::new(NetFile { reference: None, ..file.clone() }).map_err(AddTableError::Estimator)?;
    file.reference = Some(nn.tabulate(step_deg).map_err(AddTableError::Tabulate)?);
    Ok(())
}
