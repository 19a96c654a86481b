//! Seeded outlines for studying which shapes `learn` can learn: a pure
//! function of a seed and a [`Spec`], drawing from
//! [`moment_servo_core::rng::SplitMix64`], so that seed and spec give the same
//! polygon byte for byte on every machine.
//!
//! The construction ([`outline`]):
//!
//! 1. A star-shaped polygon about the origin: `n` angles, one in each of `n`
//!    equal sectors of the full turn (jittered within its middle half), so
//!    they increase strictly, and a radius `r(theta) > 0` at each. A polygon
//!    whose vertices have strictly increasing angles about a point and
//!    positive radii is simple. Centrally symmetric: the angles and radii of
//!    the first half only, over half a turn, and the second half their mirror
//!    through the centre (vertex `k + n/2` is minus vertex `k`).
//! 2. The radius: convex outlines take `r = 1 + a cos(theta - phi)` (a
//!    limaçon, convex for `a <= 1/2`; drawn `a` in [0.1, 0.4]), or, centrally
//!    symmetric, `r = 1 + b cos 2(theta - phi)` (convex for `b < 0.2`; drawn
//!    in [0, 0.15]); points on a convex curve span a convex polygon. Concave
//!    outlines multiply that by 1 - d exp(-(delta / w)^2) for two or three
//!    dents, each centred on a drawn vertex (depth d in [0.5, 0.7], width w
//!    in [0.15, 0.35] rad, delta the angle to the dent's centre), so that
//!    vertex is a reflex one.
//! 3. Moved so its centroid is the origin, turned so its major axis is x,
//!    then stretched along x by `s = sqrt(E mu02 / mu20)`: a stretch along a
//!    principal axis keeps mu11 zero and multiplies mu20 / mu02 by s^2, so
//!    the principal second-moment ratio lambda1 / lambda2 is exactly the
//!    requested elongation `E` (what `learn` reports as the elongation). An
//!    affine map keeps the polygon simple, convex if it was, and centrally
//!    symmetric if it was.
//! 4. Turned by a drawn angle in (-90, 90] degrees and scaled so that its
//!    farthest vertex is [`Spec::radius_m`] from the centroid.

use moment_servo_core::rng::SplitMix64;
use std::f64::consts::{PI, TAU};

/// What [`outline`] makes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    /// Vertices, 8 to 60; even when centrally symmetric.
    pub vertices: usize,
    /// lambda1 / lambda2 of the principal second moments, 1 to 10.
    pub elongation: f64,
    /// With dents (concave parts); otherwise convex.
    pub concave: bool,
    /// Its own image under a half turn about its centroid.
    pub symmetric: bool,
    /// The farthest vertex from the centroid, metres.
    pub radius_m: f64,
}

/// The range of [`Spec::vertices`].
pub const VERTICES: (usize, usize) = (8, 60);
/// The range of [`Spec::elongation`].
pub const ELONGATION: (f64, f64) = (1.0, 10.0);
/// The default [`Spec::radius_m`]: the farthest vertex 12 mm from the centre,
/// which at the default Z_d = 0.1 m stays in the JAI's image over the whole
/// +-40 degree grid and its +-52 degree widening (the whale reaches 11 mm).
pub const RADIUS_M: f64 = 0.012;

impl Spec {
    /// The spec of a seed in a study: centrally symmetric when the seed is a
    /// multiple of 3, concave when it is even, the vertex count uniform in
    /// 8..=60 (rounded up to even when symmetric) and the elongation
    /// log-uniform in [1, 10], both drawn from the seed (a stream apart from
    /// the one [`outline`] draws from).
    pub fn of_seed(seed: u64) -> Self {
        let mut rng = SplitMix64::new(seed ^ 0x5EED_5BEC_0F0A_11E5);
        let symmetric = seed.is_multiple_of(3);
        let span = (VERTICES.1 - VERTICES.0 + 1) as u64;
        let mut vertices = VERTICES.0 + (rng.next_u64() % span) as usize;
        if symmetric && vertices % 2 == 1 {
            vertices = if vertices == VERTICES.1 { vertices - 1 } else { vertices + 1 };
        }
        let elongation = ELONGATION.1.powf(rng.next_f64());
        Self { vertices, elongation, concave: seed.is_multiple_of(2), symmetric, radius_m: RADIUS_M }
    }

    /// Why the spec cannot be made, if it cannot.
    pub fn check(&self) -> Result<(), SpecError> {
        if !(VERTICES.0..=VERTICES.1).contains(&self.vertices) {
            return Err(SpecError::Vertices(self.vertices));
        }
        if self.symmetric && self.vertices % 2 == 1 {
            return Err(SpecError::OddSymmetric(self.vertices));
        }
        if !(self.elongation >= ELONGATION.0 && self.elongation <= ELONGATION.1) {
            return Err(SpecError::Elongation(self.elongation));
        }
        if !(self.radius_m > 0.0 && self.radius_m.is_finite()) {
            return Err(SpecError::Radius(self.radius_m));
        }
        Ok(())
    }
}

/// A [`Spec`] the generator cannot make.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    #[error("{0} vertices; the generator makes {lo} to {hi}", lo = VERTICES.0, hi = VERTICES.1)]
    Vertices(usize),
    #[error("{0} vertices: a centrally symmetric outline has an even number")]
    OddSymmetric(usize),
    #[error("elongation {0}; the generator makes {lo} to {hi}", lo = ELONGATION.0, hi = ELONGATION.1)]
    Elongation(f64),
    #[error("radius {0} m; it must be positive")]
    Radius(f64),
}

/// Central moments (area, mu20, mu11, mu02) and the centroid of a simple
/// polygon (Green's theorem; either orientation).
fn second_moments(p: &[[f64; 2]]) -> ([f64; 2], f64, f64, f64) {
    let (mut a, mut cx, mut cy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..p.len() {
        let [x0, y0] = p[k];
        let [x1, y1] = p[(k + 1) % p.len()];
        let c = x0 * y1 - x1 * y0;
        a += c / 2.0;
        cx += (x0 + x1) * c / 6.0;
        cy += (y0 + y1) * c / 6.0;
        sxx += (x0 * x0 + x0 * x1 + x1 * x1) * c / 12.0;
        syy += (y0 * y0 + y0 * y1 + y1 * y1) * c / 12.0;
        sxy += (x0 * y1 + 2.0 * x0 * y0 + 2.0 * x1 * y1 + x1 * y0) * c / 24.0;
    }
    let (gx, gy) = (cx / a, cy / a);
    let s = a.signum();
    ([gx, gy], s * (sxx - a * gx * gx), s * (sxy - a * gx * gy), s * (syy - a * gy * gy))
}

fn map(p: &mut [[f64; 2]], f: impl Fn([f64; 2]) -> [f64; 2]) {
    for v in p.iter_mut() {
        *v = f(*v);
    }
}

fn turn(p: &mut [[f64; 2]], angle: f64) {
    let (s, c) = angle.sin_cos();
    map(p, |[x, y]| [c * x - s * y, s * x + c * y]);
}

/// The outline of `seed` and `spec` (see the module doc), in metres, its
/// centroid at the origin, counter-clockwise.
///
/// # Panics
///
/// When [`Spec::check`] refuses the spec.
pub fn outline(seed: u64, spec: &Spec) -> Vec<[f64; 2]> {
    if let Err(why) = spec.check() {
        panic!("outline: {why}");
    }
    let mut rng = SplitMix64::new(seed);
    let n = spec.vertices;
    let drawn = if spec.symmetric { n / 2 } else { n };
    let sweep = if spec.symmetric { PI } else { TAU };
    let phi = rng.uniform(0.0, TAU);
    let amp = if spec.symmetric { rng.uniform(0.0, 0.15) } else { rng.uniform(0.1, 0.4) };
    let thetas: Vec<f64> = (0..drawn).map(|k| (k as f64 + 0.25 + 0.5 * rng.next_f64()) * sweep / drawn as f64).collect();
    let dents: Vec<(f64, f64, f64)> = if spec.concave {
        let k = 2 + (rng.next_u64() % 2) as usize;
        (0..k).map(|_| (thetas[(rng.next_u64() % drawn as u64) as usize], rng.uniform(0.5, 0.7), rng.uniform(0.15, 0.35))).collect()
    } else {
        Vec::new()
    };
    let mut p: Vec<[f64; 2]> = thetas
        .iter()
        .map(|&theta| {
            let mut r = if spec.symmetric { 1.0 + amp * (2.0 * (theta - phi)).cos() } else { 1.0 + amp * (theta - phi).cos() };
            for &(at, depth, width) in &dents {
                // The angle to the dent's centre, on the circle of the sweep.
                let d = (theta - at + sweep / 2.0).rem_euclid(sweep) - sweep / 2.0;
                r *= 1.0 - depth * (-(d / width).powi(2)).exp();
            }
            [r * theta.cos(), r * theta.sin()]
        })
        .collect();
    if spec.symmetric {
        let mirrored: Vec<[f64; 2]> = p.iter().map(|&[x, y]| [-x, -y]).collect();
        p.extend(mirrored);
    }
    let (g, _, _, _) = second_moments(&p);
    map(&mut p, |[x, y]| [x - g[0], y - g[1]]);
    let (_, m20, m11, m02) = second_moments(&p);
    turn(&mut p, -0.5 * f64::atan2(2.0 * m11, m20 - m02));
    let (_, m20, _, m02) = second_moments(&p);
    let s = (spec.elongation * m02 / m20).sqrt();
    map(&mut p, |[x, y]| [s * x, y]);
    turn(&mut p, rng.uniform(-PI / 2.0, PI / 2.0));
    let far = p.iter().map(|v| v[0].hypot(v[1])).fold(0.0, f64::max);
    let k = spec.radius_m / far;
    map(&mut p, |[x, y]| [k * x, k * y]);
    p
}

/// The outline as a polygon file (`moment_servo_core::polyfile`): two
/// comment lines saying what it is, then one vertex `x y` a line.
pub fn to_poly(seed: u64, spec: &Spec, points: &[[f64; 2]]) -> String {
    let mut s = format!(
        "# generated outline, seed {seed}: {} vertices, elongation {:.3}, {}, {}\n# metres, one vertex `x y` a line\n",
        spec.vertices,
        spec.elongation,
        if spec.concave { "concave" } else { "convex" },
        if spec.symmetric { "centrally symmetric" } else { "no central symmetry" },
    );
    for [x, y] in points {
        s.push_str(&format!("{x:.9e} {y:.9e}\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::Outline;

    fn specs() -> Vec<(u64, Spec)> {
        let mut v: Vec<(u64, Spec)> = (1..=40).map(|s| (s, Spec::of_seed(s))).collect();
        for (k, &(n, e)) in [(8, 1.0), (60, 10.0), (9, 3.0), (31, 1.5), (60, 1.0), (8, 10.0)].iter().enumerate() {
            for (concave, symmetric) in [(false, false), (true, false), (false, true), (true, true)] {
                let n = if symmetric && n % 2 == 1 { n + 1 } else { n };
                v.push((100 + k as u64, Spec { vertices: n, elongation: e, concave, symmetric, radius_m: RADIUS_M }));
            }
        }
        v
    }

    fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    }

    #[test]
    fn same_seed_same_outline_other_seed_other() {
        let spec = Spec::of_seed(7);
        assert_eq!(Spec::of_seed(7), spec);
        assert_eq!(outline(7, &spec), outline(7, &spec));
        assert_ne!(outline(7, &spec), outline(8, &spec));
        assert_eq!(to_poly(7, &spec, &outline(7, &spec)), to_poly(7, &spec, &outline(7, &spec)));
    }

    #[test]
    fn outlines_are_simple_and_meet_their_spec() {
        for (seed, spec) in specs() {
            let p = outline(seed, &spec);
            assert_eq!(p.len(), spec.vertices, "seed {seed} {spec:?}");
            let o = Outline::parse(&to_poly(seed, &spec, &p), "gen.poly", "gen").expect("parses");
            o.check_shape().unwrap_or_else(|e| panic!("seed {seed} {spec:?}: {e}"));
            let (g, m20, m11, m02) = second_moments(&p);
            assert!(g[0].abs() < 1e-12 && g[1].abs() < 1e-12, "centroid {g:?}");
            let d = ((m20 - m02).powi(2) + 4.0 * m11 * m11).sqrt();
            let elongation = (m20 + m02 + d) / (m20 + m02 - d);
            assert!((elongation - spec.elongation).abs() < 1e-6 * spec.elongation, "seed {seed}: {elongation} for {spec:?}");
            let far = p.iter().map(|v| v[0].hypot(v[1])).fold(0.0, f64::max);
            assert!((far - spec.radius_m).abs() < 1e-12);
            let target = o.target().expect("target");
            assert_eq!(target.is_centrally_symmetric(), spec.symmetric, "seed {seed} {spec:?}");
            let n = p.len();
            let turns: Vec<f64> = (0..n).map(|k| cross(p[k], p[(k + 1) % n], p[(k + 2) % n])).collect();
            if spec.concave {
                assert!(turns.iter().any(|&t| t < 0.0), "seed {seed}: no concave vertex in {spec:?}");
            } else {
                assert!(turns.iter().all(|&t| t > 0.0), "seed {seed}: not convex, {spec:?}");
            }
        }
    }

    #[test]
    fn seeds_span_the_ranges() {
        let s: Vec<Spec> = (1..=20).map(Spec::of_seed).collect();
        for spec in &s {
            spec.check().expect("valid");
        }
        assert!(s.iter().any(|x| x.symmetric) && s.iter().any(|x| !x.symmetric));
        assert!(s.iter().any(|x| x.concave) && s.iter().any(|x| !x.concave));
        assert!(s.iter().any(|x| x.elongation < 2.0) && s.iter().any(|x| x.elongation > 5.0));
        assert!(s.iter().any(|x| x.vertices < 20) && s.iter().any(|x| x.vertices > 45));
    }

    #[test]
    fn refuses_specs_out_of_range() {
        let ok = Spec::of_seed(1);
        assert!(Spec { vertices: 7, ..ok }.check().is_err());
        assert!(Spec { vertices: 61, ..ok }.check().is_err());
        assert!(Spec { elongation: 0.5, ..ok }.check().is_err());
        assert!(Spec { elongation: 11.0, ..ok }.check().is_err());
        assert!(Spec { vertices: 9, symmetric: true, ..ok }.check().is_err());
    }
}
