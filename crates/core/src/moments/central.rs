//! Central moments mu_ij = ∬_R (x - x_g)^i (y - y_g)^j dx dy.

use super::raw::{binomials, polygon_moments, validate_polygon};
use super::{MomentError, Moments, triangle_index, triangle_len};
use crate::camera::NormalizedPoint;

/// Central moments mu_ij for i + j <= `order`, with the centre of gravity
/// (x_g, y_g) and the area a = m00 they were taken about.
#[derive(Debug, Clone, PartialEq)]
pub struct CentralMoments {
    order: usize,
    data: Vec<f64>,
    xg: f64,
    yg: f64,
    a: f64,
}

impl CentralMoments {
    /// From raw moments by the binomial expansion (Chaumette 2004, eq. 13):
    ///
    /// mu_ij = Σ_{k<=i} Σ_{l<=j} C(i,k) C(j,l) (-x_g)^{i-k} (-y_g)^{j-l} m_kl.
    pub fn from_raw(m: &Moments) -> Result<Self, MomentError> {
        let order = m.order();
        let g = m.centroid()?;
        let binom = binomials(order);
        let mut px = vec![1.0; order + 1];
        let mut py = vec![1.0; order + 1];
        for e in 1..=order {
            px[e] = px[e - 1] * -g.x;
            py[e] = py[e - 1] * -g.y;
        }
        let mut data = vec![0.0; triangle_len(order)];
        for tot in 0..=order {
            for j in 0..=tot {
                let i = tot - j;
                let mut s = 0.0;
                for k in 0..=i {
                    for l in 0..=j {
                        s += binom[i][k] * binom[j][l] * px[i - k] * py[j - l] * m.m(k, l);
                    }
                }
                data[triangle_index(i, j)] = s;
            }
        }
        // By definition; the expansion leaves rounding noise there.
        data[triangle_index(1, 0)] = 0.0;
        data[triangle_index(0, 1)] = 0.0;
        Ok(Self { order, data, xg: g.x, yg: g.y, a: m.area() })
    }

    /// Exact central moments of a polygon: the raw moments of the polygon
    /// translated so its centroid is the origin. No cancellation between large
    /// raw moments, so this is the accurate path for polygons far off-axis.
    pub fn from_polygon(vertices: &[NormalizedPoint], order: usize) -> Result<Self, MomentError> {
        let m1 = Moments::from_polygon(vertices, 1)?;
        let g = m1.centroid()?;
        validate_polygon(vertices)?;
        let shifted: Vec<NormalizedPoint> = vertices.iter().map(|p| NormalizedPoint::new(p.x - g.x, p.y - g.y)).collect();
        let sign = polygon_moments(&shifted, 0)[0].signum();
        let mut data: Vec<f64> = polygon_moments(&shifted, order).into_iter().map(|m| sign * m).collect();
        let a = data[0];
        if order >= 1 {
            data[triangle_index(1, 0)] = 0.0;
            data[triangle_index(0, 1)] = 0.0;
        }
        Ok(Self { order, data, xg: g.x, yg: g.y, a })
    }

    /// The same central moments about a centroid stated to be (xg, yg): for
    /// moments computed in shifted coordinates.
    pub fn with_centroid(mut self, xg: f64, yg: f64) -> Self {
        self.xg = xg;
        self.yg = yg;
        self
    }

    /// The highest order i + j stored.
    pub fn order(&self) -> usize {
        self.order
    }

    /// mu_ij. Panics if i + j exceeds [`CentralMoments::order`].
    #[inline]
    pub fn mu(&self, i: usize, j: usize) -> f64 {
        assert!(i + j <= self.order, "mu({i}, {j}) asked of central moments of order {}", self.order);
        self.data[triangle_index(i, j)]
    }

    /// mu_ij, zero when i or j is negative.
    #[inline]
    pub fn get(&self, i: i64, j: i64) -> f64 {
        if i < 0 || j < 0 { 0.0 } else { self.mu(i as usize, j as usize) }
    }

    /// Normalized centred moment n_ij = mu_ij / a (Chaumette 2004, eq. 24).
    #[inline]
    pub fn n(&self, i: usize, j: usize) -> f64 {
        self.mu(i, j) / self.a
    }

    /// x_g = m10 / m00.
    pub fn xg(&self) -> f64 {
        self.xg
    }

    /// y_g = m01 / m00.
    pub fn yg(&self) -> f64 {
        self.yg
    }

    /// a = m00 = mu00.
    pub fn area(&self) -> f64 {
        self.a
    }

    /// Fails unless moments of order `needed` are stored.
    pub fn require_order(&self, needed: usize) -> Result<(), MomentError> {
        if self.order < needed { Err(MomentError::OrderTooLow { needed, have: self.order }) } else { Ok(()) }
    }

    /// Rows mu\[i\]\[j\] for i + j <= `max_order`.
    pub fn rows(&self, max_order: usize) -> Vec<Vec<f64>> {
        let n = max_order.min(self.order);
        (0..=n).map(|i| (0..=n - i).map(|j| self.mu(i, j)).collect()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob() -> Vec<NormalizedPoint> {
        (0..17)
            .map(|k| {
                let t = k as f64 / 17.0 * std::f64::consts::TAU;
                let r = 0.05 * (1.0 + 0.3 * (3.0 * t).cos() + 0.15 * (2.0 * t + 0.4).sin());
                NormalizedPoint::new(0.11 + r * t.cos(), -0.07 + 1.4 * r * t.sin())
            })
            .collect()
    }

    #[test]
    fn from_raw_agrees_with_shifted_polygon() {
        let poly = blob();
        let a = CentralMoments::from_raw(&Moments::from_polygon(&poly, 6).unwrap()).unwrap();
        let b = CentralMoments::from_polygon(&poly, 6).unwrap();
        assert!((a.xg() - b.xg()).abs() < 1e-15 && (a.yg() - b.yg()).abs() < 1e-15);
        for i in 0..=6usize {
            for j in 0..=6 - i {
                let scale = b.mu(2, 0).powf((i + j) as f64 / 2.0) * b.area().powf(1.0 - (i + j) as f64 / 2.0);
                assert!((a.mu(i, j) - b.mu(i, j)).abs() < 1e-10 * scale, "mu{i}{j}: {} {}", a.mu(i, j), b.mu(i, j));
            }
        }
    }
}
