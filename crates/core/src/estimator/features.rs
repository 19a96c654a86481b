//! The inputs a tilt network can be fed, each computed from the central
//! moments of one image and named as in the grid CSV and the network file.
//!
//! - `c1`..`c10`: the Tahri-Chaumette ratios (the paper's eq. 21, c3 = I5/I6),
//!   invariant to image translation, rotation and scale.
//! - `paIJ` (2 <= I + J <= 5): the central moments in the principal-axis
//!   frame, scale-normalized: eta'_ij = mu'_ij / a^((i+j)/2 + 1), where mu'
//!   are the moments in the frame turned by alpha = 1/2 atan2(2 mu11,
//!   mu20 - mu02), alpha in (-pi/2, pi/2] (Chaumette 2004, eq. 25):
//!
//!   mu'_pq = Σ_r Σ_s C(p, r) C(q, s) cos^(r + q - s) alpha sin^(p - r + s) alpha (-1)^s mu_(r+s, p+q-r-s).
//!
//!   Invariant to translation and scale, and to image rotation as long as the
//!   principal axis stays within +-90 degrees of the image x axis: choosing
//!   alpha in (-pi/2, pi/2] fixes the sign of the odd moments, which is what
//!   tells (beta, gamma) from (-beta, -gamma) for a centrally symmetric target
//!   (docs/explanation/paper.md, "Rotation invariants cannot read the star"; every rotation invariant is blind to it).
//! - `pdIJ` (I + J = 3 or 5): `paIJ` with the perspective cue scaled back to
//!   the training depth: eta'_ij (a_d / a)^(1/2),
//!   where a_d is the area of the fronto-parallel view at Z_d (from the
//!   network's provenance). The odd moments of a tilted plane's image are, to
//!   first order, the perspective term, proportional to the target's angular
//!   size L/Z; (a_d / a)^(1/2) = (Z / Z_d) (a_d,00 / a_d,βγ)^(1/2) (area as 1/Z^2,
//!   docs/explanation/paper.md, "Eq. 23 is inverted") cancels the 1/Z, and the tilt factor is the same on
//!   the grid and off it, so a network trained at Z_d alone reads other
//!   depths to first order in L/Z. Exact to that order only for a centrally
//!   symmetric target, whose odd moments are all perspective; a target with
//!   odd moments of its own (the whale) has them scaled too, wrongly.
//! - `sa`: (a / a_d)^(1/2), the image's size relative to the desired view:
//!   about (Z_d / Z) (a_βγ / a_00)^(1/2), the cue that lets a network trained
//!   on several depths tell how strong the perspective is.

use crate::moments::{ALPHA_MIN_ECCENTRICITY, CentralMoments, Invariants};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// Why a feature cannot be computed or named.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FeatureError {
    #[error("unknown input `{0}`: expected c1..c10, paIJ with 2 <= I + J <= 5 (e.g. pa30), pdIJ with I + J = 3 or 5, or sa")]
    Unknown(String),
    #[error("input `{name}` is not finite ({value}) for this image: {why}")]
    NotFinite { name: String, value: f64, why: &'static str },
    #[error("the principal axes are undefined (eccentricity {eccentricity:.2e} < {min:.0e}): pa inputs need an elongated image")]
    NoPrincipalAxis { eccentricity: f64, min: f64 },
    #[error("central moments of order {needed} are needed, only {have} given")]
    OrderTooLow { needed: usize, have: usize },
    #[error("input `{0}` needs the desired area a_d, and none is known")]
    NoDesiredArea(String),
}

/// What some features need besides the image: the desired view's area a_d
/// in normalized units (for `pdIJ`). NaN when unknown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context {
    pub desired_area: f64,
}

impl Context {
    pub const NONE: Context = Context { desired_area: f64::NAN };
}

/// One network input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Feature {
    /// c_k, k in 1..=10.
    C(u8),
    /// eta'_ij in the principal-axis frame.
    Pa(u8, u8),
    /// eta'_ij, odd orders scaled by (a_d / a)^(1/2).
    Pd(u8, u8),
    /// (a / a_d)^(1/2).
    Sa,
}

impl Feature {
    /// The paper's inputs: c1, c2, c3, c4.
    pub fn paper() -> Vec<Feature> {
        (1..=4).map(Feature::C).collect()
    }

    /// Our inputs for centrally symmetric and other targets: the second- and
    /// third-order principal-axis moments pa20, pa02, pa30, pa21, pa12, pa03.
    pub fn principal() -> Vec<Feature> {
        [(2, 0), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)].iter().map(|&(i, j)| Feature::Pa(i, j)).collect()
    }

    /// Our depth-aware inputs: pa20, pa02, pd30, pd21, pd12, pd03.
    pub fn depth_normalized() -> Vec<Feature> {
        let mut v = vec![Feature::Pa(2, 0), Feature::Pa(0, 2)];
        v.extend([(3, 0), (2, 1), (1, 2), (0, 3)].iter().map(|&(i, j)| Feature::Pd(i, j)));
        v
    }

    /// The moment order the feature needs.
    pub fn order(&self) -> usize {
        match self {
            Feature::C(_) => 5,
            Feature::Pa(i, j) | Feature::Pd(i, j) => (*i + *j) as usize,
            Feature::Sa => 0,
        }
    }

    /// Every feature the grid CSV records, in column order.
    pub fn all() -> Vec<Feature> {
        let mut v: Vec<Feature> = (1..=10).map(Feature::C).collect();
        for n in 2..=5u8 {
            for j in 0..=n {
                let i = n - j;
                if (i, j) != (1, 1) {
                    v.push(Feature::Pa(i, j));
                }
            }
        }
        for n in [3u8, 5] {
            for j in 0..=n {
                v.push(Feature::Pd(n - j, j));
            }
        }
        v.push(Feature::Sa);
        v
    }
}

impl fmt::Display for Feature {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Feature::C(k) => write!(f, "c{k}"),
            Feature::Pa(i, j) => write!(f, "pa{i}{j}"),
            Feature::Pd(i, j) => write!(f, "pd{i}{j}"),
            Feature::Sa => write!(f, "sa"),
        }
    }
}

impl FromStr for Feature {
    type Err = FeatureError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || FeatureError::Unknown(s.to_string());
        if s == "sa" {
            return Ok(Feature::Sa);
        }
        if let Some(k) = s.strip_prefix('c') {
            let k: u8 = k.parse().map_err(|_| bad())?;
            return if (1..=10).contains(&k) && !s.starts_with("c0") { Ok(Feature::C(k)) } else { Err(bad()) };
        }
        for (prefix, make) in [("pa", Feature::Pa as fn(u8, u8) -> Feature), ("pd", Feature::Pd)] {
            if let Some(ij) = s.strip_prefix(prefix) {
                let d: Vec<u8> = ij.bytes().collect();
                if d.len() == 2 && d.iter().all(u8::is_ascii_digit) {
                    let (i, j) = (d[0] - b'0', d[1] - b'0');
                    let odd_ok = prefix == "pa" || (i + j) % 2 == 1;
                    if (2..=5).contains(&(i + j)) && (i, j) != (1, 1) && odd_ok {
                        return Ok(make(i, j));
                    }
                }
            }
        }
        Err(bad())
    }
}

impl TryFrom<String> for Feature {
    type Error = FeatureError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Feature> for String {
    fn from(f: Feature) -> String {
        f.to_string()
    }
}

/// Central moments turned into the principal-axis frame: mu'_pq for
/// p + q <= order, and the angle alpha they were turned by.
#[derive(Debug, Clone)]
pub struct PrincipalMoments {
    pub alpha: f64,
    order: usize,
    /// mu'[p][q], p + q <= order.
    mu: Vec<Vec<f64>>,
    area: f64,
}

impl PrincipalMoments {
    /// See the module doc. Errors when the principal axes are undefined.
    pub fn new(mu: &CentralMoments, order: usize) -> Result<Self, FeatureError> {
        if mu.order() < order.max(2) {
            return Err(FeatureError::OrderTooLow { needed: order.max(2), have: mu.order() });
        }
        let e = mu.eccentricity();
        if !(e >= ALPHA_MIN_ECCENTRICITY) {
            return Err(FeatureError::NoPrincipalAxis { eccentricity: e, min: ALPHA_MIN_ECCENTRICITY });
        }
        let alpha = 0.5 * f64::atan2(2.0 * mu.mu(1, 1), mu.mu(2, 0) - mu.mu(0, 2));
        let (c, s) = (alpha.cos(), alpha.sin());
        // Powers and binomials up to `order`.
        let mut cp = vec![1.0; order + 1];
        let mut sp = vec![1.0; order + 1];
        for e in 1..=order {
            cp[e] = cp[e - 1] * c;
            sp[e] = sp[e - 1] * s;
        }
        let binom = crate::moments::binomials(order);
        let mut out = vec![vec![0.0; order + 1]; order + 1];
        for n in 0..=order {
            for q in 0..=n {
                let p = n - q;
                let mut sum = 0.0;
                for r in 0..=p {
                    for t in 0..=q {
                        // x'^p y'^q = (x c + y s)^p (-x s + y c)^q
                        let coef = binom[p][r] * binom[q][t] * cp[r + q - t] * sp[p - r + t];
                        let sign = if t % 2 == 1 { -1.0 } else { 1.0 };
                        sum += sign * coef * mu.mu(r + t, n - r - t);
                    }
                }
                out[p][q] = sum;
            }
        }
        Ok(Self { alpha, order, mu: out, area: mu.area() })
    }

    /// mu'_pq.
    pub fn mu(&self, p: usize, q: usize) -> f64 {
        assert!(p + q <= self.order);
        self.mu[p][q]
    }

    /// eta'_pq = mu'_pq / a^((p+q)/2 + 1).
    pub fn eta(&self, p: usize, q: usize) -> f64 {
        self.mu(p, q) / self.area.powf((p + q) as f64 / 2.0 + 1.0)
    }
}

/// The features `which` of an image with central moments `mu` (order >= the
/// largest [`Feature::order`]). Errors name the feature that is undefined
/// (0/0 ratio, no principal axis).
pub fn compute(mu: &CentralMoments, which: &[Feature], ctx: &Context) -> Result<Vec<f64>, FeatureError> {
    let need = which.iter().map(Feature::order).max().unwrap_or(0);
    if mu.order() < need {
        return Err(FeatureError::OrderTooLow { needed: need, have: mu.order() });
    }
    let mut c: Option<[f64; 10]> = None;
    let mut pa: Option<PrincipalMoments> = None;
    let mut out = Vec::with_capacity(which.len());
    for f in which {
        let v = match *f {
            Feature::C(k) => {
                let cs = match c {
                    Some(cs) => cs,
                    None => {
                        let cs = Invariants::from_central(mu).map_err(|_| FeatureError::OrderTooLow { needed: 5, have: mu.order() })?.c();
                        c = Some(cs);
                        cs
                    }
                };
                cs[k as usize - 1]
            }
            Feature::Sa => {
                if !(ctx.desired_area > 0.0) {
                    return Err(FeatureError::NoDesiredArea(f.to_string()));
                }
                (mu.area() / ctx.desired_area).sqrt()
            }
            Feature::Pa(i, j) | Feature::Pd(i, j) => {
                if pa.is_none() {
                    let pa_order =
                        which.iter().filter(|f| matches!(f, Feature::Pa(..) | Feature::Pd(..))).map(Feature::order).max().unwrap_or(2);
                    pa = Some(PrincipalMoments::new(mu, pa_order)?);
                }
                let eta = pa.as_ref().expect("set above").eta(i as usize, j as usize);
                if matches!(f, Feature::Pd(..)) && (i + j) % 2 == 1 {
                    if !(ctx.desired_area > 0.0) {
                        return Err(FeatureError::NoDesiredArea(f.to_string()));
                    }
                    eta * (ctx.desired_area / mu.area()).sqrt()
                } else {
                    eta
                }
            }
        };
        if !v.is_finite() {
            return Err(FeatureError::NotFinite {
                name: f.to_string(),
                value: v,
                why: "a ratio of invariants that are both zero (e.g. c2..c4 of a centrally symmetric target seen fronto-parallel)",
            });
        }
        out.push(v);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::NormalizedPoint;

    fn blob(theta: f64) -> Vec<NormalizedPoint> {
        (0..23)
            .map(|k| {
                let t = k as f64 / 23.0 * std::f64::consts::TAU;
                let r = 0.02 * (1.0 + 0.3 * (3.0 * t).cos() + 0.15 * (2.0 * t + 0.4).sin());
                let (x, y) = (1.5 * r * t.cos(), r * t.sin());
                NormalizedPoint::new(0.05 + x * theta.cos() - y * theta.sin(), -0.02 + x * theta.sin() + y * theta.cos())
            })
            .collect()
    }

    #[test]
    fn names_round_trip() {
        for f in Feature::all() {
            assert_eq!(f.to_string().parse::<Feature>().unwrap(), f);
        }
        for bad in ["c0", "c11", "c01", "pa11x", "pa60", "pa10", "pa11", "pd1", "pd20", "x", ""] {
            assert!(bad.parse::<Feature>().is_err(), "{bad}");
        }
    }

    #[test]
    fn principal_moments_are_rotation_invariant_within_90_degrees() {
        let base = CentralMoments::from_polygon(&blob(0.0), 5).unwrap();
        let f = Feature::all();
        let v0 = compute(&base, &f, &Context { desired_area: 0.01 }).unwrap();
        for th in [-1.2f64, -0.4, 0.3, 1.0] {
            let mu = CentralMoments::from_polygon(&blob(th), 5).unwrap();
            let v = compute(&mu, &f, &Context { desired_area: 0.01 }).unwrap();
            for (k, (a, b)) in v0.iter().zip(&v).enumerate() {
                assert!((a - b).abs() < 1e-9 * (1.0 + a.abs()), "{} at {th}: {a} vs {b}", f[k]);
            }
        }
    }

    #[test]
    fn principal_frame_has_no_cross_moment() {
        let mu = CentralMoments::from_polygon(&blob(0.7), 5).unwrap();
        let p = PrincipalMoments::new(&mu, 5).unwrap();
        assert!(p.mu(1, 1).abs() < 1e-12 * p.mu(2, 0));
        assert!(p.mu(2, 0) > p.mu(0, 2));
        assert!((p.mu(2, 0) + p.mu(0, 2) - mu.mu(2, 0) - mu.mu(0, 2)).abs() < 1e-12 * p.mu(2, 0));
    }

    /// Turning the image by 180 degrees flips every odd principal moment: the
    /// information the sign of the tilt rests on.
    #[test]
    fn half_turn_flips_odd_moments_only_when_alpha_wraps() {
        let a = CentralMoments::from_polygon(&blob(1.2), 5).unwrap();
        let b = CentralMoments::from_polygon(&blob(1.2 + std::f64::consts::PI), 5).unwrap();
        let (pa, pb) = (PrincipalMoments::new(&a, 5).unwrap(), PrincipalMoments::new(&b, 5).unwrap());
        // Same axis, same alpha: the image turned by pi is a different image in
        // this frame, its odd moments negated.
        assert!((pa.alpha - pb.alpha).abs() < 1e-12);
        assert!((pa.eta(3, 0) + pb.eta(3, 0)).abs() < 1e-9 * pa.eta(3, 0).abs());
        assert!((pa.eta(2, 2) - pb.eta(2, 2)).abs() < 1e-9 * pa.eta(2, 2).abs());
    }
}
