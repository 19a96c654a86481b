//! Sweeps: many servo runs from random initial poses, for a method's basin of
//! convergence rather than four hand-picked tasks.
//!
//! **The pose distribution** (run i of a sweep with seed S draws from its own
//! generator, SplitMix64 seeded with S and i, so any subset of the runs, a
//! shard, reproduces exactly): with the desired view fronto-parallel and
//! centred at Z_d,
//!
//! - depth Z of the target's centre ~ U[0.2, 0.6] m;
//! - tilt: an axis in the image plane at direction phi ~ U[0, 360) deg, an
//!   angle theta ~ U[0, 40] deg; roll about the optical axis psi ~ U[-90, 90]
//!   deg: cd_R_c = Rz(psi) R(axis, theta);
//! - the target's centre seen at a pixel (u, v) uniform over the image,
//!   redrawn (with the tilt and roll) until the whole outline is at least
//!   [`MARGIN_PX`] inside the border.
//!
//! **Success** is ending at the desired pose: within [`SUCCESS_MM`] and
//! [`SUCCESS_DEG`] of it, modulo the target's symmetry (a centrally symmetric
//! star seen from the desired pose turned by pi about its normal is the
//! desired view), whatever stopped the loop. A run that stops within that
//! bound, as `ill_conditioned` or `timeout` say, is never a failure: the stop
//! rules must not decide a comparison of methods. runs.csv keeps the loop's
//! reason beside `success`. The paper's features
//! cannot tell a camera turned by pi about its axis (alpha is defined modulo
//! pi; measured: starts rolled near +-90 deg converge there), so a whale run
//! can converge at the turned pose: a `false_convergence`, counted as a failure.
//!
//! The plant is the free-flying camera ([`moment_servo_core::servo::FreeCamera`]): a sweep
//! measures the method's basin, not one arm's workspace (the four tasks run
//! on the arm). Runs are independent and deterministic, run in parallel
//! (rayon) and written sorted by index, so a sweep and the merge of its
//! shards give the same bytes.

use crate::scene::desired_c_t_o;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::rng::SplitMix64;
use moment_servo_core::servo::log::{Summary, pose_error};
use moment_servo_core::servo::{FreeCamera, Method, Plant, Servo, ServoConfig, ServoError, StopReason, TiltEstimator, border_distance_px};
use moment_servo_core::source::MomentSource;
use moment_servo_core::target::Target;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// The outline keeps this far inside the image at the start, pixels.
pub const MARGIN_PX: f64 = 10.0;
/// A converged run succeeds within this distance of the desired pose, mm ...
pub const SUCCESS_MM: f64 = 1.0;
/// ... and this angle, degrees.
pub const SUCCESS_DEG: f64 = 1.0;

/// What a sweep is: every shard of it carries the same spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    pub target: String,
    pub methods: Vec<Method>,
    pub n: usize,
    pub seed: u64,
    /// `exact` or the rasterizer's description.
    pub images: String,
    pub z_d_m: f64,
    pub gain: f64,
    pub period_s: f64,
    /// The law without speed limits (ViSP's vpServo has none).
    #[serde(default)]
    pub unsaturated: bool,
    /// The loop's field-of-view margin, pixels ([`moment_servo_core::servo::StopRules::border_margin_px`]).
    #[serde(default = "default_border_margin")]
    pub border_margin_px: f64,
    /// The law's inversion of J for every method, in place of each method's
    /// own ([`moment_servo_core::control::Inverse`]; `None`: the method's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inverse: Option<moment_servo_core::control::Inverse>,
    /// The realistic camera's model, where it images the sweep (`None`: the
    /// ideal camera of `images`). Run i's camera is this model with seed
    /// `seed + i` ([`SweepSpec::run_sensor`]): its own noise and clutter,
    /// the same for every method and in any shard.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<moment_servo_vision::sensor::SensorModel>,
}

fn default_border_margin() -> f64 {
    moment_servo_core::servo::StopRules::default().border_margin_px
}

impl SweepSpec {
    /// A sweep of the paper's loop: `n` starts from `seed` for each of
    /// `methods` on `target`, imaged as `images` says, with Z_d = 0.1 m,
    /// gain 0.6, a 50 ms period, the saturated law, the loop's default
    /// field-of-view margin and each method's own inversion of J.
    pub fn new(target: &str, methods: Vec<Method>, n: usize, seed: u64, images: String) -> Self {
        SweepSpec {
            target: target.into(),
            methods,
            n,
            seed,
            images,
            z_d_m: 0.1,
            gain: 0.6,
            period_s: 0.05,
            unsaturated: false,
            border_margin_px: default_border_margin(),
            inverse: None,
            sensor: None,
        }
    }

    /// The realistic camera's model of run `index`: the sweep's, with seed
    /// `seed + index` (`None` when the ideal camera images the sweep).
    pub fn run_sensor(&self, index: usize) -> Option<moment_servo_vision::sensor::SensorModel> {
        self.sensor.map(|m| moment_servo_vision::sensor::SensorModel { seed: m.seed.wrapping_add(index as u64), ..m })
    }
}

/// The `images` of a sweep's spec: `exact` for the analytic camera, else
/// the rasterizer's `description`.
pub fn images_label(imaging: crate::resolve::Imaging, description: String) -> String {
    if imaging == crate::resolve::Imaging::Exact { "exact".into() } else { description }
}

/// One initial pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialPose {
    pub index: usize,
    pub depth_m: f64,
    pub tilt_deg: f64,
    pub tilt_dir_deg: f64,
    pub roll_deg: f64,
    pub u_px: f64,
    pub v_px: f64,
    pub c_t_o: Isometry3<f64>,
}

/// Draws run `index`'s initial pose (module doc).
pub fn initial_pose(seed: u64, index: usize, target: &Target, cam: &Intrinsics) -> InitialPose {
    let mut rng = SplitMix64::new(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xD1B5_4A32_D192_ED03));
    let depth_m = rng.uniform(0.2, 0.6);
    loop {
        let tilt_dir_deg = rng.uniform(0.0, 360.0);
        let tilt_deg = rng.uniform(0.0, 40.0);
        let roll_deg = rng.uniform(-90.0, 90.0);
        let (u_px, v_px) = (rng.uniform(0.0, cam.width as f64), rng.uniform(0.0, cam.height as f64));
        let axis = Unit::new_normalize(Vector3::new(tilt_dir_deg.to_radians().cos(), tilt_dir_deg.to_radians().sin(), 0.0));
        let cd_r_c = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians())
            * UnitQuaternion::from_axis_angle(&axis, tilt_deg.to_radians());
        let (x, y) = ((u_px - cam.u0) / cam.px, (v_px - cam.v0) / cam.py);
        let c_t_o = Isometry3::from_parts(Translation3::new(depth_m * x, depth_m * y, depth_m), cd_r_c.inverse());
        if border_distance_px(target, cam, &c_t_o) >= MARGIN_PX {
            return InitialPose { index, depth_m, tilt_deg, tilt_dir_deg, roll_deg, u_px, v_px, c_t_o };
        }
    }
}

/// One run's result, a CSV row.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    pub pose: InitialPose,
    pub method: Method,
    pub reason: StopReason,
    pub time_s: f64,
    pub pose_error_mm: f64,
    pub pose_error_deg: f64,
    pub path_ratio: f64,
    /// Ended at the desired pose (module doc).
    pub success: bool,
}

/// Why a line of runs.csv is not a run ([`RunRow::from_csv`]); fields are
/// numbered from 1.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RowError {
    /// The line has not the 14 fields of [`CSV_HEADER`].
    #[error("expected 14 fields, got {0}")]
    FieldCount(usize),
    /// The index is not a whole number.
    #[error("bad index `{0}`")]
    Index(String),
    /// A numeric field is not a number.
    #[error("field {field} `{text}` is not a number")]
    NotNumber { field: usize, text: String },
    /// The method is not one of [`Method`]'s names.
    #[error("unknown method `{0}`")]
    Method(String),
    /// The reason is not one of [`StopReason`]'s names.
    #[error("unknown reason `{0}`")]
    Reason(String),
    /// `success` is neither `true` nor `false`.
    #[error("field 14 `{0}` is not true or false")]
    Success(String),
}

/// Why a text is not a sweep's runs.csv ([`parse_runs_csv`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RunsCsvError {
    /// The first line is not [`CSV_HEADER`].
    #[error("not a sweep runs.csv (header differs)")]
    Header,
    /// A row (numbered as lines, the header line 1) is not a run.
    #[error("row {line}: {error}")]
    Row { line: usize, error: RowError },
}

/// The CSV header of [`RunRow`].
pub const CSV_HEADER: &str =
    "index,method,depth_m,tilt_deg,tilt_dir_deg,roll_deg,u_px,v_px,reason,time_s,pose_error_mm,pose_error_deg,path_ratio,success";

impl RunRow {
    /// The outcome's name: the loop's reason, or `false_convergence`.
    pub fn outcome(&self) -> String {
        if self.reason == StopReason::Converged && !self.success {
            return "false_convergence".into();
        }
        self.reason.name()
    }

    /// The row, numbers with a fixed precision (the bytes a merge reproduces).
    pub fn to_csv(&self) -> String {
        let p = &self.pose;
        let reason = self.reason.name();
        format!(
            "{},{},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{},{:.2},{:.6},{:.6},{:.6},{}",
            p.index,
            self.method.name(),
            p.depth_m,
            p.tilt_deg,
            p.tilt_dir_deg,
            p.roll_deg,
            p.u_px,
            p.v_px,
            reason,
            self.time_s,
            self.pose_error_mm,
            self.pose_error_deg,
            self.path_ratio,
            self.success
        )
    }

    /// Parses a row written by [`RunRow::to_csv`] (the pose is redrawn from
    /// the spec by the caller when needed; here only its recorded numbers).
    pub fn from_csv(line: &str) -> Result<Self, RowError> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 14 {
            return Err(RowError::FieldCount(f.len()));
        }
        let num = |i: usize| -> Result<f64, RowError> {
            f[i].parse::<f64>().map_err(|_| RowError::NotNumber { field: i + 1, text: f[i].into() })
        };
        let method = Method::from_name(f[1]).ok_or_else(|| RowError::Method(f[1].into()))?;
        let reason: StopReason =
            serde_json::from_value(serde_json::Value::String(f[8].into())).map_err(|_| RowError::Reason(f[8].into()))?;
        let index = f[0].parse::<usize>().map_err(|_| RowError::Index(f[0].into()))?;
        Ok(RunRow {
            pose: InitialPose {
                index,
                depth_m: num(2)?,
                tilt_deg: num(3)?,
                tilt_dir_deg: num(4)?,
                roll_deg: num(5)?,
                u_px: num(6)?,
                v_px: num(7)?,
                c_t_o: Isometry3::identity(),
            },
            method,
            reason,
            time_s: num(9)?,
            pose_error_mm: num(10)?,
            pose_error_deg: num(11)?,
            path_ratio: num(12)?,
            success: f[13].parse::<bool>().map_err(|_| RowError::Success(f[13].into()))?,
        })
    }
}

/// The loop of one method of a sweep (its desired view rendered once, for
/// every run). Errs where the loop cannot be set up (a method that needs an
/// estimator without one, a desired view that gives no features): the
/// sweep then fails before any run.
pub fn servo_for<'a>(
    spec: &SweepSpec,
    method: Method,
    target: &'a Target,
    source: &'a dyn MomentSource,
    estimator: Option<&'a dyn TiltEstimator>,
) -> Result<Servo<'a>, ServoError> {
    let mut config = ServoConfig::new(method, spec.gain, spec.period_s, spec.z_d_m, target);
    if spec.unsaturated {
        config.law = config.law.unsaturated();
    }
    config.stop.border_margin_px = spec.border_margin_px;
    if let Some(inverse) = spec.inverse {
        config.law.inverse = inverse;
    }
    Servo::new(config, target, source, estimator, &desired_c_t_o(spec.z_d_m))
}

/// A method of a sweep whose loop cannot be set up ([`servos_for`]).
#[derive(Debug, thiserror::Error)]
#[error("method {method}: {source}")]
pub struct MethodSetupError {
    pub method: Method,
    pub source: ServoError,
}

/// The loop of every method of the sweep ([`servo_for`]), set up before
/// any run: a method that cannot be set up fails the whole sweep, never a
/// row of failures per start.
pub fn servos_for<'a>(
    spec: &SweepSpec,
    target: &'a Target,
    source: &'a dyn MomentSource,
    estimator: Option<&'a dyn TiltEstimator>,
) -> Result<Vec<(Method, Servo<'a>)>, MethodSetupError> {
    spec.methods
        .iter()
        .map(|&method| {
            servo_for(spec, method, target, source, estimator).map(|s| (method, s)).map_err(|source| MethodSetupError { method, source })
        })
        .collect()
}

/// Runs `method`'s loop ([`servo_for`]) from one initial pose on the free camera.
pub fn run_one(spec: &SweepSpec, method: Method, servo: &Servo, pose: &InitialPose) -> RunRow {
    let cd_t_o = desired_c_t_o(spec.z_d_m);
    let target = servo.target;
    let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: pose.c_t_o };
    let mut steps = Vec::new();
    let out = servo.run(&mut plant, |s| steps.push(s.clone()));
    let s = Summary::new(method, "sweep", &out, &steps, &plant.c_t_o(), &cd_t_o, &[]);
    // Modulo the target's symmetry: the pose turned by pi about its normal.
    let (mut mm, mut deg) = (s.final_pose_error_mm, s.final_pose_error_deg);
    if target.is_centrally_symmetric() {
        let half_turn =
            Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI));
        let (m2, d2) = pose_error(&(plant.c_t_o() * half_turn), &cd_t_o);
        if d2 < deg {
            (mm, deg) = (m2, d2);
        }
    }
    let success = within_success_bound(mm, deg);
    RunRow {
        pose: *pose,
        method,
        reason: out.reason,
        time_s: out.t_s,
        pose_error_mm: mm,
        pose_error_deg: deg,
        path_ratio: s.path_ratio,
        success,
    }
}

/// Whether a run's final pose error counts as success: at most
/// [`SUCCESS_MM`] and [`SUCCESS_DEG`] (NaN is not).
pub fn within_success_bound(mm: f64, deg: f64) -> bool {
    mm <= SUCCESS_MM && deg <= SUCCESS_DEG
}

/// The indices shard `k` of `n` (1-based) runs: i with i mod n = k - 1.
pub fn shard_indices(total: usize, k: usize, n: usize) -> impl Iterator<Item = usize> {
    (0..total).filter(move |i| i % n == k - 1)
}

/// Wilson score interval at 95 %.
pub fn wilson(successes: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, nf) = (1.959_963_984_540_054, n as f64);
    let p = successes as f64 / nf;
    let centre = (p + z * z / (2.0 * nf)) / (1.0 + z * z / nf);
    let half = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / (1.0 + z * z / nf);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Per-method statistics.
#[derive(Debug, Clone, Serialize)]
pub struct MethodStats {
    pub method: Method,
    pub runs: usize,
    /// Runs that converged at the desired pose.
    pub converged: usize,
    pub success_rate: f64,
    pub success_ci95: (f64, f64),
    /// Convergence time of the converged runs: min, 10 %, median, 90 %, max, seconds.
    pub time_quantiles_s: Option<[f64; 5]>,
    /// Failure reasons (the loop's, or `false_convergence`) and their counts.
    pub failures: Vec<(String, usize)>,
}

/// The statistics of the rows of each method.
pub fn stats(spec: &SweepSpec, rows: &[RunRow]) -> Vec<MethodStats> {
    spec.methods
        .iter()
        .map(|&m| {
            let mine: Vec<&RunRow> = rows.iter().filter(|r| r.method == m).collect();
            let ok: Vec<f64> = {
                let mut t: Vec<f64> = mine.iter().filter(|r| r.success).map(|r| r.time_s).collect();
                t.sort_by(f64::total_cmp);
                t
            };
            let q = |p: f64| ok[((ok.len() - 1) as f64 * p).round() as usize];
            let mut failures: Vec<(String, usize)> = Vec::new();
            for r in mine.iter().filter(|r| !r.success) {
                let o = r.outcome();
                match failures.iter_mut().find(|f| f.0 == o) {
                    Some(f) => f.1 += 1,
                    None => failures.push((o, 1)),
                }
            }
            failures.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
            MethodStats {
                method: m,
                runs: mine.len(),
                converged: ok.len(),
                success_rate: if mine.is_empty() { f64::NAN } else { ok.len() as f64 / mine.len() as f64 },
                success_ci95: wilson(ok.len(), mine.len()),
                time_quantiles_s: (!ok.is_empty()).then(|| [q(0.0), q(0.1), q(0.5), q(0.9), q(1.0)]),
                failures,
            }
        })
        .collect()
}

/// The side-by-side table of the methods (summary.md).
pub fn summary_md(spec: &SweepSpec, stats: &[MethodStats]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Sweep: {} x {} poses, seed {}, {}\n", spec.target, spec.n, spec.seed, spec.images);
    let _ = writeln!(s, "| method | succeeded | success rate (95 % CI) | time to converge, s: min / p10 / median / p90 / max | failures |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for m in stats {
        let times =
            m.time_quantiles_s.map_or("".into(), |t| format!("{:.2} / {:.2} / {:.2} / {:.2} / {:.2}", t[0], t[1], t[2], t[3], t[4]));
        let fails = m.failures.iter().map(|(r, c)| format!("{r} {c}")).collect::<Vec<_>>().join(", ");
        let _ = writeln!(
            s,
            "| {} | {}/{} | {:.1} % ({:.1}-{:.1}) | {times} | {fails} |",
            m.method.name(),
            m.converged,
            m.runs,
            100.0 * m.success_rate,
            100.0 * m.success_ci95.0,
            100.0 * m.success_ci95.1
        );
    }
    s
}

/// runs.csv: the header, then the rows sorted by (index, method order).
pub fn runs_csv(spec: &SweepSpec, rows: &[RunRow]) -> String {
    let mut rows: Vec<&RunRow> = rows.iter().collect();
    let order = |m: Method| spec.methods.iter().position(|x| *x == m).unwrap_or(usize::MAX);
    rows.sort_by_key(|r| (r.pose.index, order(r.method)));
    let mut s = String::with_capacity(rows.len() * 120);
    s.push_str(CSV_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&r.to_csv());
        s.push('\n');
    }
    s
}

/// Parses runs.csv.
pub fn parse_runs_csv(text: &str) -> Result<Vec<RunRow>, RunsCsvError> {
    let mut lines = text.lines();
    if lines.next() != Some(CSV_HEADER) {
        return Err(RunsCsvError::Header);
    }
    lines.enumerate().map(|(i, l)| RunRow::from_csv(l).map_err(|error| RunsCsvError::Row { line: i + 2, error })).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use moment_servo_vision::sensor::SensorModel;

    /// A realistic sweep's spec carries its camera model through spec.json
    /// (what a merge compares), and run i images with seed + i.
    #[test]
    fn the_realistic_camera_travels_with_the_spec() {
        let ideal = SweepSpec::new("star", vec![Method::NN], 10, 1, "exact".into());
        let json = serde_json::to_string(&ideal).unwrap();
        assert!(!json.contains("sensor"), "an ideal sweep's spec.json is unchanged: {json}");
        assert_eq!(ideal.run_sensor(3), None);
        let spec = SweepSpec { sensor: Some(SensorModel { seed: 5, ..SensorModel::default() }), ..ideal };
        let back: SweepSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
        assert_eq!(spec.run_sensor(3).map(|m| m.seed), Some(8));
        assert_eq!(spec.run_sensor(3).map(|m| m.f_number), Some(SensorModel::default().f_number));
    }
}
