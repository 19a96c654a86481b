//! The test that matters most: every analytic interaction matrix against
//! five-point finite differences of the exact features of a re-projected polygon
//! (the moments, x_g, y_g, a, alpha, I_k, c_k and S_x, S_y, P_x, P_y),
//! for random polygons, planes and poses.

use crate::common;

use common::{Rng, moved, plane_of, project, random_polygon, random_pose};
use moment_servo_core::camera::NormalizedPoint;
use moment_servo_core::moments::interaction::{Row, l_alpha, l_area, l_invariants, l_m, l_mu, l_symmetric, l_xg, l_yg};
use moment_servo_core::moments::{CentralMoments, Invariants, Moments, symmetric_invariants_of};
use moment_servo_core::plane::Plane;

const ORDER: usize = 6;

/// Names and values of every feature, in a fixed order.
fn features(poly: &[NormalizedPoint]) -> Vec<(String, f64)> {
    let m = Moments::from_polygon(poly, ORDER).unwrap();
    let mu = CentralMoments::from_polygon(poly, ORDER).unwrap();
    let mut out = Vec::new();
    for i in 0..=5usize {
        for j in 0..=5 - i {
            out.push((format!("m{i}{j}"), m.m(i, j)));
            if i + j != 1 {
                out.push((format!("mu{i}{j}"), mu.mu(i, j)));
            }
        }
    }
    out.push(("xg".into(), mu.xg()));
    out.push(("yg".into(), mu.yg()));
    out.push(("a".into(), mu.area()));
    out.push(("alpha".into(), mu.alpha().unwrap()));
    let inv = Invariants::from_central(&mu).unwrap();
    for (k, v) in inv.i.iter().enumerate() {
        out.push((format!("I{}", k + 1), *v));
    }
    for (k, v) in inv.c().iter().enumerate() {
        out.push((format!("c{}", k + 1), *v));
    }
    for (name, v) in ["Sx", "Sy", "Px", "Py"].iter().zip(symmetric_invariants_of(&mu).unwrap()) {
        out.push((name.to_string(), v));
    }
    out
}

/// The analytic rows, in the order of [`features`].
fn analytic(poly: &[NormalizedPoint], plane: &Plane) -> Vec<Row> {
    let m = Moments::from_polygon(poly, ORDER).unwrap();
    let mu = CentralMoments::from_polygon(poly, ORDER).unwrap();
    let mut out = Vec::new();
    for i in 0..=5usize {
        for j in 0..=5 - i {
            out.push(l_m(&m, plane, i, j).unwrap());
            if i + j != 1 {
                out.push(l_mu(&mu, plane, i, j).unwrap());
            }
        }
    }
    out.push(l_xg(&mu, plane).unwrap());
    out.push(l_yg(&mu, plane).unwrap());
    out.push(l_area(&mu, plane));
    out.push(l_alpha(&mu, plane).unwrap());
    let (li, lc) = l_invariants(&mu, plane).unwrap();
    out.extend(li);
    out.extend(lc);
    out.extend(l_symmetric(&mu, plane).unwrap());
    out
}

#[test]
fn analytic_interaction_matrices_match_finite_differences() {
    let mut rng = Rng(20261212);
    // Five-point stencil f' = (8(f(h) - f(-h)) - (f(2h) - f(-2h))) / 12h: O(h^4).
    let h = 2e-4;
    let mut worst = (0.0f64, String::new());
    let mut cases = 0;
    while cases < 60 {
        let n = 5 + (rng.next_u64() % 8) as usize;
        let r = rng.uniform(0.01, 0.05);
        let obj = random_polygon(&mut rng, n, r);
        let z = rng.uniform(0.1, 0.6);
        let c_t_o = random_pose(&mut rng, z, 40.0, 0.25);
        let poly = project(&c_t_o, &obj);
        let f0 = features(&poly);
        let alpha = f0.iter().find(|(n, _)| n == "alpha").unwrap().1;
        if alpha.abs() > 1.5 {
            continue; // alpha wraps at ±pi/2: no difference across the cut
        }
        cases += 1;
        let plane = plane_of(&c_t_o);
        let rows = analytic(&poly, &plane);
        assert_eq!(rows.len(), f0.len());
        let mut fd = vec![[0.0; 6]; f0.len()];
        for k in 0..6 {
            // Translations in units of the depth: d/dv scales as 1/Z.
            let step = if k < 3 { h * z } else { h };
            let mut xi = [0.0; 6];
            xi[k] = step / h;
            let f = |s: f64| features(&project(&moved(&c_t_o, &xi, s * h), &obj));
            let (p1, m1, p2, m2) = (f(1.0), f(-1.0), f(2.0), f(-2.0));
            for (n, r) in fd.iter_mut().enumerate() {
                r[k] = (8.0 * (p1[n].1 - m1[n].1) - (p2[n].1 - m2[n].1)) / (12.0 * step);
            }
        }
        for ((name, _), (l, d)) in f0.iter().zip(rows.iter().zip(&fd)) {
            let scale = l.iter().chain(d.iter()).fold(0.0f64, |s, v| s.max(v.abs()));
            let err = (0..6).fold(0.0f64, |s, k| s.max((l[k] - d[k]).abs())) / scale;
            if err > worst.0 {
                worst = (err, format!("{name} case {cases}: analytic {l} fd {d:?}"));
            }
            assert!(err < 1e-6, "L_{name} off by {err:.2e} (relative to the row) in case {cases}:\n analytic {l}\n fd       {d:?}");
        }
    }
    eprintln!("worst relative row error over {cases} cases: {:.2e} ({})", worst.0, worst.1);
}

/// S_x, S_y, P_x, P_y on the centrally symmetric star near its symmetric
/// view, where the third-order moments, and S_x, S_y, pass through zero.
#[test]
fn symmetric_invariants_rows_match_finite_differences_on_the_star() {
    use moment_servo_core::target::Target;
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
    let star = Target::star().unwrap();
    let obj: Vec<Point3<f64>> = star.polygon().unwrap().iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    let h = 2e-4;
    for (tilt_deg, roll) in [(0.5f64, 0.3f64), (3.0, -1.0), (15.0, 2.0)] {
        let z = 0.12;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt_deg.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
        let c_t_o = Isometry3::from_parts(Translation3::new(0.004, -0.003, z), rot);
        let plane = plane_of(&c_t_o);
        let mu = CentralMoments::from_polygon(&project(&c_t_o, &obj), ORDER).unwrap();
        let rows = l_symmetric(&mu, &plane).unwrap();
        let f = |p: &Isometry3<f64>| symmetric_invariants_of(&CentralMoments::from_polygon(&project(p, &obj), ORDER).unwrap()).unwrap();
        for k in 0..6 {
            let step = if k < 3 { h * z } else { h };
            let mut xi = [0.0; 6];
            xi[k] = step / h;
            let g = |s: f64| f(&moved(&c_t_o, &xi, s * h));
            let (p1, m1, p2, m2) = (g(1.0), g(-1.0), g(2.0), g(-2.0));
            for (n, row) in rows.iter().enumerate() {
                let d = (8.0 * (p1[n] - m1[n]) - (p2[n] - m2[n])) / (12.0 * step);
                let scale = row.amax().max(1e-12);
                assert!((row[k] - d).abs() < 1e-6 * scale, "tilt {tilt_deg}: L[{n}][{k}] = {} vs fd {d}", row[k]);
            }
        }
    }
}
