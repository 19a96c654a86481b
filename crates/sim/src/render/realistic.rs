//! The realistic camera: frames as the JAI CM-030 GE would take them
//! ([`SensorModel`]), segmented by the same pipeline as a hardware camera's
//! ([`moment_servo_vision::segment`]).
//!
//! A frame is made in the order light takes:
//!
//! 1. **The scene** on the object plane z_o = 0, as radiance (reflectance x
//!    illumination): the target (reflectance 0.9) printed on a black card
//!    (0.04) with a 15 mm border, on a table (0.30, a two-octave value-noise
//!    texture of 4 mm and 1 mm grain, +-0.06), with distractor shapes on the
//!    table (rectangles, discs and triangles, white or black, laid out from the
//!    seed), under an illumination that falls off linearly across the table
//!    and radially from its centre (evaluated on an 8-pixel grid and
//!    interpolated: it is smooth to 1e-5 between nodes). Edges are area-integrated (the outlines
//!    are filled on an 8 x 8 sub-sample grid per pixel by the CPU rasterizer's
//!    scanline fill), in an undistorted pinhole canvas that covers the
//!    sensor's undistorted footprint.
//! 2. **Motion over the exposure**: the camera's velocity is the difference
//!    of the last two poses over the control period; the frame averages the
//!    canvas at poses spread over the exposure (one per pixel the target's
//!    centre moves, up to 8). A pose far from the last (more than 20 mm or
//!    0.2 rad) is a new view, not motion: no blur, and the tracker acquires
//!    anew, seeded with the target's projected centre (as an operator's
//!    selection of the target would); from there on it tracks by the image alone.
//! 3. **Distortion**: each sensor pixel reads the canvas at its undistorted
//!    position (Brown-Conrady, bilinear).
//! 4. **Optical blur**: a Gaussian of sigma^2 = sigma_diffraction^2 +
//!    (c/4)^2 at the target's depth (defocus disc c), separable.
//! 5. **Vignetting** cos^n(theta), then **electrons** lambda = radiance x
//!    exposure_fill x full_well, **shot noise** Poisson(lambda) (normal
//!    N(lambda, lambda) above 30 e-), **read noise** N(0, sigma_read),
//!    clipping at the full well, **gain** and **dark level**, and
//!    **quantization** to the bit depth. Above 30 e- the two noises are one
//!    normal draw N(0, lambda + sigma_read^2) (their sum's law), by
//!    `rand_distr`'s Ziggurat (its first try taken for a row of pixels at
//!    once, the rare rejections completed by `rand_distr`: the same draws).
//!    The noise of pixel (u, v) in frame k is drawn from a generator seeded
//!    with (seed, k, u, v): deterministic, and the same whether the frame is
//!    rendered whole or as a window.
//!
//! What is static is computed once per camera: the table texture's noise
//! lattices, and, row by row as rows are first read, where each sensor
//! pixel reads the canvas and its vignetting (once for every camera of the
//! same lens in the process: the runs of a sweep share them). The image
//! stages run in f32 (the moments come from the quantized frame; f32 holds a
//! radiance to 1e-7).
//! The distortion's, the blur's and the sensor's loops are built for AVX2 as
//! well and run so where the CPU has it ([`moment_servo_vision::lanes`]: the
//! same values in wider lanes).
//!
//! While the pipeline tracks the target, only the window it searches is
//! rendered (its moments are the same as a whole frame's: the pipeline reads
//! nothing outside that window).

use super::RenderError;
use super::cpu::{apply, fill_polygon};
use super::homography;
use image::GrayImage;
use moment_servo_core::camera::{Intrinsics, NormalizedPoint, PixelPoint};
use moment_servo_core::moments::Moments;
use moment_servo_core::rng::SplitMix64;
use moment_servo_core::source::{ImageSource, MomentSource, SegmentedImage, SourceError};
use moment_servo_core::target::{MIN_DEPTH_M, Target, TargetError};
use moment_servo_vision::frame::{Frame, Pixels};
use moment_servo_vision::lens::Distortion;
use moment_servo_vision::segment::{Pipeline, PipelineConfig, Region, SegmentError};
use moment_servo_vision::sensor::SensorModel;
use moment_servo_vision::statics::Shared;
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// Reflectances of the scene.
const RHO_TARGET: f64 = 0.9;
const RHO_CARD: f64 = 0.04;
const RHO_TABLE: f64 = 0.30;
/// Border of the card around the target's outline, m.
const CARD_BORDER_M: f64 = 0.015;
/// The distortion is checked to invert on every this-th row and column.
const TAP_CHECK_STEP: usize = 8;
/// Pitch of the illumination's interpolation grid, pixels.
const ILLUMINATION_STEP: usize = 8;
/// Sub-samples per pixel side of the outlines.
const EDGE_SAMPLES: usize = 8;

/// A distractor on the table.
#[derive(Debug, Clone)]
struct Distractor {
    outline: Vec<Point2<f64>>,
    rho: f64,
}

/// A sensor row's reads of the canvas, pixel u's undistorted position on
/// the canvas being (x[u] + fx[u], y[u] + fy[u]) (x, y integer, fx, fy in
/// [0, 1)), and each pixel's vignetting cos^n(theta): each its own
/// contiguous row, which the stages read lane by lane.
#[derive(Debug)]
struct TapRow {
    x: Box<[u32]>,
    y: Box<[u32]>,
    fx: Box<[f32]>,
    fy: Box<[f32]>,
    vignetting: Box<[f32]>,
}

/// The realistic camera as a moment and image source.
#[derive(Debug)]
pub struct RealisticCamera {
    cam: Intrinsics,
    model: SensorModel,
    /// The control period, s (the camera's velocity is the last step's motion over it).
    pub period_s: f64,
    /// The canvas and the taps of its lens.
    lens: Arc<Lens>,
    /// The table's two octaves of value noise, on their lattices.
    texture: [Lattice; 2],
    card_margin: f64,
    distractors: Vec<Distractor>,
    shading: (f64, f64),
    state: Mutex<State>,
}

#[derive(Debug)]
struct State {
    pipeline: Pipeline,
    frame: u64,
    last_pose: Option<Isometry3<f64>>,
    last_region: Option<Region>,
    /// The last frame segmented, as the servo saw it.
    last_frame: Option<Frame>,
}

/// 8 bits of a frame (the top 8 of its bit depth) as an image of its window.
pub fn gray_image(f: &Frame) -> GrayImage {
    GrayImage::from_raw(f.w, f.h, f.to_gray8()).expect("a frame's pixels fill its window")
}

fn hash_noise(seed: u64, ix: i64, iy: i64) -> f64 {
    let mut r = SplitMix64::new(seed ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    r.next_f64() * 2.0 - 1.0
}

/// Half-width of the table area whose noise lattice is tabulated, m (beyond
/// it the lattice values are hashed on demand: the same values, slower).
const LATTICE_HALF_M: f64 = 0.4;

/// Value noise of one octave: the lattice values v(i, j) = hash(seed, i, j)
/// in [-1, 1] at pitch `scale`, tabulated over the table, and
/// interpolated by smoothstep s(t) = t^2 (3 - 2t):
/// n(x, y) = lerp(lerp(v00, v10, s(fx)), lerp(v01, v11, s(fx)), s(fy)).
#[derive(Debug)]
struct Lattice {
    seed: u64,
    scale: f64,
    /// Lattice indices -half..=half in each axis, row-major.
    half: i64,
    values: Vec<f64>,
}

impl Lattice {
    /// The octave of `seed` at pitch `scale`, m; tabulated when `tabulate`.
    fn new(seed: u64, scale: f64, tabulate: bool) -> Self {
        let half = if tabulate { (LATTICE_HALF_M / scale).ceil() as i64 + 1 } else { -1 };
        let side = (2 * half + 1).max(0);
        let values = (0..side * side).map(|k| hash_noise(seed, k % side - half, k / side - half)).collect();
        Self { seed, scale, half, values }
    }

    fn value(&self, ix: i64, iy: i64) -> f64 {
        let (a, b, side) = (ix + self.half, iy + self.half, 2 * self.half + 1);
        if (0..side).contains(&a) && (0..side).contains(&b) { self.values[(b * side + a) as usize] } else { hash_noise(self.seed, ix, iy) }
    }

    /// The noise in [-1, 1] at (x, y), m.
    fn at(&self, x: f64, y: f64) -> f64 {
        let (gx, gy) = (x / self.scale, y / self.scale);
        let (ix, iy) = (floor(gx), floor(gy));
        let (fx, fy) = (gx - ix as f64, gy - iy as f64);
        let s = |t: f64| t * t * (3.0 - 2.0 * t);
        let (sx, sy) = (s(fx), s(fy));
        let (a, b) = (self.value(ix, iy), self.value(ix + 1, iy));
        let (c, d) = (self.value(ix, iy + 1), self.value(ix + 1, iy + 1));
        (a * (1.0 - sx) + b * sx) * (1.0 - sy) + (c * (1.0 - sx) + d * sx) * sy
    }
}

/// floor(x) as an integer, without a libm call (x within i64's range).
fn floor(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

/// SplitMix64 as a `rand` generator, so that `rand_distr`'s samplers
/// (the Ziggurat normal) draw from the per-pixel streams.
struct PixelRng(SplitMix64);

impl rand::RngCore for PixelRng {
    fn next_u32(&mut self) -> u32 {
        (self.0.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let b = self.0.next_u64().to_le_bytes();
            chunk.copy_from_slice(&b[..chunk.len()]);
        }
    }
}

/// What a camera computes once for its lens (its intrinsics, distortion
/// and vignetting), shared by every camera of the same lens in the process
/// ([`moment_servo_vision::statics`]).
#[derive(Debug)]
struct Lens {
    /// The undistorted pinhole canvas the scene is drawn on: the sensor's
    /// undistorted footprint with a margin of 3 pixels or more.
    canvas: Intrinsics,
    /// Per sensor row, computed as it is first read: where each pixel reads
    /// the canvas, and its vignetting.
    taps: Vec<OnceLock<TapRow>>,
}

impl Lens {
    /// The canvas of `cam` through `d`, the distortion checked to invert
    /// over the sensor; no taps yet.
    fn new(cam: Intrinsics, d: Distortion) -> Result<Self, RenderError> {
        let (w, h) = (cam.width as usize, cam.height as usize);
        // The undistorted footprint of the sensor, from its border pixels
        // (the distortion maps the sensor's border onto its footprint's), and
        // the distortion checked to invert there and on a grid of every
        // TAP_CHECK_STEP-th row and column.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let on_grid = |u: usize, v: usize| u.is_multiple_of(TAP_CHECK_STEP) || v.is_multiple_of(TAP_CHECK_STEP) || u + 1 == w || v + 1 == h;
        for v in 0..h {
            for u in (0..w).filter(|&u| on_grid(u, v)) {
                let p = d.unproject(&cam, PixelPoint { u: u as f64, v: v as f64 }).ok_or_else(|| {
                    RenderError::Source(SourceError::Renderer(format!("the distortion does not invert at pixel ({u}, {v})")))
                })?;
                (x0, x1, y0, y1) = (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y));
            }
        }
        let (mu0, mv0) = ((-x0 * cam.px).ceil() + 3.0, (-y0 * cam.py).ceil() + 3.0);
        let canvas = Intrinsics {
            width: (mu0 + x1 * cam.px).ceil() as u32 + 4,
            height: (mv0 + y1 * cam.py).ceil() as u32 + 4,
            px: cam.px,
            py: cam.py,
            u0: mu0,
            v0: mv0,
        };
        Ok(Self { canvas, taps: (0..h).map(|_| OnceLock::new()).collect() })
    }
}

impl RealisticCamera {
    /// The camera `cam` with the model `model`, for a loop of period `period_s`,
    /// imaging `target` (its size sets the card and the distractors' layout).
    pub fn new(cam: Intrinsics, model: SensorModel, period_s: f64, target: &Target) -> Result<Self, RenderError> {
        cam.validate().map_err(RenderError::Camera)?;
        model.validate().map_err(|e| RenderError::Source(SourceError::Renderer(format!("camera model: {e}"))))?;
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(RenderError::Source(SourceError::Renderer(format!("control period must be > 0, got {period_s}"))));
        }
        let d = model.distortion;
        static LENSES: Shared<(Intrinsics, Distortion, f64), Lens> = Shared::new();
        let lens = LENSES.get_or_try_make((cam, d, model.vignetting_power), || Lens::new(cam, d))?;
        // The card: the outline's bounding box grown by the border.
        let outline = target.polygon().ok_or_else(|| RenderError::Source(SourceError::Renderer("a mask target has no outline".into())))?;
        let half = outline.iter().fold(0.0f64, |m, p| m.max(p.x.abs()).max(p.y.abs()));
        let card_margin = half + CARD_BORDER_M;
        // Distractors: 8 shapes on a ring around the card.
        let mut rng = SplitMix64::new(model.seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5DEE_CE66);
        let mut distractors = Vec::new();
        for k in 0..8 {
            let size = rng.uniform(0.6, 1.3) * half;
            let ang = (k as f64 + rng.uniform(-0.3, 0.3)) * std::f64::consts::TAU / 8.0;
            let dist = card_margin * std::f64::consts::SQRT_2 + size * 1.5 + rng.uniform(0.005, 0.04);
            let (cx, cy) = (dist * ang.cos(), dist * ang.sin());
            let rot = rng.uniform(0.0, std::f64::consts::TAU);
            let local: Vec<(f64, f64)> = match k % 3 {
                0 => vec![(-1.0, -0.6), (1.0, -0.6), (1.0, 0.6), (-1.0, 0.6)],
                1 => (0..24).map(|i| i as f64 * std::f64::consts::TAU / 24.0).map(|a| (a.cos(), a.sin())).collect(),
                _ => vec![(-1.0, -0.8), (1.0, -0.8), (0.0, 1.0)],
            };
            let outline = local
                .iter()
                .map(|&(x, y)| {
                    let (x, y) = (x * size, y * size);
                    Point2::new(cx + x * rot.cos() - y * rot.sin(), cy + x * rot.sin() + y * rot.cos())
                })
                .collect();
            let rho = if rng.next_f64() < 0.5 { rng.uniform(0.75, 0.9) } else { rng.uniform(0.03, 0.1) };
            distractors.push(Distractor { outline, rho });
        }
        let shading = (rng.uniform(0.0, std::f64::consts::TAU), rng.uniform(0.15, 0.3));
        let mut cfg = PipelineConfig::new(model.dark_level_dn, model.max_dn());
        cfg.distortion = d;
        cfg.correct_distortion = model.correct_distortion;
        let pipeline = Pipeline::new(cfg, cam);
        Ok(Self {
            cam,
            model,
            period_s,
            lens,
            texture: [Lattice::new(model.seed, 0.004, model.clutter), Lattice::new(model.seed ^ 0xABCD, 0.001, model.clutter)],
            card_margin,
            distractors,
            shading,
            state: Mutex::new(State { pipeline, frame: 0, last_pose: None, last_region: None, last_frame: None }),
        })
    }

    /// The last frame's region, as the pipeline segmented it.
    pub fn last_region(&self) -> Option<Region> {
        self.state.lock().ok().and_then(|s| s.last_region.clone())
    }

    /// Adds `weight` times the radiance of the canvas pixels x0..=x1,
    /// y0..=y1 at pose c_T_o to `out` (row-major): per pixel,
    /// E (rho_table tex (1 - c_card - c_d) + rho_card (c_card - c_target) +
    /// rho_target c_target + sum_d rho_d c_d), E the illumination and c the
    /// sub-sample coverages of the target, the card and the distractors
    /// (their sum within what the card leaves), the table texture
    /// tex = 0.30 + 0.06 n_4mm + 0.03 n_1mm read at the pixel centre's
    /// point on the plane.
    #[inline(never)]
    fn add_radiance(
        &self,
        target: &Target,
        c_t_o: &Isometry3<f64>,
        win: [usize; 4],
        weight: f32,
        out: &mut [f32],
    ) -> Result<(), RenderError> {
        let [x0, y0, x1, y1] = win;
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let hm = homography(&self.lens.canvas, c_t_o);
        let inv = hm.try_inverse().ok_or(RenderError::Source(SourceError::Degenerate))?;
        let in_front = |pts: &[Point2<f64>]| pts.iter().all(|p| (c_t_o * Point3::new(p.x, p.y, 0.0)).z >= MIN_DEPTH_M);
        // The sub-sample counts of a polygon over the window's pixels
        // bx0..=bx1, by0..=by1 (its projected bounding box within the
        // window), or None where it misses the window.
        let cover = |pts: &[Point2<f64>]| -> Option<([usize; 4], Vec<u16>)> {
            let fb: Vec<Point2<f64>> = pts.iter().map(|q| apply(&hm, q)).collect();
            let (mut ux0, mut ux1, mut uy0, mut uy1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for p in &fb {
                (ux0, ux1, uy0, uy1) = (ux0.min(p.x), ux1.max(p.x), uy0.min(p.y), uy1.max(p.y));
            }
            let bx0 = (ux0.floor().max(x0 as f64) as usize).min(x1 + 1);
            let by0 = (uy0.floor().max(y0 as f64) as usize).min(y1 + 1);
            let bx1 = (ux1.ceil().min(x1 as f64 + 1.0).max(0.0)) as usize;
            let by1 = (uy1.ceil().min(y1 as f64 + 1.0).max(0.0)) as usize;
            if bx1 <= bx0 || by1 <= by0 {
                return None;
            }
            let (bw, bh) = (bx1 - bx0, by1 - by0);
            let local: Vec<Point2<f64>> = fb.iter().map(|q| Point2::new(q.x - bx0 as f64, q.y - by0 as f64)).collect();
            let mut c = vec![0u16; bw * bh];
            fill_polygon(&local, bw, bh, EDGE_SAMPLES, &mut c);
            Some(([bx0 - x0, by0 - y0, bw, bh], c))
        };
        // Adds a polygon's coverage (counts / S^2) times `k` to the window's `dst`.
        let paint = |dst: &mut [f32], cov: &Option<([usize; 4], Vec<u16>)>, k: f32| {
            if let Some(([bx, by, bw, bh], c)) = cov {
                for r in 0..*bh {
                    let row = &mut dst[(by + r) * w + bx..(by + r) * w + bx + bw];
                    for (d, &n) in row.iter_mut().zip(&c[r * bw..(r + 1) * bw]) {
                        *d += k * f32::from(n);
                    }
                }
            }
        };
        let inv_n = 1.0 / (EDGE_SAMPLES * EDGE_SAMPLES) as f32;
        let outline = target.polygon().ok_or_else(|| RenderError::Source(SourceError::Renderer("a mask target has no outline".into())))?;
        if !in_front(outline) {
            return Err(TargetError::BehindCamera { depth_m: (c_t_o * Point3::origin()).z }.into());
        }
        let tgt = cover(outline);
        if !self.model.clutter {
            for o in out.iter_mut() {
                *o += weight * RHO_CARD as f32;
            }
            paint(out, &tgt, weight * (RHO_TARGET - RHO_CARD) as f32 * inv_n);
            return Ok(());
        }
        let mut ct = vec![0f32; w * h];
        paint(&mut ct, &tgt, inv_n);
        // The point on the plane that pixel centre (x, y) of the window sees.
        let on_plane = |x: f64, y: f64| {
            let p = inv * Vector3::new(x0 as f64 + x + 0.5, y0 as f64 + y + 0.5, 1.0);
            if p.z.abs() > 1e-15 { (p.x / p.z, p.y / p.z) } else { (1e3, 1e3) }
        };
        // Illumination: a linear fall-off across the table and a radial one
        // from its centre, E = max(0.15, 1 + slope (x cos phi + y sin phi) / 0.2 - 0.25 r^2 / 0.3^2),
        // evaluated on a grid of ILLUMINATION_STEP pixels and interpolated
        // bilinearly (it varies by less than 1e-5 of itself between nodes).
        let (phi, slope) = self.shading;
        let (cphi, sphi) = (phi.cos(), phi.sin());
        let illum =
            |(xo, yo): (f64, f64)| (1.0 + slope * (xo * cphi + yo * sphi) / 0.2 - 0.25 * (xo * xo + yo * yo) / (0.3 * 0.3)).max(0.15);
        let g = ILLUMINATION_STEP;
        let (gw, gh) = ((w - 1) / g + 2, (h - 1) / g + 2);
        let grid: Vec<f32> = (0..gw * gh).map(|k| illum(on_plane(((k % gw) * g) as f64, ((k / gw) * g) as f64)) as f32).collect();
        // Row y's illumination at every pixel: the grid's rows interpolated
        // at y, then between its nodes along the row.
        let (mut nodes, mut row_e) = (vec![0f32; gw], vec![0f32; w]);
        let mut illumination_row = |y: usize, row_e: &mut [f32]| {
            let (j, fy) = (y / g, (y % g) as f32 / g as f32);
            for (i, e) in nodes.iter_mut().enumerate() {
                *e = grid[j * gw + i] * (1.0 - fy) + grid[(j + 1) * gw + i] * fy;
            }
            for (k, span) in row_e.chunks_mut(g).enumerate() {
                let (a, b) = (nodes[k], nodes[k + 1]);
                for (r, e) in span.iter_mut().enumerate() {
                    let fx = r as f32 / g as f32;
                    *e = a * (1.0 - fx) + b * fx;
                }
            }
        };
        let m = self.card_margin;
        let card_pts = [Point2::new(-m, -m), Point2::new(m, -m), Point2::new(m, m), Point2::new(-m, m)];
        let card_in_front = in_front(&card_pts);
        if card_in_front && window_inside(&card_pts.map(|q| apply(&hm, &q)), win) {
            // The window lies on the card: c_card = 1 in every pixel, and no
            // distractor reaches it (they lie beyond the card's
            // circumscribed circle), so the radiance is
            // E (rho_card (1 - c_target) + rho_target c_target).
            for y in 0..h {
                illumination_row(y, &mut row_e);
                let (orow, crow) = (&mut out[y * w..(y + 1) * w], &ct[y * w..(y + 1) * w]);
                for ((o, &t), &e) in orow.iter_mut().zip(crow).zip(&row_e) {
                    let rad = RHO_CARD as f32 * (1.0 - t).max(0.0) + RHO_TARGET as f32 * t;
                    *o += weight * e * rad;
                }
            }
            return Ok(());
        }
        // The coverages of the card and the distractors (their sum, and
        // their sum weighted by reflectance).
        let mut cc = vec![0f32; w * h];
        if card_in_front {
            paint(&mut cc, &cover(&card_pts), inv_n);
        } else {
            cc.fill(1.0);
        }
        let mut cov_d: Option<(Vec<f32>, Vec<f32>)> = None;
        for d in self.distractors.iter().filter(|d| in_front(&d.outline)) {
            let c = cover(&d.outline);
            if c.is_some() {
                let (cd, rd) = cov_d.get_or_insert_with(|| (vec![0f32; w * h], vec![0f32; w * h]));
                paint(cd, &c, inv_n);
                paint(rd, &c, inv_n * d.rho as f32);
            }
        }
        let [tex4, tex1] = &self.texture;
        for y in 0..h {
            illumination_row(y, &mut row_e);
            for x in 0..w {
                let i = y * w + x;
                let (t, c) = (ct[i], cc[i]);
                let (cd, rd, scale) = match &cov_d {
                    Some((cd, rd)) if cd[i] > 0.0 => {
                        let k = cd[i].min(1.0 - c).max(0.0);
                        (k, rd[i], k / cd[i])
                    }
                    _ => (0.0, 0.0, 0.0),
                };
                let table = (1.0 - c - cd).max(0.0);
                let tex = if table > 0.0 {
                    let (xo, yo) = on_plane(x as f64, y as f64);
                    (RHO_TABLE + 0.06 * tex4.at(xo, yo) + 0.03 * tex1.at(xo, yo)) as f32
                } else {
                    0.0
                };
                let rad = tex * table + RHO_CARD as f32 * (c - t).max(0.0) + RHO_TARGET as f32 * t + rd * scale;
                out[i] += weight * row_e[x] * rad;
            }
        }
        Ok(())
    }

    /// The poses the exposure spans: c_T_o now, and towards the last pose by
    /// exposure / period.
    fn exposure_poses(&self, c_t_o: &Isometry3<f64>, last: Option<&Isometry3<f64>>) -> Vec<Isometry3<f64>> {
        let Some(last) = last else { return vec![*c_t_o] };
        let frac = (self.model.exposure_s / self.period_s).min(1.0);
        if frac <= 0.0 {
            return vec![*c_t_o];
        }
        let at = |f: f64| -> Isometry3<f64> {
            let t = c_t_o.translation.vector.lerp(&last.translation.vector, f);
            let r = c_t_o.rotation.slerp(&last.rotation, f);
            Isometry3::from_parts(t.into(), r)
        };
        let proj = |p: &Isometry3<f64>| {
            let c = p.translation.vector;
            Vector3::new(self.cam.px * c.x / c.z, self.cam.py * c.y / c.z, 0.0)
        };
        let moved = (proj(c_t_o) - proj(&at(frac))).norm();
        let m = (moved.ceil() as usize).clamp(1, 8);
        if m == 1 {
            return vec![*c_t_o];
        }
        (0..m).map(|j| at((j as f64 + 0.5) / m as f64 * frac)).collect()
    }

    /// Renders the sensor pixels `win` (x0, y0, x1, y1 inclusive; `None`: the
    /// whole frame) of frame number `frame` (its sequence), the exposure
    /// spanning `poses`: a Mono16 frame of the model's bit depth, in DN.
    pub fn render(&self, target: &Target, poses: &[Isometry3<f64>], win: Option<[usize; 4]>, frame: u64) -> Result<Frame, RenderError> {
        let (sw, sh) = (self.cam.width as usize, self.cam.height as usize);
        let [wx0, wy0, wx1, wy1] = win.unwrap_or([0, 0, sw - 1, sh - 1]);
        let now = poses.first().ok_or(RenderError::Source(SourceError::Degenerate))?;
        let sigma = self.model.blur_sigma_px(now.translation.vector.z.max(MIN_DEPTH_M));
        let kr = (3.0 * sigma).ceil().max(1.0) as usize;
        // The window grown by the blur kernel.
        let (ex0, ey0) = (wx0.saturating_sub(kr), wy0.saturating_sub(kr));
        let (ex1, ey1) = ((wx1 + kr).min(sw - 1), (wy1 + kr).min(sh - 1));
        let (ew, eh) = (ex1 - ex0 + 1, ey1 - ey0 + 1);
        // Its footprint on the canvas: the distortion maps the window's
        // border onto its footprint's, so the border's taps bound it.
        let (mut cx0, mut cx1, mut cy0, mut cy1) = (u32::MAX, 0, u32::MAX, 0);
        let border = (ex0..=ex1).flat_map(|u| [(u, ey0), (u, ey1)]).chain((ey0..=ey1).flat_map(|v| [(ex0, v), (ex1, v)]));
        for (u, v) in border {
            let t = self.tap_row(v);
            let (x, y) = (t.x[u], t.y[u]);
            (cx0, cx1, cy0, cy1) = (cx0.min(x), cx1.max(x + 1), cy0.min(y), cy1.max(y + 1));
        }
        let cwin = [cx0 as usize, cy0 as usize, cx1 as usize, cy1 as usize];
        let (cw, ch) = (cwin[2] - cwin[0] + 1, cwin[3] - cwin[1] + 1);
        let mut canvas = vec![0f32; cw * ch];
        for p in poses {
            self.add_radiance(target, p, cwin, 1.0 / poses.len() as f32, &mut canvas)?;
        }
        let mut img = distort(self, &canvas, cwin, [ex0, ey0, ex1, ey1]);
        if sigma > 0.05 {
            blur(&mut img, ew, eh, sigma, kr);
        }
        let px = expose(self, &img, [ex0, ey0, ex1, ey1], [wx0, wy0, wx1, wy1], frame);
        let (w, h) = (wx1 - wx0 + 1, wy1 - wy0 + 1);
        let m = &self.model;
        let bits = u8::try_from(m.bit_depth).unwrap_or(u8::MAX);
        Frame::window(sw as u32, sh as u32, [wx0, wy0, w, h].map(|x| x as u32), Pixels::Mono16(px), bits, Instant::now(), frame)
            .map_err(|e| RenderError::Source(SourceError::Renderer(format!("camera model: {e}"))))
    }

    /// Renders the whole frame at c_T_o (no motion) and segments it with a
    /// fresh pipeline that acquires the target as a new view does (seeded
    /// with its projected centre): the frame and, where the target is found,
    /// its region.
    pub fn frame_and_region(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<(Frame, Option<Region>), RenderError> {
        let f = self.render(target, &[*c_t_o], None, 0)?;
        let mut p = self.state.lock().map_err(|_| RenderError::Poisoned("camera state"))?.pipeline.clone();
        self.acquire_anew(&mut p, c_t_o);
        p.config.band_px = self.band_px(c_t_o);
        let region = p.process(&f.view(), 2).ok().map(|(_, r)| r);
        Ok((f, region))
    }

    /// The moments of one still frame at c_T_o, independent of every call
    /// before it: frame number `frame` (its noise), no motion blur, and the
    /// target acquired afresh by a fresh pipeline seeded with its projected
    /// centre, as [`MomentSource::moments`] acquires a new view. The
    /// camera's tracking state is left as it was.
    pub fn still_moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize, frame: u64) -> Result<Moments, SourceError> {
        let mut p = self.state.lock().map_err(|_| SourceError::Frame("the camera state lock is poisoned".into()))?.pipeline.clone();
        self.acquire_anew(&mut p, c_t_o);
        p.config.band_px = self.band_px(c_t_o);
        let f = self.render(target, &[*c_t_o], None, frame)?;
        p.process(&f.view(), order).map(|(m, _)| m).map_err(source_error)
    }

    /// Makes `p` acquire the target anew in its next frame, seeded with the
    /// target's projected centre at c_T_o (as an operator's selection of the
    /// target would be): a new view placed by the simulator.
    fn acquire_anew(&self, p: &mut Pipeline, c_t_o: &Isometry3<f64>) {
        p.reset();
        let c = c_t_o.translation.vector;
        if c.z > MIN_DEPTH_M {
            let q = self.model.distortion.project(&self.cam, NormalizedPoint::new(c.x / c.z, c.y / c.z));
            p.seed((q.u, q.v));
        }
    }

    /// The sub-pixel band of the pipeline at the target's depth: the blur's
    /// 3 sigma, at least 2 pixels (the simulator knows the depth; a
    /// hardware pipeline is configured for its lens).
    fn band_px(&self, c_t_o: &Isometry3<f64>) -> usize {
        ((3.0 * self.model.blur_sigma_px(c_t_o.translation.vector.z.max(MIN_DEPTH_M))).ceil() as usize).max(2) + 1
    }
}

moment_servo_vision::avx2_where_present! {
    /// Lens distortion: each sensor pixel of the window `ext` (x0, y0, x1,
    /// y1 inclusive) reads the canvas (window `cwin`) at its undistorted
    /// position, bilinearly.
    fn distort(cam: &RealisticCamera, canvas: &[f32], cwin: [usize; 4], ext: [usize; 4]) -> Vec<f32> {
        let [ex0, ey0, ex1, ey1] = ext;
        let (ew, eh) = (ex1 - ex0 + 1, ey1 - ey0 + 1);
        let cw = cwin[2] - cwin[0] + 1;
        let mut img = vec![0f32; ew * eh];
        // Per row, the four canvas pixels around each tap gathered into
        // lanes, then interpolated lane by lane (which vectorizes).
        let mut quad = vec![0f32; 4 * ew];
        for v in 0..eh {
            let t = cam.tap_row(ey0 + v);
            let (xs, ys) = (&t.x[ex0..ex0 + ew], &t.y[ex0..ex0 + ew]);
            let (fx, fy) = (&t.fx[ex0..ex0 + ew], &t.fy[ex0..ex0 + ew]);
            let (qa, rest) = quad.split_at_mut(ew);
            let (qb, rest) = rest.split_at_mut(ew);
            let (qc, qd) = rest.split_at_mut(ew);
            for k in 0..ew {
                let i = (ys[k] as usize - cwin[1]) * cw + (xs[k] as usize - cwin[0]);
                let q = &canvas[i..i + cw + 2];
                (qa[k], qb[k], qc[k], qd[k]) = (q[0], q[1], q[cw], q[cw + 1]);
            }
            let out = &mut img[v * ew..(v + 1) * ew];
            for k in 0..ew {
                let (a, b, c, d, fx, fy) = (qa[k], qb[k], qc[k], qd[k], fx[k], fy[k]);
                out[k] = (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy;
            }
        }
        img
    }
}

moment_servo_vision::avx2_where_present! {
    /// The sensor over the window `win` of the blurred irradiance `img`
    /// (window `ext`): vignetting, electrons lambda = E exposure_fill
    /// full_well, their noise ([`electron_draw`], drawn from the stream of
    /// (seed, frame, pixel)), clipping at the full well, gain, dark level
    /// and rounding to DN.
    fn expose(cam: &RealisticCamera, img: &[f32], ext: [usize; 4], win: [usize; 4], frame: u64) -> Vec<u16> {
        let sw = cam.cam.width as usize;
        let [ex0, ey0, ex1, _] = ext;
        let ew = ex1 - ex0 + 1;
        let [wx0, wy0, wx1, wy1] = win;
        let m = &cam.model;
        let white = (m.exposure_fill * m.full_well_e) as f32;
        let gain = m.gain_dn_per_e();
        let noisy = m.noise_scale > 0.0;
        let read2 = m.read_noise_e * m.read_noise_e;
        let (dark, full, max_dn, scale) = (m.dark_level_dn, m.full_well_e, m.max_dn(), m.noise_scale);
        let frame_key = m.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ frame.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let w = wx1 - wx0 + 1;
        let mut px = vec![0u16; w * (wy1 - wy0 + 1)];
        let (mut lam, mut noise, mut bits) = (vec![0f64; w], vec![0f64; w], vec![0u64; w]);
        let x_tab = ziggurat_layers();
        for v in wy0..=wy1 {
            let irow = &img[(v - ey0) * ew + (wx0 - ex0)..(v - ey0) * ew + (wx1 - ex0) + 1];
            let vrow = &cam.tap_row(v).vignetting[wx0..wx1 + 1];
            for ((l, &i), &vig) in lam.iter_mut().zip(irow).zip(vrow) {
                *l = f64::from((i * vig * white).max(0.0));
            }
            let out = &mut px[(v - wy0) * w..(v - wy0 + 1) * w];
            if noisy {
                // The draws, pixel by pixel from each pixel's own stream,
                // then the arithmetic over the row.
                let row0 = (v * sw + wx0) as u64;
                let key = |k: usize| frame_key ^ (row0 + k as u64).wrapping_mul(0x94D0_49BB_1331_11EB);
                let stream = |k: usize| PixelRng(SplitMix64::new(key(k)));
                // Every pixel's first 64 bits, then its normal by the
                // Ziggurat's first try ([`ziggurat_first_try`], without a
                // branch; the first loop vectorizes). The few draws it rejects
                // (1.5 %), and the pixels below SHOT_NORMAL_E (the
                // darkest), are drawn anew from their streams by
                // `rand_distr`: the same normal, then the Poisson shot noise
                // below.
                for (k, b) in bits.iter_mut().enumerate() {
                    *b = SplitMix64::new(key(k)).next_u64();
                }
                match x_tab {
                    Some(t) => {
                        for ((n, &b), &l) in noise.iter_mut().zip(&bits).zip(&lam) {
                            let x = ziggurat_first_try(t, b);
                            *n = if l >= SHOT_NORMAL_E { x } else { f64::NAN };
                        }
                    }
                    None => noise.fill(f64::NAN),
                }
                for (k, (n, &l)) in noise.iter_mut().zip(&lam).enumerate() {
                    if n.is_nan() {
                        *n = if l < SHOT_NORMAL_E { electron_draw(l, read2, &mut stream(k)) } else { stream(k).sample(StandardNormal) };
                    }
                }
                for ((o, &l), &n) in out.iter_mut().zip(&lam).zip(&noise) {
                    let e = l + scale * if l >= SHOT_NORMAL_E { (l + read2).sqrt() * n } else { n };
                    *o = to_dn(e, dark, gain, full, max_dn);
                }
            } else {
                for (o, &l) in out.iter_mut().zip(&lam) {
                    *o = to_dn(l, dark, gain, full, max_dn);
                }
            }
        }
        px
    }
}

/// Whether the canvas pixels x0..=x1, y0..=y1 of `win` (the framebuffer
/// rectangle [x0, x1 + 1] x [y0, y1 + 1]) lie inside the convex polygon
/// `quad`: every corner c on the inner side of every edge (a, b),
/// (b - a) x (c - a) of one sign for all of them.
fn window_inside(quad: &[Point2<f64>; 4], win: [usize; 4]) -> bool {
    let [x0, y0, x1, y1] = win.map(|v| v as f64);
    let corners = [(x0, y0), (x1 + 1.0, y0), (x1 + 1.0, y1 + 1.0), (x0, y1 + 1.0)];
    let side = |a: &Point2<f64>, b: &Point2<f64>, (cx, cy): (f64, f64)| (b.x - a.x) * (cy - a.y) - (b.y - a.y) * (cx - a.x);
    let mut sign = 0.0;
    for k in 0..4 {
        let (a, b) = (&quad[k], &quad[(k + 1) % 4]);
        for &c in &corners {
            let s = side(a, b, c);
            if !(s.abs() > 0.0) || (sign != 0.0 && s.signum() != sign) {
                return false;
            }
            sign = s.signum();
        }
    }
    true
}

moment_servo_vision::avx2_where_present! {
    /// Blurs the w x h image in place by the normalized Gaussian of `sigma`
    /// truncated at `kr` pixels, g(i) = exp(-i^2 / (2 sigma^2)) / sum, along rows
    /// and then columns, edges clamped.
    fn blur(img: &mut [f32], w: usize, h: usize, sigma: f64, kr: usize) {
        let k: Vec<f64> = (-(kr as isize)..=kr as isize).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
        let ks: f64 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|x| (x / ks) as f32).collect();
        let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
        let mut tmp = vec![0f32; w * h];
        // Rows: a padded copy of each row, so the taps need no bounds.
        let mut pad = vec![0f32; w + 2 * kr];
        for v in 0..h {
            let row = &img[v * w..(v + 1) * w];
            pad[..kr].fill(row[0]);
            pad[kr..kr + w].copy_from_slice(row);
            pad[kr + w..].fill(row[w - 1]);
            let out = &mut tmp[v * w..(v + 1) * w];
            for (j, &kj) in k.iter().enumerate() {
                for (t, &p) in out.iter_mut().zip(&pad[j..j + w]) {
                    *t += kj * p;
                }
            }
        }
        // Columns: whole rows at a time.
        for v in 0..h {
            let out = &mut img[v * w..(v + 1) * w];
            out.fill(0.0);
            for (j, &kj) in k.iter().enumerate() {
                let src = &tmp[clamp(v as isize + j as isize - kr as isize, h) * w..][..w];
                for (o, &x) in out.iter_mut().zip(src) {
                    *o += kj * x;
                }
            }
        }
    }
}

/// The layers of the standard normal's Ziggurat of 256 boxes, in the
/// ZIGNOR form `rand_distr`'s `StandardNormal` samples by (Doornik 2005, "An
/// Improved Ziggurat Method to Generate Normal Random Samples"): x_0 = v /
/// f(r), x_1 = r, x_(i+1) = f^-1(v / x_i + f(x_i)) with f(x) = exp(-x^2 / 2),
/// f^-1(y) = sqrt(-2 ln y), r = 3.654152885361009 and the box area v =
/// 0.00492867323399, and x_256 = 0. The table is computed once and then
/// checked: the first try ([`ziggurat_first_try`]) must give, on 2^15
/// streams (about 128 draws per layer), `rand_distr`'s own value wherever it
/// accepts, so that a math library whose exp or ln rounds a layer
/// differently, or another `rand_distr`, is caught; `None` then, and every
/// draw is `rand_distr`'s.
fn ziggurat_layers() -> Option<&'static [f64; 257]> {
    static X: OnceLock<Option<[f64; 257]>> = OnceLock::new();
    X.get_or_init(|| {
        let (r, v) = (3.654_152_885_361_009_f64, 0.004_928_673_233_99_f64);
        let f = |x: f64| (-x * x / 2.0).exp();
        let mut x = [0.0; 257];
        (x[0], x[1]) = (v / f(r), r);
        for i in 2..256 {
            x[i] = (-2.0 * (v / x[i - 1] + f(x[i - 1])).ln()).sqrt();
        }
        let mut seeds = SplitMix64::new(0x5EED_2165);
        let same = (0..1 << 15).all(|_| {
            let (first, full) = first_try_and_draw(&x, seeds.next_u64());
            first.is_nan() || first.to_bits() == full.to_bits()
        });
        same.then_some(x)
    })
    .as_ref()
}

/// The first try on the stream of seed `s` ([`ziggurat_first_try`]) and
/// `rand_distr`'s whole draw from the same stream.
fn first_try_and_draw(x_tab: &[f64; 257], s: u64) -> (f64, f64) {
    (ziggurat_first_try(x_tab, SplitMix64::new(s).next_u64()), PixelRng(SplitMix64::new(s)).sample(StandardNormal))
}

/// The Ziggurat's first try at a standard normal from the stream's first
/// 64 bits b: layer i = b mod 256, u = 2^1 (1 + (b >> 12) 2^-52) - 3 in
/// [-1, 1), x = u x_i, accepted where |x| < x_(i+1) (the box's part that
/// lies under the density); NaN where it is not (one draw in 67),
/// which `rand_distr`'s sampler then completes from the same stream. An
/// accepted x is the value `rand_distr` returns for that stream.
#[inline]
fn ziggurat_first_try(x_tab: &[f64; 257], b: u64) -> f64 {
    let i = (b & 0xff) as usize;
    let u = f64::from_bits((b >> 12) | (1024 << 52)) - 3.0;
    let x = u * x_tab[i];
    if x.abs() < x_tab[i + 1] { x } else { f64::NAN }
}

/// Above this many electrons the shot noise is drawn as a normal.
const SHOT_NORMAL_E: f64 = 30.0;

/// A pixel's charge in DN, rounded to the nearest: dark + gain e, e clipped
/// to [0, full well] and the DN to [0, max] (x + 1/2 truncated: x >= 0; a
/// NaN charge reads as none). `max_dn` is at most 65535 (a validated
/// model's bit depth is 8 to 16), so the truncation needs no saturation,
/// and vectorizes.
#[inline]
fn to_dn(e: f64, dark: f64, gain: f64, full: f64, max_dn: f64) -> u16 {
    let x = (dark + gain * e.max(0.0).min(full)).min(max_dn.min(65535.0)).max(0.0) + 0.5;
    // SAFETY: x is in [0.5, 65535.5] whatever the inputs (max and min
    // return their non-NaN operand; the bound 0 is applied last), which i32
    // holds.
    unsafe { x.to_int_unchecked::<i32>() as u16 }
}

/// The draw behind a pixel's charge noise, e-: shot noise Poisson(lambda) -
/// lambda and read noise N(0, sigma_read^2). At lambda >= 30 e- the shot
/// noise is normal, N(0, lambda), and the sum one normal draw
/// N(0, lambda + sigma_read^2) (Ziggurat): the draw returned is then the
/// standard normal z, and the noise sqrt(lambda + sigma_read^2) z. Below,
/// the noise itself: Poisson by Knuth's multiplication method, plus
/// sigma_read z.
fn electron_draw(lam: f64, read2: f64, rng: &mut PixelRng) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    if lam >= SHOT_NORMAL_E {
        return z;
    }
    let l = (-lam).exp();
    let (mut k, mut p) = (0.0, 1.0);
    loop {
        p *= rng.0.next_f64();
        if p <= l {
            break;
        }
        k += 1.0;
    }
    k - lam + read2.sqrt() * z
}

impl RealisticCamera {
    /// Row v of the taps: pixel (u, v) reads the canvas at its undistorted
    /// position (the canvas holds it with a margin of 3 pixels or more). A
    /// pixel off the checked grid where the distortion would not invert
    /// (none in a lens the grid passes) reads its distorted position.
    fn tap_row(&self, v: usize) -> &TapRow {
        self.lens.taps[v].get_or_init(|| {
            let d = self.model.distortion;
            let n = self.cam.width as usize;
            let (mut x, mut y, mut fx, mut fy, mut vignetting) =
                (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
            for u in 0..self.cam.width {
                let px = PixelPoint { u: f64::from(u), v: v as f64 };
                let p = d.unproject(&self.cam, px).unwrap_or_else(|| self.cam.normalize(px));
                let q = self.lens.canvas.to_pixel(p);
                let (qx, qy) = (q.u.floor(), q.v.floor());
                x.push(qx as u32);
                y.push(qy as u32);
                fx.push((q.u - qx) as f32);
                fy.push((q.v - qy) as f32);
                vignetting.push(self.model.vignetting(p.x * p.x + p.y * p.y) as f32);
            }
            TapRow { x: x.into(), y: y.into(), fx: fx.into(), fy: fy.into(), vignetting: vignetting.into() }
        })
    }

    /// The sensor model the camera images with.
    pub fn model(&self) -> &SensorModel {
        &self.model
    }

    /// The loop's next frame at c_T_o (the first half of
    /// [`MomentSource::moments`]): frame number k = the calls so far, its
    /// exposure spanning the motion since the last call, and rendered over
    /// the window the tracker will search (the whole frame when it
    /// acquires: the first call, or a new view).
    pub fn capture(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<Frame, SourceError> {
        let mut st = self.state.lock().map_err(|_| SourceError::Frame("the camera state lock is poisoned".into()))?;
        let jump = st
            .last_pose
            .is_none_or(|l| (l.translation.vector - c_t_o.translation.vector).norm() > 0.02 || l.rotation.angle_to(&c_t_o.rotation) > 0.2);
        if jump {
            self.acquire_anew(&mut st.pipeline, c_t_o);
        }
        let poses = self.exposure_poses(c_t_o, if jump { None } else { st.last_pose.as_ref() });
        let frame = st.frame;
        st.frame += 1;
        st.last_pose = Some(*c_t_o);
        st.pipeline.config.band_px = self.band_px(c_t_o);
        let win = st.pipeline.search_window();
        Ok(self.render(target, &poses, win, frame)?)
    }

    /// Segments a frame [`RealisticCamera::capture`] took, with the
    /// camera's tracking pipeline (the second half of
    /// [`MomentSource::moments`]): the target region's moments of order
    /// `order`. The frame and its region are kept
    /// ([`RealisticCamera::last_frame`], [`RealisticCamera::last_region`]).
    pub fn segment(&self, frame: Frame, order: usize) -> Result<Moments, SourceError> {
        let mut st = self.state.lock().map_err(|_| SourceError::Frame("the camera state lock is poisoned".into()))?;
        let out = st.pipeline.process(&frame.view(), order);
        st.last_frame = Some(frame);
        match out {
            Ok((m, region)) => {
                st.last_region = Some(region);
                Ok(m)
            }
            Err(e @ SegmentError::BadFrame(_)) => Err(source_error(e)),
            Err(e) => {
                st.last_region = None;
                Err(source_error(e))
            }
        }
    }

    /// The last frame the loop segmented (its window; the rest of the
    /// sensor was not read out).
    pub fn last_frame(&self) -> Option<Frame> {
        self.state.lock().ok()?.last_frame.clone()
    }
}

impl MomentSource for RealisticCamera {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        let f = self.capture(target, c_t_o)?;
        self.segment(f, order)
    }

    fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    fn image_border_px(&self) -> Option<f64> {
        self.state.lock().ok()?.last_region.as_ref().map(|r| r.border_px)
    }

    fn last_segmented(&self) -> Option<SegmentedImage> {
        let st = self.state.lock().ok()?;
        let f = st.last_frame.as_ref()?;
        Some(moment_servo_vision::segment::segmented_image(f, st.last_region.as_ref()))
    }
}

impl ImageSource for RealisticCamera {
    fn image(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, SourceError> {
        Ok(gray_image(&self.render(target, &[*c_t_o], None, 0)?))
    }
}

/// A segmentation failure as the loop sees it: a frame that does not fit
/// the camera, or a lost target (the `lost_target` stop).
fn source_error(e: SegmentError) -> SourceError {
    match e {
        SegmentError::BadFrame(e) => SourceError::Frame(e),
        e => SourceError::LostTarget(e.to_string()),
    }
}

/// The realistic camera taking one still frame per call
/// ([`RealisticCamera::still_moments`]): no motion and no tracking from
/// call to call, and each frame's noise drawn from the pose itself (a hash
/// of its coordinates), so that a grid rendered in parallel is the same
/// whatever the thread schedule and two views never share their noise.
/// The source of training grids rendered through the camera model.
#[derive(Debug)]
pub struct StillFrames(pub RealisticCamera);

impl StillFrames {
    /// The frame number of a view at c_T_o: SplitMix64 over the bits of
    /// its translation and unit quaternion.
    pub fn frame_of(c_t_o: &Isometry3<f64>) -> u64 {
        let q = c_t_o.rotation.coords;
        let t = c_t_o.translation.vector;
        [t.x, t.y, t.z, q.x, q.y, q.z, q.w].iter().fold(0x9E37_79B9_7F4A_7C15u64, |h, v| SplitMix64::new(h ^ v.to_bits()).next_u64())
    }
}

impl MomentSource for StillFrames {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        self.0.still_moments(target, c_t_o, order, Self::frame_of(c_t_o))
    }

    fn intrinsics(&self) -> &Intrinsics {
        &self.0.cam
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first try of the Ziggurat returns, wherever it accepts, the very
    /// value `rand_distr`'s `StandardNormal` draws from the same stream, and
    /// it accepts as often as 256 boxes do (98.5 %: the boxes' parts
    /// under the density).
    #[test]
    fn ziggurat_first_try_is_rand_distrs_draw() {
        let x_tab = ziggurat_layers().expect("the table is rand_distr's on this platform");
        let mut seeds = SplitMix64::new(7);
        let (mut accepted, n) = (0, 1_000_000);
        for _ in 0..n {
            let s = seeds.next_u64();
            let (first, full) = first_try_and_draw(x_tab, s);
            if !first.is_nan() {
                assert_eq!(first.to_bits(), full.to_bits(), "stream {s}: {first} against {full}");
                accepted += 1;
            }
        }
        let rate = accepted as f64 / n as f64;
        assert!((0.980..0.990).contains(&rate), "first-try acceptance {rate}");
    }

    /// A lens whose distortion folds over within the sensor is refused by
    /// every camera made with it, not only the first (a failed lens is not
    /// kept for the next camera), and the sensor's own lens is not.
    #[test]
    fn a_lens_that_does_not_invert_is_refused_every_time() {
        let cam = Intrinsics { width: 656, height: 494, px: 800.0, py: 800.0, u0: 328.0, v0: 247.0 };
        let target = Target::star().unwrap();
        let folded = SensorModel { distortion: Distortion { k1: -8.0, ..Distortion::NONE }, ..SensorModel::default() };
        for _ in 0..2 {
            let e = RealisticCamera::new(cam, folded, 0.05, &target).unwrap_err();
            assert!(e.to_string().contains("does not invert"), "{e}");
        }
        assert!(RealisticCamera::new(cam, SensorModel::default(), 0.05, &target).is_ok());
    }
}
