//! A one-hidden-layer perceptron n-h-k with tanh hidden units and linear
//! outputs (the paper's eq. 22, Fig. 5), wrapped in input and output
//! normalization.
//!
//! y = D_out( W2 tanh(W1 N_in(x) + b1) + b2 )
//!
//! N_in maps each input's training range [min, max] to [-1, 1], D_out maps
//! [-1, 1] back to each output's range (Matlab's mapminmax, the toolbox
//! default the paper trained with). Deviation from eq. 22: the paper prints no
//! biases; the toolbox it used has them, and so do we.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What is wrong with a network's weights ([`Mlp::check`]).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MlpError {
    /// An array does not have the size the architecture n-h-k says.
    #[error("`{name}` has {got} numbers, a {n_in}-{n_hidden}-{n_out} network needs {want}")]
    Size { name: &'static str, got: usize, want: usize, n_in: usize, n_hidden: usize, n_out: usize },
    /// A weight, bias or normalization bound is NaN or infinite.
    #[error("a weight or a normalization bound is not finite")]
    NonFinite,
}

/// Maps [min, max] to [-1, 1] per component (mapminmax). A constant
/// component (max = min) maps to 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinMax {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

impl MinMax {
    /// The ranges of the columns of `rows`.
    pub fn fit(rows: &[Vec<f64>]) -> Self {
        let n = rows.first().map_or(0, Vec::len);
        let mut min = vec![f64::INFINITY; n];
        let mut max = vec![f64::NEG_INFINITY; n];
        for r in rows {
            for k in 0..n {
                min[k] = min[k].min(r[k]);
                max[k] = max[k].max(r[k]);
            }
        }
        Self { min, max }
    }

    #[inline]
    pub fn forward(&self, k: usize, v: f64) -> f64 {
        let span = self.max[k] - self.min[k];
        if span > 0.0 { 2.0 * (v - self.min[k]) / span - 1.0 } else { 0.0 }
    }

    #[inline]
    pub fn inverse(&self, k: usize, u: f64) -> f64 {
        self.min[k] + (u + 1.0) * 0.5 * (self.max[k] - self.min[k])
    }

    pub fn len(&self) -> usize {
        self.min.len()
    }

    pub fn is_empty(&self) -> bool {
        self.min.is_empty()
    }
}

/// The network. Weights row-major: `w1[j * n_in + i]` from input i to hidden
/// unit j, `w2[k * n_hidden + j]` from hidden unit j to output k.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    pub n_in: usize,
    pub n_hidden: usize,
    pub n_out: usize,
    pub w1: Vec<f64>,
    pub b1: Vec<f64>,
    pub w2: Vec<f64>,
    pub b2: Vec<f64>,
    pub input_norm: MinMax,
    pub output_norm: MinMax,
}

impl Mlp {
    /// Number of weights and biases: h (n + 1) + k (h + 1) (282 for 4-40-2).
    pub fn n_params(n_in: usize, n_hidden: usize, n_out: usize) -> usize {
        n_hidden * (n_in + 1) + n_out * (n_hidden + 1)
    }

    /// Whether every array has the size the architecture says and every
    /// number is finite; `Err` says what is wrong.
    pub fn check(&self) -> Result<(), MlpError> {
        let (n, h, k) = (self.n_in, self.n_hidden, self.n_out);
        let sizes = [
            ("w1", self.w1.len(), h * n),
            ("b1", self.b1.len(), h),
            ("w2", self.w2.len(), k * h),
            ("b2", self.b2.len(), k),
            ("input_norm.min", self.input_norm.min.len(), n),
            ("input_norm.max", self.input_norm.max.len(), n),
            ("output_norm.min", self.output_norm.min.len(), k),
            ("output_norm.max", self.output_norm.max.len(), k),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(MlpError::Size { name, got, want, n_in: n, n_hidden: h, n_out: k });
            }
        }
        let all = [
            &self.w1,
            &self.b1,
            &self.w2,
            &self.b2,
            &self.input_norm.min,
            &self.input_norm.max,
            &self.output_norm.min,
            &self.output_norm.max,
        ];
        if all.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(MlpError::NonFinite);
        }
        Ok(())
    }

    /// The flat parameter vector: for each hidden unit j, [w1[j, ..], b1\[j\]];
    /// then for each output k, [w2[k, ..], b2\[k\]].
    pub fn params(&self) -> Vec<f64> {
        let (n, h, k) = (self.n_in, self.n_hidden, self.n_out);
        let mut p = Vec::with_capacity(Self::n_params(n, h, k));
        for j in 0..h {
            p.extend_from_slice(&self.w1[j * n..(j + 1) * n]);
            p.push(self.b1[j]);
        }
        for o in 0..k {
            p.extend_from_slice(&self.w2[o * h..(o + 1) * h]);
            p.push(self.b2[o]);
        }
        p
    }

    /// Inverse of [`Mlp::params`].
    pub fn set_params(&mut self, p: &[f64]) {
        let (n, h, k) = (self.n_in, self.n_hidden, self.n_out);
        let mut it = p.iter().copied();
        for j in 0..h {
            for i in 0..n {
                self.w1[j * n + i] = it.next().expect("param length");
            }
            self.b1[j] = it.next().expect("param length");
        }
        for o in 0..k {
            for j in 0..h {
                self.w2[o * h + j] = it.next().expect("param length");
            }
            self.b2[o] = it.next().expect("param length");
        }
    }

    /// The normalized network: outputs in [-1, 1] units from normalized
    /// inputs `u`; writes the hidden activations into `hidden`.
    #[inline]
    pub fn forward_normalized(&self, u: &[f64], hidden: &mut [f64], out: &mut [f64]) {
        let (n, h) = (self.n_in, self.n_hidden);
        for j in 0..h {
            let w = &self.w1[j * n..(j + 1) * n];
            let z = w.iter().zip(u).fold(self.b1[j], |s, (a, b)| s + a * b);
            hidden[j] = z.tanh();
        }
        for (o, y) in out.iter_mut().enumerate() {
            let w = &self.w2[o * h..(o + 1) * h];
            *y = w.iter().zip(hidden.iter()).fold(self.b2[o], |s, (a, b)| s + a * b);
        }
    }

    /// y = network(x) in the outputs' units. `x.len()` must be `n_in`.
    pub fn eval(&self, x: &[f64]) -> Vec<f64> {
        debug_assert_eq!(x.len(), self.n_in);
        let mut u = [0.0f64; 32];
        let mut hid = [0.0f64; 256];
        let mut out = vec![0.0; self.n_out];
        if self.n_in <= 32 && self.n_hidden <= 256 {
            for (k, v) in x.iter().enumerate() {
                u[k] = self.input_norm.forward(k, *v);
            }
            self.forward_normalized(&u[..self.n_in], &mut hid[..self.n_hidden], &mut out);
        } else {
            let u: Vec<f64> = x.iter().enumerate().map(|(k, v)| self.input_norm.forward(k, *v)).collect();
            let mut hid = vec![0.0; self.n_hidden];
            self.forward_normalized(&u, &mut hid, &mut out);
        }
        for (k, y) in out.iter_mut().enumerate() {
            *y = self.output_norm.inverse(k, *y);
        }
        out
    }

    /// d(normalized output o)/d(params) at normalized input `u`, with the
    /// hidden activations `hidden` from [`Mlp::forward_normalized`], written
    /// into `grad` (length [`Mlp::n_params`]):
    /// dy_o/dw2[o, j] = h_j, dy_o/db2\[o\] = 1,
    /// dy_o/dw1[j, i] = w2[o, j] (1 - h_j^2) u_i, dy_o/db1\[j\] = w2[o, j] (1 - h_j^2).
    pub fn param_gradient(&self, u: &[f64], hidden: &[f64], o: usize, grad: &mut [f64]) {
        let (n, h) = (self.n_in, self.n_hidden);
        grad.iter_mut().for_each(|g| *g = 0.0);
        for j in 0..h {
            let d = self.w2[o * h + j] * (1.0 - hidden[j] * hidden[j]);
            let base = j * (n + 1);
            for i in 0..n {
                grad[base + i] = d * u[i];
            }
            grad[base + n] = d;
        }
        let base = h * (n + 1) + o * (h + 1);
        grad[base..base + h].copy_from_slice(hidden);
        grad[base + h] = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net() -> Mlp {
        let (n, h, k) = (3, 5, 2);
        let mut m = Mlp {
            n_in: n,
            n_hidden: h,
            n_out: k,
            w1: vec![0.0; n * h],
            b1: vec![0.0; h],
            w2: vec![0.0; k * h],
            b2: vec![0.0; k],
            input_norm: MinMax { min: vec![-1.0, 0.0, 2.0], max: vec![1.0, 4.0, 3.0] },
            output_norm: MinMax { min: vec![-0.7, -0.7], max: vec![0.7, 0.7] },
        };
        let p: Vec<f64> = (0..Mlp::n_params(n, h, k)).map(|t| ((t * 37 % 17) as f64 - 8.0) / 9.0).collect();
        m.set_params(&p);
        m
    }

    #[test]
    fn paper_size_has_282_weights() {
        assert_eq!(Mlp::n_params(4, 40, 2), 282);
    }

    #[test]
    fn params_round_trip() {
        let m = net();
        let mut m2 = m.clone();
        m2.set_params(&m.params());
        assert_eq!(m, m2);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let m = net();
        let u = [0.3, -0.6, 0.9];
        let p = m.params();
        let mut hid = vec![0.0; m.n_hidden];
        let mut out = vec![0.0; 2];
        m.forward_normalized(&u, &mut hid, &mut out);
        for o in 0..2 {
            let mut g = vec![0.0; p.len()];
            m.param_gradient(&u, &hid, o, &mut g);
            for t in 0..p.len() {
                let eps = 1e-6;
                let f = |d: f64| {
                    let mut q = p.clone();
                    q[t] += d;
                    let mut mm = m.clone();
                    mm.set_params(&q);
                    let mut hh = vec![0.0; mm.n_hidden];
                    let mut oo = vec![0.0; 2];
                    mm.forward_normalized(&u, &mut hh, &mut oo);
                    oo[o]
                };
                let fd = (f(eps) - f(-eps)) / (2.0 * eps);
                assert!((fd - g[t]).abs() < 1e-8, "param {t} output {o}: {fd} vs {}", g[t]);
            }
        }
    }

    #[test]
    fn normalization_round_trips() {
        let n = MinMax { min: vec![-2.0, 5.0], max: vec![6.0, 5.0] };
        assert_eq!(n.forward(0, -2.0), -1.0);
        assert_eq!(n.forward(0, 6.0), 1.0);
        assert_eq!(n.inverse(0, n.forward(0, 1.5)), 1.5);
        assert_eq!(n.forward(1, 123.0), 0.0);
    }
}
