//! f64 nalgebra poses <-> rapier's f32 glam poses.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rapier3d::math::{Pose, Rotation, Vector};

/// A rapier pose (f32) as an f64 isometry (the quaternion renormalized in f64).
pub fn iso_from_pose(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w as f64, r.x as f64, r.y as f64, r.z as f64));
    let t = p.translation;
    Isometry3::from_parts(Translation3::new(t.x as f64, t.y as f64, t.z as f64), q)
}

/// An f64 isometry as a rapier pose (rounded to f32).
pub fn pose_from_iso(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let v = t.translation.vector;
    Pose::from_parts(
        Vector::new(v.x as f32, v.y as f32, v.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use moment_servo_core::robot::se3;

    #[test]
    fn round_trip_within_f32() {
        let t = se3::pose_from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.9]);
        let (dp, dr) = se3::pose_distance(&t, &iso_from_pose(&pose_from_iso(&t)));
        assert!(dp < 1e-7 && dr < 1e-6, "{dp} {dr}");
    }
}
