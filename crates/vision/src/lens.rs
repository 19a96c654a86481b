//! Lens distortion: the Brown-Conrady model with OpenCV's and ROS
//! camera_info's `plumb_bob` coefficients (k1, k2, p1, p2, k3).
//!
//! An undistorted normalized point (x, y) = (X/Z, Y/Z) images at the
//! distorted normalized point (x_d, y_d), r^2 = x^2 + y^2:
//!
//! ```text
//! x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
//! y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
//! ```
//!
//! and the pixel is u = u0 + px x_d, v = v0 + py y_d (OpenCV's
//! `projectPoints`, ROS's `image_geometry`).

use moment_servo_core::camera::{Intrinsics, NormalizedPoint, PixelPoint};
use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why coefficients are not the plumb_bob model's ([`Distortion::from_opencv`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DistortionError {
    /// Fewer than the four coefficients k1, k2, p1, p2.
    #[error("distortion needs at least 4 coefficients (k1, k2, p1, p2), got {0}")]
    TooFew(usize),
    /// A coefficient is NaN or infinite.
    #[error("distortion coefficient {0} is not finite")]
    NonFinite(f64),
    /// A rational or thin-prism coefficient (the sixth and on) is not zero.
    #[error("only the plumb_bob model (k1, k2, p1, p2, k3) is supported: coefficients 6 and on must be 0")]
    NotPlumbBob,
}

/// Brown-Conrady coefficients, OpenCV's order (k1, k2, p1, p2, k3).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// No distortion: x_d = x.
    pub const NONE: Distortion = Distortion { k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };

    /// From OpenCV's order [k1, k2, p1, p2, k3] (4, 5 or more numbers; the
    /// rational and thin-prism terms beyond the fifth must be zero).
    pub fn from_opencv(d: &[f64]) -> Result<Self, DistortionError> {
        if d.len() < 4 {
            return Err(DistortionError::TooFew(d.len()));
        }
        if let Some(x) = d.iter().find(|x| !x.is_finite()) {
            return Err(DistortionError::NonFinite(*x));
        }
        if d.len() > 5 && d[5..].iter().any(|&x| x != 0.0) {
            return Err(DistortionError::NotPlumbBob);
        }
        Ok(Self { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d.get(4).copied().unwrap_or(0.0) })
    }

    /// [k1, k2, p1, p2, k3], OpenCV's and camera_info's order.
    pub fn to_opencv(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether every coefficient is zero.
    pub fn is_none(&self) -> bool {
        self.to_opencv().iter().all(|&x| x == 0.0)
    }

    /// (x_d, y_d) of the module doc.
    pub fn distort(&self, p: NormalizedPoint) -> NormalizedPoint {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        NormalizedPoint {
            x: x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y: y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        }
    }

    /// The Jacobian d(x_d, y_d)/d(x, y) at the undistorted point p, with
    /// R = 1 + k1 r^2 + k2 r^4 + k3 r^6 and R' = dR/d(r^2) = k1 + 2 k2 r^2 + 3 k3 r^4:
    /// dx_d/dx = R + 2 x^2 R' + 2 p1 y + 6 p2 x, dx_d/dy = 2 x y R' + 2 p1 x + 2 p2 y,
    /// dy_d/dx = dx_d/dy, dy_d/dy = R + 2 y^2 R' + 6 p1 y + 2 p2 x.
    pub fn jacobian(&self, p: NormalizedPoint) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let off = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            off,
            off,
            radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// The undistorted point whose image is the distorted point `d`: Newton's
    /// method on distort(p) = d from p = d, to 1e-14 (normalized units) or 30
    /// iterations; `None` where it does not converge (far outside the range the
    /// coefficients were fitted on, where the model folds over).
    pub fn undistort(&self, d: NormalizedPoint) -> Option<NormalizedPoint> {
        if self.is_none() {
            return Some(d);
        }
        let mut p = d;
        for _ in 0..30 {
            let q = self.distort(p);
            let (ex, ey) = (q.x - d.x, q.y - d.y);
            if ex.abs().max(ey.abs()) < 1e-14 {
                return Some(p);
            }
            let inv = self.jacobian(p).try_inverse()?;
            p.x -= inv[(0, 0)] * ex + inv[(0, 1)] * ey;
            p.y -= inv[(1, 0)] * ex + inv[(1, 1)] * ey;
            if !(p.x.is_finite() && p.y.is_finite()) {
                return None;
            }
        }
        let q = self.distort(p);
        ((q.x - d.x).abs().max((q.y - d.y).abs()) < 1e-9).then_some(p)
    }

    /// The distorted pixel of an undistorted normalized point: u = u0 + px x_d, v = v0 + py y_d.
    pub fn project(&self, cam: &Intrinsics, p: NormalizedPoint) -> PixelPoint {
        cam.to_pixel(self.distort(p))
    }

    /// The undistorted normalized point of a (distorted) pixel.
    pub fn unproject(&self, cam: &Intrinsics, p: PixelPoint) -> Option<NormalizedPoint> {
        self.undistort(cam.normalize(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const D: Distortion = Distortion { k1: -0.28, k2: 0.09, p1: 1e-3, p2: -5e-4, k3: -0.01 };

    #[test]
    fn undistort_inverts_distort() {
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.31, 0.23), (0.1, 0.05)] {
            let p = NormalizedPoint::new(x, y);
            let q = D.undistort(D.distort(p)).unwrap();
            assert!((q.x - x).abs() < 1e-12 && (q.y - y).abs() < 1e-12, "{p:?} -> {q:?}");
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let p = NormalizedPoint::new(0.21, -0.17);
        let j = D.jacobian(p);
        let h = 1e-7;
        let dx = D.distort(NormalizedPoint::new(p.x + h, p.y));
        let dy = D.distort(NormalizedPoint::new(p.x, p.y + h));
        let q = D.distort(p);
        let fd = Matrix2::new((dx.x - q.x) / h, (dy.x - q.x) / h, (dx.y - q.y) / h, (dy.y - q.y) / h);
        assert!((j - fd).amax() < 1e-5, "{j} vs {fd}");
    }

    #[test]
    fn opencv_order_and_bad_input() {
        let d = Distortion::from_opencv(&[0.1, 0.2, 0.3, 0.4, 0.5]).unwrap();
        assert_eq!((d.k1, d.k2, d.p1, d.p2, d.k3), (0.1, 0.2, 0.3, 0.4, 0.5));
        assert_eq!(d.to_opencv(), [0.1, 0.2, 0.3, 0.4, 0.5]);
        assert_eq!(Distortion::from_opencv(&[0.1]), Err(DistortionError::TooFew(1)));
        assert_eq!(Distortion::from_opencv(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0]), Err(DistortionError::NotPlumbBob));
        assert!(matches!(Distortion::from_opencv(&[f64::NAN, 0.0, 0.0, 0.0]), Err(DistortionError::NonFinite(_))));
    }
}
