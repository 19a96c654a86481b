//! A run as an MCAP file (the container of ROS 2 bags, read by Foxglove and
//! other robotics viewers), written with the `mcap` crate in LZ4-compressed
//! chunks. Every message is JSON on a channel whose schema is a JSON Schema
//! (`jsonschema` encoding): the Foxglove schemas by their names, so a viewer
//! shows the camera, its calibration, the frame tree and the annotations
//! without configuration, and the project's own for the servo's numbers.
//! Byte fields are base64, as Foxglove's JSON encoding has them.
//!
//! Channels, each message stamped with the step's simulated time t
//! (log_time = publish_time = round(t * 1e9) ns):
//!
//! | topic | schema | per step |
//! |---|---|---|
//! | `/camera/image` | `foxglove.RawImage` (mono8) | 1 |
//! | `/camera/calibration` | `foxglove.CameraCalibration` | 1 |
//! | `/camera/annotations` | `foxglove.ImageAnnotations` | 1 |
//! | `/tf` | `foxglove.FrameTransform` | one per frame |
//! | `/joint_states` | `moment_servo.JointState` | 1 (arm plants) |
//! | `/servo/features` | `moment_servo.Features` | 1 |
//! | `/servo/error` | `moment_servo.FeatureError` | 1 |
//! | `/servo/twist` | `moment_servo.Twist` | 1 |
//! | `/servo/estimate` | `moment_servo.Estimate` | 1 |
//! | `/servo/truth` | `moment_servo.Estimate` | 1 |
//!
//! Frames: `world` (the table), the URDF's links from its root (`base_link`,
//! placed in `world` by the scene), `camera` (the optical frame: x right,
//! y down, z forward) and `target` (the object frame o, in `world`).

use base64::Engine;
use image::GrayImage;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_core::robot::Robot;
use moment_servo_core::servo::Step;
use moment_servo_core::source::SegmentedImage;
use moment_servo_core::target::{Target, project_polygon};
use nalgebra::{DVector, Isometry3};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// What stays fixed over a run: the camera, the target and the frames the
/// scene places.
#[derive(Clone)]
pub struct McapScene<'a> {
    pub cam: Intrinsics,
    pub target: &'a Target,
    /// The robot base and the target in the world.
    pub w_t_b: Isometry3<f64>,
    pub w_t_o: Isometry3<f64>,
    /// The arm's kinematics, for the link frames (`None`: a free camera).
    pub robot: Option<&'a Robot>,
    /// The six features' names and units, as the log and the plots use them.
    pub feature_names: [&'static str; 6],
    pub feature_units: [&'static str; 6],
    /// Scale from the loop's units to `feature_units`.
    pub feature_scale: [f64; 6],
}

impl McapScene<'_> {
    /// The arm's root link ("base_link" for a free camera).
    pub fn root_link(&self) -> String {
        self.robot.map_or_else(|| "base_link".to_string(), |r| r.model.links[r.model.topological[0]].name.clone())
    }

    /// The frame tree at step `s`, as (parent, child, parent_T_child):
    /// world -> the root link (w_T_b) and world -> target (w_T_o), then
    /// every link from its joint's parent at the step's joints,
    /// parent_T_link = (b_T_parent)^-1 b_T_link; without joints, world ->
    /// camera.
    pub fn frame_tree(&self, s: &Step) -> Vec<(String, String, Isometry3<f64>)> {
        let mut tree = vec![("world".to_string(), self.root_link(), self.w_t_b), ("world".to_string(), "target".to_string(), self.w_t_o)];
        match (self.robot, &s.joints) {
            (Some(robot), Some((q, _))) if q.len() == robot.dof() => {
                let m = &robot.model;
                let poses = robot.link_poses(&DVector::from_column_slice(q));
                for (l, link) in m.links.iter().enumerate() {
                    if let Some(j) = link.parent_joint {
                        let parent = m.joints[j].parent;
                        tree.push((m.links[parent].name.clone(), link.name.clone(), poses[parent].inverse() * poses[l]));
                    }
                }
            }
            _ => tree.push(("world".to_string(), "camera".to_string(), s.b_t_c)),
        }
        tree
    }
}

/// Counts of what was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct McapStats {
    pub steps: u64,
    pub messages: u64,
}

/// An MCAP file being written, one [`McapLog::step`] per servo step.
pub struct McapLog<'a> {
    w: mcap::Writer<BufWriter<File>>,
    scene: McapScene<'a>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    stats: McapStats,
}

/// Errors of writing MCAP.
#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    #[error("cannot create {path}: {source}")]
    Create { path: String, source: std::io::Error },
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("encoding a message: {0}")]
    Json(#[from] serde_json::Error),
}

/// ROS-style time {sec, nsec} of t seconds (t >= 0).
fn stamp(t_s: f64) -> Value {
    let ns = nanos(t_s);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// round(t * 1e9), clamped at 0.
fn nanos(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

fn time_schema() -> Value {
    json!({ "type": "object", "properties": { "sec": { "type": "integer", "minimum": 0 }, "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } } })
}

fn numbers() -> Value {
    json!({ "type": "array", "items": { "type": "number" } })
}

fn object(title: &str, properties: Value) -> Value {
    json!({ "title": title, "type": "object", "properties": properties })
}

fn xyz() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } })
}

fn color() -> Value {
    json!({ "type": "object", "properties": { "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" }, "a": { "type": "number" } } })
}

fn point2() -> Value {
    json!({ "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" } } })
}

/// The channels: topic, schema name and JSON Schema. The Foxglove schemas
/// list the fields of the Foxglove message reference of the same name.
fn channel_specs() -> Vec<(&'static str, &'static str, Value)> {
    let t = time_schema();
    vec![
        (
            "/camera/image",
            "foxglove.RawImage",
            object(
                "foxglove.RawImage",
                json!({
                    "timestamp": t, "frame_id": { "type": "string" },
                    "width": { "type": "integer" }, "height": { "type": "integer" },
                    "encoding": { "type": "string" }, "step": { "type": "integer" },
                    "data": { "type": "string", "contentEncoding": "base64" }
                }),
            ),
        ),
        (
            "/camera/calibration",
            "foxglove.CameraCalibration",
            object(
                "foxglove.CameraCalibration",
                json!({
                    "timestamp": t, "frame_id": { "type": "string" },
                    "width": { "type": "integer" }, "height": { "type": "integer" },
                    "distortion_model": { "type": "string" },
                    "D": numbers(), "K": numbers(), "R": numbers(), "P": numbers()
                }),
            ),
        ),
        (
            "/camera/annotations",
            "foxglove.ImageAnnotations",
            object(
                "foxglove.ImageAnnotations",
                json!({
                    "circles": { "type": "array", "items": object("foxglove.CircleAnnotation", json!({
                        "timestamp": t, "position": point2(), "diameter": { "type": "number" },
                        "thickness": { "type": "number" }, "fill_color": color(), "outline_color": color()
                    })) },
                    "points": { "type": "array", "items": object("foxglove.PointsAnnotation", json!({
                        "timestamp": t, "type": { "type": "integer", "description": "0 unknown, 1 points, 2 line loop, 3 line strip, 4 line list" },
                        "points": { "type": "array", "items": point2() }, "outline_color": color(),
                        "outline_colors": { "type": "array", "items": color() }, "fill_color": color(), "thickness": { "type": "number" }
                    })) },
                    "texts": { "type": "array", "items": object("foxglove.TextAnnotation", json!({
                        "timestamp": t, "position": point2(), "text": { "type": "string" }, "font_size": { "type": "number" },
                        "text_color": color(), "background_color": color()
                    })) }
                }),
            ),
        ),
        (
            "/tf",
            "foxglove.FrameTransform",
            object(
                "foxglove.FrameTransform",
                json!({
                    "timestamp": t, "parent_frame_id": { "type": "string" }, "child_frame_id": { "type": "string" },
                    "translation": xyz(),
                    "rotation": { "type": "object", "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" } } }
                }),
            ),
        ),
        (
            "/joint_states",
            "moment_servo.JointState",
            object(
                "moment_servo.JointState",
                json!({ "timestamp": t, "name": { "type": "array", "items": { "type": "string" } }, "position_rad": numbers(), "velocity_rad_s": numbers() }),
            ),
        ),
        (
            "/servo/features",
            "moment_servo.Features",
            object(
                "moment_servo.Features",
                json!({ "timestamp": t, "names": { "type": "array", "items": { "type": "string" } }, "units": { "type": "array", "items": { "type": "string" } },
                        "s": numbers(), "s_star": numbers() }),
            ),
        ),
        (
            "/servo/error",
            "moment_servo.FeatureError",
            object(
                "moment_servo.FeatureError",
                json!({ "timestamp": t, "names": { "type": "array", "items": { "type": "string" } }, "units": { "type": "array", "items": { "type": "string" } },
                        "e": numbers() }),
            ),
        ),
        (
            "/servo/twist",
            "moment_servo.Twist",
            object(
                "moment_servo.Twist",
                json!({ "timestamp": t, "frame_id": { "type": "string" }, "linear_m_s": xyz(), "angular_rad_s": xyz() }),
            ),
        ),
        (
            "/servo/estimate",
            "moment_servo.Estimate",
            object(
                "moment_servo.Estimate",
                json!({ "timestamp": t, "beta_deg": { "type": "number" }, "gamma_deg": { "type": "number" }, "depth_m": { "type": "number" },
                        "plane": { "type": "object", "description": "1/Z = A x + B y + C", "properties": { "A": { "type": "number" }, "B": { "type": "number" }, "C": { "type": "number" } } } }),
            ),
        ),
        ("/servo/truth", "moment_servo.Estimate", Value::Null),
    ]
}

fn transform(t: &Value, parent: &str, child: &str, p: &Isometry3<f64>) -> Value {
    let (v, q) = (p.translation.vector, p.rotation);
    json!({
        "timestamp": t, "parent_frame_id": parent, "child_frame_id": child,
        "translation": { "x": v.x, "y": v.y, "z": v.z },
        "rotation": { "x": q.i, "y": q.j, "z": q.k, "w": q.w }
    })
}

impl<'a> McapLog<'a> {
    /// Creates the file and writes its schemas and channels.
    pub fn create(path: &Path, scene: McapScene<'a>) -> Result<Self, McapLogError> {
        let file = File::create(path).map_err(|source| McapLogError::Create { path: path.display().to_string(), source })?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("")
            .library(concat!("moment-servo ", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(BufWriter::new(file))?;
        let mut channels = BTreeMap::new();
        let mut last_schema = None;
        for (topic, name, schema) in channel_specs() {
            // A Null schema reuses the one before (truth and estimate share a schema).
            let id = match schema {
                Value::Null => last_schema.expect("the first channel has its schema"),
                s => w.add_schema(name, "jsonschema", &serde_json::to_vec(&s)?)?,
            };
            last_schema = Some(id);
            channels.insert(topic, w.add_channel(id, topic, "json", &BTreeMap::new())?);
        }
        Ok(Self { w, scene, channels, sequence: 0, stats: McapStats { steps: 0, messages: 0 } })
    }

    fn put(&mut self, topic: &str, t_s: f64, msg: &Value) -> Result<(), McapLogError> {
        let ch = self.channels[topic];
        let ns = nanos(t_s);
        let header = mcap::records::MessageHeader { channel_id: ch, sequence: self.sequence, log_time: ns, publish_time: ns };
        self.w.write_to_known_channel(&header, &serde_json::to_vec(msg)?)?;
        self.stats.messages += 1;
        Ok(())
    }

    /// Writes one step: the camera image (when given: the frame the servo
    /// segmented where `segmented` is given, else one rendered at the step's
    /// pose), calibration, annotations, frames, joints and the servo's
    /// numbers.
    pub fn step(&mut self, s: &Step, image: Option<&GrayImage>, segmented: Option<&SegmentedImage>) -> Result<(), McapLogError> {
        let image = segmented.map(|g| &g.image).or(image);
        let t = stamp(s.t_s);
        let cam = self.scene.cam;
        // The arm plants report the camera's pose in the world as b_T_c.
        let c_t_o = s.b_t_c.inverse() * self.scene.w_t_o;
        if let Some(img) = image {
            let data = base64::engine::general_purpose::STANDARD.encode(img.as_raw());
            let msg = json!({ "timestamp": t, "frame_id": "camera", "width": img.width(), "height": img.height(),
                              "encoding": "mono8", "step": img.width(), "data": data });
            self.put("/camera/image", s.t_s, &msg)?;
        }
        let k = [cam.px, 0.0, cam.u0, 0.0, cam.py, cam.v0, 0.0, 0.0, 1.0];
        let p = [cam.px, 0.0, cam.u0, 0.0, 0.0, cam.py, cam.v0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let calib = json!({ "timestamp": t, "frame_id": "camera", "width": cam.width, "height": cam.height,
                            "distortion_model": "plumb_bob", "D": [0.0, 0.0, 0.0, 0.0, 0.0], "K": k,
                            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "P": p });
        self.put("/camera/calibration", s.t_s, &calib)?;
        self.put("/camera/annotations", s.t_s, &self.annotations(&t, &c_t_o, segmented))?;

        // The frame tree: world -> root link -> ... -> camera, world -> target.
        let frames: Vec<Value> = self.scene.frame_tree(s).iter().map(|(p, c, x)| transform(&t, p, c, x)).collect();
        for f in &frames {
            self.put("/tf", s.t_s, f)?;
        }
        if let (Some(robot), Some((q, qd))) = (self.scene.robot, &s.joints) {
            let msg = json!({ "timestamp": t, "name": robot.joint_names(), "position_rad": q, "velocity_rad_s": qd });
            self.put("/joint_states", s.t_s, &msg)?;
        }
        let sc = self.scene.feature_scale;
        let scaled = |v: &nalgebra::Vector6<f64>| (0..6).map(|k| v[k] * sc[k]).collect::<Vec<f64>>();
        let (names, units) = (self.scene.feature_names, self.scene.feature_units);
        self.put(
            "/servo/features",
            s.t_s,
            &json!({ "timestamp": t, "names": names, "units": units, "s": scaled(&s.s), "s_star": scaled(&s.s_star) }),
        )?;
        self.put("/servo/error", s.t_s, &json!({ "timestamp": t, "names": names, "units": units, "e": scaled(&s.e) }))?;
        let u = s.u;
        self.put(
            "/servo/twist",
            s.t_s,
            &json!({ "timestamp": t, "frame_id": "camera", "linear_m_s": { "x": u[0], "y": u[1], "z": u[2] }, "angular_rad_s": { "x": u[3], "y": u[4], "z": u[5] } }),
        )?;
        let est = |beta: f64, gamma: f64, z: f64, pl: &moment_servo_core::plane::Plane| json!({ "timestamp": t, "beta_deg": beta.to_degrees(), "gamma_deg": gamma.to_degrees(), "depth_m": z, "plane": { "A": pl.a, "B": pl.b, "C": pl.c } });
        self.put("/servo/estimate", s.t_s, &est(s.beta_est, s.gamma_est, s.z_est, &s.plane_est))?;
        self.put("/servo/truth", s.t_s, &est(s.beta_true, s.gamma_true, s.z_true, &s.plane_true))?;
        self.sequence = self.sequence.wrapping_add(1);
        self.stats.steps += 1;
        Ok(())
    }

    /// The target's projected outline (a red line loop) and the centroid of
    /// its exact image (a green circle), in pixels; for a segmented frame
    /// also the region's boundary pixels (blue points), its centroid (a blue
    /// circle) and the window read out (a grey line loop).
    fn annotations(&self, t: &Value, c_t_o: &Isometry3<f64>, segmented: Option<&SegmentedImage>) -> Value {
        let cam = self.scene.cam;
        let red = json!({ "r": 0.9, "g": 0.15, "b": 0.15, "a": 1.0 });
        let green = json!({ "r": 0.15, "g": 0.85, "b": 0.15, "a": 1.0 });
        let none = json!({ "r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0 });
        let mut points = Vec::new();
        let mut circles = Vec::new();
        if let Some(outline) = self.scene.target.polygon()
            && let Ok(poly) = project_polygon(c_t_o, outline)
        {
            let px: Vec<Value> = poly
                .iter()
                .map(|p| {
                    let q = cam.to_pixel(*p);
                    json!({ "x": q.u + 0.5, "y": q.v + 0.5 })
                })
                .collect();
            points.push(json!({ "timestamp": t, "type": 2, "points": px, "outline_color": red, "outline_colors": [], "fill_color": none, "thickness": 1.5 }));
            if let Some(mu) = Moments::from_polygon(&poly, 1).ok().and_then(|m| CentralMoments::from_raw(&m).ok()) {
                let (u, v) = (cam.u0 + cam.px * mu.xg() + 0.5, cam.v0 + cam.py * mu.yg() + 0.5);
                circles.push(json!({ "timestamp": t, "position": { "x": u, "y": v }, "diameter": 8.0, "thickness": 2.0, "fill_color": none, "outline_color": green }));
            }
        }
        if let Some(g) = segmented {
            let blue = json!({ "r": 0.2, "g": 0.45, "b": 1.0, "a": 1.0 });
            let grey = json!({ "r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0 });
            let px: Vec<Value> = g.outline_px.iter().map(|p| json!({ "x": p[0] + 0.5, "y": p[1] + 0.5 })).collect();
            points.push(json!({ "timestamp": t, "type": 1, "points": px, "outline_color": blue, "outline_colors": [], "fill_color": none, "thickness": 1.0 }));
            let [x0, y0, w, h] = g.window.map(f64::from);
            let corners: Vec<Value> =
                [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)].iter().map(|(x, y)| json!({ "x": x, "y": y })).collect();
            points.push(json!({ "timestamp": t, "type": 2, "points": corners, "outline_color": grey, "outline_colors": [], "fill_color": none, "thickness": 1.0 }));
            if let Some([u, v]) = g.centroid_px {
                circles.push(json!({ "timestamp": t, "position": { "x": u + 0.5, "y": v + 0.5 }, "diameter": 8.0, "thickness": 2.0, "fill_color": none, "outline_color": blue }));
            }
        }
        json!({ "circles": circles, "points": points, "texts": [] })
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<McapStats, McapLogError> {
        self.w.finish()?;
        Ok(self.stats)
    }
}
