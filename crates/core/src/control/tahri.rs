//! The baseline of the paper's ref. \[5\] (Tahri-Chaumette 2005): features
//! s = [x_n, y_n, a_n, c_i, c_j, alpha] with the normalized area and centroid
//! a_n = Z* sqrt(a* / a), x_n = a_n x_g, y_n = a_n y_g, two invariants c_i, c_j
//! (c4, c6 for the star and c9, c10 for the whale, as the paper's Tables 3-4).
//!
//! Interaction rows by the product rule on the exact rows of x_g, y_g, a:
//! L_an = -a_n/(2a) L_a, L_xn = a_n L_xg + x_g L_an, L_yn = a_n L_yg + y_g L_an.
//! (ViSP 3.5's vpFeatureMomentGravityCenterNormalized has -A x_n where -A x_n/2
//! belongs in the vx entry of L_xn; this form has no such slip.) The c rows
//! come from `moments::interaction::l_c`.

use super::ControlError;
use crate::moments::interaction::{l_alpha, l_area, l_c, l_xg, l_yg};
use crate::moments::{CentralMoments, Invariants};
use crate::plane::Plane;
use nalgebra::{Matrix6, Vector6};

/// Which two invariants serve for w_x, w_y (1-based k of c_k).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InvariantPair(pub usize, pub usize);

impl InvariantPair {
    /// c4, c6: the pair the paper's Table 3 gives for \[5\] on the star.
    pub const STAR: Self = Self(4, 6);
    /// c9, c10: the pair of Table 4 for the whale.
    pub const WHALE: Self = Self(9, 10);

    /// The paper's pair for a target: the star's, or else the whale's (for
    /// targets of the user's, the pair of the non-symmetric one).
    pub fn for_target(name: &str) -> Self {
        if name == "star" { Self::STAR } else { Self::WHALE }
    }
}

/// a_n = Z* sqrt(a*/a), with a* the desired area and Z* the desired depth.
pub fn normalized_area(a: f64, a_star: f64, z_star: f64) -> f64 {
    z_star * (a_star / a).sqrt()
}

/// s = [x_n, y_n, a_n, c_i, c_j, alpha].
pub fn features(mu: &CentralMoments, pair: InvariantPair, a_star: f64, z_star: f64) -> Result<Vector6<f64>, ControlError> {
    let an = normalized_area(mu.area(), a_star, z_star);
    let c = Invariants::from_central(mu)?.c();
    Ok(Vector6::new(an * mu.xg(), an * mu.yg(), an, c[pair.0 - 1], c[pair.1 - 1], mu.alpha()?))
}

/// The stacked interaction matrix of [`features`] for the given plane (the
/// baseline uses the desired plane A = B = 0, C = 1/Z*, as \[5\] does).
pub fn interaction(
    mu: &CentralMoments,
    plane: &Plane,
    pair: InvariantPair,
    a_star: f64,
    z_star: f64,
) -> Result<Matrix6<f64>, ControlError> {
    let an = normalized_area(mu.area(), a_star, z_star);
    let l_an = l_area(mu, plane) * (-an / (2.0 * mu.area()));
    let l_xn = l_xg(mu, plane)? * an + l_an * mu.xg();
    let l_yn = l_yg(mu, plane)? * an + l_an * mu.yg();
    let lc = l_c(mu, plane)?;
    Ok(Matrix6::from_rows(&[l_xn, l_yn, l_an, lc[pair.0 - 1], lc[pair.1 - 1], l_alpha(mu, plane)?]))
}
