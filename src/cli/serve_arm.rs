//! `moment-servo serve-arm --driver URI`: the arm server (protocol v2 over
//! UDP, keyed sessions, the supervisor's every safety rule) over a real
//! arm's joint driver, named by a URI (`ur://HOST`: a UR e-Series over RTDE;
//! `franka://HOST`: a Franka Research 3 over FCI; `moment_servo_link::uri`).
//! The program that runs next to the arm: prints the server's address, then
//! serves until killed, for `--duration-s`, or until the driver fails (its
//! reason named, exit status 2). With `--sim-camera SCENE` it also serves
//! the simulator's camera on the arm's reported joints (for an arm
//! simulator without a camera) and prints its address.

use anyhow::{Context, Result, bail};
use moment_servo_core::robot::Robot;
use moment_servo_link::arm_server::{ArmClock, ArmServer, ArmServerConfig};
use moment_servo_link::driver::JointDriver;
use moment_servo_link::key::ArmKey;
use moment_servo_link::safety::SafetyConfig;
use moment_servo_link::uri::{self, Connected};
use moment_servo_workbench::robots::RobotFile;
use std::io::Write;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    /// The arm's joint driver: ur://HOST (a UR e-Series: RTDE 30004,
    /// dashboard 29999, script 30002; ?rtde=P&dashboard=P&script=P for other
    /// ports) or franka://HOST (a Franka Research 3 over FCI, port 1337;
    /// ?speed=F for a fraction of its velocity limits, ?recover=1 for one
    /// error recovery at connect).
    #[arg(long, value_name = "URI")]
    driver: String,
    /// The arm's model, whose URDF gives the limits: a shipped robot or a robot file.
    #[arg(long, value_name = "NAME|FILE.toml", default_value = "ur5e")]
    robot: PathBuf,
    /// The arm link's key file (64 hex digits, mode 0600; `moment-servo keygen`
    /// makes one): only controllers holding it can command the arm.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Without a key, serve beyond loopback all the same: anyone who reaches the
    /// port can command the arm. Every state the arm sends says so.
    #[arg(long)]
    insecure: bool,
    /// Address to listen on. Beyond loopback the arm needs `--key` (or `--insecure`).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// UDP port of the arm server (0: any free port).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// The arm server's watchdog, ms (20 on a real arm; a loaded test host may need more).
    #[arg(long, default_value_t = 20)]
    watchdog_ms: u64,
    /// Log every cycle, what the driver sent and what the arm reported, to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    log: Option<PathBuf>,
    /// Stop after this many seconds (default: serve until killed).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Also serve the simulator's camera of this scene on the arm's reported
    /// joints (for an arm simulator without a camera): prints `camera
    /// sim://HOST:PORT` after the arm's address.
    #[cfg(feature = "sim")]
    #[arg(long, value_name = "SCENE")]
    sim_camera: Option<PathBuf>,
    /// With --sim-camera: the ideal camera even where the scene sets a camera model.
    #[cfg(feature = "sim")]
    #[arg(long)]
    ideal_camera: bool,
}

pub fn run(args: Args) -> Result<()> {
    let robot_file = RobotFile::open(&args.robot)?;
    let model = moment_servo_core::robot::RobotModel::from_urdf_str(&robot_file.urdf_text, &robot_file.urdf.display().to_string())?;
    let robot = Robot::new(model, &robot_file.camera_link)?;
    let key = match &args.key {
        Some(path) => ArmKey::load(path)?,
        None => ArmKey::UNKEYED,
    };
    let log = match &args.log {
        Some(path) => {
            Some(Box::new(std::fs::File::create(path).with_context(|| format!("--log {}: cannot create the file", path.display()))?)
                as Box<dyn Write + Send>)
        }
        None => None,
    };
    let Connected { driver, fault, log: log_thread, loop_stats: stats } = uri::connect(&args.driver, log, &|line| eprintln!("{line}"))?;
    #[cfg(feature = "sim")]
    let (driver, camera): (Box<dyn JointDriver>, _) = match &args.sim_camera {
        Some(scene) => {
            let scene = moment_servo_workbench::scene::Scene::open_on(scene, Some(&args.robot))?;
            let bind = SocketAddr::new(args.bind, 0);
            let (d, cam) = crate::cell::joint_camera::joint_camera(driver, &scene, bind, args.ideal_camera)?;
            (Box::new(d), Some(cam))
        }
        None => (driver, None),
    };
    if driver.joint_count() != robot.dof() {
        bail!("the driver has {} joints, the robot {} has {}", driver.joint_count(), robot_file.name, robot.dof());
    }
    let ranges: Vec<[f64; 3]> = robot.limits().iter().map(|l| [l.lower, l.upper, l.velocity]).collect();
    let watchdog = Duration::from_millis(args.watchdog_ms);
    let safety = SafetyConfig {
        watchdog,
        max_validity: watchdog.max(Duration::from_millis(100)),
        ..SafetyConfig::from_joint_ranges(&ranges, driver.period())
    };
    let cfg = ArmServerConfig {
        bind: SocketAddr::new(args.bind, args.port),
        clock: ArmClock::Wall,
        key,
        insecure: args.insecure,
        ..ArmServerConfig::loopback(safety)
    };
    let server = ArmServer::new(driver, cfg)?.spawn()?;
    let mut out = std::io::stdout();
    writeln!(out, "arm udp://{}", server.addr())?;
    #[cfg(feature = "sim")]
    if let Some(cam) = &camera {
        writeln!(out, "camera sim://{}", cam.addr())?;
    }
    out.flush()?;
    eprintln!("serving the {} behind the arm server; Ctrl-C stops", robot_file.name);
    if args.key.is_none() {
        eprintln!("warning: the arm has no key: every process that reaches its port can command it");
    }
    let start = Instant::now();
    let mut failed: Option<(Instant, String)> = None;
    loop {
        std::thread::sleep(Duration::from_millis(100));
        if failed.is_none()
            && let Some(why) = fault.lock().ok().and_then(|f| f.clone())
        {
            eprintln!("the arm's driver failed: {why}; the arm server ramps the arm to rest and latches a driver fault");
            failed = Some((Instant::now(), why));
        }
        // After a failure, serve 2 s more so that the controller reads the fault.
        if failed.as_ref().is_some_and(|(at, _)| at.elapsed() > Duration::from_secs(2)) {
            break;
        }
        if args.duration_s.is_some_and(|d| start.elapsed().as_secs_f64() >= d) {
            break;
        }
    }
    if let Some(s) = server.snapshot() {
        eprintln!("arm: {}\ncounters: {}", s.state.status, s.state.counters);
    }
    // The server's thread drops the driver, which ends the log: wait for its last rows.
    drop(server);
    if let Some(t) = log_thread {
        match t.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => eprintln!("warning: the driver's log: {e}"),
            Err(_) => eprintln!("warning: the driver's log thread panicked"),
        }
    }
    if let Some(line) = stats.and_then(|s| s.lock().ok().map(|s| s.line())) {
        eprintln!("{line}");
    }
    match failed {
        Some((_, why)) => bail!("the arm's driver failed: {why}"),
        None => Ok(()),
    }
}
