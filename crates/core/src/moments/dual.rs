//! Forward-mode dual numbers with six tangents: the value of a quantity and its
//! interaction-matrix row, carried together through arithmetic.
//!
//! If every central moment mu_pq enters as `Dual6 { v: mu_pq, d: L_mu_pq }`, any
//! rational function f(mu) computed with these numbers comes out as
//! `Dual6 { v: f, d: Σ ∂f/∂mu_pq L_mu_pq }`, which is L_f by the chain rule, exact
//! to rounding. The invariants' interaction matrices are computed this way, so
//! each invariant is written once, as a formula in the mu_pq.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic an invariant formula needs; implemented by `f64` and [`Dual6`].
pub trait Scalar:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self> + Mul<f64, Output = Self>
{
    /// The plain value.
    fn value(self) -> f64;

    /// The square root, sqrt(x) (for a dual number: (sqrt v, d / (2 sqrt v))).
    fn sqrt(self) -> Self;
}

impl Scalar for f64 {
    fn value(self) -> f64 {
        self
    }

    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// A value `v` with its derivatives `d` along the six components of the camera
/// twist [vx, vy, vz, wx, wy, wz].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual6 {
    pub v: f64,
    pub d: [f64; 6],
}

impl Dual6 {
    pub fn new(v: f64, d: [f64; 6]) -> Self {
        Self { v, d }
    }

    fn map2(self, o: Self, dv: impl Fn(f64, f64) -> f64) -> [f64; 6] {
        std::array::from_fn(|k| dv(self.d[k], o.d[k]))
    }
}

impl Scalar for Dual6 {
    fn value(self) -> f64 {
        self.v
    }

    /// (sqrt u)' = u' / (2 sqrt u).
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        Self { v: r, d: self.d.map(|x| x / (2.0 * r)) }
    }
}

impl Add for Dual6 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self { v: self.v + o.v, d: self.map2(o, |a, b| a + b) }
    }
}

impl Sub for Dual6 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self { v: self.v - o.v, d: self.map2(o, |a, b| a - b) }
    }
}

#[allow(clippy::suspicious_arithmetic_impl)] // the product rule
impl Mul for Dual6 {
    type Output = Self;
    /// (u v)' = u' v + u v'.
    fn mul(self, o: Self) -> Self {
        let (u, v) = (self.v, o.v);
        Self { v: u * v, d: self.map2(o, |du, dv| du * v + u * dv) }
    }
}

#[allow(clippy::suspicious_arithmetic_impl)] // the quotient rule
impl Div for Dual6 {
    type Output = Self;
    /// (u / v)' = (u' v - u v') / v^2.
    fn div(self, o: Self) -> Self {
        let (u, v) = (self.v, o.v);
        Self { v: u / v, d: self.map2(o, |du, dv| (du * v - u * dv) / (v * v)) }
    }
}

impl Neg for Dual6 {
    type Output = Self;
    fn neg(self) -> Self {
        Self { v: -self.v, d: self.d.map(|x| -x) }
    }
}

impl Mul<f64> for Dual6 {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self { v: self.v * k, d: self.d.map(|x| x * k) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotient_rule() {
        let u = Dual6::new(3.0, [1.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
        let v = Dual6::new(2.0, [0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        let f = (u * u - v) / v * 2.0;
        // f = 2(u^2 - v)/v = 2u^2/v - 2
        assert_eq!(f.v, 7.0);
        // df/du = 4u/v = 6, df/dv = -2u^2/v^2 = -4.5
        assert_eq!(f.d, [6.0, -4.5, 0.0, 0.0, 0.0, 12.0 - 4.5]);
    }
}
