//! A taught folder (what `moment-servo teach` writes) as what a run needs:
//! the target, the camera, the desired depth Z_d and features s*, the tilt
//! network, the arm's model and the taught joints. Every file is read and
//! checked against the others before anything moves; a missing or
//! disagreeing file is one line naming it.

use anyhow::{Context, Result, bail};
use moment_servo_core::estimator::{NetFile, NnTilt};
use moment_servo_core::robot::Robot;
use moment_servo_core::servo::Step;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{Method, Servo, ServoConfig, TiltEstimator};
use moment_servo_core::source::MomentSource;
use moment_servo_core::target::Target;
use moment_servo_vision::calib::Calibration;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector6};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The shipped tasks' gain K of u = -K J^-1 (s - s*) (scenes/task1.toml).
pub const GAIN: f64 = 0.6;
/// The shipped tasks' control period, seconds (scenes/task1.toml).
pub const PERIOD_S: f64 = 0.05;
/// How far net.json's outline may lie from outline.poly's, as a fraction
/// of the taught outline's radius (its farthest vertex from the centroid):
/// a network learnt on the object's drawing fits a traced outline within it.
const OUTLINE_TOLERANCE: f64 = 0.02;
/// How far the taught area a* may be from the outline's A_o / Z_d^2, relative.
const AREA_TOLERANCE: f64 = 0.05;

/// A taught cell, checked.
pub struct Taught {
    pub dir: PathBuf,
    pub target: Target,
    pub calib: Calibration,
    /// Z_d, metres.
    pub z_d: f64,
    /// s* = (x_g*, y_g*, a*, m_x*, m_y*, alpha*) as measured on the taught frames.
    pub s_star: Vector6<f64>,
    /// The taught object pose in the desired camera: fronto-parallel at Z_d,
    /// its centroid where the outline's lies (the outline is in camera axes).
    pub cd_t_o: Isometry3<f64>,
    pub net: Option<NetFile>,
    pub robot_name: String,
    pub robot: Robot,
    /// The arm's URDF, its path and text.
    pub urdf: (PathBuf, String),
    /// The arm's joints at the taught view (joints.json's `after_rad`), rad.
    pub q_taught: Option<Vec<f64>>,
}

/// The arm `spec`: a robot file, or a shipped robot the tasks carry as a
/// URDF alone (the PUMA 260), its camera at the link `camera`.
pub fn open_robot(spec: &Path) -> Result<(String, Robot)> {
    open_robot_urdf(spec).map(|(name, _, _, robot)| (name, robot))
}

/// [`open_robot`], with the URDF's path and text (a simulated arm's).
pub fn open_robot_urdf(spec: &Path) -> Result<(String, PathBuf, String, Robot)> {
    use moment_servo_workbench::{robots, shipped};
    let (name, urdf, urdf_text, camera_link) = match robots::RobotFile::open(spec) {
        Ok(f) => (f.name, f.urdf, f.urdf_text, f.camera_link),
        Err(e @ robots::RobotFileError::NotFound { .. }) => {
            let name = shipped::builtin_name(spec).unwrap_or_default().to_string();
            let path = format!("robots/{name}.urdf");
            let text = shipped::file(&path).ok_or(e)?;
            (name, PathBuf::from(path), text.to_string(), "camera".to_string())
        }
        Err(e) => return Err(e.into()),
    };
    let model = moment_servo_core::robot::RobotModel::from_urdf_str(&urdf_text, &urdf.display().to_string())?;
    let robot = Robot::new(model, &camera_link)?;
    Ok((name, urdf, urdf_text, robot))
}

/// How far the network's outline `o` lies from the taught one `mine`, both
/// centred on their centroids: the Hausdorff distance between their
/// boundaries (each vertex's distance to the other polygon's edges, the
/// largest either way), at the turn of `mine` about the centroid that
/// makes it least (`learn` may store the outline turned, its major axis on
/// x): searched by the degree, then by the fiftieth of one.
fn outline_distance(mine: &[nalgebra::Point2<f64>], o: &[[f64; 2]]) -> f64 {
    let theirs: Vec<[f64; 2]> = o.to_vec();
    let mine: Vec<[f64; 2]> = mine.iter().map(|p| [p.x, p.y]).collect();
    let at = |deg: f64| {
        let (sn, cs) = deg.to_radians().sin_cos();
        let turned: Vec<[f64; 2]> = mine.iter().map(|m| [cs * m[0] - sn * m[1], sn * m[0] + cs * m[1]]).collect();
        one_way(&turned, &theirs).max(one_way(&theirs, &turned))
    };
    let best = (0..360).map(f64::from).min_by(|a, b| at(*a).total_cmp(&at(*b))).unwrap_or(0.0);
    (-50..=50).map(|k| at(best + f64::from(k) / 50.0)).fold(f64::INFINITY, f64::min)
}

/// The largest distance of a vertex of `a` to the boundary of polygon `b`.
fn one_way(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let seg = |p: [f64; 2], u: [f64; 2], v: [f64; 2]| {
        let (dx, dy) = (v[0] - u[0], v[1] - u[1]);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 { (((p[0] - u[0]) * dx + (p[1] - u[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (p[0] - u[0] - t * dx).hypot(p[1] - u[1] - t * dy)
    };
    let n = b.len();
    a.iter().map(|&p| (0..n).map(|i| seg(p, b[i], b[(i + 1) % n])).fold(f64::INFINITY, f64::min)).fold(0.0, f64::max)
}

/// The centroid of a polygon (Green's theorem: g = (1 / 6A) sum (p_i + p_(i+1)) (p_i x p_(i+1))).
fn centroid(p: &[[f64; 2]]) -> [f64; 2] {
    let n = p.len();
    let (mut a, mut gx, mut gy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (u, v) = (p[i], p[(i + 1) % n]);
        let c = u[0] * v[1] - v[0] * u[1];
        a += c / 2.0;
        gx += (u[0] + v[0]) * c;
        gy += (u[1] + v[1]) * c;
    }
    [gx / (6.0 * a), gy / (6.0 * a)]
}

impl Taught {
    /// Reads and checks `dir` for the arm `robot` (`needs_net`: the method
    /// reads the tilt network).
    pub fn load(dir: &Path, robot: &Path, needs_net: bool) -> Result<Self> {
        if !dir.is_dir() {
            bail!("--taught {}: not a directory (a folder `moment-servo teach` wrote)", dir.display());
        }
        let file = |name: &str| -> Result<PathBuf> {
            let p = dir.join(name);
            if !p.is_file() {
                bail!("{}: missing from the taught folder (`moment-servo teach` writes it)", p.display());
            }
            Ok(p)
        };
        let shown = |name: &str| dir.join(name).display().to_string();
        check_manifest(dir)?;
        // The outline, and the network's copy of it.
        let poly_path = file("outline.poly")?;
        let pts = moment_servo_core::polyfile::read_xy(&poly_path)?;
        let target = Target::from_polygon("taught", pts.iter().map(|p| nalgebra::Point2::new(p[0], p[1])).collect())
            .with_context(|| shown("outline.poly"))?;
        let net = match dir.join("net.json").is_file() {
            true => Some(NetFile::read(&file("net.json")?)?),
            false if needs_net => bail!("{}: missing from the taught folder, and the method reads the tilt network", shown("net.json")),
            false => None,
        };
        if let Some(o) = net.as_ref().and_then(|n| n.outline.as_ref()) {
            let mine = target.polygon().unwrap_or(&[]);
            let far = outline_distance(mine, o);
            let radius = mine.iter().map(|p| p.coords.norm()).fold(0.0, f64::max);
            if !(far <= OUTLINE_TOLERANCE * radius) {
                bail!(
                    "{}: its outline is not outline.poly's (the boundaries {:.3} mm apart at best, more than {:.0} % of the outline's {:.2} mm radius): the network of another object",
                    shown("net.json"),
                    far * 1e3,
                    OUTLINE_TOLERANCE * 100.0,
                    radius * 1e3
                );
            }
        }
        let calib = Calibration::from_file(&file("camera_info.yaml")?)?;
        // s* and Z_d.
        let d: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(file("desired.json")?).with_context(|| format!("cannot read {}", shown("desired.json")))?,
        )
        .with_context(|| format!("{}: not JSON", shown("desired.json")))?;
        let num = |k: &str| -> Result<f64> {
            d[k].as_f64().filter(|v| v.is_finite()).with_context(|| format!("{}: `{k}` must be a finite number", shown("desired.json")))
        };
        let z_d = num("depth_m")?;
        if z_d <= 0.0 {
            bail!("{}: depth_m must be the positive depth Z_d of the desired view in metres, got {z_d}", shown("desired.json"));
        }
        let (xg, yg, a, alpha) = (num("x_g")?, num("y_g")?, num("a")?, num("alpha")?);
        if a <= 0.0 {
            bail!("{}: the area a must be positive, got {a}", shown("desired.json"));
        }
        let a_model = target.area_m2() / (z_d * z_d);
        if (a / a_model - 1.0).abs() > AREA_TOLERANCE {
            bail!(
                "{}: a = {a:.6e} disagrees with outline.poly at depth_m = {z_d} m (A_o / Z_d^2 = {a_model:.6e}): files of two teachings",
                shown("desired.json")
            );
        }
        let (beta, gamma) = match (d["beta_deg"].as_f64(), d["gamma_deg"].as_f64()) {
            (Some(b), Some(g)) if b.is_finite() && g.is_finite() => (b.to_radians(), g.to_radians()),
            _ if needs_net => bail!(
                "{}: no beta_deg, gamma_deg (the network's reading at the desired view; taught with --no-learn?)",
                shown("desired.json")
            ),
            _ => (0.0, 0.0),
        };
        let s_star = Vector6::new(xg, yg, a, beta, gamma, alpha);
        let g = centroid(&pts);
        let cd_t_o = Isometry3::from_parts(Translation3::new(g[0], g[1], z_d), UnitQuaternion::identity());
        // The arm, and its joints at the taught view.
        let (robot_name, urdf_path, urdf_text, robot) = open_robot_urdf(robot).with_context(|| format!("--robot {}", robot.display()))?;
        let q_taught = match dir.join("joints.json").is_file() {
            false => None,
            true => {
                let j: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(file("joints.json")?).with_context(|| format!("cannot read {}", shown("joints.json")))?,
                )
                .with_context(|| format!("{}: not JSON", shown("joints.json")))?;
                let q: Option<Vec<f64>> =
                    j["after_rad"].as_array().and_then(|v| v.iter().map(|x| x.as_f64().filter(|x| x.is_finite())).collect());
                let q = q.with_context(|| format!("{}: `after_rad` must be a list of joint angles, rad", shown("joints.json")))?;
                if q.len() != robot.dof() {
                    bail!("{}: {} joints, and the arm {robot_name} has {}", shown("joints.json"), q.len(), robot.dof());
                }
                if let Some(taught) = j["robot"].as_str().filter(|r| !r.is_empty() && *r != robot_name) {
                    bail!("{}: taught on the arm {taught}, and --robot names {robot_name}", shown("joints.json"));
                }
                Some(q)
            }
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            target,
            calib,
            z_d,
            s_star,
            cd_t_o,
            net,
            robot_name,
            robot,
            urdf: (urdf_path, urdf_text),
            q_taught,
        })
    }

    /// The camera at the taught joints in the arm's base frame, b_T_cd = FK(q_taught).
    pub fn b_t_cd(&self) -> Option<Isometry3<f64>> {
        self.q_taught.as_ref().map(|q| self.robot.fk(&nalgebra::DVector::from_column_slice(q)))
    }

    /// The taught cell as a simulated one, the arm starting at `q_start`
    /// ([`Scene::of_cell`]): to rehearse on before the arm moves.
    pub fn rehearsal(&self, q_start: &[f64]) -> Result<moment_servo_workbench::scene::Scene> {
        let q_d = self.q_taught.as_ref().with_context(|| {
            format!("{}: no joints.json (taught without --arm): a rehearsal needs the taught view's joints", self.dir.display())
        })?;
        if q_start.len() != self.robot.dof() {
            bail!("--start-joints-deg has {} angles, and the arm {} has {} joints", q_start.len(), self.robot_name, self.robot.dof());
        }
        let (urdf, text) = self.urdf.clone();
        Ok(moment_servo_workbench::scene::Scene::of_cell(
            &self.dir,
            self.target.clone(),
            self.calib.intrinsics,
            (urdf, text, self.robot.clone()),
            self.cd_t_o,
            nalgebra::DVector::from_column_slice(q_d),
            nalgebra::DVector::from_column_slice(q_start),
            (GAIN, PERIOD_S),
        )?)
    }

    /// Refuses frames of another size than the taught calibration's, from
    /// `source` (a camera, a CameraInfo topic).
    pub fn check_frame_size(&self, width: u32, height: u32, source: &str) -> Result<()> {
        let cam = self.calib.intrinsics;
        if (width, height) != (cam.width, cam.height) {
            bail!(
                "{}: calibrated for {} x {} frames, and {source} gives {width} x {height}: the calibration of another camera or mode",
                self.dir.join("camera_info.yaml").display(),
                cam.width,
                cam.height
            );
        }
        Ok(())
    }

    /// The cell's name: the folder's.
    pub fn name(&self) -> String {
        self.dir.file_name().map_or_else(|| self.dir.display().to_string(), |n| n.to_string_lossy().into_owned())
    }

    /// The tilt network `method` reads, if it reads one.
    pub fn estimator(&self, method: Method) -> Result<Option<NnTilt>> {
        match (&self.net, method.needs_estimator()) {
            (Some(n), true) => Ok(Some(NnTilt::new(n.clone()).with_context(|| self.dir.join("net.json").display().to_string())?)),
            _ => Ok(None),
        }
    }

    /// The servo of the taught cell: `method` at the shipped gain and
    /// period at Z_d, on the taught outline at cd_T_o, and s* the taught
    /// features (its tilt pair scaled as the method's features are).
    pub fn servo<'a>(&'a self, method: Method, est: Option<&'a NnTilt>, source: &'a dyn MomentSource) -> Result<Servo<'a>> {
        let cfg = ServoConfig::new(method, GAIN, PERIOD_S, self.z_d, &self.target);
        let mut servo = Servo::new(cfg, &self.target, source, est.map(|e| e as &dyn TiltEstimator), &self.cd_t_o)
            .with_context(|| format!("{}: the taught view", self.dir.display()))?;
        let mut s_star = self.s_star;
        s_star[3] *= servo.config.cx;
        s_star[4] *= servo.config.cy;
        servo.set_desired(s_star, s_star[2]);
        Ok(servo)
    }

    /// The run's summary as a taught cell writes it: the figures that need
    /// the object's pose null, the path against the taught camera b_T_cd
    /// (cd_T_c = b_T_cd^-1 b_T_c at the end), and the cell's folder and arm.
    /// Also the camera's end from the taught view by the joints (mm, deg).
    pub fn summary_json(&self, summary: &Summary, steps: &[Step], b_t_c: &Isometry3<f64>) -> Result<(Value, Option<(f64, f64)>)> {
        let b_t_cd = self.b_t_cd();
        let mut v = serde_json::to_value(summary)?;
        for k in ["max_beta_error_deg", "max_gamma_error_deg", "max_depth_error_m", "straight_distance_m", "path_ratio"] {
            v[k] = Value::Null;
        }
        let ended = b_t_cd.map(|cd| {
            let cd_t_c = cd.inverse() * b_t_c;
            (cd_t_c.translation.vector.norm() * 1e3, cd_t_c.rotation.angle().to_degrees())
        });
        if let (Some(cd), Some(first)) = (b_t_cd, steps.first()) {
            let straight = (cd.translation.vector - first.b_t_c.translation.vector).norm();
            v["straight_distance_m"] = serde_json::json!(straight);
            v["path_ratio"] = serde_json::json!(if straight > 0.0 { summary.path_length_m / straight } else { f64::NAN });
        }
        v["taught"] = serde_json::json!({
            "dir": self.dir.display().to_string(),
            "robot": self.robot_name,
            "camera_from_taught_view_mm": ended.map(|e| e.0),
            "camera_from_taught_view_deg": ended.map(|e| e.1),
        });
        Ok((v, ended))
    }
}

/// The object's pose where no truth is known: NaN throughout, so that the
/// log's truth columns stay empty.
pub fn unknown_pose() -> Isometry3<f64> {
    let nan = f64::NAN;
    Isometry3::from_parts(Translation3::new(nan, nan, nan), UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(nan, nan, nan, nan)))
}

/// Each file manifest.json lists is present with its digest (where there is
/// a manifest): a file changed or removed since `teach` is refused.
fn check_manifest(dir: &Path) -> Result<()> {
    use sha2::Digest;
    let p = dir.join("manifest.json");
    if !p.is_file() {
        return Ok(());
    }
    let shown = p.display().to_string();
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).with_context(|| format!("cannot read {shown}"))?)
        .with_context(|| format!("{shown}: not JSON"))?;
    for e in m["files"].as_array().map_or(&[][..], |v| v.as_slice()) {
        let (Some(rel), Some(want)) = (e["file"].as_str(), e["sha256"].as_str()) else { continue };
        let f = dir.join(rel);
        let bytes =
            std::fs::read(&f).map_err(|_| anyhow::anyhow!("{}: missing from the taught folder (manifest.json lists it)", f.display()))?;
        let hex: String = sha2::Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect();
        if hex != want {
            bail!("{}: changed since it was taught (its SHA-256 is not manifest.json's)", f.display());
        }
    }
    Ok(())
}
