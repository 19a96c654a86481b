//! What the camera sees, as the loop needs it: the moments of the target's
//! image at a camera pose ([`MomentSource`]), from the exact projected
//! polygon ([`ExactCamera`]), a renderer, or a real camera's frames.

use crate::camera::{CameraError, Intrinsics};
use crate::moments::{MomentError, Moments};
use crate::target::{Target, TargetError, image_polygon};
use image::GrayImage;
use nalgebra::Isometry3;
use thiserror::Error;

/// Errors of image formation, whatever forms the image.
#[derive(Debug, Error)]
pub enum SourceError {
    #[error(transparent)]
    Target(#[from] TargetError),
    #[error("the target is out of view: {0}")]
    OutOfView(MomentError),
    #[error(transparent)]
    Moments(#[from] MomentError),
    #[error("bad camera: {0}")]
    Camera(CameraError),
    #[error("the target plane projects to a line (degenerate view)")]
    Degenerate,
    /// The renderer failed (a wgpu device error, say).
    #[error("renderer: {0}")]
    Renderer(String),
    /// A real camera gave no usable frame.
    #[error("camera frame: {0}")]
    Frame(String),
    /// The image pipeline lost the tracked target (no region within its
    /// gates: occluded, out of view, or swapped for a distractor).
    #[error("lost the target: {0}")]
    LostTarget(String),
}

/// Samples per pixel side of the servo's camera images (`run`, `compare`,
/// `sweep`, `serve-sim`): 15 x 15, the most the wgpu path's 8-bit sample
/// counts hold. The network
/// reads the tilt from third-order moments, which 4 x 4 sampling leaves too
/// noisy: at the desired whale view (Task 3), over 20 sub-pixel shifts, the
/// tilt error is 0.47 deg RMS at 4 x 4, 0.26 at 8 x 8 and 0.15 at 16 x 16
/// (`cargo run --release --example noise_diag`).
pub const SERVO_SUPERSAMPLE: u32 = 15;

/// Anything that turns a camera pose into the moments of the target's image.
/// `&self` and `Sync`, so grids and sweeps can share one source across threads.
pub trait MomentSource: Sync {
    /// Raw moments m_ij, i + j <= `order`, in normalized coordinates, of the
    /// target seen at c_T_o (the target's pose in the camera frame).
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError>;

    /// The intrinsics the source images with.
    fn intrinsics(&self) -> &Intrinsics;

    /// For a source of real images: the smallest distance, in pixels, of the
    /// last image's region to the image border (the loop's field-of-view
    /// check). `None` (the default) for sources that image a known pose,
    /// whose border distance the loop projects itself.
    fn image_border_px(&self) -> Option<f64> {
        None
    }

    /// For a source of real images: the last frame it segmented, as the
    /// pipeline saw it, and the region it found there. `None` (the default)
    /// for sources that image a known pose.
    fn last_segmented(&self) -> Option<SegmentedImage> {
        None
    }

    /// For a source of real frames: when the last frame read was captured,
    /// on this host's monotonic clock (the loop measures each step's
    /// latency from it). `None` (the default) for sources that image a pose
    /// at the moment they are asked, whose frames are never old.
    fn capture_time(&self) -> Option<std::time::Instant> {
        None
    }
}

/// A frame as a source segmented it ([`MomentSource::last_segmented`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentedImage {
    /// The sensor's image, 8 bits (the top 8 of its bit depth); pixels
    /// outside `window` were not read out and are 0.
    pub image: GrayImage,
    /// The window read out: x0, y0, width, height, pixels.
    pub window: [u32; 4],
    /// The centres of the region's boundary pixels (inside the region,
    /// with a 4-neighbour outside it), where a region was found.
    pub outline_px: Vec<[f64; 2]>,
    /// The region's centroid, pixels.
    pub centroid_px: Option<[f64; 2]>,
}

/// A source that also gives the image itself (a renderer): what a run's
/// report draws its initial, desired and final views with.
pub trait ImageSource: MomentSource {
    /// The 8-bit image of the target at c_T_o.
    fn image(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, SourceError>;
}

/// The analytic camera: exact moments of the projected outline, clipped to the
/// image rectangle. No pixels, no quantization: the fast path for sweeps and
/// the reference the renderers are tested against.
#[derive(Debug, Clone, Copy)]
pub struct ExactCamera {
    pub cam: Intrinsics,
}

impl MomentSource for ExactCamera {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        let poly = image_polygon(target, &self.cam, c_t_o)?;
        if poly.len() < 3 {
            return Err(SourceError::OutOfView(MomentError::TooFewVertices { got: poly.len() }));
        }
        Moments::from_polygon(&poly, order).map_err(SourceError::OutOfView)
    }

    fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }
}
