//! The orientation alpha of a region.

use super::CentralMoments;
use thiserror::Error;

/// Below this eccentricity e = sqrt((mu20 - mu02)^2 + 4 mu11^2) / (mu20 + mu02)
/// the principal axes are taken as undefined. e is 0 for a disc or any shape
/// with 3-fold or higher rotational symmetry, and (λ1 - λ2)/(λ1 + λ2) of the
/// principal second moments otherwise; at 1e-3, one part in a million of noise
/// in the second moments already moves alpha by about 1e-3 rad.
pub const ALPHA_MIN_ECCENTRICITY: f64 = 1e-3;

/// The orientation of the principal axis, or why it has none.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Alpha {
    /// The principal axes are (numerically) undefined: docs/paper.md, "The star is stretched".
    #[error("alpha is ill-defined: eccentricity {eccentricity:.3e} < {min:.0e} (disc-like or k-fold symmetric shape)")]
    IllDefined { eccentricity: f64, min: f64 },
}

impl CentralMoments {
    /// Eccentricity e = sqrt((mu20 - mu02)^2 + 4 mu11^2) / (mu20 + mu02), in [0, 1].
    pub fn eccentricity(&self) -> f64 {
        let (m20, m02, m11) = (self.mu(2, 0), self.mu(0, 2), self.mu(1, 1));
        ((m20 - m02).powi(2) + 4.0 * m11 * m11).sqrt() / (m20 + m02)
    }

    /// alpha = 1/2 atan2(2 mu11, mu20 - mu02), in (-pi/2, pi/2] (Chaumette 2004,
    /// eq. 25): the angle from the x axis to the principal axis of largest
    /// second moment.
    ///
    /// Returns [`Alpha::IllDefined`] when the eccentricity is below
    /// [`ALPHA_MIN_ECCENTRICITY`], instead of an angle made of noise.
    pub fn alpha(&self) -> Result<f64, Alpha> {
        self.alpha_with_min_eccentricity(ALPHA_MIN_ECCENTRICITY)
    }

    /// As [`CentralMoments::alpha`], with the eccentricity threshold given.
    pub fn alpha_with_min_eccentricity(&self, min: f64) -> Result<f64, Alpha> {
        let e = self.eccentricity();
        if !(e >= min) {
            return Err(Alpha::IllDefined { eccentricity: e, min });
        }
        Ok(0.5 * f64::atan2(2.0 * self.mu(1, 1), self.mu(2, 0) - self.mu(0, 2)))
    }
}

#[cfg(test)]
mod tests {
    use crate::camera::NormalizedPoint;
    use crate::moments::CentralMoments;

    fn ellipse(a: f64, b: f64, theta: f64, n: usize) -> Vec<NormalizedPoint> {
        (0..n)
            .map(|k| {
                let t = k as f64 / n as f64 * std::f64::consts::TAU;
                let (x, y) = (a * t.cos(), b * t.sin());
                NormalizedPoint::new(x * theta.cos() - y * theta.sin(), x * theta.sin() + y * theta.cos())
            })
            .collect()
    }

    #[test]
    fn alpha_is_the_major_axis_angle() {
        for deg in [-80.0f64, -30.0, 0.0, 10.0, 45.0, 89.0] {
            let th = deg.to_radians();
            let mu = CentralMoments::from_polygon(&ellipse(0.1, 0.05, th, 64), 2).unwrap();
            assert!((mu.alpha().unwrap() - th).abs() < 1e-12, "{deg}");
        }
    }

    #[test]
    fn alpha_of_a_regular_polygon_is_ill_defined() {
        let mu = CentralMoments::from_polygon(&ellipse(0.1, 0.1, 0.3, 5), 2).unwrap();
        assert!(mu.eccentricity() < 1e-12);
        assert!(mu.alpha().is_err());
    }
}
