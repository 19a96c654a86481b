//! Property tests: the invariants I_k do not change when the polygon turns about
//! the origin, and the ratios c_k do not change under 2D rotation, translation
//! and scale, to 1e-9 relative, on random non-degenerate polygons.

use moment_servo_core::camera::NormalizedPoint;
use moment_servo_core::moments::{CentralMoments, Invariants};
use proptest::prelude::*;

/// (total order, degree) of each I_k, for its natural scale s_order^degree.
const ORDER_DEGREE: [(usize, i32); 15] =
    [(2, 2), (2, 2), (3, 2), (3, 2), (3, 4), (3, 4), (3, 4), (3, 4), (3, 4), (4, 2), (4, 2), (4, 2), (5, 2), (5, 2), (5, 2)];
/// c_k = I_num / I_den.
const RATIOS: [(usize, usize); 10] = [(1, 2), (3, 4), (5, 6), (7, 6), (8, 6), (9, 6), (11, 10), (12, 10), (13, 15), (14, 15)];

/// A star-shaped simple polygon: sorted jittered angles, radii in [0.4, 1] r.
fn polygon() -> impl Strategy<Value = Vec<NormalizedPoint>> {
    (5usize..14).prop_flat_map(|n| {
        (proptest::collection::vec((-0.35f64..0.35, 0.4f64..1.0), n), 0.01f64..0.1, -0.2f64..0.2, -0.2f64..0.2, 0.5f64..1.5).prop_map(
            move |(jr, r, cx, cy, stretch)| {
                jr.iter()
                    .enumerate()
                    .map(|(k, &(j, rho))| {
                        let t = (k as f64 + j) / n as f64 * std::f64::consts::TAU;
                        NormalizedPoint::new(cx + r * rho * t.cos(), cy + stretch * r * rho * t.sin())
                    })
                    .collect()
            },
        )
    })
}

fn transform(p: &[NormalizedPoint], theta: f64, s: f64, tx: f64, ty: f64) -> Vec<NormalizedPoint> {
    let (c, si) = (theta.cos(), theta.sin());
    p.iter().map(|q| NormalizedPoint::new(s * (c * q.x - si * q.y) + tx, s * (si * q.x + c * q.y) + ty)).collect()
}

/// The natural scale of each I_k: (a r^n)^degree, r = sqrt((mu20 + mu02)/a) the
/// shape's radius of gyration, the size of the rounding error of any mu_ij.
fn scales(mu: &CentralMoments) -> [f64; 15] {
    let r = ((mu.mu(2, 0) + mu.mu(0, 2)) / mu.area()).sqrt();
    let s = |n: usize| mu.area() * r.powi(n as i32);
    ORDER_DEGREE.map(|(n, d)| s(n).powi(d))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn invariants_do_not_change_under_rotation_about_the_origin(p in polygon(), theta in -3.2f64..3.2) {
        let a = CentralMoments::from_polygon(&p, 5).unwrap();
        let b = CentralMoments::from_polygon(&transform(&p, theta, 1.0, 0.0, 0.0), 5).unwrap();
        let (ia, ib) = (Invariants::from_central(&a).unwrap(), Invariants::from_central(&b).unwrap());
        for (k, s) in scales(&a).iter().enumerate() {
            let err = (ia.i[k] - ib.i[k]).abs() / s;
            prop_assert!(err < 1e-9, "I{} changed by {:.2e} of its scale", k + 1, err);
        }
    }

    #[test]
    fn ratios_do_not_change_under_rotation_translation_and_scale(
        p in polygon(), theta in -3.2f64..3.2, s in 0.2f64..5.0, tx in -0.3f64..0.3, ty in -0.3f64..0.3,
    ) {
        let a = CentralMoments::from_polygon(&p, 5).unwrap();
        let b = CentralMoments::from_polygon(&transform(&p, theta, s, tx, ty), 5).unwrap();
        let ia = Invariants::from_central(&a).unwrap();
        let (ca, cb) = (ia.c(), Invariants::from_central(&b).unwrap().c());
        let sc = scales(&a);
        for (k, &(num, den)) in RATIOS.iter().enumerate() {
            // The ratio's first-order sensitivity to errors of its two invariants at
            // their natural scales: (s_num + |c| s_den) / |I_den|. It grows where
            // I_den is small by accident (near-symmetric shapes), as it must.
            let scale = (sc[num - 1] + ca[k].abs() * sc[den - 1]) / ia.i[den - 1].abs();
            let err = (ca[k] - cb[k]).abs() / scale;
            prop_assert!(err < 1e-9, "c{} changed by {:.2e} relative", k + 1, err);
        }
    }
}

/// ViSP issue 661 asked whether I11's mu22 term is -3(mu40 + mu04) mu22 (ViSP's
/// code, ours) or (3 mu40 - 3 mu04) mu22 (as printed). Only the first is an
/// invariant: a 90-degree turn swaps mu40 and mu04 and changes the second.
#[test]
fn i11_sign_is_decided_by_rotation_invariance() {
    let p: Vec<NormalizedPoint> = (0..9)
        .map(|k| {
            let t = k as f64 / 9.0 * std::f64::consts::TAU;
            let r = 0.05 * (1.0 + 0.3 * (2.0 * t).cos() + 0.2 * (3.0 * t + 0.5).sin());
            NormalizedPoint::new(r * t.cos(), 0.7 * r * t.sin())
        })
        .collect();
    let printed = |mu: &CentralMoments| {
        let m = |i, j| mu.mu(i, j);
        3.0 * m(1, 3).powi(2) + 2.0 * m(3, 1) * m(1, 3) + (3.0 * m(4, 0) - 3.0 * m(0, 4)) * m(2, 2) - 2.0 * m(4, 0) * m(0, 4)
            + 3.0 * m(3, 1).powi(2)
    };
    let a = CentralMoments::from_polygon(&p, 5).unwrap();
    let b = CentralMoments::from_polygon(&transform(&p, std::f64::consts::FRAC_PI_2, 1.0, 0.0, 0.0), 5).unwrap();
    let (ia, ib) = (Invariants::from_central(&a).unwrap().i[10], Invariants::from_central(&b).unwrap().i[10]);
    assert!((ia - ib).abs() < 1e-12 * ia.abs());
    let (pa, pb) = (printed(&a), printed(&b));
    assert!((pa - pb).abs() > 1e-3 * pa.abs(), "the printed variant would be invariant too: {pa} {pb}");
}
