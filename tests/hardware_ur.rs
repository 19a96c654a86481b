//! The UR5e end to end: task 1 through the controller (`moment-servo run
//! --backend hardware --key`), the keyed link, the arm server over the UR
//! driver (`moment-servo serve-arm --driver ur://...`), RTDE and the
//! emulated UR (in this process, on a loopback address of its own at UR's
//! own ports), with the simulator's camera. It converges; and a protective
//! stop mid-run ends it with the fault named on the arm's side, the arm at
//! rest, and the run's log and the driver's log kept.
#![cfg(feature = "hardware")]

mod support;

use moment_servo::cell::ur::{UrEmulatorConfig, UrServe, serve_ur};
use moment_servo_link::key::ArmKey;
use moment_servo_workbench::scene::Scene;
use std::io::{BufRead, BufReader};
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One test at a time: each runs three processes' worth of work on 2 cores.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Cell {
    emulator: UrServe,
    host: IpAddr,
    dir: PathBuf,
    key: PathBuf,
}

fn cell(last: u8, name: &str) -> Cell {
    let host = IpAddr::from([127, 0, 0, last]);
    let scene = Scene::open_on(Path::new("task1"), Some(Path::new("ur5e"))).unwrap();
    let emulator = serve_ur(&scene, &UrEmulatorConfig::new(host), SocketAddr::new(host, 0), 15, true).unwrap();
    let dir = std::env::temp_dir().join(format!("moment-servo-hw-ur-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("arm.key");
    ArmKey::generate().unwrap().write_new(&key).unwrap();
    Cell { emulator, host, dir, key }
}

/// `serve-arm` over the emulated UR; its child and the address it prints.
/// This 2-core VM deschedules processes for tens of ms, and the arm server
/// runs on the wall clock, as a real arm's does: its watchdog is 300 ms, the
/// program's 500 ms and the driver's staleness bound 500 ms here (20, 50
/// and 50 on a real arm).
fn serve_arm(c: &Cell) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .args([
            "serve-arm",
            "--driver",
            &format!("ur://{}?watchdog_ms=500&stale_ms=500", c.host),
            "--robot",
            "ur5e",
            "--watchdog-ms",
            "300",
        ])
        .arg("--key")
        .arg(&c.key)
        .arg("--log")
        .arg(c.dir.join("driver.csv"))
        .args(["--duration-s", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let arm = line.trim().strip_prefix("arm ").unwrap_or_else(|| panic!("serve-arm printed `{line}`")).to_string();
    (child, arm)
}

fn run(c: &Cell, arm: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .args(["run", "task1", "--robot", "ur5e", "--ideal-camera", "--backend", "hardware", "--key"])
        .arg(&c.key)
        .args(["--arm", arm, "--camera", &format!("sim://{}", c.emulator.camera.addr()), "--link-timeout-ms", "500", "--out"])
        .arg(c.dir.join("run"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn stderr(child: Child) -> (Option<i32>, String) {
    let out = child.wait_with_output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn task1_on_the_ur5e_converges_through_the_emulated_ur() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let c = cell(31, "converge");
    let (mut arm_child, arm) = serve_arm(&c);
    let (code, err) = stderr(run(&c, &arm));
    let _ = arm_child.kill();
    let (_, arm_err) = stderr(arm_child);
    eprintln!("run:\n{err}\nserve-arm:\n{arm_err}");
    assert_eq!(code, Some(0), "{err}");
    support::assert_user_text("run --backend hardware", &err);
    support::assert_user_text("serve-arm --driver ur://", &arm_err);
    let s = summary(&c.dir.join("run"));
    assert_eq!(s["reason"], "converged", "{err}");
    assert!(s["final_pose_error_mm"].as_f64().unwrap() < 1.0 && s["final_pose_error_deg"].as_f64().unwrap() < 0.1, "{s}");
    assert!(err.contains("loop period over"), "{err}");
    assert!(err.contains(" 0 watchdog trips"), "{err}");
    // The driver's log: what it sent and what the arm reported, every cycle.
    let log = std::fs::read_to_string(c.dir.join("driver.csv")).unwrap();
    assert!(log.starts_with("host_s,controller_s,counter,qd_sent_1"), "{}", &log[..80]);
    assert!(log.lines().count() > 1000);
    assert_eq!(c.emulator.ur.modes().unwrap().1.name(), "NORMAL");
    let _ = std::fs::remove_dir_all(&c.dir);
}

#[test]
fn a_protective_stop_mid_run_ends_it_by_name_and_keeps_the_logs() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let c = cell(32, "pstop");
    let (arm_child, arm) = serve_arm(&c);
    let run_child = run(&c, &arm);
    // Once the arm moves, the UR's safety system stops it.
    let q0 = c.emulator.ur.q().unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    while c.emulator.ur.q().unwrap().iter().zip(&q0).all(|(a, b)| (a - b).abs() < 0.02) {
        assert!(Instant::now() < until, "the arm never moved");
        std::thread::sleep(Duration::from_millis(20));
    }
    c.emulator.ur.protective_stop("a test's collision");
    let (code, err) = stderr(run_child);
    let (arm_code, arm_err) = stderr(arm_child);
    eprintln!("run:\n{err}\nserve-arm:\n{arm_err}");
    // The run: ended by the arm's fault, its files written.
    assert_eq!(code, Some(0), "a failed run is a result: {err}");
    let s = summary(&c.dir.join("run"));
    assert_eq!(s["reason"], "plant_failure", "{s}");
    assert!(s["detail"].as_str().unwrap().contains("fault driver"), "{s}");
    let steps = s["steps"].as_u64().unwrap();
    let rows = std::fs::read_to_string(c.dir.join("run/log.csv")).unwrap().lines().count() as u64 - 1;
    assert!(rows + 1 >= steps && steps > 0, "{rows} log rows for {steps} steps");
    // The arm's side: the fault by name, exit status 2, the arm at rest.
    assert_eq!(arm_code, Some(2), "{arm_err}");
    assert!(arm_err.contains("the controller reports PROTECTIVE_STOP"), "{arm_err}");
    let until = Instant::now() + Duration::from_secs(2);
    loop {
        let a = c.emulator.ur.q().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        if c.emulator.ur.q().unwrap().iter().zip(&a).all(|(x, y)| (x - y).abs() < 1e-6) {
            break;
        }
        assert!(Instant::now() < until, "the arm is not at rest 2 s after the protective stop");
    }
    let log = std::fs::read_to_string(c.dir.join("driver.csv")).unwrap();
    assert!(log.lines().last().unwrap().split(',').nth(22) == Some("3"), "the last row shows PROTECTIVE_STOP (3)");
    let _ = std::fs::remove_dir_all(&c.dir);
}
