//! Agreement with an independent implementation: ViSP 3.5 (Debian
//! libvisp-dev), through golden files made by tools/visp-golden. ViSP is not
//! needed to run this test.
//!
//! ViSP 3.5's row for c5 is wrong (its gradient of I8 is that of an older,
//! non-invariant I8: see tests/golden/visp/README.md), so L_c5 is checked against
//! the finite-difference row stored beside ViSP's numbers instead.

use moment_servo_core::camera::NormalizedPoint;
use moment_servo_core::plane::Plane;
use moment_servo_core::polyfile::read_xy;
use moment_servo_workbench::inspect::Report;
use serde_json::Value;

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

/// |a - b| <= tol * scale for every entry, scale the largest magnitude of the pair of vectors.
fn close(name: &str, ours: &[f64], theirs: &[f64], tol: f64) -> f64 {
    assert_eq!(ours.len(), theirs.len(), "{name}: length");
    let scale = ours.iter().chain(theirs).fold(0.0f64, |s, v| s.max(v.abs()));
    let err = ours.iter().zip(theirs).fold(0.0f64, |s, (a, b)| s.max((a - b).abs())) / scale;
    assert!(err <= tol, "{name}: ours {ours:?} ViSP {theirs:?}: relative error {err:.2e} > {tol:.0e}");
    err
}

#[test]
fn inspect_matches_visp_3_5() {
    let dir = moment_servo_core::data_dir().join("tests/golden/visp");
    let mut worst = 0.0f64;
    for k in 1..=6 {
        let poly: Vec<NormalizedPoint> =
            read_xy(&dir.join(format!("case_{k}.poly"))).unwrap().into_iter().map(|[x, y]| NormalizedPoint::new(x, y)).collect();
        let g: Value = serde_json::from_str(&std::fs::read_to_string(dir.join(format!("case_{k}.json"))).unwrap()).unwrap();
        let p = nums(&g["plane"]);
        let r = Report::from_polygon(&poly, &Plane::new(p[0], p[1], p[2])).unwrap();
        let case = |s: &str| format!("case {k} {s}");
        // Moments, one total order at a time so each is judged at its own scale.
        for n in 0..=5usize {
            let ours_m: Vec<f64> = (0..=n).map(|i| r.m[i][n - i]).collect();
            let ours_mu: Vec<f64> = (0..=n).map(|i| r.mu[i][n - i]).collect();
            let vm: Vec<f64> = (0..=n).map(|i| g["m"][i][n - i].as_f64().unwrap()).collect();
            let vmu: Vec<f64> = (0..=n).map(|i| g["mu"][i][n - i].as_f64().unwrap()).collect();
            worst = worst.max(close(&case(&format!("m order {n}")), &ours_m, &vm, 1e-12));
            if n != 1 {
                worst = worst.max(close(&case(&format!("mu order {n}")), &ours_mu, &vmu, 1e-9));
            }
        }
        for (key, ours) in [("xg", r.xg), ("yg", r.yg), ("a", r.a), ("alpha", r.alpha.unwrap())] {
            worst = worst.max(close(&case(key), &[ours], &[g[key].as_f64().unwrap()], 1e-12));
        }
        for (i, (ours, theirs)) in r.invariants.iter().zip(nums(&g["I"])).enumerate() {
            worst = worst.max(close(&case(&format!("I{}", i + 1)), &[*ours], &[theirs], 1e-9));
        }
        for (i, (ours, theirs)) in r.c.iter().zip(nums(&g["c"])).enumerate() {
            worst = worst.max(close(&case(&format!("c{}", i + 1)), &[*ours], &[theirs], 1e-9));
        }
        for (key, ours) in [("xg", r.l.xg), ("yg", r.l.yg), ("a", r.l.a), ("alpha", r.l.alpha.unwrap())] {
            worst = worst.max(close(&case(&format!("L_{key}")), &ours, &nums(&g["L"][key]), 1e-9));
        }
        for (i, ours) in r.l.c.iter().enumerate() {
            if i == 4 {
                // ViSP's L_c5 is wrong; its stored finite differences are good to ~4e-8.
                close(&case("L_c5 vs finite differences"), ours, &nums(&g["fd"]["rows"]["c5"]), 1e-6);
                continue;
            }
            worst = worst.max(close(&case(&format!("L_c{}", i + 1)), ours, &nums(&g["L"]["c"][i]), 1e-9));
        }
    }
    eprintln!("worst relative difference to ViSP 3.5 over 6 cases: {worst:.2e}");
}
