//! The robots a task runs on, chosen by name (`--robot puma260 | ur5e | fr3`): a
//! robot file `robots/NAME.toml` names the arm's URDF and camera link and,
//! for each task, where its base stands and which IK branches reach the
//! desired and initial views. A task is defined by its features, so it
//! carries over to any arm that can place the camera there; what differs per
//! arm is only this placement. A further arm is its URDF and one such file.
//!
//! ```toml
//! name = "ur5e"
//! urdf = "ur5e.urdf"            # relative to this file
//! camera_link = "camera"
//! [task1]                       # one table per scene name
//! base_xyz_m = [0.45, 0.0, 0.0] # pose of b in w (the table top)
//! base_rpy_deg = [0.0, 0.0, 180.0]
//! desired_q_seed_deg = [0, -90, 90, -90, -90, 0]
//! initial_q_seed_deg = [0, -90, 90, -90, -90, 0]
//! ```
//!
//! The shipped tasks place the PUMA 260 in their own `[robot]` sections, so
//! the robot a scene names itself (its URDF's robot name) needs no file: a
//! scene runs on its own robot unless another is chosen.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of robot files; each names the file and the field.
#[derive(Debug, Error)]
pub enum RobotFileError {
    #[error("cannot read robot file {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("no robot file `{name}`, and no shipped robot of that name (shipped: {names})")]
    NotFound { name: String, names: String },
    #[error("robot file {path} is not valid TOML: {message}")]
    Syntax { path: String, message: String },
    #[error("robot file {path}: field `{field}` must be {expected}")]
    Invalid { path: String, field: String, expected: String },
    #[error("robot file {path}: unknown field `{field}` (a typo?)")]
    Unknown { path: String, field: String },
    #[error("robot file {path} places the {robot} on no scene `{scene}` (it places it on: {known}); add a [{scene}] table")]
    NoPlacement { path: String, robot: String, scene: String, known: String },
    #[error(
        "{path} is a URDF alone, which says nothing of where the {robot} stands for scene `{scene}`: give --robot a robot file, \
         a TOML beside the URDF with `name = \"{robot}\"`, `urdf = \"{file}\"`, `camera_link = \"camera\"` and a [{scene}] table \
         of `base_xyz_m`, `base_rpy_deg` (the base in the table's frame) and `desired_q_seed_deg`, `initial_q_seed_deg` \
         (the IK branches); robots/ur5e.toml is one"
    )]
    UrdfOnly { path: String, robot: String, scene: String, file: String },
    #[error("{path}: {message}")]
    Urdf { path: String, message: String },
}

/// Where an arm stands for one scene, and its IK branches there.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Position of the base b in the world w, m.
    pub base_xyz_m: [f64; 3],
    /// Roll, pitch, yaw of the base in the world, degrees.
    pub base_rpy_deg: [f64; 3],
    /// IK seed of the desired pose (the branch), degrees.
    pub desired_q_seed_deg: Vec<f64>,
    /// IK seed of the initial pose, degrees.
    pub initial_q_seed_deg: Vec<f64>,
}

/// A robot file, read and checked.
#[derive(Debug, Clone)]
pub struct RobotFile {
    /// The robot's name (the URDF's robot name).
    pub name: String,
    /// Where it was read from, as errors show it.
    pub shown: String,
    /// The URDF's path (relative to the repository for a shipped robot) and text.
    pub urdf: PathBuf,
    pub urdf_text: String,
    /// The URDF link of the camera frame.
    pub camera_link: String,
    /// The placement per scene name.
    pub placements: BTreeMap<String, Placement>,
}

impl RobotFile {
    /// A robot file, or where no file of that name exists, the shipped robot
    /// of that name ([`crate::shipped::ROBOTS`]): a file always takes precedence.
    pub fn open(spec: &Path) -> Result<Self, RobotFileError> {
        if let Some(name) = crate::shipped::builtin_name(spec) {
            let path = format!("robots/{name}.toml");
            let text = crate::shipped::file(&path)
                .ok_or_else(|| RobotFileError::NotFound { name: name.into(), names: crate::shipped::ROBOTS.join(", ") })?;
            return Self::parse(text, &format!("{path} (shipped)"), |rel| {
                let p = crate::shipped::resolve("robots", rel)?;
                crate::shipped::file(&p).map(|t| (PathBuf::from(p), t.to_string()))
            });
        }
        let shown = spec.display().to_string();
        let text = std::fs::read_to_string(spec).map_err(|source| RobotFileError::Io { path: shown.clone(), source })?;
        if spec.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf")) {
            return Self::urdf_only(spec, &shown, text);
        }
        let dir = spec.parent().unwrap_or(Path::new(".")).to_path_buf();
        Self::parse(&text, &shown, |rel| {
            let f = dir.join(rel);
            std::fs::read_to_string(&f).ok().map(|t| (f, t))
        })
    }

    /// Parses robot file text; `read` fetches the URDF it names.
    pub fn parse(text: &str, shown: &str, read: impl Fn(&str) -> Option<(PathBuf, String)>) -> Result<Self, RobotFileError> {
        let doc: toml::Table = toml::from_str(text).map_err(|e| RobotFileError::Syntax { path: shown.into(), message: e.to_string() })?;
        let invalid =
            |field: &str, expected: &str| RobotFileError::Invalid { path: shown.into(), field: field.into(), expected: expected.into() };
        let string =
            |key: &str, expected: &str| doc.get(key).and_then(|v| v.as_str()).map(str::to_string).ok_or_else(|| invalid(key, expected));
        let name = string("name", "the robot's name, a string")?;
        let urdf_rel = string("urdf", "the robot's URDF file, relative to this file")?;
        let camera_link = string("camera_link", "the URDF link of the camera frame")?;
        let (urdf, urdf_text) = read(&urdf_rel).ok_or_else(|| invalid("urdf", &format!("a readable URDF file (`{urdf_rel}` is not)")))?;
        let numbers = |v: Option<&toml::Value>, field: &str, n: usize, what: &str| -> Result<Vec<f64>, RobotFileError> {
            let arr = v.and_then(|v| v.as_array()).ok_or_else(|| invalid(field, &format!("{what} ({n} numbers)")))?;
            let xs: Option<Vec<f64>> = arr
                .iter()
                .map(|x| match x {
                    toml::Value::Float(f) => Some(*f),
                    toml::Value::Integer(i) => Some(*i as f64),
                    _ => None,
                })
                .filter(|x| x.is_none_or(|x| x.is_finite()))
                .collect();
            match xs {
                Some(xs) if n == 0 || xs.len() == n => Ok(xs),
                _ => Err(invalid(field, &format!("{what} ({} finite numbers)", if n == 0 { "the joints'".into() } else { n.to_string() }))),
            }
        };
        let mut placements = BTreeMap::new();
        for (key, value) in &doc {
            match key.as_str() {
                "name" | "urdf" | "camera_link" => continue,
                _ => {}
            }
            let Some(t) = value.as_table() else {
                return Err(RobotFileError::Unknown { path: shown.into(), field: key.clone() });
            };
            for k in t.keys() {
                if !["base_xyz_m", "base_rpy_deg", "desired_q_seed_deg", "initial_q_seed_deg"].contains(&k.as_str()) {
                    return Err(RobotFileError::Unknown { path: shown.into(), field: format!("{key}.{k}") });
                }
            }
            let f = |k: &str| format!("{key}.{k}");
            let v3 = |k: &str, what: &str| -> Result<[f64; 3], RobotFileError> {
                let v = numbers(t.get(k), &f(k), 3, what)?;
                Ok([v[0], v[1], v[2]])
            };
            placements.insert(
                key.clone(),
                Placement {
                    base_xyz_m: v3("base_xyz_m", "the base's position, m")?,
                    base_rpy_deg: v3("base_rpy_deg", "roll, pitch, yaw, degrees")?,
                    desired_q_seed_deg: numbers(t.get("desired_q_seed_deg"), &f("desired_q_seed_deg"), 0, "joint angles, degrees")?,
                    initial_q_seed_deg: numbers(t.get("initial_q_seed_deg"), &f("initial_q_seed_deg"), 0, "joint angles, degrees")?,
                },
            );
        }
        Ok(Self { name, shown: shown.into(), urdf, urdf_text, camera_link, placements })
    }

    /// The placement for the scene called `scene`.
    /// A URDF given where a robot file goes: the arm's model with its camera
    /// at link `camera` and no placement, enough for what needs no base pose
    /// (`serve-arm`'s limits); a scene run on it says what a robot file is.
    fn urdf_only(spec: &Path, shown: &str, text: String) -> Result<Self, RobotFileError> {
        let model = moment_servo_core::robot::RobotModel::from_urdf_str(&text, shown)
            .map_err(|e| RobotFileError::Urdf { path: shown.into(), message: e.to_string() })?;
        moment_servo_core::robot::Robot::new(model.clone(), "camera").map_err(|e| RobotFileError::Urdf {
            path: shown.into(),
            message: format!("{e}; the camera frame must be a link called `camera` (or give a robot file naming its camera_link)"),
        })?;
        Ok(RobotFile {
            name: model.name.clone(),
            shown: shown.into(),
            urdf: spec.to_path_buf(),
            urdf_text: text,
            camera_link: "camera".into(),
            placements: BTreeMap::new(),
        })
    }

    /// Whether this is a URDF given alone, with no placement.
    pub fn is_urdf_only(&self) -> bool {
        self.urdf.as_os_str() == std::ffi::OsStr::new(&self.shown) && self.urdf.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
    }

    pub fn placement(&self, scene: &str) -> Result<&Placement, RobotFileError> {
        if self.is_urdf_only() {
            let file = self.urdf.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
            return Err(RobotFileError::UrdfOnly { path: self.shown.clone(), robot: self.name.clone(), scene: scene.into(), file });
        }
        self.placements.get(scene).ok_or_else(|| RobotFileError::NoPlacement {
            path: self.shown.clone(),
            robot: self.name.clone(),
            scene: scene.into(),
            known: self.placements.keys().cloned().collect::<Vec<_>>().join(", "),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A URDF alone is the arm's model with no placement: its name and
    /// camera link for what needs no base pose, and an error naming what a
    /// robot file holds for what does.
    #[test]
    fn a_urdf_alone_is_a_model_without_placement() {
        let path = moment_servo_core::robot::ur5e_urdf_path();
        let f = RobotFile::open(&path).unwrap();
        assert!(f.is_urdf_only() && f.placements.is_empty(), "{f:?}");
        assert_eq!(f.camera_link, "camera");
        let e = f.placement("task1").unwrap_err().to_string();
        assert!(e.contains("is a URDF alone") && e.contains("[task1]") && e.contains("urdf = \"ur5e.urdf\""), "{e}");
        assert!(!RobotFile::open(Path::new("ur5e")).unwrap().is_urdf_only());
    }

    #[test]
    fn the_shipped_ur5e_places_every_task() {
        let r = RobotFile::open(Path::new("ur5e")).unwrap();
        assert_eq!(r.name, "ur5e");
        assert_eq!(r.urdf, PathBuf::from("robots/ur5e.urdf"));
        for task in crate::shipped::SCENES {
            let p = r.placement(task).unwrap();
            assert_eq!((p.desired_q_seed_deg.len(), p.initial_q_seed_deg.len()), (6, 6), "{task}");
        }
        let e = r.placement("task9").unwrap_err().to_string();
        assert!(e.contains("task9") && e.contains("task1, task2"), "{e}");
    }

    #[test]
    fn the_shipped_fr3_places_every_task_with_seven_joints() {
        let r = RobotFile::open(Path::new("fr3")).unwrap();
        assert_eq!((r.name.as_str(), r.urdf.as_path()), ("fr3", Path::new("robots/fr3.urdf")));
        for task in crate::shipped::SCENES {
            let p = r.placement(task).unwrap();
            assert_eq!((p.desired_q_seed_deg.len(), p.initial_q_seed_deg.len()), (7, 7), "{task}");
            let s = crate::scene::Scene::open_on(Path::new(task), Some(Path::new("fr3"))).unwrap();
            assert_eq!(s.robot.dof(), 7);
        }
    }

    /// `--robot puma260` is the shipped tasks' own robot; `ur5e` replaces
    /// it, with the same camera poses; an unknown name says which exist.
    #[test]
    fn a_scene_runs_on_the_robot_chosen_by_name() {
        use crate::scene::Scene;
        let own = Scene::open(Path::new("task1")).unwrap();
        let puma = Scene::open_on(Path::new("task1"), Some(Path::new("puma260"))).unwrap();
        assert_eq!((own.robot.model.name.as_str(), puma.robot.model.name.as_str()), ("puma260", "puma260"));
        assert_eq!(own.initial.q, puma.initial.q);
        let ur = Scene::open_on(Path::new("task1"), Some(Path::new("ur5e"))).unwrap();
        assert_eq!(ur.robot.model.name, "ur5e");
        assert_eq!(ur.urdf, PathBuf::from("robots/ur5e.urdf"));
        let (a, b) = (own.initial.w_t_c, ur.initial.w_t_c);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-6 && a.rotation.angle_to(&b.rotation) < 1e-6);
        let e = Scene::open_on(Path::new("task1"), Some(Path::new("kuka"))).unwrap_err().to_string();
        assert!(e.contains("kuka") && e.contains("puma260, ur5e, fr3"), "{e}");
    }

    /// A placement from which the arm cannot reach the view names the robot
    /// file's field, not the scene's.
    #[test]
    fn an_unreachable_placement_names_the_robot_files_field() {
        let dir = std::env::temp_dir().join(format!("moment-servo-robots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let urdf = moment_servo_core::data_dir().join("robots/ur5e.urdf");
        let text = std::fs::read_to_string(moment_servo_core::data_dir().join("robots/ur5e.toml"))
            .unwrap()
            .replace("urdf = \"ur5e.urdf\"", &format!("urdf = {:?}", urdf.display().to_string()))
            .replace("base_xyz_m = [0.4763, 0.2750, 0.0]", "base_xyz_m = [3.0, 0.0, 0.0]");
        let file = dir.join("far.toml");
        std::fs::write(&file, text).unwrap();
        let e = crate::scene::Scene::open_on(Path::new("task1"), Some(&file)).unwrap_err().to_string();
        assert!(e.contains("unreachable") && e.contains("task1.desired_q_seed_deg of the robot file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_robot_files_are_refused_by_field() {
        let read = |_: &str| Some((PathBuf::from("x.urdf"), String::new()));
        let base = "name = \"x\"\nurdf = \"x.urdf\"\ncamera_link = \"camera\"\n";
        let ok = "base_xyz_m = [0, 0, 0]\nbase_rpy_deg = [0, 0, 0]\ndesired_q_seed_deg = [0]\ninitial_q_seed_deg = [0]\n";
        assert!(RobotFile::parse(&format!("{base}[t]\n{ok}"), "x.toml", read).is_ok());
        let e = RobotFile::parse(&format!("{base}[t]\n{ok}bsae = 1\n"), "x.toml", read).unwrap_err().to_string();
        assert!(e.contains("t.bsae"), "{e}");
        let e = RobotFile::parse(&format!("{base}[t]\n{}", ok.replace("[0, 0, 0]\nbase_rpy", "[0, 0]\nbase_rpy")), "x.toml", read)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.base_xyz_m") && e.contains("3 finite numbers"), "{e}");
        let e = RobotFile::parse(base, "x.toml", |_| None).unwrap_err().to_string();
        assert!(e.contains("`urdf`") && e.contains("x.urdf"), "{e}");
        let e = RobotFile::open(Path::new("kuka")).unwrap_err().to_string();
        assert!(e.contains("kuka") && e.contains("ur5e"), "{e}");
    }
}
