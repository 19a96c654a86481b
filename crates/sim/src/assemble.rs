//! One way to assemble a simulated run: from a scene, a method, the
//! imaging and a network to the moment source, the estimator, the loop and
//! the rapier plant ([`SimRun`]). The command line, the Python package, the
//! golden tests and the examples build their runs here, so the rules (a
//! built-in name or a file, the network that fits the target, which camera
//! images the run: `moment_servo_workbench::resolve`) are applied once.

use crate::render::{CpuRenderer, RealisticCamera, RenderError, Renderer, RendererKind};
use crate::world::{RobotPlant, SimConfig, SimError, SimWorld};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::NnTilt;
use moment_servo_core::servo::{Method, Servo, ServoError, TiltEstimator};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_vision::sensor::CameraModel;
use moment_servo_workbench::resolve::{self, Imaging, Net, ResolveError};
use moment_servo_workbench::scene::Scene;
use thiserror::Error;

/// Why a run could not be assembled.
#[derive(Debug, Error)]
pub enum AssembleError {
    /// The network (the estimator's) could not be had or does not fit.
    #[error(transparent)]
    Resolve(#[from] ResolveError),
    /// The image source could not be made.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The loop refused its setup (no features at the desired view, no
    /// estimator for a method that needs one).
    #[error(transparent)]
    Servo(#[from] ServoError),
    /// The rapier world of the scene could not be built.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// The moment source of `imaging` on the ideal camera `cam`, and a line
/// saying what it is: the exact outline, or a rasterizer at `supersample`
/// x `supersample` samples per pixel.
pub fn ideal_source(imaging: Imaging, cam: Intrinsics, supersample: u32) -> Result<(Box<dyn MomentSource>, String), RenderError> {
    let kind = match imaging {
        Imaging::Exact => return Ok((Box::new(ExactCamera { cam }), "exact polygon camera".into())),
        Imaging::Cpu => RendererKind::Cpu,
        Imaging::Wgpu => RendererKind::Wgpu,
        Imaging::Auto => RendererKind::Auto,
    };
    let r = Renderer::new(kind, cam, supersample)?;
    let d = r.describe();
    Ok((Box::new(r), d))
}

/// The moment source of a scene's run: its realistic camera where that
/// images the run ([`resolve::camera_model`]), else [`ideal_source`].
pub fn scene_source(
    scene: &Scene,
    imaging: Imaging,
    supersample: u32,
    ideal: bool,
) -> Result<(Box<dyn MomentSource>, String), RenderError> {
    match resolve::camera_model(scene, imaging, ideal) {
        CameraModel::Realistic(m) => {
            let c = RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?;
            Ok((Box::new(c), format!("realistic JAI CM-030 GE model (f/{}, {} bits, seed {})", m.f_number, m.bit_depth, m.seed)))
        }
        CameraModel::Ideal => ideal_source(imaging, scene.camera, supersample),
    }
}

/// What a run is made of, before it is assembled.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub method: Method,
    pub imaging: Imaging,
    /// Samples per pixel side of the rasterizers.
    pub supersample: u32,
    /// Image through the ideal camera even where the scene sets the
    /// realistic one (the ablation).
    pub ideal_camera: bool,
    /// The tilt network; `None`: the scene's ([`resolve::scene_net`]).
    pub net: Option<Net>,
}

impl RunSpec {
    /// `method` on the scene's own camera, at the servo's samples per
    /// pixel, with the scene's network.
    pub fn new(method: Method, imaging: Imaging) -> Self {
        Self { method, imaging, supersample: moment_servo_core::source::SERVO_SUPERSAMPLE, ideal_camera: false, net: None }
    }
}

/// A simulated run of a scene, assembled: its source, its estimator and
/// what they are. [`SimRun::servo`] and [`SimRun::plant`] make the loop and
/// the arm it drives.
pub struct SimRun {
    pub scene: Scene,
    pub method: Method,
    pub source: Box<dyn MomentSource>,
    /// What images the run (`run` prints it).
    pub source_desc: String,
    pub estimator: Option<NnTilt>,
}

impl SimRun {
    /// Assembles `spec` on `scene`: the estimator first (a network that does
    /// not fit fails before anything is rendered), then the source.
    pub fn new(scene: Scene, spec: RunSpec) -> Result<Self, AssembleError> {
        let estimator = resolve::scene_estimator(spec.method, &scene, spec.net)?;
        let (source, source_desc) = scene_source(&scene, spec.imaging, spec.supersample, spec.ideal_camera)?;
        Ok(Self { scene, method: spec.method, source, source_desc, estimator })
    }

    /// The estimator as the loop takes it.
    pub fn tilt_estimator(&self) -> Option<&dyn TiltEstimator> {
        self.estimator.as_ref().map(|e| e as &dyn TiltEstimator)
    }

    /// The loop of the run: the scene's configuration for the method, from
    /// the scene's desired pose.
    pub fn servo(&self) -> Result<Servo<'_>, ServoError> {
        Servo::new(
            self.scene.servo_config(self.method),
            &self.scene.target,
            self.source.as_ref(),
            self.tilt_estimator(),
            &self.scene.desired.c_t_o,
        )
    }

    /// The simulated PUMA 260 at the scene's start.
    pub fn plant(&self) -> Result<RobotPlant, SimError> {
        Ok(RobotPlant::new(SimWorld::for_scene(&self.scene, SimConfig::default())?))
    }
}

/// The renderer of a run's report images (the initial, desired and final
/// views): the ideal CPU twin at 4 x 4 samples per pixel on `cam`.
pub fn report_renderer(cam: Intrinsics) -> Result<Renderer, RenderError> {
    Ok(Renderer::Cpu(CpuRenderer::new(cam, 4)?))
}
