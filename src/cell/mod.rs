//! `serve-sim`: the rapier simulation of a scene behind the same interfaces a
//! real cell has: the arm server (protocol v2 over UDP, keyed sessions, every safety rule on
//! the arm side) over a [`SimDriver`], and the simulator's camera over TCP
//! ([`camera`]: the scene's camera model or the ideal camera, with a
//! latency of its own), both sharing one world.

pub mod camera;
pub mod driver;
pub mod joint_camera;
#[cfg(feature = "ros2")]
pub mod ros2;
// `serve-sim --emulate ur`: the arm behind a UR controller's own interfaces.
pub mod ur;

use camera::{CameraTiming, PoseHistory, SimCameraHandle, SimImaging, sim_camera_renderer, spawn_sim_camera};
use driver::SimDriver;
use moment_servo_arm::CameraError;
use moment_servo_link::arm_server::{ArmClock, ArmServer, ArmServerConfig, ArmServerHandle, ServerError};
use moment_servo_link::driver::DriverError;
use moment_servo_link::key::ArmKey;
use moment_servo_link::safety::SafetyConfig;
use moment_servo_sim::render::RealisticCamera;
use moment_servo_sim::world::{SimConfig, SimError, SimWorld};
use moment_servo_vision::sensor::CameraModel;
use moment_servo_workbench::resolve::{self, Imaging};
use moment_servo_workbench::scene::Scene;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where and how to serve.
#[derive(Debug, Clone)]
pub struct SimServeConfig {
    pub arm_bind: SocketAddr,
    pub camera_bind: SocketAddr,
    /// The arm's servo period (2 ms: 500 Hz).
    pub period: Duration,
    /// Samples per pixel side of the ideal camera's images.
    pub supersample: u32,
    /// The ideal camera even where the scene sets a camera model.
    pub ideal_camera: bool,
    /// The camera's latency, jitter and slow frames.
    pub camera_timing: CameraTiming,
    /// The arm's watchdog. 100 ms by default, not a real arm's 20 ms
    /// ([`SafetyConfig::puma260`]): the simulator shares the machine with the
    /// controller and with rapier and the renderer, and on a loaded 2-core
    /// machine the controller's I/O thread was starved past 20 ms within 2 s
    /// of a run (the server itself overran its cycle 7 times in 12 s).
    pub watchdog: Duration,
    /// The arm link's pre-shared key ([`ArmKey::UNKEYED`]: none, loopback only).
    pub key: ArmKey,
    /// Without a key, serve beyond loopback all the same.
    pub insecure: bool,
    /// The clock of the arm's safety rules: [`ArmClock::Cycles`] by default (a
    /// stalled simulation freezes its watchdog with it); [`ArmClock::Wall`] to
    /// measure round trips in wall time.
    pub clock: ArmClock,
    /// Where the arm starts: the scene's initial configuration, or its desired one.
    pub start: Start,
    /// Open the simulated e-stop this long after the arm first moves (none by default).
    pub estop_after: Option<Duration>,
}

/// Where a served arm starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Start {
    /// The scene's initial configuration (its `[initial]` view).
    #[default]
    Initial,
    /// The scene's desired configuration (the view a servo ends at).
    Desired,
}

impl Default for SimServeConfig {
    fn default() -> Self {
        let lo = |port| SocketAddr::from(([127, 0, 0, 1], port));
        Self {
            arm_bind: lo(0),
            camera_bind: lo(0),
            period: Duration::from_millis(2),
            supersample: moment_servo_sim::render::SERVO_SUPERSAMPLE,
            ideal_camera: false,
            camera_timing: CameraTiming::default(),
            watchdog: Duration::from_millis(100),
            key: ArmKey::UNKEYED,
            insecure: false,
            clock: ArmClock::Cycles,
            start: Start::Initial,
            estop_after: None,
        }
    }
}

impl SimServeConfig {
    /// The arm server's safety rules for `robot`: the URDF's limits
    /// ([`SafetyConfig::from_joint_ranges`]) at this period, with this watchdog.
    pub fn safety(&self, robot: &moment_servo_core::robot::Robot) -> SafetyConfig {
        SafetyConfig {
            watchdog: self.watchdog,
            max_validity: self.watchdog.max(Duration::from_millis(100)),
            ..SafetyConfig::from_joint_ranges(&joint_ranges(robot), self.period)
        }
    }
}

/// What `serve-sim --report` writes at exit: where the simulated camera
/// truly is against the scene's desired view, as the pose error of a run's
/// summary gives it (`final_pose_error_mm`: |t| of cd_T_c, `_deg`: the angle
/// of its rotation), read from the simulation, which no controller sees.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ServeReport {
    pub scene: String,
    /// `initial` or `desired`.
    pub start: &'static str,
    /// Seconds served.
    pub served_s: f64,
    pub final_pose_error_mm: f64,
    pub final_pose_error_deg: f64,
    /// The arm's joints at exit, rad.
    pub final_q_rad: Vec<f64>,
}

impl ServeReport {
    /// The report of `world`, served `served_s` from `start`, against `scene`'s desired view.
    pub fn of(scene: &Scene, world: &SimWorld, start: Start, served_s: f64) -> Self {
        let (mm, deg) = moment_servo_core::servo::log::pose_error(&world.c_t_o(), &scene.desired.c_t_o);
        ServeReport {
            scene: scene.name.clone(),
            start: match start {
                Start::Initial => "initial",
                Start::Desired => "desired",
            },
            served_s,
            final_pose_error_mm: mm,
            final_pose_error_deg: deg,
            final_q_rad: world.joint_state().q.iter().copied().collect(),
        }
    }
}

/// Serves until Ctrl-C or `duration_s`; the seconds served.
pub fn serve_until(duration_s: Option<f64>) -> anyhow::Result<f64> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, std::sync::atomic::Ordering::SeqCst))
        .map_err(|e| anyhow::anyhow!("installing the Ctrl-C handler: {e}"))?;
    let start = Instant::now();
    while !stop.load(std::sync::atomic::Ordering::SeqCst) && !duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d) {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(start.elapsed().as_secs_f64())
}

/// Writes `serve-sim --report`: the camera's true pose in `world` against
/// `scene`'s desired view ([`ServeReport`]).
pub fn write_report(
    path: &std::path::Path,
    scene: &Scene,
    world: &std::sync::Mutex<moment_servo_sim::world::SimWorld>,
    start: Start,
    served_s: f64,
) -> anyhow::Result<()> {
    let w = world.lock().map_err(|_| anyhow::anyhow!("the simulation's lock is poisoned: no report"))?;
    let r = ServeReport::of(scene, &w, start, served_s);
    drop(w);
    r.write(path)
}

impl ServeReport {
    /// Writes the report as JSON to `path`, and says where the camera ended.
    pub fn write(&self, path: &std::path::Path) -> anyhow::Result<()> {
        std::fs::write(path, serde_json::to_string_pretty(self)? + "\n").map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        eprintln!(
            "report: {}: the camera {:.3} mm and {:.3} deg from the desired view, after {:.1} s",
            path.display(),
            self.final_pose_error_mm,
            self.final_pose_error_deg,
            self.served_s
        );
        Ok(())
    }
}

/// A robot's joint ranges as the link takes them: `[lower, upper,
/// velocity]` per joint, from its URDF.
pub fn joint_ranges(robot: &moment_servo_core::robot::Robot) -> Vec<[f64; 3]> {
    robot.limits().iter().map(|l| [l.lower, l.upper, l.velocity]).collect()
}

#[derive(Debug, thiserror::Error)]
pub enum ServeSimError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("the simulated joint driver: {0}")]
    Driver(#[from] DriverError),
    #[error("the arm server: {0}")]
    Server(#[from] ServerError),
    #[error("the sim camera: {0}")]
    Camera(#[from] CameraError),
    #[error("the sim camera's renderer: {0}")]
    Render(#[from] moment_servo_sim::render::RenderError),
}

/// A running simulated cell. Dropping it stops both servers.
pub struct SimServe {
    pub arm: ArmServerHandle,
    pub camera: SimCameraHandle,
    pub world: Arc<Mutex<SimWorld>>,
}

/// Serves `scene`: the arm at the scene's initial configuration, limits from
/// its URDF ([`SafetyConfig::from_joint_ranges`]), remote enable/home/reset allowed
/// (a simulator has no pendant), safety on `cfg.clock` (the cycle clock by
/// default); the camera through the scene's camera model (the ideal one
/// with `cfg.ideal_camera` or where the scene sets none), timed by
/// `cfg.camera_timing`.
pub fn serve_sim(scene: &Scene, cfg: &SimServeConfig) -> Result<SimServe, ServeSimError> {
    let mut world = SimWorld::for_scene(scene, SimConfig::default())?;
    if cfg.start == Start::Desired {
        world.set_configuration(&scene.desired.q)?;
    }
    let safety = cfg.safety(&world.robot);
    let world = Arc::new(Mutex::new(world));
    // Poses back over the longest latency asked, and a second more.
    let timing = cfg.camera_timing;
    let span = timing.latency + timing.jitter + Duration::from_secs(1);
    let history = Arc::new(Mutex::new(PoseHistory::new(span)));
    let driver = SimDriver::new(world.clone(), cfg.period)?.recording(history.clone())?.estop_after(cfg.estop_after);
    let server = ArmServerConfig {
        bind: cfg.arm_bind,
        clock: cfg.clock,
        key: cfg.key.clone(),
        insecure: cfg.insecure,
        ..ArmServerConfig::loopback(safety)
    };
    let arm = ArmServer::new(driver, server)?.spawn()?;
    let imaging = match resolve::camera_model(scene, Imaging::Cpu, cfg.ideal_camera) {
        CameraModel::Realistic(m) => SimImaging::Realistic(Box::new(RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?)),
        CameraModel::Ideal => SimImaging::Ideal(Box::new(sim_camera_renderer(scene.camera, cfg.supersample)?)),
    };
    let camera = spawn_sim_camera(world.clone(), history, scene.target.clone(), imaging, timing, cfg.camera_bind)?;
    Ok(SimServe { arm, camera, world })
}
