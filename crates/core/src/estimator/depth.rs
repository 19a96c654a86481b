//! Depth and object plane from the area and the tilt (the paper's Section 4,
//! corrected).
//!
//! - Eq. 23 corrected (docs/explanation/paper.md, "Eq. 23 is inverted"): area falls as 1/Z^2, so the depth
//!   of the target's centre is Z_g = Z_d sqrt(a_d / a_c), not sqrt(a_c / a_d).
//! - Tilt-corrected (trap 2): the tilted view's area is a_d r(beta, gamma)
//!   (Z_d / Z_g)^2, with r the area ratio to the fronto-parallel view that the
//!   grid records, so Z_g = Z_d sqrt(a_d r(beta, gamma) / a_c). Without a grid,
//!   r ≈ cos(beta) cos(gamma) (the plane's foreshortening, exact for an affine
//!   camera).
//! - The plane: with cd_R_c = Ry(gamma) Rx(beta), the target's normal in the
//!   camera frame is n = cd_R_c^T e_z = (-sin g, cos g sin b, cos g cos b), so
//!   1/Z = A x + B y + C with (A, B, C) = n / d, d the plane's distance from
//!   the camera. The paper's A = -sin(gamma)/Z_i, B = sin(beta) cos(gamma)/Z_i,
//!   C = cos(beta) cos(gamma)/Z_i has the right signs, but Z_i must be that
//!   perpendicular distance d = Z_g n·(x_g, y_g, 1), not the depth of the
//!   centre: on the grid d = Z_d cos(beta) cos(gamma). [`plane_through_centre`] uses
//!   d; [`plane_paper`] keeps the paper's form for comparison.

use super::pose::Tilt;
use crate::plane::Plane;
use nalgebra::{Unit, Vector3};

/// Corrected eq. 23: Z_g = Z_d sqrt(a_d / a_c), areas in any one unit.
pub fn depth_from_area(a_c: f64, a_d: f64, z_d_m: f64) -> f64 {
    z_d_m * (a_d / a_c).sqrt()
}

/// Tilt-corrected depth: Z_g = Z_d sqrt(a_d r / a_c), r the area ratio of the
/// tilted view to the fronto-parallel one at the same depth.
pub fn depth_from_area_tilted(a_c: f64, a_d: f64, z_d_m: f64, ratio: f64) -> f64 {
    z_d_m * (a_d * ratio / a_c).sqrt()
}

/// r ≈ cos(beta) cos(gamma): the affine camera's area ratio.
pub fn ratio_cosine(t: Tilt) -> f64 {
    t.beta.cos() * t.gamma.cos()
}

/// The area ratio r(beta, gamma) of a grid, bilinear between its points
/// (clamped to its range).
#[derive(Debug, Clone)]
pub struct RatioTable {
    /// Axis, degrees, ascending.
    axis_deg: Vec<f64>,
    /// r[b * n + g].
    r: Vec<f64>,
}

impl RatioTable {
    /// The table of r over the square grid `axis_deg` x `axis_deg`
    /// (ascending), `r[b * n + g]` at (beta = `axis[b]`, gamma = `axis[g]`).
    /// None unless there are n^2 values.
    pub fn new(axis_deg: Vec<f64>, r: Vec<f64>) -> Option<Self> {
        let n = axis_deg.len();
        (n > 0 && r.len() == n * n).then_some(Self { axis_deg, r })
    }

    /// r at a tilt.
    pub fn ratio(&self, t: Tilt) -> f64 {
        let n = self.axis_deg.len();
        let (lo, hi) = (self.axis_deg[0], self.axis_deg[n - 1]);
        let step = if n > 1 { (hi - lo) / (n - 1) as f64 } else { 1.0 };
        let idx = |deg: f64| {
            let u = ((deg.clamp(lo, hi) - lo) / step).min((n - 1) as f64);
            let i = (u.floor() as usize).min(n.saturating_sub(2));
            (i, u - i as f64)
        };
        let (i, fb) = idx(t.beta.to_degrees());
        let (j, fg) = idx(t.gamma.to_degrees());
        if n == 1 {
            return self.r[0];
        }
        let at = |a: usize, b: usize| self.r[a * n + b];
        (1.0 - fb) * ((1.0 - fg) * at(i, j) + fg * at(i, j + 1)) + fb * ((1.0 - fg) * at(i + 1, j) + fg * at(i + 1, j + 1))
    }
}

/// The target's unit normal in the camera frame, n = cd_R_c^T e_z =
/// (-sin g, cos g sin b, cos g cos b) (any Euler alpha leaves it unchanged).
pub fn normal_in_camera(t: Tilt) -> Vector3<f64> {
    Vector3::new(-t.gamma.sin(), t.gamma.cos() * t.beta.sin(), t.gamma.cos() * t.beta.cos())
}

/// The plane from the tilt, the depth Z_g of the target's centre and its
/// image (x_g, y_g): d = Z_g n·(x_g, y_g, 1), (A, B, C) = n / d.
pub fn plane_through_centre(t: Tilt, z_g_m: f64, x_g: f64, y_g: f64) -> Plane {
    let n = normal_in_camera(t);
    let d = z_g_m * n.dot(&Vector3::new(x_g, y_g, 1.0));
    Plane::from_normal_distance(Unit::new_unchecked(n), d)
}

/// The plane the loop uses, from the tilt and a distance d (the paper's
/// Section 4, after eq. 28, with d = Z_i): the object is fronto-parallel in
/// the desired frame, so its normal in the current frame is
/// n = (-sin g, sin b cos g, cos b cos g) and 1/Z = n . (x, y, 1) / d:
/// A = -sin(g)/d, B = sin(b) cos(g)/d, C = cos(b) cos(g)/d.
pub fn plane_paper(t: Tilt, z_i_m: f64) -> Plane {
    let n = normal_in_camera(t);
    Plane::new(n.x / z_i_m, n.y / z_i_m, n.z / z_i_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::pose::view_pose;
    use nalgebra::Point3;

    /// The plane 1/Z = A x + B y + C through the object plane z_o = 0 at c_T_o,
    /// checked at three points of the target plane.
    fn check_plane(p: &Plane, c_t_o: &nalgebra::Isometry3<f64>) -> f64 {
        [(0.0, 0.0), (0.01, -0.004), (-0.007, 0.009)]
            .iter()
            .map(|&(x, y)| {
                let q = c_t_o * Point3::new(x, y, 0.0);
                (1.0 / q.z - p.inverse_depth(q.x / q.z, q.y / q.z)).abs() * q.z
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn plane_through_centre_is_the_exact_plane() {
        for &(b, g, x, y, z) in &[(20.0, -30.0, 0.0, 0.0, 0.1), (-35.0, 10.0, 0.12, -0.09, 0.45), (5.0, 38.0, -0.14, 0.1, 0.3)] {
            let t = Tilt::from_deg(b, g);
            let pose = view_pose(t, x, y, z);
            let p = plane_through_centre(t, z, x, y);
            assert!(check_plane(&p, &pose) < 1e-12, "({b}, {g})");
        }
    }

    /// The paper's form: right signs, but Z_i is the plane's distance; with
    /// the centre's depth in its place the plane is off by 1/(cos b cos g).
    #[test]
    fn papers_plane_needs_the_perpendicular_distance() {
        let t = Tilt::from_deg(25.0, -30.0);
        let pose = view_pose(t, 0.0, 0.0, 0.1);
        let d = 0.1 * t.beta.cos() * t.gamma.cos();
        assert!(check_plane(&plane_paper(t, d), &pose) < 1e-12);
        assert!(check_plane(&plane_paper(t, 0.1), &pose) > 0.1);
    }

    #[test]
    fn corrected_eq_23() {
        // Four times the area: half the depth.
        assert!((depth_from_area(4.0, 1.0, 0.4) - 0.2).abs() < 1e-15);
        assert!((depth_from_area_tilted(0.5, 1.0, 0.1, 0.5) - 0.1).abs() < 1e-15);
    }
}
