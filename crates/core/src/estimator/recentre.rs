//! Re-centring an off-centre view by a virtual rotation of the camera, so a
//! network trained on centred views can read it.
//!
//! A camera rotation changes the image by the homography H = c_R_v^T (in
//! normalized coordinates, q_v ~ H q): x_v = h1·q / h3·q, y_v = h2·q / h3·q,
//! with Jacobian det(H) / (h3·q)^3. Choose c_R_v, the minimal rotation taking
//! the optical axis to the ray of the centroid g = (x_g, y_g, 1), so that the
//! virtual camera v sees the target centred. Its moments follow from the
//! central moments of the real image: with d = q - g, h1·q = u·d,
//! h2·q = v·d (H g lies on the axis) and h3·q = a3 + w·d,
//!
//! m'_pq = det(H) Σ_k (-1)^k C(n + k - 1, k) a3^(-n-k) ∫_R (u·d)^p (v·d)^q (w·d)^k dA,  n = p + q + 3,
//!
//! a series in |w·d| / a3, which is about the target's angular radius times
//! the ray's tilt (up to 0.02 for our targets at Z_d = 0.1 m, 150 px off
//! centre): [`EXTRA_ORDERS`] = 6 terms leave relative errors of 1e-9 (area) to 1e-8 (fifth order). The integrals are central moments of the real image of
//! order up to p + q + EXTRA_ORDERS.
//!
//! The tilt read in the virtual camera, cd_R_v = cd_R_c c_R_v, is turned back
//! by [`super::nn`].

use crate::moments::{CentralMoments, Moments};
use nalgebra::{Rotation3, Vector3};

/// Terms of the series beyond the moment order wanted.
pub const EXTRA_ORDERS: usize = 6;

/// The minimal rotation c_R_v taking the optical axis to the ray through the
/// normalized image point (x, y).
pub fn virtual_rotation(x: f64, y: f64) -> Rotation3<f64> {
    let ray = Vector3::new(x, y, 1.0).normalize();
    Rotation3::rotation_between(&Vector3::z(), &ray).unwrap_or_else(Rotation3::identity)
}

/// The view re-centred: the virtual rotation c_R_v towards the centroid of
/// `mu` and the central moments, of order `order`, the virtual camera sees
/// ([`virtual_rotation`], [`rotate_view`]). What the re-centred grid records
/// and what the network estimator reads.
pub fn recentre(mu: &CentralMoments, order: usize) -> Result<(Rotation3<f64>, CentralMoments), crate::moments::MomentError> {
    let c_r_v = virtual_rotation(mu.xg(), mu.yg());
    Ok((c_r_v, rotate_view(mu, &c_r_v, order)?))
}

/// Largest moment order [`rotate_view`] produces.
pub const MAX_ORDER: usize = 5;
/// Coefficients of a homogeneous polynomial of degree < N in (dx, dy):
/// c[i] multiplies dx^i dy^(deg - i).
const N: usize = MAX_ORDER + EXTRA_ORDERS + 1;

/// (a dx + b dy)^k for k <= kmax, as coefficient rows of degree k.
fn linear_powers(a: f64, b: f64, kmax: usize) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    out[0][0] = 1.0;
    for k in 1..=kmax {
        for i in 0..=k {
            let from_dx = if i > 0 { a * out[k - 1][i - 1] } else { 0.0 };
            let from_dy = if i < k { b * out[k - 1][i] } else { 0.0 };
            out[k][i] = from_dx + from_dy;
        }
    }
    out
}

/// The central moments, of order `order` (<= [`MAX_ORDER`]), of the image
/// seen by the camera turned by `c_r_v`, from the central moments `mu` of the
/// real image (order >= `order` + [`EXTRA_ORDERS`]).
pub fn rotate_view(mu: &CentralMoments, c_r_v: &Rotation3<f64>, order: usize) -> Result<CentralMoments, crate::moments::MomentError> {
    let order = order.min(MAX_ORDER);
    mu.require_order(order + EXTRA_ORDERS)?;
    let h = c_r_v.matrix().transpose();
    let g = Vector3::new(mu.xg(), mu.yg(), 1.0);
    let row = |r: usize| Vector3::new(h[(r, 0)], h[(r, 1)], h[(r, 2)]);
    let (h1, h2, h3) = (row(0), row(1), row(2));
    let a3 = h3.dot(&g);
    let (x0, y0) = (h1.dot(&g) / a3, h2.dot(&g) / a3);
    // Moments about H(g) = (x0, y0): X - x0 = (h1 - x0 h3)·q / h3·q, and
    // (h1 - x0 h3)·(g, 1) = 0, so the numerators are linear in d.
    let u = h1 - h3 * x0;
    let v = h2 - h3 * y0;
    let det = h.determinant();
    let pu = linear_powers(u.x, u.y, order);
    let pv = linear_powers(v.x, v.y, order);
    // The series' factor folded in: (-1)^k (w·d / a3)^k.
    let pw = linear_powers(-h3.x / a3, -h3.y / a3, EXTRA_ORDERS);
    // mus[m][i] = mu(i, m - i).
    let top = order + EXTRA_ORDERS;
    let mut mus = [[0.0; N]; N];
    for (m, row) in mus.iter_mut().enumerate().take(top + 1) {
        for (i, x) in row.iter_mut().enumerate().take(m + 1) {
            *x = mu.mu(i, m - i);
        }
    }
    let mut data = vec![0.0; (order + 1) * (order + 2) / 2];
    for tot in 0..=order {
        for q in 0..=tot {
            let p = tot - q;
            // base = (u·d)^p (v·d)^q, degree p + q.
            let mut base = [0.0; N];
            for i in 0..=p {
                for j in 0..=q {
                    base[i + j] += pu[p][i] * pv[q][j];
                }
            }
            let n = (p + q + 3) as f64;
            let mut sum = 0.0;
            let mut binom = 1.0; // C(n + k - 1, k)
            for (k, wk) in pw.iter().enumerate().take(EXTRA_ORDERS + 1) {
                if k > 0 {
                    binom *= (n + k as f64 - 1.0) / k as f64;
                }
                let m = &mus[tot + k];
                let mut integral = 0.0;
                for i in 0..=tot {
                    for j in 0..=k {
                        integral += base[i] * wk[j] * m[i + j];
                    }
                }
                sum += binom * integral;
            }
            data[crate::moments::triangle_index(p, q)] = det * a3.powi(-(p as i32 + q as i32 + 3)) * sum;
        }
    }
    // Raw moments about (x0, y0); the central moments need no shift back,
    // only the centroid does.
    let m = Moments::from_data(order, data);
    let c = CentralMoments::from_raw(&m)?;
    let (xg, yg) = (c.xg() + x0, c.yg() + y0);
    Ok(c.with_centroid(xg, yg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::estimator::pose::{Tilt, view_pose};
    use crate::source::{ExactCamera, MomentSource};
    use crate::target::Target;

    /// Rotating the moments equals rendering the rotated camera.
    #[test]
    fn rotated_moments_match_the_rotated_render() {
        let src = ExactCamera { cam: Intrinsics::default() };
        let t = Target::whale().unwrap();
        let c_t_o = view_pose(Tilt::from_deg(25.0, -30.0), 0.13, -0.1, 0.1);
        let mu = CentralMoments::from_raw(&src.moments(&t, &c_t_o, 11).unwrap()).unwrap();
        let c_r_v = virtual_rotation(mu.xg(), mu.yg());
        let got = rotate_view(&mu, &c_r_v, 5).unwrap();
        let v_t_o = nalgebra::Isometry3::from_parts(
            (c_r_v.inverse() * c_t_o.translation.vector).into(),
            nalgebra::UnitQuaternion::from_rotation_matrix(&c_r_v.inverse()) * c_t_o.rotation,
        );
        let want = CentralMoments::from_raw(&src.moments(&t, &v_t_o, 5).unwrap()).unwrap();
        assert!(want.xg().abs() < 5e-3 && want.yg().abs() < 5e-3, "recentred: {} {}", want.xg(), want.yg());
        assert!((got.xg() - want.xg()).abs() < 1e-11 && (got.yg() - want.yg()).abs() < 1e-11);
        for i in 0..=5usize {
            for j in 0..=5 - i {
                if i + j < 2 {
                    continue;
                }
                // The moment's natural scale: a (mu20 / a)^((i+j)/2).
                let scale = want.area() * (want.mu(2, 0) / want.area()).powf((i + j) as f64 / 2.0);
                assert!((got.mu(i, j) - want.mu(i, j)).abs() < 1e-7 * scale, "mu{i}{j}: {} vs {}", got.mu(i, j), want.mu(i, j));
            }
        }
    }
}
