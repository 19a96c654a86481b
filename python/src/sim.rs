//! The simulated cell from Python: `render`, `run` and `sweep`, and `pose`.

use crate::arrays::{self, pose_out, vector};
use crate::errors::{bad, runtime, value};
use crate::estimator::{TiltEstimator, open_net};
use crate::moments::{Camera, camera_or_default};
use crate::source::{imaging, render_err, renderer_kind, source_described};
use moment_servo_core::Named;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::robot::se3;
use moment_servo_core::servo::log::{Summary, header, row};
use moment_servo_core::servo::{Method, Plant, Step};
use moment_servo_core::target::Target;
use moment_servo_sim::assemble::{AssembleError, RunSpec, SimRun};
use moment_servo_sim::render::Renderer;
use moment_servo_workbench::resolve::{self, Net};
use moment_servo_workbench::scene::{Scene, desired_c_t_o};
use moment_servo_workbench::sweep::{
    RunRow, SweepSpec, images_label, initial_pose, parse_runs_csv, run_one, runs_csv, servos_for, stats, summary_md,
};
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use std::path::PathBuf;

/// An assembly error as `run` raises it: the renderer's as [`render_err`],
/// else the input's ([`value`]).
fn assemble_err(e: AssembleError) -> PyErr {
    match e {
        AssembleError::Render(r) => render_err(r),
        e => value(e),
    }
}

/// The 4 x 4 pose c_T_o of a translation (metres) and rotation
/// c_R_o = Rz(rz) Ry(ry) Rx(rx) (degrees), as `moment-servo render
/// --translation X,Y,Z --rotation-deg RX,RY,RZ` reads them.
#[pyfunction]
#[pyo3(signature = (translation = [0.0, 0.0, 0.1], rotation_deg = [0.0, 0.0, 0.0]))]
fn pose<'py>(py: Python<'py>, translation: [f64; 3], rotation_deg: [f64; 3]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if let Some(v) = translation.iter().chain(&rotation_deg).find(|v| !v.is_finite()) {
        return Err(bad(format!("translation and rotation_deg must be finite, got {v}")));
    }
    pose_out(py, &se3::pose_from_xyz_rpy(translation, rotation_deg.map(f64::to_radians)))
}

/// The desired pose of the tasks and sweeps: the target fronto-parallel
/// and centred at depth Z_d, c_T_o* = (I, (0, 0, Z_d)).
#[pyfunction]
#[pyo3(signature = (z_d_m = 0.1))]
fn desired_pose<'py>(py: Python<'py>, z_d_m: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if !(z_d_m.is_finite() && z_d_m > 0.0) {
        return Err(bad(format!("z_d_m must be finite and > 0, got {z_d_m}")));
    }
    pose_out(py, &desired_c_t_o(z_d_m))
}

/// The camera image of the target at c_T_o (4 x 4, the target's pose in
/// the camera frame): an (H, W) uint8 array whose pixels hold the fraction
/// of supersample x supersample samples the target covers (x 255; binary
/// at 1 sample). `renderer`: `cpu` (the scanline rasterizer), `wgpu`, or
/// `auto` (wgpu on a hardware adapter, else cpu); the two give the same image.
#[pyfunction]
#[pyo3(signature = (target, c_T_o, camera = None, supersample = 4, renderer = "cpu"))]
#[allow(non_snake_case)]
fn render<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    c_T_o: &Bound<'py, PyAny>,
    camera: Option<PyRef<'py, Camera>>,
    supersample: u32,
    renderer: &str,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let t = crate::moments::target(target)?;
    let p = arrays::pose(c_T_o, "c_T_o")?;
    let cam = camera_or_default(camera.as_deref());
    let kind = renderer_kind(renderer)?;
    let img = py.detach(|| -> PyResult<image::GrayImage> {
        let r = Renderer::new(kind, cam, supersample).map_err(render_err)?;
        r.render(&t, &p).map_err(render_err)
    })?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    arrays::gray(py, w, h, img.into_raw())
}

fn method(name: &str) -> PyResult<Method> {
    <Method as Named>::from_name(name).ok_or_else(|| {
        bad(format!("method must be one of {}, got \"{name}\"", Method::ALL.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ")))
    })
}

/// The network `net` names (a name, a path or a `TiltEstimator`); `None`
/// where it is not given, for the default of the command line.
fn net_arg(net: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Net>> {
    let Some(n) = net else { return Ok(None) };
    if let Ok(e) = n.cast::<TiltEstimator>() {
        return Ok(Some(Net { shown: "the TiltEstimator given".into(), file: e.get().nn.net.clone() }));
    }
    Ok(Some(open_net(&n.extract::<PathBuf>()?.display().to_string())?))
}

/// One run: the log's columns, its rows, the summary as JSON.
type RunOut = (Vec<String>, Vec<Vec<f64>>, String);

/// One servo run of a scene on the simulated PUMA 260, as `moment-servo run
/// SCENE --method METHOD --renderer RENDERER --supersample S` (without its
/// files): every period, image -> moments -> tilt and plane -> features and
/// J -> u = -K J^-1 (s - s*) -> joint velocities -> 50 ms of 1 kHz physics.
///
/// `scene`: `"task1"` .. `"task4"` (the shipped scenes/taskN.toml) or a
/// scene file's path. `net`: the tilt network (a name, a path or a
/// `TiltEstimator`); default the scene's nets/TARGET.json. A scene whose
/// `[camera]` sets `model = "jai"` (the four tasks) images through the
/// realistic camera model unless `renderer` is `"exact"` or `ideal_camera`
/// is true (`--ideal-camera`: the ideal camera, the ablation).
///
/// Returns `(log, summary)`: `log` a dict of 1-D arrays, one per column of
/// the run's log.csv (t_s, s_1..s_6, s_star_*, e_*, u_*, joints, camera
/// pose, true and estimated tilt, depth, plane, cond_j, border_px, step_s,
/// latency_s, deadline_missed; angles
/// in degrees where the name says `_deg`), and `summary` the dict of its
/// summary.json. A run that does not converge is a result, not an error.
#[pyfunction]
#[pyo3(signature = (scene = PathBuf::from("task1"), method = "nn", renderer = "auto", supersample = 15, net = None, ideal_camera = false))]
fn run<'py>(
    py: Python<'py>,
    scene: PathBuf,
    method: &str,
    renderer: &str,
    supersample: u32,
    net: Option<&Bound<'py, PyAny>>,
    ideal_camera: bool,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyAny>)> {
    let m = self::method(method)?;
    let imaging = self::imaging(renderer)?;
    let scene = py.detach(|| Scene::open(&scene)).map_err(value)?;
    let net = net_arg(net)?;
    let (columns, rows, summary): RunOut = py.detach(move || -> PyResult<RunOut> {
        let spec = RunSpec { supersample, ideal_camera, net, ..RunSpec::new(m, imaging) };
        let run = SimRun::new(scene, spec).map_err(assemble_err)?;
        let scene = &run.scene;
        let servo = run.servo().map_err(value)?;
        let mut plant = run.plant().map_err(value)?;
        let n_joints = plant.joints().map_or(0, |(q, _)| q.len());
        let (mut steps, mut norms, mut rows): (Vec<Step>, Vec<f64>, Vec<Vec<f64>>) = (Vec::new(), Vec::new(), Vec::new());
        let outcome = servo.run(&mut plant, |s| {
            rows.push(row(s, n_joints));
            norms.push(servo.scaled(&s.e).norm());
            steps.push(s.clone());
        });
        let summary = Summary::new(m, &scene.name, &outcome, &steps, &plant.c_t_o(), &scene.desired.c_t_o, &norms);
        Ok((header(n_joints), rows, serde_json::to_string(&summary).map_err(value)?))
    })?;
    let log = PyDict::new(py);
    for (k, name) in columns.iter().enumerate() {
        log.set_item(name, vector(py, rows.iter().map(|r| r[k]).collect()))?;
    }
    Ok((log, arrays::json(py, &summary)?))
}

/// What a sweep returns before it becomes Python objects.
type SweepOut = (SweepSpec, Vec<RunRow>, String, String);

/// Servo runs from `n` random initial poses on the free-flying camera, as
/// `moment-servo sweep` (without its files and maps): run i draws its pose
/// from SplitMix64 seeded with (seed, i) (depth U[0.2, 0.6] m, tilt up to 40
/// degrees, roll U[-90, 90], centroid anywhere with the outline 10 px
/// inside), every method from the same poses, in parallel. A run succeeds
/// when it converges within 1 mm and 1 degree of the desired pose (modulo
/// the target's symmetry).
///
/// Returns a dict: `spec` (the sweep's spec.json), `runs` (the columns of
/// runs.csv: arrays, and lists of strings for `method` and `reason`),
/// `stats` (summary.json: per method, success rate with its Wilson 95 %
/// interval, time quantiles, failures by reason) and `summary` (summary.md).
#[pyfunction]
#[pyo3(signature = (target = None, methods = vec!["nn".to_string()], n = 1000, seed = 1, renderer = "auto", supersample = 15, net = None))]
#[allow(clippy::too_many_arguments)]
fn sweep<'py>(
    py: Python<'py>,
    target: Option<&Bound<'py, PyAny>>,
    methods: Vec<String>,
    n: usize,
    seed: u64,
    renderer: &str,
    supersample: u32,
    net: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let methods: Vec<Method> = methods.iter().map(|s| method(s)).collect::<PyResult<_>>()?;
    if methods.is_empty() {
        return Err(bad("methods is empty"));
    }
    let target: Target = match target {
        Some(t) => crate::moments::target(t)?,
        None => Target::star().map_err(value)?,
    };
    let nn = if methods.iter().any(|m| m.needs_estimator()) {
        let net = match net_arg(net)? {
            Some(n) => n,
            None => resolve::default_net(&target.name, None).map_err(value)?,
        };
        Some(resolve::estimator(net, &target, "the sweep").map_err(value)?)
    } else {
        None
    };
    let imaging = self::imaging(renderer)?;
    let (spec, rows, stats_json, md): SweepOut = py.detach(move || -> PyResult<SweepOut> {
        let cam = Intrinsics::default();
        let (source, images) = source_described(imaging, cam, supersample)?;
        let spec = SweepSpec::new(&target.name, methods.clone(), n, seed, images_label(imaging, images));
        let est = nn.as_ref().map(|e| e as &dyn moment_servo_core::servo::TiltEstimator);
        let servos = servos_for(&spec, &target, source.as_ref(), est).map_err(value)?;
        let rows: Vec<RunRow> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let pose = initial_pose(spec.seed, i, &target, &cam);
                servos.iter().map(|(m, servo)| run_one(&spec, *m, servo, &pose)).collect::<Vec<_>>()
            })
            .collect();
        // The rows as runs.csv writes them, and the statistics of those.
        let rows = parse_runs_csv(&runs_csv(&spec, &rows)).map_err(|e| runtime(e.to_string()))?;
        let st = stats(&spec, &rows);
        let md = summary_md(&spec, &st);
        Ok((spec, rows, serde_json::to_string(&st).map_err(value)?, md))
    })?;
    let out = PyDict::new(py);
    out.set_item("spec", arrays::json(py, &serde_json::to_string(&spec).map_err(value)?)?)?;
    let runs = PyDict::new(py);
    let col = |f: &dyn Fn(&RunRow) -> f64| vector(py, rows.iter().map(f).collect());
    runs.set_item("index", numpy::ndarray::Array1::from_iter(rows.iter().map(|r| r.pose.index as i64)).into_pyarray(py))?;
    runs.set_item("method", PyList::new(py, rows.iter().map(|r| r.method.name()))?)?;
    runs.set_item("depth_m", col(&|r| r.pose.depth_m))?;
    runs.set_item("tilt_deg", col(&|r| r.pose.tilt_deg))?;
    runs.set_item("tilt_dir_deg", col(&|r| r.pose.tilt_dir_deg))?;
    runs.set_item("roll_deg", col(&|r| r.pose.roll_deg))?;
    runs.set_item("u_px", col(&|r| r.pose.u_px))?;
    runs.set_item("v_px", col(&|r| r.pose.v_px))?;
    runs.set_item("reason", PyList::new(py, rows.iter().map(|r| r.reason.name()))?)?;
    runs.set_item("time_s", col(&|r| r.time_s))?;
    runs.set_item("pose_error_mm", col(&|r| r.pose_error_mm))?;
    runs.set_item("pose_error_deg", col(&|r| r.pose_error_deg))?;
    runs.set_item("path_ratio", col(&|r| r.path_ratio))?;
    runs.set_item("success", numpy::ndarray::Array1::from_iter(rows.iter().map(|r| r.success)).into_pyarray(py))?;
    out.set_item("runs", runs)?;
    out.set_item("stats", arrays::json(py, &stats_json)?)?;
    out.set_item("summary", md)?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pose, m)?)?;
    m.add_function(wrap_pyfunction!(desired_pose, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    Ok(())
}
