//! The CPU rasterizer: the same images as the wgpu one, where no adapter exists.
//!
//! Sampling model (shared with `shaders/target.wgsl`): the image is sampled on a
//! regular S x S grid per pixel, sub-sample (i, j) of pixel (u, v) at
//! framebuffer coordinates (u + (i + 1/2)/S, v + (j + 1/2)/S), where the
//! framebuffer coordinate of the pixel centre (u, v) is (u + 1/2, v + 1/2).
//! A sample is in the target when it lies inside the projected outline, with
//! spans half-open on the right like the GPU's top-left fill rule. The pixel's
//! value is round(255 n / S^2), n the number of samples inside. S = 1 gives a
//! binary image, S = 4 a 16-level anti-aliased one.

use super::{RenderError, homography};
use image::GrayImage;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::SourceError;
use moment_servo_core::target::{MIN_DEPTH_M, Shape, Target, TargetError};
use nalgebra::{Isometry3, Matrix3, Point2, Vector3};

/// Scanline rasterizer of targets, f64 throughout.
#[derive(Debug, Clone, Copy)]
pub struct CpuRenderer {
    pub cam: Intrinsics,
    /// Samples per pixel side, 1 (binary) to 16.
    pub supersample: u32,
}

impl CpuRenderer {
    pub fn new(cam: Intrinsics, supersample: u32) -> Result<Self, RenderError> {
        cam.validate().map_err(RenderError::Camera)?;
        super::check_supersample(supersample)?;
        Ok(Self { cam, supersample })
    }

    /// Renders the target at c_T_o (its pose in the camera frame).
    pub fn render(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, RenderError> {
        let h = homography(&self.cam, c_t_o);
        let (w, ht, s) = (self.cam.width as usize, self.cam.height as usize, self.supersample as usize);
        let mut counts = vec![0u16; w * ht];
        for p in target.vertices_in_camera(c_t_o) {
            if !(p.z >= MIN_DEPTH_M) {
                return Err(TargetError::BehindCamera { depth_m: p.z }.into());
            }
        }
        match &target.shape {
            Shape::Polygon { outline, .. } => {
                let fb: Vec<Point2<f64>> = outline.iter().map(|q| apply(&h, q)).collect();
                fill_polygon(&fb, w, ht, s, &mut counts);
            }
            Shape::Mask(m) => {
                let inv = h.try_inverse().ok_or(RenderError::Source(SourceError::Degenerate))?;
                let corners: Vec<Point2<f64>> = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
                    .iter()
                    .map(|&(x, y)| apply(&h, &Point2::new(x * m.width_m, y * m.height_m)))
                    .collect();
                let (tw, th) = (m.image.width() as f64, m.image.height() as f64);
                let texels = m.image.as_raw();
                let inside = |xo: f64, yo: f64| {
                    let tx = ((xo / m.width_m + 0.5) * tw).floor();
                    let ty = ((yo / m.height_m + 0.5) * th).floor();
                    tx >= 0.0 && ty >= 0.0 && tx < tw && ty < th && texels[ty as usize * tw as usize + tx as usize] > 127
                };
                fill_mapped(&corners, &inv, w, ht, s, &mut counts, inside);
            }
        }
        // round(255 c / S^2) for every possible count c, looked up per pixel.
        let n = (s * s) as u32;
        let lut: Vec<u8> = (0..=n).map(|c| ((c * 255 + n / 2) / n) as u8).collect();
        let pixels = counts.iter().map(|&c| lut[c as usize]).collect();
        Ok(GrayImage::from_raw(self.cam.width, self.cam.height, pixels).expect("buffer matches size"))
    }
}

/// (x, y) of the homography H applied to the object-plane point q.
pub(crate) fn apply(h: &Matrix3<f64>, q: &Point2<f64>) -> Point2<f64> {
    let p = h * Vector3::new(q.x, q.y, 1.0);
    Point2::new(p.x / p.z, p.y / p.z)
}

/// Even-odd scanline fill of a polygon in framebuffer coordinates on the
/// S x S sub-sample grid, adding the samples inside to the pixel counts.
///
/// Sub-row r (at y = (r + 1/2)/S) crosses edge (a, b) when
/// (a_y <= y) != (b_y <= y), at x = a_x + (y - a_y)(b_x - a_x)/(b_y - a_y);
/// the crossings, sorted, pair into spans. The edges are bucketed by the
/// sub-rows they can cross (an active edge list), so a row costs its
/// crossings, not the outline's length.
pub(crate) fn fill_polygon(fb: &[Point2<f64>], w: usize, h: usize, s: usize, counts: &mut [u16]) {
    let sf = s as f64;
    let rows = h * s;
    let n = fb.len();
    // (first and one-past-last candidate sub-row, vertex index) of each
    // edge that is neither horizontal nor off the grid.
    let mut edges: Vec<(usize, usize, usize)> = Vec::with_capacity(n);
    for k in 0..n {
        let (a, b) = (fb[k], fb[(k + 1) % n]);
        let (lo, hi) = (a.y.min(b.y), a.y.max(b.y));
        if !(lo < hi) || !lo.is_finite() || !hi.is_finite() {
            continue;
        }
        // One sub-row of slack either side; the exact test below decides.
        let r0 = ((lo * sf - 0.5).ceil() - 1.0).max(0.0);
        let r1 = ((hi * sf - 0.5).ceil() + 1.0).min(rows as f64);
        if r1 > r0 {
            edges.push((r0 as usize, r1 as usize, k));
        }
    }
    if edges.is_empty() {
        return;
    }
    edges.sort_unstable_by_key(|e| e.0);
    let first = edges[0].0;
    let last = edges.iter().map(|e| e.1).max().unwrap_or(0);
    let (mut next, mut active): (usize, Vec<(usize, usize, usize)>) = (0, Vec::with_capacity(16));
    let mut xs: Vec<f64> = Vec::with_capacity(16);
    // Whole pixels of a span add S to their count: as a difference row
    // (+S at the first, -S past the last), summed once per pixel row.
    let mut diff = vec![0i32; w + 1];
    let mut dirty = false;
    for r in first..last {
        while next < edges.len() && edges[next].0 <= r {
            active.push(edges[next]);
            next += 1;
        }
        active.retain(|e| e.1 > r);
        let y = (r as f64 + 0.5) / sf;
        xs.clear();
        for &(_, _, k) in &active {
            let (a, b) = (fb[k], fb[(k + 1) % n]);
            if (a.y <= y) != (b.y <= y) {
                xs.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        if xs.len() >= 2 {
            xs.sort_by(f64::total_cmp);
            let row = &mut counts[(r / s) * w..(r / s + 1) * w];
            for pair in xs.chunks_exact(2) {
                dirty |= add_span(row, &mut diff, w, s, pair[0], pair[1]);
            }
        }
        if dirty && (r % s == s - 1 || r + 1 == last) {
            let row = &mut counts[(r / s) * w..(r / s + 1) * w];
            let mut acc = 0i32;
            for (c, d) in row.iter_mut().zip(diff.iter_mut()) {
                acc += *d;
                *d = 0;
                *c = (i32::from(*c) + acc) as u16;
            }
            diff[w] = 0;
            dirty = false;
        }
    }
}

/// Adds the sub-samples k with centre (k + 1/2)/S in [xl, xr) to their
/// pixels: the partial pixels at either end to `row`, the whole ones
/// between as +S..-S in the difference row `diff` (returns whether it did).
fn add_span(row: &mut [u16], diff: &mut [i32], w: usize, s: usize, xl: f64, xr: f64) -> bool {
    let sf = s as f64;
    let k0 = (xl * sf - 0.5).ceil().max(0.0);
    let k1 = (xr * sf - 0.5).ceil().min((w * s) as f64);
    if !(k1 > k0) {
        return false;
    }
    let (k0, k1) = (k0 as usize, k1 as usize);
    let (u0, u1) = (k0 / s, (k1 - 1) / s);
    if u0 == u1 {
        row[u0] += (k1 - k0) as u16;
        return false;
    }
    row[u0] += (s * (u0 + 1) - k0) as u16;
    row[u1] += (k1 - s * u1) as u16;
    if u1 > u0 + 1 {
        diff[u0 + 1] += s as i32;
        diff[u1] -= s as i32;
        return true;
    }
    false
}

/// Fills a mapped texture: every sub-sample inside the projected quad `corners`
/// is mapped back to the object plane by `inv` and counted where `inside`.
fn fill_mapped(
    corners: &[Point2<f64>],
    inv: &Matrix3<f64>,
    w: usize,
    h: usize,
    s: usize,
    counts: &mut [u16],
    inside: impl Fn(f64, f64) -> bool,
) {
    let sf = s as f64;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for c in corners {
        (x0, x1, y0, y1) = (x0.min(c.x), x1.max(c.x), y0.min(c.y), y1.max(c.y));
    }
    let clampi = |v: f64, hi: usize| v.max(0.0).min(hi as f64) as usize;
    let (k0, k1) = (clampi((x0 * sf - 0.5).floor(), w * s), clampi((x1 * sf + 0.5).ceil(), w * s));
    let (r0, r1) = (clampi((y0 * sf - 0.5).floor(), h * s), clampi((y1 * sf + 0.5).ceil(), h * s));
    for r in r0..r1 {
        let y = (r as f64 + 0.5) / sf;
        for k in k0..k1 {
            let x = (k as f64 + 0.5) / sf;
            let o = inv * Vector3::new(x, y, 1.0);
            if o.z != 0.0 && inside(o.x / o.z, o.y / o.z) {
                counts[(r / s) * w + k / s] += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn span_counts_partial_and_full_pixels() {
        let mut row = vec![0u16; 4];
        let mut diff = vec![0i32; 5];
        // S = 4: samples at (k + 0.5)/4; [0.3, 2.1) holds k = 1..=7 (centres 0.375 .. 1.875) and k = 8 (2.125 > 2.1: no).
        assert!(!add_span(&mut row, &mut diff, 4, 4, 0.3, 2.1));
        assert_eq!(row, vec![3, 4, 0, 0]);
        let mut row = vec![0u16; 4];
        add_span(&mut row, &mut diff, 4, 1, 0.5, 2.5);
        assert_eq!(row, vec![1, 1, 0, 0]);
        // Whole pixels between the ends go to the difference row.
        let mut row = vec![0u16; 4];
        assert!(add_span(&mut row, &mut diff, 4, 4, 0.3, 3.6));
        assert_eq!((row, &diff[..]), (vec![3, 0, 0, 2], &[0, 4, 0, -4, 0][..]));
    }

    /// The filled counts of a polygon equal a per-sample point-in-polygon
    /// (even-odd) count.
    #[test]
    fn fill_matches_the_sample_count() {
        let poly = [Point2::new(1.3, 0.7), Point2::new(9.6, 2.2), Point2::new(6.1, 8.9), Point2::new(4.0, 3.5), Point2::new(0.4, 7.7)];
        let (w, h, s) = (11, 10, 4);
        let mut counts = vec![0u16; w * h];
        fill_polygon(&poly, w, h, s, &mut counts);
        let inside = |x: f64, y: f64| {
            let mut c = false;
            for k in 0..poly.len() {
                let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                if (a.y <= y) != (b.y <= y) && x < a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y) {
                    c = !c;
                }
            }
            c
        };
        for v in 0..h {
            for u in 0..w {
                let n = (0..s * s)
                    .filter(|k| inside(u as f64 + ((k % s) as f64 + 0.5) / s as f64, v as f64 + ((k / s) as f64 + 0.5) / s as f64))
                    .count();
                assert_eq!(counts[v * w + u] as usize, n, "pixel ({u}, {v})");
            }
        }
    }
}
