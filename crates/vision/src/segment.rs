//! The image pipeline for real frames: from a camera's grey frame (any bit
//! depth, a dark level, noise, blur, clutter around the target) to the
//! moments of the target's region, in undistorted normalized coordinates.
//! The simulator's realistic camera and the hardware camera sources both use
//! it.
//!
//! Per frame:
//!
//! 1. **Threshold**: to acquire, Otsu's (the grey level t that maximizes
//!    the between-class variance w0 w1 (mu0 - mu1)^2 of the histogram of the
//!    searched pixels); while tracking, the midpoint (fg + bg)/2 of the last
//!    region's levels (step 5); or a calibrated level throughout.
//! 2. **Connected components** of the pixels beyond t (8-connected).
//! 3. **The target's region**: while tracking, the component whose centroid
//!    is nearest the prediction (the last centroid plus the last motion),
//!    within the centroid gate, with a pixel count within the area gate of
//!    the predicted count; none is a lost target ([`SegmentError::Lost`]).
//!    The predicted count is n_k g_k: n_k the last region's pixels beyond the
//!    threshold this frame uses (counted in the last frame, so that the switch
//!    from Otsu's threshold to the midpoint changes nothing), g_k = A_k /
//!    A_(k-1) the last frame's growth of the sub-pixel area A (step 5), clamped
//!    to the gate: the area of a target the camera approaches grows by a
//!    factor per frame that the prediction follows (1 after an acquisition). To acquire (the
//!    first frame, or after a reset), the components that do not touch the
//!    image border and the one nearest a seed where one is given
//!    ([`Pipeline::seed`]), else, once a template is set, the one whose rotation- and
//!    scale-invariant shape numbers (phi_1 = eta20 + eta02 and
//!    psi_4 = eta40 + 2 eta22 + eta04, eta_pq = mu_pq / mu00^((p+q)/2+1))
//!    are nearest the template's, else the largest.
//! 4. **Holes filled**: background pixels the region encloses join it.
//! 5. **Sub-pixel edges**: the region's interior level fg (fitted over its
//!    pixels deeper than the band) and the surrounding level bg (fitted over
//!    a ring just beyond the band), each a quadratic over the image (shading
//!    and vignetting vary them across the region), make each pixel within `band_px` of the
//!    region's boundary a coverage w = (I - bg) / (fg - bg), unclipped, so
//!    noise averages out instead of biasing the area; deeper pixels weigh 1.
//!    For any symmetric blur this keeps m00 and the centroid of the sharp
//!    region (the blurred image's integral is the sharp one's).
//! 6. **Moments in undistorted normalized coordinates**: each pixel's square
//!    maps, through the inverse of the lens distortion, to a small
//!    parallelogram with centre c and edge vectors a, b (the columns of the
//!    inverse Jacobian over px, py); its moment is, to second order,
//!    ∬ x^i y^j = |a x b| (f(c) + (1/24) (a^T H a + b^T H b)), H the Hessian of
//!    f = x^i y^j (exact for a square and i + j <= 3).

use crate::frame::{Frame, FrameView};
use crate::lens::Distortion;
use crate::statics::Shared;
use image::GrayImage;
use moment_servo_core::camera::{Intrinsics, NormalizedPoint, PixelPoint};
use moment_servo_core::moments::{Moments, triangle_index, triangle_len};
use moment_servo_core::source::SegmentedImage;
use std::sync::{Arc, OnceLock};
use thiserror::Error;

/// Errors of the pipeline.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SegmentError {
    /// The tracked region is not in this frame (no component within the gates).
    #[error("lost the target: {0}")]
    Lost(String),
    /// No candidate region to acquire.
    #[error("no target region in the frame: {0}")]
    NoRegion(String),
    /// The frame does not match the camera.
    #[error("bad frame: {0}")]
    BadFrame(String),
}

/// How the threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// Otsu's threshold of the searched pixels.
    Otsu,
    /// A calibrated level, DN above the dark level.
    Fixed(f64),
}

/// Whether the target is brighter or darker than what surrounds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polarity {
    Bright,
    Dark,
}

/// The pipeline's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    pub threshold: Threshold,
    pub polarity: Polarity,
    /// Subtracted from every pixel, DN.
    pub dark_level: f64,
    /// Largest value a pixel can take, DN (2^bits - 1).
    pub max_value: f64,
    /// Smallest component that can be the target, pixels.
    pub min_area_px: usize,
    /// Centroid gate: the region's centroid within max(gate_px, sqrt(area)/2)
    /// of its prediction, pixels.
    pub gate_px: f64,
    /// Area gate: the region's pixel count within [1/g, g] times its
    /// prediction (module doc, step 3).
    pub area_gate: f64,
    /// Half-width of the sub-pixel edge band, pixels.
    pub band_px: usize,
    /// The lens' distortion.
    pub distortion: Distortion,
    /// Whether moments are taken in undistorted coordinates.
    pub correct_distortion: bool,
}

impl PipelineConfig {
    /// Otsu, a bright target, the gates of a 20 Hz loop at the law's saturation (60 px, 1.5 x), a
    /// 3-pixel band; no distortion.
    pub fn new(dark_level: f64, max_value: f64) -> Self {
        Self {
            threshold: Threshold::Otsu,
            polarity: Polarity::Bright,
            dark_level,
            max_value,
            min_area_px: 12,
            gate_px: 60.0,
            area_gate: 1.5,
            band_px: 3,
            distortion: Distortion::NONE,
            correct_distortion: true,
        }
    }
}

/// The target's region in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Pixels of the filled binary region.
    pub pixels: usize,
    /// Its centroid, pixels.
    pub centroid_px: (f64, f64),
    /// Its bounding box x0, y0, x1, y1 (inclusive), sensor pixels.
    pub bbox: [usize; 4],
    /// The threshold, the interior and surrounding levels, DN above dark.
    pub threshold: f64,
    pub fg: f64,
    pub bg: f64,
    /// Smallest distance from the region to the image border, pixels.
    pub border_px: f64,
    /// Number of components beyond the threshold in the searched area.
    pub components: usize,
    /// Each pixel's weight in the moments, over the bounding box grown by
    /// the band (row-major, `weights_box`), for drawing the segmentation.
    pub weights: Vec<f32>,
    pub weights_box: [usize; 4],
}

/// What the tracker remembers between frames.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    centroid: (f64, f64),
    motion: (f64, f64),
    /// The region's pixels beyond the next frame's threshold.
    pixels: usize,
    /// The region's sub-pixel area (the sum of its weights), pixels.
    area: f64,
    /// A_k / A_(k-1), clamped to the area gate (1 after an acquisition).
    growth: f64,
    bbox: [usize; 4],
    /// (fg + bg) / 2 of the region: the next frame's threshold.
    mid: f64,
}

/// Per-pixel geometry: undistorted centre and edge vectors (normalized).
type Geom = [f64; 6];

/// The pipeline with its tracking state.
#[derive(Debug)]
pub struct Pipeline {
    pub config: PipelineConfig,
    cam: Intrinsics,
    track: Option<Track>,
    template: Option<[f64; 2]>,
    seed: Option<(f64, f64)>,
    geometry: Arc<GeometryCache>,
}

/// The per-pixel geometry of a camera and distortion, computed row by row
/// as rows are first read, and shared by every pipeline of the same camera
/// and distortion in the process ([`crate::statics`]).
#[derive(Debug)]
struct GeometryCache {
    cam: Intrinsics,
    distortion: Distortion,
    rows: Box<[OnceLock<Box<[Geom]>>]>,
}

impl GeometryCache {
    fn new(cam: Intrinsics, distortion: Distortion) -> Arc<Self> {
        static SHARED: Shared<(Intrinsics, Distortion), GeometryCache> = Shared::new();
        SHARED.get_or_make((cam, distortion), || Self { cam, distortion, rows: (0..cam.height).map(|_| OnceLock::new()).collect() })
    }

    /// Row v's geometry.
    fn row(&self, v: usize) -> &[Geom] {
        self.rows[v]
            .get_or_init(|| (0..self.cam.width).map(|u| pixel_geometry(&self.cam, &self.distortion, f64::from(u), v as f64)).collect())
    }
}

impl Clone for Pipeline {
    fn clone(&self) -> Self {
        Self {
            config: self.config,
            cam: self.cam,
            track: self.track,
            template: self.template,
            seed: self.seed,
            geometry: self.geometry.clone(),
        }
    }
}

/// A run of pixels beyond the threshold: row y, columns x0..x1 (searched
/// rectangle coordinates), and its component's label.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: usize,
    x0: usize,
    x1: usize,
    label: u32,
}

/// A candidate component's statistics.
#[derive(Debug, Clone, Default)]
struct Comp {
    n: usize,
    sums: [f64; 15],
    bbox: [usize; 4],
    touches: bool,
}

impl Comp {
    fn centroid(&self) -> (f64, f64) {
        (self.sums[1] / self.n as f64, self.sums[2] / self.n as f64)
    }

    /// (phi_1, psi_4) of the module doc, from the binary moments.
    fn shape(&self) -> [f64; 2] {
        let s = &self.sums;
        let n = self.n as f64;
        let (cx, cy) = self.centroid();
        // Raw sums: 0:1 1:x 2:y 3:xx 4:xy 5:yy 6:xxx 7:xxy 8:xyy 9:yyy 10:x4 11:x3y 12:x2y2 13:xy3 14:y4.
        let mu20 = s[3] - n * cx * cx;
        let mu02 = s[5] - n * cy * cy;
        let e = |k: usize| s[k] / n;
        // Fourth-order central moments from raw ones (binomial expansion).
        let mu40 = n * (e(10) - 4.0 * cx * e(6) + 6.0 * cx * cx * e(3) - 3.0 * cx.powi(4));
        let mu04 = n * (e(14) - 4.0 * cy * e(9) + 6.0 * cy * cy * e(5) - 3.0 * cy.powi(4));
        let mu22 = n
            * (e(12) - 2.0 * cy * e(7) - 2.0 * cx * e(8) + cy * cy * e(3) + cx * cx * e(5) + 4.0 * cx * cy * e(4)
                - 3.0 * cx * cx * cy * cy);
        [(mu20 + mu02) / (n * n), (mu40 + 2.0 * mu22 + mu04) / n.powi(3)]
    }
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// Otsu's threshold of integer levels (the histogram of `values` rounded
/// down): the t maximizing w0(t) w1(t) (mu0(t) - mu1(t))^2, class 0 the
/// levels <= t. Returns the level between the classes, t + 1/2.
pub fn otsu(values: &[f64]) -> Option<f64> {
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if !(hi > lo) {
        return None;
    }
    let lo = lo.floor();
    let bins = ((hi.floor() - lo) as usize + 1).min(1 << 16);
    let scale = if bins == 1 << 16 { (bins - 1) as f64 / (hi - lo) } else { 1.0 };
    let mut hist = vec![0f64; bins];
    for &v in values {
        hist[(((v - lo) * scale) as usize).min(bins - 1)] += 1.0;
    }
    let total: f64 = hist.iter().sum();
    let sum_all: f64 = hist.iter().enumerate().map(|(i, &c)| i as f64 * c).sum();
    let (mut w0, mut s0, mut best, mut best_t) = (0.0, 0.0, -1.0, 0usize);
    for (t, &c) in hist.iter().enumerate().take(bins - 1) {
        w0 += c;
        s0 += t as f64 * c;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (s0 / w0, (sum_all - s0) / w1);
        let var = w0 * w1 * (m0 - m1) * (m0 - m1);
        if var > best {
            best = var;
            best_t = t;
        }
    }
    Some(lo + (best_t as f64 + 0.5) / scale)
}

/// A level over the image: c0 + c1 x + c2 y + c3 x^2 + c4 x y + c5 y^2, fitted
/// by least squares to samples (x, y, level), refitted once without the
/// samples more than 3 median absolute deviations off (a distractor's edge,
/// a dust speck); a constant (the median) below 30 samples.
#[derive(Debug, Clone, Copy)]
struct LevelFit {
    c: [f64; 6],
}

impl LevelFit {
    fn constant(v: f64) -> Self {
        Self { c: [v, 0.0, 0.0, 0.0, 0.0, 0.0] }
    }

    fn at(&self, x: f64, y: f64) -> f64 {
        let c = &self.c;
        c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y
    }

    fn fit(samples: &[(f64, f64, f64)]) -> Option<Self> {
        let mut levels: Vec<f64> = samples.iter().map(|s| s.2).collect();
        let med = median(&mut levels)?;
        if samples.len() < 30 {
            return Some(Self::constant(med));
        }
        // The normal equations A c = b, A = sum r r^T (its upper triangle,
        // mirrored), b = sum r level, r = (1, x, y, x^2, xy, y^2), over the
        // samples `keep` takes.
        let solve = |keep: &[bool]| -> Option<LevelFit> {
            let mut a = [0.0f64; 21];
            let mut b = [0.0f64; 6];
            for (s, _) in samples.iter().zip(keep).filter(|(_, k)| **k) {
                let r = [1.0, s.0, s.1, s.0 * s.0, s.0 * s.1, s.1 * s.1];
                let mut k = 0;
                for i in 0..6 {
                    for j in i..6 {
                        a[k] += r[i] * r[j];
                        k += 1;
                    }
                    b[i] += r[i] * s.2;
                }
            }
            let mut m = nalgebra::Matrix6::<f64>::zeros();
            let mut k = 0;
            for i in 0..6 {
                for j in i..6 {
                    (m[(i, j)], m[(j, i)]) = (a[k], a[k]);
                    k += 1;
                }
            }
            let c = m.cholesky()?.solve(&nalgebra::Vector6::from(b));
            Some(LevelFit { c: [c[0], c[1], c[2], c[3], c[4], c[5]] })
        };
        let first = solve(&vec![true; samples.len()]).unwrap_or(Self::constant(med));
        let dev: Vec<f64> = samples.iter().map(|s| (s.2 - first.at(s.0, s.1)).abs()).collect();
        let mad = median(&mut dev.clone())?.max(1e-9);
        let keep: Vec<bool> = dev.iter().map(|d| *d <= 3.0 * 1.4826 * mad).collect();
        Some(solve(&keep).unwrap_or(first))
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    v.select_nth_unstable_by(k, f64::total_cmp);
    Some(v[k])
}

/// Fills the holes of `region` (w x h, row-major) and returns what stays
/// outside: the background runs of each row, each joined (union-find) to
/// the background runs of the row above that share a column with it
/// (4-connected), are outside where their component reaches the grid's
/// edge; the other background pixels become region.
fn fill_holes(region: &mut [bool], w: usize, h: usize) -> Vec<bool> {
    // (row, first column, one past the last).
    let mut runs: Vec<(usize, usize, usize)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut edge: Vec<bool> = Vec::new();
    let mut above = 0..0;
    for y in 0..h {
        let here = runs.len();
        let mut k = above.start;
        let mut x = 0;
        while x < w {
            if region[y * w + x] {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && !region[y * w + x] {
                x += 1;
            }
            let id = runs.len() as u32;
            parent.push(id);
            edge.push(y == 0 || y + 1 == h || x0 == 0 || x == w);
            // The runs above are sorted and disjoint: skip those that end
            // before this one starts, join those that start before it ends.
            while k < above.end && runs[k].2 <= x0 {
                k += 1;
            }
            let mut j = k;
            while j < above.end && runs[j].1 < x {
                let (a, b) = (find(&mut parent, id), find(&mut parent, j as u32));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
                j += 1;
            }
            runs.push((y, x0, x));
        }
        above = here..runs.len();
    }
    for i in 0..runs.len() {
        let r = find(&mut parent, i as u32) as usize;
        edge[r] |= edge[i];
    }
    let mut outside = vec![false; w * h];
    for (i, &(y, x0, x1)) in runs.iter().enumerate() {
        let r = find(&mut parent, i as u32) as usize;
        let mask: &mut [bool] = if edge[r] { &mut outside } else { region };
        mask[y * w + x0..y * w + x1].fill(true);
    }
    outside
}

crate::avx2_where_present! {
    /// Chessboard distance to the nearest pixel where `inside` is false (0 on
    /// such pixels), capped at `cap` >= 1, over a w x h grid; beyond the grid
    /// counts as false when `edge_false`, else as true. A pixel lies at
    /// distance k or more when the square of side 2k - 1 about it lies
    /// inside: the square erosions E_k = min over the 3 x 3 neighbours of
    /// E_(k-1) (E_1 the mask), each a minimum along the rows and then along
    /// the columns, give min(d, cap) = sum of E_k for k = 1..=cap (in u16
    /// lanes, which vectorize).
    fn chessboard(inside: &[bool], w: usize, h: usize, edge_false: bool, cap: u16) -> Vec<u16> {
        let pad = u16::from(!edge_false);
        let mut e: Vec<u16> = inside.iter().map(|&b| u16::from(b)).collect();
        let mut d = e.clone();
        let mut rows = vec![0u16; w * h];
        let mut line = vec![0u16; w + 2];
        for _ in 1..cap {
            // Along the rows: each row padded by the outside's value.
            for (er, rr) in e.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
                line[0] = pad;
                line[1..=w].copy_from_slice(er);
                line[w + 1] = pad;
                for ((r, a), (b, c)) in rr.iter_mut().zip(&line[..w]).zip(line[1..=w].iter().zip(&line[2..])) {
                    *r = (*a).min(*b).min(*c);
                }
            }
            // Along the columns, the rows beyond the grid the outside's value.
            let mut any = 0u16;
            for y in 0..h {
                let row = &rows[y * w..(y + 1) * w];
                let out = &mut e[y * w..(y + 1) * w];
                out.copy_from_slice(row);
                for r in [y.checked_sub(1), (y + 1 < h).then_some(y + 1)] {
                    match r {
                        Some(r) => out.iter_mut().zip(&rows[r * w..(r + 1) * w]).for_each(|(o, &n)| *o = (*o).min(n)),
                        None => out.iter_mut().for_each(|o| *o = (*o).min(pad)),
                    }
                }
                for (dd, &o) in d[y * w..(y + 1) * w].iter_mut().zip(&*out) {
                    *dd += o;
                    any |= o;
                }
            }
            if any == 0 {
                break;
            }
        }
        d
    }
}

impl Pipeline {
    /// A pipeline for frames of the camera `cam`.
    pub fn new(config: PipelineConfig, cam: Intrinsics) -> Self {
        Self { config, cam, track: None, template: None, seed: None, geometry: GeometryCache::new(cam, config.distortion) }
    }

    /// The intrinsics the pipeline maps pixels with.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    /// Forgets the tracked region (the next frame acquires anew); the shape
    /// template stays.
    pub fn reset(&mut self) {
        self.track = None;
    }

    /// Whether a region is being tracked.
    pub fn tracking(&self) -> bool {
        self.track.is_some()
    }

    /// Seeds the next acquisition with where the target is (pixels): an
    /// operator's selection. The component nearest it is taken, whatever
    /// the template says; the seed is used once.
    pub fn seed(&mut self, centroid_px: (f64, f64)) {
        self.seed = Some(centroid_px);
    }

    /// Sets the acquisition template to the shape of `region`'s binary mask
    /// as the last frame segmented it.
    pub fn set_template(&mut self, shape: [f64; 2]) {
        self.template = Some(shape);
    }

    /// The template's shape numbers, if set.
    pub fn template(&self) -> Option<[f64; 2]> {
        self.template
    }

    /// The window the next frame's region is searched in while tracking
    /// (x0, y0, x1, y1 inclusive): the last region's box, moved by its last
    /// motion and grown by the gate and the band; `None` when not tracking
    /// (the whole frame is searched).
    pub fn search_window(&self) -> Option<[usize; 4]> {
        let t = self.track?;
        let (w, h) = (self.cam.width as f64, self.cam.height as f64);
        let g = self.gate(&t) + (2 * self.config.band_px + 4) as f64 + t.motion.0.abs().max(t.motion.1.abs());
        let b = t.bbox;
        let (mx, my) = t.motion;
        let x0 = (b[0] as f64 + mx.min(0.0) - g).max(0.0) as usize;
        let y0 = (b[1] as f64 + my.min(0.0) - g).max(0.0) as usize;
        let x1 = (b[2] as f64 + mx.max(0.0) + g).min(w - 1.0) as usize;
        let y1 = (b[3] as f64 + my.max(0.0) + g).min(h - 1.0) as usize;
        Some([x0, y0, x1, y1])
    }

    fn gate(&self, t: &Track) -> f64 {
        self.config.gate_px.max((t.pixels as f64).sqrt() / 2.0)
    }

    /// Segments one frame and returns the target region's moments (order
    /// `order`, normalized, undistorted when configured) and the region.
    pub fn process(&mut self, f: &FrameView, order: usize) -> Result<(Moments, Region), SegmentError> {
        let cfg = self.config;
        if (f.width, f.height) != (self.cam.width as usize, self.cam.height as usize) {
            return Err(SegmentError::BadFrame(format!(
                "a {} x {} frame from a camera calibrated at {} x {}",
                f.width, f.height, self.cam.width, self.cam.height
            )));
        }
        if f.w == 0 || f.h == 0 || f.x0 + f.w > f.width || f.y0 + f.h > f.height || !f.holds_window() {
            return Err(SegmentError::BadFrame(format!("window {}+{} x {}+{} outside the frame or short", f.x0, f.w, f.y0, f.h)));
        }
        // The searched rectangle, in window coordinates.
        let (sx0, sy0, sx1, sy1) = match self.search_window() {
            Some([x0, y0, x1, y1]) if x0 >= f.x0 && y0 >= f.y0 && x1 < f.x0 + f.w && y1 < f.y0 + f.h => {
                (x0 - f.x0, y0 - f.y0, x1 - f.x0, y1 - f.y0)
            }
            _ => (0, 0, f.w - 1, f.h - 1),
        };
        let (sw, sh) = (sx1 - sx0 + 1, sy1 - sy0 + 1);
        // Target-ness: the value above dark (bright target) or below full scale (dark).
        let level = |p: u16| -> f64 {
            let v = f64::from(p) - cfg.dark_level;
            match cfg.polarity {
                Polarity::Bright => v,
                Polarity::Dark => cfg.max_value - cfg.dark_level - v,
            }
        };
        let mut s = Vec::with_capacity(sw * sh);
        for y in sy0..=sy1 {
            f.extend_row(y, sx0..=sx1, &mut s, level);
        }
        let t = match (cfg.threshold, self.track) {
            (Threshold::Fixed(t), _) => t,
            (Threshold::Otsu, Some(tr)) => tr.mid,
            (Threshold::Otsu, None) => otsu(&s).ok_or_else(|| SegmentError::NoRegion("a uniform frame".into()))?,
        };
        // Components, 8-connected: the runs of pixels beyond t in each row,
        // a run joined (union-find) to every run of the row above that it
        // touches (overlapping or diagonal: [x0 - 1, x1 + 1)).
        let mut runs: Vec<Run> = Vec::new();
        let mut parent: Vec<u32> = Vec::new();
        let mut above = 0..0;
        for y in 0..sh {
            let row = &s[y * sw..(y + 1) * sw];
            let here = runs.len();
            let mut x = 0;
            while x < sw {
                if !(row[x] > t) {
                    x += 1;
                    continue;
                }
                let x0 = x;
                while x < sw && row[x] > t {
                    x += 1;
                }
                let mut l = u32::MAX;
                for k in above.clone() {
                    let r: &Run = &runs[k];
                    if r.x1 < x0 || r.x0 > x {
                        continue;
                    }
                    let lk = find(&mut parent, r.label);
                    if l == u32::MAX {
                        l = lk;
                    } else if lk != l {
                        let (a, b) = (l.min(lk), l.max(lk));
                        parent[b as usize] = a;
                        l = a;
                    }
                }
                if l == u32::MAX {
                    l = parent.len() as u32;
                    parent.push(l);
                }
                runs.push(Run { y, x0, x1: x, label: l });
            }
            above = here..runs.len();
        }
        let mut comps: Vec<Comp> = vec![Comp::default(); parent.len()];
        let (fw, fh) = (f.width, f.height);
        let tracking = self.track.is_some();
        for k in 0..runs.len() {
            let r = find(&mut parent, runs[k].label);
            runs[k].label = r;
            let Run { y, x0, x1, .. } = runs[k];
            let c = &mut comps[r as usize];
            let (u0, u1, v) = (f.x0 + sx0 + x0, f.x0 + sx0 + x1 - 1, f.y0 + sy0 + y);
            let len = x1 - x0;
            if c.n == 0 {
                c.bbox = [u0, v, u1, v];
            }
            c.n += len;
            c.bbox = [c.bbox[0].min(u0), c.bbox[1].min(v), c.bbox[2].max(u1), c.bbox[3].max(v)];
            c.touches |= u0 == 0 || v == 0 || u1 + 1 == fw || v + 1 == fh;
            if tracking {
                // The shape numbers are for acquiring: n and the centroid suffice.
                c.sums[0] += len as f64;
                c.sums[1] += (u0 + u1) as f64 * len as f64 / 2.0;
                c.sums[2] += v as f64 * len as f64;
                continue;
            }
            for u in u0..=u1 {
                let (xf, yf) = (u as f64, v as f64);
                let (x2, y2) = (xf * xf, yf * yf);
                let terms = [
                    1.0,
                    xf,
                    yf,
                    x2,
                    xf * yf,
                    y2,
                    x2 * xf,
                    x2 * yf,
                    xf * y2,
                    y2 * yf,
                    x2 * x2,
                    x2 * xf * yf,
                    x2 * y2,
                    xf * y2 * yf,
                    y2 * y2,
                ];
                for (a, b) in c.sums.iter_mut().zip(terms) {
                    *a += b;
                }
            }
        }
        let roots: Vec<usize> = (0..comps.len()).filter(|&k| comps[k].n >= cfg.min_area_px).collect();
        let n_comps = roots.len();
        let chosen = match self.track {
            Some(tr) => {
                let pred = (tr.centroid.0 + tr.motion.0, tr.centroid.1 + tr.motion.1);
                let gate = self.gate(&tr);
                let best = roots
                    .iter()
                    .map(|&k| {
                        let c = comps[k].centroid();
                        (k, ((c.0 - pred.0).powi(2) + (c.1 - pred.1).powi(2)).sqrt())
                    })
                    .filter(|&(k, d)| {
                        let ratio = comps[k].n as f64 / (tr.pixels as f64 * tr.growth);
                        d <= gate && ratio <= cfg.area_gate && ratio >= 1.0 / cfg.area_gate
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                match best {
                    Some((k, _)) => k,
                    None => {
                        self.track = None;
                        return Err(SegmentError::Lost(format!(
                            "no region within {gate:.1} px of ({:.1}, {:.1}) px with {:.0} px +- {:.0}% ({n_comps} components beyond {t:.1} DN)",
                            pred.0,
                            pred.1,
                            tr.pixels as f64 * tr.growth,
                            (cfg.area_gate - 1.0) * 100.0
                        )));
                    }
                }
            }
            None => {
                let free: Vec<usize> = roots.iter().copied().filter(|&k| !comps[k].touches).collect();
                let seed = self.seed.take();
                let pick = match (seed, self.template) {
                    (Some(p), _) => free.iter().copied().min_by(|&a, &b| {
                        let d = |k: usize| {
                            let c = comps[k].centroid();
                            (c.0 - p.0).hypot(c.1 - p.1)
                        };
                        d(a).total_cmp(&d(b))
                    }),
                    (None, Some(tpl)) => free.iter().copied().min_by(|&a, &b| {
                        let d = |k: usize| {
                            let sh = comps[k].shape();
                            (sh[0] / tpl[0]).ln().abs() + (sh[1] / tpl[1]).ln().abs()
                        };
                        d(a).total_cmp(&d(b))
                    }),
                    (None, None) => free.iter().copied().max_by_key(|&k| comps[k].n),
                };
                pick.ok_or_else(|| {
                    SegmentError::NoRegion(format!("none of {n_comps} components beyond {t:.1} DN is clear of the image border"))
                })?
            }
        };
        let comp = comps[chosen].clone();
        // The region's box grown by the band and the ring, within the window.
        let band = cfg.band_px;
        let grow = band + 3;
        let bx0 = comp.bbox[0].saturating_sub(grow).max(f.x0);
        let by0 = comp.bbox[1].saturating_sub(grow).max(f.y0);
        let bx1 = (comp.bbox[2] + grow).min(f.x0 + f.w - 1);
        let by1 = (comp.bbox[3] + grow).min(f.y0 + f.h - 1);
        let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
        // The chosen component's runs, within the box (pixels outside the
        // searched rectangle are not the region).
        let mut region = vec![false; bw * bh];
        for r in runs.iter().filter(|r| r.label == chosen as u32) {
            let (v, u0, u1) = (f.y0 + sy0 + r.y, f.x0 + sx0 + r.x0, f.x0 + sx0 + r.x1);
            if (by0..=by1).contains(&v) {
                let (a, b) = (u0.max(bx0), u1.min(bx1 + 1));
                if a < b {
                    region[(v - by0) * bw + a - bx0..(v - by0) * bw + b - bx0].fill(true);
                }
            }
        }
        // Fill holes: background reachable from the box's edge (4-connected) stays.
        let outside = fill_holes(&mut region, bw, bh);
        // The distances are read up to band + 2 (the ring's outer edge; a
        // cap of 65535 is no cap on a box narrower than that).
        let cap = u16::try_from(band + 3).unwrap_or(u16::MAX);
        let d_in = chessboard(&region, bw, bh, true, cap);
        let d_out = chessboard(&outside, bw, bh, false, cap);
        let mut vals: Vec<f64> = Vec::with_capacity(bw * bh);
        for y in by0..=by1 {
            f.extend_row(y - f.y0, bx0 - f.x0..=bx1 - f.x0, &mut vals, level);
        }
        let (uc, vc) = comp.centroid();
        let scale = ((bw.max(bh)) as f64 / 2.0).max(1.0);
        // A box pixel's coordinates about the centroid, in half-box units.
        let at = |x: usize, y: usize| (((bx0 + x) as f64 - uc) / scale, ((by0 + y) as f64 - vc) / scale);
        let (mut fgs, mut bgs, mut all) = (Vec::new(), Vec::new(), Vec::new());
        for y in 0..bh {
            for x in 0..bw {
                let i = y * bw + x;
                if region[i] {
                    all.push(vals[i]);
                    if d_in[i] as usize > band {
                        let (px, py) = at(x, y);
                        fgs.push((px, py, vals[i]));
                    }
                } else if (d_out[i] as usize) > band && (d_out[i] as usize) <= band + 2 {
                    let (px, py) = at(x, y);
                    bgs.push((px, py, vals[i]));
                }
            }
        }
        let bg_fit =
            LevelFit::fit(&bgs).ok_or_else(|| SegmentError::NoRegion("the region fills its window: no background around it".into()))?;
        let fg_fit = match LevelFit::fit(&fgs) {
            Some(v) => v,
            None => {
                let k = (all.len() * 9 / 10).min(all.len() - 1);
                all.select_nth_unstable_by(k, f64::total_cmp);
                LevelFit::constant(all[k])
            }
        };
        let (fg, bg) = (fg_fit.at(0.0, 0.0), bg_fit.at(0.0, 0.0));
        if !(fg > bg) {
            return Err(SegmentError::NoRegion(format!("the region's level {fg:.1} DN is not above its surroundings' {bg:.1} DN")));
        }
        // Weights and moments.
        let mut sums = MomentSums::new(order);
        let mut weights = vec![0f32; bw * bh];
        let plain = cfg.distortion.is_none() || !cfg.correct_distortion;
        if !plain && self.geometry.distortion != cfg.distortion {
            self.geometry = GeometryCache::new(self.cam, cfg.distortion);
        }
        let geom = if plain { None } else { Some(&*self.geometry) };
        let mut cnt = 0usize;
        let (mut cu, mut cv) = (0.0, 0.0);
        // The next frame's threshold, and this region's pixels beyond it.
        let next_t = match cfg.threshold {
            Threshold::Fixed(t) => t,
            Threshold::Otsu => (fg + bg) / 2.0,
        };
        let (mut n_next, mut area) = (0usize, 0.0);
        for y in 0..bh {
            let v = by0 + y;
            let geom_row = geom.map(|g| &g.row(v)[bx0..=bx1]);
            for x in 0..bw {
                let i = y * bw + x;
                let w = if region[i] && d_in[i] as usize > band {
                    1.0
                } else if (region[i] && d_in[i] as usize <= band) || (!region[i] && d_out[i] as usize <= band) {
                    let (px, py) = at(x, y);
                    let (f1, b1) = (fg_fit.at(px, py), bg_fit.at(px, py));
                    if f1 > b1 { (vals[i] - b1) / (f1 - b1) } else { (vals[i] - bg) / (fg - bg) }
                } else {
                    continue;
                };
                let u = bx0 + x;
                if region[i] {
                    cnt += 1;
                    cu += u as f64;
                    cv += v as f64;
                }
                if vals[i] > next_t {
                    n_next += 1;
                }
                area += w;
                weights[i] = w as f32;
                let g = match geom_row {
                    Some(r) => r[x],
                    None => pixel_geometry(&self.cam, &Distortion::NONE, u as f64, v as f64),
                };
                sums.add(w, &g);
            }
        }
        let centroid = (cu / cnt as f64, cv / cnt as f64);
        let motion = self.track.map_or((0.0, 0.0), |tr| (centroid.0 - tr.centroid.0, centroid.1 - tr.centroid.1));
        let growth = match self.track {
            Some(tr) if tr.area > 0.0 && area > 0.0 => (area / tr.area).clamp(1.0 / cfg.area_gate, cfg.area_gate),
            _ => 1.0,
        };
        self.track = Some(Track { centroid, motion, pixels: n_next.max(1), area, growth, bbox: comp.bbox, mid: (fg + bg) / 2.0 });
        if self.template.is_none() {
            self.template = Some(comp.shape());
        }
        let b = comp.bbox;
        let border = (b[0].min(b[1]).min(fw - 1 - b[2]).min(fh - 1 - b[3])) as f64;
        let region = Region {
            pixels: cnt,
            centroid_px: centroid,
            bbox: b,
            threshold: t,
            fg,
            bg,
            border_px: border,
            components: n_comps,
            weights,
            weights_box: [bx0, by0, bx1, by1],
        };
        Ok((Moments::from_data(order, sums.moments()), region))
    }
}

/// Undistorted centre (x, y) of pixel (u, v) and its edge vectors a, b: the
/// columns of J^-1 diag(1/px, 1/py), J the distortion's Jacobian there.
fn pixel_geometry(cam: &Intrinsics, d: &Distortion, u: f64, v: f64) -> Geom {
    let nd = cam.normalize(PixelPoint { u, v });
    if d.is_none() {
        return [nd.x, nd.y, 1.0 / cam.px, 0.0, 0.0, 1.0 / cam.py];
    }
    let p = d.undistort(nd).unwrap_or(NormalizedPoint::new(f64::NAN, f64::NAN));
    let inv = d.jacobian(p).try_inverse().unwrap_or(nalgebra::Matrix2::from_element(f64::NAN));
    [p.x, p.y, inv[(0, 0)] / cam.px, inv[(1, 0)] / cam.px, inv[(0, 1)] / cam.py, inv[(1, 1)] / cam.py]
}

/// Pixels per product of [`MomentSums`].
const BATCH: usize = 256;

/// The sums behind the moments of step 6, by family: with A = |a x b| w a
/// pixel's weighted area and f = x^i y^j at its centre,
/// S_ij = sum A f, and the second-order terms Sxx_ij = sum A c_xx f,
/// Syy_ij = sum A c_yy f, Sxy_ij = sum A c_xy f (c_xx = (a_x^2 + b_x^2)/24,
/// c_yy = (a_y^2 + b_y^2)/24, c_xy = (a_x a_y + b_x b_y)/12). Then
/// m_ij = S_ij + i(i-1) Sxx_(i-2)j + j(j-1) Syy_i(j-2) + ij Sxy_(i-1)(j-1)
/// ([`MomentSums::moments`]).
///
/// Every family is a product of two factors over the pixels: with the
/// left rows l = (A x^i | A c_xx x^k | A c_yy x^k | A c_xy x^k)
/// (i <= order, k <= order - 2) and the right rows r = (y^j) (j <= order),
/// the stacked sums are L^T R, accumulated over batches of [`BATCH`]
/// pixels by `matrixmultiply`'s blocked product. Only the sums with
/// i + j <= order (Sxx etc.: k + j <= order - 2) are needed, so the rows
/// are in two groups: the low powers (i < h0, k < h1) times every column,
/// and the high powers times the first p - h0 columns (all that their
/// triangle reaches), which saves a quarter of the products at order 11.
struct MomentSums {
    order: usize,
    /// Powers per factor row, order + 1, and those of the second-order
    /// families, order - 1 (0 below order 2).
    p: usize,
    q: usize,
    /// The row groups: powers below h0 (S) and h1 (Sxx, Syy, Sxy) in the
    /// first, of g1 rows; the second has p - h0 columns.
    h0: usize,
    h1: usize,
    g1: usize,
    /// The batch's pixels, one per lane: the centre (x, y), the weighted
    /// area A and A c_xx, A c_yy, A c_xy; `n` of them are filled.
    x: Vec<f64>,
    y: Vec<f64>,
    area: Vec<f64>,
    second: [Vec<f64>; 3],
    n: usize,
    /// The batch's factors by column: L^T (p + 3q rows of BATCH, the
    /// powers of each family, in the order of [`MomentSums::row`]) and R^T
    /// (p rows of BATCH).
    left: Vec<f64>,
    right: Vec<f64>,
    /// L^T R so far: the first group's rows times p columns, then the
    /// second's times p - h0, row-major ([`MomentSums::sum`]).
    acc: Vec<f64>,
}

impl MomentSums {
    fn new(order: usize) -> Self {
        let (p, q) = (order + 1, order.saturating_sub(1));
        let cols = p + 3 * q;
        let h0 = p.div_ceil(2);
        let h1 = h0.saturating_sub(1).min(q);
        let g1 = h0 + 3 * h1;
        let lane = || vec![0.0; BATCH];
        Self {
            order,
            p,
            q,
            h0,
            h1,
            g1,
            x: lane(),
            y: lane(),
            area: lane(),
            second: [lane(), lane(), lane()],
            n: 0,
            left: vec![0.0; BATCH * cols],
            right: vec![0.0; BATCH * p],
            acc: vec![0.0; g1 * p + (cols - g1) * (p - h0)],
        }
    }

    /// The factor row of family f (0: S, 1: Sxx, 2: Syy, 3: Sxy) and power i.
    fn row(&self, f: usize, i: usize) -> usize {
        let (p, q, h0, h1, g1) = (self.p, self.q, self.h0, self.h1, self.g1);
        match (f, i < if f == 0 { h0 } else { h1 }) {
            (0, true) => i,
            (0, false) => g1 + i - h0,
            (_, true) => h0 + (f - 1) * h1 + i,
            (_, false) => g1 + p - h0 + (f - 1) * (q - h1) + i - h1,
        }
    }

    /// Where factor row r's sums start in `acc`: the first group's rows p
    /// long, the second's p - h0.
    fn acc_row(&self, r: usize) -> usize {
        if r < self.g1 { r * self.p } else { self.g1 * self.p + (r - self.g1) * (self.p - self.h0) }
    }

    /// The sum of family f at powers (i, j) so far (i + j within the
    /// family's triangle).
    fn sum(&self, f: usize, i: usize, j: usize) -> f64 {
        self.acc[self.acc_row(self.row(f, i)) + j]
    }

    /// Adds one pixel of weight `w` and geometry `g` (module doc, step 6).
    fn add(&mut self, w: f64, g: &Geom) {
        let [x, y, ax, ay, bx, by] = *g;
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let area = (ax * by - ay * bx).abs() * w;
        let b = self.n;
        (self.x[b], self.y[b], self.area[b]) = (x, y, area);
        self.second[0][b] = area * (ax * ax + bx * bx) / 24.0;
        self.second[1][b] = area * (ay * ay + by * by) / 24.0;
        self.second[2][b] = area * (ax * ay + bx * by) / 12.0;
        self.n += 1;
        if self.n == BATCH {
            self.flush();
        }
    }

    /// acc += L^T R over the batch, and the batch emptied. The factors are
    /// built power by power across the batch's pixels (x^(i+1) = x^i x in
    /// every lane at once).
    fn flush(&mut self) {
        let (p, q, n) = (self.p, self.q, self.n);
        let cols = p + 3 * q;
        if n == 0 {
            return;
        }
        let (mut xi, mut yj) = ([1.0f64; BATCH], [1.0f64; BATCH]);
        let (xi, yj) = (&mut xi[..n], &mut yj[..n]);
        for i in 0..p {
            let r = self.row(0, i);
            for ((l, a), x) in self.left[r * BATCH..][..n].iter_mut().zip(&self.area[..n]).zip(&*xi) {
                *l = a * x;
            }
            if i < q {
                for f in 0..3 {
                    let r = self.row(f + 1, i);
                    for ((l, k), x) in self.left[r * BATCH..][..n].iter_mut().zip(&self.second[f][..n]).zip(&*xi) {
                        *l = k * x;
                    }
                }
            }
            self.right[i * BATCH..][..n].copy_from_slice(yj);
            for ((a, b), (x, y)) in xi.iter_mut().zip(yj.iter_mut()).zip(self.x[..n].iter().zip(&self.y[..n])) {
                *a *= x;
                *b *= y;
            }
        }
        // The two groups: rows 0..g1 times p columns into acc[..g1 p], rows
        // g1..cols times p - h0 columns after them.
        let (g1, p2) = (self.g1, p - self.h0);
        for (r0, rows, m, at) in [(0, g1, p, 0), (g1, cols - g1, p2, self.acc_row(g1))] {
            if rows == 0 || m == 0 {
                continue;
            }
            // SAFETY: the rows r0..r0 + rows of L^T, element (c, b) at
            // left[(r0 + c) BATCH + b] (row stride BATCH, column stride 1),
            // lie within left (r0 + rows <= cols); R is n x m with (b, j) at
            // right[j BATCH + b] (row stride 1, column stride BATCH, m <= p);
            // the block of acc is rows x m with (c, j) at acc[at + c m + j],
            // at + rows m <= acc.len(); acc aliases neither factor.
            unsafe {
                matrixmultiply::dgemm(
                    rows,
                    n,
                    m,
                    1.0,
                    self.left.as_ptr().add(r0 * BATCH),
                    BATCH as isize,
                    1,
                    self.right.as_ptr(),
                    1,
                    BATCH as isize,
                    1.0,
                    self.acc.as_mut_ptr().add(at),
                    m as isize,
                    1,
                );
            }
        }
        self.n = 0;
    }

    /// The moments m_ij of the sums, in the triangular order of [`triangle_index`].
    fn moments(mut self) -> Vec<f64> {
        self.flush();
        let mut m = vec![0.0; triangle_len(self.order)];
        for n in 0..=self.order {
            for j in 0..=n {
                let i = n - j;
                let mut v = self.sum(0, i, j);
                if i >= 2 {
                    v += (i * (i - 1)) as f64 * self.sum(1, i - 2, j);
                }
                if j >= 2 {
                    v += (j * (j - 1)) as f64 * self.sum(2, i, j - 2);
                }
                if i >= 1 && j >= 1 {
                    v += (i * j) as f64 * self.sum(3, i - 1, j - 1);
                }
                m[triangle_index(i, j)] = v;
            }
        }
        m
    }
}

/// The shape numbers (phi_1, psi_4) of the module doc of a region given as a
/// binary mask (row-major, w wide): what [`Pipeline::set_template`] takes.
pub fn mask_shape(mask: &[bool], w: usize) -> Option<[f64; 2]> {
    let mut c = Comp::default();
    for (i, _) in mask.iter().enumerate().filter(|(_, b)| **b) {
        let (xf, yf) = ((i % w) as f64, (i / w) as f64);
        let (x2, y2) = (xf * xf, yf * yf);
        let terms =
            [1.0, xf, yf, x2, xf * yf, y2, x2 * xf, x2 * yf, xf * y2, y2 * yf, x2 * x2, x2 * xf * yf, x2 * y2, xf * y2 * yf, y2 * y2];
        for (a, b) in c.sums.iter_mut().zip(terms) {
            *a += b;
        }
        c.n += 1;
    }
    (c.n > 0).then(|| c.shape())
}

/// A segmented frame as the loop's reports draw it: the window placed in
/// the sensor's image, and the region's boundary (the pixels of weight
/// >= 1/2 with a 4-neighbour below 1/2).
pub fn segmented_image(f: &Frame, region: Option<&Region>) -> SegmentedImage {
    let mut image = GrayImage::new(f.width, f.height);
    if let Some(win) = GrayImage::from_raw(f.w, f.h, f.to_gray8()) {
        image::imageops::replace(&mut image, &win, i64::from(f.x0), i64::from(f.y0));
    }
    let mut outline_px = Vec::new();
    if let Some(r) = region {
        let [bx0, by0, bx1, by1] = r.weights_box;
        let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
        let inside = |x: isize, y: isize| {
            x >= 0 && y >= 0 && (x as usize) < bw && (y as usize) < bh && r.weights[y as usize * bw + x as usize] >= 0.5
        };
        for y in 0..bh as isize {
            for x in 0..bw as isize {
                if inside(x, y) && !(inside(x - 1, y) && inside(x + 1, y) && inside(x, y - 1) && inside(x, y + 1)) {
                    outline_px.push([(bx0 as isize + x) as f64, (by0 as isize + y) as f64]);
                }
            }
        }
    }
    SegmentedImage { image, window: [f.x0, f.y0, f.w, f.h], outline_px, centroid_px: region.map(|r| [r.centroid_px.0, r.centroid_px.1]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_moments::{Density, ImageMoments};

    fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64, fg: u16, bg: u16) -> Vec<u16> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64 - cx, (i / w) as f64 - cy);
                if x * x + y * y <= r * r { fg } else { bg }
            })
            .collect()
    }

    /// The family sums give each pixel's second-order moment
    /// |a x b| w (f(c) + (a^T H a + b^T H b) / 24), at every order the
    /// servo asks for and one it does not.
    #[test]
    fn moment_sums_are_the_per_pixel_formula() {
        let px: Vec<(f64, Geom)> = (0..600)
            .map(|k| {
                let t = k as f64;
                (0.3 + 0.7 * (t * 0.37).sin().abs(), [0.1 * (t * 0.7).sin(), 0.08 * (t * 1.3).cos(), 0.011, 0.0007, -0.0005, 0.009])
            })
            .collect();
        for order in 0..=12 {
            let mut sums = MomentSums::new(order);
            let mut want = vec![0.0; triangle_len(order)];
            for (w, g) in &px {
                sums.add(*w, g);
                let [x, y, ax, ay, bx, by] = *g;
                let area = (ax * by - ay * bx).abs() * w;
                for n in 0..=order {
                    for j in 0..=n {
                        let i = n - j;
                        let p = |e: usize, v: f64| if e == 0 { 1.0 } else { v.powi(e as i32) };
                        // Hessian of x^i y^j.
                        let hxx = if i >= 2 { (i * (i - 1)) as f64 * p(i - 2, x) * p(j, y) } else { 0.0 };
                        let hyy = if j >= 2 { (j * (j - 1)) as f64 * p(i, x) * p(j - 2, y) } else { 0.0 };
                        let hxy = if i >= 1 && j >= 1 { (i * j) as f64 * p(i - 1, x) * p(j - 1, y) } else { 0.0 };
                        let quad = |vx: f64, vy: f64| vx * vx * hxx + 2.0 * vx * vy * hxy + vy * vy * hyy;
                        want[triangle_index(i, j)] += area * (p(i, x) * p(j, y) + (quad(ax, ay) + quad(bx, by)) / 24.0);
                    }
                }
            }
            for (k, (a, b)) in sums.moments().iter().zip(&want).enumerate() {
                assert!((a - b).abs() <= 1e-13 * b.abs().max(1e-12), "order {order}, moment {k}: {a} vs {b}");
            }
        }
    }

    /// The capped chessboard distance against its definition: the least
    /// max(|dx|, |dy|) to a pixel outside (beyond the grid too when
    /// `edge_false`; none: infinite), capped, on random masks of
    /// all shapes down to one row and one column, for caps 1 to 6.
    #[test]
    fn chessboard_is_the_distance_to_the_nearest_outside_pixel() {
        let mut rng = moment_servo_core::rng::SplitMix64::new(11);
        let mut next = || (rng.next_u64() >> 33) as usize;
        for case in 0..60 {
            let (w, h) = (1 + next() % 17, 1 + next() % 13);
            let fill = [2, 5, 9, 10][case % 4];
            let inside: Vec<bool> = (0..w * h).map(|_| next() % 10 < fill).collect();
            for (edge_false, cap) in [(true, 1 + case as u16 % 6), (false, 1 + (case as u16 + 3) % 6)] {
                let d = chessboard(&inside, w, h, edge_false, cap);
                for y in 0..h {
                    for x in 0..w {
                        let mut want = if inside[y * w + x] { u32::MAX } else { 0 };
                        if inside[y * w + x] {
                            if edge_false {
                                want = want.min((x + 1).min(y + 1).min(w - x).min(h - y) as u32);
                            }
                            for (k, _) in inside.iter().enumerate().filter(|(_, v)| !**v) {
                                let (dx, dy) = ((k % w).abs_diff(x), (k / w).abs_diff(y));
                                want = want.min(dx.max(dy) as u32);
                            }
                        }
                        assert_eq!(
                            u32::from(d[y * w + x]),
                            want.min(u32::from(cap)),
                            "case {case} ({w} x {h}), edge_false {edge_false}, pixel ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    /// The run-based hole filling against a pixel flood fill from the
    /// edge (4-connected) on random masks with holes, touching the edge or
    /// not, of all shapes down to one row and one column.
    #[test]
    fn holes_fill_as_a_flood_fill_from_the_edge() {
        let mut state = 7u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as usize
        };
        for case in 0..300 {
            let (w, h) = (1 + next() % 23, 1 + next() % 19);
            let density = case % 5;
            let mask: Vec<bool> = (0..w * h).map(|_| next() % 5 < density).collect();
            let mut outside = vec![false; w * h];
            let mut stack: Vec<usize> =
                (0..w * h).filter(|&i| (i % w == 0 || i % w == w - 1 || i / w == 0 || i / w == h - 1) && !mask[i]).collect();
            for &i in &stack {
                outside[i] = true;
            }
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                let nb = [(x > 0).then(|| i - 1), (x + 1 < w).then(|| i + 1), (y > 0).then(|| i - w), (y + 1 < h).then(|| i + w)];
                for j in nb.into_iter().flatten() {
                    if !mask[j] && !outside[j] {
                        outside[j] = true;
                        stack.push(j);
                    }
                }
            }
            let mut region = mask.clone();
            let got = fill_holes(&mut region, w, h);
            assert_eq!(got, outside, "case {case}: {w} x {h}");
            let want: Vec<bool> = outside.iter().map(|o| !o).collect();
            assert_eq!(region, want, "case {case}: {w} x {h}");
        }
    }

    #[test]
    fn otsu_splits_two_levels() {
        let v: Vec<f64> = (0..100).map(|i| if i < 70 { 10.0 } else { 200.0 }).collect();
        let t = otsu(&v).unwrap();
        assert!(t > 10.0 && t < 200.0, "{t}");
        assert!(otsu(&[5.0; 10]).is_none());
    }

    #[test]
    fn clean_binary_frame_gives_the_binary_moments() {
        let cam = Intrinsics { width: 120, height: 90, px: 100.0, py: 100.0, u0: 59.5, v0: 44.5 };
        let img = disc(120, 90, 50.0, 40.0, 15.0, 220, 20);
        let mut p = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam);
        let (m, r) = p.process(&FrameView::mono16(120, 90, &img), 4).unwrap();
        // The binary image's own exact moments.
        let bin: Vec<u8> = img.iter().map(|&x| if x > 100 { 255 } else { 0 }).collect();
        let want = Moments::from_image(&FrameView::mono8(120, 90, &bin), &cam, Density::Binary { threshold: 127 }, 4).unwrap();
        for (a, b) in m.data().iter().zip(want.data()) {
            assert!((a - b).abs() <= 1e-5 * b.abs() + 1e-9 * want.m(0, 0), "{a} vs {b}");
        }
        assert_eq!(r.components, 1);
        assert!((r.centroid_px.0 - 50.0).abs() < 1e-9);
    }

    #[test]
    fn tracking_loses_a_jumped_target_and_holes_are_filled() {
        let cam = Intrinsics { width: 120, height: 90, px: 100.0, py: 100.0, u0: 59.5, v0: 44.5 };
        let mut img = disc(120, 90, 50.0, 40.0, 15.0, 220, 20);
        img[40 * 120 + 50] = 20; // a dark hole inside
        let mut p = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam);
        let (m, _) = p.process(&FrameView::mono16(120, 90, &img), 2).unwrap();
        let full = disc(120, 90, 50.0, 40.0, 15.0, 220, 20);
        let (m2, _) = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam).process(&FrameView::mono16(120, 90, &full), 2).unwrap();
        assert!((m.m(0, 0) - m2.m(0, 0)).abs() < 1e-12, "the hole is filled");
        let far = disc(120, 90, 95.0, 60.0, 10.0, 220, 20);
        assert!(matches!(p.process(&FrameView::mono16(120, 90, &far), 2), Err(SegmentError::Lost(_))));
        // Lost: the next frame acquires anew.
        assert!(p.process(&FrameView::mono16(120, 90, &far), 2).is_ok());
    }

    #[test]
    fn the_area_gate_follows_a_growing_target() {
        let cam = Intrinsics { width: 120, height: 90, px: 100.0, py: 100.0, u0: 59.5, v0: 44.5 };
        let frame = |r: f64| disc(120, 90, 60.0, 45.0, r, 220, 20);
        // Areas x1.4, then x1.9: beyond the 1.5 x gate of the last area, within
        // it of the prediction (the last area times the last growth).
        let radii = [10.0, 10.0 * 1.4f64.sqrt(), 10.0 * (1.4f64 * 1.9).sqrt()];
        let mut p = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam);
        for r in radii {
            let (_, reg) = p.process(&FrameView::mono16(120, 90, &frame(r)), 2).unwrap();
            let want = std::f64::consts::PI * r * r;
            assert!((reg.pixels as f64 / want - 1.0).abs() < 0.1, "{} vs {want}", reg.pixels);
        }
        // Without the growth of the last frame the same jump is a lost target.
        let mut q = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam);
        q.process(&FrameView::mono16(120, 90, &frame(radii[1])), 2).unwrap();
        assert!(matches!(q.process(&FrameView::mono16(120, 90, &frame(radii[2])), 2), Err(SegmentError::Lost(_))));
    }

    #[test]
    fn bad_frame_is_an_error() {
        let cam = Intrinsics { width: 10, height: 10, px: 10.0, py: 10.0, u0: 4.5, v0: 4.5 };
        let mut p = Pipeline::new(PipelineConfig::new(0.0, 255.0), cam);
        assert!(matches!(p.process(&FrameView::mono16(8, 10, &[0; 80]), 2), Err(SegmentError::BadFrame(_))));
        assert!(matches!(p.process(&FrameView::mono16(10, 10, &[7; 100]), 2), Err(SegmentError::NoRegion(_))));
    }
}
