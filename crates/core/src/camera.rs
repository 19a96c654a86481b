//! Pinhole camera intrinsics and pixel <-> normalized image coordinates.
//!
//! Convention (ViSP's): pixel (u, v) is the pixel in column u and row v, its
//! centre at integer coordinates, so it covers [u - 1/2, u + 1/2] x
//! [v - 1/2, v + 1/2]. Normalized coordinates are x = (u - u0)/px,
//! y = (v - v0)/py, where px = f/l_x and py = f/l_y are the focal length in
//! pixel units.

use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// A point in pixel coordinates (u right, v down), in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelPoint {
    pub u: f64,
    pub v: f64,
}

/// A point in normalized image coordinates (x = X/Z, y = Y/Z), dimensionless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NormalizedPoint {
    pub x: f64,
    pub y: f64,
}

impl NormalizedPoint {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
}

/// Errors of camera intrinsics.
#[derive(Debug, Error)]
pub enum CameraError {
    #[error("camera field `{field}` must be {expected}, got {value}")]
    BadField { field: &'static str, expected: &'static str, value: f64 },
    #[error("camera size must be at least 1 x 1 pixels, got {width} x {height}")]
    ZeroSize { width: u32, height: u32 },
    #[error("cannot read camera file {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("camera file {path}: {message}")]
    Parse { path: String, message: String },
}

/// Pinhole intrinsics without distortion (the simulated camera has none; a real
/// camera's frames are undistorted before moments are taken).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length over pixel width, f / l_x, in pixels.
    pub px: f64,
    /// Focal length over pixel height, f / l_y, in pixels.
    pub py: f64,
    /// Principal point, column, in pixels.
    pub u0: f64,
    /// Principal point, row, in pixels.
    pub v0: f64,
}

/// JAI CM-030 GE sensor: 656 x 494 effective pixels of 7.4 um.
pub const JAI_CM030_WIDTH: u32 = 656;
/// See [`JAI_CM030_WIDTH`].
pub const JAI_CM030_HEIGHT: u32 = 494;
/// Pixel pitch of the JAI CM-030 GE, metres.
pub const JAI_CM030_PIXEL_M: f64 = 7.4e-6;
/// Focal length of the lens we put on it, metres (an 8 mm C-mount lens):
/// px = 8 mm / 7.4 um = 1081.08 px. Chosen so that the targets' desired areas of
/// the paper's Tables 3-4 come out at Z_d = 0.1 m with centimetre-sized targets.
pub const DEFAULT_FOCAL_M: f64 = 8.0e-3;

impl Default for Intrinsics {
    /// The JAI CM-030 GE with an 8 mm lens, principal point at the image centre.
    fn default() -> Self {
        Self::from_sensor(JAI_CM030_WIDTH, JAI_CM030_HEIGHT, JAI_CM030_PIXEL_M, DEFAULT_FOCAL_M)
    }
}

impl Intrinsics {
    /// Square pixels of `pixel_m` metres, focal length `focal_m` metres, principal
    /// point at the image centre ((width - 1)/2, (height - 1)/2) in pixel-centre
    /// coordinates.
    pub fn from_sensor(width: u32, height: u32, pixel_m: f64, focal_m: f64) -> Self {
        Self {
            width,
            height,
            px: focal_m / pixel_m,
            py: focal_m / pixel_m,
            u0: (width as f64 - 1.0) / 2.0,
            v0: (height as f64 - 1.0) / 2.0,
        }
    }

    /// Checks that every field is finite and positive where it must be.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::ZeroSize { width: self.width, height: self.height });
        }
        for (field, value) in [("px", self.px), ("py", self.py)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CameraError::BadField { field, expected: "finite and > 0", value });
            }
        }
        for (field, value) in [("u0", self.u0), ("v0", self.v0)] {
            if !value.is_finite() {
                return Err(CameraError::BadField { field, expected: "finite", value });
            }
        }
        Ok(())
    }

    /// Reads intrinsics from a TOML file with the fields `width`, `height`,
    /// `px`, `py`, `u0`, `v0`, and validates them.
    pub fn from_toml_file(path: &Path) -> Result<Self, CameraError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CameraError::Io { path: shown.clone(), source })?;
        let cam: Intrinsics =
            toml::from_str(&text).map_err(|e| CameraError::Parse { path: shown.clone(), message: e.message().to_string() })?;
        cam.validate().map_err(|e| CameraError::Parse { path: shown, message: e.to_string() })?;
        Ok(cam)
    }

    /// x = (u - u0)/px, y = (v - v0)/py.
    #[inline]
    pub fn normalize(&self, p: PixelPoint) -> NormalizedPoint {
        NormalizedPoint { x: (p.u - self.u0) / self.px, y: (p.v - self.v0) / self.py }
    }

    /// u = u0 + px x, v = v0 + py y.
    #[inline]
    pub fn to_pixel(&self, p: NormalizedPoint) -> PixelPoint {
        PixelPoint { u: self.u0 + self.px * p.x, v: self.v0 + self.py * p.y }
    }

    /// Area of one pixel in normalized units, 1 / (px py).
    #[inline]
    pub fn pixel_area(&self) -> f64 {
        1.0 / (self.px * self.py)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_jai_with_8mm_lens() {
        let c = Intrinsics::default();
        assert_eq!((c.width, c.height), (656, 494));
        assert!((c.px - 1081.081).abs() < 1e-3);
        assert_eq!((c.u0, c.v0), (327.5, 246.5));
        c.validate().unwrap();
    }

    #[test]
    fn pixel_round_trip() {
        let c = Intrinsics::default();
        let p = PixelPoint { u: 12.25, v: 400.5 };
        let q = c.to_pixel(c.normalize(p));
        assert!((p.u - q.u).abs() < 1e-12 && (p.v - q.v).abs() < 1e-12);
    }

    #[test]
    fn bad_intrinsics_are_named() {
        let mut c = Intrinsics { px: f64::NAN, ..Intrinsics::default() };
        assert!(c.validate().unwrap_err().to_string().contains("`px`"));
        c.px = 1000.0;
        c.width = 0;
        assert!(matches!(c.validate(), Err(CameraError::ZeroSize { .. })));
    }
}
