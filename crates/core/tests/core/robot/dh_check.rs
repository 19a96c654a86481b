//! What the DH tests of the shipped arms share: the flange pose a URDF's
//! chain gives against a DH product, and the camera 105 mm out along the
//! flange's z, not turned.

use moment_servo_core::robot::Robot;
use nalgebra::{DVector, Isometry3, Vector3};
use std::path::Path;

/// The largest position (m) and rotation (rad) difference between the
/// URDF's flange and `dh_fk` over the configurations `qs`, the camera
/// checked at each; printed as "`name` FK against `table` over N
/// configurations: ...".
pub fn flange_against_dh(urdf: &Path, name: &str, table: &str, qs: &[Vec<f64>], dh_fk: impl Fn(&[f64]) -> Isometry3<f64>) -> (f64, f64) {
    let flange = Robot::from_urdf_file(urdf, "flange").unwrap();
    let camera = Robot::from_urdf_file(urdf, "camera").unwrap();
    let (mut dp, mut dr) = (0.0f64, 0.0f64);
    for q in qs {
        assert_eq!(flange.dof(), q.len());
        let qv = DVector::from_column_slice(q);
        let want = dh_fk(q);
        let got = flange.fk(&qv);
        dp = dp.max((got.translation.vector - want.translation.vector).norm());
        dr = dr.max(got.rotation.angle_to(&want.rotation));
        let f_t_c = want.inverse() * camera.fk(&qv);
        assert!((f_t_c.translation.vector - Vector3::new(0.0, 0.0, 0.105)).norm() < 1e-12);
        assert!(f_t_c.rotation.angle() < 1e-12);
    }
    println!("{name} FK against {table} over {} configurations: largest position difference {dp:.3e} m, rotation {dr:.3e} rad", qs.len());
    (dp, dr)
}
