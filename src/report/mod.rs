//! What a run leaves for a person to open: the incremental log, the summary
//! and the plots of one run ([`run_to_dir`], [`plots`]), and the maps of a
//! sweep ([`maps`]).

pub mod maps;
pub mod mcap;
pub mod ros2;

pub mod figures;
pub mod plots;
pub mod text;

use moment_servo_core::moments::CentralMoments;
use moment_servo_core::servo::log::{CsvLog, Summary};
use moment_servo_core::servo::{Method, Plant, Servo, Step};
use moment_servo_core::source::ImageSource;
use nalgebra::Isometry3;
use std::path::{Path, PathBuf};

/// The files a run writes into its directory.
pub const FILES: [&str; 6] = ["log.csv", "summary.json", "feature_errors.png", "estimates.png", "camera_path.png", "images.png"];

/// Names, display scales and units of the six features of a method.
pub fn feature_axes(method: Method, px: f64, py: f64) -> ([&'static str; 6], [f64; 6], [&'static str; 6]) {
    let deg = 180.0 / std::f64::consts::PI;
    if method.tahri().is_some() {
        (["x_n", "y_n", "a_n", "c_i", "c_j", "alpha"], [1e3, 1e3, 1e3, 1.0, 1.0, deg], ["mm", "mm", "mm", "1", "1", "deg"])
    } else {
        (["x_g", "y_g", "a", "m_x", "m_y", "alpha"], [px, py, px * py, deg, deg, deg], ["px", "px", "px^2", "deg", "deg", "deg"])
    }
}

/// Runs `servo` on `plant` and writes everything into `out`. The log is
/// written row by row; the summary and plots once the run has ended. A
/// failure to write a plot is reported but loses nothing else.
pub fn run_to_dir(
    servo: &Servo,
    plant: &mut dyn Plant,
    scene: &str,
    cd_t_o: &Isometry3<f64>,
    images: Option<&dyn ImageSource>,
    out: &Path,
) -> std::io::Result<(Summary, Vec<String>)> {
    run_to_dir_with(servo, plant, scene, cd_t_o, images, out, Vec::new()).map(|(summary, warnings, _)| (summary, warnings))
}

/// The fixed part of a scene's MCAP: its camera, target, frames and robot,
/// and the method's feature names.
pub fn mcap_scene(scene: &moment_servo_workbench::scene::Scene, method: Method) -> mcap::McapScene<'_> {
    let (names, scale, units) = feature_axes(method, scene.camera.px, scene.camera.py);
    mcap::McapScene {
        cam: scene.camera,
        target: &scene.target,
        w_t_b: scene.w_t_b,
        w_t_o: scene.w_t_o,
        robot: Some(&scene.robot),
        feature_names: names,
        feature_units: units,
        feature_scale: scale,
    }
}

/// Where a run's record goes, in which form, and the frames it places
/// ([`mcap::McapScene`]).
pub struct McapOut<'a> {
    pub path: PathBuf,
    pub format: RecordFormat,
    pub scene: mcap::McapScene<'a>,
}

/// The forms a run's record takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordFormat {
    /// An MCAP file of JSON under Foxglove's JSON schemas ([`mcap`]).
    McapJson,
    /// An MCAP file of ROS 2 messages, CDR under `ros2msg` schemas ([`ros2`]).
    McapRos2,
    /// A rosbag2 folder: `metadata.yaml` and the MCAP of [`RecordFormat::McapRos2`].
    Rosbag2,
}

/// What takes a run's steps as they come: a record of the run (the MCAP,
/// the rosbag2 folder) or a live output (the ROS 2 node's topics).
pub trait StepSink {
    /// One step; `image` is the step's frame imaged at its pose where the
    /// source gives no segmented frame.
    fn step(
        &mut self,
        s: &Step,
        image: Option<&image::GrayImage>,
        segmented: Option<&moment_servo_core::source::SegmentedImage>,
    ) -> Result<(), String>;
    /// The end of the run: a line saying what was written.
    fn finish(self: Box<Self>) -> Result<String, String>;
}

/// Opens each record of `outs` as a [`StepSink`], creating the folder each
/// lies in.
pub fn open_records<'a>(outs: Vec<McapOut<'a>>) -> std::io::Result<Vec<Box<dyn StepSink + 'a>>> {
    let mut v: Vec<Box<dyn StepSink + 'a>> = Vec::new();
    for m in outs {
        if let Some(dir) = m.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        v.push(Box::new(Record::create(m).map_err(std::io::Error::other)?));
    }
    Ok(v)
}

/// A record being written, one step at a time, and its path.
struct Record<'a>(RecordKind<'a>, PathBuf);

enum RecordKind<'a> {
    Json(mcap::McapLog<'a>),
    Ros2(ros2::Ros2Log<'a>),
}

impl<'a> Record<'a> {
    fn create(m: McapOut<'a>) -> Result<Self, String> {
        let path = m.path.clone();
        let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let r = match m.format {
            RecordFormat::McapJson => RecordKind::Json(mcap::McapLog::create(&m.path, m.scene).map_err(|e| err(&e))?),
            RecordFormat::McapRos2 => {
                RecordKind::Ros2(ros2::Ros2Log::new(crate::ros2::bag::BagWriter::create_mcap(&m.path).map_err(|e| err(&e))?, m.scene))
            }
            RecordFormat::Rosbag2 => {
                RecordKind::Ros2(ros2::Ros2Log::new(crate::ros2::bag::BagWriter::create_rosbag(&m.path).map_err(|e| err(&e))?, m.scene))
            }
        };
        Ok(Record(r, m.path))
    }
}

impl StepSink for Record<'_> {
    fn step(
        &mut self,
        s: &Step,
        img: Option<&image::GrayImage>,
        seg: Option<&moment_servo_core::source::SegmentedImage>,
    ) -> Result<(), String> {
        let r = match &mut self.0 {
            RecordKind::Json(m) => m.step(s, img, seg).map_err(|e| e.to_string()),
            RecordKind::Ros2(m) => m.step(s, img, seg).map_err(|e| e.to_string()),
        };
        r.map_err(|e| format!("{}: {e}", self.1.display()))
    }

    /// Closes the record; a line saying what it holds.
    fn finish(self: Box<Self>) -> Result<String, String> {
        let Record(kind, path) = *self;
        let bytes = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
        let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        match kind {
            RecordKind::Json(m) => {
                let stats = m.finish().map_err(|e| err(&e))?;
                Ok(format!("mcap: {} ({} steps, {} messages, {:.1} MB)", path.display(), stats.steps, stats.messages, bytes(&path)))
            }
            RecordKind::Ros2(m) => {
                let stats = m.finish().map_err(|e| err(&e))?;
                Ok(format!(
                    "ros2: {} ({} topics, {} messages, {:.1} MB)",
                    stats.path.display(),
                    stats.topics.len(),
                    stats.messages,
                    bytes(&stats.path)
                ))
            }
        }
    }
}

/// [`run_to_dir`], and each step to `sinks` too (the run's records,
/// [`open_records`]): each step's camera image the frame the source
/// segmented, or rendered by `images` at the step's true pose. Returns the
/// steps as well, for figures over several runs.
pub fn run_to_dir_with(
    servo: &Servo,
    plant: &mut dyn Plant,
    scene: &str,
    cd_t_o: &Isometry3<f64>,
    images: Option<&dyn ImageSource>,
    out: &Path,
    mut sinks: Vec<Box<dyn StepSink + '_>>,
) -> std::io::Result<(Summary, Vec<String>, Vec<Step>)> {
    std::fs::create_dir_all(out)?;
    // The arm plants' b_T_c is the camera in the world.
    let w_t_o = plant.b_t_c() * plant.c_t_o();
    let mut record_err: Option<String> = None;
    let n_joints = plant.joints().map_or(0, |(q, _)| q.len());
    let mut log = CsvLog::create(&out.join("log.csv"), n_joints)?;
    let c_t_o_start = plant.c_t_o();
    // A source that segments frames: the desired view's frame (imaged when
    // the loop was set up), the first step's and the last step's.
    let seg_desired = servo.source.last_segmented();
    let mut seg_initial = None;
    let mut steps: Vec<Step> = Vec::new();
    let mut norms = Vec::new();
    let mut write_err: Option<std::io::Error> = None;
    let outcome = servo.run(plant, |s| {
        if write_err.is_none()
            && let Err(e) = log.write(s)
        {
            write_err = Some(e);
        }
        norms.push(servo.scaled(&s.e).norm());
        if steps.is_empty() {
            seg_initial = servo.source.last_segmented();
        }
        if !sinks.is_empty() && record_err.is_none() {
            let c_t_o = s.b_t_c.inverse() * w_t_o;
            // A source that segments frames gives the frame it segmented;
            // another is imaged at the step's pose.
            let seg = servo.source.last_segmented();
            let img = if seg.is_some() { None } else { images.and_then(|r| r.image(servo.target, &c_t_o).ok()) };
            for r in &mut sinks {
                if let Err(e) = r.step(s, img.as_ref(), seg.as_ref()) {
                    record_err = Some(e);
                }
            }
        }
        steps.push(s.clone());
    });
    let c_t_o_end = plant.c_t_o();
    let summary = Summary::new(servo.config.method, scene, &outcome, &steps, &c_t_o_end, cd_t_o, &norms);
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&summary).map_err(std::io::Error::other)?)?;
    if let Some(e) = write_err {
        return Err(e);
    }
    let mut warnings = Vec::new();
    if let Some(e) = record_err {
        return Err(std::io::Error::other(e));
    }
    for r in sinks {
        eprintln!("{}", r.finish().map_err(std::io::Error::other)?);
    }
    let cam = *servo.source.intrinsics();
    let (names, scale, units) = feature_axes(servo.config.method, cam.px, cam.py);
    let p = |f: &str| -> PathBuf { out.join(f) };
    let m = servo.config.method.name();
    let title = |what: &str| format!("{scene}, {m}: {what}");
    if let Err(e) = plots::feature_errors(&p("feature_errors.png"), &title("feature errors s - s*"), &steps, names, scale, units) {
        warnings.push(format!("feature_errors.png: {e}"));
    }
    if let Err(e) = plots::estimates(&p("estimates.png"), &title("estimates and truth"), &steps) {
        warnings.push(format!("estimates.png: {e}"));
    }
    if let Some(last) = steps.last() {
        let b_t_cd = last.b_t_c * (c_t_o_end * cd_t_o.inverse());
        if let Err(e) = plots::camera_path(&p("camera_path.png"), &title("camera path in the world frame"), &steps, &b_t_cd) {
            warnings.push(format!("camera_path.png: {e}"));
        }
    }
    let seg_final = servo.source.last_segmented();
    if let (Some(i), Some(d), Some(f)) = (seg_initial, seg_desired, seg_final) {
        let mut views = Vec::new();
        for (caption, pose, g) in [("initial", c_t_o_start, i), ("desired", *cd_t_o, d), ("final", c_t_o_end, f)] {
            let mut img = plots::annotate(&g.image, servo.target, &cam, &pose, g.centroid_px.map(|[u, v]| (u, v)));
            for [u, v] in &g.outline_px {
                img.put_pixel(*u as u32, *v as u32, image::Rgb([60, 120, 255]));
            }
            views.push((caption.to_string(), img));
        }
        let what = format!(
            "the frames the servo segmented ({} x {} px; outline projected red, segmented blue, segmented centroid green)",
            cam.width, cam.height
        );
        if let Err(e) = plots::side_by_side(&p("images.png"), &title(&what), &views) {
            warnings.push(format!("images.png: {e}"));
        }
    } else if let Some(r) = images {
        let mut views = Vec::new();
        for (caption, pose) in [("initial", c_t_o_start), ("desired", *cd_t_o), ("final", c_t_o_end)] {
            match r.image(servo.target, &pose) {
                Ok(img) => {
                    let g = r
                        .moments(servo.target, &pose, 1)
                        .ok()
                        .and_then(|m| CentralMoments::from_raw(&m).ok())
                        .map(|mu| (cam.u0 + cam.px * mu.xg(), cam.v0 + cam.py * mu.yg()));
                    views.push((caption.to_string(), plots::annotate(&img, servo.target, &cam, &pose, g)));
                }
                Err(e) => {
                    warnings.push(format!("images.png: a view could not be rendered: {e}"));
                    views.push((caption.to_string(), image::RgbImage::new(cam.width, cam.height)));
                }
            }
        }
        let what = format!("camera images ({} x {} px; outline red, image centroid green)", cam.width, cam.height);
        if let Err(e) = plots::side_by_side(&p("images.png"), &title(&what), &views) {
            warnings.push(format!("images.png: {e}"));
        }
    }
    Ok((summary, warnings, steps))
}
