//! robots/fr3.urdf against Franka's published DH table: the flange pose the
//! URDF's chain gives equals prod_i A_i(q_i) A_F, with Craig's
//! A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i) and Franka's FR3
//! parameters, at configurations spread over the joint ranges (and the
//! camera sits 105 mm out along the flange axis).

use super::dh_check::flange_against_dh;
use moment_servo_core::robot::{Robot, fr3_urdf_path};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::FRAC_PI_2;

/// Franka's DH table of the FR3 (Craig): (a_{i-1}, d_i, alpha_{i-1}) for
/// joints 1-7, metres and radians; the flange is a further d = 0.107 m.
const FR3_DH: [(f64, f64, f64); 7] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -FRAC_PI_2),
    (0.0, 0.316, FRAC_PI_2),
    (0.0825, 0.0, FRAC_PI_2),
    (-0.0825, 0.384, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.088, 0.0, FRAC_PI_2),
];
const FR3_D_FLANGE: f64 = 0.107;

/// Franka's published position limits (q_min, q_max), rad, and velocity limits, rad/s.
const FR3_Q_MIN: [f64; 7] = [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159];
const FR3_Q_MAX: [f64; 7] = [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159];
const FR3_QD_MAX: [f64; 7] = [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26];

/// The flange F in the base O: prod_i Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i), then Tz(d_F).
fn dh_fk(q: &[f64]) -> Isometry3<f64> {
    let rz = |t: f64| Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t));
    let rx = |t: f64| Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), t));
    let chain = FR3_DH.iter().zip(q).fold(Isometry3::identity(), |t, (&(a, d, alpha), &theta)| {
        t * rx(alpha) * Isometry3::translation(a, 0.0, 0.0) * rz(theta) * Isometry3::translation(0.0, 0.0, d)
    });
    chain * Isometry3::translation(0.0, 0.0, FR3_D_FLANGE)
}

/// The test configurations: zero (outside joints 4 and 6's ranges; FK takes
/// any angle), Franka's ready pose, and pseudo-random ones over each joint's
/// range.
fn configurations() -> Vec<[f64; 7]> {
    let mut qs = vec![
        [0.0; 7],
        [0.0, -std::f64::consts::FRAC_PI_4, 0.0, -3.0 * std::f64::consts::FRAC_PI_4, 0.0, FRAC_PI_2, std::f64::consts::FRAC_PI_4],
    ];
    let mut rng = moment_servo_core::rng::SplitMix64::new(29);
    for _ in 0..40 {
        let mut q = [0.0; 7];
        for (i, v) in q.iter_mut().enumerate() {
            *v = FR3_Q_MIN[i] + (FR3_Q_MAX[i] - FR3_Q_MIN[i]) * rng.next_f64();
        }
        qs.push(q);
    }
    qs
}

#[test]
fn fr3_flange_matches_frankas_dh_table() {
    let qs: Vec<Vec<f64>> = configurations().iter().map(|q| q.to_vec()).collect();
    let (dp, dr) = flange_against_dh(&fr3_urdf_path(), "FR3", "Franka's DH table", &qs, dh_fk);
    assert!(dp < 1e-12 && dr < 1e-12, "position {dp:e} m, rotation {dr:e} rad");
}

#[test]
fn fr3_zero_pose_is_frankas() {
    // At q = 0 the FR3 stands upright with the flange pointing down:
    // O_T_F = (0.088, 0, 0.333 + 0.316 + 0.384 - 0.107) and R = Rx(pi).
    let flange = Robot::from_urdf_file(&fr3_urdf_path(), "flange").unwrap();
    let t = flange.fk(&DVector::zeros(7));
    assert!((t.translation.vector - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12, "{}", t.translation.vector);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    assert!(t.rotation.angle_to(&down) < 1e-12);
}

#[test]
fn fr3_limits_are_frankas() {
    let r = Robot::from_urdf_file(&fr3_urdf_path(), "camera").unwrap();
    assert_eq!(r.dof(), 7);
    for (i, l) in r.limits().iter().enumerate() {
        assert_eq!((l.lower, l.upper, l.velocity), (FR3_Q_MIN[i], FR3_Q_MAX[i], FR3_QD_MAX[i]), "joint {}", i + 1);
    }
    assert!((r.model.total_mass_kg() - 18.05).abs() < 0.01, "{}", r.model.total_mass_kg());
}
