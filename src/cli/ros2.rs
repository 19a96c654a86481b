//! `moment-servo ros2`: the servo as a ROS 2 node (cargo feature `ros2`):
//! a camera driver's image and `CameraInfo` and `/joint_states` in, the
//! command out to a velocity `forward_command_controller` (joint
//! velocities) or MoveIt Servo (the camera's twist), and the servo's
//! features, errors, estimate, tf and annotated image out (docs/guides/ros2.md).
//! The log, summary and plots of the run go to `--out` as `run` writes them.

use super::args::{ImagingArgs, MethodArgs, SceneArgs};
use anyhow::Result;
use std::net::IpAddr;
use std::path::PathBuf;

/// The DDS side shared by the node and `serve-sim --ros2`.
#[derive(clap::Args, Clone, Debug)]
pub struct DdsArgs {
    /// The ROS domain ID (as `ROS_DOMAIN_ID`).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=232))]
    pub domain_id: u16,
    /// The interfaces DDS may use, by address (repeatable). The default keeps
    /// every participant on loopback; a real cell names its robot network's
    /// address here.
    #[arg(long = "interface", value_name = "IP", default_values_t = [IpAddr::from([127, 0, 0, 1])])]
    pub interfaces: Vec<IpAddr>,
}

/// Topic names, shared by the node and `serve-sim --ros2`.
#[derive(clap::Args, Clone, Debug)]
pub struct TopicArgs {
    /// The camera's image (sensor_msgs/Image, mono8 or mono16; sensor-data QoS).
    #[arg(long, default_value = "/camera/image_raw")]
    pub image_topic: String,
    /// The camera's calibration (sensor_msgs/CameraInfo: K, D plumb_bob, size).
    #[arg(long, default_value = "/camera/camera_info")]
    pub camera_info_topic: String,
    /// The arm's joint states (sensor_msgs/JointState, read by joint name).
    #[arg(long, default_value = "/joint_states")]
    pub joint_states_topic: String,
    /// Joint velocities (std_msgs/Float64MultiArray, the robot model's joint
    /// order, rad/s; reliable QoS): a velocity forward_command_controller's topic.
    #[arg(long, default_value = "/forward_velocity_controller/commands")]
    pub joint_command_topic: String,
    /// The image topic's QoS: `sensor-data` (best effort, keep last 5, as camera
    /// drivers publish) or `reliable` (keep last 10); both ends must agree.
    #[arg(long, value_enum, default_value = "sensor-data")]
    pub image_qos: ImageQos,
}

/// The image topic's QoS (the CLI's names; `crate::ros2::dds::ImageQos` with feature `ros2`).
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum ImageQos {
    SensorData,
    Reliable,
}

#[derive(clap::Args)]
#[command(mut_arg("scene", |a| a.help("The scene: a TOML file, or a shipped task by name (task1..task4): the target, the desired view, the robot model and its limits")))]
#[command(mut_arg("renderer", |a| a.help("How the desired view is imaged (the scene's model)")))]
#[command(mut_arg("ideal_camera", |a| a.help("Segment with Otsu's defaults and the CameraInfo's distortion, not the scene's camera model (a camera the scene does not describe)")))]
pub struct Args {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub method: MethodArgs,
    /// Output directory: log.csv, summary.json and the plots, as `run` writes them.
    #[arg(long, default_value = "out/ros2")]
    pub out: PathBuf,
    #[command(flatten)]
    pub imaging: ImagingArgs,
    #[command(flatten)]
    pub dds: DdsArgs,
    #[command(flatten)]
    pub topics: TopicArgs,
    /// What the command is: `joint-velocity` (Float64MultiArray on
    /// --joint-command-topic) or `twist` (TwistStamped in the camera frame on
    /// --twist-command-topic, for MoveIt Servo).
    #[arg(long, value_enum, default_value = "joint-velocity")]
    pub command: Command,
    /// The camera twist command (geometry_msgs/TwistStamped; reliable QoS).
    #[arg(long, default_value = "/servo_node/delta_twist_cmds")]
    pub twist_command_topic: String,
    /// The prefix of the servo's own topics: features, error, estimate,
    /// truth, twist, image_annotated.
    #[arg(long, default_value = "/servo")]
    pub output_prefix: String,
    /// The camera's optical frame (the twist's and tf's frame); default: the
    /// CameraInfo's frame_id, else `camera`.
    #[arg(long)]
    pub camera_frame: Option<String>,
    /// Zero velocity when no image has come for this long, ms.
    #[arg(long, default_value_t = 200)]
    pub image_timeout_ms: u64,
    /// Zero velocity when /joint_states has been silent this long, ms.
    #[arg(long, default_value_t = 200)]
    pub joint_timeout_ms: u64,
    /// How long to wait for the first CameraInfo and joint state, s.
    #[arg(long, default_value_t = 10.0)]
    pub startup_timeout_s: f64,
    /// A safe stop when a frame is older than this as its command leaves (received to published), ms.
    #[arg(long, default_value_t = 250.0)]
    pub max_latency_ms: f64,
    /// Stop (not converged) after this long, s; default: the scene's limit.
    #[arg(long, value_name = "S")]
    pub max_time_s: Option<f64>,
    /// Also record the run as a rosbag2 folder (as `run --rosbag`).
    #[arg(long, value_name = "DIR")]
    pub rosbag: Option<PathBuf>,
    /// Servo from a taught folder (what `moment-servo teach` wrote) instead
    /// of a scene: its outline, s*, Z_d, network and calibration, on the arm
    /// --robot names; the log's truth columns stay empty.
    #[arg(long, value_name = "DIR", conflicts_with = "rosbag")]
    pub taught: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum Command {
    JointVelocity,
    Twist,
}

#[cfg(not(feature = "ros2"))]
pub fn run(_: Args) -> Result<()> {
    anyhow::bail!("this build has no ROS 2 node: build with `cargo build --release --features ros2`")
}

#[cfg(feature = "ros2")]
pub use node::{intrinsics_of, run};

#[cfg(feature = "ros2")]
mod node {
    use super::*;
    use crate::report::{McapOut, RecordFormat, StepSink, mcap_scene, open_records, run_to_dir_with};
    use crate::ros2::dds::{self, Network};
    use crate::ros2::msg::{CameraInfo, Float64MultiArray, Image, JointState, TfMessage, TwistStamped};
    use crate::ros2::node::{CommandKind, CommandOut, Counters, Outputs, RosArm, RosCamera, spawn_watchdog};
    use anyhow::{Context, bail};
    use moment_servo_arm::arm_plant::ArmPlant;
    use moment_servo_arm::frame_source::FrameSource;
    use moment_servo_core::camera::Intrinsics;
    use moment_servo_core::servo::{Servo, TiltEstimator};
    use moment_servo_vision::lens::Distortion;
    use moment_servo_vision::sensor::CameraModel;
    use moment_servo_workbench::resolve;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};

    /// What the node servos on: a scene's model, or a taught folder.
    enum Known {
        Model(Box<moment_servo_workbench::scene::Scene>),
        Taught(Box<super::super::taught::Taught>),
    }

    /// The zero command at the end of a run, published this many times,
    /// this far apart, before the node goes (300 ms of linger).
    const ZERO_LINGER_REPEATS: usize = 6;
    const ZERO_LINGER_PERIOD: Duration = Duration::from_millis(50);

    /// Intrinsics and distortion of a CameraInfo: px = K[0], py = K[4],
    /// u0 = K[2], v0 = K[5]; D as plumb_bob (k1 k2 p1 p2 k3), none when empty.
    pub fn intrinsics_of(ci: &CameraInfo) -> Result<(Intrinsics, Distortion)> {
        let k = &ci.k;
        if !(k[0] > 0.0 && k[4] > 0.0 && k.iter().all(|v| v.is_finite()) && ci.width > 0 && ci.height > 0) {
            bail!("CameraInfo: K = {k:?} at {} x {}: no pinhole camera", ci.width, ci.height);
        }
        let d = match ci.d.as_slice() {
            [] => Distortion::NONE,
            d if matches!(ci.distortion_model.as_str(), "plumb_bob" | "rational_polynomial") => {
                Distortion::from_opencv(d).with_context(|| format!("CameraInfo: D = {d:?}"))?
            }
            _ => bail!("CameraInfo: distortion model `{}` (the node reads plumb_bob)", ci.distortion_model),
        };
        Ok((Intrinsics { width: ci.width, height: ci.height, px: k[0], py: k[4], u0: k[2], v0: k[5] }, d))
    }

    /// The QoS profile of the CLI's image QoS.
    fn image_qos(q: ImageQos) -> ros2_client::QosProfile {
        match q {
            ImageQos::SensorData => dds::ImageQos::SensorData.profile(),
            ImageQos::Reliable => dds::ImageQos::Reliable.profile(),
        }
    }

    /// The first message of `sub` within `timeout`, polling every [`crate::ros2::node::POLL`].
    fn first<M: for<'de> serde::Deserialize<'de> + 'static>(
        sub: &ros2_client::dds::Subscription<M>,
        timeout: Duration,
        what: &str,
        stop: &AtomicBool,
    ) -> Result<M> {
        let start = Instant::now();
        while start.elapsed() < timeout && !stop.load(Ordering::SeqCst) {
            if let Some((m, _)) = sub.take().map_err(|e| anyhow::anyhow!("reading {what}: {e:?}"))? {
                return Ok(m);
            }
            std::thread::sleep(crate::ros2::node::POLL);
        }
        bail!("no {what} within {:.1} s", timeout.as_secs_f64())
    }

    fn ms_stats(mut v: Vec<f64>) -> Option<(f64, f64, f64)> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |p: usize| v[(v.len() - 1) * p / 100];
        Some((at(50), at(99), v[v.len() - 1]))
    }

    pub fn run(args: Args) -> Result<()> {
        super::super::args::out_dir(&args.out, "--out")?;
        if let Some(p) = &args.rosbag {
            super::super::args::out_new_dir(p, "--rosbag")?;
        }
        let method = args.method.method;
        // What the servo knows of the cell: a scene's model, or what was taught.
        let known = match &args.taught {
            Some(dir) => {
                let robot = args.scene.robot.robot.as_deref().context("--taught needs --robot (the arm the cell was taught on)")?;
                Known::Taught(Box::new(super::super::taught::Taught::load(dir, robot, method.needs_estimator())?))
            }
            None => Known::Model(Box::new(args.scene.open()?)),
        };
        let (scene, taught) = match &known {
            Known::Model(s) => (Some(s.as_ref()), None),
            Known::Taught(t) => (None, Some(t.as_ref())),
        };
        let (src, images_desc, est) = match &known {
            Known::Model(scene) => {
                let (src, desc) = super::super::source::scene_source(
                    args.imaging.renderer,
                    scene,
                    args.imaging.camera.supersample,
                    args.imaging.camera.ideal_camera,
                )?;
                (src, desc, super::super::run::estimator(method, scene, args.method.net.as_deref())?)
            }
            Known::Taught(t) => {
                let src: Box<dyn moment_servo_core::source::MomentSource> =
                    Box::new(moment_servo_core::source::ExactCamera { cam: t.calib.intrinsics });
                (src, format!("s* as taught in {}", t.dir.display()), t.estimator(method)?)
            }
        };
        let (target, robot, w_t_b, w_t_o, name, cd_t_o) = match &known {
            Known::Model(sc) => (&sc.target, sc.robot.clone(), sc.w_t_b, sc.w_t_o, sc.name.clone(), sc.desired.c_t_o),
            Known::Taught(t) => {
                (&t.target, t.robot.clone(), nalgebra::Isometry3::identity(), super::super::taught::unknown_pose(), t.name(), t.cd_t_o)
            }
        };
        let mut servo = match &known {
            Known::Model(scene) => Servo::new(
                scene.servo_config(method),
                &scene.target,
                src.as_ref(),
                est.as_ref().map(|e| e as &dyn TiltEstimator),
                &scene.desired.c_t_o,
            )?,
            Known::Taught(t) => t.servo(method, est.as_ref(), src.as_ref())?,
        };
        if !(args.max_latency_ms.is_finite() && args.max_latency_ms > 0.0) {
            bail!("--max-latency-ms must be a positive number of milliseconds, got {}", args.max_latency_ms);
        }
        if !(args.startup_timeout_s.is_finite() && (0.0..=600.0).contains(&args.startup_timeout_s)) {
            bail!("--startup-timeout-s must be between 0 and 600, got {}", args.startup_timeout_s);
        }
        servo.config.stop.max_latency_s = Some(args.max_latency_ms / 1e3);
        if let Some(t) = args.max_time_s {
            if !(t.is_finite() && t > 0.0 && t <= 3600.0) {
                bail!("--max-time-s must be between 0 and 3600 s, got {t}");
            }
            servo.config.stop.timeout_s = t;
        }
        let startup = Duration::from_secs_f64(args.startup_timeout_s);
        eprintln!("desired view: {images_desc}");

        let stop = Arc::new(AtomicBool::new(false));
        {
            let stop = stop.clone();
            ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
        }
        let net = Network { domain_id: args.dds.domain_id, only: args.dds.interfaces.clone() };
        let mut node = dds::node("moment_servo", &net)?;
        let t = &args.topics;
        let info_sub = dds::subscription::<CameraInfo>(&mut node, &t.camera_info_topic, dds::reliable())?;
        let image_sub = dds::subscription::<Image>(&mut node, &t.image_topic, image_qos(t.image_qos))?;
        let js_sub = dds::subscription::<JointState>(&mut node, &t.joint_states_topic, dds::reliable())?;
        let p = |name: &str| format!("{}/{name}", args.output_prefix.trim_end_matches('/'));
        let kind = match args.command {
            Command::JointVelocity => CommandKind::JointVelocity,
            Command::Twist => CommandKind::Twist,
        };
        let joint_pub = match kind {
            CommandKind::JointVelocity => Some(dds::publisher::<Float64MultiArray>(&mut node, &t.joint_command_topic, dds::reliable())?),
            CommandKind::Twist => None,
        };
        let twist_cmd = match kind {
            CommandKind::Twist => Some(dds::publisher::<TwistStamped>(&mut node, &args.twist_command_topic, dds::reliable())?),
            CommandKind::JointVelocity => None,
        };
        eprintln!(
            "ros2: domain {}, interfaces {}; waiting for {} and {} ({:.1} s at most)",
            net.domain_id,
            net.only.iter().map(|ip| ip.to_string()).collect::<Vec<_>>().join(", "),
            t.camera_info_topic,
            t.joint_states_topic,
            startup.as_secs_f64()
        );
        let info = first(&info_sub, startup, &t.camera_info_topic, &stop)?;
        let (mut cam, mut distortion) = intrinsics_of(&info)?;
        if let Some(tc) = taught {
            tc.check_frame_size(cam.width, cam.height, &format!("the CameraInfo on {}", t.camera_info_topic))?;
            let want = tc.calib.intrinsics;
            let off = [(cam.px, want.px), (cam.py, want.py), (cam.u0, want.u0), (cam.v0, want.v0)]
                .iter()
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if off > 0.5 {
                eprintln!(
                    "warning: {} differs from the taught calibration by up to {off:.2} px: the taught one is used",
                    t.camera_info_topic
                );
            }
            (cam, distortion) = (want, tc.calib.distortion);
        }
        let camera_frame = args
            .camera_frame
            .clone()
            .unwrap_or_else(|| if info.header.frame_id.is_empty() { "camera".into() } else { info.header.frame_id.clone() });
        eprintln!(
            "camera: {} x {}, px {:.1} py {:.1} u0 {:.1} v0 {:.1}, frame `{camera_frame}`; command: {}",
            cam.width,
            cam.height,
            cam.px,
            cam.py,
            cam.u0,
            cam.v0,
            match kind {
                CommandKind::JointVelocity => format!("joint velocities on {}", t.joint_command_topic),
                CommandKind::Twist => format!("the camera's twist on {}", args.twist_command_topic),
            }
        );

        let counters = Arc::new(Counters::default());
        let out = Arc::new(CommandOut::new(kind, joint_pub, twist_cmd, robot.dof(), &camera_frame, counters.clone()));
        let watchdog_stop = Arc::new(AtomicBool::new(false));
        let watchdog = spawn_watchdog(out.clone(), watchdog_stop.clone()).context("starting the command watchdog")?;
        let arm =
            RosArm::new(js_sub, out.clone(), robot.clone(), Duration::from_millis(args.joint_timeout_ms.max(1)), startup, counters.clone());
        let camera = RosCamera::new(image_sub, Duration::from_millis(args.image_timeout_ms.max(1)), stop.clone(), counters.clone());
        let mut frames = FrameSource::new(Box::new(camera), cam);
        frames.distortion = distortion;
        if let Some(scene) = scene
            && let CameraModel::Realistic(m) = resolve::camera_model(scene, args.imaging.renderer, args.imaging.camera.ideal_camera)
        {
            frames.config = Some(super::super::run::hardware::frame_pipeline(&m, scene));
        }
        let mut plant = ArmPlant::new(Box::new(arm), robot.clone(), w_t_b, w_t_o).context("the arm's first joint state")?;
        if taught.is_some() {
            eprintln!("no truth: the object's pose is not known, so the log's truth columns are empty and the summary's pose errors null");
        }
        let c = moment_servo_core::servo::Plant::c_t_o(&plant).translation.vector;
        if c.z > 0.0 {
            let q = distortion.project(&cam, moment_servo_core::camera::NormalizedPoint::new(c.x / c.z, c.y / c.z));
            frames.seed_px = Some((q.u, q.v));
        }
        servo.source = &frames;

        let (names, _, _) = crate::report::feature_axes(args.method.method, cam.px, cam.py);
        let outputs = Outputs {
            features: dds::publisher(&mut node, &p("features"), dds::reliable())?,
            error: dds::publisher(&mut node, &p("error"), dds::reliable())?,
            estimate: dds::publisher(&mut node, &p("estimate"), dds::reliable())?,
            truth: dds::publisher(&mut node, &p("truth"), dds::reliable())?,
            twist: match kind {
                CommandKind::JointVelocity => Some(dds::publisher(&mut node, &p("twist"), dds::reliable())?),
                CommandKind::Twist => None,
            },
            tf: dds::publisher::<TfMessage>(&mut node, "/tf", dds::reliable())?,
            annotated: dds::publisher(&mut node, &p("image_annotated"), dds::sensor_data())?,
            camera_frame: camera_frame.clone(),
            target,
            cam,
            feature_names: names,
            w_t_o,
            start: Instant::now(),
            published: 0,
        };
        let mut sinks: Vec<Box<dyn StepSink + '_>> = vec![Box::new(outputs)];
        if let (Some(dir), Some(scene)) = (&args.rosbag, scene) {
            let mut ms = mcap_scene(scene, args.method.method);
            ms.cam = cam;
            sinks.extend(open_records(vec![McapOut { path: dir.clone(), format: RecordFormat::Rosbag2, scene: ms }])?);
        }
        let t0 = Instant::now();
        let result = run_to_dir_with(&servo, &mut plant, &name, &cd_t_o, None, &args.out, sinks);
        // Whatever ended the run: zero velocity, again, republished over a
        // short linger (a reliable writer resends what its reader has not
        // acknowledged only while it exists: a sample published just before
        // the node goes can be lost, and a forward_command_controller keeps
        // its last command), and the watchdog off.
        for _ in 0..ZERO_LINGER_REPEATS {
            let _ = out.zero();
            std::thread::sleep(ZERO_LINGER_PERIOD);
        }
        watchdog_stop.store(true, Ordering::SeqCst);
        let _ = watchdog.join();
        let (summary, warnings, steps) = result.with_context(|| format!("writing the results to {}", args.out.display()))?;
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        if let Some(t) = taught {
            let b_t_c = moment_servo_core::servo::Plant::b_t_c(&plant);
            let (v, ended) = t.summary_json(&summary, &steps, &b_t_c)?;
            let path = args.out.join("summary.json");
            std::fs::write(&path, serde_json::to_string_pretty(&v)?).with_context(|| format!("cannot write {}", path.display()))?;
            if let Some((mm, deg)) = ended {
                eprintln!("the camera ended {mm:.3} mm and {deg:.3} deg from the taught view, by the arm's joints");
            }
        }
        let lat: Vec<f64> = steps.iter().filter(|s| s.latency_s > 0.0).map(|s| s.latency_s * 1e3).collect();
        let c = &counters;
        println!(
            "ros2: {} ({}) after {:.2} s ({} steps): {}, feature error norm {:.3e}; frames received {}, joint states {}, commands sent {}, zero commands {}",
            summary.outcome,
            summary.detail,
            t0.elapsed().as_secs_f64(),
            steps.len(),
            if taught.is_some() {
                "no truth".to_string()
            } else {
                format!("final pose error {:.3} mm {:.3} deg", summary.final_pose_error_mm, summary.final_pose_error_deg)
            },
            summary.final_feature_error.iter().map(|e| e * e).sum::<f64>().sqrt(),
            c.frames_received.load(Ordering::Relaxed),
            c.joint_states_received.load(Ordering::Relaxed),
            c.commands_sent.load(Ordering::Relaxed),
            c.zeros_sent.load(Ordering::Relaxed)
        );
        if let Some((med, p99, max)) = ms_stats(lat) {
            println!("ros2: latency image received to command published: median {med:.2} ms, p99 {p99:.2} ms, max {max:.2} ms");
        }
        if stop.load(Ordering::SeqCst) {
            eprintln!("ros2: stopped by Ctrl-C; zero velocity sent");
        }
        Ok(())
    }
}
