//! Rigid motions: the SE(3) exponential and logarithm of a twist, and poses
//! from URDF-style xyz / rpy.
//!
//! A twist is a `Vector6<f64>` [v; w] (v linear velocity in m/s, w angular
//! velocity in rad/s), in the order of the interaction matrices' columns
//! (vx, vy, vz, wx, wy, wz). Which frame it is expressed in is said where it
//! is used; here a twist is always a *body* twist: expressed in the moving
//! frame, v the velocity of that frame's origin.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

/// Below this rotation angle (rad) the series forms of V and V^-1 are used:
/// their closed forms divide differences that cancel to O(t^2) by t^2.
const SMALL_ANGLE: f64 = 1e-2;

/// The skew-symmetric matrix \[w\]x, with \[w\]x p = w x p.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The SE(3) exponential of the body twist `xi` = [v; w] applied for unit
/// time: the pose reached from the identity by moving with constant body
/// twist xi for 1 s (a screw motion). R = exp(\[w\]x) (Rodrigues), p = V v with
/// V = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2, K = \[w\]x, t = |w|
/// (Murray, Li, Sastry, "A Mathematical Introduction to Robotic
/// Manipulation", 1994, Prop. 2.9). Moving for `dt` seconds is `exp(xi * dt)`.
pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(xi[0], xi[1], xi[2]);
    let w = Vector3::new(xi[3], xi[4], xi[5]);
    let t = w.norm();
    let k = skew(&w);
    let (a, b) = if t < SMALL_ANGLE {
        let t2 = t * t;
        (0.5 - t2 / 24.0 + t2 * t2 / 720.0, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0)
    } else {
        ((1.0 - t.cos()) / (t * t), (t - t.sin()) / (t * t * t))
    };
    let vmat = Matrix3::identity() + k * a + k * k * b;
    Isometry3::from_parts(Translation3::from(vmat * v), UnitQuaternion::from_scaled_axis(w))
}

/// The SE(3) logarithm: the body twist xi with exp(xi) = `t`, rotation angle
/// in [0, pi]. w = log(R) (axis-angle), v = V^-1 p with
/// V^-1 = I - K/2 + (1/t^2)(1 - t sin t / (2 (1 - cos t))) K^2 (Murray, Li,
/// Sastry 1994, Prop. 2.9 inverted).
pub fn log(t: &Isometry3<f64>) -> Vector6<f64> {
    let w = rotation_log(&t.rotation);
    let th = w.norm();
    let k = skew(&w);
    let c = if th < SMALL_ANGLE {
        let t2 = th * th;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        (1.0 - th * th.sin() / (2.0 * (1.0 - th.cos()))) / (th * th)
    };
    let vinv = Matrix3::identity() - k * 0.5 + k * k * c;
    let v = vinv * t.translation.vector;
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The rotation vector (axis times angle, angle in [0, pi]) of a unit
/// quaternion, from angle = 2 atan2(|q_xyz|, q_w): full precision at small
/// angles, where 2 acos(q_w) loses half the digits.
pub fn rotation_log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = r.quaternion();
    let (mut v, mut w) = (q.imag(), q.w);
    if w < 0.0 {
        v = -v;
        w = -w;
    }
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    let angle = 2.0 * s.atan2(w);
    // angle / s -> 2 / w as s -> 0.
    let f = if s < 1e-8 { 2.0 / w } else { angle / s };
    v * f
}

/// URDF's `<origin xyz rpy>`: translation xyz, rotation
/// Rz(yaw) Ry(pitch) Rx(roll) with rpy = (roll, pitch, yaw) about fixed axes
/// (the URDF specification; also the paper's R = Rz(alpha) Ry(gamma) Rx(beta)
/// with roll = beta, pitch = gamma).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    let r = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), UnitQuaternion::from_rotation_matrix(&r))
}

/// Why a 4 x 4 matrix is not a pose ([`from_homogeneous`]).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PoseMatrixError {
    /// An entry is NaN or infinite.
    #[error("the pose matrix has a non-finite entry ({0})")]
    NonFinite(f64),
    /// The last row is not (0, 0, 0, 1).
    #[error("the pose matrix's last row must be (0, 0, 0, 1), got {0:?}")]
    LastRow([f64; 4]),
    /// The 3 x 3 block is not a rotation: not orthonormal within the
    /// tolerance, or a reflection.
    #[error("the pose matrix's 3 x 3 block is not a rotation (max |R^T R - I| = {deviation:.3e}, det = {det:.6})")]
    NotRotation { deviation: f64, det: f64 },
}

/// The pose of a 4 x 4 homogeneous matrix T = [R t; 0 0 0 1], checked:
/// every entry finite, the last row (0, 0, 0, 1), and R a rotation,
/// max |R^T R - I| <= `tol` and det R > 0. The quaternion is
/// nalgebra's of R (Shepperd's method), so the same matrix always gives
/// the same pose, to the bit.
pub fn from_homogeneous(m: &nalgebra::Matrix4<f64>, tol: f64) -> Result<Isometry3<f64>, PoseMatrixError> {
    if let Some(v) = m.iter().find(|v| !v.is_finite()) {
        return Err(PoseMatrixError::NonFinite(*v));
    }
    let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(PoseMatrixError::LastRow(last));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let dev = (r.transpose() * r - Matrix3::identity()).abs().max();
    if !(dev <= tol) || !(r.determinant() > 0.0) {
        return Err(PoseMatrixError::NotRotation { deviation: dev, det: r.determinant() });
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), q))
}

/// The angles of R = Rz(alpha) Ry(gamma) Rx(beta): the paper's order
/// (Section 2.3, and R_xyz before eq. 27), which is also URDF's fixed-axis
/// roll, pitch, yaw with roll = beta, pitch = gamma, yaw = alpha.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zyx {
    /// About x (roll), radians.
    pub beta: f64,
    /// About y (pitch), radians, in [-pi/2, pi/2].
    pub gamma: f64,
    /// About z (yaw), radians.
    pub alpha: f64,
}

impl Zyx {
    /// From the matrix r of R: gamma = asin(-r20), beta = atan2(r21, r22),
    /// alpha = atan2(r10, r00) (for |gamma| < 90 degrees).
    pub fn of(r: &Rotation3<f64>) -> Self {
        let m = r.matrix();
        Self { beta: m[(2, 1)].atan2(m[(2, 2)]), gamma: (-m[(2, 0)]).clamp(-1.0, 1.0).asin(), alpha: m[(1, 0)].atan2(m[(0, 0)]) }
    }

    /// [`Zyx::of`] a unit quaternion.
    pub fn of_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::of(&q.to_rotation_matrix())
    }

    /// URDF's (roll, pitch, yaw), the inverse of [`pose_from_xyz_rpy`]'s rotation.
    pub fn rpy(self) -> [f64; 3] {
        [self.beta, self.gamma, self.alpha]
    }
}

/// Distance between two poses: (translation error in m, rotation angle in rad).
pub fn pose_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn exp_log_round_trip() {
        for xi in [
            Vector6::new(0.1, -0.2, 0.3, 0.4, -0.5, 0.6),
            Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 0.3, 0.0, 1e-9, 0.0, 0.0),
            Vector6::new(0.02, 0.01, -0.03, 2.5, 0.3, -0.1),
        ] {
            assert_relative_eq!(log(&exp(&xi)), xi, epsilon = 1e-12);
        }
    }

    #[test]
    fn small_motions_keep_full_precision() {
        // A 1e-6 rad rotation with 1e-6 m translation: log must give it back to ~1e-16.
        let xi = Vector6::new(1e-6, -2e-6, 0.5e-6, 0.3e-6, -0.8e-6, 0.6e-6);
        let d = log(&exp(&xi)) - xi;
        assert!(d.amax() < 1e-20, "{d:?}");
        let r = UnitQuaternion::from_scaled_axis(Vector3::new(1e-7, 0.0, 0.0));
        assert!((rotation_log(&r).x - 1e-7).abs() < 1e-22);
    }

    #[test]
    fn exp_is_the_flow_of_a_constant_body_twist() {
        // Integrate dT/dt = T [xi]^ with many small steps; compare with exp.
        let xi = Vector6::new(0.05, -0.02, 0.03, 0.3, -0.2, 0.5);
        let n = 20000;
        let mut t = Isometry3::identity();
        let dt = 1.0 / n as f64;
        for _ in 0..n {
            let w = Vector3::new(xi[3], xi[4], xi[5]) * dt;
            let step = Isometry3::from_parts(
                Translation3::from(Vector3::new(xi[0], xi[1], xi[2]) * dt + w.cross(&Vector3::new(xi[0], xi[1], xi[2])) * dt / 2.0),
                UnitQuaternion::from_scaled_axis(w),
            );
            t *= step;
        }
        let (dp, dr) = pose_distance(&t, &exp(&xi));
        assert!(dp < 1e-8 && dr < 1e-8, "{dp} {dr}");
    }

    #[test]
    fn rpy_round_trip_matches_urdf_convention() {
        let p = pose_from_xyz_rpy([0.1, 0.2, 0.3], [0.3, -0.4, 1.2]);
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 1.2)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -0.4)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert_relative_eq!(p.rotation.to_rotation_matrix().matrix(), r.matrix(), epsilon = 1e-14);
        let back = Zyx::of_quaternion(&p.rotation).rpy();
        assert_relative_eq!(back[0], 0.3, epsilon = 1e-12);
        assert_relative_eq!(back[1], -0.4, epsilon = 1e-12);
        assert_relative_eq!(back[2], 1.2, epsilon = 1e-12);
    }

    #[test]
    fn exp_of_pure_motions() {
        let t = exp(&Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        assert!((t.translation.vector - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-15);
        // A screw: rotation about z with velocity along x moves on a circle.
        let t = exp(&Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::PI));
        assert!((t.translation.vector - Vector3::new(0.0, 2.0 / std::f64::consts::PI, 0.0)).norm() < 1e-12);
    }
}
