//! `moment-servo run`: one servo run of a scene, to a directory: on the
//! simulated arm in this process (`--backend sim`), or on an arm and a camera
//! behind the hardware interfaces (`--backend hardware --arm udp://HOST:PORT
//! --camera URI`: a real cell, or `moment-servo serve-sim`).

use super::args::{self, ImagingArgs, MethodArgs, SceneArgs};
use super::source::scene_source;
use anyhow::{Context, Result, bail};
use moment_servo_core::estimator::NnTilt;
use moment_servo_core::servo::{Method, Servo, TiltEstimator};
use moment_servo_core::source::ImageSource;
use moment_servo_workbench::resolve;
use moment_servo_workbench::scene::Scene;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub method: MethodArgs,
    /// Output directory: log.csv, summary.json, feature_errors.png,
    /// estimates.png, camera_path.png, images.png.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    #[command(flatten)]
    pub imaging: ImagingArgs,
    /// `sim`: the rapier arm in this process; `hardware`: the arm server at
    /// `--arm` and the camera at `--camera` (cargo feature `hardware`).
    #[arg(long, value_enum, default_value = "sim")]
    pub backend: Backend,
    /// The arm server, udp://HOST:PORT (with `--backend hardware`).
    #[arg(long, value_name = "udp://HOST:PORT")]
    pub arm: Option<String>,
    /// The camera: aravis://[DEVICE], v4l2:///dev/videoN or sim://HOST:PORT (with `--backend hardware`).
    #[arg(long, value_name = "URI")]
    pub camera: Option<String>,
    /// Also write the run as an MCAP file (docs/reference/formats.md): each step's
    /// camera image, calibration, frames, joints, command and the servo's numbers.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// What `--mcap` holds: `ros2`, ROS 2 messages (CDR under ros2msg schemas, as
    /// rosbag2 stores them: ROS 2 tools, Foxglove and Rerun decode them), or
    /// `json`, JSON under Foxglove's JSON schemas.
    #[arg(long, value_enum, default_value = "ros2")]
    pub mcap_profile: McapProfile,
    /// Also write the run as a rosbag2 folder (metadata.yaml and MCAP storage,
    /// the messages of `--mcap-profile ros2`), which `ros2 bag play` replays; DIR
    /// must be new or empty.
    #[arg(long, value_name = "DIR")]
    pub rosbag: Option<PathBuf>,
    /// With `--backend hardware`: the run stops when the arm sends no state for this long, ms.
    #[arg(long, default_value_t = 100)]
    pub link_timeout_ms: u64,
    /// With `--backend hardware`: a safe stop (`latency_bound`) when a step's
    /// frame is older than this as its command would leave (capture to
    /// command), ms; 250 by default.
    #[arg(long, value_name = "MS")]
    pub max_latency_ms: Option<f64>,
    /// With `--backend hardware`: the arm's key file (64 hex digits, mode 0600;
    /// `moment-servo keygen` makes one). Without it, only an arm on loopback.
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// With `--backend hardware` and no key: talk to an arm beyond loopback all
    /// the same (anyone on the network can then command it).
    #[arg(long)]
    pub insecure: bool,
    /// Servo from a taught folder (what `moment-servo teach` wrote) and no
    /// scene: its outline, calibration, s* and network, on the arm `--robot`
    /// (with `--backend hardware`, `--arm` and `--camera`); with the
    /// simulated backend, a rehearsal on the simulated arm from --start-joints-deg.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "net"], requires = "robot")]
    pub taught: Option<PathBuf>,
    /// With --taught and the simulated backend: the joints the rehearsal
    /// starts from, one angle per joint, degrees.
    #[arg(long, value_name = "DEG,DEG,...", value_delimiter = ',', allow_hyphen_values = true, requires = "taught")]
    pub start_joints_deg: Option<Vec<f64>>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum McapProfile {
    Ros2,
    Json,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    Sim,
    Hardware,
}

/// Loads the tilt estimator a method needs: `--net` (a file or a shipped
/// name), else the scene's network, checked against the scene's target
/// ([`moment_servo_workbench::resolve::scene_estimator`]).
pub fn estimator(method: Method, scene: &Scene, net: Option<&Path>) -> Result<Option<NnTilt>> {
    let est = || resolve::scene_estimator(method, scene, net.map(resolve::open_net).transpose()?);
    est().with_context(|| format!("method {} needs a tilt network", method.name()))
}

pub fn run(args: Args) -> Result<()> {
    if let Some(dir) = &args.taught {
        return taught_run(&args, dir);
    }
    args::out_dir(&args.out, "--out")?;
    if let Some(p) = &args.mcap {
        args::out_file(p, "--mcap")?;
    }
    if let Some(p) = &args.rosbag {
        args::out_new_dir(p, "--rosbag")?;
    }
    let scene = args.scene.open()?;
    let (src, images_desc) =
        scene_source(args.imaging.renderer, &scene, args.imaging.camera.supersample, args.imaging.camera.ideal_camera)?;
    let est = estimator(args.method.method, &scene, args.method.net.as_deref())?;
    let servo = Servo::new(
        scene.servo_config(args.method.method),
        &scene.target,
        src.as_ref(),
        est.as_ref().map(|e| e as &dyn TiltEstimator),
        &scene.desired.c_t_o,
    )?;
    let images = report_images(&scene)?;
    let (summary, warnings) = match args.backend {
        Backend::Sim => {
            no_hardware_args(&args)?;
            eprintln!("images: {images_desc}");
            let profile = match args.mcap_profile {
                McapProfile::Ros2 => crate::report::RecordFormat::McapRos2,
                McapProfile::Json => crate::report::RecordFormat::McapJson,
            };
            let records: Vec<(PathBuf, crate::report::RecordFormat)> = args
                .mcap
                .iter()
                .map(|p| (p.clone(), profile))
                .chain(args.rosbag.iter().map(|p| (p.clone(), crate::report::RecordFormat::Rosbag2)))
                .collect();
            let done = sim::run(&servo, &scene, args.method.method, images.as_deref(), &args.out, &records)?;
            let distortion = match resolve::camera_model(&scene, args.imaging.renderer, args.imaging.camera.ideal_camera) {
                moment_servo_vision::sensor::CameraModel::Realistic(m) => Some(m.distortion),
                moment_servo_vision::sensor::CameraModel::Ideal => None,
            };
            write_camera_info(&scene, distortion, &args.out)?;
            done
        }
        Backend::Hardware => {
            if args.mcap.is_some() || args.rosbag.is_some() {
                bail!("--mcap and --rosbag are written by --backend sim runs only");
            }
            eprintln!("desired view: {images_desc}");
            hardware::run(servo, &scene, &args, images.as_deref())?
        }
    };
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    if args.backend == Backend::Hardware {
        eprintln!("{}", clock_line(&summary));
    }
    let verdict = if summary.reason.is_success() { "converged" } else { "FAILED" };
    eprintln!(
        "{} {} {}: {} after {:.2} s ({}); final pose error {:.3} mm, {:.3} deg; path ratio {:.3}",
        scene.name,
        args.method.method.name(),
        verdict,
        summary.reason,
        summary.time_s,
        summary.detail,
        summary.final_pose_error_mm,
        summary.final_pose_error_deg,
        summary.path_ratio
    );
    // A failed run is a result, not an error of the command: the files are written.
    print_results(&args.out, summary.reason.is_success(), "run");
    Ok(())
}

/// Refuses the options of `--backend hardware` on the simulated backend.
fn no_hardware_args(args: &Args) -> Result<()> {
    if args.arm.is_some() || args.camera.is_some() || args.key.is_some() || args.insecure || args.max_latency_ms.is_some() {
        bail!("--arm, --camera, --key, --insecure and --max-latency-ms need --backend hardware");
    }
    Ok(())
}

/// The files a run wrote in `out`, on stdout; one that did not converge
/// (`what`: a run, a rehearsal) said on stderr.
fn print_results(out: &Path, converged: bool, what: &str) {
    println!("results: {}", out.display());
    for f in crate::report::FILES {
        if out.join(f).is_file() {
            println!("  {}", out.join(f).display());
        }
    }
    if !converged {
        eprintln!("the {what} ended without convergence: see {}", out.join("summary.json").display());
    }
}

/// `run --taught DIR`: the folder checked, then the run on the hardware
/// backend; the object's pose is unknown, so the camera's end is reported
/// against the taught view by the arm's joints.
#[cfg(feature = "hardware")]
fn taught_run(args: &Args, dir: &Path) -> Result<()> {
    let method = args.method.method;
    if method.is_oracle() || method.tahri().is_some() {
        bail!("--taught runs the paper's features on the taught network: method {} is not one of them", method.name());
    }
    let robot = args.scene.robot.robot.as_deref().context("--taught needs --robot")?;
    // The rehearsal's start, or the real cell's run.
    let start = match (args.backend, &args.start_joints_deg) {
        (Backend::Sim, None) => bail!(
            "--taught rehearses on the simulated arm from --start-joints-deg (the joints it starts at), or runs a real cell with --backend hardware, --arm and --camera"
        ),
        (Backend::Sim, Some(deg)) => {
            no_hardware_args(args)?;
            Some(deg.iter().map(|d| d.to_radians()).collect::<Vec<_>>())
        }
        (Backend::Hardware, Some(_)) => {
            bail!(
                "--start-joints-deg is the rehearsal's: on a real cell the arm starts where it stands (`moment-servo move` takes it there)"
            )
        }
        (Backend::Hardware, None) if args.mcap.is_some() || args.rosbag.is_some() => {
            bail!("--mcap and --rosbag are written by --backend sim runs only")
        }
        (Backend::Hardware, None) => None,
    };
    let taught = super::taught::Taught::load(dir, robot, method.needs_estimator())?;
    match start {
        Some(q) => rehearse(&taught, args, &q),
        None => hardware::run_taught(&taught, args),
    }
}

/// `run --taught DIR --start-joints-deg ...` (the simulated backend): the
/// taught cell as a simulated one ([`super::taught::Taught::rehearsal`]),
/// servoed from the taught folder's s* and network as the real cell will
/// be; its truth is the taught model's.
#[cfg(feature = "hardware")]
fn rehearse(taught: &super::taught::Taught, args: &Args, q_start: &[f64]) -> Result<()> {
    args::out_dir(&args.out, "--out")?;
    let scene = taught.rehearsal(q_start)?;
    let method = args.method.method;
    let (src, images_desc) = scene_source(args.imaging.renderer, &scene, args.imaging.camera.supersample, true)?;
    let est = taught.estimator(method)?;
    let servo = taught.servo(method, est.as_ref(), src.as_ref())?;
    let images = report_images(&scene)?;
    eprintln!("rehearsal of {} on the simulated {}: images {images_desc}", taught.dir.display(), taught.robot_name);
    let (summary, warnings) = sim::run(&servo, &scene, method, images.as_deref(), &args.out, &[])?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let verdict = if summary.reason.is_success() { "converged" } else { "FAILED" };
    eprintln!(
        "{} {} rehearsal {verdict}: {} after {:.2} s ({}); the camera {:.3} mm, {:.3} deg from the taught view; path ratio {:.3}",
        scene.name,
        method.name(),
        summary.reason,
        summary.time_s,
        summary.detail,
        summary.final_pose_error_mm,
        summary.final_pose_error_deg,
        summary.path_ratio
    );
    print_results(&args.out, summary.reason.is_success(), "rehearsal");
    Ok(())
}

#[cfg(not(feature = "hardware"))]
fn taught_run(_: &Args, _: &Path) -> Result<()> {
    bail!("this build has no hardware backend: build with `cargo build --release --features hardware`")
}

/// The hardware loop's clock as a run reports it: the longest step, the
/// capture-to-command latency and the deadlines missed.
fn clock_line(summary: &moment_servo_core::servo::log::Summary) -> String {
    format!(
        "clock: longest step {:.1} ms, latency (capture to command) median {:.1} ms, max {:.1} ms; {} of {} deadlines missed",
        summary.max_step_s * 1e3,
        summary.latency_median_s * 1e3,
        summary.latency_max_s * 1e3,
        summary.deadline_misses,
        summary.steps
    )
}

/// Writes `camera_info.yaml` in `out`: the simulated camera as a ROS
/// camera_info (K from the scene's intrinsics; the plumb_bob `distortion`
/// of its realistic model where that imaged the run, else none).
fn write_camera_info(scene: &Scene, distortion: Option<moment_servo_vision::lens::Distortion>, out: &Path) -> Result<()> {
    use moment_servo_vision::calib::Calibration;
    let distortion = distortion.unwrap_or(moment_servo_vision::lens::Distortion::NONE);
    let path = out.join("camera_info.yaml");
    let text = Calibration { intrinsics: scene.camera, distortion }.to_camera_info_yaml(&scene.name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// The renderer of the report's initial, desired and final views (the CPU
/// twin at 4 x 4); none in a build without the simulator.
fn report_images(scene: &Scene) -> Result<Option<Box<dyn ImageSource>>> {
    #[cfg(feature = "sim")]
    {
        Ok(Some(Box::new(moment_servo_sim::assemble::report_renderer(scene.camera)?)))
    }
    #[cfg(not(feature = "sim"))]
    {
        let _ = scene;
        Ok(None)
    }
}

#[cfg(feature = "sim")]
mod sim {
    use super::*;
    use moment_servo_core::servo::log::Summary;
    use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};

    /// The run on the rapier arm in this process.
    pub fn run(
        servo: &Servo,
        scene: &Scene,
        method: Method,
        images: Option<&dyn ImageSource>,
        out: &Path,
        records: &[(PathBuf, crate::report::RecordFormat)],
    ) -> Result<(Summary, Vec<String>)> {
        let mut plant = RobotPlant::new(SimWorld::for_scene(scene, SimConfig::default())?);
        let mcap = records
            .iter()
            .map(|(path, format)| crate::report::McapOut {
                path: path.clone(),
                format: *format,
                scene: crate::report::mcap_scene(scene, method),
            })
            .collect();
        let sinks = crate::report::open_records(mcap)?;
        crate::report::run_to_dir_with(servo, &mut plant, &scene.name, &scene.desired.c_t_o, images, out, sinks)
            .map(|(summary, warnings, _)| (summary, warnings))
            .with_context(|| format!("writing the results to {}", out.display()))
    }
}

#[cfg(not(feature = "sim"))]
mod sim {
    use super::*;
    use moment_servo_core::servo::log::Summary;

    pub fn run(
        _: &Servo,
        _: &Scene,
        _: Method,
        _: Option<&dyn ImageSource>,
        _: &Path,
        _: &[(PathBuf, crate::report::RecordFormat)],
    ) -> Result<(Summary, Vec<String>)> {
        bail!("this build has no simulator: build with the default feature `sim`, or use `--backend hardware`")
    }
}

#[cfg(not(feature = "hardware"))]
mod hardware {
    use super::*;
    use moment_servo_core::servo::log::Summary;

    pub fn run(_: Servo, _: &Scene, _: &Args, _: Option<&dyn ImageSource>) -> Result<(Summary, Vec<String>)> {
        bail!("this build has no hardware backend: build with `cargo build --release --features hardware`")
    }
}

#[cfg(feature = "hardware")]
pub(crate) mod hardware {
    use super::*;
    use crate::report::run_to_dir;
    use moment_servo_arm::Arm;
    use moment_servo_arm::arm_plant::ArmPlant;
    use moment_servo_arm::camera_uri::open_camera;
    use moment_servo_arm::frame_source::FrameSource;
    use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
    use moment_servo_core::servo::log::Summary;
    use moment_servo_link::key::ArmKey;
    use moment_servo_vision::segment::PipelineConfig;
    use moment_servo_vision::sensor::CameraModel;
    use std::net::SocketAddr;

    /// The plant, with the host time of each step (each `apply`): the loop's
    /// period on the wall clock, which on hardware is the camera's and the
    /// link's, not only the scene's.
    struct TimedPlant<'a> {
        plant: &'a mut ArmPlant,
        starts: Vec<std::time::Instant>,
    }

    impl moment_servo_core::servo::Plant for TimedPlant<'_> {
        fn c_t_o(&self) -> nalgebra::Isometry3<f64> {
            self.plant.c_t_o()
        }
        fn b_t_c(&self) -> nalgebra::Isometry3<f64> {
            self.plant.b_t_c()
        }
        fn joints(&self) -> Option<(Vec<f64>, Vec<f64>)> {
            self.plant.joints()
        }
        fn clearance_m(&self) -> Option<f64> {
            self.plant.clearance_m()
        }
        fn apply(&mut self, u: &nalgebra::Vector6<f64>, dt_s: f64) -> Result<(), moment_servo_core::servo::PlantError> {
            self.starts.push(std::time::Instant::now());
            self.plant.apply(u, dt_s)
        }
        fn stop(&mut self) {
            self.plant.stop()
        }
        fn clock_s(&self) -> Option<f64> {
            self.plant.clock_s()
        }
        fn last_command(&self) -> Option<moment_servo_core::servo::plant::CommandTiming> {
            self.plant.last_command()
        }
    }

    impl TimedPlant<'_> {
        /// The loop's period between steps: median, 99th percentile and
        /// largest, against the scene's, in one line.
        fn period_report(&self, nominal_s: f64) -> Option<String> {
            let mut ms: Vec<f64> = self.starts.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e3).collect();
            if ms.is_empty() {
                return None;
            }
            ms.sort_by(f64::total_cmp);
            let at = |p: usize| ms[(ms.len() - 1) * p / 100];
            Some(format!(
                "loop period over {} steps: median {:.1} ms, 99th percentile {:.1} ms, max {:.1} ms (the scene's {:.1} ms)",
                ms.len(),
                at(50),
                at(99),
                ms[ms.len() - 1],
                nominal_s * 1e3
            ))
        }
    }

    /// The desired features come from the scene's model (rendered at the
    /// desired pose, as `servo` was built); every image of the run comes from
    /// the camera. The arm is homed and enabled by request (the server may
    /// refuse: its pendant decides), then servoed; it is left enabled at rest.
    pub fn run(servo: Servo, scene: &Scene, args: &Args, images: Option<&dyn ImageSource>) -> Result<(Summary, Vec<String>)> {
        let out = args.out.as_path();
        let (addr, key, camera) = endpoints(args)?;
        let mut frames = FrameSource::new(open_camera(camera).with_context(|| format!("opening the camera {camera}"))?, scene.camera);
        let model = match resolve::camera_model(scene, args.imaging.renderer, args.imaging.camera.ideal_camera) {
            CameraModel::Realistic(m) => Some(m),
            CameraModel::Ideal => None,
        };
        if let Some(m) = &model {
            frames.config = Some(frame_pipeline(m, scene));
        }
        let udp = connect(args, addr, key, scene.robot.dof(), camera)?;
        let arm_box: Box<dyn Arm> = Box::new(udp);
        let mut plant = ArmPlant::new(arm_box, scene.robot.clone(), scene.w_t_b, scene.w_t_o).context("the arm's first state")?;
        // The target where the arm's kinematics put it in the first frame:
        // the acquisition's seed, as an operator's selection of the target.
        let c = moment_servo_core::servo::Plant::c_t_o(&plant).translation.vector;
        if c.z > 0.0 {
            let d = model.map_or(moment_servo_vision::lens::Distortion::NONE, |m| m.distortion);
            let q = d.project(&scene.camera, moment_servo_core::camera::NormalizedPoint::new(c.x / c.z, c.y / c.z));
            frames.seed_px = Some((q.u, q.v));
        }
        let mut servo = servo;
        servo.config.stop.max_latency_s = Some(max_latency_s(args)?);
        servo.source = &frames;
        let mut plant = TimedPlant { plant: &mut plant, starts: Vec::new() };
        let r = run_to_dir(&servo, &mut plant, &scene.name, &scene.desired.c_t_o, images, out)
            .with_context(|| format!("writing the results to {}", out.display()))?;
        report_link(plant, scene.period_s);
        Ok(r)
    }

    /// `run --taught`: s* is the taught folder's, measured on its frames
    /// ([`Servo::set_desired`]); L* and the full-turn reference come from
    /// the taught outline at the taught pose cd_T_o = (I, (x_o, y_o, Z_d)).
    /// The object's pose is unknown: the plant's c_T_o is NaN, so the log's
    /// truth columns are empty and the summary's truth figures null; the
    /// camera's end is measured against the taught camera b_T_cd =
    /// FK(q_taught) by the arm's joints, cd_T_c = b_T_cd^-1 b_T_c.
    pub fn run_taught(taught: &crate::cli::taught::Taught, args: &Args) -> Result<()> {
        use nalgebra::Isometry3;
        let out = args.out.as_path();
        let (addr, key, camera) = endpoints(args)?;
        let cam = taught.calib.intrinsics;
        // The camera's frames against the taught calibration, before the arm is reached.
        let mut source = open_camera(camera).with_context(|| format!("opening the camera {camera}"))?;
        let f = source.frame().with_context(|| format!("the first frame of {camera}"))?;
        taught.check_frame_size(f.width, f.height, &format!("the camera {camera}"))?;
        args::out_dir(out, "--out")?;
        let method = args.method.method;
        let est = taught.estimator(method)?;
        let exact = moment_servo_core::source::ExactCamera { cam };
        let mut servo = taught.servo(method, est.as_ref(), &exact)?;
        servo.config.stop.max_latency_s = Some(max_latency_s(args)?);
        let mut frames = FrameSource::new(source, cam);
        frames.distortion = taught.calib.distortion;
        let udp = connect(args, addr, key, taught.robot.dof(), camera)?;
        let unknown = crate::cli::taught::unknown_pose();
        let mut plant =
            ArmPlant::new(Box::new(udp), taught.robot.clone(), Isometry3::identity(), unknown).context("the arm's first state")?;
        eprintln!("no truth: the object's pose is not known, so the log's truth columns are empty and the summary's pose errors null");
        servo.source = &frames;
        let name = taught.name();
        let mut timed = TimedPlant { plant: &mut plant, starts: Vec::new() };
        let (summary, warnings, steps) = crate::report::run_to_dir_with(&servo, &mut timed, &name, &taught.cd_t_o, None, out, Vec::new())
            .with_context(|| format!("writing the results to {}", out.display()))?;
        let b_t_c = moment_servo_core::servo::Plant::b_t_c(&*timed.plant);
        report_link(timed, crate::cli::taught::PERIOD_S);
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        let (v, ended) = taught.summary_json(&summary, &steps, &b_t_c)?;
        if let (Some(cd), false) = (taught.b_t_cd(), steps.is_empty()) {
            let title = format!("{name}, {}: camera path in the arm's base frame", method.name());
            if let Err(e) = crate::report::plots::camera_path(&out.join("camera_path.png"), &title, &steps, &cd) {
                eprintln!("warning: camera_path.png: {e}");
            }
        }
        let path = out.join("summary.json");
        std::fs::write(&path, serde_json::to_string_pretty(&v)?).with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("{}", clock_line(&summary));
        let verdict = if summary.reason.is_success() { "converged" } else { "FAILED" };
        eprintln!("{name} {} {verdict}: {} after {:.2} s ({})", method.name(), summary.reason, summary.time_s, summary.detail);
        match ended {
            Some((mm, deg)) => eprintln!("the camera ended {mm:.3} mm and {deg:.3} deg from the taught view, by the arm's joints"),
            None => eprintln!("no taught joints (joints.json): the camera's end is not compared with the taught view"),
        }
        super::print_results(out, summary.reason.is_success(), "run");
        Ok(())
    }

    /// The arm's address and key, and the camera's URI, from the arguments.
    fn endpoints(args: &Args) -> Result<(SocketAddr, ArmKey, &str)> {
        let arm = args.arm.as_deref().context("--backend hardware needs --arm udp://HOST:PORT")?;
        let camera = args.camera.as_deref().context("--backend hardware needs --camera URI")?;
        let key = super::super::arm_link::key(args.key.as_deref())?;
        Ok((super::super::arm_link::parse_uri(arm, "--arm")?, key, camera))
    }

    /// `--max-latency-ms` in seconds (250 ms by default).
    fn max_latency_s(args: &Args) -> Result<f64> {
        let max_latency_s = args.max_latency_ms.unwrap_or(250.0);
        if !(max_latency_s.is_finite() && max_latency_s > 0.0) {
            bail!("--max-latency-ms must be a positive number of milliseconds, got {max_latency_s}");
        }
        Ok(max_latency_s / 1e3)
    }

    /// The loop's period, the arm's counters and the link, one line each.
    fn report_link(plant: TimedPlant<'_>, period_s: f64) {
        if let Some(line) = plant.period_report(period_s) {
            eprintln!("{line}");
        }
        let plant = plant.plant;
        let s = plant.state();
        eprintln!(
            "arm: {} commands accepted, {} rejected, {} watchdog trips",
            s.counters.commands_accepted,
            s.counters.rejected(),
            s.counters.watchdog_trips
        );
        if let Some(link) = plant.link_report() {
            eprintln!("link: {link}");
        }
    }

    /// Connects to the arm server at `addr` (`dof` joints), enables it and
    /// homes it by request where it is not homed.
    fn connect(args: &Args, addr: SocketAddr, key: ArmKey, dof: usize, camera: &str) -> Result<UdpArm> {
        let link_timeout = std::time::Duration::from_millis(args.link_timeout_ms);
        let cfg = UdpArmConfig { link_timeout, key, insecure: args.insecure, ..UdpArmConfig::new(addr, dof) };
        let (udp, first) = super::super::arm_link::connect_enabled(cfg)?;
        eprintln!("arm at {addr}: {} joints, status {}; camera {camera}", first.joint_count(), first.status);
        if args.key.is_none() {
            eprintln!("warning: the arm link has no key: anyone who can reach the arm's port can command it");
        }
        Ok(udp)
    }

    /// The segmentation of a camera with the scene's model: its dark level
    /// and full scale, its lens' distortion, and the sub-pixel band of its
    /// blur at the desired depth, 3 sigma (at least 2 pixels) plus one, as
    /// the realistic camera segments its own frames (a real cell's pipeline
    /// is configured for its lens alike).
    pub(crate) fn frame_pipeline(m: &moment_servo_vision::sensor::SensorModel, scene: &Scene) -> PipelineConfig {
        let mut cfg = PipelineConfig::new(m.dark_level_dn, m.max_dn());
        cfg.distortion = m.distortion;
        cfg.correct_distortion = m.correct_distortion;
        cfg.band_px = ((3.0 * m.blur_sigma_px(scene.depth_m)).ceil() as usize).max(2) + 1;
        cfg
    }
}
