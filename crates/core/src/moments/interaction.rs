//! Interaction matrices of moment features: ṡ = L_s v_c, where
//! v_c = [v; ω] = [vx, vy, vz, wx, wy, wz] is the camera's twist expressed in
//! the camera frame (the velocity of its origin and its angular velocity), for
//! a dense planar object on the plane 1/Z = A x + B y + C.
//!
//! All formulas are Chaumette 2004 (T-RO 20(4), Sec. III-IV) unless said.
//! Rows are in twist order; each formula is written once, for all indices,
//! with moments of negative index read as zero.

use super::dual::Dual6;
use super::invariants::symmetric_invariants;
use super::{CentralMoments, Invariants, MomentError, Moments};
use crate::plane::Plane;
use nalgebra::RowVector6;

/// One interaction-matrix row, in twist order [vx, vy, vz, wx, wy, wz].
pub type Row = RowVector6<f64>;

fn row(v: [f64; 6]) -> Row {
    Row::from_row_slice(&v)
}

/// L of the raw moment m_ij (Chaumette 2004, eq. 10/11):
///
/// ```text
/// m_vx = -i (A m_ij + B m_{i-1,j+1} + C m_{i-1,j}) - A m_ij
/// m_vy = -j (A m_{i+1,j-1} + B m_ij + C m_{i,j-1}) - B m_ij
/// m_vz = (i+j+3)(A m_{i+1,j} + B m_{i,j+1} + C m_ij) - C m_ij
/// m_wx = (i+j+3) m_{i,j+1} + j m_{i,j-1}
/// m_wy = -(i+j+3) m_{i+1,j} - i m_{i-1,j}
/// m_wz = i m_{i-1,j+1} - j m_{i+1,j-1}
/// ```
///
/// Needs moments of order i + j + 1.
pub fn l_m(m: &Moments, plane: &Plane, i: usize, j: usize) -> Result<Row, MomentError> {
    let need = i + j + 1;
    if m.order() < need {
        return Err(MomentError::OrderTooLow { needed: need, have: m.order() });
    }
    let (i, j) = (i as i64, j as i64);
    let (fi, fj, k) = (i as f64, j as f64, (i + j + 3) as f64);
    let g = |p: i64, q: i64| m.get(p, q);
    let Plane { a, b, c } = *plane;
    Ok(row([
        -fi * (a * g(i, j) + b * g(i - 1, j + 1) + c * g(i - 1, j)) - a * g(i, j),
        -fj * (a * g(i + 1, j - 1) + b * g(i, j) + c * g(i, j - 1)) - b * g(i, j),
        k * (a * g(i + 1, j) + b * g(i, j + 1) + c * g(i, j)) - c * g(i, j),
        k * g(i, j + 1) + fj * g(i, j - 1),
        -k * g(i + 1, j) - fi * g(i - 1, j),
        fi * g(i - 1, j + 1) - fj * g(i + 1, j - 1),
    ]))
}

/// L of the central moment mu_ij (Chaumette 2004, eq. 14), with n_ij = mu_ij / a:
///
/// ```text
/// mu_vx = -(i+1) A mu_ij - i B mu_{i-1,j+1}
/// mu_vy = -j A mu_{i+1,j-1} - (j+1) B mu_ij
/// mu_vz = -A mu_wy + B mu_wx + (i+j+2) C mu_ij
/// mu_wx = (i+j+3) mu_{i,j+1} + i x_g mu_{i-1,j+1} + (i+2j+3) y_g mu_ij
///         - 4 i n11 mu_{i-1,j} - 4 j n02 mu_{i,j-1}
/// mu_wy = -(i+j+3) mu_{i+1,j} - (2i+j+3) x_g mu_ij - j y_g mu_{i+1,j-1}
///         + 4 i n20 mu_{i-1,j} + 4 j n11 mu_{i,j-1}
/// mu_wz = i mu_{i-1,j+1} - j mu_{i+1,j-1}
/// ```
///
/// Needs central moments of order max(i + j + 1, 2).
pub fn l_mu(mu: &CentralMoments, plane: &Plane, i: usize, j: usize) -> Result<Row, MomentError> {
    mu.require_order((i + j + 1).max(2))?;
    let (i, j) = (i as i64, j as i64);
    let (fi, fj) = (i as f64, j as f64);
    let g = |p: i64, q: i64| mu.get(p, q);
    let (xg, yg) = (mu.xg(), mu.yg());
    let (n20, n11, n02) = (mu.n(2, 0), mu.n(1, 1), mu.n(0, 2));
    let Plane { a, b, c } = *plane;
    let wx = (fi + fj + 3.0) * g(i, j + 1) + fi * xg * g(i - 1, j + 1) + (fi + 2.0 * fj + 3.0) * yg * g(i, j)
        - 4.0 * fi * n11 * g(i - 1, j)
        - 4.0 * fj * n02 * g(i, j - 1);
    let wy = -(fi + fj + 3.0) * g(i + 1, j) - (2.0 * fi + fj + 3.0) * xg * g(i, j) - fj * yg * g(i + 1, j - 1)
        + 4.0 * fi * n20 * g(i - 1, j)
        + 4.0 * fj * n11 * g(i, j - 1);
    Ok(row([
        -(fi + 1.0) * a * g(i, j) - fi * b * g(i - 1, j + 1),
        -fj * a * g(i + 1, j - 1) - (fj + 1.0) * b * g(i, j),
        -a * wy + b * wx + (fi + fj + 2.0) * c * g(i, j),
        wx,
        wy,
        fi * g(i - 1, j + 1) - fj * g(i + 1, j - 1),
    ]))
}

/// 1/Z_g = A x_g + B y_g + C, the inverse depth at the image centroid.
fn inverse_depth_g(mu: &CentralMoments, plane: &Plane) -> f64 {
    plane.inverse_depth(mu.xg(), mu.yg())
}

/// L of x_g (Chaumette 2004, eq. 18), n_ij = mu_ij / a:
///
/// `[-1/Z_g, 0, x_g/Z_g + 4(A n20 + B n11), x_g y_g + 4 n11, -(1 + x_g^2 + 4 n20), y_g]`
pub fn l_xg(mu: &CentralMoments, plane: &Plane) -> Result<Row, MomentError> {
    mu.require_order(2)?;
    let (xg, yg, iz) = (mu.xg(), mu.yg(), inverse_depth_g(mu, plane));
    let (n20, n11) = (mu.n(2, 0), mu.n(1, 1));
    Ok(row([-iz, 0.0, xg * iz + 4.0 * (plane.a * n20 + plane.b * n11), xg * yg + 4.0 * n11, -(1.0 + xg * xg + 4.0 * n20), yg]))
}

/// L of y_g (Chaumette 2004, eq. 18):
///
/// `[0, -1/Z_g, y_g/Z_g + 4(A n11 + B n02), 1 + y_g^2 + 4 n02, -x_g y_g - 4 n11, -x_g]`
pub fn l_yg(mu: &CentralMoments, plane: &Plane) -> Result<Row, MomentError> {
    mu.require_order(2)?;
    let (xg, yg, iz) = (mu.xg(), mu.yg(), inverse_depth_g(mu, plane));
    let (n11, n02) = (mu.n(1, 1), mu.n(0, 2));
    Ok(row([0.0, -iz, yg * iz + 4.0 * (plane.a * n11 + plane.b * n02), 1.0 + yg * yg + 4.0 * n02, -xg * yg - 4.0 * n11, -xg]))
}

/// L of the area a = m00 (Chaumette 2004, eq. 19):
///
/// `[-a A, -a B, a (3/Z_g - C), 3 a y_g, -3 a x_g, 0]`
pub fn l_area(mu: &CentralMoments, plane: &Plane) -> Row {
    let (a, xg, yg, iz) = (mu.area(), mu.xg(), mu.yg(), inverse_depth_g(mu, plane));
    row([-a * plane.a, -a * plane.b, a * (3.0 * iz - plane.c), 3.0 * a * yg, -3.0 * a * xg, 0.0])
}

/// L of alpha = 1/2 atan2(2 mu11, mu20 - mu02) (Chaumette 2004, eq. 27):
///
/// ```text
/// L_alpha = [alpha_vx, alpha_vy, alpha_vz, -b x_g + a y_g + d, a x_g - c y_g + e, -1]
/// alpha_vx = a A + b B,  alpha_vy = -c A - a B,  alpha_vz = -A alpha_wy + B alpha_wx
/// a = mu11 (mu20 + mu02) / Δ
/// b = (2 mu11^2 + mu02 (mu02 - mu20)) / Δ
/// c = (2 mu11^2 + mu20 (mu20 - mu02)) / Δ
/// d = 5 (mu12 (mu20 - mu02) + mu11 (mu03 - mu21)) / Δ
/// e = 5 (mu21 (mu02 - mu20) + mu11 (mu30 - mu12)) / Δ
/// Δ = (mu20 - mu02)^2 + 4 mu11^2
/// ```
///
/// Errors when alpha itself is ill-defined (Δ negligible; see
/// [`CentralMoments::alpha`]): the row would be made of noise over noise.
pub fn l_alpha(mu: &CentralMoments, plane: &Plane) -> Result<Row, MomentError> {
    mu.require_order(3)?;
    let (m20, m02, m11) = (mu.mu(2, 0), mu.mu(0, 2), mu.mu(1, 1));
    let (m30, m21, m12, m03) = (mu.mu(3, 0), mu.mu(2, 1), mu.mu(1, 2), mu.mu(0, 3));
    let delta = (m20 - m02).powi(2) + 4.0 * m11 * m11;
    let (xg, yg) = (mu.xg(), mu.yg());
    let a = m11 * (m20 + m02) / delta;
    let b = (2.0 * m11 * m11 + m02 * (m02 - m20)) / delta;
    let c = (2.0 * m11 * m11 + m20 * (m20 - m02)) / delta;
    let d = 5.0 * (m12 * (m20 - m02) + m11 * (m03 - m21)) / delta;
    let e = 5.0 * (m21 * (m02 - m20) + m11 * (m30 - m12)) / delta;
    let wx = -b * xg + a * yg + d;
    let wy = a * xg - c * yg + e;
    let p = plane;
    Ok(row([a * p.a + b * p.b, -c * p.a - a * p.b, -p.a * wy + p.b * wx, wx, wy, -1.0]))
}

/// The central moments of order <= 5 as dual numbers carrying their L rows.
fn dual_moments(mu: &CentralMoments, plane: &Plane) -> Result<impl Fn(usize, usize) -> Dual6, MomentError> {
    mu.require_order(6)?;
    let mut table = vec![[Dual6::new(0.0, [0.0; 6]); 6]; 6];
    for i in 0..=5usize {
        for j in 0..=5 - i {
            let l = l_mu(mu, plane, i, j)?;
            table[i][j] = Dual6::new(mu.mu(i, j), std::array::from_fn(|k| l[k]));
        }
    }
    Ok(move |i: usize, j: usize| table[i][j])
}

/// L of the invariants I_1..I_15 and of the ratios c_1..c_10 (Tahri-Chaumette
/// 2005), by the chain rule L_f = Σ ∂f/∂mu_pq L_mu_pq carried by dual numbers
/// (see [`super::dual`]). Needs central moments of order 6.
pub fn l_invariants(mu: &CentralMoments, plane: &Plane) -> Result<([Row; 15], [Row; 10]), MomentError> {
    let g = dual_moments(mu, plane)?;
    let dual = Invariants::<Dual6>::compute(&g);
    let to_row = |d: Dual6| row(d.d);
    Ok((dual.i.map(to_row), dual.c().map(to_row)))
}

/// L of c_1..c_10 only.
pub fn l_c(mu: &CentralMoments, plane: &Plane) -> Result<[Row; 10], MomentError> {
    Ok(l_invariants(mu, plane)?.1)
}

/// L of S_x, S_y, P_x, P_y ([`symmetric_invariants`]), by the chain rule
/// carried by dual numbers, as for the c_k. Needs central moments of order 6
/// (the dual table's order; the rows themselves use orders up to 4).
pub fn l_symmetric(mu: &CentralMoments, plane: &Plane) -> Result<[Row; 4], MomentError> {
    let g = dual_moments(mu, plane)?;
    Ok(symmetric_invariants(&g).map(|d| row(d.d)))
}
