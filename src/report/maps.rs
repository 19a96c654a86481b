//! PNG maps of a sweep's outcomes over the pose space: for each method, each
//! run a dot at its initial (tilt, depth), (tilt, roll) and image position,
//! green where it succeeded (converged at the desired pose), red where not.

use super::plots::{FAMILY, PlotError, err, register_font};
use super::text::Glyphs;
use moment_servo_core::servo::Method;
use moment_servo_workbench::sweep::RunRow;
use plotters::prelude::*;
use std::path::Path;

type Axis = (&'static str, std::ops::Range<f64>, fn(&RunRow) -> f64);

/// Writes `map_<method>.png` into `dir`: three scatter panels.
pub fn write_map(dir: &Path, method: Method, rows: &[RunRow], width: u32, height: u32) -> Result<std::path::PathBuf, PlotError> {
    register_font();
    let path = dir.join(format!("map_{}.png", method.name()));
    let root = Glyphs(BitMapBackend::new(&path, (1500, 540))).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mine: Vec<&RunRow> = rows.iter().filter(|r| r.method == method).collect();
    let ok = mine.iter().filter(|r| r.success).count();
    let root = root
        .titled(
            &format!("{}: {ok}/{} runs succeeded (green), the rest failed (red), by initial pose", method.name(), mine.len()),
            (FAMILY, 18),
        )
        .map_err(err)?;
    let panels = root.split_evenly((1, 3));
    let pairs: [(Axis, Axis); 3] = [
        (("tilt (deg)", 0.0..40.0, |r| r.pose.tilt_deg), ("depth (m)", 0.2..0.6, |r| r.pose.depth_m)),
        (("tilt (deg)", 0.0..40.0, |r| r.pose.tilt_deg), ("roll (deg)", -90.0..90.0, |r| r.pose.roll_deg)),
        (("u (px)", 0.0..width as f64, |r| r.pose.u_px), ("v (px)", height as f64..0.0, |r| r.pose.v_px)),
    ];
    let captions = ["initial tilt and depth", "initial tilt and roll", "initial image position of the centroid"];
    for (caption, (area, (xa, ya))) in captions.iter().zip(panels.iter().zip(pairs.iter())) {
        let mut chart = ChartBuilder::on(area)
            .caption(*caption, (FAMILY, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(xa.1.clone(), ya.1.clone())
            .map_err(err)?;
        chart.configure_mesh().x_desc(xa.0).y_desc(ya.0).label_style((FAMILY, 11)).axis_desc_style((FAMILY, 12)).draw().map_err(err)?;
        for (good, colour) in [(false, RGBColor(200, 30, 30)), (true, RGBColor(20, 150, 60))] {
            chart
                .draw_series(mine.iter().filter(|r| r.success == good).map(|r| Circle::new(((xa.2)(r), (ya.2)(r)), 2, colour.filled())))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(path.clone())
}
