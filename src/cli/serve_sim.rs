//! `moment-servo serve-sim`: the simulated cell of a scene behind the
//! hardware interfaces: the arm server (protocol v2, UDP) over the rapier arm,
//! and the simulator's camera (TCP: the scene's camera model, or the ideal
//! camera; with a latency, jitter and slow frames of its own). Prints the
//! two addresses, then serves until killed or for `--duration-s`.

use super::args::{CameraArgs, SceneArgs};
use crate::cell::camera::CameraTiming;
use crate::cell::{SimServeConfig, Start, serve_sim};
use anyhow::{Context, Result};
use moment_servo_link::key::ArmKey;
use moment_servo_workbench::scene::Scene;
use std::io::Write;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
#[command(mut_arg("scene", |a| a.help("The scene: a TOML file or a shipped task (task1..task4); the arm starts at its initial configuration")))]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Address to listen on. Beyond loopback the arm needs `--key` (or `--insecure`).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// The arm link's key file (64 hex digits, mode 0600; `moment-servo keygen`
    /// makes one): only controllers holding it can command the arm.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Without a key, serve beyond loopback all the same: anyone who reaches the
    /// port can command the arm. Every state the arm sends says so.
    #[arg(long)]
    insecure: bool,
    /// UDP port of the arm server (0: any free port).
    #[arg(long, default_value_t = 0)]
    arm_port: u16,
    /// TCP port of the camera (0: any free port).
    #[arg(long, default_value_t = 0)]
    camera_port: u16,
    #[command(flatten)]
    camera: CameraArgs,
    /// Each frame is this old when its request comes, ms (a camera's
    /// exposure-to-delivery latency).
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    camera_latency_ms: f64,
    /// The latency varies by up to this either way, uniformly, ms.
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    camera_jitter_ms: f64,
    /// Every N-th frame leaves `--slow-frame-ms` late, which makes its
    /// controller step slow (0: none).
    #[arg(long, default_value_t = 0, value_name = "N")]
    slow_frame_every: u64,
    /// How late a slow frame leaves, ms.
    #[arg(long, default_value_t = 100.0, value_name = "MS")]
    slow_frame_ms: f64,
    /// The arm's watchdog, ms (a real arm's is about 20).
    #[arg(long, default_value_t = 100)]
    watchdog_ms: u64,
    /// Stop after this many seconds (default: serve until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Where the arm starts: the scene's initial view, or its desired one.
    #[arg(long, value_enum, default_value = "initial")]
    start: Start,
    /// At exit (Ctrl-C or --duration-s), write where the camera truly is
    /// against the scene's desired view (final_pose_error_mm,
    /// final_pose_error_deg, the joints) as JSON: a cell whose truth the
    /// controller never reads.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Write the served camera's calibration as a ROS camera_info YAML (its
    /// intrinsics; the distortion of its model, none with --ideal-camera):
    /// the file a cell's `teach --calib` and `run` read.
    #[arg(long, value_name = "FILE.yaml")]
    camera_info: Option<PathBuf>,
    /// Serve the arm behind a real controller's own interfaces instead of the
    /// arm server: `ur`, a UR e-Series (RTDE 30004, dashboard 29999, script
    /// 30002 and 30003, on --bind, a loopback address).
    #[arg(long, value_enum, value_name = "CONTROLLER")]
    emulate: Option<super::serve_ur::Emulate>,
    /// Serve the cell on ROS 2 instead (feature `ros2`): the camera's image and
    /// CameraInfo and /joint_states published, joint velocities taken as a
    /// velocity forward_command_controller takes them (docs/guides/ros2.md).
    #[arg(long)]
    ros2: bool,
    #[command(flatten)]
    dds: super::ros2::DdsArgs,
    #[command(flatten)]
    topics: super::ros2::TopicArgs,
    /// With --ros2: the camera's optical frame, the images' frame_id.
    #[arg(long, default_value = "camera")]
    camera_frame: String,
    /// With --ros2: the camera stops publishing after this many seconds (a
    /// stalled image stream); the cell reports when the command went to zero.
    #[arg(long, value_name = "S")]
    camera_stops_after_s: Option<f64>,
    /// Open the simulated arm's e-stop chain this many seconds after it
    /// first moves (a hand on the e-stop mid-move): the arm latches an
    /// e-stop fault and brakes, and whatever commands it must stop.
    #[arg(long, value_name = "S")]
    estop_after_s: Option<f64>,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(p) = &args.report {
        super::args::out_file(p, "--report")?;
    }
    if let Some(p) = &args.camera_info {
        super::args::out_file(p, "--camera-info")?;
    }
    let scene = args.scene.open()?;
    if let Some(p) = &args.camera_info {
        write_camera_info(&scene, args.camera.ideal_camera, p)?;
    }
    if args.ros2 {
        if args.estop_after_s.is_some() {
            anyhow::bail!("--estop-after-s is the arm server's; on ROS 2 the arm stops when its commands do");
        }
        return ros2(&scene, &args);
    }
    if let Some(controller) = args.emulate {
        if args.estop_after_s.is_some() {
            anyhow::bail!("--estop-after-s is the arm server's; the emulated UR's protective stop comes through its dashboard");
        }
        if args.key.is_some() || args.insecure || args.arm_port != 0 {
            anyhow::bail!(
                "--key, --insecure and --arm-port are the arm server's; with --emulate ur the arm speaks UR's own interfaces (give the key to serve-arm)"
            );
        }
        return super::serve_ur::run(
            controller,
            &scene,
            args.bind,
            args.camera_port,
            &args.camera,
            super::serve_ur::Serving { duration_s: args.duration_s, start: args.start, report: args.report.as_deref() },
        );
    }
    let key = match &args.key {
        Some(path) => ArmKey::load(path)?,
        None => ArmKey::UNKEYED,
    };
    let ms = |name: &str, v: f64| -> Result<Duration> {
        if !(v.is_finite() && (0.0..=10_000.0).contains(&v)) {
            anyhow::bail!("--{name} must be between 0 and 10000 ms, got {v}");
        }
        Ok(Duration::from_secs_f64(v / 1e3))
    };
    let camera_timing = CameraTiming {
        latency: ms("camera-latency-ms", args.camera_latency_ms)?,
        jitter: ms("camera-jitter-ms", args.camera_jitter_ms)?,
        slow_every: args.slow_frame_every,
        slow: ms("slow-frame-ms", args.slow_frame_ms)?,
        ..CameraTiming::default()
    };
    let estop_after = match args.estop_after_s {
        Some(v) if !(v.is_finite() && v >= 0.0) => anyhow::bail!("--estop-after-s must be a number of seconds, 0 or more, got {v}"),
        v => v.map(Duration::from_secs_f64),
    };
    let cfg = SimServeConfig {
        estop_after,
        ideal_camera: args.camera.ideal_camera,
        camera_timing,
        key,
        insecure: args.insecure,
        arm_bind: SocketAddr::new(args.bind, args.arm_port),
        camera_bind: SocketAddr::new(args.bind, args.camera_port),
        supersample: args.camera.supersample,
        watchdog: Duration::from_millis(args.watchdog_ms),
        start: args.start,
        ..SimServeConfig::default()
    };
    let served = serve_sim(&scene, &cfg).with_context(|| format!("serving {}", args.scene.scene.display()))?;
    let mut out = std::io::stdout();
    writeln!(out, "arm udp://{}", served.arm.addr())?;
    writeln!(out, "camera sim://{}", served.camera.addr())?;
    out.flush()?;
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    eprintln!("serving {} ({} at {:.1} ms per servo cycle); Ctrl-C stops", scene.name, scene.robot.tip_name(), ms(cfg.period));
    let model =
        moment_servo_workbench::resolve::camera_model(&scene, moment_servo_workbench::resolve::Imaging::Cpu, args.camera.ideal_camera);
    let t = &cfg.camera_timing;
    eprintln!(
        "camera: {}; latency {:.1} ms +- {:.1} ms{}",
        match model {
            moment_servo_vision::sensor::CameraModel::Realistic(m) =>
                format!("the scene's camera model (seed {}, {} bits)", m.seed, m.bit_depth),
            moment_servo_vision::sensor::CameraModel::Ideal => format!("the ideal camera ({0} x {0} samples)", args.camera.supersample),
        },
        ms(t.latency),
        ms(t.jitter),
        if t.slow_every > 0 { format!(", every {}th frame {:.1} ms late", t.slow_every, ms(t.slow)) } else { String::new() }
    );
    if args.key.is_none() {
        eprintln!("warning: the arm has no key: every process that reaches its port can command it");
    }
    let served_s = crate::cell::serve_until(args.duration_s)?;
    if let Some(s) = served.arm.snapshot() {
        eprintln!("arm: {}\ncounters: {}", s.state.status, s.state.counters);
    }
    if let Some(path) = &args.report {
        crate::cell::write_report(path, &scene, &served.world, args.start, served_s)?;
    }
    Ok(())
}

/// Writes the served camera of `scene` as a ROS camera_info YAML: K from
/// the scene's intrinsics, the plumb_bob distortion of its realistic model
/// (none for the ideal camera).
fn write_camera_info(scene: &Scene, ideal_camera: bool, path: &std::path::Path) -> Result<()> {
    use moment_servo_vision::calib::Calibration;
    use moment_servo_vision::sensor::CameraModel;
    let model = moment_servo_workbench::resolve::camera_model(scene, moment_servo_workbench::resolve::Imaging::Cpu, ideal_camera);
    let distortion = match model {
        CameraModel::Realistic(m) => m.distortion,
        CameraModel::Ideal => moment_servo_vision::lens::Distortion::NONE,
    };
    let text = Calibration { intrinsics: scene.camera, distortion }.to_camera_info_yaml(&scene.name);
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// `serve-sim --ros2`: the cell on ROS 2 until Ctrl-C or `--duration-s`.
#[cfg(feature = "ros2")]
fn ros2(scene: &Scene, args: &Args) -> Result<()> {
    use crate::cell::ros2::{Ros2CellConfig, serve_until_stopped};
    if args.emulate.is_some() || args.key.is_some() || args.arm_port != 0 || args.camera_port != 0 {
        anyhow::bail!("--emulate, --key, --arm-port and --camera-port are the other interfaces'; --ros2 serves on DDS");
    }
    let secs = |name: &str, v: f64| -> Result<Duration> {
        if !(v.is_finite() && (0.0..=86_400.0).contains(&v)) {
            anyhow::bail!("--{name} must be between 0 and 86400 s, got {v}");
        }
        Ok(Duration::from_secs_f64(v))
    };
    let t = &args.topics;
    let cfg = Ros2CellConfig {
        net: crate::ros2::dds::Network { domain_id: args.dds.domain_id, only: args.dds.interfaces.clone() },
        image_topic: t.image_topic.clone(),
        camera_info_topic: t.camera_info_topic.clone(),
        joint_states_topic: t.joint_states_topic.clone(),
        joint_command_topic: t.joint_command_topic.clone(),
        camera_frame: args.camera_frame.clone(),
        image_qos: match t.image_qos {
            super::ros2::ImageQos::SensorData => crate::ros2::dds::ImageQos::SensorData,
            super::ros2::ImageQos::Reliable => crate::ros2::dds::ImageQos::Reliable,
        },
        ideal_camera: args.camera.ideal_camera,
        supersample: args.camera.supersample,
        duration: secs("duration-s", args.duration_s.unwrap_or(86_400.0))?,
        camera_stops_after: args.camera_stops_after_s.map(|v| secs("camera-stops-after-s", v)).transpose()?,
        start: args.start,
    };
    eprintln!(
        "serving {} on ROS 2 (domain {}, interfaces {}): {} and {} published, joint velocities from {}; Ctrl-C stops",
        scene.name,
        cfg.net.domain_id,
        cfg.net.only.iter().map(|ip| ip.to_string()).collect::<Vec<_>>().join(", "),
        t.image_topic,
        t.joint_states_topic,
        t.joint_command_topic
    );
    let r = serve_until_stopped(scene, &cfg)?;
    println!(
        "serve-sim ros2: {} periods, {} frames published, {} commands received ({} moving, {} refused), largest overrun {:.1} ms; held at the end: {}",
        r.periods,
        r.frames_published,
        r.commands_received,
        r.moving_commands,
        r.commands_refused,
        r.max_overrun_s * 1e3,
        if r.ends_at_rest { "zero velocity" } else { "a nonzero velocity" }
    );
    if let Some(s) = r.zero_after_stall_s {
        println!("serve-sim ros2: camera stopped; zero velocity received {:.1} ms after the last image", s * 1e3);
    } else if cfg.camera_stops_after.is_some() {
        println!("serve-sim ros2: camera stopped; no zero velocity received after it");
    }
    if let (Some(path), Some(truth)) = (&args.report, &r.truth) {
        truth.write(path)?;
    }
    Ok(())
}

#[cfg(not(feature = "ros2"))]
fn ros2(_: &Scene, _: &Args) -> Result<()> {
    anyhow::bail!("this build has no ROS 2: build with `cargo build --release --features ros2`")
}
