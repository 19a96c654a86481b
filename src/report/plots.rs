//! PNG plots of a run, drawn with plotters and a font embedded in the binary
//! (DejaVu Sans Mono, assets/fonts), so they need nothing from the system:
//! feature errors over time (the paper's Figs. 12, 16, 20, 24), the camera path
//! in the base frame (Figs. 17, 21, 25), estimates against truth (Figs. 11, 15,
//! 19, 23), and the initial, desired and final camera images.

use image::{GrayImage, Rgb, RgbImage};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::servo::Step;
use moment_servo_core::target::{Target, project_polygon};
use nalgebra::Isometry3;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse; a failure would only
        // cost the labels, not the plot.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// One labelled time series panel.
fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    t: &[f64],
    series: &[(&str, Vec<f64>, RGBColor)],
) -> PlotResult {
    let all = series.iter().flat_map(|s| s.1.iter().copied()).filter(|v| v.is_finite());
    let (mut lo, mut hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-9);
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 16))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart.configure_mesh().x_desc("t (s)").label_style((FAMILY, 11)).axis_desc_style((FAMILY, 12)).draw().map_err(err)?;
    for (name, v, color) in series {
        let pts: Vec<(f64, f64)> = t.iter().copied().zip(v.iter().copied()).filter(|p| p.1.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(err)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    if series.len() > 1 {
        chart
            .configure_series_labels()
            .label_font((FAMILY, 11))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// `feature_errors.png`: the six feature errors over time, each in its unit.
pub fn feature_errors(path: &Path, steps: &[Step], names: [&str; 6], scale: [f64; 6], units: [&str; 6]) -> PlotResult {
    register_font();
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let t: Vec<f64> = steps.iter().map(|s| s.t_s).collect();
    for (k, area) in root.split_evenly((2, 3)).iter().enumerate() {
        let v: Vec<f64> = steps.iter().map(|s| s.e[k] * scale[k]).collect();
        panel(area, &format!("{} error ({})", names[k], units[k]), &t, &[(names[k], v, BLUE)])?;
    }
    root.present().map_err(err)
}

/// `estimates.png`: depth, beta and gamma, estimated against true.
pub fn estimates(path: &Path, steps: &[Step]) -> PlotResult {
    register_font();
    let root = BitMapBackend::new(path, (1200, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let t: Vec<f64> = steps.iter().map(|s| s.t_s).collect();
    let areas = root.split_evenly((1, 3));
    let get = |f: &dyn Fn(&Step) -> f64| steps.iter().map(f).collect::<Vec<f64>>();
    panel(
        &areas[0],
        "centroid depth Z (mm)",
        &t,
        &[("estimated", get(&|s| s.z_est * 1e3), RED), ("true", get(&|s| s.z_true * 1e3), BLACK)],
    )?;
    panel(
        &areas[1],
        "beta (deg)",
        &t,
        &[("estimated", get(&|s| s.beta_est.to_degrees()), RED), ("true", get(&|s| s.beta_true.to_degrees()), BLACK)],
    )?;
    panel(
        &areas[2],
        "gamma (deg)",
        &t,
        &[("estimated", get(&|s| s.gamma_est.to_degrees()), RED), ("true", get(&|s| s.gamma_true.to_degrees()), BLACK)],
    )?;
    root.present().map_err(err)
}

/// `camera_path.png`: the camera's path in the base frame, start, end and
/// desired position, with the straight line for comparison.
pub fn camera_path(path: &Path, steps: &[Step], b_t_cd: &Isometry3<f64>) -> PlotResult {
    register_font();
    let root = BitMapBackend::new(path, (800, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let pts: Vec<(f64, f64, f64)> = steps
        .iter()
        .map(|s| {
            let p = s.b_t_c.translation.vector;
            (p.x, p.y, p.z)
        })
        .collect();
    let goal = b_t_cd.translation.vector;
    let mut lo = [goal.x, goal.y, goal.z];
    let mut hi = lo;
    for p in &pts {
        for (k, v) in [p.0, p.1, p.2].iter().enumerate() {
            lo[k] = lo[k].min(*v);
            hi[k] = hi[k].max(*v);
        }
    }
    let span = (0..3).map(|k| hi[k] - lo[k]).fold(1e-3, f64::max) * 0.55;
    let mid: Vec<f64> = (0..3).map(|k| (hi[k] + lo[k]) / 2.0).collect();
    let r = |k: usize| (mid[k] - span)..(mid[k] + span);
    let mut chart = ChartBuilder::on(&root)
        .caption("camera path in the base frame (m)", (FAMILY, 18))
        .margin(20)
        .build_cartesian_3d(r(0), r(2), r(1))
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().label_style((FAMILY, 11)).x_labels(5).y_labels(5).z_labels(5).draw().map_err(err)?;
    // Axes of the 3D chart are (x, z, y) so that z is up.
    let to = |p: &(f64, f64, f64)| (p.0, p.2, p.1);
    chart
        .draw_series(LineSeries::new(pts.iter().map(to), BLUE.stroke_width(2)))
        .map_err(err)?
        .label("camera path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    if let Some(first) = pts.first() {
        chart
            .draw_series(LineSeries::new([to(first), (goal.x, goal.z, goal.y)], BLACK.mix(0.5).stroke_width(1)))
            .map_err(err)?
            .label("straight line")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.5)));
        chart.draw_series([Circle::new(to(first), 5, GREEN.filled())]).map_err(err)?;
    }
    chart.draw_series([Circle::new((goal.x, goal.z, goal.y), 5, RED.filled())]).map_err(err)?;
    chart.configure_series_labels().label_font((FAMILY, 12)).background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(err)?;
    root.present().map_err(err)
}

/// Draws the projected outline (red) and the centroid of the image (green
/// cross) over a grey camera image.
pub fn annotate(img: &GrayImage, target: &Target, cam: &Intrinsics, c_t_o: &Isometry3<f64>, centroid_px: Option<(f64, f64)>) -> RgbImage {
    let mut out = RgbImage::from_fn(img.width(), img.height(), |x, y| {
        let v = img.get_pixel(x, y).0[0];
        Rgb([v / 2 + 40, v / 2 + 40, v / 2 + 40])
    });
    let mut put = |x: f64, y: f64, c: [u8; 3]| {
        if x >= 0.0 && y >= 0.0 && (x as u32) < out.width() && (y as u32) < out.height() {
            out.put_pixel(x as u32, y as u32, Rgb(c));
        }
    };
    if let Some(outline) = target.polygon()
        && let Ok(poly) = project_polygon(c_t_o, outline)
    {
        for k in 0..poly.len() {
            let (a, b) = (cam.to_pixel(poly[k]), cam.to_pixel(poly[(k + 1) % poly.len()]));
            let n = ((b.u - a.u).abs().max((b.v - a.v).abs()) * 2.0).ceil().max(1.0) as usize;
            for i in 0..=n {
                let s = i as f64 / n as f64;
                put(a.u + s * (b.u - a.u) + 0.5, a.v + s * (b.v - a.v) + 0.5, [230, 40, 40]);
            }
        }
    }
    if let Some((u, v)) = centroid_px {
        for d in -6..=6 {
            put(u + d as f64 + 0.5, v + 0.5, [40, 220, 40]);
            put(u + 0.5, v + d as f64 + 0.5, [40, 220, 40]);
        }
    }
    out
}

/// `images.png`: initial, desired and final views side by side.
pub fn side_by_side(path: &Path, views: &[RgbImage]) -> PlotResult {
    let (w, h) =
        (views.iter().map(|v| v.width()).sum::<u32>() + 8 * views.len() as u32, views.iter().map(|v| v.height()).max().unwrap_or(1));
    let mut out = RgbImage::from_pixel(w.max(1), h, Rgb([255, 255, 255]));
    let mut x0 = 0;
    for v in views {
        image::imageops::overlay(&mut out, v, x0 as i64, 0);
        x0 += v.width() + 8;
    }
    out.save(path).map_err(err)
}
