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
    let log_path = std::env::temp_dir().join(format!("moment-servo-fr3-reflex-{}.csv", std::process::id()));
    let log = d.log_to(Box::new(std::fs::File::create(&log_path).unwrap())).unwrap();
    let why = until_failure(&mut d, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(5));
    println!("reflex: {why}");
    assert!(why.contains("reflex") || why.contains("ReflexAborted"), "{why}");
    assert!(why.contains("joint_motion_generator_acceleration_discontinuity"), "{why}");
    drop(d);
    // Nothing logged is lost: every row through the reflex state itself
    // (robot mode 4, answered by nothing), whole.
    log.join().unwrap().unwrap();
    let text = std::fs::read_to_string(&log_path).unwrap();
    let last: Vec<&str> = text.lines().last().unwrap().split(',').collect();
    assert_eq!(last.len(), 2 + 3 * 7 + 3, "{text}");
    assert_eq!(last[2 + 3 * 7], "4", "the last row is the reflex state: {last:?}");
    let _ = std::fs::remove_file(&log_path);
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

/// Drives the arm to `q` (rad) with a joint-space P law, 1 /s gain and at
/// most 0.4 rad/s per joint, within `timeout`; then ends the motion.
#[cfg(feature = "sim")]
fn move_to(q: &[f64], timeout: Duration) {
    let mut d = connect(&config());
    let until = Instant::now() + timeout;
    loop {
        let now = d.read().unwrap().q_rad;
        let err: Vec<f64> = q.iter().zip(&now).map(|(a, b)| a - b).collect();
        if err.iter().all(|e| e.abs() < 2e-3) {
            break;
        }
        assert!(Instant::now() < until, "the arm did not reach {q:?} within {timeout:?}: at {now:?}");
        let qd: [f64; 7] = std::array::from_fn(|i| err[i].clamp(-0.4, 0.4));
        d.write_velocity(&qd).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Median, 99th percentile and largest of the gaps between `host_s`
/// (the driver log's first column), ms; and the last row's `missed`.
fn period_stats(csv: &str) -> (f64, f64, f64, u64, usize) {
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let t: Vec<f64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    let mut gaps: Vec<f64> = t.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    gaps.sort_by(f64::total_cmp);
    let at = |p: usize| gaps[(gaps.len() - 1) * p / 100];
    let missed = rows.last().unwrap().last().unwrap().parse().unwrap();
    (at(50), at(99), gaps[gaps.len() - 1], missed, rows.len())
}

/// Task 1 on the FR3 end to end: the controller (`run --backend hardware
/// --key`), the keyed link, the arm server over the Franka driver
/// (`serve-arm --driver franka://127.0.0.1`), FCI and franka-sim, with the
/// simulator's camera on the joints franka-sim reports (its MuJoCo arm has
/// no camera). The arm is first driven to the task's initial pose. It
/// converges; the driver's log holds every robot state, what was sent and
/// what was reported; the 1 kHz loop's period is printed.
#[cfg(feature = "sim")]
#[test]
fn task1_on_the_fr3_converges_through_franka_sim() {
    use std::io::{BufRead, BufReader};
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Some(py) = python() else { return };
    let _sim = start(&py, &["--enforce-motion-limits"]);
    let scene = moment_servo_workbench::scene::Scene::open_on(std::path::Path::new("task1"), Some(std::path::Path::new("fr3"))).unwrap();
    move_to(scene.initial.q.as_slice(), Duration::from_secs(40));
    let dir = std::env::temp_dir().join(format!("moment-servo-fr3-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("arm.key");
    moment_servo_link::key::ArmKey::generate().unwrap().write_new(&key).unwrap();
    // A loaded 2-core host, where franka-sim (Python) and the camera's
    // renderer share the cores: 1000 lost states (1 s), 500 ms staleness and
    // a 300 ms watchdog (20, 50 and 20 on a real arm).
    let mut arm_child = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .args(["serve-arm", "--driver", "franka://127.0.0.1?lost=1000&stale_ms=500", "--robot", "fr3", "--watchdog-ms", "300"])
        .args(["--sim-camera", "task1", "--ideal-camera", "--duration-s", "120", "--key"])
        .arg(&key)
        .arg("--log")
        .arg(dir.join("driver.csv"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(arm_child.stdout.take().unwrap()).lines();
    let arm = lines.next().unwrap().unwrap().strip_prefix("arm ").unwrap().to_string();
    let camera = lines.next().unwrap().unwrap().strip_prefix("camera ").unwrap().to_string();
    let run = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .args(["run", "task1", "--robot", "fr3", "--ideal-camera", "--backend", "hardware", "--key"])
        .arg(&key)
        // Frames up to 1 s old (250 ms by default): the loaded host again.
        .args(["--arm", &arm, "--camera", &camera, "--link-timeout-ms", "500", "--max-latency-ms", "1000", "--out"])
        .arg(dir.join("run"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr).into_owned();
    let _ = arm_child.kill();
    let arm_out = arm_child.wait_with_output().unwrap();
    eprintln!("run:\n{err}\nserve-arm:\n{}", String::from_utf8_lossy(&arm_out.stderr));
    assert_eq!(run.status.code(), Some(0), "{err}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap()).unwrap();
    let (mm, deg) = (s["final_pose_error_mm"].as_f64().unwrap(), s["final_pose_error_deg"].as_f64().unwrap());
    println!("task1 on the FR3 through franka-sim: {} at {} s, final pose error {mm:.3} mm, {deg:.3} deg", s["reason"], s["time_s"]);
    assert_eq!(s["reason"], "converged", "{err}");
    assert!(mm < 1.0 && deg < 0.1, "{s}");
    let log = std::fs::read_to_string(dir.join("driver.csv")).unwrap();
    assert!(log.starts_with("host_s,message_id,dq_c_1"), "{}", &log[..80]);
    let (median, p99, max, missed, rows) = period_stats(&log);
    println!(
        "FCI loop over {rows} robot states: period median {median:.3} ms, 99th percentile {p99:.3} ms, max {max:.2} ms; {missed} states missed"
    );
    assert!(rows > 5000 && (0.8..1.2).contains(&median), "{rows} rows, median {median} ms");
    let _ = std::fs::remove_dir_all(&dir);
}
