//! The tilt estimator: `TiltEstimator` (a network file), `Grid`, `grid` and
//! `train`.

use crate::arrays::{self, matrix};
use crate::errors::{bad, value};
use crate::moments::{Camera, Region, camera_or_default, density, image_moments};
use crate::source::moment_source;
use moment_servo_core::estimator::{EstimateError, Feature, NetFile, NnTilt, TiltEstimator as _, View};
use moment_servo_core::moments::MomentError;
use moment_servo_workbench::fit::{add_table, fit_grid};
use moment_servo_workbench::grid::{Grid as CoreGrid, GridSpec, generate, sha256_hex};
use moment_servo_workbench::resolve::{self, Net};
use moment_servo_workbench::train::TrainConfig;
use numpy::PyArray2;
use pyo3::exceptions::PyUserWarning;
use pyo3::prelude::*;
use std::path::PathBuf;

/// A network: the file at `spec`, or where no such file exists, the
/// network of that name built into the package (`star`, `whale`,
/// `star_paper`, `whale_paper`), by the command line's rule
/// (`moment_servo_workbench::resolve::open_net`).
pub fn open_net(spec: &str) -> PyResult<Net> {
    resolve::open_net(std::path::Path::new(spec)).map_err(value)
}

/// The paper's tilt estimator: (beta, gamma), the camera's rotation about
/// the x and y axes of the desired frame (cd_R_c = Rz(alpha) Ry(gamma)
/// Rx(beta)), from an image's moments by the network of a network file,
/// reading rolled and off-centre views (docs/explanation/estimator.md).
#[pyclass(frozen, module = "moment_servo")]
pub struct TiltEstimator {
    pub nn: NnTilt,
}

impl TiltEstimator {
    fn estimate_mu(&self, py: Python<'_>, region: &Region) -> PyResult<(f64, f64)> {
        let need = self.nn.moment_order();
        if region.mu.order() < need {
            return Err(value(MomentError::OrderTooLow { needed: need, have: region.mu.order() }));
        }
        let view = View { mu: &region.mu, c_t_o: None };
        let t = py.detach(|| self.nn.estimate(&view)).map_err(|e: EstimateError| value(e))?;
        Ok((t.beta, t.gamma))
    }
}

#[pymethods]
impl TiltEstimator {
    /// Loads a network file: `"star"` or `"whale"` (the shipped networks,
    /// scenes/nets/NAME.json; also `"star_paper"`, `"whale_paper"`) or a
    /// path to a `.json` file. The target is the one its grid was made of.
    #[staticmethod]
    fn load(py: Python<'_>, path_or_name: PathBuf) -> PyResult<Self> {
        let spec = path_or_name.display().to_string();
        let nn = py.detach(|| -> PyResult<NnTilt> { NnTilt::new(open_net(&spec)?.file).map_err(value) })?;
        Ok(Self { nn })
    }

    /// (beta, gamma) in radians of the region (its central moments, of
    /// order >= `moment_order`).
    fn estimate(&self, py: Python<'_>, region: PyRef<'_, Region>) -> PyResult<(f64, f64)> {
        self.estimate_mu(py, &region)
    }

    /// (beta, gamma) in radians of an 8-bit image (H, W), its moments read
    /// as `Region.from_image` reads them (grey-level by default: the
    /// coverage of an anti-aliased render).
    #[pyo3(signature = (image, camera = None, threshold = 127, density = "grey"))]
    fn estimate_image(
        &self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        camera: Option<PyRef<'_, Camera>>,
        threshold: u8,
        density: &str,
    ) -> PyResult<(f64, f64)> {
        let d = self::density(density, threshold)?;
        let region = Region::from_raw(image_moments(image, camera.as_deref(), d, self.nn.moment_order())?)?;
        self.estimate_mu(py, &region)
    }

    /// The network's raw output for its inputs x (the file's inputs, in
    /// order): (beta, gamma) in radians, before the estimator's roll and
    /// re-centring steps.
    fn network(&self, x: Vec<f64>) -> PyResult<(f64, f64)> {
        if x.len() != self.nn.net.inputs.len() {
            return Err(bad(format!("the network reads {} inputs, got {}", self.nn.net.inputs.len(), x.len())));
        }
        if let Some(v) = x.iter().find(|v| !v.is_finite()) {
            return Err(bad(format!("inputs must be finite, got {v}")));
        }
        let t = self.nn.from_inputs(&x);
        Ok((t.beta, t.gamma))
    }

    /// The inputs the network reads, by name (`c1`, `pa20`, `pd30`, `sa`, ...).
    #[getter]
    fn inputs(&self) -> Vec<String> {
        self.nn.net.inputs.iter().map(|f| f.to_string()).collect()
    }

    /// The target the network was trained for.
    #[getter]
    fn target(&self) -> String {
        self.nn.target().name.clone()
    }

    /// A short description (`nn(recentred):pa20,pa02,...`).
    #[getter]
    fn name(&self) -> String {
        self.nn.name()
    }

    /// The order of the central moments `estimate` needs.
    #[getter]
    fn moment_order(&self) -> usize {
        self.nn.moment_order()
    }

    /// The range of tilts read, degrees (the grid's).
    #[getter]
    fn range_deg(&self) -> f64 {
        self.nn.reading_range_deg()
    }

    /// Writes the network file (JSON).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        std::fs::write(&path, self.nn.net.to_json())
            .map_err(|e| value(std::io::Error::new(e.kind(), format!("cannot write {}: {e}", path.display()))))
    }

    fn __repr__(&self) -> String {
        format!("TiltEstimator(target={:?}, name={:?})", self.nn.target().name, self.nn.name())
    }
}

/// A tilt-training grid: one row per (beta, gamma) view of the target, with
/// the view's area, orientation and every network input (the columns of
/// `moment-servo grid`'s CSV).
#[pyclass(frozen, module = "moment_servo")]
pub struct Grid {
    pub grid: CoreGrid,
    /// The grid file's name and SHA-256 when read from one.
    file: Option<(String, String)>,
}

#[pymethods]
impl Grid {
    /// Reads a grid CSV written by `moment-servo grid` or `Grid.save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let (grid, sha) = CoreGrid::read(&path).map_err(value)?;
        let name = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        Ok(Self { grid, file: Some((name, sha)) })
    }

    /// The column names.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.grid.columns.clone()
    }

    /// The values, one row per view (NaN where a feature is undefined).
    #[getter]
    fn data<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let cols = self.grid.columns.len();
        matrix(py, self.grid.rows.len(), cols, self.grid.rows.iter().flat_map(|r| r.iter().copied()).collect())
    }

    /// The column named `name`, one value per view.
    fn column<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let k =
            self.grid.column_index(name).ok_or_else(|| bad(format!("no column `{name}`; the grid has {}", self.grid.columns.join(","))))?;
        Ok(arrays::vector(py, self.grid.rows.iter().map(|r| r[k]).collect()))
    }

    /// What the grid samples (target, camera, range, step, depths, ...), a dict.
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        arrays::json(py, &serde_json::to_string(&self.grid.spec).map_err(value)?)
    }

    /// The grid as the CSV text `moment-servo grid` writes.
    fn to_csv(&self) -> String {
        self.grid.to_csv()
    }

    /// Writes the CSV.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        std::fs::write(&path, self.grid.to_csv())
            .map_err(|e| value(std::io::Error::new(e.kind(), format!("cannot write {}: {e}", path.display()))))
    }

    fn __len__(&self) -> usize {
        self.grid.rows.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Grid(target={:?}, views={}, range_deg={}, step_deg={})",
            self.grid.spec.target,
            self.grid.rows.len(),
            self.grid.spec.range_deg,
            self.grid.spec.step_deg
        )
    }
}

/// Renders the tilt-training grid of `target`: views at every (beta,
/// gamma) on [-range_deg, range_deg]^2 every step_deg, at depth depth_m
/// (and `extra_depths` on the coarser extra grid), c_T_o = (Ry(gamma)
/// Rx(beta))^T at (0, 0, Z); with `recentre`, each view's features are
/// those of the view re-centred by a virtual rotation. As `moment-servo grid`.
#[pyfunction]
#[pyo3(signature = (target, range_deg = 40.0, step_deg = 1.0, depth_m = 0.1, renderer = "exact", supersample = 4, recentre = false, extra_depths = Vec::new(), extra_step_deg = 2.0, extra_range_deg = None, camera = None))]
#[allow(clippy::too_many_arguments)]
fn grid(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    range_deg: f64,
    step_deg: f64,
    depth_m: f64,
    renderer: &str,
    supersample: u32,
    recentre: bool,
    extra_depths: Vec<f64>,
    extra_step_deg: f64,
    extra_range_deg: Option<f64>,
    camera: Option<PyRef<'_, Camera>>,
) -> PyResult<Grid> {
    let t = crate::moments::target(target)?;
    let cam = camera_or_default(camera.as_deref());
    let spec = GridSpec {
        target: t.name.clone(),
        camera: cam,
        range_deg,
        step_deg,
        depth_m,
        renderer: renderer.into(),
        recentred: recentre,
        extra_depths_m: extra_depths,
        extra_step_deg,
        extra_range_deg: extra_range_deg.unwrap_or(range_deg),
    };
    spec.n_views().map_err(value)?;
    let renderer = renderer.to_string();
    let grid = py.detach(move || -> PyResult<CoreGrid> {
        let source = moment_source(&renderer, cam, supersample)?;
        generate(&spec, &t, source.as_ref(), &|| {}).map_err(value)
    })?;
    Ok(Grid { grid, file: None })
}

/// `paper` (c1..c4), `principal` (pa20, pa02, pa30, pa21, pa12, pa03),
/// `depth` (pa20, pa02, pd30, pd21, pd12, pd03), or a list of names.
fn parse_inputs(inputs: &Bound<'_, PyAny>) -> PyResult<Vec<Feature>> {
    let names: Vec<String> = if let Ok(s) = inputs.extract::<String>() {
        match s.as_str() {
            "paper" => return Ok(Feature::paper()),
            "principal" => return Ok(Feature::principal()),
            "depth" => return Ok(Feature::depth_normalized()),
            list => list.split(',').map(|t| t.trim().to_string()).collect(),
        }
    } else {
        inputs.extract()?
    };
    if names.is_empty() || names.iter().all(|n| n.is_empty()) {
        return Err(bad("inputs is empty"));
    }
    names.iter().map(|n| n.parse::<Feature>().map_err(value)).collect()
}

/// Trains a tilt network on a grid (a `Grid`, or a grid CSV's path) by
/// Levenberg-Marquardt, as `moment-servo train`: inputs x = the grid's
/// columns of `inputs`, targets (beta_v, gamma_v) in degrees, minimizing
/// Σ |net(x) - t|^2 with early stopping on a held-out `validation`
/// fraction; then, unless `table_step_deg` is 0, the estimator's reference
/// table at that spacing (a warning, not an error, when it cannot be made).
#[pyfunction]
#[pyo3(signature = (grid, inputs = None, hidden = 40, seed = 1, validation = 0.15, max_epochs = 1000, max_fail = 6, time_limit_s = 50.0, table_step_deg = 1.0))]
#[allow(clippy::too_many_arguments)]
fn train(
    py: Python<'_>,
    grid: &Bound<'_, PyAny>,
    inputs: Option<&Bound<'_, PyAny>>,
    hidden: usize,
    seed: u64,
    validation: f64,
    max_epochs: usize,
    max_fail: usize,
    time_limit_s: f64,
    table_step_deg: f64,
) -> PyResult<TiltEstimator> {
    let inputs = match inputs {
        Some(i) => parse_inputs(i)?,
        None => Feature::paper(),
    };
    let loaded;
    let (g, shown, file, sha) = if let Ok(g) = grid.cast::<Grid>() {
        let g = g.get();
        let (file, sha) = g.file.clone().unwrap_or_else(|| (String::new(), sha256_hex(g.grid.to_csv().as_bytes())));
        (&g.grid, if file.is_empty() { "<grid>".to_string() } else { file.clone() }, file, sha)
    } else {
        let path: PathBuf = grid.extract()?;
        loaded = Grid::load(path.clone())?;
        let (file, sha) = loaded.file.clone().unwrap_or_default();
        (&loaded.grid, path.display().to_string(), file, sha)
    };
    let cfg = TrainConfig { hidden, seed, validation_fraction: validation, max_epochs, max_fail, time_limit_s, ..TrainConfig::default() };
    let trained_by = format!("moment-servo {} (Python)", env!("CARGO_PKG_VERSION"));
    let (file, table_err) = py.detach(|| -> PyResult<(NetFile, Option<String>)> {
        let mut file = fit_grid(g, &shown, &file, &sha, inputs, &cfg, &trained_by).map_err(value)?;
        let err = if table_step_deg > 0.0 { add_table(&mut file, table_step_deg).err().map(|e| e.to_string()) } else { None };
        Ok((file, err))
    })?;
    if let Some(e) = table_err {
        PyErr::warn(
            py,
            &py.get_type::<PyUserWarning>(),
            &std::ffi::CString::new(format!("the network has no reference table: {e}")).unwrap_or_default(),
            1,
        )?;
    }
    let nn = py.detach(|| NnTilt::new(file)).map_err(value)?;
    Ok(TiltEstimator { nn })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<TiltEstimator>()?;
    m.add_class::<Grid>()?;
    m.add_function(wrap_pyfunction!(grid, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    Ok(())
}
