//! The plots of a run and the paper's figures, drawn with plotters in PNG
//! (text from the font compiled into the binary, [`super::text`], so they
//! need nothing from the system) or SVG: feature errors over time (the
//! paper's Figs. 12, 16, 20, 24), camera paths in the world frame (Figs. 13,
//! 17, 21, 25), estimates against truth (Figs. 11, 15, 19, 23), the camera
//! images, and heat maps with a labelled colour bar.
//!
//! Each figure is a [`Figure`]: [`save`] draws it on the backend the file's
//! extension names (`.png` or `.svg`).

use super::text::Glyphs;
use image::{GrayImage, Rgb, RgbImage};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::servo::Step;
use moment_servo_core::target::{Target, project_polygon};
use nalgebra::Isometry3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

/// Registers the compiled-in font with plotters, which measures text with it
/// (the SVG backend's layout; the PNG text is drawn by [`Glyphs`]).
pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse; a failure would only
        // cost the labels, not the plot.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// Why a figure was not written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The plotting library or the image encoder failed; its message (the
    /// error's type depends on the drawing backend).
    #[error("{0}")]
    Draw(String),
    /// A figure of the target's outline for a mask target, which has none.
    #[error("a mask target has no outline")]
    NoOutline,
    /// The target's outline does not project at a pose of the figure.
    #[error(transparent)]
    Target(#[from] moment_servo_core::target::TargetError),
    /// The directory of the figures could not be created.
    #[error("creating {}: {source}", dir.display())]
    Dir { dir: std::path::PathBuf, source: std::io::Error },
    /// One figure's file: which, and why.
    #[error("{}: {source}", path.display())]
    File { path: std::path::PathBuf, source: Box<PlotError> },
}

/// A figure drawn, or why not.
pub type PlotResult = Result<(), PlotError>;

pub(crate) fn err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Something drawn on a drawing area of any backend.
pub trait Figure {
    /// Canvas size, px.
    fn size(&self) -> (u32, u32);
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> PlotResult;
}

/// Writes `fig` to `path`: SVG when the name ends in `.svg`, else PNG.
pub fn save(path: &Path, fig: &impl Figure) -> PlotResult {
    register_font();
    let size = fig.size();
    if path.extension().is_some_and(|e| e == "svg") {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)
    } else {
        let root = Glyphs(BitMapBackend::new(path, size)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        fig.draw(&root)?;
        root.present().map_err(err)
    }
}

/// A line of a time series plot: its legend entry, values and colour.
pub struct Series {
    pub label: String,
    pub values: Vec<f64>,
    pub color: RGBColor,
    /// Dashed-looking thin line (the truth, a reference) rather than a thick one.
    pub thin: bool,
}

/// One panel: a title, the y axis name with its unit, and series over t.
pub struct Panel {
    pub title: String,
    pub y_desc: String,
    pub t: Vec<Vec<f64>>,
    pub series: Vec<Series>,
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> PlotResult {
    let all = p.series.iter().flat_map(|s| s.values.iter().copied()).filter(|v| v.is_finite());
    let (mut lo, mut hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-9);
    let t_end = p.t.iter().filter_map(|t| t.last().copied()).fold(1e-3, f64::max);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FAMILY, 16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(p.y_desc.as_str())
        .label_style((FAMILY, 11))
        .axis_desc_style((FAMILY, 12))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (k, s) in p.series.iter().enumerate() {
        let t = &p.t[k.min(p.t.len() - 1)];
        let pts: Vec<(f64, f64)> = t.iter().copied().zip(s.values.iter().copied()).filter(|p| p.1.is_finite()).collect();
        let style = s.color.stroke_width(if s.thin { 1 } else { 2 });
        chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(err)?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    }
    if p.series.len() > 1 {
        chart
            .configure_series_labels()
            .label_font((FAMILY, 11))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Panels in a grid under a title.
pub struct Panels {
    pub title: String,
    pub rows: usize,
    pub cols: usize,
    pub size: (u32, u32),
    pub panels: Vec<Panel>,
}

impl Figure for Panels {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> PlotResult {
        let root = root.titled(&self.title, (FAMILY, 20)).map_err(err)?;
        for (area, p) in root.split_evenly((self.rows, self.cols)).iter().zip(&self.panels) {
            draw_panel(area, p)?;
        }
        Ok(())
    }
}

/// The six feature-error panels of one or more runs: `runs` holds, per run,
/// its legend name, colour and steps.
pub fn feature_error_panels(
    title: &str,
    runs: &[(String, RGBColor, &[Step])],
    names: [&str; 6],
    scale: [f64; 6],
    units: [&str; 6],
) -> Panels {
    let panels = (0..6)
        .map(|k| Panel {
            title: format!("{} - {}*", names[k], names[k]),
            y_desc: format!("{} error ({})", names[k], units[k]),
            t: runs.iter().map(|r| r.2.iter().map(|s| s.t_s).collect()).collect(),
            series: runs
                .iter()
                .map(|(name, color, steps)| Series {
                    label: name.clone(),
                    values: steps.iter().map(|s| s.e[k] * scale[k]).collect(),
                    color: *color,
                    thin: false,
                })
                .collect(),
        })
        .collect();
    Panels { title: title.into(), rows: 2, cols: 3, size: (1200, 720), panels }
}

/// `feature_errors.png`: the six feature errors over time, each in its unit.
pub fn feature_errors(path: &Path, title: &str, steps: &[Step], names: [&str; 6], scale: [f64; 6], units: [&str; 6]) -> PlotResult {
    save(path, &feature_error_panels(title, &[("error".into(), BLUE, steps)], names, scale, units))
}

/// `estimates.png`: depth, beta and gamma, estimated against true.
pub fn estimates(path: &Path, title: &str, steps: &[Step]) -> PlotResult {
    let t: Vec<f64> = steps.iter().map(|s| s.t_s).collect();
    let get = |f: &dyn Fn(&Step) -> f64| steps.iter().map(f).collect::<Vec<f64>>();
    let pair = |name: &str, unit: &str, est: Vec<f64>, truth: Vec<f64>| Panel {
        title: format!("{name}: estimated and true"),
        y_desc: format!("{name} ({unit})"),
        t: vec![t.clone()],
        series: vec![
            Series { label: "estimated".into(), values: est, color: RED, thin: false },
            Series { label: "true".into(), values: truth, color: BLACK, thin: true },
        ],
    };
    let panels = vec![
        pair("centroid depth Z", "mm", get(&|s| s.z_est * 1e3), get(&|s| s.z_true * 1e3)),
        pair("beta", "deg", get(&|s| s.beta_est.to_degrees()), get(&|s| s.beta_true.to_degrees())),
        pair("gamma", "deg", get(&|s| s.gamma_est.to_degrees()), get(&|s| s.gamma_true.to_degrees())),
    ];
    save(path, &Panels { title: title.into(), rows: 1, cols: 3, size: (1200, 440), panels })
}

/// Camera paths in the world frame (the arm plants' b_T_c), one per run, with the straight
/// line from the first path's start to the desired position.
pub struct CameraPaths {
    pub title: String,
    /// Legend name, colour and positions (x, y, z), m.
    pub paths: Vec<(String, RGBColor, Vec<[f64; 3]>)>,
    /// The desired camera position, m.
    pub goal: [f64; 3],
}

impl CameraPaths {
    /// The positions of a run's camera, from each step's b_T_c.
    pub fn positions(steps: &[Step]) -> Vec<[f64; 3]> {
        steps
            .iter()
            .map(|s| {
                let p = s.b_t_c.translation.vector;
                [p.x, p.y, p.z]
            })
            .collect()
    }
}

impl Figure for CameraPaths {
    fn size(&self) -> (u32, u32) {
        (900, 800)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> PlotResult {
        let mut lo = self.goal;
        let mut hi = lo;
        for p in self.paths.iter().flat_map(|p| p.2.iter()) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let span = (0..3).map(|k| hi[k] - lo[k]).fold(1e-3, f64::max) * 0.55;
        let mid: Vec<f64> = (0..3).map(|k| (hi[k] + lo[k]) / 2.0).collect();
        let r = |k: usize| (mid[k] - span)..(mid[k] + span);
        let mut chart =
            ChartBuilder::on(root).caption(&self.title, (FAMILY, 18)).margin(30).build_cartesian_3d(r(0), r(2), r(1)).map_err(err)?;
        chart.with_projection(|mut p| {
            p.pitch = 0.5;
            p.yaw = 0.7;
            p.scale = 0.8;
            p.into_matrix()
        });
        let fmt = |v: &f64| format!("{v:.2}");
        chart
            .configure_axes()
            .label_style((FAMILY, 11))
            .x_labels(5)
            .y_labels(5)
            .z_labels(5)
            .x_formatter(&fmt)
            .y_formatter(&fmt)
            .z_formatter(&fmt)
            .draw()
            .map_err(err)?;
        // The chart's axes are (x, z, y) so that z is up. plotters draws no
        // axis names in 3D: each is written beyond the end of its axis.
        let to = |p: &[f64; 3]| (p[0], p[2], p[1]);
        let (a, b, c) = (r(0), r(2), r(1));
        let name = |s: &str, at: (f64, f64, f64)| Text::new(s.to_string(), at, (FAMILY, 14).into_font().color(&BLACK));
        chart
            .draw_series([
                name("x (m)", (a.end + 0.12 * span, b.start, c.start)),
                name("z (m)", (a.start, b.end + 0.12 * span, c.start)),
                name("y (m)", (a.start, b.start, c.end + 0.12 * span)),
            ])
            .map_err(err)?;
        for (label, color, pts) in &self.paths {
            let style = color.stroke_width(2);
            chart
                .draw_series(LineSeries::new(pts.iter().map(to), style))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
            if let Some(first) = pts.first() {
                chart.draw_series([Circle::new(to(first), 4, color.filled())]).map_err(err)?;
            }
        }
        if let Some(first) = self.paths.first().and_then(|p| p.2.first()) {
            let grey = BLACK.mix(0.6);
            chart
                .draw_series(LineSeries::new([to(first), to(&self.goal)], grey.stroke_width(1)))
                .map_err(err)?
                .label("straight line")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], grey));
        }
        chart
            .draw_series([Circle::new(to(&self.goal), 6, BLACK.filled())])
            .map_err(err)?
            .label("desired position")
            .legend(|(x, y)| Circle::new((x + 8, y), 4, BLACK.filled()));
        chart
            .configure_series_labels()
            .label_font((FAMILY, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)
    }
}

/// `camera_path.png`: the camera's path in the world frame, start, end and
/// desired position, with the straight line for comparison.
pub fn camera_path(path: &Path, title: &str, steps: &[Step], b_t_cd: &Isometry3<f64>) -> PlotResult {
    let g = b_t_cd.translation.vector;
    save(
        path,
        &CameraPaths {
            title: title.into(),
            paths: vec![("camera path".into(), BLUE, CameraPaths::positions(steps))],
            goal: [g.x, g.y, g.z],
        },
    )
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

/// `images.png`: camera images side by side under a title, each captioned.
pub fn side_by_side(path: &Path, title: &str, views: &[(String, RgbImage)]) -> PlotResult {
    register_font();
    let (head, cap, gap) = (34u32, 24u32, 8u32);
    let w = views.iter().map(|v| v.1.width()).sum::<u32>() + gap * (views.len() as u32 + 1);
    let h = head + cap + views.iter().map(|v| v.1.height()).max().unwrap_or(1) + gap;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = Glyphs(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
        let style = (FAMILY, 20).into_font().color(&BLACK).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
        root.draw_text(title, &style, (w as i32 / 2, 6)).map_err(err)?;
        let mut x0 = gap;
        for (caption, v) in views {
            root.draw_text(caption, &(FAMILY, 15).into_font().color(&BLACK), (x0 as i32, (head + 2) as i32)).map_err(err)?;
            root.draw(
                &plotters::element::BitMapElement::with_ref((x0 as i32, (head + cap) as i32), (v.width(), v.height()), v.as_raw())
                    .ok_or_else(|| PlotError::Draw("bad view buffer".into()))?,
            )
            .map_err(err)?;
            x0 += v.width() + gap;
        }
        root.present().map_err(err)?;
    }
    let img = RgbImage::from_raw(w, h, buf).ok_or_else(|| PlotError::Draw("bad image buffer".into()))?;
    img.save(path).map_err(err)
}

/// A heat map over a square grid with a diverging colour bar (blue
/// -scale, white 0, red +scale) that names its quantity.
pub struct Heatmap {
    pub title: String,
    /// Row-major values, `n` x `n`: row i at y = `axis[i]`, column j at x = `axis[j]`.
    pub values: Vec<f64>,
    pub axis: Vec<f64>,
    pub x_desc: String,
    pub y_desc: String,
    /// The colour bar's range is [-scale, scale].
    pub scale: f64,
    pub bar_desc: String,
}

/// Blue (-1), white (0), red (+1), linear in between; beyond +-1 the end colours.
pub fn diverging(v: f64) -> RGBColor {
    let v = if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
    let (r, g, b) = if v < 0.0 { (1.0 + v, 1.0 + v, 1.0) } else { (1.0, 1.0 - v, 1.0 - v) };
    RGBColor((r * 255.0).round() as u8, (g * 255.0).round() as u8, (b * 255.0).round() as u8)
}

impl Figure for Heatmap {
    fn size(&self) -> (u32, u32) {
        (820, 700)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> PlotResult {
        let n = self.axis.len();
        let root = root.titled(&self.title, (FAMILY, 18)).map_err(err)?;
        let (map_area, bar_area) = root.split_horizontally(680);
        let half = if n > 1 { (self.axis[1] - self.axis[0]) / 2.0 } else { 0.5 };
        let (lo, hi) = (self.axis[0] - half, self.axis[n - 1] + half);
        let mut chart = ChartBuilder::on(&map_area)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.x_desc.as_str())
            .y_desc(self.y_desc.as_str())
            .label_style((FAMILY, 11))
            .axis_desc_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        let s = if self.scale > 0.0 { self.scale } else { 1.0 };
        chart
            .draw_series(self.values.iter().enumerate().map(|(k, v)| {
                let (i, j) = (k / n, k % n);
                let (x, y) = (self.axis[j], self.axis[i]);
                Rectangle::new([(x - half, y - half), (x + half, y + half)], diverging(v / s).filled())
            }))
            .map_err(err)?;
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(10)
            .margin_bottom(50)
            .margin_right(10)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, -s..s)
            .map_err(err)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(self.bar_desc.as_str())
            .y_label_formatter(&|v| format!("{v:.3}"))
            .label_style((FAMILY, 11))
            .axis_desc_style((FAMILY, 13))
            .draw()
            .map_err(err)?;
        let k = 200;
        bar.draw_series((0..k).map(|i| {
            let (a, b) = (-s + 2.0 * s * i as f64 / k as f64, -s + 2.0 * s * (i + 1) as f64 / k as f64);
            Rectangle::new([(0.0, a), (1.0, b)], diverging((a + b) / (2.0 * s)).filled())
        }))
        .map_err(err)?;
        Ok(())
    }
}
