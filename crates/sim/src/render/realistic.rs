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
//!    and radially from its centre. Edges are area-integrated (the outlines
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
//!    **quantization** to the bit depth. The noise of pixel (u, v) in frame k
//!    is drawn from a generator seeded with (seed, k, u, v): deterministic, and
//!    the same whether the frame is rendered whole or as a window.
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
use moment_servo_core::source::{ImageSource, MomentSource, SourceError};
use moment_servo_core::target::{MIN_DEPTH_M, Target, TargetError};
use moment_servo_vision::frame::{Frame, Pixels};
use moment_servo_vision::segment::{Pipeline, PipelineConfig, Region, SegmentError};
use moment_servo_vision::sensor::SensorModel;
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use std::sync::Mutex;
use std::time::Instant;

/// Reflectances of the scene.
const RHO_TARGET: f64 = 0.9;
const RHO_CARD: f64 = 0.04;
const RHO_TABLE: f64 = 0.30;
/// Border of the card around the target's outline, m.
const CARD_BORDER_M: f64 = 0.015;
/// Sub-samples per pixel side of the outlines.
const EDGE_SAMPLES: usize = 8;

/// A distractor on the table.
#[derive(Debug, Clone)]
struct Distractor {
    outline: Vec<Point2<f64>>,
    rho: f64,
}

/// The realistic camera as a moment and image source.
#[derive(Debug)]
pub struct RealisticCamera {
    cam: Intrinsics,
    pub model: SensorModel,
    /// The control period, s (the camera's velocity is the last step's motion over it).
    pub period_s: f64,
    canvas: Intrinsics,
    /// Per sensor pixel: the canvas coordinates of its undistorted position, and r^2 there.
    remap: Vec<[f32; 3]>,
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
}

/// 8 bits of a frame (the top 8 of its bit depth) as an image of its window.
pub fn gray_image(f: &Frame) -> GrayImage {
    GrayImage::from_raw(f.w, f.h, f.to_gray8()).expect("a frame's pixels fill its window")
}

fn hash_noise(seed: u64, ix: i64, iy: i64) -> f64 {
    let mut r = SplitMix64::new(seed ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    r.next_f64() * 2.0 - 1.0
}

/// Value noise in [-1, 1] at (x, y) on a lattice of pitch `scale`, smoothstep-interpolated.
fn value_noise(seed: u64, x: f64, y: f64, scale: f64) -> f64 {
    let (gx, gy) = (x / scale, y / scale);
    let (ix, iy) = (gx.floor(), gy.floor());
    let (fx, fy) = (gx - ix, gy - iy);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (ix, iy) = (ix as i64, iy as i64);
    let a = hash_noise(seed, ix, iy);
    let b = hash_noise(seed, ix + 1, iy);
    let c = hash_noise(seed, ix, iy + 1);
    let d = hash_noise(seed, ix + 1, iy + 1);
    (a * (1.0 - sx) + b * sx) * (1.0 - sy) + (c * (1.0 - sx) + d * sx) * sy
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
        let (w, h) = (cam.width as usize, cam.height as usize);
        // The undistorted footprint of the sensor, from its border pixels.
        let mut und = Vec::with_capacity(w * h);
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for v in 0..h {
            for u in 0..w {
                let p = d.unproject(&cam, PixelPoint { u: u as f64, v: v as f64 }).ok_or_else(|| {
                    RenderError::Source(SourceError::Renderer(format!("the distortion does not invert at pixel ({u}, {v})")))
                })?;
                (x0, x1, y0, y1) = (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y));
                und.push(p);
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
        let remap = und
            .iter()
            .map(|p: &NormalizedPoint| {
                let q = canvas.to_pixel(*p);
                [q.u as f32, q.v as f32, (p.x * p.x + p.y * p.y) as f32]
            })
            .collect();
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
            canvas,
            remap,
            card_margin,
            distractors,
            shading,
            state: Mutex::new(State { pipeline, frame: 0, last_pose: None, last_region: None }),
        })
    }

    /// The last frame's region, as the pipeline segmented it.
    pub fn last_region(&self) -> Option<Region> {
        self.state.lock().ok().and_then(|s| s.last_region.clone())
    }

    /// Illumination on the table at (x, y) m.
    fn illumination(&self, x: f64, y: f64) -> f64 {
        if !self.model.clutter {
            return 1.0;
        }
        let (phi, slope) = self.shading;
        let r2 = (x * x + y * y) / (0.3 * 0.3);
        (1.0 + slope * (x * phi.cos() + y * phi.sin()) / 0.2 - 0.25 * r2).max(0.15)
    }

    /// Radiance of the canvas pixels x0..=x1, y0..=y1 at pose c_T_o (row-major).
    fn radiance(&self, target: &Target, c_t_o: &Isometry3<f64>, win: [usize; 4]) -> Result<Vec<f64>, RenderError> {
        let [x0, y0, x1, y1] = win;
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let hm = homography(&self.canvas, c_t_o);
        let inv = hm.try_inverse().ok_or(RenderError::Source(SourceError::Degenerate))?;
        let shift = |q: Point2<f64>| Point2::new(q.x - x0 as f64, q.y - y0 as f64);
        let in_front = |pts: &[Point2<f64>]| pts.iter().all(|p| (c_t_o * Point3::new(p.x, p.y, 0.0)).z >= MIN_DEPTH_M);
        let cover = |pts: &[Point2<f64>]| -> Vec<u16> {
            let mut c = vec![0u16; w * h];
            let fb: Vec<Point2<f64>> = pts.iter().map(|q| shift(apply(&hm, q))).collect();
            fill_polygon(&fb, w, h, EDGE_SAMPLES, &mut c);
            c
        };
        let n = (EDGE_SAMPLES * EDGE_SAMPLES) as f64;
        let outline = target.polygon().ok_or_else(|| RenderError::Source(SourceError::Renderer("a mask target has no outline".into())))?;
        if !in_front(outline) {
            return Err(TargetError::BehindCamera { depth_m: (c_t_o * Point3::origin()).z }.into());
        }
        let tgt = cover(outline);
        let mut out = vec![0.0; w * h];
        if !self.model.clutter {
            for i in 0..w * h {
                let ct = f64::from(tgt[i]) / n;
                out[i] = RHO_CARD * (1.0 - ct) + RHO_TARGET * ct;
            }
            return Ok(out);
        }
        let m = self.card_margin;
        let card_pts = [Point2::new(-m, -m), Point2::new(m, -m), Point2::new(m, m), Point2::new(-m, m)];
        let card = if in_front(&card_pts) { cover(&card_pts) } else { vec![n as u16; w * h] };
        let mut cov_d = vec![0.0f64; w * h];
        let mut rad_d = vec![0.0f64; w * h];
        for d in &self.distractors {
            if !in_front(&d.outline) {
                continue;
            }
            let c = cover(&d.outline);
            for i in 0..w * h {
                if c[i] > 0 {
                    let f = f64::from(c[i]) / n;
                    cov_d[i] += f;
                    rad_d[i] += f * d.rho;
                }
            }
        }
        let seed = self.model.seed;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let p = inv * Vector3::new((x0 + x) as f64 + 0.5, (y0 + y) as f64 + 0.5, 1.0);
                let (xo, yo) = if p.z.abs() > 1e-15 { (p.x / p.z, p.y / p.z) } else { (1e3, 1e3) };
                let tex = RHO_TABLE + 0.06 * value_noise(seed, xo, yo, 0.004) + 0.03 * value_noise(seed ^ 0xABCD, xo, yo, 0.001);
                let (ct, cc) = (f64::from(tgt[i]) / n, f64::from(card[i]) / n);
                let cd = cov_d[i].min(1.0 - cc).max(0.0);
                let scale = if cov_d[i] > 0.0 { cd / cov_d[i] } else { 0.0 };
                let table = (1.0 - cc - cd).max(0.0);
                out[i] = self.illumination(xo, yo) * (tex * table + RHO_CARD * (cc - ct).max(0.0) + RHO_TARGET * ct + rad_d[i] * scale);
            }
        }
        Ok(out)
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
        // Its footprint on the canvas.
        let (mut cx0, mut cx1, mut cy0, mut cy1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        for v in ey0..=ey1 {
            for u in ex0..=ex1 {
                let r = self.remap[v * sw + u];
                (cx0, cx1, cy0, cy1) = (cx0.min(r[0]), cx1.max(r[0]), cy0.min(r[1]), cy1.max(r[1]));
            }
        }
        let clampc = |x: f32, hi: u32| (x.max(0.0) as usize).min(hi as usize - 1);
        let cwin = [
            clampc(cx0.floor() - 1.0, self.canvas.width),
            clampc(cy0.floor() - 1.0, self.canvas.height),
            clampc(cx1.ceil() + 1.0, self.canvas.width),
            clampc(cy1.ceil() + 1.0, self.canvas.height),
        ];
        let (cw, ch) = (cwin[2] - cwin[0] + 1, cwin[3] - cwin[1] + 1);
        let mut canvas = vec![0.0; cw * ch];
        for p in poses {
            for (a, b) in canvas.iter_mut().zip(self.radiance(target, p, cwin)?) {
                *a += b / poses.len() as f64;
            }
        }
        // Distortion: bilinear reads of the canvas.
        let mut img = vec![0.0; ew * eh];
        for v in 0..eh {
            for u in 0..ew {
                let r = self.remap[(ey0 + v) * sw + ex0 + u];
                let (x, y) = (f64::from(r[0]) - cwin[0] as f64, f64::from(r[1]) - cwin[1] as f64);
                let (ix, iy) = (x.floor().clamp(0.0, (cw - 1) as f64), y.floor().clamp(0.0, (ch - 1) as f64));
                let (fx, fy) = ((x - ix).clamp(0.0, 1.0), (y - iy).clamp(0.0, 1.0));
                let (ix, iy) = (ix as usize, iy as usize);
                let (ix1, iy1) = ((ix + 1).min(cw - 1), (iy + 1).min(ch - 1));
                let g = |a: usize, b: usize| canvas[b * cw + a];
                img[v * ew + u] =
                    (g(ix, iy) * (1.0 - fx) + g(ix1, iy) * fx) * (1.0 - fy) + (g(ix, iy1) * (1.0 - fx) + g(ix1, iy1) * fx) * fy;
            }
        }
        // Optical blur, separable Gaussian (edges clamped).
        if sigma > 0.05 {
            let k: Vec<f64> = (-(kr as isize)..=kr as isize).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
            let ks: f64 = k.iter().sum();
            let k: Vec<f64> = k.iter().map(|x| x / ks).collect();
            let mut tmp = vec![0.0; ew * eh];
            for v in 0..eh {
                for u in 0..ew {
                    let mut s = 0.0;
                    for (j, kj) in k.iter().enumerate() {
                        let uu = (u as isize + j as isize - kr as isize).clamp(0, ew as isize - 1) as usize;
                        s += kj * img[v * ew + uu];
                    }
                    tmp[v * ew + u] = s;
                }
            }
            for v in 0..eh {
                for u in 0..ew {
                    let mut s = 0.0;
                    for (j, kj) in k.iter().enumerate() {
                        let vv = (v as isize + j as isize - kr as isize).clamp(0, eh as isize - 1) as usize;
                        s += kj * tmp[vv * ew + u];
                    }
                    img[v * ew + u] = s;
                }
            }
        }
        // Sensor.
        let m = &self.model;
        let white = m.exposure_fill * m.full_well_e;
        let gain = m.gain_dn_per_e();
        let (w, h) = (wx1 - wx0 + 1, wy1 - wy0 + 1);
        let mut px = Vec::with_capacity(w * h);
        for v in wy0..=wy1 {
            for u in wx0..=wx1 {
                let r2 = f64::from(self.remap[v * sw + u][2]);
                let lam = (img[(v - ey0) * ew + (u - ex0)] * m.vignetting(r2) * white).max(0.0);
                let mut e = lam;
                if m.noise_scale > 0.0 {
                    let mut rng = SplitMix64::new(
                        m.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                            ^ frame.wrapping_mul(0xD1B5_4A32_D192_ED03)
                            ^ ((v * sw + u) as u64).wrapping_mul(0x94D0_49BB_1331_11EB),
                    );
                    let shot = if lam >= 30.0 {
                        lam.sqrt() * rng.normal()
                    } else {
                        // Knuth's multiplication method.
                        let l = (-lam).exp();
                        let (mut k, mut p) = (0.0, 1.0);
                        loop {
                            p *= rng.next_f64();
                            if p <= l {
                                break;
                            }
                            k += 1.0;
                        }
                        k - lam
                    };
                    e += m.noise_scale * (shot + m.read_noise_e * rng.normal());
                }
                let dn = (m.dark_level_dn + gain * e.clamp(0.0, m.full_well_e)).round().clamp(0.0, m.max_dn());
                px.push(dn as u16);
            }
        }
        let bits = u8::try_from(m.bit_depth).unwrap_or(u8::MAX);
        Frame::window(sw as u32, sh as u32, [wx0, wy0, w, h].map(|x| x as u32), Pixels::Mono16(px), bits, Instant::now(), frame)
            .map_err(|e| RenderError::Source(SourceError::Renderer(format!("camera model: {e}"))))
    }

    /// Renders the whole frame at c_T_o (no motion) and segments it with a
    /// fresh pipeline: the frame and, where the target is found, its region.
    pub fn frame_and_region(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<(Frame, Option<Region>), RenderError> {
        let f = self.render(target, &[*c_t_o], None, 0)?;
        let mut p = self.state.lock().map_err(|_| RenderError::Poisoned("camera state"))?.pipeline.clone();
        p.reset();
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

impl MomentSource for RealisticCamera {
    fn moments(&self, target: &Target, c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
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
        let f = self.render(target, &poses, win, frame)?;
        match st.pipeline.process(&f.view(), order) {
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

    fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    fn image_border_px(&self) -> Option<f64> {
        self.state.lock().ok()?.last_region.as_ref().map(|r| r.border_px)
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
