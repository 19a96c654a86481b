//! Levenberg-Marquardt training of an [`Mlp`] on (inputs, targets) pairs,
//! as Matlab's `trainlm` (the toolbox default the paper used): minimize the
//! sum of squared errors of the normalized outputs,
//!
//! E(w) = Σ_n Σ_k (y_k(x_n; w) - t_nk)^2,
//!
//! by steps (J^T J + mu I) dw = -J^T e, mu divided by 10 after a step that
//! lowers E and multiplied by 10 until one does (mu from 1e-3, stop above
//! 1e10). Nguyen-Widrow initialization from a fixed seed, a random
//! validation split, early stopping after `max_fail` epochs without a new
//! best validation error (the weights returned are the best on validation).

use moment_servo_core::estimator::mlp::{MinMax, Mlp};
pub use moment_servo_core::estimator::spec::{TrainConfig, TrainReport};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Errors of training.
#[derive(Debug, Error, PartialEq)]
pub enum TrainError {
    #[error("{got} samples, at least {need} are needed for a {n_params}-weight network with a validation split")]
    TooFewSamples { got: usize, need: usize, n_params: usize },
    #[error("sample {row}: {what} has {got} values, expected {expected}")]
    Ragged { row: usize, what: &'static str, got: usize, expected: usize },
    #[error("sample {row}: {what} value {col} is not finite")]
    NotFinite { row: usize, what: &'static str, col: usize },
    #[error("bad training setting: {0}")]
    Config(String),
}

/// The seedable generator of the initialization.
pub use moment_servo_core::rng::SplitMix64 as SplitMix;

/// Nguyen-Widrow initialization (Matlab's initnw) for inputs in [-1, 1]:
/// hidden weight rows of length 0.7 h^(1/n) in random directions, biases
/// spread over [-that, that]; output weights uniform in [-0.5, 0.5].
pub fn init_nguyen_widrow(m: &mut Mlp, rng: &mut SplitMix) {
    let (n, h) = (m.n_in, m.n_hidden);
    let beta = 0.7 * (h as f64).powf(1.0 / n as f64);
    for j in 0..h {
        let mut w: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        w.iter_mut().for_each(|x| *x *= beta / norm);
        // Biases evenly over [-beta, beta], signed by the row's first weight (initnw).
        let spread = if h > 1 { 2.0 * j as f64 / (h - 1) as f64 - 1.0 } else { 0.0 };
        m.b1[j] = beta * spread * w[0].signum();
        m.w1[j * n..(j + 1) * n].copy_from_slice(&w);
    }
    for w in m.w2.iter_mut() {
        *w = rng.uniform(-0.5, 0.5);
    }
    for b in m.b2.iter_mut() {
        *b = rng.uniform(-0.5, 0.5);
    }
}

struct Data {
    /// Normalized inputs, row per sample.
    u: Vec<Vec<f64>>,
    /// Normalized targets.
    t: Vec<Vec<f64>>,
}

fn sse(m: &Mlp, d: &Data) -> f64 {
    d.u.par_iter()
        .zip(&d.t)
        .map(|(u, t)| {
            let mut hid = vec![0.0; m.n_hidden];
            let mut out = vec![0.0; m.n_out];
            m.forward_normalized(u, &mut hid, &mut out);
            out.iter().zip(t).map(|(y, t)| (y - t) * (y - t)).sum::<f64>()
        })
        .sum()
}

/// Per-output RMS in the outputs' units.
fn rms(m: &Mlp, d: &Data) -> Vec<f64> {
    let mut s = vec![0.0; m.n_out];
    let mut hid = vec![0.0; m.n_hidden];
    let mut out = vec![0.0; m.n_out];
    for (u, t) in d.u.iter().zip(&d.t) {
        m.forward_normalized(u, &mut hid, &mut out);
        for k in 0..m.n_out {
            let half_span = 0.5 * (m.output_norm.max[k] - m.output_norm.min[k]);
            s[k] += ((out[k] - t[k]) * half_span).powi(2);
        }
    }
    s.iter().map(|v| (v / d.u.len().max(1) as f64).sqrt()).collect()
}

/// J^T J and J^T e over the samples, in parallel chunks (each chunk's
/// Jacobian block is formed and multiplied by gemm, then the chunks summed).
fn normal_equations(m: &Mlp, d: &Data) -> (DMatrix<f64>, DVector<f64>, f64) {
    let p = Mlp::n_params(m.n_in, m.n_hidden, m.n_out);
    let k = m.n_out;
    let chunk = 1024;
    let idx: Vec<usize> = (0..d.u.len()).step_by(chunk).collect();
    idx.par_iter()
        .map(|&start| {
            let end = (start + chunk).min(d.u.len());
            let rows = (end - start) * k;
            // J^T of the chunk: P x rows, one column per residual.
            let mut jt = DMatrix::<f64>::zeros(p, rows);
            let mut e = DVector::<f64>::zeros(rows);
            let mut hid = vec![0.0; m.n_hidden];
            let mut out = vec![0.0; k];
            let mut g = vec![0.0; p];
            for s in start..end {
                m.forward_normalized(&d.u[s], &mut hid, &mut out);
                for o in 0..k {
                    let r = (s - start) * k + o;
                    m.param_gradient(&d.u[s], &hid, o, &mut g);
                    jt.column_mut(r).copy_from_slice(&g);
                    e[r] = out[o] - d.t[s][o];
                }
            }
            let mut h = DMatrix::<f64>::zeros(p, p);
            h.gemm(1.0, &jt, &jt.transpose(), 0.0);
            let g = &jt * &e;
            (h, g, e.norm_squared())
        })
        .reduce(|| (DMatrix::zeros(p, p), DVector::zeros(p), 0.0), |(h1, g1, s1), (h2, g2, s2)| (h1 + h2, g1 + g2, s1 + s2))
}

/// The fewest samples [`train`] accepts: enough for the weights after the
/// validation split (one sample gives `n_out` equations), and at least 20.
pub fn min_samples(n_in: usize, hidden: usize, n_out: usize, validation_fraction: f64) -> usize {
    let n_params = Mlp::n_params(n_in, hidden, n_out.max(1));
    20.max(((n_params as f64 / n_out.max(1) as f64) / (1.0 - validation_fraction)).ceil() as usize + 2)
}

/// Trains an n-h-k network on `inputs` -> `targets` (row per sample).
/// Deterministic for a given config (seed, split, initial weights; the
/// parallel sums are over fixed chunks in a fixed order).
pub fn train(inputs: &[Vec<f64>], targets: &[Vec<f64>], cfg: &TrainConfig) -> Result<(Mlp, TrainReport), TrainError> {
    train_with(inputs, targets, cfg, &|_, _| {})
}

/// As [`train`], calling `on_epoch(epoch, validation RMS in normalized units)`
/// after each accepted epoch (a progress bar); the result is the same.
pub fn train_with(
    inputs: &[Vec<f64>],
    targets: &[Vec<f64>],
    cfg: &TrainConfig,
    on_epoch: &dyn Fn(usize, f64),
) -> Result<(Mlp, TrainReport), TrainError> {
    let t0 = Instant::now();
    if cfg.hidden == 0 || !(cfg.validation_fraction > 0.0 && cfg.validation_fraction < 0.9) {
        return Err(TrainError::Config(format!(
            "hidden = {} must be > 0 and validation fraction {} in (0, 0.9)",
            cfg.hidden, cfg.validation_fraction
        )));
    }
    let n_in = inputs.first().map_or(0, Vec::len);
    let n_out = targets.first().map_or(0, Vec::len);
    let n_params = Mlp::n_params(n_in, cfg.hidden, n_out.max(1));
    let need = min_samples(n_in, cfg.hidden, n_out, cfg.validation_fraction);
    if inputs.len() < need || targets.len() != inputs.len() || n_in == 0 || n_out == 0 {
        return Err(TrainError::TooFewSamples { got: inputs.len().min(targets.len()), need, n_params });
    }
    for (row, (x, t)) in inputs.iter().zip(targets).enumerate() {
        if x.len() != n_in {
            return Err(TrainError::Ragged { row, what: "input", got: x.len(), expected: n_in });
        }
        if t.len() != n_out {
            return Err(TrainError::Ragged { row, what: "target", got: t.len(), expected: n_out });
        }
        if let Some(col) = x.iter().position(|v| !v.is_finite()) {
            return Err(TrainError::NotFinite { row, what: "input", col });
        }
        if let Some(col) = t.iter().position(|v| !v.is_finite()) {
            return Err(TrainError::NotFinite { row, what: "target", col });
        }
    }
    let mut rng = SplitMix(cfg.seed);
    // Random split (Fisher-Yates).
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    for i in (1..order.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    let n_val = ((inputs.len() as f64) * cfg.validation_fraction).round().max(1.0) as usize;
    let (val_idx, train_idx) = order.split_at(n_val);
    let train_x: Vec<Vec<f64>> = train_idx.iter().map(|&i| inputs[i].clone()).collect();
    let train_t: Vec<Vec<f64>> = train_idx.iter().map(|&i| targets[i].clone()).collect();
    let mut m = Mlp {
        n_in,
        n_hidden: cfg.hidden,
        n_out,
        w1: vec![0.0; cfg.hidden * n_in],
        b1: vec![0.0; cfg.hidden],
        w2: vec![0.0; n_out * cfg.hidden],
        b2: vec![0.0; n_out],
        input_norm: MinMax::fit(&train_x),
        output_norm: MinMax::fit(&train_t),
    };
    init_nguyen_widrow(&mut m, &mut rng);
    let normalize = |idx: &[usize]| Data {
        u: idx.iter().map(|&i| inputs[i].iter().enumerate().map(|(k, v)| m.input_norm.forward(k, *v)).collect()).collect(),
        t: idx.iter().map(|&i| targets[i].iter().enumerate().map(|(k, v)| m.output_norm.forward(k, *v)).collect()).collect(),
    };
    let train_d = normalize(train_idx);
    let val_d = normalize(val_idx);
    let p = m.params().len();
    let mut mu = cfg.mu;
    let mut best = (sse(&m, &val_d), m.params(), 0usize);
    let mut fails = 0;
    let mut epoch = 0;
    let limit = Duration::from_secs_f64(cfg.time_limit_s.max(0.0));
    let goal_sse = cfg.goal_rms * cfg.goal_rms * (train_d.u.len() * n_out) as f64;
    let stop_reason = loop {
        if epoch >= cfg.max_epochs {
            break "max epochs".to_string();
        }
        if t0.elapsed() > limit {
            break format!("time limit {} s", cfg.time_limit_s);
        }
        let (h, g, e0) = normal_equations(&m, &train_d);
        if e0 <= goal_sse {
            break "goal reached".to_string();
        }
        let w = m.params();
        let mut accepted = false;
        while mu <= cfg.mu_max {
            let mut a = h.clone();
            for d in 0..p {
                a[(d, d)] += mu;
            }
            if let Some(ch) = a.cholesky() {
                let dw = ch.solve(&(-&g));
                let trial: Vec<f64> = w.iter().zip(dw.iter()).map(|(a, b)| a + b).collect();
                m.set_params(&trial);
                if sse(&m, &train_d) < e0 {
                    accepted = true;
                    mu = (mu * 0.1).max(1e-20);
                    break;
                }
            }
            mu *= 10.0;
        }
        if !accepted {
            m.set_params(&w);
            break format!("mu above {:e}", cfg.mu_max);
        }
        epoch += 1;
        let v = sse(&m, &val_d);
        on_epoch(epoch, (v / (val_d.u.len() * n_out).max(1) as f64).sqrt());
        if v < best.0 {
            best = (v, m.params(), epoch);
            fails = 0;
        } else {
            fails += 1;
            if fails >= cfg.max_fail {
                break format!("validation error rose {fails} epochs in a row");
            }
        }
    };
    m.set_params(&best.1);
    let report = TrainReport {
        epochs: epoch,
        best_epoch: best.2,
        train_rms: rms(&m, &train_d),
        validation_rms: rms(&m, &val_d),
        n_train: train_d.u.len(),
        n_validation: val_d.u.len(),
        stop_reason,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok((m, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth 2-in 2-out function is learned to high accuracy.
    #[test]
    fn learns_a_smooth_map() {
        let mut x = Vec::new();
        let mut t = Vec::new();
        for i in 0..21 {
            for j in 0..21 {
                let (a, b) = (i as f64 / 10.0 - 1.0, j as f64 / 10.0 - 1.0);
                x.push(vec![a, b]);
                t.push(vec![(a + 0.5 * b).sin(), a * b]);
            }
        }
        let cfg = TrainConfig { hidden: 10, max_epochs: 200, max_fail: 20, ..TrainConfig::default() };
        let (m, rep) = train(&x, &t, &cfg).unwrap();
        assert!(rep.validation_rms.iter().all(|&r| r < 1e-3), "{rep:?}");
        let y = m.eval(&[0.25, -0.35]);
        assert!((y[0] - (0.25f64 - 0.175).sin()).abs() < 5e-3 && (y[1] + 0.0875).abs() < 5e-3, "{y:?}");
        // Deterministic.
        let (m2, _) = train(&x, &t, &cfg).unwrap();
        assert_eq!(m.params(), m2.params());
    }

    #[test]
    fn bad_data_is_an_error() {
        let cfg = TrainConfig::default();
        let x = vec![vec![0.0, 1.0]; 5];
        let t = vec![vec![0.0]; 5];
        assert!(matches!(train(&x, &t, &cfg), Err(TrainError::TooFewSamples { .. })));
        let mut x = vec![vec![0.0, 1.0]; 500];
        let t = vec![vec![0.0]; 500];
        x[7][1] = f64::NAN;
        assert_eq!(train(&x, &t, &TrainConfig { hidden: 3, ..cfg }), Err(TrainError::NotFinite { row: 7, what: "input", col: 1 }));
    }
}
