//! The controller side of the arm protocol: an [`Arm`] over UDP.
//!
//! An I/O thread answers every new state at once with the loop's current
//! setpoint, tagged with that state's sequence, so the arm sees one command per
//! cycle (its watchdog is fed by the link, at the arm's rate) while the loop
//! runs at camera rate. The setpoint carries the loop's own validity: when it
//! runs out (the loop hung), the thread answers with zero velocity, so a stalled
//! loop stops the arm gracefully and a dead process or link stops it by the
//! arm's watchdog.
//!
//! The thread also keeps link statistics: states received, lost (sequence
//! gaps), late (older than the newest), rejected (bad MAC, replayed), and the
//! round trip the arm measured.
//!
//! `connect` first runs the handshake (see [`crate::protocol`]): a hello with
//! a fresh nonce, the arm's challenge checked under the pre-shared key (so the
//! controller talks only to an arm holding it), then every datagram of the
//! session sealed with the session's key and a counter.

use crate::key::ArmKey;
use crate::protocol::{self, CommandMsg, Handshake, LinkError, Message, RequestAction, RequestMsg, RequestResult, SessionLink};
use crate::{Arm, ArmError, ArmState, check_joint_velocity};
use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Client configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct UdpArmConfig {
    /// The arm server (or a proxy in front of it).
    pub server: SocketAddr,
    /// Local address; `None` picks loopback for a loopback server, else any.
    pub bind: Option<SocketAddr>,
    /// The arm's joint count; checked against its first state.
    pub joints: usize,
    /// `state()` fails when no state came for this long.
    pub link_timeout: Duration,
    /// The most validity put on the wire per cycle (the arm caps it again).
    pub max_wire_validity: Duration,
    /// How long `connect` and requests wait for the arm's acknowledgement.
    pub request_timeout: Duration,
    /// How often an unacknowledged request is sent again.
    pub request_retry: Duration,
    /// The arm's pre-shared key; [`ArmKey::UNKEYED`] for an arm without one.
    pub key: ArmKey,
    /// Talk to an arm without a key beyond loopback all the same.
    pub insecure: bool,
}

impl UdpArmConfig {
    pub fn new(server: SocketAddr, joints: usize) -> Self {
        UdpArmConfig {
            server,
            bind: None,
            joints,
            link_timeout: Duration::from_millis(100),
            max_wire_validity: Duration::from_millis(50),
            request_timeout: Duration::from_secs(2),
            request_retry: Duration::from_millis(20),
            key: ArmKey::UNKEYED,
            insecure: false,
        }
    }
}

/// Summary of a window of latency samples, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatencySummary {
    pub samples: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

fn summarize(v: &VecDeque<u32>) -> LatencySummary {
    if v.is_empty() {
        return LatencySummary::default();
    }
    let mut s: Vec<u32> = v.iter().copied().collect();
    s.sort_unstable();
    let q = |p: f64| f64::from(s[((s.len() - 1) as f64 * p).round() as usize]);
    LatencySummary { samples: s.len(), p50_us: q(0.5), p99_us: q(0.99), max_us: q(1.0) }
}

/// Link statistics as the controller sees them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkStats {
    pub states_received: u64,
    /// Sequence numbers skipped between received states.
    pub states_lost: u64,
    /// States older than (or equal to) the newest one seen: reordered or duplicated.
    pub states_late: u64,
    pub decode_errors: u64,
    /// Datagrams from an address other than the server's.
    pub foreign: u64,
    /// Datagrams from the server's address whose MAC failed (forged,
    /// corrupted, another session's) or of another session.
    pub unauthenticated: u64,
    /// Authentic datagrams with a counter not above the last one: duplicated,
    /// reordered or replayed.
    pub replayed: u64,
    pub commands_sent: u64,
    /// Commands sent with zero velocity because the loop's setpoint had expired.
    pub commands_expired_setpoint: u64,
    /// The arm's measured round trip (state sent to command received), last 4096 cycles.
    pub arm_round_trip: LatencySummary,
    /// This host's time from a state's receipt to its command's send.
    pub turnaround: LatencySummary,
}

impl std::fmt::Display for LatencySummary {
    /// "p50 0.21 ms, p99 0.48 ms, max 1.30 ms over 4096 cycles", or "not
    /// measured" for an empty window.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.samples == 0 {
            return write!(f, "not measured");
        }
        let ms = |us: f64| us / 1e3;
        write!(
            f,
            "p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} cycles",
            ms(self.p50_us),
            ms(self.p99_us),
            ms(self.max_us),
            self.samples
        )
    }
}

impl std::fmt::Display for LinkStats {
    /// The link report as a user reads it, e.g. "7974 states received (0
    /// lost, 0 late), 7974 commands sent (2 zero, the setpoint expired); arm
    /// round trip p50 0.21 ms, ...; turnaround p50 0.02 ms, ...; no datagram
    /// refused". Refused datagrams are listed only where there are some.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} states received ({} lost, {} late), {} commands sent",
            self.states_received, self.states_lost, self.states_late, self.commands_sent
        )?;
        if self.commands_expired_setpoint > 0 {
            write!(f, " ({} zero, the setpoint expired)", self.commands_expired_setpoint)?;
        }
        write!(f, "; arm round trip {}; turnaround {}", self.arm_round_trip, self.turnaround)?;
        let refused = [
            (self.decode_errors, "undecodable"),
            (self.foreign, "from a foreign address"),
            (self.unauthenticated, "unauthenticated"),
            (self.replayed, "replayed"),
        ];
        let listed: Vec<String> = refused.iter().filter(|(n, _)| *n > 0).map(|(n, what)| format!("{n} {what}")).collect();
        if listed.is_empty() { write!(f, "; no datagram refused") } else { write!(f, "; datagrams refused: {}", listed.join(", ")) }
    }
}

struct Setpoint {
    qd_rad_s: Vec<f64>,
    until: Instant,
}

struct Inner {
    latest: Option<ArmState>,
    last_rx: Option<Instant>,
    setpoint: Setpoint,
    pending: Option<RequestMsg>,
    stats: LinkStats,
    rtt_us: VecDeque<u32>,
    turnaround_us: VecDeque<u32>,
    last_seq: u64,
    /// State sequence of the last command whose round trip was sampled.
    last_rtt_seq: u64,
    /// The arm's last request acknowledgement: (id, result).
    ack: Option<(u32, RequestResult)>,
    wrong_joint_count: bool,
    /// The handshake awaiting the arm's challenge.
    hello: Option<Handshake>,
    /// The session, once the arm's challenge checked out.
    link: Option<SessionLink>,
}

impl Inner {
    /// Seals `message` in the session with the next counter.
    fn seal(&mut self, message: Message, out: &mut Vec<u8>) -> Result<(), ArmError> {
        let link = self.link.as_mut().ok_or(ArmError::NoState)?;
        link.seal_into(message, out)?;
        Ok(())
    }
}

const WINDOW: usize = 4096;

/// The arm over UDP. Dropping it sends a disconnect (the arm stops gracefully,
/// no fault); [`UdpArm::abandon`] goes silent instead, as a crashed controller.
pub struct UdpArm {
    cfg: UdpArmConfig,
    socket: UdpSocket,
    inner: Arc<(Mutex<Inner>, Condvar)>,
    stop: Arc<AtomicBool>,
    io: Option<JoinHandle<()>>,
    next_id: u32,
}

impl UdpArm {
    /// Binds, starts the I/O thread, runs the handshake, opens the session
    /// and waits for its acknowledgement.
    pub fn connect(cfg: UdpArmConfig) -> Result<Self, ArmError> {
        if cfg.joints == 0 || cfg.joints > protocol::MAX_JOINTS {
            return Err(ArmError::JointCount { expected: protocol::MAX_JOINTS, found: cfg.joints });
        }
        if cfg.key.is_unkeyed() && !cfg.insecure && !cfg.server.ip().is_loopback() {
            return Err(ArmError::UnkeyedBeyondLoopback(cfg.server));
        }
        let bind = cfg.bind.unwrap_or_else(|| {
            let ip = if cfg.server.ip().is_loopback() {
                cfg.server.ip()
            } else if cfg.server.is_ipv4() {
                [0, 0, 0, 0].into()
            } else {
                std::net::Ipv6Addr::UNSPECIFIED.into()
            };
            SocketAddr::new(ip, 0)
        });
        let socket = UdpSocket::bind(bind).map_err(|source| ArmError::Io { context: "binding the controller socket", source })?;
        socket
            .set_read_timeout(Some(Duration::from_millis(10)))
            .map_err(|source| ArmError::Io { context: "setting the socket timeout", source })?;
        let io_socket = socket.try_clone().map_err(|source| ArmError::Io { context: "cloning the controller socket", source })?;
        let inner = Arc::new((
            Mutex::new(Inner {
                latest: None,
                last_rx: None,
                setpoint: Setpoint { qd_rad_s: vec![0.0; cfg.joints], until: Instant::now() },
                pending: None,
                stats: LinkStats::default(),
                rtt_us: VecDeque::with_capacity(WINDOW),
                turnaround_us: VecDeque::with_capacity(WINDOW),
                last_seq: 0,
                last_rtt_seq: 0,
                ack: None,
                wrong_joint_count: false,
                hello: Some(Handshake::new(&cfg.key)?),
                link: None,
            }),
            Condvar::new(),
        ));
        let stop = Arc::new(AtomicBool::new(false));
        let io = {
            let (inner, stop, cfg) = (inner.clone(), stop.clone(), cfg.clone());
            std::thread::Builder::new()
                .name("udp-arm".into())
                .spawn(move || io_loop(io_socket, cfg, inner, stop))
                .map_err(|source| ArmError::Io { context: "spawning the controller I/O thread", source })?
        };
        let mut arm = UdpArm { cfg, socket, inner, stop, io: Some(io), next_id: 1 };
        arm.handshake()?;
        arm.request(RequestAction::Connect)?;
        Ok(arm)
    }

    /// Sends the hello (again every `request_retry`) until the I/O thread has
    /// checked the arm's challenge, at most `request_timeout`.
    fn handshake(&mut self) -> Result<(), ArmError> {
        let (lock, cv) = &*self.inner;
        let deadline = Instant::now() + self.cfg.request_timeout;
        let mut g = lock.lock().map_err(|_| ArmError::Disconnected)?;
        loop {
            if g.link.is_some() {
                return Ok(());
            }
            let Some(hello) = g.hello.as_ref().map(Handshake::hello) else { return Err(ArmError::Disconnected) };
            let _ = self.socket.send_to(&hello, self.cfg.server);
            let now = Instant::now();
            if now >= deadline {
                return Err(ArmError::Handshake { server: self.cfg.server, after: self.cfg.request_timeout });
            }
            g = cv.wait_timeout(g, (deadline - now).min(self.cfg.request_retry)).map_err(|_| ArmError::Disconnected)?.0;
        }
    }

    /// Sends a request and waits for the arm's answer; an error if refused.
    pub fn request(&mut self, action: RequestAction) -> Result<(), ArmError> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        let msg = RequestMsg { id, action };
        let (lock, cv) = &*self.inner;
        let mut out = Vec::with_capacity(protocol::REQUEST_LEN);
        let deadline = Instant::now() + self.cfg.request_timeout;
        let mut g = lock.lock().map_err(|_| ArmError::Disconnected)?;
        g.pending = Some(msg);
        // Sent under the lock, so no command overtakes it with a later counter.
        g.seal(Message::Request(msg), &mut out)?;
        let _ = self.socket.send_to(&out, self.cfg.server);
        loop {
            if let Some(result) = g.ack.filter(|(i, _)| *i == id).map(|(_, r)| r) {
                g.pending = None;
                return if result == RequestResult::Ok { Ok(()) } else { Err(ArmError::Refused { action, result }) };
            }
            if g.wrong_joint_count {
                return Err(ArmError::JointCount { expected: self.cfg.joints, found: g.latest.as_ref().map_or(0, ArmState::joint_count) });
            }
            let now = Instant::now();
            if now >= deadline {
                g.pending = None;
                return Err(ArmError::Timeout { what: "the arm's acknowledgement", after: self.cfg.request_timeout });
            }
            let (ng, _) = cv.wait_timeout(g, (deadline - now).min(self.cfg.request_retry)).map_err(|_| ArmError::Disconnected)?;
            g = ng;
        }
    }

    pub fn enable(&mut self) -> Result<(), ArmError> {
        self.request(RequestAction::Enable)
    }
    pub fn disable(&mut self) -> Result<(), ArmError> {
        self.request(RequestAction::Disable)
    }
    pub fn home(&mut self) -> Result<(), ArmError> {
        self.request(RequestAction::Home)
    }
    pub fn reset(&mut self) -> Result<(), ArmError> {
        self.request(RequestAction::Reset)
    }

    /// Link statistics so far.
    pub fn link_stats(&self) -> LinkStats {
        match self.inner.0.lock() {
            Ok(g) => {
                let mut s = g.stats.clone();
                s.arm_round_trip = summarize(&g.rtt_us);
                s.turnaround = summarize(&g.turnaround_us);
                s
            }
            Err(_) => LinkStats::default(),
        }
    }

    /// Waits up to `timeout` for a state newer than `after` (a sequence).
    pub fn wait_state(&self, after: u64, timeout: Duration) -> Result<ArmState, ArmError> {
        let (lock, cv) = &*self.inner;
        let deadline = Instant::now() + timeout;
        let mut g = lock.lock().map_err(|_| ArmError::Disconnected)?;
        loop {
            if let Some(s) = g.latest.as_ref().filter(|s| s.sequence > after) {
                return Ok(s.clone());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ArmError::Timeout { what: "a new arm state", after: timeout });
            }
            g = cv.wait_timeout(g, deadline - now).map_err(|_| ArmError::Disconnected)?.0;
        }
    }

    /// Stops the I/O thread without a word to the arm, as a crashed controller
    /// would: the arm's watchdog must stop it.
    pub fn abandon(mut self) {
        self.stop_io(); // with the thread gone, drop sends nothing
    }

    fn stop_io(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(j) = self.io.take() {
            let _ = j.join();
        }
    }
}

impl Drop for UdpArm {
    fn drop(&mut self) {
        if self.io.is_some()
            && let Ok(mut g) = self.inner.0.lock()
        {
            let id = self.next_id;
            let mut out = Vec::with_capacity(protocol::REQUEST_LEN);
            if g.seal(Message::Request(RequestMsg { id, action: RequestAction::Disconnect }), &mut out).is_ok() {
                let _ = self.socket.send_to(&out, self.cfg.server);
            }
        }
        self.stop_io();
    }
}

impl Arm for UdpArm {
    fn joint_count(&self) -> usize {
        self.cfg.joints
    }

    fn state(&mut self) -> Result<ArmState, ArmError> {
        let g = self.inner.0.lock().map_err(|_| ArmError::Disconnected)?;
        let (Some(s), Some(rx)) = (&g.latest, g.last_rx) else { return Err(ArmError::NoState) };
        let silent_for = rx.elapsed();
        if silent_for > self.cfg.link_timeout {
            return Err(ArmError::LinkLost { silent_for, timeout: self.cfg.link_timeout });
        }
        Ok(s.clone())
    }

    fn command_joint_velocity(&mut self, qd_rad_s: &[f64], validity: Duration) -> Result<(), ArmError> {
        check_joint_velocity(qd_rad_s, self.cfg.joints)?;
        if validity.is_zero() {
            return Err(ArmError::BadValidity(validity));
        }
        let mut g = self.inner.0.lock().map_err(|_| ArmError::Disconnected)?;
        g.setpoint = Setpoint { qd_rad_s: qd_rad_s.to_vec(), until: Instant::now() + validity };
        Ok(())
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        let zeros = vec![0.0; self.cfg.joints];
        self.command_joint_velocity(&zeros, Duration::from_secs(3600))
    }

    fn link_report(&self) -> Option<String> {
        Some(self.link_stats().to_string())
    }
}

fn push(w: &mut VecDeque<u32>, x: u32) {
    if w.len() == WINDOW {
        w.pop_front();
    }
    w.push_back(x);
}

fn io_loop(socket: UdpSocket, cfg: UdpArmConfig, inner: Arc<(Mutex<Inner>, Condvar)>, stop: Arc<AtomicBool>) {
    let mut buf = vec![0u8; 2048];
    let mut out = Vec::with_capacity(protocol::MAX_MESSAGE_LEN);
    let mut last_request_send = Instant::now();
    let (lock, cv) = &*inner;
    // Bounded by `stop`: each wait is at most the socket's 10 ms timeout.
    while !stop.load(Ordering::Relaxed) {
        let received = socket.recv_from(&mut buf);
        let rx_at = Instant::now();
        let Ok(mut g) = lock.lock() else { return };
        // Retransmit an unacknowledged request.
        if let Some(req) = g.pending
            && last_request_send.elapsed() >= cfg.request_retry
        {
            if g.seal(Message::Request(req), &mut out).is_ok() {
                let _ = socket.send_to(&out, cfg.server);
            }
            last_request_send = Instant::now();
        }
        let (len, from) = match received {
            Ok(x) => x,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(_) => continue,
        };
        if from != cfg.server {
            g.stats.foreign += 1;
            continue;
        }
        let state = match receive(&mut g, &buf[..len]) {
            Received::State(s) => *s,
            Received::Challenge => {
                drop(g);
                cv.notify_all();
                continue;
            }
            Received::Nothing => continue,
        };
        g.stats.states_received += 1;
        if state.q_rad.len() != cfg.joints {
            g.wrong_joint_count = true;
            cv.notify_all();
            continue;
        }
        if state.sequence <= g.last_seq {
            g.stats.states_late += 1;
            continue;
        }
        if g.last_seq != 0 {
            g.stats.states_lost += state.sequence - g.last_seq - 1;
        }
        g.last_seq = state.sequence;
        // Answer first: the arm's round trip is what matters.
        let now = Instant::now();
        let (qd, validity) = if g.setpoint.until > now {
            (g.setpoint.qd_rad_s.clone(), (g.setpoint.until - now).min(cfg.max_wire_validity))
        } else {
            g.stats.commands_expired_setpoint += 1;
            (vec![0.0; cfg.joints], cfg.max_wire_validity)
        };
        let cmd = CommandMsg {
            state_sequence: state.sequence,
            validity_us: u32::try_from(validity.as_micros()).unwrap_or(u32::MAX).max(1),
            qd_rad_s: qd,
        };
        if g.seal(Message::Command(cmd), &mut out).is_ok() && socket.send_to(&out, cfg.server).is_ok() {
            g.stats.commands_sent += 1;
            let t = u32::try_from(rx_at.elapsed().as_micros()).unwrap_or(u32::MAX);
            push(&mut g.turnaround_us, t);
        }
        if let (Some(l), true) = (state.last_command_latency_us, state.last_command_sequence > g.last_rtt_seq) {
            push(&mut g.rtt_us, l);
            g.last_rtt_seq = state.last_command_sequence;
        }
        if state.request_id != 0 {
            g.ack = Some((state.request_id, state.request_result));
        }
        g.latest = Some(state.to_arm_state(rx_at));
        g.last_rx = Some(rx_at);
        drop(g);
        cv.notify_all();
    }
}

enum Received {
    State(Box<protocol::StateMsg>),
    /// The handshake's answer: the session is open.
    Challenge,
    Nothing,
}

/// Checks a datagram from the arm: during the handshake its challenge, then
/// the session's states (MAC, session, counter). Counts and drops the rest.
fn receive(g: &mut Inner, bytes: &[u8]) -> Received {
    if let Some(hs) = &g.hello {
        return match hs.accept(bytes) {
            Ok(link) => {
                g.link = Some(link);
                g.hello = None;
                Received::Challenge
            }
            Err(protocol::HandshakeError::Protocol(protocol::ProtocolError::BadMac)) => {
                g.stats.unauthenticated += 1;
                Received::Nothing
            }
            Err(protocol::HandshakeError::Stale) => {
                g.stats.replayed += 1;
                Received::Nothing
            }
            Err(_) => {
                g.stats.decode_errors += 1;
                Received::Nothing
            }
        };
    }
    let Some(link) = g.link.as_mut() else { return Received::Nothing };
    if protocol::peek(bytes).is_ok_and(|h| h.kind == protocol::Kind::Challenge) {
        return Received::Nothing; // the arm answering a resent hello again
    }
    match link.open(bytes) {
        Ok(Message::State(s)) => Received::State(Box::new(s)),
        Ok(_) => {
            g.stats.decode_errors += 1;
            Received::Nothing
        }
        Err(LinkError::Replayed { .. }) => {
            g.stats.replayed += 1;
            Received::Nothing
        }
        Err(LinkError::WrongSession { .. } | LinkError::Protocol(protocol::ProtocolError::BadMac)) => {
            g.stats.unauthenticated += 1;
            Received::Nothing
        }
        Err(LinkError::Protocol(_)) => {
            g.stats.decode_errors += 1;
            Received::Nothing
        }
    }
}
