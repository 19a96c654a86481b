//! `cargo bench --bench moments`: image moments up to order 5 of a 656 x 494
//! binary image holding a star of about 6.2k and 39k pixels (ViSP's
//! vpMomentObject::fromImage figures in issue 2 are for these), against a
//! baseline measured in the same run: the direct per-pixel sum that ViSP's
//! fromImage performs (point samples, x^i y^j accumulated pixel by pixel).
//! Also: exact polygon moments of a 100-vertex polygon, order 5.
//!
//! The two star images are written to target/bench-data/ so that other
//! implementations (tools/visp-golden) can be timed on the very same pixels.

#[path = "../crates/core/tests/common/mod.rs"]
mod common;
use moment_servo_vision::{Density, FrameView, ImageMoments};

use common::rasterize;
use criterion::{Criterion, black_box, criterion_group, criterion_main};
use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::moments::Moments;

/// A 5-point star of outer radius `r` (normalized), inner radius 0.45 r.
fn star(r: f64) -> Vec<NormalizedPoint> {
    (0..10)
        .map(|k| {
            let t = k as f64 / 10.0 * std::f64::consts::TAU + 0.1;
            let rho = if k % 2 == 0 { r } else { 0.45 * r };
            NormalizedPoint::new(0.01 + rho * t.cos(), -0.02 + rho * t.sin())
        })
        .collect()
}

/// A star image with about `pixels` object pixels.
fn star_image(cam: &Intrinsics, pixels: usize) -> Vec<u8> {
    let mut r = 0.05;
    for _ in 0..4 {
        let n = rasterize(&star(r), cam).iter().filter(|&&p| p > 127).count();
        r *= (pixels as f64 / n as f64).sqrt();
    }
    rasterize(&star(r), cam)
}

/// The baseline: ViSP's fromImage algorithm, one pixel at a time, point
/// samples at the pixel centres, then times 1/(px py).
fn per_pixel_moments(img: &[u8], cam: &Intrinsics, threshold: u8, order: usize) -> Vec<f64> {
    let w = cam.width as usize;
    let mut m = vec![0.0; (order + 1) * (order + 1)];
    for (k, &p) in img.iter().enumerate() {
        if p > threshold {
            let (x, y) = (((k % w) as f64 - cam.u0) / cam.px, ((k / w) as f64 - cam.v0) / cam.py);
            let mut xi = 1.0;
            for i in 0..=order {
                let mut yj = 1.0;
                for j in 0..=order - i {
                    m[i * (order + 1) + j] += xi * yj;
                    yj *= y;
                }
                xi *= x;
            }
        }
    }
    let s = cam.pixel_area();
    m.iter_mut().for_each(|v| *v *= s);
    m
}

fn bench(c: &mut Criterion) {
    let cam = Intrinsics::default();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data");
    let _ = std::fs::create_dir_all(&dir);
    for (name, pixels) in [("star_6k", 6200), ("star_39k", 39000)] {
        let img = star_image(&cam, pixels);
        let count = img.iter().filter(|&&p| p > 127).count();
        if let Some(png) = image::GrayImage::from_raw(cam.width, cam.height, img.clone()) {
            let _ = png.save(dir.join(format!("{name}.png")));
        }
        let view = FrameView::mono8(cam.width as usize, cam.height as usize, &img);
        let mut g = c.benchmark_group(format!("image_moments_order5/{name}_{count}px"));
        g.bench_function("moment-servo", |b| b.iter(|| Moments::from_image(black_box(&view), &cam, Density::Binary { threshold: 127 }, 5)));
        g.bench_function("moment-servo grey", |b| b.iter(|| Moments::from_image(black_box(&view), &cam, Density::Grey, 5)));
        g.bench_function("baseline per-pixel (ViSP's algorithm)", |b| b.iter(|| per_pixel_moments(black_box(&img), &cam, 127, 5)));
        g.finish();
    }
    let poly: Vec<NormalizedPoint> = (0..100)
        .map(|k| {
            let t = k as f64 / 100.0 * std::f64::consts::TAU;
            let r = 0.1 * (1.0 + 0.3 * (5.0 * t).cos());
            NormalizedPoint::new(0.02 + r * t.cos(), r * t.sin())
        })
        .collect();
    c.bench_function("polygon_moments_order5/100_vertices", |b| b.iter(|| Moments::from_polygon(black_box(&poly), 5)));
}

criterion_group!(benches, bench);
criterion_main!(benches);
