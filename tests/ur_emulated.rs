//! The UR driver (moment_servo_link::ur) against the emulated UR
//! (moment_servo::cell::ur), in this process, each test on a loopback
//! address of its own at UR's own ports: bring-up through the dashboard,
//! the speedj program following the driver's velocities, the 500 Hz
//! stream, and each way the controller can fail (a refused recipe, a
//! protective stop, a dropped connection, a stalled stream, the program's
//! own watchdog) ending with its own named reason and the arm at rest.

#![cfg(feature = "sim")]

use moment_servo::cell::ur::{UrEmulatorConfig, UrServe, serve_ur};
use moment_servo_link::driver::JointDriver;
use moment_servo_link::ur::driver::{UrConfig, UrDriver, UrError};
use moment_servo_link::ur::rtde::{Incoming, RtdeClient, RtdeError, Value};
use moment_servo_link::ur::script::status;
use moment_servo_workbench::scene::Scene;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::time::{Duration, Instant};

/// Task 1's UR5e behind an emulated UR on 127.0.0.`last`.
fn emulate(last: u8) -> (UrServe, IpAddr) {
    let host = IpAddr::from([127, 0, 0, last]);
    let scene = Scene::open_on(Path::new("task1"), Some(Path::new("ur5e"))).unwrap();
    (serve_ur(&scene, &UrEmulatorConfig::new(host), SocketAddr::new(host, 0), 1, true).unwrap(), host)
}

/// The driver's configuration for `host`, its bounds widened for a loaded
/// test host: no data package for 300 ms is a fault, the program's
/// watchdog is 300 ms (50 ms and 50 ms on a real arm). The tests of those
/// two faults wait long enough for them.
fn config(host: IpAddr) -> UrConfig {
    let mut c = UrConfig::new(host);
    c.stale_after = Duration::from_millis(300);
    c.program.watchdog_cycles = 150;
    c
}

/// Waits (at most 2 s) until the emulated arm is at rest: no joint moves
/// 1e-6 rad over 20 ms.
fn at_rest(cell: &UrServe) -> bool {
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        let a = cell.ur.q().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        if cell.ur.q().unwrap().iter().zip(&a).all(|(x, y)| (x - y).abs() < 1e-6) {
            return true;
        }
    }
    false
}

/// Drives `cycles` cycles of `qd` at the driver's period; the first error ends it.
fn drive(d: &mut UrDriver, qd: [f64; 6], cycles: usize) -> Result<[f64; 6], String> {
    let mut q = [0.0; 6];
    let mut next = Instant::now();
    for _ in 0..cycles {
        let r = d.read().map_err(|e| e.to_string())?;
        q.copy_from_slice(&r.q_rad);
        d.write_velocity(&qd).map_err(|e| e.to_string())?;
        next += d.period();
        if let Some(w) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    Ok(q)
}

/// Reads until the driver fails (at most `timeout`), sending zeros; its error.
fn until_failure(d: &mut UrDriver, timeout: Duration) -> String {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        if let Err(e) = d.read() {
            return e.to_string();
        }
        let _ = d.write_velocity(&[0.0; 6]);
        std::thread::sleep(d.period());
    }
    panic!("the driver saw no failure within {timeout:?}");
}

#[test]
fn the_driver_brings_the_arm_up_and_the_program_follows_it() {
    let (cell, host) = emulate(21);
    assert_eq!(cell.ur.modes().unwrap().0.name(), "POWER_OFF");
    let q0 = cell.ur.q().unwrap();
    let mut d = UrDriver::connect(config(host)).unwrap();
    assert_eq!(cell.ur.modes().unwrap().0.name(), "RUNNING");
    assert_eq!(d.controller_version.0, 5);
    // 0.5 s of 0.2 rad/s on joint 1 and -0.1 on joint 6: the program ramps
    // the leading joint at 8 rad/s^2 and the other in proportion, so the
    // motion keeps its direction whatever the host's timing.
    drive(&mut d, [0.2, 0.0, 0.0, 0.0, 0.0, -0.1], 250).unwrap();
    let q = drive(&mut d, [0.0; 6], 50).unwrap();
    assert!(at_rest(&cell), "the arm did not stop");
    let (m1, m6) = (q[0] - q0[0], q[5] - q0[5]);
    assert!(m1 > 0.05, "joint 1 moved {m1} rad");
    assert!((m6 / m1 + 0.5).abs() < 0.02, "joint 6 moved {m6} rad for joint 1's {m1}");
    assert!(q[1..5].iter().zip(&q0[1..5]).all(|(a, b)| (a - b).abs() < 1e-3));
    // At rest, what the driver reads is the emulator's arm.
    let r = d.read().unwrap();
    let e = cell.ur.q().unwrap();
    assert!(r.q_rad.iter().zip(&e).all(|(a, b)| (a - b).abs() < 1e-6), "{:?} vs {e:?}", r.q_rad);
    assert!(d.fault().lock().unwrap().is_none());
    // Dropped while moving, the driver sends the stop program: the arm comes to rest.
    drive(&mut d, [0.2, 0.0, 0.0, 0.0, 0.0, 0.0], 50).unwrap();
    drop(d);
    assert!(at_rest(&cell), "still moving after the driver went");
}

#[test]
fn the_500_hz_stream_steps_by_one_cycle() {
    let (_cell, host) = emulate(22);
    let mut c = RtdeClient::connect(SocketAddr::new(host, 30004), Duration::from_secs(2)).unwrap();
    c.negotiate(2).unwrap();
    let r = c.setup_outputs(&["timestamp", "actual_q", "robot_mode"], 500.0).unwrap();
    assert_eq!(r.payload_len(), 8 + 48 + 4);
    c.start().unwrap();
    let (mut stamps, mut arrivals) = (Vec::new(), Vec::new());
    while stamps.len() < 1000 {
        if let Some(Incoming::Data(v)) = c.receive(Duration::from_secs(1)).unwrap() {
            arrivals.push(Instant::now());
            let Value::Double(t) = v[0] else { panic!("{v:?}") };
            stamps.push(t);
        }
    }
    // Every package, one controller cycle after the one before.
    for w in stamps.windows(2) {
        assert!(((w[1] - w[0]) - 0.002).abs() < 1e-9, "{} then {}", w[0], w[1]);
    }
    let mut ms: Vec<f64> = arrivals.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e3).collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "RTDE at 500 Hz, {} packages: period median {:.3} ms, 99th percentile {:.3} ms, max {:.3} ms",
        stamps.len(),
        ms[ms.len() / 2],
        ms[(ms.len() - 1) * 99 / 100],
        ms[ms.len() - 1]
    );
    c.pause().unwrap();
}

#[test]
fn recipes_the_controller_refuses_are_named() {
    let (_cell, host) = emulate(23);
    let rtde = SocketAddr::new(host, 30004);
    let mut c = RtdeClient::connect(rtde, Duration::from_secs(2)).unwrap();
    c.negotiate(2).unwrap();
    let e = c.setup_outputs(&["timestamp", "actual_qq"], 500.0).unwrap_err().to_string();
    assert!(e.contains("actual_qq") && e.contains("NOT_FOUND"), "{e}");
    let e = c.setup_outputs(&["timestamp"], 1000.0).unwrap_err();
    assert!(matches!(e, RtdeError::Message { .. }), "{e}");
    // Another client already writes the driver's command counter.
    let mut other = RtdeClient::connect(rtde, Duration::from_secs(2)).unwrap();
    other.negotiate(2).unwrap();
    other.setup_inputs(&["input_int_register_24"]).unwrap();
    let e = UrDriver::connect(config(host)).err().expect("the driver must refuse");
    assert!(matches!(e, UrError::Rtde(RtdeError::Recipe { .. })), "{e}");
    let e = e.to_string();
    eprintln!("refused recipe: {e}");
    assert!(e.contains("input_int_register_24") && e.contains("IN_USE"), "{e}");
}

#[test]
fn a_protective_stop_ends_the_drive_by_name_and_stops_the_arm() {
    let (cell, host) = emulate(24);
    let mut d = UrDriver::connect(config(host)).unwrap();
    drive(&mut d, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0], 100).unwrap();
    cell.ur.protective_stop("a test's collision");
    let e = until_failure(&mut d, Duration::from_secs(1));
    eprintln!("protective stop: {e}");
    assert!(e.contains("PROTECTIVE_STOP"), "{e}");
    assert!(d.fault().lock().unwrap().as_deref().unwrap().contains("PROTECTIVE_STOP"));
    // At 10 rad/s^2 from 0.3 rad/s: at rest within 15 cycles.
    assert!(at_rest(&cell));
}

#[test]
fn a_dropped_connection_ends_the_drive_by_name() {
    let (cell, host) = emulate(25);
    let mut d = UrDriver::connect(config(host)).unwrap();
    drive(&mut d, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], 50).unwrap();
    cell.ur.drop_connections();
    let e = until_failure(&mut d, Duration::from_secs(1));
    eprintln!("dropped connection: {e}");
    assert!(e.contains("dropped the RTDE connection"), "{e}");
    // Without commands the program's watchdog stops the arm.
    assert!(at_rest(&cell));
    let (_, safety, st) = cell.ur.modes().unwrap();
    assert_eq!((safety.name(), st), ("PROTECTIVE_STOP", status::WATCHDOG));
}

#[test]
fn a_stalled_stream_ends_the_drive_by_name() {
    let (cell, host) = emulate(26);
    let mut d = UrDriver::connect(config(host)).unwrap();
    drive(&mut d, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], 50).unwrap();
    cell.ur.pause_streaming(true);
    let e = until_failure(&mut d, Duration::from_secs(2));
    eprintln!("stalled stream: {e}");
    assert!(e.contains("stopped streaming"), "{e}");
}

#[test]
fn the_programs_watchdog_stops_the_arm_when_the_commands_stop() {
    let (cell, host) = emulate(27);
    let mut d = UrDriver::connect(config(host)).unwrap();
    drive(&mut d, [0.2, 0.0, 0.0, 0.0, 0.0, 0.0], 50).unwrap();
    // The driver keeps reading but sends nothing: the counter goes stale.
    let until = Instant::now() + Duration::from_secs(3);
    let e = loop {
        match d.read() {
            Err(e) => break e.to_string(),
            Ok(_) if Instant::now() > until => panic!("no watchdog within 3 s"),
            Ok(_) => std::thread::sleep(d.period()),
        }
    };
    eprintln!("program watchdog: {e}");
    assert!(e.contains("watchdog"), "{e}");
    assert_eq!(cell.ur.modes().unwrap().2, status::WATCHDOG);
    assert!(cell.ur.events().iter().any(|ev| ev.contains("watchdog fired")));
}

/// `serve-sim --emulate ur` refuses, by name and before binding anything,
/// an arm that is not a UR, an address beyond loopback, and the arm
/// server's options; `serve-arm` refuses a driver URI it cannot read.
#[test]
fn the_commands_refuse_what_they_cannot_serve() {
    let cmd = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_moment-servo")).args(args).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let base = ["serve-sim", "task1", "--emulate", "ur", "--duration-s", "1"];
    let (code, err) = cmd(&[&base[..], &["--bind", "127.0.0.28"]].concat());
    assert!(code == Some(2) && err.contains("needs a UR arm (--robot ur5e)"), "{err}");
    let (code, err) = cmd(&[&base[..], &["--robot", "ur5e", "--bind", "10.1.2.3"]].concat());
    assert!(code == Some(2) && err.contains("loopback addresses only"), "{err}");
    let (code, err) = cmd(&[&base[..], &["--robot", "ur5e", "--bind", "127.0.0.28", "--insecure"]].concat());
    assert!(code == Some(2) && err.contains("the arm server's"), "{err}");
    let (code, err) = cmd(&["serve-arm", "--driver", "ur://robot.local"]);
    assert!(code == Some(2) && err.contains("HOST must be an IP address"), "{err}");
    let (code, err) = cmd(&["serve-arm", "--driver", "kuka://127.0.0.1"]);
    assert!(code == Some(2) && err.contains("expected one of ur://, franka://"), "{err}");
    let (code, err) = cmd(&["serve-arm", "--driver", "franka://127.0.0.1?speed=2", "--robot", "fr3"]);
    assert!(code == Some(2) && err.contains("`speed` must be in (0, 1]"), "{err}");
}
