//! Raw moments m_ij = ∬_R x^i y^j dx dy of a dense planar region R.

use super::{MomentError, triangle_index, triangle_len};
use crate::camera::NormalizedPoint;

/// Raw moments m_ij of a region, for every i + j <= `order`.
///
/// Index convention: `m(i, j)` = m_ij with i the power of x.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    order: usize,
    data: Vec<f64>,
}

/// Binomial coefficients C(n, k) for n <= `n_max`, as f64 (exact below 2^53).
pub(crate) fn binomials(n_max: usize) -> Vec<Vec<f64>> {
    let mut b = vec![vec![1.0]];
    for n in 1..=n_max {
        let prev = &b[n - 1];
        let mut row = vec![1.0; n + 1];
        for k in 1..n {
            row[k] = prev[k - 1] + prev[k];
        }
        b.push(row);
    }
    b
}

impl Moments {
    /// Moments from flat triangular storage (see `triangle_index`).
    pub fn from_data(order: usize, data: Vec<f64>) -> Self {
        debug_assert_eq!(data.len(), triangle_len(order));
        Self { order, data }
    }

    /// Exact moments of a simple polygon by Green's theorem, whatever the vertex
    /// order (the area always comes out positive).
    ///
    /// With the polygon closed (vertex n = vertex 0) and
    /// d_k = x_k y_{k+1} - x_{k+1} y_k (Steger 1996; the form ViSP's
    /// vpMomentObject uses for dense polygons):
    ///
    /// m_pq = 1 / ((p+q+2)(p+q+1) C(p+q, p)) Σ_k d_k
    ///        Σ_{i<=p} Σ_{j<=q} C(i+j, i) C(p+q-i-j, q-j) x_k^i x_{k+1}^{p-i} y_k^j y_{k+1}^{q-j}
    ///
    /// Errors: fewer than 3 vertices, a non-finite vertex, or zero area.
    pub fn from_polygon(vertices: &[NormalizedPoint], order: usize) -> Result<Self, MomentError> {
        validate_polygon(vertices)?;
        let data = polygon_moments(vertices, order);
        let (min, max) = bounding_box(vertices);
        let bbox_area = (max.x - min.x) * (max.y - min.y);
        let m00 = data[0];
        if !(m00.abs() > 1e-13 * bbox_area) {
            return Err(MomentError::ZeroArea { m00 });
        }
        let sign = m00.signum();
        Ok(Self { order, data: data.into_iter().map(|m| sign * m).collect() })
    }

    /// m_ij in the order of [`crate::moments::triangle_index`].
    pub fn data(&self) -> &[f64] {
        &self.data
    }

    /// The highest order i + j stored.
    pub fn order(&self) -> usize {
        self.order
    }

    /// m_ij. Panics if i + j exceeds [`Moments::order`] (a programming error:
    /// the caller chose the order).
    #[inline]
    pub fn m(&self, i: usize, j: usize) -> f64 {
        assert!(i + j <= self.order, "m({i}, {j}) asked of moments of order {}", self.order);
        self.data[triangle_index(i, j)]
    }

    /// m_ij, zero when i or j is negative: the convention that lets every
    /// interaction formula be written once for all indices.
    #[inline]
    pub fn get(&self, i: i64, j: i64) -> f64 {
        if i < 0 || j < 0 { 0.0 } else { self.m(i as usize, j as usize) }
    }

    /// Area a = m00.
    pub fn area(&self) -> f64 {
        self.data[0]
    }

    /// Centre of gravity (x_g, y_g) = (m10 / m00, m01 / m00).
    pub fn centroid(&self) -> Result<NormalizedPoint, MomentError> {
        let m00 = self.area();
        if !(m00 > 0.0) || self.order < 1 {
            return Err(if self.order < 1 {
                MomentError::OrderTooLow { needed: 1, have: self.order }
            } else {
                MomentError::ZeroArea { m00 }
            });
        }
        Ok(NormalizedPoint::new(self.m(1, 0) / m00, self.m(0, 1) / m00))
    }

    /// Rows m\[i\]\[j\] for i + j <= `max_order`, row i of length `max_order + 1 - i`.
    pub fn rows(&self, max_order: usize) -> Vec<Vec<f64>> {
        let n = max_order.min(self.order);
        (0..=n).map(|i| (0..=n - i).map(|j| self.m(i, j)).collect()).collect()
    }
}

pub(crate) fn validate_polygon(vertices: &[NormalizedPoint]) -> Result<(), MomentError> {
    if vertices.len() < 3 {
        return Err(MomentError::TooFewVertices { got: vertices.len() });
    }
    if let Some((index, p)) = vertices.iter().enumerate().find(|(_, p)| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(MomentError::NonFiniteVertex { index, x: p.x, y: p.y });
    }
    Ok(())
}

fn bounding_box(vertices: &[NormalizedPoint]) -> (NormalizedPoint, NormalizedPoint) {
    let mut min = NormalizedPoint::new(f64::INFINITY, f64::INFINITY);
    let mut max = NormalizedPoint::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in vertices {
        min.x = min.x.min(p.x);
        min.y = min.y.min(p.y);
        max.x = max.x.max(p.x);
        max.y = max.y.max(p.y);
    }
    (min, max)
}

/// Signed polygon moments (positive for counter-clockwise in the x-right,
/// y-up sense), flat triangular storage. See [`Moments::from_polygon`].
pub(crate) fn polygon_moments(vertices: &[NormalizedPoint], order: usize) -> Vec<f64> {
    let binom = binomials(2 * order + 2);
    let w = order + 1;
    // coef, in the order the edge loop reads it: for each (p, q) by total order
    // then q, for each i <= p, j <= q: C(i+j, i) C(p+q-i-j, q-j).
    let mut coef = Vec::new();
    for tot in 0..=order {
        for q in 0..=tot {
            let p = tot - q;
            for i in 0..=p {
                for j in 0..=q {
                    coef.push(binom[i + j][i] * binom[p + q - i - j][q - j]);
                }
            }
        }
    }
    // Edge-major tables so the innermost loop runs over the edges, with no
    // dependency between iterations (it vectorizes):
    // xs[(p w + i) n + k] = x_k^i x_{k+1}^{p-i}, ys likewise, dk[k] = d_k.
    let n = vertices.len();
    let mut dk = vec![0.0; n];
    let mut xs = vec![0.0; w * w * n];
    let mut ys = vec![0.0; w * w * n];
    let mut tmp_x = vec![0.0; w * w];
    let mut tmp_y = vec![0.0; w * w];
    for k in 0..n {
        let (p0, p1) = (vertices[k], vertices[(k + 1) % n]);
        dk[k] = p0.x * p1.y - p1.x * p0.y;
        mixed_powers(p0.x, p1.x, order, &mut tmp_x);
        mixed_powers(p0.y, p1.y, order, &mut tmp_y);
        for (c, (&tx, &ty)) in tmp_x.iter().zip(&tmp_y).enumerate() {
            xs[c * n + k] = tx;
            ys[c * n + k] = ty;
        }
    }
    let mut sums = vec![0.0; triangle_len(order)];
    let mut acc = vec![0.0; n];
    let mut c = coef.iter();
    for tot in 0..=order {
        for q in 0..=tot {
            let p = tot - q;
            acc.iter_mut().for_each(|a| *a = 0.0);
            for i in 0..=p {
                let xrow = &xs[(p * w + i) * n..(p * w + i + 1) * n];
                for j in 0..=q {
                    let cij = *c.next().expect("coef covers every term");
                    let yrow = &ys[(q * w + j) * n..(q * w + j + 1) * n];
                    for ((a, &xv), &yv) in acc.iter_mut().zip(xrow).zip(yrow) {
                        *a += cij * xv * yv;
                    }
                }
            }
            sums[triangle_index(p, q)] = acc.iter().zip(&dk).map(|(a, d)| a * d).sum();
        }
    }
    for tot in 0..=order {
        for q in 0..=tot {
            let p = tot - q;
            let norm = ((p + q + 2) * (p + q + 1)) as f64 * binom[p + q][p];
            sums[triangle_index(p, q)] /= norm;
        }
    }
    sums
}

/// out[p * (order+1) + i] = a^i b^(p-i) for i <= p <= order.
fn mixed_powers(a: f64, b: f64, order: usize, out: &mut [f64]) {
    let w = order + 1;
    let mut pa = [1.0; 16];
    let mut pb = [1.0; 16];
    for e in 1..=order.min(15) {
        pa[e] = pa[e - 1] * a;
        pb[e] = pb[e - 1] * b;
    }
    if order > 15 {
        for p in 0..=order {
            for i in 0..=p {
                out[p * w + i] = a.powi(i as i32) * b.powi((p - i) as i32);
            }
        }
        return;
    }
    for p in 0..=order {
        for i in 0..=p {
            out[p * w + i] = pa[i] * pb[p - i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<NormalizedPoint> {
        v.iter().map(|&(x, y)| NormalizedPoint::new(x, y)).collect()
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    /// Rectangle [x0, x1] x [y0, y1]: m_ij = (x1^{i+1} - x0^{i+1})(y1^{j+1} - y0^{j+1}) / ((i+1)(j+1)).
    #[test]
    fn rectangle_matches_closed_form_both_orientations() {
        let (xa, xb, ya, yb) = (-0.13, 0.27, 0.05, 0.21);
        let ccw = pts(&[(xa, ya), (xb, ya), (xb, yb), (xa, yb)]);
        let cw: Vec<_> = ccw.iter().rev().copied().collect();
        for poly in [ccw, cw] {
            let m = Moments::from_polygon(&poly, 7).unwrap();
            for i in 0..=7usize {
                for j in 0..=7 - i {
                    let exact = (xb.powi(i as i32 + 1) - xa.powi(i as i32 + 1)) * (yb.powi(j as i32 + 1) - ya.powi(j as i32 + 1))
                        / ((i + 1) * (j + 1)) as f64;
                    assert!(rel(m.m(i, j), exact) < 1e-12, "m{i}{j}: {} vs {exact}", m.m(i, j));
                }
            }
        }
    }

    /// Triangle (0,0), (b,0), (0,h): m_ij = b^{i+1} h^{j+1} i! j! / (i+j+2)!.
    #[test]
    fn triangle_matches_closed_form() {
        let (b, h) = (0.3, 0.17);
        let m = Moments::from_polygon(&pts(&[(0.0, 0.0), (0.0, h), (b, 0.0)]), 6).unwrap();
        let fact = |n: usize| (1..=n).map(|k| k as f64).product::<f64>();
        for i in 0..=6usize {
            for j in 0..=6 - i {
                let exact = b.powi(i as i32 + 1) * h.powi(j as i32 + 1) * fact(i) * fact(j) / fact(i + j + 2);
                assert!(rel(m.m(i, j), exact) < 1e-12, "m{i}{j}");
            }
        }
    }

    #[test]
    fn bad_polygons_are_errors() {
        assert_eq!(Moments::from_polygon(&pts(&[(0.0, 0.0), (1.0, 0.0)]), 3), Err(MomentError::TooFewVertices { got: 2 }));
        assert!(matches!(
            Moments::from_polygon(&pts(&[(0.0, 0.0), (1.0, f64::NAN), (0.0, 1.0)]), 3),
            Err(MomentError::NonFiniteVertex { index: 1, .. })
        ));
        assert!(matches!(Moments::from_polygon(&pts(&[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]), 3), Err(MomentError::ZeroArea { .. })));
        assert!(matches!(Moments::from_polygon(&pts(&[(0.5, 0.5), (0.5, 0.5), (0.5, 0.5)]), 3), Err(MomentError::ZeroArea { .. })));
    }

    #[test]
    fn negative_index_is_zero() {
        let m = Moments::from_polygon(&pts(&[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]), 2).unwrap();
        assert_eq!(m.get(-1, 2), 0.0);
        assert_eq!(m.get(0, 0), 0.5);
    }
}
