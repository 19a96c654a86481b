//! The `--renderer` choice shared by `grid` and `eval`.

use anyhow::Result;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::MomentSource;

/// How the camera images the target (`--renderer`): one table with the
/// Python package's `renderer` names.
pub use moment_servo_workbench::resolve::Imaging;

/// Samples per pixel side of the rasterizers: 4 x 4 anti-aliasing, read as
/// grey-level (coverage) moments (several times cleaner than binary: docs/explanation/paper.md, "Anti-aliased images").
pub const SUPERSAMPLE: u32 = 4;

pub use moment_servo_core::source::SERVO_SUPERSAMPLE;

/// The moment source for a `--renderer` choice on the ideal camera, and a
/// line saying what it is.
#[cfg(feature = "sim")]
pub fn make_source(r: Imaging, cam: Intrinsics, supersample: u32) -> Result<(Box<dyn MomentSource>, String)> {
    Ok(moment_servo_sim::assemble::ideal_source(r, cam, supersample)?)
}

/// The moment source for a `--renderer` choice: without the simulator,
/// the exact outline alone.
#[cfg(not(feature = "sim"))]
pub fn make_source(r: Imaging, cam: Intrinsics, _: u32) -> Result<(Box<dyn MomentSource>, String)> {
    use moment_servo_core::Named;
    if r == Imaging::Exact {
        return Ok((Box::new(moment_servo_core::source::ExactCamera { cam }), "exact polygon camera".into()));
    }
    anyhow::bail!("--renderer {} needs the simulator's renderers: build with the default feature `sim`", r.name())
}

/// The realistic camera of `model` on `cam`, for a loop of period
/// `period_s`, imaging `target`.
#[cfg(feature = "sim")]
pub fn realistic_source(
    cam: Intrinsics,
    model: moment_servo_vision::sensor::SensorModel,
    period_s: f64,
    target: &moment_servo_core::target::Target,
) -> Result<Box<dyn MomentSource>> {
    Ok(Box::new(moment_servo_sim::render::RealisticCamera::new(cam, model, period_s, target)?))
}

/// The realistic camera needs the simulator.
#[cfg(not(feature = "sim"))]
pub fn realistic_source(
    _: Intrinsics,
    _: moment_servo_vision::sensor::SensorModel,
    _: f64,
    _: &moment_servo_core::target::Target,
) -> Result<Box<dyn MomentSource>> {
    anyhow::bail!("the realistic camera is the simulator's: build with the default feature `sim`")
}

/// The moment source of a scene: its realistic camera where that images
/// the run ([`moment_servo_workbench::resolve::camera_model`]), else
/// [`make_source`].
#[cfg(feature = "sim")]
pub fn scene_source(
    r: Imaging,
    scene: &moment_servo_workbench::scene::Scene,
    supersample: u32,
    ideal: bool,
) -> Result<(Box<dyn MomentSource>, String)> {
    Ok(moment_servo_sim::assemble::scene_source(scene, r, supersample, ideal)?)
}

/// The moment source of a scene: without the simulator, the ideal camera
/// alone.
#[cfg(not(feature = "sim"))]
pub fn scene_source(
    r: Imaging,
    scene: &moment_servo_workbench::scene::Scene,
    supersample: u32,
    ideal: bool,
) -> Result<(Box<dyn MomentSource>, String)> {
    match moment_servo_workbench::resolve::camera_model(scene, r, ideal) {
        moment_servo_vision::sensor::CameraModel::Realistic(_) => {
            anyhow::bail!("the scene's realistic camera needs the simulator: build with the default feature `sim`")
        }
        moment_servo_vision::sensor::CameraModel::Ideal => make_source(r, scene.camera, supersample),
    }
}
