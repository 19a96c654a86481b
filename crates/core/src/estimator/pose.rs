//! The tilt (beta, gamma) and the camera poses of the training grid.
//!
//! Convention (the paper's Section 3, Fig. 4, with its alpha = 0):
//!
//! - The desired camera frame `cd` sees the target fronto-parallel and centred
//!   at depth Z_d: cd_T_o = (identity, (0, 0, Z_d)).
//! - A tilted view (beta, gamma) is the camera rotated about the target's
//!   centre, so the target stays centred at distance Z_d:
//!   cd_R_c = Ry(gamma) Rx(beta) (the paper's Rz(alpha) Ry(gamma) Rx(beta),
//!   Section 2.3, with alpha = 0) and c_T_o = (cd_R_c^T, (0, 0, Z_d)).
//! - beta, gamma are then the paper's features m_x, m_y (eqs. 10-11 with
//!   c_x = c_y = 1).
//!
//! Off the training manifold ([`view_pose`]) the camera keeps the same
//! orientation relative to the target and moves: the target's centre is seen
//! at the normalized point (x, y) at depth Z.

use crate::robot::se3::Zyx;
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The camera's rotation about the x and y axes of the desired frame, radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tilt {
    /// Rotation about x of the desired camera frame, radians (m_x).
    pub beta: f64,
    /// Rotation about y of the desired camera frame, radians (m_y).
    pub gamma: f64,
}

impl Tilt {
    pub const ZERO: Tilt = Tilt { beta: 0.0, gamma: 0.0 };

    pub const fn new(beta: f64, gamma: f64) -> Self {
        Self { beta, gamma }
    }

    /// From degrees (CLI and report edges only).
    pub fn from_deg(beta_deg: f64, gamma_deg: f64) -> Self {
        Self { beta: beta_deg.to_radians(), gamma: gamma_deg.to_radians() }
    }

    /// The opposite tilt (-beta, -gamma): the view a centrally symmetric target
    /// cannot be told from by rotation invariants (docs/explanation/paper.md, "Rotation invariants cannot read the star").
    pub fn opposite(self) -> Self {
        Self { beta: -self.beta, gamma: -self.gamma }
    }

    /// cd_R_c = Ry(gamma) Rx(beta).
    pub fn cd_r_c(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::y_axis(), self.gamma) * Rotation3::from_axis_angle(&Vector3::x_axis(), self.beta)
    }
}

/// Euler angles of cd_R_c = Rz(alpha) Ry(gamma) Rx(beta) (the paper's Section
/// 2.3 order): (beta, gamma, alpha). From the matrix r = cd_R_c:
/// gamma = asin(-r20), beta = atan2(r21, r22), alpha = atan2(r10, r00).
pub fn euler_of(cd_r_c: &Rotation3<f64>) -> (Tilt, f64) {
    let Zyx { beta, gamma, alpha } = Zyx::of(cd_r_c);
    (Tilt { beta, gamma }, alpha)
}

/// The tilt part of a rotation decomposed as Ry(gamma) Rx(beta) Rz(theta)
/// (the last factor a turn about the camera's own optical axis, which moves
/// the image only by a rotation): beta = asin(-r12), gamma = atan2(r02, r22).
/// What a network that reads rotation-invariant inputs sees of cd_R_c.
pub fn yx_part(cd_r_c: &Rotation3<f64>) -> Tilt {
    let r = cd_r_c.matrix();
    Tilt { beta: (-r[(1, 2)]).clamp(-1.0, 1.0).asin(), gamma: r[(0, 2)].atan2(r[(2, 2)]) }
}

/// The grid's view: c_T_o = (cd_R_c^T, (0, 0, z_d_m)).
pub fn grid_pose(tilt: Tilt, z_d_m: f64) -> Isometry3<f64> {
    view_pose(tilt, 0.0, 0.0, z_d_m)
}

/// A view with the grid's orientation, the target's centre seen at the
/// normalized image point (x, y) at depth `z_m`:
/// c_T_o = (cd_R_c^T, z (x, y, 1)).
pub fn view_pose(tilt: Tilt, x: f64, y: f64, z_m: f64) -> Isometry3<f64> {
    let c_r_o = tilt.cd_r_c().inverse();
    Isometry3::from_parts(Translation3::new(z_m * x, z_m * y, z_m), UnitQuaternion::from_rotation_matrix(&c_r_o))
}

/// The tilt of a pose c_T_o of the target, by [`euler_of`] of cd_R_c = c_R_o^T
/// (the desired frame is fronto-parallel to the target, so cd_R_o = I).
/// Also returns the Euler alpha, zero on the grid.
pub fn tilt_of_pose(c_t_o: &Isometry3<f64>) -> (Tilt, f64) {
    euler_of(&c_t_o.rotation.to_rotation_matrix().inverse())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        for (b, g) in [(0.3, -0.5), (-0.69, 0.69), (0.0, 0.1), (0.1, 0.0)] {
            let t = Tilt::new(b, g);
            let (back, alpha) = tilt_of_pose(&view_pose(t, 0.1, -0.05, 0.3));
            assert!((back.beta - b).abs() < 1e-14 && (back.gamma - g).abs() < 1e-14 && alpha.abs() < 1e-14);
        }
    }

    #[test]
    fn yx_part_ignores_a_final_roll() {
        let t = Tilt::from_deg(12.0, -31.0);
        let r = t.cd_r_c() * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7);
        let back = yx_part(&r);
        assert!((back.beta - t.beta).abs() < 1e-14 && (back.gamma - t.gamma).abs() < 1e-14);
    }

    #[test]
    fn grid_pose_keeps_the_target_centred() {
        let p = grid_pose(Tilt::from_deg(30.0, -20.0), 0.1);
        let centre = p * nalgebra::Point3::origin();
        assert!((centre - nalgebra::Point3::new(0.0, 0.0, 0.1)).norm() < 1e-15);
    }

    /// The rotation is Ry(gamma) Rx(beta): a pure beta turns the camera about
    /// its x axis, so the target's +y edge moves in depth.
    #[test]
    fn beta_is_about_x() {
        let r = Tilt::from_deg(10.0, 0.0).cd_r_c();
        let x = r * Vector3::x();
        assert!((x - Vector3::x()).norm() < 1e-15);
    }
}
