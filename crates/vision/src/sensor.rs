//! The camera model: how a real camera's frame differs from the ideal
//! camera's exact area integral. Optics (diffraction and defocus blur, lens
//! distortion, vignetting), the sensor (exposure, shot and read noise, dark
//! level, quantization, motion over the exposure) and the scene around the
//! target (the table's texture and shading, distractors, the card's border).
//!
//! The defaults are the JAI CM-030 GE (Sony ICX424AL CCD) with an 8 mm
//! C-mount lens stopped down to f/16 and focused at 0.17 m, so that the depth
//! of field covers the loop's working range of 0.1 to 0.6 m
//! ([`SensorModel::default`]); docs/explanation/camera.md gives the sources of every figure. This module holds the numbers and the
//! formulas; the simulator renders frames with them
//! (`moment_servo_sim::render::RealisticCamera`).

use crate::lens::Distortion;
use serde::{Deserialize, Serialize};

/// Which camera images the target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "model")]
pub enum CameraModel {
    /// The exact area integral of the target alone on black, no noise, no
    /// blur, no distortion (15 x 15 samples per pixel when rasterized).
    Ideal,
    /// A real camera's frame, segmented by [`crate::segment::Pipeline`].
    Realistic(SensorModel),
}

impl CameraModel {
    /// "ideal" or "realistic".
    pub fn name(&self) -> &'static str {
        match self {
            CameraModel::Ideal => "ideal",
            CameraModel::Realistic(_) => "realistic",
        }
    }
}

/// Every figure of the realistic camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorModel {
    /// Pixel pitch, m (ICX424AL: 7.4 um square cells).
    pub pixel_m: f64,
    /// Focal length, m (the 8 mm lens of [`moment_servo_core::camera::DEFAULT_FOCAL_M`]).
    /// The intrinsics' px is `focal_m / pixel_m`: a scene gives one or the
    /// other, and a scene that gives both must agree.
    pub focal_m: f64,
    /// Lens f-number N (aperture diameter f / N).
    pub f_number: f64,
    /// Distance the lens is focused at, m (default 0.17 m: the harmonic mean
    /// of the working range's ends, [`SensorModel::default`]).
    pub focus_m: f64,
    /// Wavelength of the diffraction blur, m (550 nm, green).
    pub wavelength_m: f64,
    /// Brown-Conrady distortion of the lens.
    pub distortion: Distortion,
    /// Exponent n of the natural vignetting cos^n(theta) (4: the cos^4 law; 0: none).
    pub vignetting_power: f64,
    /// Full-well capacity, electrons.
    pub full_well_e: f64,
    /// Read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Dark (black) level added to every pixel, DN.
    pub dark_level_dn: f64,
    /// Bits of the output (8 to 16).
    pub bit_depth: u32,
    /// Exposure time, s (the motion blur integrates the camera's motion over it).
    pub exposure_s: f64,
    /// Electrons of a white (reflectance 1) surface at the image centre under
    /// the table's mean illumination, as a fraction of the full well.
    pub exposure_fill: f64,
    /// Multiplies the shot and read noise (1: the physical model; 0: none).
    pub noise_scale: f64,
    /// Multiplies the defocus blur (1: the physical model; 0: none).
    pub blur_scale: f64,
    /// Whether the frame shows the table, its texture and shading, the card's
    /// border and distractor shapes (else the target on a black card filling the view).
    pub clutter: bool,
    /// Whether the segmentation maps the region to undistorted coordinates.
    pub correct_distortion: bool,
    /// Seed of the noise and of the clutter's layout.
    pub seed: u64,
}

/// ICX424AL pixel pitch, m.
pub const ICX424_PIXEL_M: f64 = 7.4e-6;

impl Default for SensorModel {
    /// The JAI CM-030 GE: ICX424AL figures (docs/explanation/camera.md), an 8 mm lens at
    /// f/16 focused at 0.17 m, a moderate barrel distortion typical of 8 mm
    /// C-mount lenses on a 1/3" sensor, 8-bit output.
    ///
    /// The lens setting is the one that keeps the blur least over the loop's
    /// working range, Z from Z_n = 0.1 m (the desired depth) to Z_f = 0.6 m (the
    /// farthest start of a sweep). The defocus disc c(Z) = (f/N) f |Z - s| /
    /// (Z (s - f)) ([`SensorModel::defocus_diameter_px`]) is equal at both ends
    /// when |Z_n - s| / Z_n = |Z_f - s| / Z_f, at s = 2 Z_n Z_f / (Z_n + Z_f) =
    /// 0.171 m; focused there, c = 37.8 px / N at both ends and less between.
    /// The whole blur sigma^2 = (0.42 lambda N / p)^2 + (c / 4)^2
    /// ([`SensorModel::blur_sigma_px`]) is least at N^4 = (37.8 / 4)^2 /
    /// (0.42 lambda / p)^2, N = 17.4: the stop f/16, focused at 0.17 m, where c <= 2.4 px and
    /// sigma <= 0.78 px over the whole range (0.50 px of it diffraction).
    fn default() -> Self {
        Self {
            pixel_m: ICX424_PIXEL_M,
            focal_m: moment_servo_core::camera::DEFAULT_FOCAL_M,
            f_number: 16.0,
            focus_m: 0.17,
            wavelength_m: 550e-9,
            distortion: Distortion { k1: -0.12, k2: 0.08, p1: 0.0, p2: 0.0, k3: 0.0 },
            vignetting_power: 4.0,
            full_well_e: 20_000.0,
            read_noise_e: 12.0,
            dark_level_dn: 8.0,
            bit_depth: 8,
            exposure_s: 0.01,
            exposure_fill: 0.7,
            noise_scale: 1.0,
            blur_scale: 1.0,
            clutter: true,
            correct_distortion: true,
            seed: 1,
        }
    }
}

/// A sensor model figure out of its range ([`SensorModel::validate`]); each
/// names the figure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    /// A figure that must be finite and positive is not.
    #[error("`{key}` must be finite and > 0, got {value}")]
    NotPositive { key: &'static str, value: f64 },
    /// A figure that must be finite and not negative is not.
    #[error("`{key}` must be finite and >= 0, got {value}")]
    Negative { key: &'static str, value: f64 },
    /// A distortion coefficient is NaN or infinite.
    #[error("`{key}` must be finite, got {value}")]
    NonFinite { key: &'static str, value: f64 },
    /// The bit depth is outside 8 to 16.
    #[error("`bit_depth` must be 8 to 16, got {0}")]
    BitDepth(u32),
    /// The dark level takes half the output range or more.
    #[error("`dark_level_dn` {0} leaves no room for the signal")]
    DarkLevel(f64),
    /// The exposure fills more than the full well.
    #[error("`exposure_fill` must be <= 1, got {0}")]
    ExposureFill(f64),
    /// The lens is focused nearer than its focal length.
    #[error("`focus_m` {focus_m} must exceed the focal length {focal_m}")]
    Focus { focus_m: f64, focal_m: f64 },
}

impl SensorError {
    /// The figure at fault, by its key in a scene's `[camera]` table.
    pub fn key(&self) -> &'static str {
        match self {
            SensorError::NotPositive { key, .. } | SensorError::Negative { key, .. } | SensorError::NonFinite { key, .. } => key,
            SensorError::BitDepth(_) => "bit_depth",
            SensorError::DarkLevel(_) => "dark_level_dn",
            SensorError::ExposureFill(_) => "exposure_fill",
            SensorError::Focus { .. } => "focus_m",
        }
    }

    /// The rule the figure breaks, without its key, to follow "must be":
    /// "finite and >= 0, got -5".
    pub fn rule(&self) -> String {
        match self {
            SensorError::NotPositive { value, .. } => format!("finite and > 0, got {value}"),
            SensorError::Negative { value, .. } => format!("finite and >= 0, got {value}"),
            SensorError::NonFinite { value, .. } => format!("finite, got {value}"),
            SensorError::BitDepth(b) => format!("8 to 16, got {b}"),
            SensorError::DarkLevel(d) => format!("below half the output range, got {d} DN"),
            SensorError::ExposureFill(f) => format!("<= 1, got {f}"),
            SensorError::Focus { focus_m, focal_m } => format!("beyond the focal length {focal_m} m, got {focus_m} m"),
        }
    }
}

impl SensorModel {
    /// Checks every figure, naming the first bad one.
    pub fn validate(&self) -> Result<(), SensorError> {
        let pos = [
            ("pixel_m", self.pixel_m),
            ("focal_m", self.focal_m),
            ("f_number", self.f_number),
            ("focus_m", self.focus_m),
            ("wavelength_m", self.wavelength_m),
            ("full_well_e", self.full_well_e),
            ("exposure_fill", self.exposure_fill),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(SensorError::NotPositive { key: k, value: v });
            }
        }
        let nonneg = [
            ("vignetting_power", self.vignetting_power),
            ("read_noise_e", self.read_noise_e),
            ("dark_level_dn", self.dark_level_dn),
            ("exposure_s", self.exposure_s),
            ("noise_scale", self.noise_scale),
            ("blur_scale", self.blur_scale),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SensorError::Negative { key: k, value: v });
            }
        }
        if !(8..=16).contains(&self.bit_depth) {
            return Err(SensorError::BitDepth(self.bit_depth));
        }
        if self.dark_level_dn >= self.max_dn() / 2.0 {
            return Err(SensorError::DarkLevel(self.dark_level_dn));
        }
        if !(self.exposure_fill <= 1.0) {
            return Err(SensorError::ExposureFill(self.exposure_fill));
        }
        if !(self.focus_m > self.focal_m) {
            return Err(SensorError::Focus { focus_m: self.focus_m, focal_m: self.focal_m });
        }
        for (k, v) in [("k1", self.distortion.k1), ("k2", self.distortion.k2), ("k3", self.distortion.k3)] {
            if !v.is_finite() {
                return Err(SensorError::NonFinite { key: k, value: v });
            }
        }
        for (k, v) in [("p1", self.distortion.p1), ("p2", self.distortion.p2)] {
            if !v.is_finite() {
                return Err(SensorError::NonFinite { key: k, value: v });
            }
        }
        Ok(())
    }

    /// Largest output value, 2^bits - 1, DN.
    pub fn max_dn(&self) -> f64 {
        f64::from((1u32 << self.bit_depth) - 1)
    }

    /// Conversion gain, DN per electron: the full well maps to the largest
    /// value above the dark level, g = (2^bits - 1 - dark) / full_well.
    pub fn gain_dn_per_e(&self) -> f64 {
        (self.max_dn() - self.dark_level_dn) / self.full_well_e
    }

    /// Standard deviation of the diffraction blur, pixels: the Airy pattern's
    /// best Gaussian fit, sigma = 0.42 lambda N (Zhang, Zerubia,
    /// Olivo-Marin 2007), over the pixel pitch.
    pub fn diffraction_sigma_px(&self) -> f64 {
        0.42 * self.wavelength_m * self.f_number / self.pixel_m
    }

    /// Diameter of the defocus blur circle of a point at depth Z, pixels
    /// (thin lens focused at s, aperture A = f/N): c = A f |Z - s| / (Z (s - f)).
    pub fn defocus_diameter_px(&self, z_m: f64) -> f64 {
        let (f, s) = (self.focal_m, self.focus_m);
        let a = f / self.f_number;
        a * f * (z_m - s).abs() / (z_m * (s - f)) / self.pixel_m
    }

    /// Standard deviation of the whole optical blur at depth Z, pixels: the
    /// defocus disc of diameter c has sigma c/4 per axis, added in quadrature
    /// to the diffraction's, sigma^2 = sigma_d^2 + (blur_scale c / 4)^2.
    pub fn blur_sigma_px(&self, z_m: f64) -> f64 {
        let d = self.blur_scale * self.defocus_diameter_px(z_m) / 4.0;
        (self.diffraction_sigma_px().powi(2) + d * d).sqrt()
    }

    /// Natural vignetting at the undistorted normalized radius r (tan theta = r):
    /// cos^n(theta) = (1 + r^2)^(-n/2).
    pub fn vignetting(&self, r2: f64) -> f64 {
        (1.0 + r2).powf(-self.vignetting_power / 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_blur_is_least_at_focus() {
        SensorModel::default().validate().unwrap();
        // f/5.6 focused at 0.1 m.
        let s = SensorModel { f_number: 5.6, focus_m: 0.1, ..SensorModel::default() };
        // 0.42 * 550 nm * 5.6 / 7.4 um = 0.175 px.
        assert!((s.diffraction_sigma_px() - 0.1748).abs() < 1e-3);
        assert_eq!(s.defocus_diameter_px(0.1), 0.0);
        // At 0.3 m: 1.4286 mm * 8 mm * 0.2 / (0.3 * 92 mm) / 7.4 um = 11.19 px.
        assert!((s.defocus_diameter_px(0.3) - 11.19).abs() < 0.01, "{}", s.defocus_diameter_px(0.3));
        assert!(s.blur_sigma_px(0.2) > s.blur_sigma_px(0.1));
    }

    #[test]
    fn default_lens_keeps_the_working_range_in_focus() {
        let s = SensorModel::default();
        // At 0.1 m: 0.5 mm * 8 mm * 0.07 / (0.1 * 162 mm) / 7.4 um = 2.34 px;
        // at 0.6 m: 0.5 mm * 8 mm * 0.43 / (0.6 * 162 mm) / 7.4 um = 2.39 px.
        assert!((s.defocus_diameter_px(0.1) - 2.335).abs() < 0.01, "{}", s.defocus_diameter_px(0.1));
        assert!((s.defocus_diameter_px(0.6) - 2.391).abs() < 0.01, "{}", s.defocus_diameter_px(0.6));
        for z in [0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6] {
            assert!(s.defocus_diameter_px(z) <= 2.4 && s.blur_sigma_px(z) < 0.79, "{z}: {}", s.blur_sigma_px(z));
        }
        // f/16 is the stop of least worst-case blur over the range.
        let worst = |n: f64| {
            let m = SensorModel { f_number: n, ..s };
            m.blur_sigma_px(0.1).max(m.blur_sigma_px(0.6))
        };
        assert!(worst(16.0) < worst(11.0) && worst(16.0) < worst(22.0));
        assert!((s.gain_dn_per_e() - 247.0 / 20000.0).abs() < 1e-12);
    }

    #[test]
    fn bad_figures_are_named() {
        let s = SensorModel { f_number: 0.0, ..SensorModel::default() };
        assert_eq!(s.validate(), Err(SensorError::NotPositive { key: "f_number", value: 0.0 }));
        assert!(s.validate().unwrap_err().to_string().contains("f_number"));
        let s = SensorModel { bit_depth: 20, ..SensorModel::default() };
        assert_eq!(s.validate(), Err(SensorError::BitDepth(20)));
        assert!(s.validate().unwrap_err().to_string().contains("bit_depth"));
    }
}
