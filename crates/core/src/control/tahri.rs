//! The baseline of the paper's ref. \[5\] (Tahri-Chaumette 2005): features
//! s = [x_n, y_n, a_n, c_i, c_j, alpha] with the normalized area and centroid
//! a_n = Z* sqrt(a* / a), x_n = a_n x_g, y_n = a_n y_g, two invariants c_i, c_j
//! (c4, c6 for the star and c9, c10 for the whale, as the paper's Tables 3-4,
//! or S_x, S_y, \[5\]'s choice for centrally symmetric objects).
//!
//! Interaction rows by the product rule on the exact rows of x_g, y_g, a:
//! L_an = -a_n/(2a) L_a, L_xn = a_n L_xg + x_g L_an, L_yn = a_n L_yg + y_g L_an.
//! (ViSP 3.5's vpFeatureMomentGravityCenterNormalized has -A x_n where -A x_n/2
//! belongs in the vx entry of L_xn; this form has no such slip.) The c rows
//! come from `moments::interaction::l_c`, those of S_x, S_y from
//! `moments::interaction::l_symmetric`.
//!
//! \[5\]'s users run this baseline in several forms ([`Variant`]): the
//! interaction matrix of the current view, the constant one of the desired
//! view (\[5\]'s experiments), or their mean; the plane of the desired view
//! (A = B = 0, C = 1/Z*: what a real camera knows) or the true one (an
//! oracle ablation); the paper's invariants or S_x, S_y.

use super::ControlError;
use crate::moments::interaction::{Row, l_alpha, l_area, l_c, l_symmetric, l_xg, l_yg};
use crate::moments::{CentralMoments, Invariants, symmetric_invariants_of};
use crate::plane::Plane;
use crate::target::Target;
use nalgebra::{Matrix6, Vector6};

/// Which two invariants serve for w_x, w_y: 1-based indices into ViSP's
/// vpMomentCInvariant values, 1..=10 for c_1..c_10, 11, 12 for S_x, S_y and
/// 13, 14 for P_x, P_y ([`crate::moments::symmetric_invariants`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InvariantPair(pub usize, pub usize);

impl InvariantPair {
    /// c4, c6: the pair the paper's Table 3 gives for \[5\] on the star.
    pub const STAR: Self = Self(4, 6);
    /// c9, c10: the pair of Table 4 for the whale.
    pub const WHALE: Self = Self(9, 10);
    /// S_x, S_y: \[5\]'s invariants for centrally symmetric objects.
    pub const SXSY: Self = Self(11, 12);

    /// The paper's pair for a target, by its symmetry: the star's c4, c6
    /// for a centrally symmetric outline ([`Target::is_centrally_symmetric`]),
    /// the whale's c9, c10 for any other.
    pub fn for_target(target: &Target) -> Self {
        if target.is_centrally_symmetric() { Self::STAR } else { Self::WHALE }
    }

    fn check(self) -> Result<(), ControlError> {
        for k in [self.0, self.1] {
            if !(1..=14).contains(&k) {
                return Err(ControlError::NoSuchInvariant(k));
            }
        }
        Ok(())
    }
}

/// Which interaction matrix the law inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Interaction {
    /// L(s, plane) of the current view.
    Current,
    /// The constant L* of the desired view, as in \[5\]'s experiments.
    Desired,
    /// (L + L*) / 2.
    Mean,
}

/// Which plane 1/Z = A x + B y + C enters the current interaction matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlaneChoice {
    /// The desired plane A = B = 0, C = 1/Z*: all a camera knows.
    Desired,
    /// The true plane of the current view (an oracle: an ablation).
    True,
}

/// Which invariants fill the slots of w_x, w_y.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InvariantChoice {
    /// The paper's Tables 3-4 ([`InvariantPair::for_target`]).
    Paper,
    /// S_x, S_y ([`InvariantPair::SXSY`]).
    Symmetric,
}

/// One form of the baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Variant {
    pub interaction: Interaction,
    pub plane: PlaneChoice,
    pub invariants: InvariantChoice,
}

impl Variant {
    /// The pair of invariants this variant uses, given the paper's pair for the target.
    pub fn pair(self, paper: InvariantPair) -> InvariantPair {
        match self.invariants {
            InvariantChoice::Paper => paper,
            InvariantChoice::Symmetric => InvariantPair::SXSY,
        }
    }

    /// The matrix the law inverts from the current L and the desired L*:
    /// L, L* or (L + L*)/2.
    pub fn combine(self, l: &Matrix6<f64>, l_star: &Matrix6<f64>) -> Matrix6<f64> {
        match self.interaction {
            Interaction::Current => *l,
            Interaction::Desired => *l_star,
            Interaction::Mean => (l + l_star) * 0.5,
        }
    }
}

/// a_n = Z* sqrt(a*/a), with a* the desired area and Z* the desired depth.
pub fn normalized_area(a: f64, a_star: f64, z_star: f64) -> f64 {
    z_star * (a_star / a).sqrt()
}

/// The 14 invariant values ViSP's vpMomentCInvariant holds: c_1..c_10, S_x, S_y, P_x, P_y.
fn invariant_values(mu: &CentralMoments) -> Result<[f64; 14], ControlError> {
    let c = Invariants::from_central(mu)?.c();
    let s = symmetric_invariants_of(mu)?;
    Ok(std::array::from_fn(|k| if k < 10 { c[k] } else { s[k - 10] }))
}

/// The rows of [`invariant_values`].
fn invariant_rows(mu: &CentralMoments, plane: &Plane, pair: InvariantPair) -> Result<(Row, Row), ControlError> {
    let need_c = pair.0 <= 10 || pair.1 <= 10;
    let need_s = pair.0 > 10 || pair.1 > 10;
    let lc = if need_c { Some(l_c(mu, plane)?) } else { None };
    let ls = if need_s { Some(l_symmetric(mu, plane)?) } else { None };
    let pick = |k: usize| if k <= 10 { lc.as_ref().map(|r| r[k - 1]) } else { ls.as_ref().map(|r| r[k - 11]) };
    match (pick(pair.0), pick(pair.1)) {
        (Some(a), Some(b)) => Ok((a, b)),
        _ => Err(ControlError::NotFinite),
    }
}

/// s = [x_n, y_n, a_n, c_i, c_j, alpha] (the pair's two invariants in slots 4, 5).
pub fn features(mu: &CentralMoments, pair: InvariantPair, a_star: f64, z_star: f64) -> Result<Vector6<f64>, ControlError> {
    pair.check()?;
    let an = normalized_area(mu.area(), a_star, z_star);
    let c = invariant_values(mu)?;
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
    pair.check()?;
    let an = normalized_area(mu.area(), a_star, z_star);
    let l_an = l_area(mu, plane) * (-an / (2.0 * mu.area()));
    let l_xn = l_xg(mu, plane)? * an + l_an * mu.xg();
    let l_yn = l_yg(mu, plane)? * an + l_an * mu.yg();
    let (li, lj) = invariant_rows(mu, plane, pair)?;
    Ok(Matrix6::from_rows(&[l_xn, l_yn, l_an, li, lj, l_alpha(mu, plane)?]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invariant_indices_outside_1_to_14_are_errors() {
        let sq = [[0.0, 0.0], [0.02, 0.0], [0.02, 0.01], [0.0, 0.01]].map(|p| crate::camera::NormalizedPoint::new(p[0], p[1]));
        let mu = CentralMoments::from_polygon(&sq, 6).unwrap();
        assert_eq!(features(&mu, InvariantPair(0, 3), 1e-4, 0.1), Err(ControlError::NoSuchInvariant(0)));
        assert_eq!(interaction(&mu, &Plane::fronto_parallel(0.1), InvariantPair(4, 15), 1e-4, 0.1), Err(ControlError::NoSuchInvariant(15)));
    }

    #[test]
    fn mean_is_the_average_of_current_and_desired() {
        let (l, ls) = (Matrix6::identity() * 2.0, Matrix6::identity() * 4.0);
        let v = |interaction| Variant { interaction, plane: PlaneChoice::Desired, invariants: InvariantChoice::Paper };
        assert_eq!(v(Interaction::Mean).combine(&l, &ls), Matrix6::identity() * 3.0);
        assert_eq!(v(Interaction::Desired).combine(&l, &ls), ls);
        assert_eq!(v(Interaction::Current).combine(&l, &ls), l);
    }
}
