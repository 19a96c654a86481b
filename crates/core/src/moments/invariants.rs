//! The moment invariants I_1..I_15 and their ratios c_1..c_10 of
//! Tahri-Chaumette 2005, as ViSP's vpMomentCInvariant codes them.
//!
//! Every I_k is a polynomial in the central moments of one order that is
//! invariant to rotation about the optical axis; the ratios c_k of two I_k of
//! the same order and degree are also invariant to translation and scale.

use super::dual::Scalar;
use super::{CentralMoments, MomentError};

/// I_1..I_15 (`i[k-1]` = I_k), with the scalar type of the moments: `f64` for
/// values, [`super::dual::Dual6`] for values with their interaction rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Invariants<T> {
    pub i: [T; 15],
}

impl Invariants<f64> {
    /// The invariants of a region; needs central moments of order 5.
    pub fn from_central(mu: &CentralMoments) -> Result<Self, MomentError> {
        mu.require_order(5)?;
        Ok(Self::compute(&|i, j| mu.mu(i, j)))
    }
}

impl<T: Scalar> Invariants<T> {
    /// I_1..I_15 from the central moments mu(i, j), i + j <= 5.
    pub fn compute(mu: &impl Fn(usize, usize) -> T) -> Self {
        let (m20, m11, m02) = (mu(2, 0), mu(1, 1), mu(0, 2));
        let (m30, m21, m12, m03) = (mu(3, 0), mu(2, 1), mu(1, 2), mu(0, 3));
        let sq = |x: T| x * x;
        // I_1 = mu11^2 - mu20 mu02
        let i1 = m11 * m11 - m20 * m02;
        // I_2 = (mu20 - mu02)^2 + 4 mu11^2
        let i2 = sq(m20 - m02) + m11 * m11 * 4.0;
        // I_3 = (mu30 - 3 mu12)^2 + (mu03 - 3 mu21)^2
        let i3 = sq(m30 - m12 * 3.0) + sq(m03 - m21 * 3.0);
        // I_4 = (mu30 + mu12)^2 + (mu21 + mu03)^2
        let i4 = sq(m30 + m12) + sq(m21 + m03);
        let (m40, m31, m22, m13, m04) = (mu(4, 0), mu(3, 1), mu(2, 2), mu(1, 3), mu(0, 4));
        let (m50, m41, m32, m23, m14, m05) = (mu(5, 0), mu(4, 1), mu(3, 2), mu(2, 3), mu(1, 4), mu(0, 5));
        // Third order, quartic (ViSP vpMomentCInvariant::computeI, after Tahri-Chaumette 2005).
        // I_5 = -mu30^2 mu03^2 + (-4 mu12^3 + 6 mu21 mu12 mu03) mu30 - 4 mu21^3 mu03 + 3 mu21^2 mu12^2
        let i5 = -(sq(m30) * sq(m03)) + (m12 * m12 * m12 * -4.0 + m21 * m12 * m03 * 6.0) * m30 - m21 * m21 * m21 * m03 * 4.0
            + sq(m21) * sq(m12) * 3.0;
        // I_6 = 3 mu12^4 + 2 mu30 mu12^3 + (3 mu30^2 - 6 mu03 mu21) mu12^2
        //       - 6 mu30 mu21 (mu21 + mu03) mu12 + 2 mu30^2 mu03^2 + 2 mu21^3 mu03 + 3 mu21^2 mu03^2 + 3 mu21^4
        let i6 = sq(sq(m12)) * 3.0 + m30 * m12 * m12 * m12 * 2.0 + (sq(m30) * 3.0 - m03 * m21 * 6.0) * sq(m12)
            - m30 * m21 * (m21 + m03) * m12 * 6.0
            + sq(m30) * sq(m03) * 2.0
            + m21 * m21 * m21 * m03 * 2.0
            + sq(m21) * sq(m03) * 3.0
            + sq(sq(m21)) * 3.0;
        // I_7 = (3 mu21 + 2 mu03) mu12^3 + 3 mu30 (mu03 + 2 mu21) mu12^2
        //       - 3 mu21 (mu30 + mu03 + mu21)(-mu30 + mu03 + mu21) mu12
        //       + mu30 (-mu30^2 mu03 - 2 mu21^3 - 3 mu03 mu21^2 + mu03^3)
        let i7 = (m21 * 3.0 + m03 * 2.0) * m12 * m12 * m12 + m30 * (m03 + m21 * 2.0) * sq(m12) * 3.0
            - m21 * (m30 + m03 + m21) * (-m30 + m03 + m21) * m12 * 3.0
            + m30 * (-(sq(m30) * m03) - m21 * m21 * m21 * 2.0 - m03 * sq(m21) * 3.0 + m03 * m03 * m03);
        // I_8 = 3 mu03 mu21^3 - 2 mu03^2 mu21^2 + mu21^2 mu30^2 + 3 mu12^2 mu03 mu21 - mu03 mu21 mu30^2
        //       - mu03^3 mu21 + 3 mu12^3 mu30 - 2 mu12^2 mu30^2 + mu12^2 mu03^2 - mu12 mu30^3
        //       - mu12 mu30 mu03^2 + 3 mu12 mu30 mu21^2 - 6 mu12 mu30 mu03 mu21
        let i8 = m03 * m21 * m21 * m21 * 3.0 - sq(m03) * sq(m21) * 2.0 + sq(m21) * sq(m30) + sq(m12) * m03 * m21 * 3.0
            - m03 * m21 * sq(m30)
            - m03 * m03 * m03 * m21
            + m12 * m12 * m12 * m30 * 3.0
            - sq(m12) * sq(m30) * 2.0
            + sq(m12) * sq(m03)
            - m12 * m30 * m30 * m30
            - m12 * m30 * sq(m03)
            + m12 * m30 * sq(m21) * 3.0
            - m12 * m30 * m03 * m21 * 6.0;
        // I_9 = (mu03^2 + 3 mu03 mu21 + mu30^2 + 3 mu30 mu12)^2
        let i9 = sq(sq(m03) + m03 * m21 * 3.0 + sq(m30) + m30 * m12 * 3.0);
        // Fourth order, quadratic.
        // I_10 = mu40 mu04 - 4 mu31 mu13 + 3 mu22^2
        let i10 = m40 * m04 - m31 * m13 * 4.0 + sq(m22) * 3.0;
        // I_11 = 3 mu13^2 + 2 mu31 mu13 - 3 (mu40 + mu04) mu22 - 2 mu40 mu04 + 3 mu31^2
        // (ViSP issue 661 proposed (3 mu40 - 3 mu04) mu22 instead; that form is not
        // invariant to a 90-degree rotation, this one is: see the invariance tests.)
        let i11 = sq(m13) * 3.0 + m31 * m13 * 2.0 - (m40 + m04) * m22 * 3.0 - m40 * m04 * 2.0 + sq(m31) * 3.0;
        // I_12 = 3 mu04^2 + (2 mu40 + 12 mu22) mu04 + 3 mu40^2 + 12 mu40 mu22 + 16 mu31 mu13
        let i12 = sq(m04) * 3.0 + (m40 * 2.0 + m22 * 12.0) * m04 + sq(m40) * 3.0 + m40 * m22 * 12.0 + m31 * m13 * 16.0;
        // Fifth order, quadratic: |c32|^2, |c41|^2, |c50|^2 of the complex moments.
        // I_13 = (mu50 + 2 mu32 + mu14)^2 + (mu05 + 2 mu23 + mu41)^2
        let i13 = sq(m50 + m32 * 2.0 + m14) + sq(m05 + m23 * 2.0 + m41);
        // I_14 = (mu50 - 2 mu32 - 3 mu14)^2 + (mu05 - 2 mu23 - 3 mu41)^2
        let i14 = sq(m50 - m32 * 2.0 - m14 * 3.0) + sq(m05 - m23 * 2.0 - m41 * 3.0);
        // I_15 = (mu50 - 10 mu32 + 5 mu14)^2 + (mu05 - 10 mu23 + 5 mu41)^2
        let i15 = sq(m50 - m32 * 10.0 + m14 * 5.0) + sq(m05 - m23 * 10.0 + m41 * 5.0);
        Self { i: [i1, i2, i3, i4, i5, i6, i7, i8, i9, i10, i11, i12, i13, i14, i15] }
    }

    /// c_1..c_10 (Tahri-Chaumette 2005; the paper's eq. 21 with its c3 typo
    /// corrected):
    ///
    /// c1 = I1/I2, c2 = I3/I4, c3 = I5/I6, c4 = I7/I6, c5 = I8/I6, c6 = I9/I6,
    /// c7 = I11/I10, c8 = I12/I10, c9 = I13/I15, c10 = I14/I15.
    pub fn c(&self) -> [T; 10] {
        let i = |k: usize| self.i[k - 1];
        [
            i(1) / i(2),
            i(3) / i(4),
            i(5) / i(6),
            i(7) / i(6),
            i(8) / i(6),
            i(9) / i(6),
            i(11) / i(10),
            i(12) / i(10),
            i(13) / i(15),
            i(14) / i(15),
        ]
    }
}

/// Tahri-Chaumette 2005's invariants for centrally symmetric objects, S_x and
/// S_y, with P_x and P_y, as ViSP's vpMomentCInvariant defines them (its
/// values 11-14), from the complex moments of orders 2 and 3:
///
/// ```text
/// c1 = mu20 - mu02,  s1 = 2 mu11           (order 2)
/// c2 = mu03 - 3 mu21, s2 = mu30 - 3 mu12   (order 3)
/// c3 = c1^2 - s1^2,  s3 = 2 s1 c1          (order 2, squared)
/// I1' = c1^2 + s1^2,  I2' = c2^2 + s2^2,  I3' = mu20 + mu02
/// K   = I1' I3'^(3/2) / sqrt(a)
/// S_x = (c2 c3 + s2 s3) / K,  S_y = (s2 c3 - c2 s3) / K
/// P_x = I1' / I3'^2,  P_y = a I2' / I3'^3
/// ```
///
/// with a = mu00 (a dense region). S_x and S_y are linear in the third-order
/// moments, so they vanish, with a regular interaction row, where a centrally
/// symmetric object is seen fronto-parallel: there c4 and c6, ratios of
/// quartics in those moments, are 0/0. ViSP's normalized form of S_x, S_y
/// (`isSxSyfromNormalizedMoments`) is the same quantity: its normalizations
/// cancel. Returns [S_x, S_y, P_x, P_y]; needs central moments of order 3.
pub fn symmetric_invariants<T: Scalar>(mu: &impl Fn(usize, usize) -> T) -> [T; 4] {
    let (m20, m11, m02) = (mu(2, 0), mu(1, 1), mu(0, 2));
    let (m30, m21, m12, m03) = (mu(3, 0), mu(2, 1), mu(1, 2), mu(0, 3));
    let a = mu(0, 0);
    let (c1, s1) = (m20 - m02, m11 * 2.0);
    let (c2, s2) = (m03 - m21 * 3.0, m30 - m12 * 3.0);
    let (c3, s3) = (c1 * c1 - s1 * s1, s1 * c1 * 2.0);
    let (i1, i2, i3) = (c1 * c1 + s1 * s1, c2 * c2 + s2 * s2, m20 + m02);
    let k = i1 * i3 * i3.sqrt() / a.sqrt();
    [(c2 * c3 + s2 * s3) / k, (s2 * c3 - c2 * s3) / k, i1 / (i3 * i3), a * i2 / (i3 * i3 * i3)]
}

/// [`symmetric_invariants`] of a region, in f64.
pub fn symmetric_invariants_of(mu: &CentralMoments) -> Result<[f64; 4], MomentError> {
    mu.require_order(3)?;
    Ok(symmetric_invariants(&|i, j| mu.mu(i, j)))
}
