//! The network estimator's reference quantities, tabulated over the reading.
//!
//! For a reading T = (beta, gamma), [`super::nn`] needs the grid's own view
//! of T: the sum phi(T) = theta_ref + alpha_ref of its roll and image
//! orientation (step 4 there), and its inputs x_ref(T) (to choose between the
//! two principal-frame readings). Computed exactly, each takes a few exact
//! polygon-moment evaluations of order 9 and their re-centring, about 60 us
//! (star) to 160 us (whale); twice an estimate. Neither depends on the
//! network's weights, only on the grid (target, camera, Z_d, re-centring)
//! and the inputs, so they are tabulated once, when the network is trained,
//! and stored in its file.
//!
//! The table holds f = (phi, x_ref) at the nodes beta_i, gamma_j = -H + i h,
//! -H + j h (i, j = 0..n-1, H = [`ReferenceTable::half_range_deg`]) and is
//! read by tensor-product cubic Lagrange interpolation on the 4 x 4 nodes
//! around T:
//!
//! f(T) = Σ_a Σ_b w_a(s) w_b(t) f(i + a, j + b),  a, b = -1..2,
//! w_-1 = -s(s-1)(s-2)/6, w_0 = (s+1)(s-1)(s-2)/2, w_1 = -(s+1)s(s-2)/2, w_2 = (s+1)s(s-1)/6,
//!
//! with s, t the position of T in its cell. It reproduces cubics, so its
//! error is O(h^4): at h = 1 deg phi is within 4.4e-7 rad of the exact value
//! for the whale and 4.7e-5 rad for the star, whose orientation turns fast
//! where a tilt of ~50 deg about its long axis makes its image nearly
//! isotropic (crates/core/tests/core/estimator.rs, `shipped_tables_match_the_exact_reference`).
//! phi is defined modulo 2 pi: the 16 values are unwrapped about the cell's
//! first node. Where they still
//! spread by more than [`MAX_SPREAD`] (the image orientation turning through
//! +-90 degrees, where the network's principal-frame inputs jump and the
//! interpolant would be meaningless), or where T lies outside the table, the
//! caller computes the reference exactly instead.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The largest spread of phi over a 4 x 4 stencil that is interpolated, radians.
pub const MAX_SPREAD: f64 = 0.5;

/// Why a table cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("reference table: {0}")]
    Shape(String),
    #[error("reference table node ({beta_deg}, {gamma_deg}) deg: {message}")]
    Node { beta_deg: f64, gamma_deg: f64, message: String },
}

/// The table (module doc). `values[(i n + j) width + k]` is the k-th value at
/// (beta_i, gamma_j): k = 0 is phi (radians), k >= 1 the inputs in the
/// network's order. Stored as f32: phi to 2e-7 rad, the size of the
/// interpolation's own error at h = 1 deg and far below any estimate's.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ReferenceTable {
    /// H: the nodes run over [-H, H] in beta and gamma, degrees.
    pub half_range_deg: f64,
    /// h, degrees.
    pub step_deg: f64,
    /// Nodes per axis: 2 H / h + 1.
    pub n: usize,
    /// Values per node: 1 + the network's inputs.
    pub width: usize,
    /// Node after node, beta major: one flat array.
    pub values: Vec<f32>,
}

/// Written as its fields, `values` one node per line (a pretty printer would
/// give each of its ten thousands of numbers a line of its own).
impl Serialize for ReferenceTable {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeStruct};
        let mut text = String::from("[");
        for (k, v) in self.values.iter().enumerate() {
            if !v.is_finite() {
                return Err(S::Error::custom("a reference table value is not finite"));
            }
            if k > 0 {
                text.push(',');
            }
            if k % self.width.max(1) == 0 {
                text.push('\n');
            }
            text.push_str(&v.to_string());
        }
        text.push_str("\n]");
        let values = serde_json::value::RawValue::from_string(text).map_err(S::Error::custom)?;
        let mut st = s.serialize_struct("ReferenceTable", 5)?;
        st.serialize_field("half_range_deg", &self.half_range_deg)?;
        st.serialize_field("step_deg", &self.step_deg)?;
        st.serialize_field("n", &self.n)?;
        st.serialize_field("width", &self.width)?;
        st.serialize_field("values", &values)?;
        st.end()
    }
}

/// Which nodes a table needs for a network read over [-range, range] degrees
/// with spacing `step`: one node beyond the range on each side (the stencil's
/// outer nodes), the range rounded up to the spacing.
pub fn nodes_for(range_deg: f64, step_deg: f64) -> (f64, usize) {
    let cells = (range_deg / step_deg - 1e-9).ceil().max(1.0) as usize + 1;
    (cells as f64 * step_deg, 2 * cells + 1)
}

impl ReferenceTable {
    /// Tabulates `f` (returning phi and x_ref) over [-range, range] degrees
    /// (plus one node each side) at spacing `step_deg`, in parallel.
    /// `f` takes (beta, gamma) in radians. Fails, naming the node, where `f`
    /// fails or gives a non-finite value.
    pub fn build<F, E>(range_deg: f64, step_deg: f64, width: usize, f: F) -> Result<Self, TableError>
    where
        F: Fn(f64, f64) -> Result<Vec<f64>, E> + Sync,
        E: std::fmt::Display,
    {
        use rayon::prelude::*;
        if !(range_deg.is_finite() && range_deg > 0.0 && step_deg.is_finite() && step_deg > 0.0) {
            return Err(TableError::Shape(format!("range {range_deg} and step {step_deg} deg must be positive")));
        }
        let (half, n) = nodes_for(range_deg, step_deg);
        let node = |k: usize| -half + k as f64 * step_deg;
        let rows: Vec<Vec<f32>> = (0..n * n)
            .into_par_iter()
            .map(|ij| {
                let (b, g) = (node(ij / n), node(ij % n));
                let err = |message: String| TableError::Node { beta_deg: b, gamma_deg: g, message };
                let row = f(b.to_radians(), g.to_radians()).map_err(|e| err(e.to_string()))?;
                if row.len() != width {
                    return Err(err(format!("{} values, expected {width}", row.len())));
                }
                if row.iter().any(|v| !v.is_finite()) {
                    return Err(err(format!("non-finite value in {row:?}")));
                }
                Ok(row.iter().map(|&v| v as f32).collect())
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { half_range_deg: half, step_deg, n, width, values: rows.concat() })
    }

    /// Checks the table's shape against a network with `n_inputs` inputs.
    pub fn check(&self, n_inputs: usize) -> Result<(), TableError> {
        let bad = |m: String| Err(TableError::Shape(m));
        if self.width != 1 + n_inputs {
            return bad(format!("{} values per node for a network with {n_inputs} inputs (expected {})", self.width, 1 + n_inputs));
        }
        if !(self.step_deg.is_finite() && self.step_deg > 0.0 && self.half_range_deg.is_finite() && self.half_range_deg > 0.0) {
            return bad(format!("half range {} and step {} deg must be positive", self.half_range_deg, self.step_deg));
        }
        if self.n < 4 || ((self.n - 1) as f64 * self.step_deg - 2.0 * self.half_range_deg).abs() > 1e-9 * self.half_range_deg {
            return bad(format!("{} nodes do not span [-{h}, {h}] deg at {} deg", self.n, self.step_deg, h = self.half_range_deg));
        }
        if self.values.len() != self.n * self.n * self.width {
            return bad(format!("{} values, expected {} x {} x {}", self.values.len(), self.n, self.n, self.width));
        }
        if self.values.iter().any(|v| !v.is_finite()) {
            return bad("a value is not finite".into());
        }
        Ok(())
    }

    /// The values at node (i, j).
    fn node(&self, i: usize, j: usize) -> &[f32] {
        let k = (i * self.n + j) * self.width;
        &self.values[k..k + self.width]
    }

    /// The node (i, j) of the table (for the load-time spot checks): its
    /// (beta, gamma) in radians and values.
    pub fn node_at(&self, i: usize, j: usize) -> ((f64, f64), Vec<f64>) {
        let at = |k: usize| (-self.half_range_deg + k as f64 * self.step_deg).to_radians();
        ((at(i), at(j)), self.node(i, j).iter().map(|&v| v as f64).collect())
    }

    /// f at (beta, gamma) radians, written into `out` (length `width`), or
    /// `false` where the table cannot give it (outside the inner range, or
    /// the stencil's phi spreads by more than [`MAX_SPREAD`]).
    pub fn lookup(&self, beta: f64, gamma: f64, out: &mut [f64]) -> bool {
        let cell = |angle: f64| -> Option<(usize, f64)> {
            let u = (angle.to_degrees() + self.half_range_deg) / self.step_deg;
            // Inner cells only: the stencil i-1..i+2 must exist.
            if !(u >= 1.0 && u <= (self.n - 2) as f64) {
                return None;
            }
            let i = (u.floor() as usize).min(self.n - 3);
            Some((i, u - i as f64))
        };
        let (Some((i, s)), Some((j, t))) = (cell(beta), cell(gamma)) else { return false };
        let (ws, wt) = (lagrange4(s), lagrange4(t));
        let phi0 = self.node(i, j)[0] as f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        out.iter_mut().for_each(|o| *o = 0.0);
        for (a, wa) in ws.iter().enumerate() {
            for (b, wb) in wt.iter().enumerate() {
                let row = self.node(i + a - 1, j + b - 1);
                let w = wa * wb;
                let phi = row[0] as f64;
                let phi = phi - 2.0 * PI * ((phi - phi0) / (2.0 * PI)).round();
                lo = lo.min(phi);
                hi = hi.max(phi);
                out[0] += w * phi;
                for (o, &v) in out[1..].iter_mut().zip(&row[1..]) {
                    *o += w * v as f64;
                }
            }
        }
        hi - lo <= MAX_SPREAD
    }
}

/// The cubic Lagrange weights of the nodes -1, 0, 1, 2 at s in [0, 1].
fn lagrange4(s: f64) -> [f64; 4] {
    [
        -s * (s - 1.0) * (s - 2.0) / 6.0,
        (s + 1.0) * (s - 1.0) * (s - 2.0) / 2.0,
        -(s + 1.0) * s * (s - 2.0) / 2.0,
        (s + 1.0) * s * (s - 1.0) / 6.0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth test function with a 2 pi wrap inside the table.
    fn f(b: f64, g: f64) -> Result<Vec<f64>, std::convert::Infallible> {
        let phi = (3.0 + b + 0.5 * g.sin()).rem_euclid(2.0 * PI) - PI;
        Ok(vec![phi, b * b - g, (b * g).cos()])
    }

    #[test]
    fn interpolates_smooth_values_and_unwraps_phi() {
        let t = ReferenceTable::build(40.0, 1.0, 3, f).unwrap();
        t.check(2).unwrap();
        assert_eq!((t.half_range_deg, t.n), (41.0, 83));
        let mut out = [0.0; 3];
        let mut worst = 0.0f64;
        for k in 0..400 {
            let (b, g) = ((-40.0 + 0.2 * k as f64).to_radians(), (40.0 - 0.17 * k as f64).to_radians());
            assert!(t.lookup(b, g, &mut out), "at {b} {g}");
            let want = f(b, g).unwrap();
            let dphi = (out[0] - want[0] + PI).rem_euclid(2.0 * PI) - PI;
            worst = worst.max(dphi.abs()).max((out[1] - want[1]).abs()).max((out[2] - want[2]).abs());
        }
        // f32 storage (1e-7 of values near pi) and O(h^4) interpolation.
        assert!(worst < 1e-6, "worst {worst}");
        // Outside the inner range: no value.
        assert!(!t.lookup(41.5f64.to_radians(), 0.0, &mut out));
        assert!(t.lookup(40.0f64.to_radians(), (-40.0f64).to_radians(), &mut out));
    }

    #[test]
    fn refuses_a_jump_in_phi() {
        let jump = |b: f64, _g: f64| Ok::<_, std::convert::Infallible>(vec![if b > 0.0 { 1.5 } else { -1.5 }]);
        let t = ReferenceTable::build(10.0, 1.0, 1, jump).unwrap();
        let mut out = [0.0];
        assert!(!t.lookup(0.1f64.to_radians(), 0.0, &mut out));
        assert!(t.lookup(5.5f64.to_radians(), 0.0, &mut out) && (out[0] - 1.5).abs() < 1e-6);
    }

    #[test]
    fn bad_tables_are_named() {
        let mut t = ReferenceTable::build(4.0, 1.0, 3, f).unwrap();
        assert!(matches!(t.check(3), Err(TableError::Shape(m)) if m.contains("3 values per node")));
        t.values.pop();
        assert!(matches!(t.check(2), Err(TableError::Shape(m)) if m.contains("values, expected")));
        let failing = |b: f64, _g: f64| if b > 0.05 { Err("no view".to_string()) } else { Ok(vec![0.0]) };
        assert!(matches!(ReferenceTable::build(4.0, 1.0, 1, failing), Err(TableError::Node { message, .. }) if message == "no view"));
        assert!(ReferenceTable::build(4.0, 0.0, 1, failing).is_err());
    }

    #[test]
    fn round_trips_through_json() {
        let t = ReferenceTable::build(3.0, 1.5, 3, f).unwrap();
        let text = serde_json::to_string_pretty(&t).unwrap();
        let back: ReferenceTable = serde_json::from_str(&text).unwrap();
        assert_eq!(back, t);
        assert_eq!(text.lines().count(), 8 + t.n * t.n, "{text}");
    }
}
