//! Raw moments of an 8-bit image.
//!
//! Each pixel is its square [u - 1/2, u + 1/2] x [v - 1/2, v + 1/2] in pixel
//! units, mapped to normalized coordinates, and the moments are integrated
//! exactly over the squares:
//!
//! m_ij = Σ_{u,v} w(u, v) ∫_{x_l(u)}^{x_r(u)} x^i dx ∫_{y_t(v)}^{y_b(v)} y^j dy,
//!
//! with w the density of the pixel. This differs from ViSP's
//! vpMomentObject::fromImage, which samples x^i y^j at the pixel centre: the two
//! agree on m00, m10, m01, and the point samples lose a_pixel h^2/12 per pixel
//! in each second moment (h the pixel size), a bias that the integral does not
//! have. Runs of full pixels cost two table look-ups per moment order, so the
//! image is read once, 32 bytes at a time, and full or empty stretches are
//! skipped without per-pixel work.

use crate::frame::{FrameView, PixelsRef};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::{MomentError, Moments, triangle_index, triangle_len};

/// How pixel values become the density of the region.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Density {
    /// A pixel belongs to the object, with density 1, when its value is
    /// strictly greater than `threshold`.
    Binary { threshold: u8 },
    /// Density value / 255: the coverage of an anti-aliased render.
    Grey,
}

/// The 8-bit pixels of a view, after checking that they hold its window.
fn mono8<'a>(img: &FrameView<'a>) -> Result<&'a [u8], MomentError> {
    if !img.holds_window() {
        return Err(MomentError::BadImageBuffer { width: img.w, height: img.h, stride: img.stride, len: img.pixels.len() });
    }
    match img.pixels {
        PixelsRef::Mono8(p) => Ok(p),
        PixelsRef::Mono16(_) => Err(MomentError::ImageDepth { container: 16 }),
    }
}

const CHUNK: usize = 32;

/// Per-image tables of exact pixel integrals.
struct Tables {
    n: usize,
    /// edge[u * n + i] = x_e(u)^{i+1} / (i+1), x_e(u) the left edge of column u
    /// (u = 0..=width): a run [a, b] of full pixels adds edge[b+1] - edge[a].
    edge: Vec<f64>,
    /// col[u * n + i] = ∫ over column u of x^i dx.
    col: Vec<f64>,
}

impl Tables {
    /// The tables of the columns x0..x0+width.
    fn new(x0: usize, width: usize, cam: &Intrinsics, order: usize) -> Self {
        let n = order + 1;
        let mut edge = vec![0.0; (width + 1) * n];
        for u in 0..=width {
            let x = ((x0 + u) as f64 - 0.5 - cam.u0) / cam.px;
            let mut p = x;
            for i in 0..n {
                edge[u * n + i] = p / (i + 1) as f64;
                p *= x;
            }
        }
        let mut col = vec![0.0; width * n];
        for u in 0..width {
            for i in 0..n {
                col[u * n + i] = edge[(u + 1) * n + i] - edge[u * n + i];
            }
        }
        Self { n, edge, col }
    }

    /// Adds the run of full pixels a..=b to the row sums r.
    #[inline]
    fn add_run(&self, r: &mut [f64], a: usize, b: usize) {
        let (hi, lo) = (&self.edge[(b + 1) * self.n..(b + 2) * self.n], &self.edge[a * self.n..(a + 1) * self.n]);
        for i in 0..self.n {
            r[i] += hi[i] - lo[i];
        }
    }

    /// Adds pixel u with density w to the row sums r.
    #[inline]
    fn add_pixel(&self, r: &mut [f64], u: usize, w: f64) {
        let c = &self.col[u * self.n..(u + 1) * self.n];
        for i in 0..self.n {
            r[i] += w * c[i];
        }
    }
}

/// Largest byte of a chunk. Kept apart from [`chunk_min`] and out of line:
/// LLVM vectorizes each reduction alone, but neither a loop that does both nor
/// either one once inlined into the scan (measured: 5 times slower).
#[inline(never)]
fn chunk_max(chunk: &[u8; CHUNK]) -> u8 {
    let mut mx = 0u8;
    for &p in chunk {
        mx = mx.max(p);
    }
    mx
}

/// Largest byte of a row: most rows of a camera image miss the target.
#[inline(never)]
fn row_max(row: &[u8]) -> u8 {
    let mut mx = 0u8;
    for &p in row {
        mx = mx.max(p);
    }
    mx
}

/// Smallest byte of a chunk.
#[inline(never)]
fn chunk_min(chunk: &[u8; CHUNK]) -> u8 {
    let mut mn = u8::MAX;
    for &p in chunk {
        mn = mn.min(p);
    }
    mn
}

/// Scans one row; `full(p)` says a pixel is a full (density 1) one,
/// `chunk_empty(max)` and `chunk_full(min)` classify a chunk by its extremes,
/// `partial(p)` gives the density of a pixel that is neither (0 for none).
#[inline(always)]
fn scan_row(
    t: &Tables,
    row: &[u8],
    r: &mut [f64],
    full: impl Fn(u8) -> bool,
    chunk_empty: impl Fn(u8) -> bool,
    chunk_full: impl Fn(u8) -> bool,
    partial: impl Fn(u8) -> f64,
) {
    let mut start: Option<usize> = None;
    let per_pixel = |u: usize, p: u8, start: &mut Option<usize>, r: &mut [f64]| {
        if full(p) {
            if start.is_none() {
                *start = Some(u);
            }
        } else {
            if let Some(s) = start.take() {
                t.add_run(r, s, u - 1);
            }
            let w = partial(p);
            if w > 0.0 {
                t.add_pixel(r, u, w);
            }
        }
    };
    let mut u = 0;
    if chunk_empty(row_max(row)) {
        return;
    }
    for chunk in row.chunks_exact(CHUNK) {
        let chunk: &[u8; CHUNK] = chunk.try_into().expect("chunks_exact gives CHUNK bytes");
        if chunk_empty(chunk_max(chunk)) {
            if let Some(s) = start.take() {
                t.add_run(r, s, u - 1);
            }
        } else if chunk_full(chunk_min(chunk)) {
            if start.is_none() {
                start = Some(u);
            }
        } else {
            for (k, &p) in chunk.iter().enumerate() {
                per_pixel(u + k, p, &mut start, r);
            }
        }
        u += CHUNK;
    }
    for (k, &p) in row[u..].iter().enumerate() {
        per_pixel(u + k, p, &mut start, r);
    }
    if let Some(s) = start {
        t.add_run(r, s, row.len() - 1);
    }
}

/// Moments of an image: [`Moments::from_image`] for a frame, beside the
/// polygon's `Moments::from_polygon` of the core.
pub trait ImageMoments: Sized {
    /// Moments of an 8-bit image (a Mono8 view: a frame, or the window of
    /// one whose pixels lie where the window says) in normalized coordinates
    /// (see the module doc for the pixel model), for every i + j <= `order`.
    ///
    /// Errors: a buffer smaller than its size says, 16-bit pixels, or no
    /// object pixel.
    fn from_image(img: &FrameView, cam: &Intrinsics, density: Density, order: usize) -> Result<Self, MomentError>;
}

impl ImageMoments for Moments {
    fn from_image(img: &FrameView, cam: &Intrinsics, density: Density, order: usize) -> Result<Self, MomentError> {
        let pixels = mono8(img)?;
        let t = Tables::new(img.x0, img.w, cam, order);
        let n = order + 1;
        let mut r = vec![0.0; n];
        let mut yp = vec![0.0; n];
        let mut data = vec![0.0; triangle_len(order)];
        for v in 0..img.h {
            r.iter_mut().for_each(|x| *x = 0.0);
            let row = &pixels[v * img.stride..v * img.stride + img.w];
            match density {
                Density::Binary { threshold: th } => scan_row(&t, row, &mut r, |p| p > th, |mx| mx <= th, |mn| mn > th, |_| 0.0),
                Density::Grey => scan_row(&t, row, &mut r, |p| p == u8::MAX, |mx| mx == 0, |mn| mn == u8::MAX, |p| p as f64 / 255.0),
            }
            if r[0] == 0.0 {
                continue;
            }
            // ∫ over row v of y^j dy, exactly.
            let vs = (img.y0 + v) as f64;
            let (y0, y1) = ((vs - 0.5 - cam.v0) / cam.py, (vs + 0.5 - cam.v0) / cam.py);
            let (mut p0, mut p1) = (y0, y1);
            for (j, y) in yp.iter_mut().enumerate() {
                *y = (p1 - p0) / (j + 1) as f64;
                p0 *= y0;
                p1 *= y1;
            }
            for tot in 0..=order {
                for j in 0..=tot {
                    data[triangle_index(tot - j, j)] += r[tot - j] * yp[j];
                }
            }
        }
        if !(data[0] > 0.0) {
            return Err(MomentError::EmptyImage);
        }
        Ok(Moments::from_data(order, data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moment_servo_core::camera::NormalizedPoint;

    fn cam() -> Intrinsics {
        Intrinsics { width: 100, height: 80, px: 50.0, py: 40.0, u0: 49.5, v0: 39.5 }
    }

    /// Naive reference: every pixel's exact square integral, one at a time.
    fn naive(img: &[u8], c: &Intrinsics, density: Density, order: usize) -> Vec<f64> {
        let mut out = vec![0.0; triangle_len(order)];
        let w = c.width as usize;
        for (k, &p) in img.iter().enumerate() {
            let (u, v) = ((k % w) as f64, (k / w) as f64);
            let d = match density {
                Density::Binary { threshold } => (p > threshold) as u8 as f64,
                Density::Grey => p as f64 / 255.0,
            };
            if d == 0.0 {
                continue;
            }
            let (x0, x1) = ((u - 0.5 - c.u0) / c.px, (u + 0.5 - c.u0) / c.px);
            let (y0, y1) = ((v - 0.5 - c.v0) / c.py, (v + 0.5 - c.v0) / c.py);
            for tot in 0..=order {
                for j in 0..=tot {
                    let i = tot - j;
                    let ix = (x1.powi(i as i32 + 1) - x0.powi(i as i32 + 1)) / (i + 1) as f64;
                    let iy = (y1.powi(j as i32 + 1) - y0.powi(j as i32 + 1)) / (j + 1) as f64;
                    out[triangle_index(i, j)] += d * ix * iy;
                }
            }
        }
        out
    }

    #[test]
    fn fast_scan_equals_naive_sum() {
        let c = cam();
        // Stripes, single pixels, partial values, runs across chunk borders.
        let mut img = vec![0u8; 100 * 80];
        let mut s = 12345u32;
        for (k, p) in img.iter_mut().enumerate() {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            let (u, v) = (k % 100, k / 100);
            *p = if (20..70).contains(&u) && (10..60).contains(&v) { 255 } else { 0 };
            if (s >> 24) < 20 {
                *p = (s >> 8) as u8;
            }
        }
        for density in [Density::Binary { threshold: 127 }, Density::Grey] {
            let fast = Moments::from_image(&FrameView::mono8(100, 80, &img), &c, density, 5).unwrap();
            let slow = naive(&img, &c, density, 5);
            for tot in 0..=5usize {
                for j in 0..=tot {
                    let (a, b) = (fast.m(tot - j, j), slow[triangle_index(tot - j, j)]);
                    let scale = slow[0] * 1.0f64.powi(tot as i32);
                    assert!((a - b).abs() <= 1e-12 * scale, "{density:?} m{}{j}: {a} vs {b}", tot - j);
                }
            }
        }
    }

    #[test]
    fn full_image_rectangle_is_exact() {
        let c = cam();
        let img = vec![255u8; 100 * 80];
        let m = Moments::from_image(&FrameView::mono8(100, 80, &img), &c, Density::Grey, 3).unwrap();
        let (xa, xb) = (-0.5 - c.u0, 99.5 - c.u0);
        let poly = [
            NormalizedPoint::new(xa / c.px, (-0.5 - c.v0) / c.py),
            NormalizedPoint::new(xb / c.px, (-0.5 - c.v0) / c.py),
            NormalizedPoint::new(xb / c.px, (79.5 - c.v0) / c.py),
            NormalizedPoint::new(xa / c.px, (79.5 - c.v0) / c.py),
        ];
        let exact = Moments::from_polygon(&poly, 3).unwrap();
        assert!((m.area() - exact.area()).abs() < 1e-12 * exact.area());
        assert!((m.m(2, 0) - exact.m(2, 0)).abs() < 1e-12 * exact.m(2, 0));
        assert!((m.m(1, 2) - exact.m(1, 2)).abs() < 1e-12);
    }

    #[test]
    fn empty_and_short_buffers_are_errors() {
        let c = cam();
        let img = vec![0u8; 100 * 80];
        let v = FrameView::mono8(100, 80, &img);
        assert_eq!(Moments::from_image(&v, &c, Density::Grey, 3), Err(MomentError::EmptyImage));
        let short = FrameView::mono8(100, 81, &img);
        assert!(matches!(Moments::from_image(&short, &c, Density::Grey, 3), Err(MomentError::BadImageBuffer { .. })));
        let deep = vec![0u16; 100 * 80];
        let deep = FrameView::mono16(100, 80, &deep);
        assert_eq!(Moments::from_image(&deep, &c, Density::Grey, 3), Err(MomentError::ImageDepth { container: 16 }));
    }
}
