//! The camera's images: the wgpu rasterizer, or its CPU twin where no adapter
//! exists, each a [`MomentSource`] whose moments are those of its image.

mod cpu;
mod gpu;
mod realistic;

pub use cpu::CpuRenderer;
pub use gpu::{ADAPTER_PACKAGES, GpuRenderer};
use moment_servo_vision::{Density, FrameView, ImageMoments};
pub use realistic::{RealisticCamera, StillFrames, gray_image};

use image::GrayImage;
use moment_servo_core::camera::{CameraError, Intrinsics};
use moment_servo_core::moments::{MomentError, Moments};
use moment_servo_core::source::{ImageSource, MomentSource, SourceError};
use moment_servo_core::target::{Target, TargetError};
use nalgebra::{Isometry3, Matrix3};
use thiserror::Error;

/// Errors of the renderers.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error("bad camera: {0}")]
    Camera(CameraError),
    #[error("supersampling must be 1 (binary) to 16 samples per pixel side, got {0}")]
    Supersample(u32),
    #[error("no wgpu adapter: {0}")]
    NoAdapter(String),
    #[error("wgpu: {0}")]
    Gpu(String),
    /// A lock of the renderer's state was poisoned: a thread panicked while
    /// holding it, and the state may be half-written.
    #[error("the {0} lock is poisoned (a thread panicked holding it)")]
    Poisoned(&'static str),
}

impl From<TargetError> for RenderError {
    fn from(e: TargetError) -> Self {
        RenderError::Source(SourceError::Target(e))
    }
}

impl From<RenderError> for SourceError {
    fn from(e: RenderError) -> Self {
        match e {
            RenderError::Source(e) => e,
            RenderError::Camera(e) => SourceError::Camera(e),
            e => SourceError::Renderer(e.to_string()),
        }
    }
}

pub(crate) fn check_supersample(s: u32) -> Result<(), RenderError> {
    if (1..=16).contains(&s) { Ok(()) } else { Err(RenderError::Supersample(s)) }
}

/// H = K' [r1 r2 t]: the object plane z_o = 0 to framebuffer coordinates, where
/// K' is the intrinsics with the principal point shifted by 1/2 pixel (the
/// framebuffer puts the centre of pixel (u, v) at (u + 1/2, v + 1/2)) and
/// r1, r2, t the first two columns of c_R_o and c_t_o.
pub fn homography(cam: &Intrinsics, c_t_o: &Isometry3<f64>) -> Matrix3<f64> {
    let r = c_t_o.rotation.to_rotation_matrix();
    let t = c_t_o.translation.vector;
    let rt = Matrix3::from_columns(&[r.matrix().column(0).into_owned(), r.matrix().column(1).into_owned(), t]);
    let k = Matrix3::new(cam.px, 0.0, cam.u0 + 0.5, 0.0, cam.py, cam.v0 + 0.5, 0.0, 0.0, 1.0);
    k * rt
}

pub use moment_servo_core::source::SERVO_SUPERSAMPLE;
// The servo's images must be within what the wgpu path's 8-bit sample counts hold.
const _: () = assert!(SERVO_SUPERSAMPLE <= gpu::MAX_GPU_SUPERSAMPLE);

/// Which rasterizer renders camera images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RendererKind {
    /// wgpu (any adapter wgpu finds: a GPU, or Mesa's llvmpipe/lavapipe).
    Wgpu,
    /// The CPU scanline twin.
    Cpu,
    /// wgpu on a hardware adapter, else the CPU: a software adapter
    /// (Mesa's llvmpipe/lavapipe) is slower than the CPU twin at every
    /// sample count (README, "Renderers"), and the images are the same.
    Auto,
}

impl moment_servo_core::Named for RendererKind {
    const ALL: &'static [Self] = &[RendererKind::Wgpu, RendererKind::Cpu, RendererKind::Auto];

    fn name(self) -> &'static str {
        match self {
            RendererKind::Wgpu => "wgpu",
            RendererKind::Cpu => "cpu",
            RendererKind::Auto => "auto",
        }
    }

    fn help(self) -> &'static str {
        match self {
            RendererKind::Wgpu => "wgpu on any adapter it finds (a GPU, or Mesa's llvmpipe/lavapipe)",
            RendererKind::Cpu => "the CPU scanline twin",
            RendererKind::Auto => "wgpu on a hardware adapter, else the CPU (a software adapter is slower than the CPU twin)",
        }
    }
}

/// A rasterizer of camera images, wgpu or CPU (one per process: the size
/// of the wgpu variant does not matter).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Renderer {
    Gpu(GpuRenderer),
    Cpu(CpuRenderer),
}

impl Renderer {
    /// Builds the renderer of `kind`; `Auto` takes the CPU when no adapter,
    /// or only a software one, exists.
    pub fn new(kind: RendererKind, cam: Intrinsics, supersample: u32) -> Result<Self, RenderError> {
        match kind {
            RendererKind::Wgpu => Ok(Self::Gpu(GpuRenderer::new(cam, supersample)?)),
            RendererKind::Cpu => Ok(Self::Cpu(CpuRenderer::new(cam, supersample)?)),
            RendererKind::Auto => match GpuRenderer::new(cam, supersample) {
                Ok(g) if !g.is_software() => Ok(Self::Gpu(g)),
                Ok(_) => Ok(Self::Cpu(CpuRenderer::new(cam, supersample)?)),
                Err(RenderError::NoAdapter(_)) | Err(RenderError::Gpu(_)) => Ok(Self::Cpu(CpuRenderer::new(cam, supersample)?)),
                Err(e) => Err(e),
            },
        }
    }

    /// "wgpu on ADAPTER, S x S samples/pixel" or "cpu, S x S samples/pixel".
    pub fn describe(&self) -> String {
        match self {
            Self::Gpu(g) => format!("wgpu on {}, {}x{} samples/pixel", g.adapter_name(), g.supersample(), g.supersample()),
            Self::Cpu(c) => format!("cpu, {}x{} samples/pixel", c.supersample, c.supersample),
        }
    }

    /// Renders the target at c_T_o into an 8-bit image.
    pub fn render(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, RenderError> {
        match self {
            Self::Gpu(g) => g.render(target, c_t_o),
            Self::Cpu(c) => c.render(target, c_t_o),
        }
    }

    /// Samples per pixel side.
    pub fn supersample(&self) -> u32 {
        match self {
            Self::Gpu(g) => g.supersample(),
            Self::Cpu(c) => c.supersample,
        }
    }

    /// How this renderer's images are read: binary at 1 sample per pixel,
    /// grey-level coverage when anti-aliased.
    pub fn density(&self) -> Density {
        if self.supersample() == 1 { Density::Binary { threshold: 127 } } else { Density::Grey }
    }
}

impl MomentSource for Renderer {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        let img = self.render(target, c_t_o)?;
        let view = FrameView::mono8(img.width() as usize, img.height() as usize, img.as_raw());
        Moments::from_image(&view, self.intrinsics(), self.density(), order).map_err(|e| match e {
            MomentError::EmptyImage => SourceError::OutOfView(e),
            e => SourceError::Moments(e),
        })
    }

    fn intrinsics(&self) -> &Intrinsics {
        match self {
            Self::Gpu(g) => g.intrinsics(),
            Self::Cpu(c) => &c.cam,
        }
    }
}

impl ImageSource for Renderer {
    fn image(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, SourceError> {
        Ok(self.render(target, c_t_o)?)
    }
}
