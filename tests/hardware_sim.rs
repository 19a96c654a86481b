//! The hardware backend end to end against the simulator: `serve-sim`'s arm
//! server and camera (in this process, on loopback, keyed) driven by the
//! `moment-servo run --backend hardware --key FILE` process, against the same
//! task run in-process on the simulated arm: Task 1 converging at camera
//! latencies of 0 to 100 ms, in the in-process run's time and along its path,
//! the run without latency ending within 1 mm and 0.1 deg of it; a frame
//! beyond the latency bound a safe stop before the arm moves; a controller
//! with the wrong key (or none) refused without motion; and the controller
//! process killed mid-run, the simulated arm at rest within its stop bound.
//! These run on the ideal camera (the realistic one is one run, in release:
//! `realistic_frames_*`).
#![cfg(feature = "hardware")]

mod support;

use moment_servo::cell::camera::CameraTiming;
use moment_servo::cell::{SimServeConfig, serve_sim};
use moment_servo_link::key::ArmKey;
use moment_servo_workbench::scene::Scene;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The last camera pose of a log.csv: position (m) and orientation.
fn last_pose(log: &Path) -> (Vector3<f64>, UnitQuaternion<f64>, String) {
    let text = std::fs::read_to_string(log).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let last: Vec<&str> = lines.last().unwrap().split(',').collect();
    let col = |name: &str| -> f64 { last[head.iter().position(|h| *h == name).unwrap()].parse().unwrap() };
    let p = Vector3::new(col("cam_x_m"), col("cam_y_m"), col("cam_z_m"));
    let q = UnitQuaternion::from_quaternion(Quaternion::new(col("cam_qw"), col("cam_qx"), col("cam_qy"), col("cam_qz")));
    (p, q, last[0].to_string())
}

/// One test at a time: each runs a simulated cell and a controller process,
/// and two at once on 2 cores would measure each other.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A fresh key in a new file of mode 0600 under `dir`.
fn key_file(dir: &Path, name: &str) -> (ArmKey, std::path::PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    let key = ArmKey::generate().unwrap();
    key.write_new(&path).unwrap();
    (key, path)
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The controller process on `served`, `scene` through the hardware
/// backend with `extra` arguments, into `out`: its exit status and stderr.
fn controller(root: &Path, served: &moment_servo::cell::SimServe, key: &Path, extra: &[&str], out: &Path) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args(["run", "scenes/task1.toml", "--method", "nn", "--backend", "hardware", "--key"])
        .arg(key)
        .args(["--arm", &format!("udp://{}", served.arm.addr()), "--camera", &format!("sim://{}", served.camera.addr())])
        // This VM deschedules processes for tens of ms even when idle (35 ms
        // measured); the simulated arm runs on its cycle clock, the link
        // timeout is the controller's wall clock.
        .args(["--link-timeout-ms", "500"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// `serve-sim` as a user starts it: its addresses on stdout, then what it
/// serves and, at exit, the arm's status and counters, all as sentences.
#[test]
fn serve_sim_speaks_to_its_user_in_sentences() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args(["serve-sim", "task1", "--ideal-camera", "--camera-latency-ms", "20", "--duration-s", "0.5"])
        .output()
        .unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{said}");
    assert!(said.contains("arm udp://") && said.contains("counters: "), "{said}");
    support::assert_user_text("serve-sim", &said);
}

/// The in-process run of Task 1, `extra` its camera's arguments, into `out`.
fn in_process(root: &Path, extra: &[&str], out: &Path) {
    let run = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args(["run", "scenes/task1.toml", "--method", "nn", "--renderer", "cpu"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let said = format!("{}{}", String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
    support::assert_user_text("run --backend sim", &said);
}

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

/// Task 1 through the hardware backend, the camera's frames 0, 30, 60 and
/// 100 ms old (+- 10 ms of jitter beyond 0), and fresh but every fourth
/// one 100 ms late (its step misses its deadline), against the same task
/// run in process. Each converges; the loop keeps its clock (its time is the
/// arm's: each run converges within 15 % of the in-process run's time, so
/// it is not the count of periods of a loop whose steps overran; with slow
/// steps, in up to 35 % more, as the arm waits out each slow step once the
/// command before it has expired); its path
/// is within 5 % of the in-process run's length (the path ratio here is
/// path length over the in-process run's); the run without latency ends
/// within 1 mm and 0.1 deg of the in-process run's final pose, and every
/// run's median latency is at least the camera's. Prints the table.
#[test]
fn task1_converges_through_the_hardware_backend_at_each_camera_latency() {
    let _one = serial();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let tmp = std::env::temp_dir().join(format!("moment-servo-hw-sim-{}", std::process::id()));
    let (key, key_path) = key_file(&tmp, "arm.key");
    let dir_sim = tmp.join("sim");
    in_process(root, &["--ideal-camera"], &dir_sim);
    let sim = summary(&dir_sim);
    let mut table = vec![format!(
        "in process: {} at {:.2} s, pose error {:.3} mm {:.3} deg, path {:.4} m",
        sim["reason"],
        f(&sim, "time_s"),
        f(&sim, "final_pose_error_mm"),
        f(&sim, "final_pose_error_deg"),
        f(&sim, "path_length_m")
    )];
    table.push("| camera latency | outcome | time | path / in-process | path / straight | latency median, max | deadline misses |".into());
    table.push("|---|---|---|---|---|---|---|".into());
    let mut failures = Vec::new();
    // (latency, jitter, every n-th frame 100 ms late): the last row's
    // slow steps miss their deadlines.
    for (latency_ms, jitter_ms, slow_every) in [(0u64, 0u64, 0u64), (30, 10, 0), (60, 10, 0), (100, 10, 0), (0, 0, 4)] {
        let timing = CameraTiming {
            latency: Duration::from_millis(latency_ms),
            jitter: Duration::from_millis(jitter_ms),
            slow_every,
            slow: Duration::from_millis(100),
            ..CameraTiming::default()
        };
        let cfg = SimServeConfig { key: key.clone(), ideal_camera: true, camera_timing: timing, ..SimServeConfig::default() };
        let served = serve_sim(&scene, &cfg).unwrap();
        let jitter = if jitter_ms > 0 { format!(" +- {jitter_ms}") } else { String::new() };
        let slow = if slow_every > 0 { format!(", every {slow_every}th frame 100 ms late") } else { String::new() };
        let name = format!("{latency_ms}{jitter} ms{slow}");
        let dir = tmp.join(format!("hardware_{latency_ms}ms_{slow_every}"));
        let (ok, err) = controller(root, &served, &key_path, &["--ideal-camera", "--max-latency-ms", "1000"], &dir);
        assert!(ok, "{err}");
        support::assert_user_text("run --backend hardware", &err);
        assert!(err.contains("arm round trip p50 "), "the link report has no measured round trip:\n{err}");
        let snap = served.arm.snapshot().unwrap();
        drop(served);
        let hw = summary(&dir);
        let ratio = f(&hw, "path_length_m") / f(&sim, "path_length_m");
        table.push(format!(
            "| {name} | {} | {:.2} s | {ratio:.4} | {:.4} | {:.1}, {:.1} ms | {} of {} |",
            hw["reason"],
            f(&hw, "time_s"),
            f(&hw, "path_ratio"),
            f(&hw, "latency_median_s") * 1e3,
            f(&hw, "latency_max_s") * 1e3,
            hw["deadline_misses"],
            hw["steps"]
        ));
        eprintln!("{name}: arm server {:?}", snap.state.counters);
        eprintln!(
            "  controller: {}",
            err.lines().filter(|l| l.starts_with("clock") || l.starts_with("link")).collect::<Vec<_>>().join("\n  ")
        );
        let t_ratio = f(&hw, "time_s") / f(&sim, "time_s");
        if hw["reason"] != "converged" {
            failures.push(format!("{name}: {} ({})", hw["reason"], hw["detail"]));
        }
        // A slow step outlasts its predecessor's command (valid 2 T), and the
        // arm waits for the next: more real time, along the same path.
        let t_max = if slow_every > 0 { 1.35 } else { 1.15 };
        if !((0.85..=t_max).contains(&t_ratio) && (0.95..=1.05).contains(&ratio)) {
            failures.push(format!("{name}: time {t_ratio:.3} and path {ratio:.4} of the in-process run's"));
        }
        if f(&hw, "latency_median_s") < (latency_ms.saturating_sub(jitter_ms)) as f64 / 1e3 {
            failures.push(format!("{name}: median latency {} s", hw["latency_median_s"]));
        }
        if snap.state.counters.watchdog_trips != 0 || snap.state.counters.handshakes != 1 {
            failures.push(format!("{name}: {:?}", snap.state.counters));
        }
        if slow_every > 0 && hw["deadline_misses"].as_u64().unwrap_or(0) * slow_every < hw["steps"].as_u64().unwrap_or(0) / 2 {
            failures.push(format!("{name}: only {} deadlines missed", hw["deadline_misses"]));
        }
        if latency_ms == 0 && slow_every == 0 {
            let ((p1, q1, t1), (p2, q2, t2)) = (last_pose(&dir.join("log.csv")), last_pose(&dir_sim.join("log.csv")));
            let (dp_mm, dr_deg) = ((p1 - p2).norm() * 1000.0, q1.angle_to(&q2).to_degrees());
            eprintln!("final camera poses (at {t1} s and {t2} s) differ by {dp_mm:.3} mm and {dr_deg:.4} deg");
            if !(dp_mm <= 1.0 && dr_deg <= 0.1) {
                failures.push(format!("0 ms: final poses {dp_mm} mm, {dr_deg} deg apart"));
            }
        }
    }
    eprintln!("{}", table.join("\n"));
    assert!(failures.is_empty(), "{failures:#?}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Task 1 on realistic frames: `serve-sim`'s camera streams the scene's
/// camera model (the JAI CM-030 GE's frames, Mono8, seeded as the
/// in-process run's), which the controller segments as the model's own
/// pipeline does. The run converges within the sweep's success bound (1 mm,
/// 1 deg) of the desired pose, with its path ratio (over the straight
/// line) within 5 % of the in-process run's, as golden in
/// tests/golden/servo/outcomes_jai.json (`servo_golden_jai` asserts it).
/// One run: whole frames cost 0.1-0.3 s each in the test profile, so the
/// steps overrun and the loop keeps its clock through them.
#[test]
fn realistic_frames_through_the_hardware_backend_converge_like_the_in_process_run() {
    let _one = serial();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let tmp = std::env::temp_dir().join(format!("moment-servo-hw-real-{}", std::process::id()));
    let (key, key_path) = key_file(&tmp, "arm.key");
    let served = serve_sim(&scene, &SimServeConfig { key, ..SimServeConfig::default() }).unwrap();
    let (ok, err) = controller(root, &served, &key_path, &["--max-latency-ms", "2000"], &tmp.join("out"));
    assert!(ok, "{err}");
    let snap = served.arm.snapshot().unwrap();
    drop(served);
    let hw = summary(&tmp.join("out"));
    let golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("tests/golden/servo/outcomes_jai.json")).unwrap()).unwrap();
    let sim = golden.as_array().unwrap().iter().find(|g| g["scene"] == "task1" && g["method"] == "nn").unwrap();
    eprintln!(
        "hardware backend, realistic frames: {} at {:.2} s, pose error {:.3} mm {:.3} deg, path ratio {:.4}; \
         latency median {:.1} ms, max {:.1} ms; {} of {} deadlines missed",
        hw["reason"],
        f(&hw, "time_s"),
        f(&hw, "final_pose_error_mm"),
        f(&hw, "final_pose_error_deg"),
        f(&hw, "path_ratio"),
        f(&hw, "latency_median_s") * 1e3,
        f(&hw, "latency_max_s") * 1e3,
        hw["deadline_misses"],
        hw["steps"]
    );
    eprintln!("in process (golden): {} at {:.2} s, path ratio {:.4}", sim["reason"], f(sim, "time_s"), f(sim, "path_ratio"));
    eprintln!("controller: {}", err.lines().filter(|l| l.starts_with("clock") || l.starts_with("arm")).collect::<Vec<_>>().join("\n  "));
    assert_eq!(hw["reason"], "converged", "{err}");
    assert_eq!(hw["reason"], sim["reason"]);
    assert!(f(&hw, "final_pose_error_mm") <= 1.0 && f(&hw, "final_pose_error_deg") <= 1.0);
    let ratio = f(&hw, "path_ratio") / f(sim, "path_ratio");
    assert!((0.95..=1.05).contains(&ratio), "path ratio {} against {}", hw["path_ratio"], sim["path_ratio"]);
    assert_eq!(snap.state.counters.watchdog_trips, 0);
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A camera whose frames are 100 ms old, a controller whose bound is 60 ms:
/// the run stops `latency_bound` at its first step, before any command
/// moves the arm, and its log holds that step with the frame's age.
#[test]
fn a_frame_beyond_the_latency_bound_stops_the_run_before_the_arm_moves() {
    let _one = serial();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let tmp = std::env::temp_dir().join(format!("moment-servo-hw-latency-{}", std::process::id()));
    let (key, key_path) = key_file(&tmp, "arm.key");
    let timing = CameraTiming { latency: Duration::from_millis(100), ..CameraTiming::default() };
    let served =
        serve_sim(&scene, &SimServeConfig { key, ideal_camera: true, camera_timing: timing, ..SimServeConfig::default() }).unwrap();
    let q0 = served.arm.wait_for(Duration::from_secs(2), |_| true).unwrap().state.q_rad;
    let (ok, err) = controller(root, &served, &key_path, &["--ideal-camera", "--max-latency-ms", "60"], &tmp.join("out"));
    assert!(ok, "a stopped run is a result: {err}");
    let hw = summary(&tmp.join("out"));
    eprintln!("{}: {}", hw["reason"], hw["detail"]);
    assert_eq!(hw["reason"], "latency_bound", "{err}");
    assert_eq!(hw["steps"], 0);
    let log = std::fs::read_to_string(tmp.join("out/log.csv")).unwrap();
    let (head, rows): (Vec<&str>, Vec<&str>) = (log.lines().next().unwrap().split(',').collect(), log.lines().skip(1).collect());
    assert_eq!(rows.len(), 1, "one step logged");
    let at = head.iter().position(|h| *h == "latency_s").unwrap();
    let age: f64 = rows[0].split(',').nth(at).unwrap().parse().unwrap();
    assert!(age >= 0.1, "the frame's age {age} s");
    std::thread::sleep(Duration::from_millis(200));
    assert!(served.arm.trace().iter().all(|t| t.qd_out_rad_s.iter().all(|v| *v == 0.0)), "the drives were commanded");
    let s = served.arm.snapshot().unwrap().state;
    let moved = s.q_rad.iter().zip(&q0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(moved < 1e-3, "the arm moved {moved} rad");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A keyed simulated arm: a controller holding another key, and one holding
/// none, are refused at the handshake; nothing is accepted and nothing moves.
#[test]
fn a_controller_without_the_arms_key_is_refused_without_motion() {
    let _one = serial();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let tmp = std::env::temp_dir().join(format!("moment-servo-hw-key-{}", std::process::id()));
    let (key, _) = key_file(&tmp, "arm.key");
    let (_, wrong) = key_file(&tmp, "wrong.key");
    let served = serve_sim(&scene, &SimServeConfig { key, ideal_camera: true, ..SimServeConfig::default() }).unwrap();
    let q0 = served.arm.wait_for(std::time::Duration::from_secs(2), |_| true).unwrap().state.q_rad;
    let attempt = |key: Option<&Path>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_moment-servo"));
        cmd.current_dir(root).args(["run", "scenes/task1.toml", "--ideal-camera", "--method", "nn", "--backend", "hardware"]);
        cmd.args(["--arm", &format!("udp://{}", served.arm.addr()), "--camera", &format!("sim://{}", served.camera.addr())]);
        if let Some(k) = key {
            cmd.arg("--key").arg(k);
        }
        let out = cmd.arg("--out").arg(tmp.join("out")).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    for (name, key) in [("wrong key", Some(wrong.as_path())), ("no key", None)] {
        let (code, err) = attempt(key);
        eprintln!("{name}: exit {code:?}: {}", err.trim());
        assert_eq!(code, Some(2), "{name}: {err}");
        assert!(err.contains("no answer to the handshake"), "{name}: {err}");
    }
    let s = served.arm.snapshot().unwrap().state;
    eprintln!("arm after both: {:?}", s.counters);
    assert_eq!((s.counters.commands_accepted, s.counters.requests_accepted, s.counters.handshakes), (0, 0, 0));
    assert!(s.counters.bad_mac >= 2, "the hellos were counted: {:?}", s.counters);
    assert!(!s.status.enabled && !s.status.connected);
    // The drives were never given a velocity; the rapier arm only settles
    // under its joint motors (tens of microradians).
    assert!(served.arm.trace().iter().all(|t| t.qd_out_rad_s.iter().all(|v| *v == 0.0)), "the drives were commanded");
    let settled = s.q_rad.iter().zip(&q0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(settled < 1e-3, "the arm moved {settled} rad");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The controller process killed mid-run: the simulated arm (its watchdog on
/// the cycle clock, 100 ms) latches a watchdog fault and comes to rest within
/// the arm's stop bound, and stays there.
#[test]
fn a_killed_controller_stops_the_simulated_arm_within_the_stop_bound() {
    let _one = serial();
    use moment_servo_arm::FaultCode;
    use std::time::{Duration, Instant};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let out = std::env::temp_dir().join(format!("moment-servo-hw-kill-{}", std::process::id()));
    let (key, key_path) = key_file(&out, "arm.key");
    let cfg = SimServeConfig { key, ideal_camera: true, ..SimServeConfig::default() };
    let served = serve_sim(&scene, &cfg).unwrap();
    let robot = served.world.lock().unwrap().robot.clone();
    let bound = cfg.safety(&robot).stop_bound();
    let mut child = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args([
            "run",
            "scenes/task1.toml",
            "--ideal-camera",
            "--method",
            "nn",
            "--backend",
            "hardware",
            "--link-timeout-ms",
            "500",
            "--key",
        ])
        .arg(&key_path)
        .args(["--arm", &format!("udp://{}", served.arm.addr()), "--camera", &format!("sim://{}", served.camera.addr())])
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Mid-run: 2 s of accepted commands at 500 Hz, the arm moving.
    let moving = served.arm.wait_for(Duration::from_secs(30), |s| s.state.counters.commands_accepted > 1000);
    let speed = |s: &moment_servo_link::arm_server::ServerSnapshot| s.state.qd_rad_s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let moving = moving.expect("the run never got going");
    assert!(speed(&moving) > 1e-3, "the arm is not moving: {:?}", moving.state.qd_rad_s);
    child.kill().unwrap();
    let killed = Instant::now();
    let _ = child.wait();
    let faulted =
        served.arm.wait_for(Duration::from_secs(5), |s| s.state.status.fault == Some(FaultCode::Watchdog)).expect("no watchdog fault");
    let t_fault = killed.elapsed();
    let still = served
        .arm
        .wait_for(Duration::from_secs(5), |s| speed(s) < 1e-4 && s.state.qd_out_rad_s.iter().all(|v| *v == 0.0))
        .expect("never at rest");
    let t_still = killed.elapsed();
    eprintln!(
        "controller killed at {:.3} rad/s: watchdog fault after {t_fault:?}, at rest after {t_still:?} (bound {bound:?})",
        speed(&moving)
    );
    assert!(!faulted.state.status.command_active);
    assert!(t_still <= bound + Duration::from_millis(50), "{t_still:?} > {bound:?}");
    // And it stays at rest.
    let q0 = still.state.q_rad.clone();
    std::thread::sleep(Duration::from_millis(300));
    let later = served.arm.snapshot().unwrap();
    let moved = later.state.q_rad.iter().zip(&q0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(moved < 1e-5, "moved {moved} rad after the stop");
    let _ = std::fs::remove_dir_all(&out);
}

/// Soak: a keyed `serve-sim` arm commanded through the fault proxy (5 %
/// loss, 5 % duplication, 5 % reordering both ways) for 10 minutes
/// (`MS_SOAK_S` seconds), a slow sinusoid on every joint at 50 Hz. Prints
/// commands accepted and rejected by kind, faults (expected 0) and the arm's
/// measured round trip p50, p99, p99.9. The arm runs on the wall clock (to
/// measure round trips in wall time), so on a loaded machine a starved
/// server can trip its watchdog: such a fault is counted, reset and the soak
/// goes on; the test fails on any at the end. Run it on an idle machine with
/// `cargo test --release -p moment-servo --features hardware --test hardware_sim soak -- --ignored --nocapture`.
#[test]
#[ignore = "10 minutes; run by hand (see its doc)"]
fn soak_through_the_fault_proxy() {
    use moment_servo_arm::Arm;
    use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
    use moment_servo_link::arm_server::ArmClock;
    use moment_servo_link::proxy::{FaultProxy, LinkFaults, ProxyConfig};
    use std::time::{Duration, Instant};
    let _one = serial();
    let secs: f64 = std::env::var("MS_SOAK_S").ok().and_then(|s| s.parse().ok()).unwrap_or(600.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let tmp = std::env::temp_dir().join(format!("moment-servo-soak-{}", std::process::id()));
    let (key, _) = key_file(&tmp, "arm.key");
    // On the wall clock, so that the arm measures round trips in wall time.
    let served =
        serve_sim(&scene, &SimServeConfig { key: key.clone(), clock: ArmClock::Wall, ideal_camera: true, ..SimServeConfig::default() })
            .unwrap();
    let faults = LinkFaults { drop: 0.05, duplicate: 0.05, reorder: 0.05, reorder_delay: Duration::from_millis(3), ..LinkFaults::NONE };
    let proxy = FaultProxy::spawn(served.arm.addr(), ProxyConfig::symmetric(2026, faults)).unwrap();
    let cfg = UdpArmConfig { key, link_timeout: Duration::from_millis(500), ..UdpArmConfig::new(proxy.addr(), scene.robot.dof()) };
    let mut arm = UdpArm::connect(cfg).expect("connect through the proxy");
    arm.enable().unwrap();
    let first = arm.wait_state(0, Duration::from_secs(2)).unwrap();
    if !first.status.homed {
        arm.home().unwrap();
    }
    let t0 = Instant::now();
    let mut rtt_us = Vec::new();
    let mut last_seq = 0;
    let mut link_errors = 0u64;
    let mut faults = Vec::new();
    while t0.elapsed().as_secs_f64() < secs {
        let t = t0.elapsed().as_secs_f64();
        let qd: Vec<f64> = (0..first.joint_count()).map(|j| 0.05 * (2.0 * std::f64::consts::PI * t / 20.0 + j as f64).sin()).collect();
        match arm.state() {
            Ok(s) => {
                if s.sequence > last_seq
                    && let Some(l) = s.last_command_latency
                {
                    rtt_us.push(l.as_secs_f64() * 1e6);
                    last_seq = s.sequence;
                }
                if let Some(f) = s.status.fault {
                    // Counted, then recovered from, so that one fault does not end the soak.
                    eprintln!("fault {f:?} at {t:.1} s; arm overruns so far {}", s.counters.overrun_cycles);
                    faults.push(t);
                    arm.reset().unwrap();
                    arm.enable().unwrap();
                }
            }
            Err(_) => link_errors += 1,
        }
        arm.command_joint_velocity(&qd, Duration::from_millis(100)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    arm.stop().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let c = served.arm.snapshot().unwrap().state.counters;
    rtt_us.sort_by(f64::total_cmp);
    let q = |p: f64| rtt_us[((rtt_us.len() - 1) as f64 * p).round() as usize];
    let rejected: Vec<String> = moment_servo_arm::ArmCounters::NAMES[2..=21]
        .iter()
        .filter_map(|n| c.get(n).filter(|v| *v > 0).map(|v| format!("{n} {v}")))
        .collect();
    eprintln!(
        "soak {secs:.0} s through 5 % loss, duplication and reordering: {} commands accepted, {} rejected ({}); \
         watchdog trips {} (at {faults:.1?} s), arm cycle overruns {}; proxy to arm {:?}, to controller {:?}; \
         arm round trip over {} samples: p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; controller saw {link_errors} link timeouts; {:?}",
        c.commands_accepted,
        c.rejected(),
        rejected.join(", "),
        c.watchdog_trips,
        c.overrun_cycles,
        proxy.to_arm(),
        proxy.to_controller(),
        rtt_us.len(),
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0),
        arm.link_stats(),
    );
    assert_eq!(c.watchdog_trips, 0);
    let _ = std::fs::remove_dir_all(&tmp);
}
