//! The `--renderer` choice shared by `grid` and `eval`.

use anyhow::Result;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::{ExactCamera, MomentSource};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RendererArg {
    /// Exact moments of the projected outline (no pixels).
    Exact,
    /// The CPU rasterizer.
    Cpu,
    /// The wgpu rasterizer.
    Wgpu,
    /// wgpu where an adapter exists, else the CPU rasterizer.
    Auto,
}

impl RendererArg {
    pub fn name(self) -> &'static str {
        match self {
            RendererArg::Exact => "exact",
            RendererArg::Cpu => "cpu",
            RendererArg::Wgpu => "wgpu",
            RendererArg::Auto => "auto",
        }
    }
}

/// Samples per pixel side of the rasterizers: 4 x 4 anti-aliasing, read as
/// grey-level (coverage) moments (several times cleaner than binary: docs/explanation/paper.md, "Anti-aliased images").
pub const SUPERSAMPLE: u32 = 4;

pub use moment_servo_core::source::SERVO_SUPERSAMPLE;

/// The moment source for a `--renderer` choice, and a line saying what it is.
pub fn make_source(r: RendererArg, cam: Intrinsics, supersample: u32) -> Result<(Box<dyn MomentSource>, String)> {
    if r == RendererArg::Exact {
        return Ok((Box::new(ExactCamera { cam }), "exact polygon camera".into()));
    }
    raster(r, cam, supersample)
}

#[cfg(feature = "sim")]
fn raster(r: RendererArg, cam: Intrinsics, supersample: u32) -> Result<(Box<dyn MomentSource>, String)> {
    use moment_servo_sim::render::{Renderer, RendererKind};
    let kind = match r {
        RendererArg::Cpu => RendererKind::Cpu,
        RendererArg::Wgpu => RendererKind::Wgpu,
        RendererArg::Exact | RendererArg::Auto => RendererKind::Auto,
    };
    let r = Renderer::new(kind, cam, supersample)?;
    let d = r.describe();
    Ok((Box::new(r), d))
}

#[cfg(not(feature = "sim"))]
fn raster(r: RendererArg, _: Intrinsics, _: u32) -> Result<(Box<dyn MomentSource>, String)> {
    anyhow::bail!("--renderer {} needs the simulator's renderers: build with the default feature `sim`", r.name())
}

/// The scene's realistic camera model where it images the run: the scene's
/// `[camera]` table sets `model = "jai"`, the renderer is not `exact` and
/// `ideal` (the ablation) is not asked for.
pub fn realistic_model(
    r: RendererArg,
    scene: &moment_servo_workbench::scene::Scene,
    ideal: bool,
) -> Option<moment_servo_vision::sensor::SensorModel> {
    match scene.camera_model {
        moment_servo_vision::sensor::CameraModel::Realistic(m) if r != RendererArg::Exact && !ideal => Some(m),
        _ => None,
    }
}

/// The moment source of a scene: its realistic camera where that images the
/// run ([`realistic_model`]), else [`make_source`].
pub fn scene_source(
    r: RendererArg,
    scene: &moment_servo_workbench::scene::Scene,
    supersample: u32,
    ideal: bool,
) -> Result<(Box<dyn MomentSource>, String)> {
    match realistic_model(r, scene, ideal) {
        Some(m) => realistic(scene, m),
        None => make_source(r, scene.camera, supersample),
    }
}

#[cfg(feature = "sim")]
fn realistic(
    scene: &moment_servo_workbench::scene::Scene,
    m: moment_servo_vision::sensor::SensorModel,
) -> Result<(Box<dyn MomentSource>, String)> {
    let c = moment_servo_sim::render::RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?;
    Ok((Box::new(c), format!("realistic JAI CM-030 GE model (f/{}, {} bits, seed {})", m.f_number, m.bit_depth, m.seed)))
}

#[cfg(not(feature = "sim"))]
fn realistic(
    _: &moment_servo_workbench::scene::Scene,
    _: moment_servo_vision::sensor::SensorModel,
) -> Result<(Box<dyn MomentSource>, String)> {
    anyhow::bail!("the scene's realistic camera needs the simulator: build with the default feature `sim`")
}
