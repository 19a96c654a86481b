//! The plane of a planar object, seen from the camera.

use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

/// The object plane in the camera frame, as 1/Z = A x + B y + C for the point
/// of normalized image coordinates (x, y) (Chaumette 2004, eq. 9). Units: 1/m.
///
/// A plane n · P = d (n unit normal in the camera frame, d > 0 its distance)
/// has A = n_x/d, B = n_y/d, C = n_z/d. A fronto-parallel plane at depth Z is
/// A = B = 0, C = 1/Z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl Plane {
    pub const fn new(a: f64, b: f64, c: f64) -> Self {
        Self { a, b, c }
    }

    /// Fronto-parallel at depth `z_m` metres: A = B = 0, C = 1/Z.
    pub fn fronto_parallel(z_m: f64) -> Self {
        Self { a: 0.0, b: 0.0, c: 1.0 / z_m }
    }

    /// The plane n · P = d in the camera frame.
    pub fn from_normal_distance(n: Unit<Vector3<f64>>, d_m: f64) -> Self {
        Self { a: n.x / d_m, b: n.y / d_m, c: n.z / d_m }
    }

    /// 1/Z at the normalized image point (x, y).
    #[inline]
    pub fn inverse_depth(&self, x: f64, y: f64) -> f64 {
        self.a * x + self.b * y + self.c
    }

    /// All three coefficients finite.
    pub fn is_finite(&self) -> bool {
        self.a.is_finite() && self.b.is_finite() && self.c.is_finite()
    }
}

impl Default for Plane {
    /// A = B = 0, C = 1: fronto-parallel at 1 m (the `inspect` default).
    fn default() -> Self {
        Self::new(0.0, 0.0, 1.0)
    }
}
