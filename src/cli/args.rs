//! What several subcommands share: the arguments that pick a run's parts
//! (flattened into `run`, `compare`, `serve-sim` and `ros2`), and the checks
//! that every output can be written before any work starts.

use super::source::{Imaging, SERVO_SUPERSAMPLE};
use anyhow::{Context, Result, bail};
use moment_servo_core::servo::Method;
use std::path::{Path, PathBuf};

/// The arm a scene runs on.
#[derive(clap::Args, Clone, Debug)]
pub struct RobotArg {
    /// The arm: a shipped robot (puma260, ur5e, fr3) or a robot file
    /// (robots/NAME.toml: its URDF and, per task, its base and IK branches);
    /// default: the scene's own (the PUMA 260 in the shipped tasks).
    #[arg(long, value_name = "NAME|FILE.toml")]
    pub robot: Option<PathBuf>,
}

/// One scene, and the arm it runs on.
#[derive(clap::Args, Clone, Debug)]
pub struct SceneArgs {
    /// The scene: a TOML file, or a shipped task by name (task1..task4).
    #[arg(default_value = "task1")]
    pub scene: PathBuf,
    #[command(flatten)]
    pub robot: RobotArg,
}

impl SceneArgs {
    /// The scene, on `--robot` where given.
    pub fn open(&self) -> Result<moment_servo_workbench::scene::Scene> {
        Ok(moment_servo_workbench::scene::Scene::open_on(&self.scene, self.robot.robot.as_deref())?)
    }
}

/// The method, and the network its tilt estimate needs.
#[derive(clap::Args, Clone, Debug)]
pub struct MethodArgs {
    /// The servo method.
    #[arg(long, value_parser = super::choice::<Method>(), default_value = "nn")]
    pub method: Method,
    /// The tilt network: a file, or a shipped network by name (default:
    /// nets/<target>.json beside a scene file, else the shipped <target>).
    #[arg(long, value_name = "NET.json")]
    pub net: Option<PathBuf>,
}

/// How the camera images the target.
#[derive(clap::Args, Clone, Debug)]
pub struct ImagingArgs {
    /// How the camera images the target (`exact`: the outline's moments, no pixels).
    #[arg(long, value_parser = super::choice::<Imaging>(), default_value = "auto")]
    pub renderer: Imaging,
    #[command(flatten)]
    pub camera: CameraArgs,
}

/// The ideal camera's ablation and its sampling.
#[derive(clap::Args, Clone, Debug)]
pub struct CameraArgs {
    /// Image through the ideal camera (the rasterizer's coverage, or the
    /// exact outline with `--renderer exact`) even where the scene sets the
    /// realistic one: the ablation of the camera model.
    #[arg(long)]
    pub ideal_camera: bool,
    /// Samples per pixel side of the rasterizers (1: binary image; at most 15 on wgpu).
    #[arg(long, default_value_t = SERVO_SUPERSAMPLE)]
    pub supersample: u32,
}

/// Creates the output directory `dir` (and its parents) and writes and
/// removes a file in it, so that a run that cannot keep its results fails
/// before it starts. `flag` names the argument in the error.
pub fn out_dir(dir: &Path, flag: &str) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{flag} {}: cannot create the directory", dir.display()))?;
    probe(dir).with_context(|| format!("{flag} {}: cannot write in the directory", dir.display()))
}

/// Checks that the file `path` can be written: its directory is created and
/// a file written and removed beside it; `path` itself is left as it is.
pub fn out_file(path: &Path, flag: &str) -> Result<()> {
    if path.is_dir() {
        bail!("{flag} {}: is a directory, not a file", path.display());
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("{flag} {}: cannot create {}", path.display(), parent.display()))?;
    probe(parent).with_context(|| format!("{flag} {}: cannot write in {}", path.display(), parent.display()))
}

/// A directory that must be new or empty (a rosbag2 folder): checked as
/// [`out_file`] checks a file, plus its emptiness.
pub fn out_new_dir(dir: &Path, flag: &str) -> Result<()> {
    if dir.is_dir() && std::fs::read_dir(dir).with_context(|| format!("{flag} {}", dir.display()))?.next().is_some() {
        bail!("{flag} {}: the directory must be new or empty", dir.display());
    }
    if dir.is_dir() { out_dir(dir, flag) } else { out_file(dir, flag) }
}

fn probe(dir: &Path) -> std::io::Result<()> {
    let p = dir.join(format!(".moment-servo-write-check-{}", std::process::id()));
    std::fs::OpenOptions::new().write(true).create_new(true).open(&p)?;
    std::fs::remove_file(&p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unwritable_output_is_refused_and_a_writable_one_left_clean() {
        let e = out_dir(Path::new("/proc/nowhere"), "--out").unwrap_err();
        assert!(format!("{e:#}").starts_with("--out /proc/nowhere: cannot create the directory"), "{e:#}");
        let e = out_file(Path::new("/proc/nowhere/x.json"), "--out").unwrap_err();
        assert!(format!("{e:#}").contains("cannot create /proc/nowhere"), "{e:#}");
        let dir = std::env::temp_dir().join(format!("ms-args-{}", std::process::id()));
        out_dir(&dir.join("a/b"), "--out").unwrap();
        out_file(&dir.join("c/net.json"), "--out").unwrap();
        assert!(!dir.join("c/net.json").exists());
        assert_eq!(std::fs::read_dir(dir.join("a/b")).unwrap().count(), 0);
        std::fs::write(dir.join("a/b/x"), "").unwrap();
        assert!(out_new_dir(&dir.join("a/b"), "--rosbag").is_err());
        out_new_dir(&dir.join("bag"), "--rosbag").unwrap();
        assert!(!dir.join("bag").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
