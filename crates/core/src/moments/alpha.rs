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
    /// The principal axes are (numerically) undefined: docs/explanation/paper.md, "The star is stretched".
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

/// The reference that lifts alpha from a half turn to a full one: which odd
/// moment of the principal frame carries the sign (0: mu30', 1: mu03') and
/// that sign at the reference view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FullTurnReference {
    pub moment: usize,
    pub sign: f64,
}

impl CentralMoments {
    /// The third-order moments mu30', mu03' in the principal frame, the
    /// frame turned by alpha (x' = x cos alpha + y sin alpha,
    /// y' = -x sin alpha + y cos alpha, about the centroid):
    ///
    /// ```text
    /// mu30' = c^3 mu30 + 3 c^2 s mu21 + 3 c s^2 mu12 + s^3 mu03
    /// mu03' = -s^3 mu30 + 3 s^2 c mu21 - 3 s c^2 mu12 + c^3 mu03
    /// ```
    ///
    /// with c = cos alpha, s = sin alpha. Turning the region by pi about its
    /// centroid changes both signs and leaves alpha (mod pi) as it was.
    pub fn principal_odd_moments(&self, alpha: f64) -> (f64, f64) {
        let (c, s) = (alpha.cos(), alpha.sin());
        let (m30, m21, m12, m03) = (self.mu(3, 0), self.mu(2, 1), self.mu(1, 2), self.mu(0, 3));
        (
            c * c * c * m30 + 3.0 * c * c * s * m21 + 3.0 * c * s * s * m12 + s * s * s * m03,
            -s * s * s * m30 + 3.0 * s * s * c * m21 - 3.0 * s * c * c * m12 + c * c * c * m03,
        )
    }

    /// The reference of [`CentralMoments::alpha_full_turn`] at this view: the
    /// principal-frame odd moment of the larger magnitude, and its sign.
    pub fn full_turn_reference(&self) -> Result<FullTurnReference, Alpha> {
        let (p30, p03) = self.principal_odd_moments(self.alpha()?);
        let moment = if p30.abs() >= p03.abs() { 0 } else { 1 };
        let v = if moment == 0 { p30 } else { p03 };
        Ok(FullTurnReference { moment, sign: v.signum() })
    }

    /// alpha over a full turn, in (-pi, pi]: alpha (mod pi), plus pi when the
    /// reference's odd moment in the principal frame has the other sign than
    /// at the reference view (as ViSP's vpMomentAlpha in its relative mode
    /// tells alpha from alpha + pi with the reference's third-order moments).
    /// The interaction row is alpha's: the lift adds a constant. Meaningless
    /// for a centrally symmetric region, whose odd moments vanish.
    pub fn alpha_full_turn(&self, reference: &FullTurnReference) -> Result<f64, Alpha> {
        let alpha = self.alpha()?;
        let (p30, p03) = self.principal_odd_moments(alpha);
        let v = if reference.moment == 0 { p30 } else { p03 };
        Ok(if v * reference.sign < 0.0 {
            if alpha > 0.0 { alpha - std::f64::consts::PI } else { alpha + std::f64::consts::PI }
        } else {
            alpha
        })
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

    /// A region turned by pi, pi/2 + 0.3 and -2.5 about its centroid: the
    /// full-turn alpha follows the turn, where alpha (mod pi) cannot.
    #[test]
    fn full_turn_alpha_tells_a_half_turn() {
        use super::FullTurnReference;
        let base = [(0.03, 0.0), (-0.01, 0.008), (-0.02, 0.0), (-0.01, -0.006)];
        let turned = |t: f64| -> CentralMoments {
            let v: Vec<NormalizedPoint> =
                base.iter().map(|&(x, y)| NormalizedPoint::new(x * t.cos() - y * t.sin(), x * t.sin() + y * t.cos())).collect();
            CentralMoments::from_polygon(&v, 3).unwrap()
        };
        let r: FullTurnReference = turned(0.0).full_turn_reference().unwrap();
        let a0 = turned(0.0).alpha_full_turn(&r).unwrap();
        for t in [std::f64::consts::PI * 0.999, std::f64::consts::FRAC_PI_2 + 0.3, -2.5, 0.4] {
            let a = turned(t).alpha_full_turn(&r).unwrap();
            let d = (a - a0 - t + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            assert!(d.abs() < 1e-9, "turn {t}: full-turn alpha moved by {}", a - a0);
        }
    }
}
