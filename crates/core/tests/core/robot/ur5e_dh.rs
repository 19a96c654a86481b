//! robots/ur5e.urdf against UR's published DH table: the flange pose the
//! URDF's chain gives equals prod_i A_i(q_i), with A_i = Rz(theta_i) Tz(d_i)
//! Tx(a_i) Rx(alpha_i) and UR's UR5e parameters, at configurations spread
//! over the joint ranges (and the camera sits 105 mm out along the tool axis).

use super::dh_check::flange_against_dh;
use moment_servo_core::robot::{Robot, ur5e_urdf_path};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// UR's DH table of the UR5e: (a, d, alpha) per joint, metres and radians.
const UR5E_DH: [(f64, f64, f64); 6] = [
    (0.0, 0.1625, FRAC_PI_2),
    (-0.425, 0.0, 0.0),
    (-0.3922, 0.0, 0.0),
    (0.0, 0.1333, FRAC_PI_2),
    (0.0, 0.0997, -FRAC_PI_2),
    (0.0, 0.0996, 0.0),
];

/// The flange (DH frame 6) in the base (DH frame 0): prod A_i.
fn dh_fk(q: &[f64]) -> Isometry3<f64> {
    let rz = |t: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t);
    let rx = |t: f64| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), t);
    UR5E_DH.iter().zip(q).fold(Isometry3::identity(), |t, (&(a, d, alpha), &theta)| {
        t * Isometry3::from_parts(Translation3::identity(), rz(theta))
            * Isometry3::translation(0.0, 0.0, d)
            * Isometry3::translation(a, 0.0, 0.0)
            * Isometry3::from_parts(Translation3::identity(), rx(alpha))
    })
}

/// The test configurations: zero, UR's home and a camera-down pose, and
/// pseudo-random ones over each joint's range.
fn configurations() -> Vec<[f64; 6]> {
    let mut qs = vec![[0.0; 6], [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0], [0.3, -1.9, 1.7, -1.4, -FRAC_PI_2, 0.6]];
    let mut rng = moment_servo_core::rng::SplitMix64::new(23);
    for _ in 0..40 {
        let mut q = [0.0; 6];
        for (i, v) in q.iter_mut().enumerate() {
            let span = if i == 2 { PI } else { 2.0 * PI };
            *v = span * (2.0 * rng.next_f64() - 1.0);
        }
        qs.push(q);
    }
    qs
}

#[test]
fn ur5e_flange_matches_urs_dh_table() {
    let qs: Vec<Vec<f64>> = configurations().iter().map(|q| q.to_vec()).collect();
    let (dp, dr) = flange_against_dh(&ur5e_urdf_path(), "UR5e", "UR's DH table", &qs, dh_fk);
    assert!(dp < 1e-12 && dr < 1e-12, "position {dp:e} m, rotation {dr:e} rad");
}

#[test]
fn ur5e_limits_are_urs() {
    let r = Robot::from_urdf_file(&ur5e_urdf_path(), "camera").unwrap();
    for (i, l) in r.limits().iter().enumerate() {
        let range = if i == 2 { PI } else { 2.0 * PI };
        assert!((l.upper - range).abs() < 1e-8 && (l.lower + range).abs() < 1e-8, "joint {i}: {l:?}");
        assert!((l.velocity - PI).abs() < 1e-8, "joint {i}: 180 deg/s");
    }
    // UR's link masses and the base make 20.6 kg with the camera's 0.25 kg on top.
    assert!((r.model.total_mass_kg() - 20.85).abs() < 0.01, "{}", r.model.total_mass_kg());
}
