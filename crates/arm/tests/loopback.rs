//! The hardware path end to end on loopback: the UDP arm client against the arm
//! server over a kinematic driver, with and without a fault-injection proxy.
//!
//! Every test prints what it measured (run with `--nocapture` to see it). The
//! tests of one file run one at a time (a lock), so that their timings do not
//! disturb each other on a small machine.
#![cfg(feature = "client")]

use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
use moment_servo_arm::{Arm, ArmError, FaultCode};
use moment_servo_link::arm_server::{ArmServer, ArmServerConfig, ArmServerHandle, ServerSnapshot, TraceSample};
use moment_servo_link::driver::{EStopInput, KinematicDriver};
use moment_servo_link::key::ArmKey;
use moment_servo_link::protocol::{self, CommandMsg, Handshake, Message, RequestAction, RequestMsg, RequestResult, SessionLink, StateMsg};
use moment_servo_link::proxy::{FaultProxy, LinkFaults, ProxyConfig};
use moment_servo_link::safety::SafetyConfig;
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

const P: Duration = Duration::from_millis(2); // 500 Hz
const TAU_S: f64 = 0.005; // drive lag
const CHILD_ENV: &str = "MS_CHILD_ARM_ADDR";

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The PUMA 260 defaults, with UR's 20 ms watchdog: for the tests that measure
/// the watchdog.
fn safety() -> SafetyConfig {
    SafetyConfig::puma260(P)
}

/// For the tests that are not about the watchdog's timing: a 250 ms watchdog
/// and generous freshness. A shared 2-core test machine under load stalls a
/// sleeping thread by up to ~80 ms (measured while other builds ran), which
/// trips a 20 ms watchdog as it should, and would make those tests test the
/// machine instead of what they name.
fn relaxed() -> SafetyConfig {
    SafetyConfig { watchdog: Duration::from_millis(250), max_validity: Duration::from_millis(300), max_command_age: 200, ..safety() }
}

fn start(homed: bool, q0: Vec<f64>) -> (ArmServerHandle, EStopInput) {
    start_with(relaxed(), homed, q0)
}

fn start_with(cfg: SafetyConfig, homed: bool, q0: Vec<f64>) -> (ArmServerHandle, EStopInput) {
    let d = KinematicDriver::new(q0, P, TAU_S);
    let estop = d.estop_input();
    let d = if homed { d.homed() } else { d };
    let h = ArmServer::new(d, ArmServerConfig::loopback(cfg)).expect("server").spawn().expect("spawn");
    (h, estop)
}

fn connect(addr: SocketAddr) -> UdpArm {
    let mut cfg = UdpArmConfig::new(addr, 6);
    cfg.max_wire_validity = Duration::from_millis(200);
    cfg.link_timeout = Duration::from_millis(500);
    UdpArm::connect(cfg).expect("connect")
}

fn ready_arm(addr: SocketAddr) -> UdpArm {
    let mut arm = connect(addr);
    arm.enable().expect("enable");
    arm.home().expect("home");
    arm
}

fn at_speed(h: &ArmServerHandle, v: &[f64]) -> ServerSnapshot {
    match h.wait_for(Duration::from_secs(5), |s| s.state.qd_rad_s.iter().zip(v).all(|(a, b)| (a - b).abs() < 1e-3)) {
        Some(s) => s,
        None => panic!("arm never reached the commanded speed: {:#?}", h.snapshot()),
    }
}

/// Waits until the arm runs at `v`; `None` if the watchdog tripped first (with
/// UR's 20 ms watchdog, a host stall of the controller's thread does that).
fn speed_or_fault(h: &ArmServerHandle, v: &[f64]) -> Option<ServerSnapshot> {
    let s = h.wait_for(Duration::from_secs(5), |s| {
        s.state.status.fault.is_some() || s.state.qd_rad_s.iter().zip(v).all(|(a, b)| (a - b).abs() < 1e-3)
    });
    match s {
        Some(s) if s.state.status.fault.is_none() => Some(s),
        Some(_) => None,
        None => panic!("arm never reached the commanded speed: {:#?}", h.snapshot()),
    }
}

fn still(s: &TraceSample) -> bool {
    s.qd_rad_s.iter().all(|v| v.abs() < 1e-3) && s.qd_out_rad_s.iter().all(|v| *v == 0.0)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// What a stop after a dead controller looked like, from the server's trace.
struct StopReport {
    fault_after: Duration,
    standstill_after: Duration,
    peak_out_decel: f64,
    peak_measured_decel: f64,
    ratio_drift: f64,
}

/// The stop is timed from the cycle in which the server accepted the
/// controller's last command, on the arm's clock. `dead_at`, taken by this
/// test just before the controller is abandoned or killed, is only near it: a
/// stall of this test's thread right after it would count as the watchdog's
/// time (a clean CI run once saw the fault 96 ms after `dead_at`, the server
/// cycling every 3.3 ms at worst).
fn stop_report(trace: &[TraceSample], dead_at: Duration) -> StopReport {
    let after: Vec<&TraceSample> = trace.iter().filter(|s| s.arm_time >= dead_at).collect();
    let fault = after.iter().find(|s| s.status.fault == Some(FaultCode::Watchdog)).expect("no watchdog fault in the trace");
    let standstill = after.iter().find(|s| s.arm_time >= fault.arm_time && still(s)).expect("never came to rest");
    let first_with_last_count = trace.iter().position(|s| s.commands_accepted == fault.commands_accepted).expect("the fault sample itself");
    let silent_at = if first_with_last_count == 0 { dead_at } else { trace[first_with_last_count].arm_time };
    let dt = P.as_secs_f64();
    let mut peak_out: f64 = 0.0;
    let mut peak_meas: f64 = 0.0;
    let mut ratio_drift: f64 = 0.0;
    let r0 = fault.qd_out_rad_s[1] / fault.qd_out_rad_s[0];
    for w in after.windows(2) {
        for i in 0..6 {
            peak_out = peak_out.max((w[1].qd_out_rad_s[i] - w[0].qd_out_rad_s[i]).abs() / dt);
            peak_meas = peak_meas.max((w[1].qd_rad_s[i] - w[0].qd_rad_s[i]).abs() / dt);
        }
        if w[1].arm_time > fault.arm_time && w[1].qd_out_rad_s[0].abs() > 1e-6 {
            ratio_drift = ratio_drift.max((w[1].qd_out_rad_s[1] / w[1].qd_out_rad_s[0] - r0).abs());
        }
    }
    StopReport {
        fault_after: fault.arm_time - silent_at,
        standstill_after: standstill.arm_time - silent_at,
        peak_out_decel: peak_out,
        peak_measured_decel: peak_meas,
        ratio_drift,
    }
}

fn check_stop(name: &str, r: &StopReport) -> Result<(), String> {
    let cfg = safety();
    // Scheduling slack: the server and this test share a small machine.
    let slack = Duration::from_millis(25);
    let lag = Duration::from_secs_f64(6.0 * TAU_S);
    eprintln!(
        "{name}: watchdog {:?}; fault latched {:.1} ms after the controller's last command; standstill after {:.1} ms \
         (bound {:.1} ms + drive lag {:.1} ms); peak output decel {:.2} rad/s^2, measured {:.2} (limit {:.1}); path ratio drift {:.2e}",
        cfg.watchdog,
        ms(r.fault_after),
        ms(r.standstill_after),
        ms(cfg.stop_bound()),
        ms(lag),
        r.peak_out_decel,
        r.peak_measured_decel,
        cfg.joints[0].stop_decel_rad_s2,
        r.ratio_drift
    );
    let decel = cfg.joints.iter().map(|j| j.stop_decel_rad_s2).fold(0.0, f64::max);
    // The last command was accepted up to a cycle before the sample that
    // first counts it.
    if r.fault_after + 2 * P < cfg.watchdog {
        return Err(format!("fault before the watchdog bound: {:?}", r.fault_after));
    }
    if r.fault_after > cfg.watchdog + 2 * P + slack {
        return Err(format!("fault too late: {:?}", r.fault_after));
    }
    if r.standstill_after > cfg.stop_bound() + lag + slack {
        return Err(format!("stop too slow: {:?}", r.standstill_after));
    }
    // These hold whatever the host does: they are properties of the ramp.
    assert!(r.peak_out_decel <= decel * (1.0 + 1e-9), "output decel {} over {decel}", r.peak_out_decel);
    assert!(r.peak_measured_decel <= decel * (1.0 + 1e-9), "measured decel {} over {decel}", r.peak_measured_decel);
    assert!(r.ratio_drift < 1e-9, "the stop left the path: {}", r.ratio_drift);
    Ok(())
}

/// The longest gap between consecutive server cycles from `from` on: how long
/// this host stalled the server thread.
fn worst_cycle_gap(trace: &[TraceSample], from: Duration) -> Duration {
    trace.windows(2).filter(|w| w[0].arm_time + P >= from).map(|w| w[1].arm_time.saturating_sub(w[0].arm_time)).max().unwrap_or_default()
}

/// Runs a watchdog timing experiment up to three times. A failed timing bound
/// is retried only when the host demonstrably stalled during the experiment (a
/// server cycle gap over 8 ms, or the watchdog already tripped before the
/// controller died because the controller's thread stalled); a failure without
/// a stall fails the test.
fn watchdog_experiment(name: &str, run: impl Fn() -> Option<(Vec<TraceSample>, Duration)>) {
    for attempt in 1..=3 {
        let Some((trace, dead_at)) = run() else {
            assert!(attempt < 3, "{name}: the watchdog tripped before the controller died in every attempt");
            eprintln!("{name}: the watchdog tripped before the controller died (a host stall); retrying");
            continue;
        };
        let early = trace.iter().any(|t| t.arm_time < dead_at && t.status.fault.is_some());
        let gap = worst_cycle_gap(&trace, dead_at);
        let stalled = early || gap > Duration::from_millis(8);
        let result = if early {
            Err("watchdog tripped before the controller died".to_string())
        } else {
            check_stop(name, &stop_report(&trace, dead_at))
        };
        match result {
            Ok(()) => return,
            Err(e) if stalled && attempt < 3 => eprintln!("{name}: {e}; the host stalled (worst cycle gap {gap:?}); retrying"),
            Err(e) => panic!("{name}: {e} (attempt {attempt}, worst cycle gap {gap:?})"),
        }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

const V: [f64; 6] = [0.6, -0.3, 0.4, 0.8, -0.7, 0.5];

#[test]
fn controller_gone_silent_mid_motion_stops_within_the_watchdog_bound() {
    let _g = serial();
    watchdog_experiment("silent controller", || {
        let (h, _) = start_with(safety(), true, vec![0.0; 6]);
        let mut arm = ready_arm(h.addr());
        arm.command_joint_velocity(&V, Duration::from_secs(10)).unwrap();
        speed_or_fault(&h, &V)?;
        let dead_at = h.start().elapsed();
        arm.abandon();
        let rest = h
            .wait_for(Duration::from_secs(3), |s| s.state.status.fault.is_some() && s.state.qd_rad_s.iter().all(|v| v.abs() < 1e-4))
            .expect("the arm did not stop after its controller went silent");
        // 100 ms of the arm's cycles after the rest (waited for by arm time:
        // a host stall must not shorten the window).
        h.wait_for(Duration::from_secs(3), |s| s.state.arm_time >= rest.state.arm_time + Duration::from_millis(100))
            .expect("the arm server stopped cycling after the stop");
        // It stays stopped and latched, and says so.
        let s = h.snapshot().unwrap().state;
        assert_eq!(s.status.fault, Some(FaultCode::Watchdog));
        assert!(!s.status.enabled);
        assert!(s.counters.watchdog_trips >= 1);
        // Every cycle since the rest, over at least 80 ms of arm time (by arm
        // time, not by a count of the last samples, which a stall could reach
        // back into the ramp-down with).
        let trace = h.trace();
        let since: Vec<&TraceSample> = trace.iter().filter(|t| t.arm_time >= rest.state.arm_time).collect();
        assert!(
            since.last().is_some_and(|t| t.arm_time >= rest.state.arm_time + Duration::from_millis(80)),
            "no 80 ms of trace after the rest"
        );
        assert!(since.iter().all(|t| still(t)));
        Some((trace, dead_at))
    });
}

/// Run by `controller_process_killed_mid_motion_stops_the_arm` in a child
/// process; does nothing when run on its own.
#[test]
#[ignore = "helper: the child process of controller_process_killed_mid_motion_stops_the_arm"]
fn child_controller() {
    let Ok(addr) = std::env::var(CHILD_ENV) else { return };
    let addr: SocketAddr = addr.parse().expect("address");
    let mut arm = ready_arm(addr);
    // A 50 Hz loop; bounded, in case the parent never kills it.
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        arm.command_joint_velocity(&V, Duration::from_millis(100)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn controller_process_killed_mid_motion_stops_the_arm() {
    let _g = serial();
    watchdog_experiment("killed controller process", || {
        let (h, _) = start_with(safety(), true, vec![0.0; 6]);
        let exe = std::env::current_exe().unwrap();
        let mut child = std::process::Command::new(exe)
            .args(["child_controller", "--exact", "--ignored", "--test-threads=1"])
            .env(CHILD_ENV, h.addr().to_string())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawning the controller process");
        let moving = h.wait_for(Duration::from_secs(15), |s| {
            s.state.status.fault.is_some() || s.state.qd_rad_s.iter().zip(&V).all(|(a, b)| (a - b).abs() < 1e-3)
        });
        if moving.as_ref().is_none_or(|s| s.state.status.fault.is_some()) {
            let _ = child.kill();
            let _ = child.wait();
            assert!(moving.is_some(), "the child controller never got the arm moving: {:?}", h.snapshot().map(|s| s.state.status));
            return None;
        }
        let dead_at = h.start().elapsed();
        child.kill().expect("SIGKILL"); // no destructor, no goodbye
        let _ = child.wait();
        h.wait_for(Duration::from_secs(3), |s| s.state.status.fault.is_some() && s.state.qd_rad_s.iter().all(|v| v.abs() < 1e-4))
            .expect("the arm did not stop after its controller process was killed");
        std::thread::sleep(Duration::from_millis(50));
        Some((h.trace(), dead_at))
    });
}

/// A joint-space P loop at 50 Hz through the client: qd = K (q* - q), saturated.
fn p_loop(arm: &mut UdpArm, target: &[f64], timeout: Duration, tol: f64) -> Result<Duration, f64> {
    let t0 = Instant::now();
    let mut err = f64::INFINITY;
    while t0.elapsed() < timeout {
        if let Ok(s) = arm.state() {
            err = max_abs_diff(&s.q_rad, target);
            if err < tol {
                arm.stop().unwrap();
                return Ok(t0.elapsed());
            }
            let qd: Vec<f64> = s.q_rad.iter().zip(target).map(|(q, t)| (3.0 * (t - q)).clamp(-0.5, 0.5)).collect();
            arm.command_joint_velocity(&qd, Duration::from_millis(100)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(err)
}

const TARGET: [f64; 6] = [0.3, -0.2, 0.25, -0.4, 0.35, -0.3];

#[test]
fn moderate_loss_delay_duplication_and_reordering_still_converge() {
    let _g = serial();
    let (h, _) = start(true, vec![0.0; 6]);
    let faults = LinkFaults {
        drop: 0.10,
        duplicate: 0.05,
        reorder: 0.05,
        corrupt: 0.01,
        delay: Duration::from_micros(500),
        jitter: Duration::from_millis(1),
        reorder_delay: Duration::from_millis(3),
    };
    let proxy = FaultProxy::spawn(h.addr(), ProxyConfig::symmetric(42, faults)).unwrap();
    let mut arm = ready_arm(proxy.addr());
    let took = p_loop(&mut arm, &TARGET, Duration::from_secs(10), 1e-3).unwrap_or_else(|e| panic!("did not converge: error {e} rad"));
    let s = h.snapshot().unwrap().state;
    let link = arm.link_stats();
    eprintln!(
        "moderate loss: converged to 1 mrad in {:.2} s; proxy to arm {:?}, to controller {:?}; \
         arm rejected: duplicate {}, out of order {}, stale {}, expired {}, MAC {}, replayed {}, other decode {}; \
         client: {} states, {} lost, {} late, {} decode errors; arm round trip p50 {} us, p99 {} us",
        took.as_secs_f64(),
        proxy.to_arm(),
        proxy.to_controller(),
        s.counters.duplicate,
        s.counters.out_of_order,
        s.counters.stale,
        s.counters.expired,
        s.counters.bad_mac,
        s.counters.replayed,
        s.counters.truncated
            + s.counters.bad_magic
            + s.counters.bad_version
            + s.counters.bad_length
            + s.counters.malformed
            + s.counters.non_finite,
        link.states_received,
        link.states_lost,
        link.states_late,
        link.decode_errors,
        link.arm_round_trip.p50_us,
        link.arm_round_trip.p99_us,
    );
    assert_eq!(s.status.fault, None, "moderate loss must not trip the watchdog");
    assert!(max_abs_diff(&s.q_rad, &TARGET) < 2e-3);
    // The faults happened and the arm caught them.
    assert!(proxy.to_arm().dropped > 0 && proxy.to_arm().duplicated > 0 && proxy.to_arm().reordered > 0);
    assert!(s.counters.replayed + s.counters.duplicate + s.counters.out_of_order > 0);
    assert!(s.counters.rejected() > 0);
    assert!(link.states_lost > 0);
}

#[test]
fn heavy_loss_stops_safely_with_a_latched_fault_and_reset_recovers() {
    let _g = serial();
    // UR's 20 ms watchdog; a host stall before the loss begins trips it early,
    // which makes the attempt inconclusive, not failed.
    for attempt in 1..=3 {
        let (h, _) = start_with(safety(), true, vec![0.0; 6]);
        let proxy = FaultProxy::spawn(h.addr(), ProxyConfig::symmetric(7 + attempt, LinkFaults::NONE)).unwrap();
        let mut arm = ready_arm(proxy.addr());
        arm.command_joint_velocity(&V, Duration::from_secs(30)).unwrap();
        if speed_or_fault(&h, &V).is_none() {
            assert!(attempt < 3, "the watchdog tripped before the loss began in every attempt");
            eprintln!("heavy loss: the watchdog tripped before the loss began (a host stall, attempt {attempt}); retrying");
            continue;
        }
        let bad_at = h.start().elapsed();
        proxy.set_faults(LinkFaults::lossy(0.6), LinkFaults::lossy(0.6));
        let stopped =
            h.wait_for(Duration::from_secs(5), |s| s.state.status.fault.is_some() && s.state.qd_rad_s.iter().all(|v| v.abs() < 1e-4));
        let stopped = stopped.expect("heavy loss did not stop the arm");
        assert_eq!(stopped.state.status.fault, Some(FaultCode::Watchdog));
        // It stays stopped while the (lossy) controller keeps commanding.
        std::thread::sleep(Duration::from_millis(300));
        let trace = h.trace();
        let fault_at = trace.iter().find(|s| s.arm_time >= bad_at && s.status.fault.is_some()).unwrap().arm_time;
        let rest_at = trace.iter().find(|s| s.arm_time >= fault_at && still(s)).unwrap().arm_time;
        assert!(trace.iter().filter(|s| s.arm_time >= rest_at).all(still), "moved after the safe stop");
        let c = h.snapshot().unwrap().state.counters;
        eprintln!(
            "heavy loss (60% each way): fault latched {:.1} ms after the loss began, at rest {:.1} ms after; \
             proxy dropped {} of {} commands; arm ignored {} commands as not ready after the fault",
            ms(fault_at - bad_at),
            ms(rest_at - bad_at),
            proxy.to_arm().dropped,
            proxy.to_arm().received,
            c.not_ready
        );
        assert!(c.not_ready > 0);
        // Reset after the fault: link back, reset, enable, and the arm follows again.
        proxy.set_faults(LinkFaults::NONE, LinkFaults::NONE);
        assert!(matches!(arm.enable(), Err(ArmError::Refused { result: RequestResult::RefusedFault, .. })));
        arm.reset().expect("reset");
        let s = arm.wait_state(0, Duration::from_secs(1)).unwrap();
        assert_eq!(s.status.fault, None);
        assert!(!s.status.enabled, "reset must not re-enable");
        arm.enable().expect("enable after reset");
        arm.command_joint_velocity(&V, Duration::from_secs(30)).unwrap();
        h.wait_for(Duration::from_secs(2), |s| s.state.qd_out_rad_s[0] > 0.0).expect("no motion after reset and enable");
        return;
    }
}

/// A controller by hand over a raw socket: the handshake, then its session.
struct Raw {
    sock: UdpSocket,
    link: SessionLink,
}

fn raw_controller(h: &ArmServerHandle) -> (Raw, StateMsg) {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
    let hs = Handshake::new(&ArmKey::UNKEYED).unwrap();
    sock.send_to(&hs.hello(), h.addr()).unwrap();
    let mut buf = [0u8; 2048];
    let (n, _) = sock.recv_from(&mut buf).unwrap();
    let mut raw = Raw { sock, link: hs.accept(&buf[..n]).expect("a challenge") };
    let req = raw.link.seal(Message::Request(RequestMsg { id: 1, action: RequestAction::Connect })).unwrap();
    raw.sock.send_to(&req, h.addr()).unwrap();
    let s = next_state(&mut raw);
    (raw, s)
}

fn next_state(raw: &mut Raw) -> StateMsg {
    let mut buf = [0u8; 2048];
    for _ in 0..1000 {
        let (n, _) = raw.sock.recv_from(&mut buf).expect("no state");
        if let Ok(Message::State(s)) = raw.link.open(&buf[..n]) {
            return s;
        }
    }
    panic!("no decodable state");
}

#[test]
fn malformed_truncated_nan_and_wrong_version_packets_are_counted_and_rejected() {
    let _g = serial();
    let (h, _) = start(true, vec![0.0; 6]);
    assert_eq!(h.request(RequestAction::Enable).unwrap(), RequestResult::Ok);
    let (mut raw, s) = raw_controller(&h);
    assert!(s.status.enabled && s.status.homed && s.status.connected);
    let seq = s.sequence;
    let good = CommandMsg { state_sequence: seq, validity_us: 50_000, qd_rad_s: vec![0.5; 6] };
    let key = raw.link.key().clone();
    // Each datagram sealed afresh (its own counter), then patched; resealed
    // where the patch is to pass the MAC and fail a later check.
    type Make<'a> = Box<dyn Fn(&mut SessionLink) -> Vec<u8> + 'a>;
    let patched = |f: fn(&mut Vec<u8>), reseal: bool| -> Make<'_> {
        let (good, key) = (good.clone(), key.clone());
        Box::new(move |l: &mut SessionLink| {
            let mut b = l.seal(Message::Command(good.clone())).unwrap();
            f(&mut b);
            if reseal {
                protocol::seal(&mut b, &key);
            }
            b
        })
    };
    let cmd = |c: CommandMsg| -> Make<'_> { Box::new(move |l: &mut SessionLink| l.seal(Message::Command(c.clone())).unwrap()) };
    let state_bytes = raw.link.seal(Message::State(s.clone())).unwrap();
    let recorded = raw.link.seal(Message::Command(CommandMsg { state_sequence: seq + 100_000, ..good.clone() })).unwrap();
    raw.sock.send_to(&recorded, h.addr()).unwrap(); // counted as a future sequence, below
    let cases: Vec<(&str, Make<'_>)> = vec![
        ("truncated", patched(|b| b.truncate(40), false)),
        ("truncated", patched(|b| b.truncate(5), false)),
        ("bad_magic", patched(|b| b[0] = b'X', false)),
        ("bad_version", patched(|b| b[4] = 3, true)),
        ("bad_version", patched(|b| b[5] = 1, true)),
        ("bad_mac", patched(|b| b[46] ^= 0x10, false)),
        ("bad_mac", patched(|b| b[107] ^= 0xff, false)),
        ("bad_mac", patched(|b| b[20] ^= 0x01, false)), // the counter, to make a replay look new
        ("non_finite", patched(|b| b[44..52].copy_from_slice(&f64::NAN.to_le_bytes()), true)),
        ("non_finite", patched(|b| b[60..68].copy_from_slice(&f64::INFINITY.to_le_bytes()), true)),
        ("bad_length", patched(|b| b.extend_from_slice(&[0; 8]), false)),
        ("malformed", patched(|b| b[6] = 9, true)),
        ("malformed", patched(|b| b[40] = 7, true)),
        ("wrong_session", patched(|b| b[12] ^= 0x01, true)),
        ("replayed", Box::new(|_: &mut SessionLink| recorded.clone())),
        ("wrong_direction", Box::new(|_: &mut SessionLink| state_bytes.clone())),
        ("wrong_joint_count", cmd(CommandMsg { qd_rad_s: vec![0.5; 5], ..good.clone() })),
        ("over_velocity_limit", cmd(CommandMsg { qd_rad_s: vec![0.5, 0.5, 3.0, 0.5, 0.5, 0.5], ..good.clone() })),
        ("future_sequence", cmd(CommandMsg { state_sequence: seq + 100_000, ..good.clone() })),
    ];
    const REPEAT: u32 = 3;
    for _ in 0..REPEAT {
        for (_, make) in &cases {
            let b = make(&mut raw.link);
            raw.sock.send_to(&b, h.addr()).unwrap();
        }
    }
    let total = cases.len() as u64 * u64::from(REPEAT) + 1;
    let s = h.wait_for(Duration::from_secs(2), |s| s.state.counters.rejected() >= total).expect("not all rejections counted").state;
    std::thread::sleep(Duration::from_millis(50));
    let c = h.snapshot().unwrap().state.counters;
    let count = |name: &str| cases.iter().filter(|(n, _)| *n == name).count() as u32 * REPEAT + u32::from(name == "future_sequence");
    let got: Vec<(&str, u32)> = [
        "truncated",
        "bad_magic",
        "bad_version",
        "bad_mac",
        "non_finite",
        "bad_length",
        "malformed",
        "wrong_session",
        "replayed",
        "wrong_direction",
        "wrong_joint_count",
        "over_velocity_limit",
        "future_sequence",
    ]
    .into_iter()
    .map(|name| (name, c.get(name).expect("a counter of that name")))
    .collect();
    eprintln!("malformed packets: sent {total}, counters {got:?}, accepted {}", c.commands_accepted);
    for (name, n) in got {
        assert_eq!(n, count(name), "counter {name}");
    }
    assert_eq!(c.rejected(), total);
    assert_eq!(c.commands_accepted, 0);
    assert_eq!(s.q_rad, vec![0.0; 6], "moved on a rejected packet");
    assert!(h.trace().iter().all(|t| t.qd_out_rad_s.iter().all(|v| *v == 0.0) && t.q_rad.iter().all(|q| *q == 0.0)));
    // The positive control: the same channel, one good command, and it moves.
    raw.sock.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 2048];
    while raw.sock.recv_from(&mut buf).is_ok() {} // drop the queued states
    raw.sock.set_nonblocking(false).unwrap();
    let fresh = next_state(&mut raw);
    let ok = raw.link.seal(Message::Command(CommandMsg { state_sequence: fresh.sequence, ..good })).unwrap();
    raw.sock.send_to(&ok, h.addr()).unwrap();
    h.wait_for(Duration::from_secs(1), |s| s.state.qd_out_rad_s[0] > 0.0).expect("a good command did not move the arm");
}

#[test]
fn no_motion_unless_enabled_and_homed() {
    let _g = serial();
    let (h, _) = start(false, vec![0.0; 6]);
    let mut arm = connect(h.addr());
    arm.command_joint_velocity(&V, Duration::from_secs(30)).unwrap();
    let s =
        h.wait_for(Duration::from_secs(5), |s| s.state.counters.not_ready >= 50).expect("commands were not answered as not ready").state;
    assert_eq!(s.q_rad, vec![0.0; 6], "moved while disabled");
    assert!(matches!(arm.home(), Err(ArmError::Refused { result: RequestResult::RefusedNotEnabled, .. })));
    arm.enable().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let s = h.snapshot().unwrap().state;
    assert!(s.status.enabled && !s.status.homed);
    assert_eq!(s.q_rad, vec![0.0; 6], "moved while not homed");
    arm.home().unwrap();
    at_speed(&h, &V);
    arm.disable().unwrap();
    let s = h.wait_for(Duration::from_secs(2), |s| s.state.qd_rad_s.iter().all(|v| v.abs() < 1e-4)).expect("disable did not stop");
    assert!(!s.state.status.enabled);
    assert_eq!(s.state.status.fault, None, "disable is a stop, not a fault");
    let q = s.state.q_rad.clone();
    std::thread::sleep(Duration::from_millis(100));
    assert!(max_abs_diff(&h.snapshot().unwrap().state.q_rad, &q) < 1e-6);
    eprintln!("not ready: {} commands ignored before enable and homing", h.snapshot().unwrap().state.counters.not_ready);
}

#[test]
fn estop_is_reported_latched_and_needs_release_and_reset() {
    let _g = serial();
    let (h, estop) = start(true, vec![0.0; 6]);
    let mut arm = ready_arm(h.addr());
    arm.command_joint_velocity(&V, Duration::from_secs(30)).unwrap();
    at_speed(&h, &V);
    estop.press();
    let s = h
        .wait_for(Duration::from_secs(2), |s| s.state.status.estop && s.state.qd_rad_s.iter().all(|v| v.abs() < 1e-4))
        .expect("e-stop not reported");
    assert_eq!(s.state.status.fault, Some(FaultCode::EStop));
    let seen = arm.wait_state(s.state.sequence, Duration::from_secs(1)).unwrap();
    assert!(seen.status.estop, "the controller must see the e-stop");
    assert!(matches!(arm.reset(), Err(ArmError::Refused { result: RequestResult::RefusedEStop, .. })));
    estop.release();
    std::thread::sleep(Duration::from_millis(20));
    assert!(matches!(arm.enable(), Err(ArmError::Refused { result: RequestResult::RefusedFault, .. })));
    arm.reset().unwrap();
    arm.enable().unwrap();
    at_speed(&h, &V);
}

#[test]
fn soft_limits_stop_the_arm_before_the_limit() {
    let _g = serial();
    let mut q0 = vec![0.0; 6];
    q0[0] = 2.3; // soft limit 2.6 rad
    let (h, _) = start(true, q0);
    let mut arm = ready_arm(h.addr());
    arm.command_joint_velocity(&[0.9, 0.0, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(30)).unwrap();
    let s = h
        .wait_for(Duration::from_secs(5), |s| s.state.status.soft_limited && s.state.qd_rad_s[0].abs() < 1e-5)
        .expect("never braked to rest");
    std::thread::sleep(Duration::from_millis(100));
    let trace = h.trace();
    let max_q = trace.iter().map(|t| t.q_rad[0]).fold(f64::MIN, f64::max);
    let peak = trace.iter().map(|t| t.qd_rad_s[0]).fold(0.0, f64::max);
    eprintln!("soft limit: from 2.3 rad at {peak:.3} rad/s, stopped at {max_q:.4} rad (soft limit 2.6, margin 0.01)");
    assert!(max_q < 2.6, "crossed the soft limit: {max_q}");
    assert!(max_q > 2.55, "stopped far too early: {max_q}");
    assert!(peak > 0.85, "never reached speed");
    assert_eq!(s.state.status.fault, None);
    // Away from the limit is free.
    arm.command_joint_velocity(&[-0.3, 0.0, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(30)).unwrap();
    h.wait_for(Duration::from_secs(2), |s| s.state.qd_rad_s[0] < -0.25).expect("could not move away from the limit");
}

#[test]
fn over_limit_commands_are_rejected_and_steps_are_ramped_at_the_accel_limit() {
    let _g = serial();
    let (h, _) = start(true, vec![0.0; 6]);
    let mut arm = ready_arm(h.addr());
    arm.command_joint_velocity(&[1.5, 0.0, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(30)).unwrap();
    // At least 50 cycles (100 ms) of over-limit commands, however slow the host.
    let s =
        h.wait_for(Duration::from_secs(5), |s| s.state.counters.over_velocity_limit >= 50).expect("over-limit commands not counted").state;
    assert_eq!(s.q_rad, vec![0.0; 6], "followed a command over the velocity limit");
    assert!(h.trace().iter().all(|t| t.qd_out_rad_s.iter().all(|v| *v == 0.0)));
    // A step within the limits is followed, ramped at 4 rad/s^2.
    arm.command_joint_velocity(&[0.8, -0.4, 0.0, 0.0, 0.0, 0.0], Duration::from_secs(30)).unwrap();
    at_speed(&h, &[0.8, -0.4, 0.0, 0.0, 0.0, 0.0]);
    let trace = h.trace();
    let dt = P.as_secs_f64();
    let peak = trace.windows(2).map(|w| (w[1].qd_out_rad_s[0] - w[0].qd_out_rad_s[0]).abs() / dt).fold(0.0, f64::max);
    let limit = safety().joints[0].max_accel_rad_s2;
    let ramp_cycles = trace.iter().filter(|t| t.qd_out_rad_s[0] > 0.0 && t.qd_out_rad_s[0] < 0.8 - 1e-9).count();
    eprintln!(
        "limits: {} over-limit commands rejected; step to 0.8 rad/s ramped over {ramp_cycles} cycles, peak {peak:.3} rad/s^2 (limit {limit})",
        s.counters.over_velocity_limit
    );
    assert!(peak <= limit * (1.0 + 1e-9));
    assert!(ramp_cycles >= 99, "a 0.8 rad/s step at 4 rad/s^2 takes 100 cycles of 2 ms, saw {ramp_cycles}");
}

#[test]
fn clean_link_round_trip_is_measured_by_the_arm() {
    let _g = serial();
    let (h, _) = start(true, vec![0.0; 6]);
    let mut arm = ready_arm(h.addr());
    arm.stop().unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let link = arm.link_stats();
    let s = h.snapshot().unwrap().state;
    eprintln!(
        "clean loopback, 500 Hz: arm-measured round trip (state send to command receipt) p50 {} us, p99 {} us, max {} us over {} cycles; \
         client turnaround p50 {} us, p99 {} us; {} states lost, {} overrun cycles",
        link.arm_round_trip.p50_us,
        link.arm_round_trip.p99_us,
        link.arm_round_trip.max_us,
        link.arm_round_trip.samples,
        link.turnaround.p50_us,
        link.turnaround.p99_us,
        link.states_lost,
        s.counters.overrun_cycles
    );
    assert!(link.arm_round_trip.samples > 200, "too few cycles answered: {}", link.arm_round_trip.samples);
    assert!(link.arm_round_trip.p50_us < P.as_micros() as f64, "median round trip over one period");
    assert_eq!(s.status.fault, None);
    assert!(s.counters.commands_accepted > 200);
}
