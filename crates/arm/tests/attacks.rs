//! Attacks on a keyed arm link, on loopback: an attacker that sees every
//! datagram (a tap between the controller and the arm records them and can
//! inject from the controller's own address) but does not hold the key.
//!
//! Each attack is sent while a controller holds the arm enabled at rest, so
//! any accepted command would move it. Each test prints its table (run with
//! `--nocapture`): packets sent, packets accepted (every datagram the arm
//! does not follow is counted once under a rejection kind, so accepted =
//! sent - counted), and the arm's motion. Then a run toward a joint target
//! under a flood of forged datagrams at 10 kHz: same outcome, no watchdog trip.
#![cfg(feature = "client")]

use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
use moment_servo_arm::{Arm, ArmCounters, ArmError};
use moment_servo_link::arm_server::{ArmServer, ArmServerConfig, ArmServerHandle};
use moment_servo_link::driver::KinematicDriver;
use moment_servo_link::key::ArmKey;
use moment_servo_link::protocol::{self, Envelope, Handshake, Kind, MacKey, Message, RequestAction, RequestMsg, SessionLink};
use moment_servo_link::safety::SafetyConfig;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

const P: Duration = Duration::from_millis(2);

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A relaxed watchdog and freshness: these tests are about authentication,
/// not about a loaded 2-core machine's scheduling.
fn server(key: &ArmKey) -> ArmServerHandle {
    let safety = SafetyConfig {
        watchdog: Duration::from_millis(250),
        max_validity: Duration::from_millis(300),
        max_command_age: 200,
        ..SafetyConfig::puma260(P)
    };
    let d = KinematicDriver::new(vec![0.0; 6], P, 0.005).homed();
    let cfg = ArmServerConfig { key: key.clone(), ..ArmServerConfig::loopback(safety) };
    ArmServer::new(d, cfg).expect("server").spawn().expect("spawn")
}

fn controller(addr: SocketAddr, key: &ArmKey) -> Result<UdpArm, ArmError> {
    let mut cfg = UdpArmConfig { key: key.clone(), ..UdpArmConfig::new(addr, 6) };
    cfg.max_wire_validity = Duration::from_millis(200);
    cfg.link_timeout = Duration::from_millis(500);
    cfg.request_timeout = Duration::from_millis(500);
    UdpArm::connect(cfg)
}

/// A forwarder between the controller and the arm that records what the
/// controller sends and injects datagrams from its own arm-side address,
/// which the arm sees as the controller's.
struct Tap {
    addr: SocketAddr,
    up: UdpSocket,
    arm: SocketAddr,
    recorded: Arc<Mutex<Vec<Vec<u8>>>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Tap {
    fn spawn(arm: SocketAddr) -> Tap {
        let down = UdpSocket::bind("127.0.0.1:0").unwrap();
        let up = UdpSocket::bind("127.0.0.1:0").unwrap();
        for s in [&down, &up] {
            s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        }
        let addr = down.local_addr().unwrap();
        let recorded = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let controller: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let to_arm = {
            let (down, up, rec, stop, ctl) =
                (down.try_clone().unwrap(), up.try_clone().unwrap(), recorded.clone(), stop.clone(), controller.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, from)) = down.recv_from(&mut buf) {
                        *ctl.lock().unwrap() = Some(from);
                        let mut r = rec.lock().unwrap();
                        if r.len() < 20_000 {
                            r.push(buf[..n].to_vec());
                        }
                        let _ = up.send_to(&buf[..n], arm);
                    }
                }
            })
        };
        let to_controller = {
            let (down, up, stop, ctl) = (down, up.try_clone().unwrap(), stop.clone(), controller);
            std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, _)) = up.recv_from(&mut buf)
                        && let Some(to) = *ctl.lock().unwrap()
                    {
                        let _ = down.send_to(&buf[..n], to);
                    }
                }
            })
        };
        Tap { addr, up, arm, recorded, stop, threads: vec![to_arm, to_controller] }
    }

    fn inject(&self, b: &[u8]) {
        self.up.send_to(b, self.arm).unwrap();
    }

    /// What the controller sent so far, of one kind.
    fn recorded(&self, kind: Kind) -> Vec<Vec<u8>> {
        self.recorded.lock().unwrap().iter().filter(|b| protocol::peek(b).is_ok_and(|h| h.kind == kind)).cloned().collect()
    }
}

impl Drop for Tap {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A tiny deterministic generator (SplitMix64) for forged bytes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// A command of the live session (its id sniffed off the wire) with a
/// made-up MAC: what an attacker without the key can write at best.
fn forged_command(session: u64, state_sequence: u64, rng: &mut Rng) -> Vec<u8> {
    let cmd = protocol::CommandMsg { state_sequence, validity_us: 100_000, qd_rad_s: vec![0.5; 6] };
    let env = Envelope { session, counter: rng.next(), message: Message::Command(cmd) };
    let mut b = protocol::encode(&env, &MacKey::handshake(&ArmKey::UNKEYED)).unwrap();
    let body = b.len() - protocol::MAC_LEN;
    let tag = rng.bytes(protocol::MAC_LEN);
    b[body..].copy_from_slice(&tag);
    b
}

struct Row {
    attack: &'static str,
    sent: u64,
    counted: u64,
    motion_rad: f64,
}

fn max_motion(h: &ArmServerHandle, q0: &[f64]) -> f64 {
    let q = h.snapshot().unwrap().state.q_rad;
    q.iter().zip(q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

/// Sends `packets` (by `send`), waits until the arm counted them under
/// `kinds` (at most 2 s), and measures.
fn attack(h: &ArmServerHandle, q0: &[f64], attack: &'static str, kinds: &[&str], packets: Vec<Vec<u8>>, send: impl Fn(&[u8])) -> Row {
    let sum = |c: &ArmCounters| kinds.iter().map(|k| u64::from(c.get(k).expect("a counter"))).sum::<u64>();
    let before = sum(&h.snapshot().unwrap().state.counters);
    for p in &packets {
        send(p);
        std::thread::sleep(Duration::from_micros(50));
    }
    let n = packets.len() as u64;
    let s = h.wait_for(Duration::from_secs(2), |s| sum(&s.state.counters) - before >= n);
    let counted = sum(&s.map_or_else(|| h.snapshot().unwrap().state.counters, |s| s.state.counters)) - before;
    std::thread::sleep(Duration::from_millis(30));
    Row { attack, sent: n, counted, motion_rad: max_motion(h, q0) }
}

fn print(rows: &[Row]) {
    eprintln!("| attack | packets sent | accepted | arm motion (rad) |");
    eprintln!("|---|---|---|---|");
    for r in rows {
        eprintln!("| {} | {} | {} | {:.1e} |", r.attack, r.sent, r.sent.saturating_sub(r.counted), r.motion_rad);
    }
}

#[test]
fn no_attack_without_the_key_is_accepted_or_moves_the_arm() {
    let _g = serial();
    let key = ArmKey::generate().unwrap();
    let h = server(&key);
    let tap = Tap::spawn(h.addr());
    let mut arm = controller(tap.addr, &key).expect("the keyed controller connects");
    arm.enable().unwrap();
    arm.home().unwrap();
    // Enabled, at rest, commanding zero every cycle: any accepted attack moves it.
    arm.stop().unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    let q0 = h.snapshot().unwrap().state.q_rad;
    let commands = tap.recorded(Kind::Command);
    let session = protocol::peek(&commands[0]).unwrap().session;
    let seq = || h.snapshot().unwrap().state.sequence;
    let attacker = UdpSocket::bind("127.0.0.1:0").unwrap();
    attacker.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let from_attacker = |b: &[u8]| {
        attacker.send_to(b, h.addr()).unwrap();
    };
    let via_tap = |b: &[u8]| tap.inject(b);
    let mut rng = Rng(7);
    let mut rows = Vec::new();

    let forged: Vec<_> = (0..1000).map(|_| forged_command(session, seq(), &mut rng)).collect();
    rows.push(attack(&h, &q0, "forged commands from another address", &["wrong_peer"], forged, from_attacker));
    let forged: Vec<_> = (0..1000).map(|_| forged_command(session, seq(), &mut rng)).collect();
    rows.push(attack(&h, &q0, "forged commands from the controller's address", &["bad_mac"], forged, via_tap));
    let replays: Vec<_> = commands.iter().take(1000).cloned().collect();
    rows.push(attack(&h, &q0, "replayed commands, same session", &["replayed"], replays, via_tap));
    let flipped: Vec<_> = commands
        .iter()
        .take(1000)
        .map(|c| {
            let mut b = c.clone();
            let bit = rng.next() as usize % (8 * b.len());
            b[bit / 8] ^= 1 << (bit % 8);
            b
        })
        .collect();
    let decode_kinds = ["truncated", "bad_magic", "bad_version", "bad_length", "bad_mac", "malformed", "wrong_session", "replayed"];
    rows.push(attack(&h, &q0, "bit-flipped commands (1 bit each)", &decode_kinds, flipped, via_tap));
    let requests = tap.recorded(Kind::Request);
    rows.push(attack(&h, &q0, "replayed enable, home and connect requests", &["replayed"], requests.clone(), via_tap));
    let mut forged_requests = Vec::new();
    for action in [RequestAction::Disable, RequestAction::Enable, RequestAction::Home, RequestAction::Reset, RequestAction::Disconnect] {
        for id in 1..=20 {
            let mut guess = SessionLink::new(session, MacKey::handshake(&ArmKey::from_bytes([id as u8; 32])), 0);
            forged_requests.push(guess.seal(Message::Request(RequestMsg { id: 1000 + id, action })).unwrap());
        }
    }
    rows.push(attack(&h, &q0, "forged requests (disable, enable, home, reset, disconnect)", &["bad_mac"], forged_requests, via_tap));
    // Taking the session: the controller's recorded hello and connect, from elsewhere.
    let hello = tap.recorded(Kind::Hello);
    let mut take = vec![hello[0].clone(); 10];
    take.extend(requests.iter().take(1).cloned().cycle().take(10));
    rows.push(attack(&h, &q0, "recorded hello and connect, from another address", &["replayed", "wrong_peer"], take, from_attacker));
    // Handshakes with no key and with a wrong key: the arm answers neither.
    for (name, k) in [("hello without the key", ArmKey::UNKEYED), ("hello with another key", ArmKey::generate().unwrap())] {
        let hellos: Vec<_> = (0..10).map(|_| Handshake::new(&k).unwrap().hello()).collect();
        rows.push(attack(&h, &q0, name, &["bad_mac"], hellos, from_attacker));
        let mut buf = [0u8; 2048];
        assert!(attacker.recv_from(&mut buf).is_err(), "{name}: the arm answered");
    }
    let e = controller(h.addr(), &ArmKey::generate().unwrap()).err().expect("a controller with another key connected");
    assert!(matches!(e, ArmError::Handshake { .. }), "{e}");

    // The same controller reconnects under a fresh key: what it sent before is dead.
    drop(arm);
    let mut arm = controller(tap.addr, &key).expect("reconnect");
    arm.enable().unwrap();
    arm.stop().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let q0 = h.snapshot().unwrap().state.q_rad;
    let old: Vec<_> = commands.iter().take(1000).cloned().collect();
    rows.push(attack(&h, &q0, "commands from before a reconnect, replayed after it", &["wrong_session"], old, via_tap));
    print(&rows);
    let c = h.snapshot().unwrap().state.counters;
    eprintln!("arm counters: {c:?}; controller link: {:?}", arm.link_stats());
    for r in &rows {
        assert_eq!(r.counted, r.sent, "{}: {} of {} counted as rejected", r.attack, r.counted, r.sent);
        assert_eq!(r.motion_rad, 0.0, "{}: the arm moved", r.attack);
    }
    assert_eq!(c.watchdog_trips, 0);
    assert!(h.snapshot().unwrap().state.status.enabled, "an attack disabled the arm");
}

/// A joint-space P loop at 50 Hz: qd = 3 (q* - q), saturated at 0.5 rad/s.
fn p_loop(arm: &mut UdpArm, target: &[f64], timeout: Duration) -> Option<Duration> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Ok(s) = arm.state() {
            if s.q_rad.iter().zip(target).all(|(q, t)| (q - t).abs() < 1e-3) {
                arm.stop().unwrap();
                return Some(t0.elapsed());
            }
            let qd: Vec<f64> = s.q_rad.iter().zip(target).map(|(q, t)| (3.0 * (t - q)).clamp(-0.5, 0.5)).collect();
            arm.command_joint_velocity(&qd, Duration::from_millis(100)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

#[test]
fn a_flood_of_forged_datagrams_changes_nothing_in_a_run() {
    let _g = serial();
    let key = ArmKey::generate().unwrap();
    let target = [0.3, -0.2, 0.25, -0.4, 0.35, -0.3];
    let back = [0.0; 6];
    // Without the flood: out and back.
    let h = server(&key);
    let mut arm = controller(h.addr(), &key).unwrap();
    arm.enable().unwrap();
    arm.home().unwrap();
    let quiet = p_loop(&mut arm, &target, Duration::from_secs(10)).expect("converged without a flood");
    let quiet_back = p_loop(&mut arm, &back, Duration::from_secs(10)).expect("converged back");
    // With 10 000 forged datagrams per second from another address: forged
    // commands of made-up sessions and random bytes.
    let c0 = h.snapshot().unwrap().state.counters;
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(Mutex::new(0u64));
    let flood = {
        let (stop, sent, to) = (stop.clone(), sent.clone(), h.addr());
        std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut rng = Rng(99);
            let t0 = Instant::now();
            let mut n = 0u64;
            while !stop.load(Ordering::Relaxed) {
                // Paced to 10 kHz on average.
                let due = (t0.elapsed().as_secs_f64() * 10_000.0) as u64;
                while n < due {
                    let b = if n.is_multiple_of(2) { forged_command(rng.next() | 1, n, &mut rng) } else { rng.bytes(108) };
                    let _ = sock.send_to(&b, to);
                    n += 1;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
            *sent.lock().unwrap() = n;
        })
    };
    let t0 = Instant::now();
    let flooded = p_loop(&mut arm, &target, Duration::from_secs(10));
    let flooded_back = p_loop(&mut arm, &back, Duration::from_secs(10));
    stop.store(true, Ordering::Relaxed);
    flood.join().unwrap();
    let secs = t0.elapsed().as_secs_f64();
    let n = *sent.lock().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let c1 = h.snapshot().unwrap().state.counters;
    let counted = u64::from(c1.wrong_session - c0.wrong_session) + u64::from(c1.bad_magic - c0.bad_magic);
    eprintln!(
        "flood: {n} forged datagrams in {secs:.2} s ({:.0} per second); the arm counted {counted} (wrong session {}, bad magic {}), \
         watchdog trips {}; run out and back: {:.2} s + {:.2} s quiet, {:?} + {:?} flooded",
        n as f64 / secs,
        c1.wrong_session - c0.wrong_session,
        c1.bad_magic - c0.bad_magic,
        c1.watchdog_trips,
        quiet.as_secs_f64(),
        quiet_back.as_secs_f64(),
        flooded,
        flooded_back,
    );
    assert!(flooded.is_some() && flooded_back.is_some(), "the flooded run did not converge");
    assert_eq!(c1.watchdog_trips, 0);
    assert!(n as f64 / secs > 9_000.0, "the flood ran at {:.0} per second only", n as f64 / secs);
    // Every flood datagram the arm received was refused (the kernel may drop some on a full buffer).
    assert!(counted <= n);
    assert!(counted as f64 >= 0.9 * n as f64, "{counted} of {n} counted");
}
