//! Do the inputs determine the tilt at all? Two measures over a grid, in the
//! inputs' min-max normalized units (each input's grid range mapped to
//! [-1, 1], as the network sees them):
//!
//! - the *sign gap*: for every view (beta, gamma) != 0, the distance between
//!   its inputs and those of (-beta, -gamma). Rotation invariants of a
//!   centrally symmetric target have gap 0 up to rounding (docs/explanation/paper.md, "Rotation invariants cannot read the star"):
//!   its image at (-beta, -gamma) is the one at (beta, gamma) turned by 180
//!   degrees.
//! - the *worst confusion*: the pair of views at least `min_apart_deg` apart
//!   in (beta, gamma) whose inputs are closest. A network can only be as
//!   accurate as this distance is large compared with the inputs' errors.

use moment_servo_core::estimator::mlp::MinMax;
use rayon::prelude::*;
use serde::Serialize;

/// The result of [`measure`].
#[derive(Debug, Clone, Serialize)]
pub struct Separability {
    /// Median and smallest sign gap over the views with |(beta, gamma)| >= 1 degree.
    pub sign_gap_median: f64,
    pub sign_gap_min: f64,
    /// The view with the smallest sign gap, degrees.
    pub sign_gap_min_at: (f64, f64),
    /// Input distance of the closest pair at least `min_apart_deg` apart.
    pub confusion_distance: f64,
    pub confusion_pair: ((f64, f64), (f64, f64)),
    pub min_apart_deg: f64,
}

/// `angles[k]` = (beta_deg, gamma_deg) of row k, `inputs[k]` its inputs.
pub fn measure(angles: &[(f64, f64)], inputs: &[Vec<f64>], min_apart_deg: f64) -> Separability {
    let norm = MinMax::fit(inputs);
    let u: Vec<Vec<f64>> = inputs.iter().map(|x| x.iter().enumerate().map(|(k, v)| norm.forward(k, *v)).collect()).collect();
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let key = |b: f64, g: f64| ((b * 1e6).round() as i64, (g * 1e6).round() as i64);
    let index: std::collections::HashMap<(i64, i64), usize> = angles.iter().enumerate().map(|(k, &(b, g))| (key(b, g), k)).collect();
    let mut gaps: Vec<(f64, (f64, f64))> = angles
        .iter()
        .enumerate()
        .filter(|(_, (b, g))| b.hypot(*g) >= 1.0)
        .filter_map(|(k, &(b, g))| index.get(&key(-b, -g)).map(|&o| (dist(&u[k], &u[o]), (b, g))))
        .collect();
    gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (sign_gap_min, sign_gap_min_at) = gaps.first().copied().unwrap_or((f64::NAN, (0.0, 0.0)));
    let sign_gap_median = gaps.get(gaps.len() / 2).map_or(f64::NAN, |g| g.0);
    let best = (0..u.len())
        .into_par_iter()
        .map(|i| {
            let mut best = (f64::INFINITY, i, i);
            for j in i + 1..u.len() {
                let (a, b) = (angles[i], angles[j]);
                if (a.0 - b.0).hypot(a.1 - b.1) >= min_apart_deg {
                    let d = dist(&u[i], &u[j]);
                    if d < best.0 {
                        best = (d, i, j);
                    }
                }
            }
            best
        })
        .reduce(|| (f64::INFINITY, 0, 0), |a, b| if b.0 < a.0 { b } else { a });
    Separability {
        sign_gap_median,
        sign_gap_min,
        sign_gap_min_at,
        confusion_distance: best.0,
        confusion_pair: (angles[best.1], angles[best.2]),
        min_apart_deg,
    }
}
