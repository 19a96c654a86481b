//! Image moments of a finely rasterized polygon converge to the polygon's
//! exact moments as the pixels shrink.

#[path = "../../core/tests/common/mod.rs"]
mod common;

use common::rasterize;
use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_vision::{Density, FrameView, ImageMoments};

/// A non-symmetric 11-gon in normalized coordinates, about 0.25 across.
fn shape() -> Vec<NormalizedPoint> {
    (0..11)
        .map(|k| {
            let t = k as f64 / 11.0 * std::f64::consts::TAU;
            let r = 0.1 * (1.0 + 0.35 * (3.0 * t).cos() + 0.2 * (2.0 * t + 0.7).sin());
            NormalizedPoint::new(0.03 + r * t.cos(), -0.02 + 0.8 * r * t.sin())
        })
        .collect()
}

/// RMS over sub-pixel shifts of the sampling grid of the relative errors of
/// [area, x_g, y_g, mu20, mu11, mu30] (x_g, y_g relative to the shape's size).
fn rms_errors(poly: &[NormalizedPoint], f: f64) -> [f64; 6] {
    let exact = CentralMoments::from_polygon(poly, 3).unwrap();
    let size = exact.mu(2, 0).sqrt() / exact.area().sqrt();
    let side = (0.5 * f) as u32;
    let mut sum = [0.0; 6];
    let shifts = 8;
    for k in 0..shifts {
        let (du, dv) = (k as f64 * 0.37 % 1.0, k as f64 * 0.61 % 1.0);
        let c = (side as f64 - 1.0) / 2.0;
        let cam = Intrinsics { width: side, height: side, px: f, py: f, u0: c + du, v0: c + dv };
        let img = rasterize(poly, &cam);
        let view = FrameView::mono8(side as usize, side as usize, &img);
        let m = Moments::from_image(&view, &cam, Density::Binary { threshold: 127 }, 3).unwrap();
        let mu = CentralMoments::from_raw(&m).unwrap();
        let e = [
            (mu.area() - exact.area()) / exact.area(),
            (mu.xg() - exact.xg()) / size,
            (mu.yg() - exact.yg()) / size,
            (mu.mu(2, 0) - exact.mu(2, 0)) / exact.mu(2, 0),
            (mu.mu(1, 1) - exact.mu(1, 1)) / exact.mu(2, 0),
            (mu.mu(3, 0) - exact.mu(3, 0)) / exact.mu(2, 0).powf(1.5) * exact.area().sqrt(),
        ];
        for q in 0..6 {
            sum[q] += e[q] * e[q];
        }
    }
    sum.map(|s| (s / shifts as f64).sqrt())
}

#[test]
fn rasterized_moments_converge_to_polygon_moments() {
    let poly = shape();
    let errs: Vec<[f64; 6]> = [250.0, 1000.0, 4000.0].iter().map(|&f| rms_errors(&poly, f)).collect();
    for (f, e) in [250, 1000, 4000].iter().zip(&errs) {
        eprintln!("f = {f}: RMS relative errors area, xg, yg, mu20, mu11, mu30: {:?}", e.map(|x| format!("{x:.2e}")));
    }
    // Binary sampling errors come from the edge pixels: they shrink at least
    // like 1/f, so 16 times finer pixels give at least 4 times smaller errors.
    for q in 0..6 {
        assert!(errs[2][q] < errs[0][q] / 4.0, "quantity {q} does not converge: {errs:?}");
        assert!(errs[2][q] < 1e-4, "quantity {q} too far at f = 4000: {errs:?}");
    }
}
