//! How a run is named and assembled, in one place for the command line,
//! the Python package and the tests: "a built-in name or a file"
//! ([`shipped::builtin_name`]), the tilt network of a run ([`open_net`],
//! [`default_net`], [`estimator`]), how its camera images the target
//! ([`Imaging`], [`camera_model`]). The simulator's
//! `moment_servo_sim::assemble` builds a run's source and plant from these.

use crate::scene::Scene;
use crate::shipped;
use moment_servo_core::Named;
use moment_servo_core::estimator::{NetError, NetFile, NnTilt, NnTiltError};
use moment_servo_core::servo::Method;
use moment_servo_core::target::Target;
use moment_servo_vision::sensor::CameraModel;
use std::path::Path;
use thiserror::Error;

/// Why a run's network could not be had.
#[derive(Debug, Error)]
pub enum ResolveError {
    /// A bare name that is neither a file nor a shipped network.
    #[error("no network file `{name}`, and no shipped network of that name (shipped: {shipped})", shipped = shipped::NETS.join(", "))]
    NoNetwork { name: String },
    /// The target has no shipped network and none was given.
    #[error("no network for target `{target}`: give one (--net)")]
    NoDefault { target: String },
    /// The network file is unreadable or invalid.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The network was trained for another target than the run's.
    #[error("network {shown} was trained for target `{trained}`, but {run} servos on `{target}`")]
    WrongTarget { shown: String, trained: String, run: String, target: String },
    /// The network does not make an estimator (its reference table).
    #[error("network {shown}: {source}")]
    Estimator { shown: String, source: NnTiltError },
}

/// A network and the name its messages show.
#[derive(Debug, Clone)]
pub struct Net {
    pub shown: String,
    pub file: NetFile,
}

/// The shipped network `name` (`star`, `whale`, `star_paper`,
/// `whale_paper`), if there is one.
pub fn shipped_net(name: &str) -> Option<Result<Net, ResolveError>> {
    let (path, text) = shipped::net(name)?;
    let shown = format!("{path} (shipped)");
    Some(NetFile::from_json(text, &shown).map(|file| Net { shown, file }).map_err(Into::into))
}

/// A tilt network: the file at `spec`, or, for a built-in name
/// ([`shipped::builtin_name`]), the shipped network of that name.
pub fn open_net(spec: &Path) -> Result<Net, ResolveError> {
    if let Some(name) = shipped::builtin_name(spec) {
        return shipped_net(name).unwrap_or_else(|| Err(ResolveError::NoNetwork { name: name.into() }));
    }
    Ok(Net { shown: spec.display().to_string(), file: NetFile::read(spec)? })
}

/// The network of a target when none is given: `nets/<target>.json` in
/// `beside` (a scene file's directory) where that exists, else the shipped
/// network of the target's name.
pub fn default_net(target: &str, beside: Option<&Path>) -> Result<Net, ResolveError> {
    if let Some(dir) = beside {
        let f = dir.join("nets").join(format!("{target}.json"));
        if f.exists() {
            return Ok(Net { shown: f.display().to_string(), file: NetFile::read(&f)? });
        }
    }
    shipped_net(target).unwrap_or_else(|| Err(ResolveError::NoDefault { target: target.into() }))
}

/// The network of a scene when none is given ([`default_net`] beside a
/// scene file; a shipped scene takes the shipped network).
pub fn scene_net(scene: &Scene) -> Result<Net, ResolveError> {
    let beside = (!scene.shipped).then(|| scene.path.parent().unwrap_or(Path::new(".")));
    default_net(&scene.target.name, beside)
}

/// The tilt estimator of `net` for `target`, after checking that the
/// network was trained for it; `run` names the run in the message. A
/// network file that carries its outline (`learn`'s) takes its reference
/// views from that outline, which may be the target turned about its
/// normal: the readings of beta and gamma are the same.
pub fn estimator(net: Net, target: &Target, run: &str) -> Result<NnTilt, ResolveError> {
    if net.file.provenance.grid.target != target.name {
        return Err(ResolveError::WrongTarget {
            trained: net.file.provenance.grid.target.clone(),
            shown: net.shown,
            run: run.into(),
            target: target.name.clone(),
        });
    }
    let shown = net.shown;
    let nn = if net.file.outline.is_some() { NnTilt::new(net.file) } else { NnTilt::with_target(net.file, target.clone()) };
    nn.map_err(|source| ResolveError::Estimator { shown, source })
}

/// The estimator a method needs on a scene: none where the method reads no
/// tilt, else `net` (default [`scene_net`]) checked against the scene's
/// target.
pub fn scene_estimator(method: Method, scene: &Scene, net: Option<Net>) -> Result<Option<NnTilt>, ResolveError> {
    if !method.needs_estimator() {
        return Ok(None);
    }
    let net = match net {
        Some(n) => n,
        None => scene_net(scene)?,
    };
    estimator(net, &scene.target, &format!("scene {}", scene.shown())).map(Some)
}

/// How the camera images the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Imaging {
    /// Exact moments of the projected outline (no pixels).
    Exact,
    /// The CPU rasterizer.
    Cpu,
    /// The wgpu rasterizer.
    Wgpu,
    /// wgpu on a hardware GPU, else the CPU rasterizer.
    Auto,
}

impl Named for Imaging {
    const ALL: &'static [Self] = &[Imaging::Exact, Imaging::Cpu, Imaging::Wgpu, Imaging::Auto];

    fn name(self) -> &'static str {
        match self {
            Imaging::Exact => "exact",
            Imaging::Cpu => "cpu",
            Imaging::Wgpu => "wgpu",
            Imaging::Auto => "auto",
        }
    }

    fn help(self) -> &'static str {
        match self {
            Imaging::Exact => "exact moments of the projected outline (no pixels)",
            Imaging::Cpu => "the CPU rasterizer",
            Imaging::Wgpu => "the wgpu rasterizer",
            Imaging::Auto => "wgpu on a hardware GPU, else the CPU rasterizer",
        }
    }
}

/// The camera that images a run of `scene`: the scene's realistic model
/// where its `[camera]` sets one, unless the imaging is `exact` (no pixels)
/// or `ideal` (the ablation of the camera model) is asked; else the ideal
/// camera.
pub fn camera_model(scene: &Scene, imaging: Imaging, ideal: bool) -> CameraModel {
    match scene.camera_model {
        CameraModel::Realistic(m) if imaging != Imaging::Exact && !ideal => CameraModel::Realistic(m),
        _ => CameraModel::Ideal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_word_is_a_builtin_and_a_path_a_file() {
        assert_eq!(shipped::builtin_name(Path::new("whale")), Some("whale"));
        assert_eq!(shipped::builtin_name(Path::new("whale.json")), None);
        assert_eq!(shipped::builtin_name(Path::new("nets/whale")), None);
    }

    #[test]
    fn shipped_networks_open_by_name_and_unknown_names_say_what_is_shipped() {
        assert_eq!(open_net(Path::new("whale")).unwrap().file.provenance.grid.target, "whale");
        let e = open_net(Path::new("walrus")).unwrap_err().to_string();
        assert!(e.contains("walrus") && e.contains("star, whale"), "{e}");
    }

    #[test]
    fn a_network_of_another_target_is_refused() {
        let star = Target::star().unwrap();
        let e = estimator(open_net(Path::new("whale")).unwrap(), &star, "the test").unwrap_err().to_string();
        assert!(e.contains("trained for target `whale`") && e.contains("`star`"), "{e}");
    }

    #[test]
    fn the_realistic_camera_images_unless_exact_or_ideal() {
        let scene = Scene::shipped("task1").unwrap();
        assert!(matches!(camera_model(&scene, Imaging::Auto, false), CameraModel::Realistic(_)));
        assert_eq!(camera_model(&scene, Imaging::Exact, false), CameraModel::Ideal);
        assert_eq!(camera_model(&scene, Imaging::Cpu, true), CameraModel::Ideal);
        for i in Imaging::ALL {
            assert_eq!(Imaging::from_name(i.name()), Some(*i));
        }
    }
}
