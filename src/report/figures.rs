//! The paper's figure set for one task, each in PNG and SVG: the initial
//! and desired images (Fig. 10), the depth estimate of each method against
//! the truth (Figs. 11, 15, 19, 23), the feature errors of each method
//! (Figs. 12, 16, 20, 24 a-c) and every method's camera path in one 3D plot
//! with the straight line (Figs. 13, 17, 21, 25).

use super::feature_axes;
use super::plots::{CameraPaths, FAMILY, Figure, Panel, Panels, PlotError, PlotResult, Series, feature_error_panels, save};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_core::servo::{Method, Step};
use moment_servo_core::target::project_polygon;
use moment_servo_workbench::scene::Scene;
use nalgebra::Isometry3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One method's run of the task.
pub struct MethodRun<'a> {
    pub method: Method,
    pub steps: &'a [Step],
}

/// The initial and desired views of a scene as vector drawings: the target's
/// projected outline filled, its centroid marked, in pixel coordinates.
struct Views<'a> {
    title: String,
    cam: Intrinsics,
    target: &'a moment_servo_core::target::Target,
    poses: [(&'static str, Isometry3<f64>); 2],
}

impl Figure for Views<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 600)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> PlotResult {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw(e.to_string());
        let root = root.titled(&self.title, (FAMILY, 20)).map_err(err)?;
        let (w, h) = (self.cam.width as f64, self.cam.height as f64);
        for (area, (name, pose)) in root.split_evenly((1, 2)).iter().zip(&self.poses) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name} image"), (FAMILY, 16))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..w, h..0.0)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("u (px)")
                .y_desc("v (px)")
                .label_style((FAMILY, 11))
                .axis_desc_style((FAMILY, 13))
                .draw()
                .map_err(err)?;
            chart.draw_series([Rectangle::new([(0.0, 0.0), (w, h)], RGBColor(40, 40, 40).filled())]).map_err(err)?;
            let outline = self.target.polygon().ok_or(PlotError::NoOutline)?;
            let poly = project_polygon(pose, outline)?;
            let px: Vec<(f64, f64)> = poly
                .iter()
                .map(|p| {
                    let q = self.cam.to_pixel(*p);
                    (q.u + 0.5, q.v + 0.5)
                })
                .collect();
            chart.draw_series([Polygon::new(px.clone(), RGBColor(220, 220, 220).filled())]).map_err(err)?;
            let mut closed = px;
            closed.push(closed[0]);
            chart.draw_series([PathElement::new(closed, RGBColor(214, 39, 40).stroke_width(1))]).map_err(err)?;
            if let Some(mu) = Moments::from_polygon(&poly, 1).ok().and_then(|m| CentralMoments::from_raw(&m).ok()) {
                let c = (self.cam.u0 + self.cam.px * mu.xg() + 0.5, self.cam.v0 + self.cam.py * mu.yg() + 0.5);
                chart.draw_series([Cross::new(c, 6, RGBColor(44, 160, 44).stroke_width(2))]).map_err(err)?;
            }
        }
        Ok(())
    }
}

/// Writes the figure set of `scene` into `dir` as NAME.png and NAME.svg;
/// returns the files written. `runs` are the methods' runs of the scene.
pub fn write_task_figures(dir: &Path, scene: &Scene, runs: &[MethodRun]) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir { dir: dir.into(), source })?;
    let mut written = Vec::new();
    let mut both = |name: &str, fig: &dyn Fn(&Path) -> PlotResult| -> PlotResult {
        for ext in ["png", "svg"] {
            let path = dir.join(format!("{name}.{ext}"));
            fig(&path).map_err(|e| PlotError::File { path: path.clone(), source: Box::new(e) })?;
            written.push(path);
        }
        Ok(())
    };
    let task = &scene.name;
    let views = Views {
        title: format!(
            "{task}: initial and desired images ({} x {} px; outline red, centroid green)",
            scene.camera.width, scene.camera.height
        ),
        cam: scene.camera,
        target: &scene.target,
        poses: [("initial", scene.initial.c_t_o), ("desired", scene.desired.c_t_o)],
    };
    both("views", &|p| save(p, &views))?;

    let color = |m: Method| {
        let [r, g, b] = m.color();
        RGBColor(r, g, b)
    };
    let mut depth = Panel { title: "centroid depth Z".into(), y_desc: "Z (mm)".into(), t: Vec::new(), series: Vec::new() };
    for r in runs {
        depth.t.push(r.steps.iter().map(|s| s.t_s).collect());
        depth.series.push(Series {
            label: format!("{} estimate", r.method.name()),
            values: r.steps.iter().map(|s| s.z_est * 1e3).collect(),
            color: color(r.method),
            thin: false,
        });
    }
    if let Some(r) = runs.first() {
        depth.t.push(r.steps.iter().map(|s| s.t_s).collect());
        depth.series.push(Series {
            label: format!("true ({} run)", r.method.name()),
            values: r.steps.iter().map(|s| s.z_true * 1e3).collect(),
            color: BLACK,
            thin: true,
        });
    }
    let depth = Panels {
        title: format!("{task}: depth estimate of each method against the truth"),
        rows: 1,
        cols: 1,
        size: (1000, 600),
        panels: vec![depth],
    };
    both("depth", &|p| save(p, &depth))?;

    for r in runs {
        let (names, scale, units) = feature_axes(r.method, scene.camera.px, scene.camera.py);
        let fig = feature_error_panels(
            &format!("{task}, {}: feature errors s - s*", r.method.name()),
            &[(r.method.name().to_string(), color(r.method), r.steps)],
            names,
            scale,
            units,
        );
        both(&format!("feature_errors_{}", r.method.name()), &|p| save(p, &fig))?;
    }

    let g = scene.desired.w_t_c.translation.vector;
    let paths = CameraPaths {
        title: format!("{task}: camera paths of every method (world frame)"),
        paths: runs.iter().map(|r| (r.method.name().to_string(), color(r.method), CameraPaths::positions(r.steps))).collect(),
        goal: [g.x, g.y, g.z],
    };
    both("camera_paths", &|p| save(p, &paths))?;
    Ok(written)
}
