//! The Franka driver (moment_servo_link::franka) against franka-sim, a
//! MuJoCo FCI server (protocol version 10) written by others, from PyPI. The
//! server listens on every interface, so these tests run only inside a
//! network namespace of their own with nothing but loopback (`.ci/run`:
//! `unshare -rn sh -c 'ip link set lo up; ...'`), and start the server
//! themselves from the Python named by `MS_FRANKA_SIM_PYTHON` on the FR3
//! model `tools/franka-sim/fr3_mjcf.py` builds offline. Without that
//! variable they say so and pass, unless `MS_REQUIRE_FRANKA_SIM=1`.
//!
//! Each test: the driver moves the arm and brings it to rest; a reflex (the
//! server's own motion-limit check), lost states and a dropped connection
//! each end the drive with a named reason. (Refused commands, which
//! franka-sim has no way to ask for, are tested against a fake server in
//! moment_servo_link::franka::driver.)
#![cfg(feature = "hardware")]

use moment_servo_link::driver::JointDriver;
use moment_servo_link::franka::driver::{FrankaConfig, FrankaDriver};
use moment_servo_link::franka::shaping::FR3;
use std::net::{IpAddr, Ipv4Addr, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One server at a time: they share port 1337.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

const HOST: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);

/// franka-sim running in this namespace; killed when dropped.
pub struct FrankaSim {
    pub child: Child,
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The Python with franka-sim, or None (the test is skipped) when
/// `MS_FRANKA_SIM_PYTHON` is unset.
fn python() -> Option<PathBuf> {
    match std::env::var_os("MS_FRANKA_SIM_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None if std::env::var("MS_REQUIRE_FRANKA_SIM").as_deref() == Ok("1") => {
            panic!("MS_REQUIRE_FRANKA_SIM=1 but MS_FRANKA_SIM_PYTHON is unset")
        }
        None => {
            eprintln!("skipped: MS_FRANKA_SIM_PYTHON is unset (see .ci/run)");
            None
        }
    }
}

/// Refuses to start a server that listens on every interface outside a
/// namespace whose only interface is loopback.
fn assert_isolated() {
    let out = Command::new("ip").args(["-o", "link"]).output().expect("ip -o link");
    let links = String::from_utf8_lossy(&out.stdout).into_owned();
    let names: Vec<&str> = links.lines().filter_map(|l| l.split(':').nth(1)).map(str::trim).collect();
    assert_eq!(names, ["lo"], "franka-sim listens on every interface: run inside `unshare -rn` with only lo ({links})");
}

/// Starts franka-sim with `args` and waits (at most 60 s) for its command port.
pub fn start(py: &PathBuf, args: &[&str]) -> FrankaSim {
    assert_isolated();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("target/franka-sim");
    std::fs::create_dir_all(&dir).unwrap();
    let mjcf = dir.join("fr3.xml");
    if !mjcf.exists() {
        let ok = Command::new(py).arg(root.join("tools/franka-sim/fr3_mjcf.py")).arg(&mjcf).status().unwrap();
        assert!(ok.success(), "building the FR3 model");
    }
    let log = std::fs::File::create(dir.join(format!("server-{}.log", std::process::id()))).unwrap();
    let child = Command::new(py)
        .args(["-c", "import sys; from franka_sim.run_server import main; sys.argv[0] = 'run-franka-sim-server'; sys.exit(main())"])
        .args(["--no-gripper"])
        .args(args)
        .env("FR3_MJCF", &mjcf)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let sim = FrankaSim { child };
    let until = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect_timeout(&(HOST, 1337).into(), Duration::from_millis(200)).is_err() {
        assert!(Instant::now() < until, "franka-sim did not listen on 1337 within 60 s");
        std::thread::sleep(Duration::from_millis(100));
    }
    // The probe connection above is a client the server handles and drops; give it time.
    std::thread::sleep(Duration::from_millis(500));
    sim
}

/// The driver's configuration, its bound on lost states widened for a
/// loaded 2-core test host (20 on a real arm; the lost-state test sets its own).
fn config() -> FrankaConfig {
    let mut c = FrankaConfig::new(HOST);
    c.lost = 200;
    c.stale_after = Duration::from_millis(200);
    c
}

/// Connects, retrying for 10 s while the server finishes dropping a client.
fn connect(cfg: &FrankaConfig) -> FrankaDriver {
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        match FrankaDriver::connect(cfg.clone()) {
            Ok(d) => return d,
            Err(e) if Instant::now() < until => {
                eprintln!("retrying: {e}");
                std::thread::sleep(Duration::from_millis(300));
            }
            Err(e) => panic!("{e}"),
        }
    }
}

/// Drives `qd` for `cycles` of 2 ms, reading each cycle; the last reading or the error.
fn drive(d: &mut FrankaDriver, qd: [f64; 7], cycles: usize) -> Result<Vec<f64>, String> {
    let mut q = d.read().map_err(|e| e.to_string())?.q_rad;
    for _ in 0..cycles {
        d.write_velocity(&qd).map_err(|e| e.to_string())?;
        std::thread::sleep(Duration::from_millis(2));
        q = d.read().map_err(|e| e.to_string())?.q_rad;
    }
    Ok(q)
}

/// Drives until the driver fails (at most `timeout`); its reason.
fn until_failure(d: &mut FrankaDriver, qd: [f64; 7], timeout: Duration) -> String {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        if let Err(e) = drive(d, qd, 1) {
            return e;
        }
    }
    panic!("the driver did not fail within {timeout:?}")
}

#[test]
fn the_driver_moves_the_fr3_and_brings_it_to_rest() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) = python() else { return };
    let _sim = start(&py, &["--enforce-motion-limits"]);
    let mut d = connect(&config());
    let q0 = d.read().unwrap().q_rad;
    let q1 = drive(&mut d, [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -0.3], 500).unwrap();
    let stats = d.stats();
    drop(d);
    let line = stats.lock().unwrap().line();
    println!("{line}");
    // 1 s at 0.2 and -0.3 rad/s, less the ramps: about 0.2 and -0.3 rad.
    assert!((q1[0] - q0[0] - 0.2).abs() < 0.03, "{} -> {}", q0[0], q1[0]);
    assert!((q1[6] - q0[6] + 0.3).abs() < 0.04, "{} -> {}", q0[6], q1[6]);
    assert!(q1[1..6].iter().zip(&q0[1..6]).all(|(a, b)| (a - b).abs() < 0.01), "{q0:?} -> {q1:?}");
    assert!(stats.lock().unwrap().states > 900, "{line}");
    // Ended cleanly: a new connection finds the robot idle, not in a reflex.
    drop(connect(&config()));
}

#[test]
fn a_reflex_ends_the_drive_by_name() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) = python() else { return };
    let _sim = start(&py, &["--enforce-motion-limits"]);
    // Limits a hundred times Franka's: the shaper lets a velocity step
    // through, and the robot's own check stops the motion.
    let mut cfg = config();
    cfg.limits.qdd_max = [1000.0; 7];
    cfg.limits.qddd_max = [500_000.0; 7];
    let mut d = connect(&cfg);
    let why = until_failure(&mut d, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(5));
    println!("reflex: {why}");
    assert!(why.contains("reflex") || why.contains("ReflexAborted"), "{why}");
    assert!(why.contains("joint_motion_generator_acceleration_discontinuity"), "{why}");
    drop(d);
    // franka-sim clears a reflex for each new client (a real FR3 keeps it
    // until an error recovery; the driver's refusal of a robot found in a
    // reflex is tested against a fake server in moment_servo_link): asked
    // for recovery, the driver connects and moves again.
    let mut recover = config();
    recover.recover = true;
    let mut d = connect(&recover);
    drive(&mut d, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1], 100).unwrap();
    assert_eq!(FR3.qdd_max, [10.0; 7]);
}

#[test]
fn lost_states_end_the_drive_by_name() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) = python() else { return };
    let sim = start(&py, &[]);
    let mut cfg = config();
    cfg.lost = 20;
    let mut d = connect(&cfg);
    drive(&mut d, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0], 100).unwrap();
    // The server stops for 300 ms: no state for 20 ms is 20 lost.
    let pid = sim.child.id().to_string();
    Command::new("kill").args(["-STOP", &pid]).status().unwrap();
    let why = until_failure(&mut d, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(2));
    std::thread::sleep(Duration::from_millis(300));
    Command::new("kill").args(["-CONT", &pid]).status().unwrap();
    println!("lost states: {why}");
    assert!(why.contains("20 consecutive robot states missed"), "{why}");
}

#[test]
fn a_dropped_connection_ends_the_drive_by_name() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) = python() else { return };
    let mut sim = start(&py, &[]);
    let mut d = connect(&config());
    drive(&mut d, [0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0], 100).unwrap();
    sim.child.kill().unwrap();
    let why = until_failure(&mut d, [0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0], Duration::from_secs(2));
    println!("dropped connection: {why}");
    assert!(why.contains("the robot closed the FCI connection") || why.contains("the FCI connection failed"), "{why}");
}
