//! Scenes: a task of the paper as a TOML file (target, camera, robot base
//! placement, desired and initial camera poses, gains), validated and resolved
//! into poses and joint configurations.
//!
//! Frames: w the world (table top, z up), b the robot base, o the target
//! (its plane z_o = 0, z_o pointing into the table), c the camera, cd the
//! desired camera.
//!
//! The desired pose is the paper's: target fronto-parallel and centred at
//! depth Z_d, cd_T_o = (I, (0, 0, Z_d)) (target axes along the image axes).
//! The initial pose is given by the features it must produce, in the paper's
//! units (Tables 3-4): x_g, y_g (pixels from the principal point), a (pixels^2),
//! m_x = beta, m_y = gamma (degrees) and alpha (degrees), where
//! cd_R_c = Rz(psi) Ry(gamma) Rx(beta) is the current camera's rotation relative
//! to the desired one and alpha = 1/2 atan2(2 mu11, mu20 - mu02) the image
//! orientation. The loader solves for the pose that produces them
//! ([`solve_initial_pose`]), then for the joint angles that reach both poses.
//!
//! File format (every length in metres, every angle in degrees, as named):
//!
//! ```toml
//! name = "task1"
//! [target]
//! shape = "star"                  # star | whale | a .poly file, relative to this file
//! xyz_m = [0.0, 0.0, 0.002]       # pose of o in w; rpy = URDF's roll, pitch, yaw
//! rpy_deg = [180.0, 0.0, 0.0]
//! [camera]                        # optional: default JAI CM-030 GE + 8 mm lens
//! width = 656                     # and height, px, py, u0, v0 (all or none)
//! model = "ideal"                 # ideal | jai (the realistic camera, docs/explanation/camera.md)
//! [robot]
//! urdf = "../robots/puma260.urdf" # relative to this file
//! camera_link = "camera"
//! base_xyz_m = [-0.3, 0.0, 0.0]   # pose of b in w
//! base_rpy_deg = [0.0, 0.0, 0.0]
//! [desired]
//! depth_m = 0.1
//! q_seed_deg = [0, 30, -120, 0, 60, 0]   # IK seed: picks the arm's branch
//! [initial]
//! x_g_px = -152.0
//! y_g_px = 200.0
//! a_px2 = 495.0
//! m_x_deg = -30.0
//! m_y_deg = 36.0
//! alpha_deg = -43.6
//! q_seed_deg = [0, 30, -120, 0, 60, 0]
//! [control]
//! gain = 0.6
//! period_s = 0.05
//! ```

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_core::robot::{PoseIkOptions, Robot, RobotError, se3};
use moment_servo_core::target::{Target, TargetError, project_polygon, view_margin_px};
use moment_servo_vision::lens::Distortion;
use moment_servo_vision::sensor::{CameraModel, SensorModel};
use nalgebra::{DVector, Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3, Vector4};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of scene files. Every variant names the file and the field.
#[derive(Debug, Error)]
pub enum SceneError {
    #[error("cannot read scene {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("no scene file `{path}`, and no shipped scene of that name (shipped: {names})")]
    NotFound { path: String, names: String },
    #[error("scene {path} is not valid TOML: {message}")]
    Syntax { path: String, message: String },
    #[error("scene {path}: missing field `{field}` ({expected})")]
    Missing { path: String, field: String, expected: &'static str },
    #[error("scene {path}: field `{field}` must be {expected}")]
    Invalid { path: String, field: String, expected: String },
    #[error("scene {path}: missing field `{field}`; found `{found}`, a typo?")]
    Misspelt { path: String, field: String, found: String },
    #[error("scene {path}: unknown field `{field}` (a typo?)")]
    Unknown { path: String, field: String },
    #[error("scene {path}: field `{field}`: {source}")]
    Target { path: String, field: String, source: Box<TargetError> },
    #[error("scene {path}: field `{field}`: {source}")]
    Robot { path: String, field: String, source: Box<RobotError> },
    #[error("scene {path}: the {pose} pose is unreachable (field `{field}`): {source}")]
    Unreachable { path: String, pose: &'static str, field: String, source: Box<RobotError> },
    #[error("scene {path}: target out of view at the {pose} pose (field `{field}`): {detail}")]
    OutOfView { path: String, pose: &'static str, field: String, detail: String },
    #[error("scene {path}: no pose produces the initial features (field `{field}`): {detail}")]
    NoPose { path: String, field: String, detail: String },
    #[error("scene {path}: the image: {source}")]
    Image { path: String, source: Box<moment_servo_core::source::SourceError> },
    #[error("scene {path}: the target's orientation alpha is undefined in this view: {detail}")]
    AlphaUndefined { path: String, detail: String },
    #[error("scene {path} on another robot: {source}")]
    RobotFile { path: String, source: Box<crate::robots::RobotFileError> },
}

/// The paper's image features s = (x_g, y_g, a, m_x, m_y, alpha), in
/// normalized image units and radians (c_x = c_y = 1: m_x = beta, m_y = gamma).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Features {
    /// Centroid, normalized: x_g = m10/m00, y_g = m01/m00.
    pub x_g: f64,
    pub y_g: f64,
    /// Area m00, normalized units.
    pub a: f64,
    /// beta, gamma: cd_R_c = Rz(psi) Ry(gamma) Rx(beta), rad.
    pub m_x: f64,
    pub m_y: f64,
    /// 1/2 atan2(2 mu11, mu20 - mu02), rad (Chaumette 2004, eq. 25).
    pub alpha: f64,
}

/// The features in the paper's units: pixels, pixels^2, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeaturesPx {
    pub x_g_px: f64,
    pub y_g_px: f64,
    pub a_px2: f64,
    pub m_x_deg: f64,
    pub m_y_deg: f64,
    pub alpha_deg: f64,
}

impl Features {
    /// From the image's central moments and the camera's rotation relative to
    /// the desired camera, cd_R_c. `None` when alpha is undefined.
    pub fn new(mu: &CentralMoments, cd_r_c: &UnitQuaternion<f64>) -> Option<Self> {
        let se3::Zyx { beta, gamma, .. } = se3::Zyx::of_quaternion(cd_r_c);
        Some(Self { x_g: mu.xg(), y_g: mu.yg(), a: mu.area(), m_x: beta, m_y: gamma, alpha: mu.alpha().ok()? })
    }

    /// Pixel and degree values: x_g px, y_g py, a px py (offsets from the principal point).
    pub fn to_px(&self, cam: &Intrinsics) -> FeaturesPx {
        FeaturesPx {
            x_g_px: self.x_g * cam.px,
            y_g_px: self.y_g * cam.py,
            a_px2: self.a * cam.px * cam.py,
            m_x_deg: self.m_x.to_degrees(),
            m_y_deg: self.m_y.to_degrees(),
            alpha_deg: self.alpha.to_degrees(),
        }
    }
}

impl FeaturesPx {
    /// Back to normalized units and radians.
    pub fn to_normalized(&self, cam: &Intrinsics) -> Features {
        Features {
            x_g: self.x_g_px / cam.px,
            y_g: self.y_g_px / cam.py,
            a: self.a_px2 / (cam.px * cam.py),
            m_x: self.m_x_deg.to_radians(),
            m_y: self.m_y_deg.to_radians(),
            alpha: self.alpha_deg.to_radians(),
        }
    }
}

/// The desired pose cd_T_o: fronto-parallel, centred, at depth `z_d_m`.
pub fn desired_c_t_o(z_d_m: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(0.0, 0.0, z_d_m), UnitQuaternion::identity())
}

/// Why a target's exact image gives no moments (its projected outline).
#[derive(Debug, Error)]
pub enum ImageMomentsError {
    /// The target is a mask, not a polygon: it has no outline to project.
    #[error("a mask target has no outline")]
    NoOutline,
    /// The outline does not project (a vertex behind the camera).
    #[error(transparent)]
    Project(#[from] TargetError),
    /// The projected outline gives no moments (a degenerate image).
    #[error(transparent)]
    Moments(#[from] moment_servo_core::moments::MomentError),
}

/// Why no camera pose shows the features a task asks for
/// ([`solve_initial_pose`]).
#[derive(Debug, Error)]
pub enum PoseSolveError {
    /// The asked area or the desired depth is not positive.
    #[error("area must be > 0 (got {area}) and depth > 0 (got {depth_m})")]
    BadInput { area: f64, depth_m: f64 },
    /// No start of the sweep over psi sees the target.
    #[error("no start pose sees the target")]
    NoStart,
    /// The Newton step's Jacobian is singular.
    #[error("the features do not determine the pose (singular Jacobian)")]
    Singular,
    /// Newton's method stopped before the features matched.
    #[error("Newton's method stopped with residual {0:.3e} (alpha, x_g, y_g, ln a)")]
    Residual(f64),
    /// A trial pose gives no image of the target.
    #[error(transparent)]
    View(#[from] ImageMomentsError),
    /// A trial pose's image has no orientation.
    #[error(transparent)]
    Alpha(moment_servo_core::moments::Alpha),
}

/// Exact central moments (order 2) of the target's unclipped image at c_T_o.
fn image_moments(target: &Target, c_t_o: &Isometry3<f64>) -> Result<CentralMoments, ImageMomentsError> {
    let outline = target.polygon().ok_or(ImageMomentsError::NoOutline)?;
    let img = project_polygon(c_t_o, outline)?;
    let m = Moments::from_polygon(&img, 2)?;
    Ok(CentralMoments::from_raw(&m)?)
}

/// The camera pose relative to the target, c_T_o, whose image features are
/// `want` (beta and gamma exactly; x_g, y_g, a, alpha by Newton's method on the
/// exact moments of the projected outline), with the desired pose at depth
/// `z_d_m`. The unknowns are psi (the rotation about the optical axis in
/// cd_R_c = Rz(psi) Ry(gamma) Rx(beta)) and the target's position in the
/// camera frame. Start: the centroid's direction (x_g, y_g, 1), its distance
/// from the area of a small tilted patch, a = A |n . d| / (D^2 d_z^3) (d the
/// unit direction, n the target's normal), and psi from a sweep.
pub fn solve_initial_pose(target: &Target, want: &Features, z_d_m: f64) -> Result<Isometry3<f64>, PoseSolveError> {
    let cd_t_o = desired_c_t_o(z_d_m);
    let rot = |psi: f64| UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(want.m_x, want.m_y, psi));
    // c_T_o for unknowns x = (psi, P): c_R_o = cd_R_c^T cd_R_o, c_t_o = P.
    let pose = |x: &Vector4<f64>| {
        let c_r_o = rot(x[0]).inverse() * cd_t_o.rotation;
        Isometry3::from_parts(Translation3::new(x[1], x[2], x[3]), c_r_o)
    };
    let residual = |x: &Vector4<f64>| -> Result<Vector4<f64>, PoseSolveError> {
        let mu = image_moments(target, &pose(x))?;
        let alpha = mu.alpha().map_err(PoseSolveError::Alpha)?;
        // alpha is defined modulo pi: wrap the difference to (-pi/2, pi/2].
        let mut da = alpha - want.alpha;
        while da > std::f64::consts::FRAC_PI_2 {
            da -= std::f64::consts::PI;
        }
        while da <= -std::f64::consts::FRAC_PI_2 {
            da += std::f64::consts::PI;
        }
        // Scale so each entry is relative: centroid / area in log.
        Ok(Vector4::new(da, mu.xg() - want.x_g, mu.yg() - want.y_g, (mu.area() / want.a).ln()))
    };
    if !(want.a > 0.0 && z_d_m > 0.0) {
        return Err(PoseSolveError::BadInput { area: want.a, depth_m: z_d_m });
    }
    let area_o = target.area_m2();
    let start_for = |psi: f64| {
        let d = Vector3::new(want.x_g, want.y_g, 1.0).normalize();
        let n = (rot(psi).inverse() * cd_t_o.rotation) * Vector3::z();
        let dist = (area_o * n.dot(&d).abs().max(0.05) / (want.a * d.z.powi(3))).sqrt();
        let p = d * dist;
        Vector4::new(psi, p.x, p.y, p.z)
    };
    // Starts: a sweep of psi; Newton from the best few. Several poses can
    // give the same features (alpha is an axis, defined modulo pi, and a
    // centrally symmetric target looks the same turned by pi): of the
    // solutions take the one with the smallest |psi|, the least turn about
    // the optical axis from the desired pose.
    let mut starts: Vec<(Vector4<f64>, f64)> = (0..72)
        .map(|k| start_for(-std::f64::consts::PI + k as f64 * std::f64::consts::PI / 36.0))
        .filter_map(|x| residual(&x).ok().map(|r| (x, r.norm())))
        .collect();
    if starts.is_empty() {
        return Err(PoseSolveError::NoStart);
    }
    starts.sort_by(|a, b| a.1.total_cmp(&b.1));
    let newton = |mut x: Vector4<f64>| -> Result<Vector4<f64>, PoseSolveError> {
        for _ in 0..100 {
            let r = residual(&x)?;
            if r.amax() < 1e-13 {
                return Ok(x);
            }
            let mut j = Matrix4::zeros();
            for k in 0..4 {
                let h = if k == 0 { 1e-7 } else { 1e-7 * x[3].abs().max(1e-3) };
                let mut xp = x;
                xp[k] += h;
                let mut xm = x;
                xm[k] -= h;
                let col = (residual(&xp)? - residual(&xm)?) / (2.0 * h);
                j.set_column(k, &col);
            }
            let dx = j.lu().solve(&(-r)).ok_or(PoseSolveError::Singular)?;
            // Damped: keep the depth positive and the residual falling.
            let mut t = 1.0;
            while t > 1e-4 {
                let xn = x + dx * t;
                if xn[3] > 0.0 && residual(&xn).map(|rn| rn.norm() < r.norm()).unwrap_or(false) {
                    x = xn;
                    break;
                }
                t *= 0.5;
            }
            if t <= 1e-4 {
                break;
            }
        }
        let r = residual(&x)?;
        if r.amax() < 1e-9 { Ok(x) } else { Err(PoseSolveError::Residual(r.amax())) }
    };
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let mut best: Option<Vector4<f64>> = None;
    let mut last_err = PoseSolveError::NoStart;
    for (x0, _) in starts.iter().take(12) {
        match newton(*x0) {
            Ok(mut x) => {
                x[0] = wrap(x[0]);
                if best.is_none_or(|b| x[0].abs() < b[0].abs() - 1e-9) {
                    best = Some(x);
                }
            }
            Err(e) => last_err = e,
        }
    }
    best.map(|x| pose(&x)).ok_or(last_err)
}

/// One resolved camera pose of a task.
#[derive(Debug, Clone)]
pub struct TaskPose {
    /// The target in the camera frame.
    pub c_t_o: Isometry3<f64>,
    /// The camera in the world.
    pub w_t_c: Isometry3<f64>,
    /// Joint angles that put the camera there, rad.
    pub q: DVector<f64>,
    /// The features seen there (exact polygon moments; beta, gamma from the pose).
    pub features: Features,
}

/// A loaded, validated task.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    /// The file it was read from (for a shipped scene, its name).
    pub path: PathBuf,
    /// Compiled into the library ([`crate::shipped`]) rather than read from disk.
    pub shipped: bool,
    pub target: Target,
    /// The target frame in the world.
    pub w_t_o: Isometry3<f64>,
    pub camera: Intrinsics,
    /// How the camera images: the ideal camera or the realistic JAI model.
    pub camera_model: CameraModel,
    /// The robot's URDF: its path (relative to the repository for a shipped
    /// scene) and its text.
    pub urdf: PathBuf,
    pub urdf_text: String,
    pub robot: Robot,
    /// The robot base in the world.
    pub w_t_b: Isometry3<f64>,
    /// Desired depth Z_d, m.
    pub depth_m: f64,
    pub desired: TaskPose,
    pub initial: TaskPose,
    /// The initial features the file asks for.
    pub initial_asked: FeaturesPx,
    /// Proportional gain K of u = -K J^-1 (s - s*).
    pub gain: f64,
    /// Control period, s.
    pub period_s: f64,
}

/// Reads typed fields out of a TOML table, naming `section.field` in errors.
struct Fields<'a> {
    path: &'a str,
    prefix: String,
    table: &'a toml::Table,
    used: std::cell::RefCell<Vec<String>>,
}

impl<'a> Fields<'a> {
    fn new(path: &'a str, prefix: &str, table: &'a toml::Table) -> Self {
        Self { path, prefix: prefix.into(), table, used: Default::default() }
    }

    fn name(&self, key: &str) -> String {
        if self.prefix.is_empty() { key.into() } else { format!("{}.{key}", self.prefix) }
    }

    fn get(&self, key: &str) -> Option<&'a toml::Value> {
        self.used.borrow_mut().push(key.into());
        self.table.get(key)
    }

    fn missing(&self, key: &str, expected: &'static str) -> SceneError {
        // A key one or two edits away is most likely this one misspelt.
        if let Some(typo) = self.table.keys().find(|k| k.as_str() != key && edit_distance(k, key) <= 2) {
            return SceneError::Misspelt { path: self.path.into(), field: self.name(key), found: self.name(typo) };
        }
        SceneError::Missing { path: self.path.into(), field: self.name(key), expected }
    }

    fn invalid(&self, key: &str, expected: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: self.path.into(), field: self.name(key), expected: expected.into() }
    }

    fn sub(&self, key: &str) -> Result<Fields<'a>, SceneError> {
        match self.get(key) {
            Some(toml::Value::Table(t)) => Ok(Fields::new(self.path, &self.name(key), t)),
            Some(_) => Err(self.invalid(key, "a table")),
            None => Err(self.missing(key, "a table")),
        }
    }

    fn opt_sub(&self, key: &str) -> Result<Option<Fields<'a>>, SceneError> {
        if self.table.contains_key(key) { self.sub(key).map(Some) } else { Ok(None) }
    }

    fn number(v: &toml::Value) -> Option<f64> {
        match v {
            toml::Value::Float(f) => Some(*f),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        }
    }

    fn f64(&self, key: &str, expected: &'static str) -> Result<f64, SceneError> {
        let v = self.get(key).ok_or_else(|| self.missing(key, expected))?;
        let x = Self::number(v).ok_or_else(|| self.invalid(key, expected))?;
        if !x.is_finite() {
            return Err(self.invalid(key, format!("{expected}, finite (got {x})")));
        }
        Ok(x)
    }

    fn positive(&self, key: &str, expected: &'static str) -> Result<f64, SceneError> {
        let x = self.f64(key, expected)?;
        if !(x > 0.0) {
            return Err(self.invalid(key, format!("{expected}, > 0 (got {x})")));
        }
        Ok(x)
    }

    fn str(&self, key: &str, expected: &'static str) -> Result<&'a str, SceneError> {
        match self.get(key) {
            Some(toml::Value::String(s)) => Ok(s),
            Some(_) => Err(self.invalid(key, expected)),
            None => Err(self.missing(key, expected)),
        }
    }

    fn vec(&self, key: &str, n: usize, expected: &'static str) -> Result<Vec<f64>, SceneError> {
        let v = self.get(key).ok_or_else(|| self.missing(key, expected))?;
        let arr = v.as_array().ok_or_else(|| self.invalid(key, expected))?;
        if n > 0 && arr.len() != n {
            return Err(self.invalid(key, format!("{expected} ({n} numbers, got {})", arr.len())));
        }
        arr.iter()
            .map(|x| Self::number(x).filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| self.invalid(key, format!("{expected} (finite numbers)")))
    }

    fn vec3(&self, key: &str, expected: &'static str) -> Result<[f64; 3], SceneError> {
        let v = self.vec(key, 3, expected)?;
        Ok([v[0], v[1], v[2]])
    }

    /// Errors on any key not read.
    fn finish(&self) -> Result<(), SceneError> {
        let used = self.used.borrow();
        for k in self.table.keys() {
            if !used.contains(k) {
                return Err(SceneError::Unknown { path: self.path.into(), field: self.name(k) });
            }
        }
        Ok(())
    }
}

/// Levenshtein distance between two short strings.
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn pose_deg(xyz: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    se3::pose_from_xyz_rpy(xyz, [rpy_deg[0].to_radians(), rpy_deg[1].to_radians(), rpy_deg[2].to_radians()])
}

/// Smallest margin, in pixels, the target's outline must keep from the
/// image border at the initial and desired poses.
pub const VIEW_MARGIN_PX: f64 = 0.0;

/// The keys of a `[camera]` table that are the intrinsics; the others are
/// the sensor's.
const INTRINSIC_KEYS: [&str; 6] = ["width", "height", "px", "py", "u0", "v0"];

impl Scene {
    /// The loop's configuration for this scene ([`moment_servo_core::servo::ServoConfig::new`]
    /// with its gain, period, desired depth and target).
    pub fn servo_config(&self, method: moment_servo_core::servo::Method) -> moment_servo_core::servo::ServoConfig {
        moment_servo_core::servo::ServoConfig::new(method, self.gain, self.period_s, self.depth_m, &self.target)
    }

    /// Reads, validates and resolves a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: shown.clone(), source })?;
        Self::from_str(&text, path)
    }

    /// A scene file, or where no file of that name exists, the shipped scene
    /// of that name (`task1`..`task4`, [`crate::shipped::SCENES`]): a file
    /// always takes precedence.
    pub fn open(spec: &Path) -> Result<Self, SceneError> {
        if let Some(name) = crate::shipped::builtin_name(spec) {
            if crate::shipped::scene(name).is_some() {
                return Self::shipped(name);
            }
            return Err(SceneError::NotFound { path: name.into(), names: crate::shipped::SCENES.join(", ") });
        }
        Self::load(spec)
    }

    /// [`Scene::open`] with the arm `robot` in place of the scene's own: a
    /// robot file or a shipped robot's name ([`crate::robots`]), placed as
    /// its file places it for this scene's name. `None`, or the name of the
    /// scene's own robot, is the scene as it stands.
    pub fn open_on(spec: &Path, robot: Option<&Path>) -> Result<Self, SceneError> {
        let Some(robot) = robot else { return Self::open(spec) };
        let shown = || {
            crate::shipped::builtin_name(spec)
                .filter(|n| crate::shipped::scene(n).is_some())
                .map_or_else(|| spec.display().to_string(), |n| format!("{n} (shipped)"))
        };
        match crate::robots::RobotFile::open(robot) {
            Ok(file) => {
                if let Some(name) = crate::shipped::builtin_name(spec)
                    && let Some((_, text)) = crate::shipped::scene(name)
                {
                    return Self::parse_on(text, Path::new(name), true, Some(&file));
                }
                let text = std::fs::read_to_string(spec).map_err(|source| SceneError::Io { path: shown(), source })?;
                Self::parse_on(&text, spec, false, Some(&file))
            }
            Err(crate::robots::RobotFileError::NotFound { name, names }) => {
                // No file: the scene's own robot, if it is the one asked for.
                let scene = Self::open(spec)?;
                if scene.robot.model.name == name {
                    return Ok(scene);
                }
                let source = crate::robots::RobotFileError::NotFound { name, names };
                Err(SceneError::RobotFile { path: shown(), source: Box::new(source) })
            }
            Err(e) => Err(SceneError::RobotFile { path: shown(), source: Box::new(e) }),
        }
    }

    /// The shipped scene `name` (`task1`..`task4`). Its relative references
    /// (the URDF, a .poly target) resolve among the shipped files.
    pub fn shipped(name: &str) -> Result<Self, SceneError> {
        let (_, text) = crate::shipped::scene(name)
            .ok_or_else(|| SceneError::NotFound { path: name.into(), names: crate::shipped::SCENES.join(", ") })?;
        Self::parse(text, Path::new(name), true)
    }

    /// Parses scene text; `path` names it in errors and anchors relative paths.
    pub fn from_str(text: &str, path: &Path) -> Result<Self, SceneError> {
        Self::parse(text, path, false)
    }

    /// Reads a file the scene refers to: relative to the scene's directory
    /// on disk, or among the shipped files (relative to scenes/).
    fn read_ref(dir: &Path, rel: &str, shipped: bool) -> Result<(PathBuf, String), std::io::Error> {
        if !shipped {
            let f = dir.join(rel);
            let text = std::fs::read_to_string(&f)?;
            return Ok((f, text));
        }
        let not_shipped = || std::io::Error::new(std::io::ErrorKind::NotFound, format!("`{rel}` is not a shipped file"));
        let path = crate::shipped::resolve("scenes", rel).ok_or_else(not_shipped)?;
        let text = crate::shipped::file(&path).ok_or_else(not_shipped)?;
        Ok((PathBuf::from(path), text.to_string()))
    }

    fn parse(text: &str, path: &Path, shipped: bool) -> Result<Self, SceneError> {
        Self::parse_on(text, path, shipped, None)
    }

    /// Parses a scene; with `on`, that robot file's arm and placement for
    /// this scene's name replace the scene's `[robot]` table and IK seeds.
    fn parse_on(text: &str, path: &Path, shipped: bool, on: Option<&crate::robots::RobotFile>) -> Result<Self, SceneError> {
        let shown = if shipped { format!("{} (shipped)", path.display()) } else { path.display().to_string() };
        let p = shown.as_str();
        let doc: toml::Table = toml::from_str(text).map_err(|e| SceneError::Syntax { path: shown.clone(), message: e.to_string() })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let top = Fields::new(p, "", &doc);
        let name = top.str("name", "a string")?.to_string();

        // Target.
        let t = top.sub("target")?;
        let shape = t.str("shape", "star, whale or a .poly file")?;
        let target = match shape {
            "star" => Target::star(),
            "whale" => Target::whale(),
            file if shipped => {
                let stem = Path::new(file).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                Self::read_ref(dir, file, true)
                    .map_err(|source| TargetError::File(moment_servo_core::polyfile::PolyFileError::Io { path: file.into(), source }))
                    .and_then(|(f, text)| {
                        let pts = moment_servo_core::polyfile::parse_xy(&text, &f.display().to_string())?;
                        Target::from_polygon(&stem, pts.into_iter().map(|[x, y]| nalgebra::Point2::new(x, y)).collect())
                    })
            }
            file => {
                let f = dir.join(file);
                let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                Target::from_polygon_file(&f, &stem)
            }
        }
        .map_err(|source| SceneError::Target { path: p.into(), field: "target.shape".into(), source: Box::new(source) })?;
        if target.polygon().is_none() {
            return Err(t.invalid("shape", "a polygon target (star, whale, .poly)"));
        }
        let w_t_o = pose_deg(t.vec3("xyz_m", "the target's position, m")?, t.vec3("rpy_deg", "roll, pitch, yaw, degrees")?);
        t.finish()?;

        // Camera.
        let (camera, camera_model) = match top.opt_sub("camera")? {
            None => (Intrinsics::default(), CameraModel::Ideal),
            Some(c) => {
                let int = |k: &str| -> Result<u32, SceneError> {
                    let x = c.positive(k, "a positive whole number of pixels")?;
                    if x.fract() != 0.0 || x > u32::MAX as f64 {
                        return Err(c.invalid(k, "a positive whole number of pixels"));
                    }
                    Ok(x as u32)
                };
                let has = |k: &str| c.table.contains_key(k);
                let explicit = INTRINSIC_KEYS.iter().any(|k| has(k));
                let cam = if explicit {
                    Intrinsics {
                        width: int("width")?,
                        height: int("height")?,
                        px: c.positive("px", "focal length / pixel width, px")?,
                        py: c.positive("py", "focal length / pixel height, px")?,
                        u0: c.f64("u0", "principal point column, px")?,
                        v0: c.f64("v0", "principal point row, px")?,
                    }
                } else {
                    Intrinsics::default()
                };
                let model = if has("model") { c.str("model", "`ideal` or `jai` (the realistic JAI CM-030 GE)")? } else { "ideal" };
                // Every other key of the table is the sensor's ([`SensorModel`]).
                let mut sensor = toml::Table::new();
                for (k, v) in c.table.iter().filter(|(k, _)| !INTRINSIC_KEYS.contains(&k.as_str()) && k.as_str() != "model") {
                    sensor.insert(k.clone(), v.clone());
                }
                let cm = match model {
                    "ideal" => {
                        if let Some(k) = sensor.keys().next() {
                            return Err(c.invalid(k, "set only with model = \"jai\" (the ideal camera has no sensor)"));
                        }
                        CameraModel::Ideal
                    }
                    "jai" => {
                        for k in sensor.keys() {
                            let _ = c.get(k);
                        }
                        // The lens's coefficients in OpenCV's order, as calibration files give them.
                        if sensor.contains_key("distortion") {
                            let d = c.vec("distortion", 5, "[k1, k2, p1, p2, k3], OpenCV's order")?;
                            let d = Distortion::from_opencv(&d).map_err(|e| c.invalid("distortion", e.to_string()))?;
                            let table = toml::Table::try_from(d).expect("a distortion is a table of numbers");
                            sensor.insert("distortion".into(), toml::Value::Table(table));
                        }
                        let focal_set = sensor.contains_key("focal_m") || sensor.contains_key("pixel_m");
                        let mut m: SensorModel = toml::Value::Table(sensor)
                            .try_into()
                            .map_err(|e: toml::de::Error| c.invalid("model", format!("the JAI sensor's keys: {}", e.message())))?;
                        // The focal length lives in one place: the intrinsics' px
                        // is focal_m / pixel_m, given as either and checked where
                        // both are.
                        if explicit {
                            let px = m.focal_m / m.pixel_m;
                            if focal_set && (cam.px - px).abs() > 1e-6 * px {
                                return Err(c.invalid(
                                    "px",
                                    format!("focal_m / pixel_m = {px:.3} px, the sensor's focal length (px = {} px here)", cam.px),
                                ));
                            }
                            m.focal_m = cam.px * m.pixel_m;
                        }
                        m.validate().map_err(|e| c.invalid(e.key(), e.rule()))?;
                        CameraModel::Realistic(m)
                    }
                    other => return Err(c.invalid("model", format!("`ideal` or `jai`, got `{other}`"))),
                };
                // Without given intrinsics, the realistic camera's come from its sensor.
                let cam = match cm {
                    CameraModel::Realistic(m) if !explicit => Intrinsics::from_sensor(cam.width, cam.height, m.pixel_m, m.focal_m),
                    _ => cam,
                };
                c.finish()?;
                (cam, cm)
            }
        };

        // Robot: the scene's own, or the one `on` places.
        let r = top.sub("robot")?;
        let robot_err = |source| SceneError::Robot { path: p.into(), field: "robot.urdf".into(), source: Box::new(source) };
        let placement = match on {
            None => None,
            Some(file) => {
                // The scene's own robot is not the one that runs: its fields are read and set aside.
                for k in r.table.keys() {
                    let _ = r.get(k);
                }
                let pl = file.placement(&name).map_err(|e| SceneError::RobotFile { path: p.into(), source: Box::new(e) })?;
                Some((file, pl))
            }
        };
        let (urdf, urdf_text, camera_link) = match placement {
            None => {
                let urdf_rel = r.str("urdf", "the robot's URDF file, relative to the scene")?;
                let camera_link = r.str("camera_link", "the URDF link of the camera frame")?;
                let (urdf, urdf_text) = Self::read_ref(dir, urdf_rel, shipped)
                    .map_err(|source| robot_err(RobotError::Io { path: dir.join(urdf_rel).display().to_string(), source }))?;
                (urdf, urdf_text, camera_link.to_string())
            }
            Some((file, _)) => (file.urdf.clone(), file.urdf_text.clone(), file.camera_link.clone()),
        };
        let robot_err = |source| match placement {
            None => robot_err(source),
            Some((file, _)) => {
                SceneError::Robot { path: p.into(), field: format!("the robot file {}", file.shown), source: Box::new(source) }
            }
        };
        let model = moment_servo_core::robot::RobotModel::from_urdf_str(&urdf_text, &urdf.display().to_string()).map_err(robot_err)?;
        let robot = Robot::new(model, &camera_link).map_err(robot_err)?;
        let w_t_b = match placement {
            None => pose_deg(r.vec3("base_xyz_m", "the base's position, m")?, r.vec3("base_rpy_deg", "roll, pitch, yaw, degrees")?),
            Some((_, pl)) => pose_deg(pl.base_xyz_m, pl.base_rpy_deg),
        };
        r.finish()?;

        // The IK seed of a pose: the scene's `q_seed_deg`, or the placement's.
        let seed = |f: &Fields, key: &str| -> Result<DVector<f64>, SceneError> {
            let v = match placement {
                None => f.vec(key, robot.dof(), "joint angles, degrees")?,
                Some((file, pl)) => {
                    let _ = f.get(key);
                    let (field, v) = if f.prefix == "desired" {
                        ("desired_q_seed_deg", &pl.desired_q_seed_deg)
                    } else {
                        ("initial_q_seed_deg", &pl.initial_q_seed_deg)
                    };
                    if v.len() != robot.dof() {
                        return Err(SceneError::RobotFile {
                            path: p.into(),
                            source: Box::new(crate::robots::RobotFileError::Invalid {
                                path: file.shown.clone(),
                                field: format!("{name}.{field}"),
                                expected: format!("{} joint angles, degrees (got {})", robot.dof(), v.len()),
                            }),
                        });
                    }
                    v.clone()
                }
            };
            Ok(DVector::from_iterator(v.len(), v.into_iter().map(f64::to_radians)))
        };
        // Where the seed of `pose` was given, for errors.
        let seed_field = |pose: &str| match placement {
            None => format!("{pose}.q_seed_deg"),
            Some((file, _)) => format!("{name}.{pose}_q_seed_deg of the robot file {}", file.shown),
        };
        let reach = |w_t_c: &Isometry3<f64>, seed: &DVector<f64>, pose: &'static str, field: String| {
            robot
                .inverse_kinematics(&(w_t_b.inverse() * w_t_c), seed, &PoseIkOptions::default())
                .map_err(|source| SceneError::Unreachable { path: p.into(), pose, field, source: Box::new(source) })
        };
        let in_view =
            |c_t_o: &Isometry3<f64>, pose: &'static str, field: &dyn Fn(&str) -> String| match view_margin_px(&target, &camera, c_t_o)
                .map_err(|e| e.to_string())
            {
                Ok((m, _)) if m >= VIEW_MARGIN_PX => Ok(()),
                Ok((m, axis)) => Err(SceneError::OutOfView {
                    path: p.into(),
                    pose,
                    field: field(axis),
                    detail: format!(
                        "the outline comes {:.1} px {} the image border ({} axis)",
                        m.abs(),
                        if m < 0.0 { "outside" } else { "inside" },
                        axis
                    ),
                }),
                Err(detail) => Err(SceneError::OutOfView { path: p.into(), pose, field: field("u"), detail }),
            };

        // Desired pose.
        let d = top.sub("desired")?;
        let depth_m = d.positive("depth_m", "the desired depth Z_d, m")?;
        let cd_t_o = desired_c_t_o(depth_m);
        in_view(&cd_t_o, "desired", &|_| "desired.depth_m".into())?;
        let w_t_cd = w_t_o * cd_t_o.inverse();
        let q_d = reach(&w_t_cd, &seed(&d, "q_seed_deg")?, "desired", seed_field("desired"))?;
        d.finish()?;
        let mu_d = image_moments(&target, &cd_t_o).map_err(|e| SceneError::OutOfView {
            path: p.into(),
            pose: "desired",
            field: "desired.depth_m".into(),
            detail: e.to_string(),
        })?;
        let features_d = Features::new(&mu_d, &UnitQuaternion::identity())
            .ok_or_else(|| d.invalid("depth_m", "a depth where the target's orientation alpha is defined"))?;
        let desired = TaskPose { c_t_o: cd_t_o, w_t_c: w_t_cd, q: q_d, features: features_d };

        // Initial pose, from its features.
        let i = top.sub("initial")?;
        let asked = FeaturesPx {
            x_g_px: i.f64("x_g_px", "the centroid's column offset from the principal point, px")?,
            y_g_px: i.f64("y_g_px", "the centroid's row offset from the principal point, px")?,
            a_px2: i.positive("a_px2", "the target's image area, px^2")?,
            m_x_deg: i.f64("m_x_deg", "beta, degrees")?,
            m_y_deg: i.f64("m_y_deg", "gamma, degrees")?,
            alpha_deg: i.f64("alpha_deg", "the image orientation alpha, degrees")?,
        };
        for (k, v) in [("m_x_deg", asked.m_x_deg), ("m_y_deg", asked.m_y_deg)] {
            if v.abs() >= 89.0 {
                return Err(i.invalid(k, format!("within (-89, 89) degrees (got {v})")));
            }
        }
        // A centroid outside the image cannot be seen: say which field.
        let (xg_u, yg_v) = (camera.u0 + asked.x_g_px, camera.v0 + asked.y_g_px);
        if !(xg_u > -0.5 && xg_u < camera.width as f64 - 0.5) {
            return Err(SceneError::OutOfView {
                path: p.into(),
                pose: "initial",
                field: "initial.x_g_px".into(),
                detail: format!("the centroid's column {xg_u:.1} is outside the {}-px-wide image", camera.width),
            });
        }
        if !(yg_v > -0.5 && yg_v < camera.height as f64 - 0.5) {
            return Err(SceneError::OutOfView {
                path: p.into(),
                pose: "initial",
                field: "initial.y_g_px".into(),
                detail: format!("the centroid's row {yg_v:.1} is outside the {}-px-high image", camera.height),
            });
        }
        let want = asked.to_normalized(&camera);
        let c_t_o = solve_initial_pose(&target, &want, depth_m).map_err(|e| SceneError::NoPose {
            path: p.into(),
            field: "initial".into(),
            detail: e.to_string(),
        })?;
        in_view(&c_t_o, "initial", &|axis| if axis == "u" { "initial.x_g_px".into() } else { "initial.y_g_px".into() })?;
        let w_t_c = w_t_o * c_t_o.inverse();
        let q_i = reach(&w_t_c, &seed(&i, "q_seed_deg")?, "initial", seed_field("initial"))?;
        i.finish()?;
        let mu_i = image_moments(&target, &c_t_o).map_err(|e| SceneError::NoPose {
            path: p.into(),
            field: "initial".into(),
            detail: e.to_string(),
        })?;
        let cd_r_c = (w_t_cd.inverse() * w_t_c).rotation;
        let features_i = Features::new(&mu_i, &cd_r_c).ok_or_else(|| SceneError::NoPose {
            path: p.into(),
            field: "initial.alpha_deg".into(),
            detail: "alpha undefined".into(),
        })?;
        let initial = TaskPose { c_t_o, w_t_c, q: q_i, features: features_i };

        // Control.
        let c = top.sub("control")?;
        let gain = c.positive("gain", "the proportional gain K")?;
        let period_s = c.positive("period_s", "the control period, s")?;
        c.finish()?;
        top.finish()?;

        Ok(Self {
            name,
            path: path.to_path_buf(),
            shipped,
            target,
            w_t_o,
            camera,
            camera_model,
            urdf,
            urdf_text,
            robot,
            w_t_b,
            depth_m,
            desired,
            initial,
            initial_asked: asked,
            gain,
            period_s,
        })
    }

    /// The scene of a cell known only by what was taught there (a rehearsal
    /// of it on the simulated arm): the world is the arm's base (w_T_b = I),
    /// the desired camera FK(q_desired), the object where the taught view
    /// puts it, w_T_o = FK(q_desired) cd_T_o, and the ideal camera with the
    /// taught intrinsics; the arm starts at `q_initial`, whose view must
    /// hold the whole outline. `path` names the cell in errors.
    #[allow(clippy::too_many_arguments)]
    pub fn of_cell(
        path: &Path,
        target: Target,
        camera: Intrinsics,
        (urdf, urdf_text, robot): (PathBuf, String, Robot),
        cd_t_o: Isometry3<f64>,
        q_desired: DVector<f64>,
        q_initial: DVector<f64>,
        (gain, period_s): (f64, f64),
    ) -> Result<Self, SceneError> {
        let shown = path.display().to_string();
        let bad = |pose: &'static str, field: &str, detail: String| SceneError::OutOfView {
            path: shown.clone(),
            pose,
            field: field.into(),
            detail,
        };
        let robot_err = |field: &str, e: RobotError| SceneError::Robot { path: shown.clone(), field: field.into(), source: Box::new(e) };
        robot.check_limits(&q_desired).map_err(|e| robot_err("joints.json", e))?;
        robot.check_limits(&q_initial).map_err(|e| robot_err("--start-joints-deg", e))?;
        let w_t_cd = robot.fk(&q_desired);
        let w_t_o = w_t_cd * cd_t_o;
        let mu_d = image_moments(&target, &cd_t_o).map_err(|e| bad("desired", "outline.poly", e.to_string()))?;
        let features_d = Features::new(&mu_d, &UnitQuaternion::identity())
            .ok_or_else(|| bad("desired", "outline.poly", "the outline's orientation alpha is undefined".into()))?;
        let desired = TaskPose { c_t_o: cd_t_o, w_t_c: w_t_cd, q: q_desired, features: features_d };
        let w_t_c = robot.fk(&q_initial);
        let c_t_o = w_t_c.inverse() * w_t_o;
        match view_margin_px(&target, &camera, &c_t_o) {
            Ok((m, _)) if m >= 0.0 => {}
            Ok((m, axis)) => {
                return Err(bad(
                    "initial",
                    "--start-joints-deg",
                    format!("the outline comes {:.1} px outside the image ({axis} axis)", -m),
                ));
            }
            Err(e) => return Err(bad("initial", "--start-joints-deg", e.to_string())),
        }
        let mu_i = image_moments(&target, &c_t_o).map_err(|e| bad("initial", "--start-joints-deg", e.to_string()))?;
        let features_i = Features::new(&mu_i, &(w_t_cd.inverse() * w_t_c).rotation)
            .ok_or_else(|| bad("initial", "--start-joints-deg", "the outline's orientation alpha is undefined".into()))?;
        let initial = TaskPose { c_t_o, w_t_c, q: q_initial, features: features_i };
        let name = path.file_name().map_or_else(|| shown.clone(), |n| n.to_string_lossy().into_owned());
        Ok(Self {
            name,
            path: path.to_path_buf(),
            shipped: false,
            initial_asked: features_i.to_px(&camera),
            target,
            w_t_o,
            camera,
            camera_model: CameraModel::Ideal,
            urdf,
            urdf_text,
            robot,
            w_t_b: Isometry3::identity(),
            depth_m: cd_t_o.translation.vector.z,
            desired,
            initial,
            gain,
            period_s,
        })
    }

    /// The scene's path as errors show it (a shipped scene's name, marked so).
    pub fn shown(&self) -> String {
        if self.shipped { format!("{} (shipped)", self.path.display()) } else { self.path.display().to_string() }
    }

    /// The features seen at camera pose w_T_c through `source` (image
    /// moments) and the true rotation relative to the desired pose (beta, gamma).
    pub fn features_at(
        &self,
        source: &dyn moment_servo_core::source::MomentSource,
        w_t_c: &Isometry3<f64>,
    ) -> Result<Features, SceneError> {
        let path = self.shown();
        let c_t_o = w_t_c.inverse() * self.w_t_o;
        let m =
            source.moments(&self.target, &c_t_o, 2).map_err(|source| SceneError::Image { path: path.clone(), source: Box::new(source) })?;
        let mu = CentralMoments::from_raw(&m)
            .map_err(|e| SceneError::Image { path: path.clone(), source: Box::new(moment_servo_core::source::SourceError::Moments(e)) })?;
        let cd_r_c = (self.desired.w_t_c.inverse() * w_t_c).rotation;
        Features::new(&mu, &cd_r_c)
            .ok_or_else(|| SceneError::AlphaUndefined { path, detail: format!("eccentricity {:.2e}", mu.eccentricity()) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Task 1 with `extra` appended to its `[camera]` table (model = "jai").
    fn task1_with(extra: &str) -> Result<Scene, SceneError> {
        let (_, text) = crate::shipped::scene("task1").unwrap();
        let text = text.replacen("model = \"jai\"", &format!("model = \"jai\"\n{extra}"), 1);
        Scene::parse(&text, Path::new("task1"), true)
    }

    #[test]
    fn the_sensor_table_is_read_with_its_defaults() {
        let s = task1_with("").unwrap();
        let CameraModel::Realistic(m) = s.camera_model else { panic!("task1 images through the JAI") };
        assert_eq!(m, SensorModel::default());
        assert_eq!(s.camera, Intrinsics::default());
    }

    #[test]
    fn the_sensor_sets_every_figure_and_the_focal_length_sets_px() {
        let s = task1_with("pixel_m = 3.7e-6\nfocal_m = 0.0041\nwavelength_m = 600e-9\nf_number = 8\ndistortion = [-0.1, 0.0, 0.0, 0.0, 0.0]\nbit_depth = 10")
            .unwrap();
        let CameraModel::Realistic(m) = s.camera_model else { panic!() };
        assert_eq!((m.pixel_m, m.focal_m, m.wavelength_m, m.f_number, m.bit_depth), (3.7e-6, 0.0041, 600e-9, 8.0, 10));
        assert_eq!(m.distortion.k1, -0.1);
        assert!((s.camera.px - 0.0041 / 3.7e-6).abs() < 1e-9, "px {}", s.camera.px);
    }

    #[test]
    fn an_unknown_sensor_key_is_refused_by_name() {
        let e = task1_with("full_wel_e = 1000.0").unwrap_err().to_string();
        assert!(e.contains("full_wel_e"), "{e}");
    }

    /// A sensor figure out of range: the field by its full name, the rule once.
    #[test]
    fn a_bad_sensor_figure_names_its_field_and_rule_once() {
        let e = task1_with("read_noise_e = -5.0").unwrap_err().to_string();
        assert!(e.ends_with("field `camera.read_noise_e` must be finite and >= 0, got -5"), "{e}");
        assert_eq!(e.matches("must be").count(), 1, "{e}");
        let e = task1_with("bit_depth = 20").unwrap_err().to_string();
        assert!(e.ends_with("field `camera.bit_depth` must be 8 to 16, got 20"), "{e}");
    }

    #[test]
    fn intrinsics_and_a_disagreeing_focal_length_are_refused() {
        let intr = "width = 656\nheight = 494\npx = 1081.08\npy = 1081.08\nu0 = 327.5\nv0 = 246.5";
        let ok = task1_with(intr).unwrap();
        let CameraModel::Realistic(m) = ok.camera_model else { panic!() };
        assert!((m.focal_m - 1081.08 * m.pixel_m).abs() < 1e-15, "focal from px: {}", m.focal_m);
        let e = task1_with(&format!("{intr}\nfocal_m = 0.012")).unwrap_err().to_string();
        assert!(e.contains("px") && e.contains("focal"), "{e}");
    }

    #[test]
    fn the_ideal_camera_takes_no_sensor_key() {
        let (_, text) = crate::shipped::scene("task1").unwrap();
        let text = text.replacen("model = \"jai\"", "model = \"ideal\"\nf_number = 8", 1);
        let e = Scene::parse(&text, Path::new("task1"), true).unwrap_err().to_string();
        assert!(e.contains("f_number") && e.contains("model = \"jai\""), "{e}");
    }
}
