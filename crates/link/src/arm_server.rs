//! The arm side: a [`Supervisor`] and a [`JointDriver`] behind a UDP socket,
//! on a thread that owns the clock.
//!
//! Each cycle (the driver's period): take pending datagrams, read the driver,
//! let the supervisor pick the output velocity, write it, and send the state to
//! the session's controller. Between cycles the thread waits on the socket until
//! the next deadline, so a command is judged (and its round trip measured) the
//! moment it arrives, and followed from the next cycle on.
//!
//! Sessions: a controller proves that it holds the arm's key in a handshake
//! (hello, challenge with the arm's fresh nonce, connect under the new
//! session's key) and receives the state stream from then on. Only that
//! session, from that address, with a counter above the last one, may command;
//! a second controller can take over only while the arm is disabled (as after
//! a watchdog fault), so two controllers can never command one moving arm.
//!
//! An arm without a key ([`ArmKey::UNKEYED`]) binds loopback only and drops
//! datagrams from beyond it, unless `insecure` is set; every state it sends says
//! so in its flags.
//!
//! The local handle ([`ArmServerHandle`]) is the pendant: it can always enable,
//! home, reset and disable, also when `remote_requests` is off.
//!
//! `ArmServer::new(driver, config)` is the seam for `serve-sim` (the rapier
//! simulation as a [`JointDriver`]) and for a real motion controller.

use crate::driver::{JointDriver, JointReading};
use crate::key::{self, ArmKey};
use crate::protocol::{
    self, ChallengeMsg, Envelope, Kind, LinkError, LinkFlags, MacKey, Message, RequestAction, RequestMsg, RequestResult, SessionLink,
    StateMsg,
};
use crate::safety::{ConfigError, SafetyConfig, Supervisor, bump};
use crate::{ArmState, ArmStatus};
use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// The server's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmServerConfig {
    /// Where to listen; `127.0.0.1:0` picks a free loopback port.
    pub bind: SocketAddr,
    pub safety: SafetyConfig,
    /// Whether controllers may enable, home and reset over the network (the
    /// pendant always may). Off is the stricter choice for a real cell.
    pub remote_requests: bool,
    /// How many cycles the trace keeps (0: none).
    pub trace_len: usize,
    /// The clock the safety rules run on.
    pub clock: ArmClock,
    /// The pre-shared key; [`ArmKey::UNKEYED`] for none.
    pub key: ArmKey,
    /// Without a key, take datagrams from beyond loopback all the same (and
    /// bind any address). Flagged in every state.
    pub insecure: bool,
}

/// The arm's clock: what "now" is for the watchdog, validities and latencies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ArmClock {
    /// The host's monotonic clock: a real arm, which moves in wall time.
    #[default]
    Wall,
    /// Cycles run times the period: for a driver whose motion advances one
    /// period per cycle whatever the wall clock does (the simulator). A server
    /// thread descheduled for 100 ms (this VM stalls 35 ms when idle) then
    /// freezes the simulated arm and its watchdog together, instead of
    /// tripping the watchdog on commands that were on time in the arm's own
    /// time; a silent controller still trips it after the same number of cycles.
    Cycles,
}

impl ArmServerConfig {
    /// On a free loopback port, remote requests on, a 10 s trace at 500 Hz.
    pub fn loopback(safety: SafetyConfig) -> Self {
        ArmServerConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            safety,
            remote_requests: true,
            trace_len: 5000,
            clock: ArmClock::Wall,
            key: ArmKey::UNKEYED,
            insecure: false,
        }
    }
}

/// Errors of the arm server.
#[derive(Debug, Error)]
pub enum ServerError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("the safety configuration's period {config:?} differs from the driver's {driver:?}")]
    PeriodMismatch { config: Duration, driver: Duration },
    #[error("{context}: {source}")]
    Io { context: &'static str, source: std::io::Error },
    #[error(
        "an arm without a key binds loopback only, not {0}: give it a key (moment-servo keygen FILE, then --key FILE on both sides) or, on a network you trust, --insecure"
    )]
    UnkeyedBeyondLoopback(SocketAddr),
    #[error("the server thread has stopped")]
    Stopped,
    #[error("the server thread panicked")]
    Panicked,
}

/// One cycle as the server saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceSample {
    pub sequence: u64,
    pub arm_time: Duration,
    pub q_rad: Vec<f64>,
    pub qd_rad_s: Vec<f64>,
    pub qd_out_rad_s: Vec<f64>,
    pub status: ArmStatus,
    /// Commands accepted so far ([`crate::ArmCounters::commands_accepted`]): when it
    /// last grew is when the controller last spoke, on the arm's clock.
    pub commands_accepted: u32,
}

/// The server's latest state and session.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerSnapshot {
    pub state: ArmState,
    pub peer: Option<SocketAddr>,
}

struct Shared {
    snapshot: Option<ServerSnapshot>,
    trace: VecDeque<TraceSample>,
}

struct LocalRequest {
    action: RequestAction,
    reply: mpsc::Sender<RequestResult>,
}

/// The arm server, before it runs. See the module doc.
pub struct ArmServer<D: JointDriver> {
    driver: D,
    sup: Supervisor,
    socket: UdpSocket,
    cfg: ArmServerConfig,
    handshake_key: MacKey,
    link: LinkFlags,
    peer: Option<Session>,
    /// Handshakes answered but not yet connected, newest last.
    pending: VecDeque<Session>,
    /// The controller nonces of the last hellos answered: a replayed hello is
    /// refused, so recorded hellos cannot crowd out a controller's handshake.
    seen_hellos: VecDeque<[u8; protocol::NONCE_LEN]>,
    /// The old session after a disconnect: it gets one last state (with its ack).
    closing: Option<Session>,
    /// A controller refused a session: it gets one state answering its request.
    refusal: Option<(Session, u32)>,
    start: Instant,
    sequence: u64,
    ack: (u32, RequestResult),
    last_good: JointReading,
    /// Arm time of the last cycle (its `now`).
    cycle_time: Duration,
    /// Wall time (since `start`) at which the last states went out, by
    /// sequence: the round trip a state's command reports is wall time under
    /// either clock (under [`ArmClock::Cycles`] the arm's own time does not
    /// advance between a state and its command).
    sent_wall: VecDeque<(u64, Duration)>,
    /// Wall time from the last accepted command's state to its receipt.
    round_trip: Option<Duration>,
    out: Vec<u8>,
}

/// States whose send time is kept for the round trip (a command answers one
/// of the last few).
const SENT_WALL: usize = 64;

/// A session of the link: who, and its [`SessionLink`] (id, key, the
/// counters both ways).
#[derive(Debug, Clone)]
struct Session {
    addr: SocketAddr,
    link: SessionLink,
    /// Arm time of the handshake (pending sessions expire).
    opened: Duration,
    /// The challenge that opened it, sent again to a resent hello.
    challenge: ChallengeMsg,
}

/// Handshakes kept pending at once; a newer one evicts the oldest.
const PENDING_MAX: usize = 8;
/// Hello nonces remembered against replay.
const HELLOS_REMEMBERED: usize = 4096;
/// A pending handshake not connected within this is forgotten.
const PENDING_TTL: Duration = Duration::from_secs(5);

/// A datagram as the receiver thread took it off the socket.
struct Datagram {
    bytes: Vec<u8>,
    from: SocketAddr,
    /// Arm time of receipt.
    at: Duration,
}

/// Datagrams longer than this are cut by the kernel; they fail as bad length.
const RECV_BUF: usize = 2048;
/// The most datagrams taken in one drain, so a flood cannot starve the cycle.
const DRAIN_MAX: usize = 256;
/// Datagrams queued between the receiver and the cycle thread; more are dropped
/// (and show up as the controller's losses).
const QUEUE: usize = 1024;

impl<D: JointDriver + 'static> ArmServer<D> {
    /// Checks the configuration against the driver and binds the socket.
    pub fn new(driver: D, cfg: ArmServerConfig) -> Result<Self, ServerError> {
        let n = driver.joint_count();
        cfg.safety.validate(n)?;
        if cfg.safety.period != driver.period() {
            return Err(ServerError::PeriodMismatch { config: cfg.safety.period, driver: driver.period() });
        }
        let sup = Supervisor::new(cfg.safety.clone())?;
        let unkeyed = cfg.key.is_unkeyed();
        if unkeyed && !cfg.insecure && !cfg.bind.ip().is_loopback() {
            return Err(ServerError::UnkeyedBeyondLoopback(cfg.bind));
        }
        let socket = UdpSocket::bind(cfg.bind).map_err(|source| ServerError::Io { context: "binding the arm socket", source })?;
        Ok(ArmServer {
            driver,
            sup,
            socket,
            handshake_key: MacKey::handshake(&cfg.key),
            link: LinkFlags { unkeyed, insecure: unkeyed && cfg.insecure },
            peer: None,
            pending: VecDeque::with_capacity(PENDING_MAX),
            seen_hellos: VecDeque::with_capacity(HELLOS_REMEMBERED),
            closing: None,
            refusal: None,
            start: Instant::now(),
            sequence: 0,
            ack: (0, RequestResult::None),
            last_good: JointReading { q_rad: vec![0.0; n], qd_rad_s: vec![0.0; n], homed: false, estop: false },
            cycle_time: Duration::ZERO,
            sent_wall: VecDeque::with_capacity(SENT_WALL),
            round_trip: None,
            out: Vec::with_capacity(protocol::MAX_MESSAGE_LEN),
            cfg,
        })
    }

    /// The address controllers send to.
    pub fn local_addr(&self) -> Result<SocketAddr, ServerError> {
        self.socket.local_addr().map_err(|source| ServerError::Io { context: "reading the arm socket's address", source })
    }

    /// Runs the server on its own thread until the handle is shut down or dropped.
    pub fn spawn(mut self) -> Result<ArmServerHandle, ServerError> {
        let addr = self.local_addr()?;
        let (tx, rx) = mpsc::channel();
        let shared = Arc::new(Mutex::new(Shared { snapshot: None, trace: VecDeque::with_capacity(self.cfg.trace_len) }));
        let stop = Arc::new(AtomicBool::new(false));
        self.start = Instant::now();
        let start = self.start;
        let (sh, st) = (shared.clone(), stop.clone());
        let (dtx, drx) = mpsc::sync_channel(QUEUE);
        let rx_socket = self.socket.try_clone().map_err(|source| ServerError::Io { context: "cloning the arm socket", source })?;
        let rx_stop = stop.clone();
        let receiver = std::thread::Builder::new()
            .name("arm-server-rx".into())
            .spawn(move || receive(rx_socket, start, dtx, rx_stop))
            .map_err(|source| ServerError::Io { context: "spawning the arm receiver thread", source })?;
        let join = std::thread::Builder::new()
            .name("arm-server".into())
            .spawn(move || {
                self.run(rx, drx, sh, st);
                let _ = receiver.join();
            })
            .map_err(|source| ServerError::Io { context: "spawning the arm server thread", source })?;
        Ok(ArmServerHandle { addr, start, requests: tx, shared, stop, join: Some(join) })
    }

    fn run(
        mut self,
        requests: mpsc::Receiver<LocalRequest>,
        datagrams: mpsc::Receiver<Datagram>,
        shared: Arc<Mutex<Shared>>,
        stop: Arc<AtomicBool>,
    ) {
        let period = self.cfg.safety.period;
        let mut next = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            while let Ok(r) = requests.try_recv() {
                let result = self.local(r.action);
                let _ = r.reply.send(result);
            }
            // What came in time is judged before the watchdog looks, also after
            // a late wake-up.
            for d in datagrams.try_iter().take(DRAIN_MAX) {
                self.handle(&d);
            }
            self.cycle(&shared);
            next += period;
            let now = Instant::now();
            if now > next + period {
                bump(&mut self.sup.counters_mut().overrun_cycles);
                next = now + period;
            }
            self.receive_until(&datagrams, next);
        }
        // Shutting the server down is not a safe stop for a real arm (it would
        // be disabled first); the kinematic and simulated drivers just halt.
        let _ = self.driver.write_velocity(&vec![0.0; self.sup.joint_count()]);
    }

    fn cycle(&mut self, shared: &Mutex<Shared>) {
        let now = match self.cfg.clock {
            ArmClock::Wall => self.start.elapsed(),
            ArmClock::Cycles => self.cfg.safety.period * u32::try_from(self.sequence).unwrap_or(u32::MAX),
        };
        self.cycle_time = now;
        let n = self.sup.joint_count();
        match self.driver.read() {
            Ok(r) if r.q_rad.len() == n && r.qd_rad_s.len() == n && r.q_rad.iter().chain(&r.qd_rad_s).all(|x| x.is_finite()) => {
                self.last_good = r;
            }
            _ => self.sup.driver_fault(),
        }
        let out = self.sup.tick(now, &self.last_good).to_vec();
        if self.driver.write_velocity(&out).is_err() {
            self.sup.driver_fault();
        }
        self.sequence += 1;
        self.sup.record_sent(self.sequence, now);
        if self.sent_wall.len() == SENT_WALL {
            self.sent_wall.pop_front();
        }
        self.sent_wall.push_back((self.sequence, self.start.elapsed()));
        let msg = StateMsg {
            sequence: self.sequence,
            arm_time_ns: u64::try_from(now.as_nanos()).unwrap_or(u64::MAX),
            period_us: u32::try_from(self.cfg.safety.period.as_micros()).unwrap_or(u32::MAX),
            status: self.sup.status(self.peer.is_some()),
            link: self.link,
            request_id: self.ack.0,
            request_result: self.ack.1,
            last_command_latency_us: self.round_trip.map(|d| u32::try_from(d.as_micros()).unwrap_or(u32::MAX - 1)),
            last_command_sequence: self.sup.last_accepted(),
            q_rad: self.last_good.q_rad.clone(),
            qd_rad_s: self.last_good.qd_rad_s.clone(),
            qd_out_rad_s: out,
            counters: *self.sup.counters(),
        };
        // A send error (no route, buffer full) is a lost state: the
        // controller's silence then trips the watchdog if it lasts.
        if let Some(p) = self.peer.as_mut() {
            send(&self.socket, &mut self.out, p, Message::State(msg.clone()));
        }
        if let Some(mut c) = self.closing.take() {
            send(&self.socket, &mut self.out, &mut c, Message::State(msg.clone()));
        }
        if let Some((mut to, id)) = self.refusal.take() {
            let refused = StateMsg {
                request_id: id,
                request_result: RequestResult::RefusedSession,
                status: ArmStatus { connected: false, ..msg.status },
                ..msg.clone()
            };
            send(&self.socket, &mut self.out, &mut to, Message::State(refused));
        }
        if let Ok(mut sh) = shared.lock() {
            if self.cfg.trace_len > 0 {
                if sh.trace.len() == self.cfg.trace_len {
                    sh.trace.pop_front();
                }
                sh.trace.push_back(TraceSample {
                    sequence: msg.sequence,
                    arm_time: now,
                    q_rad: msg.q_rad.clone(),
                    qd_rad_s: msg.qd_rad_s.clone(),
                    qd_out_rad_s: msg.qd_out_rad_s.clone(),
                    status: msg.status,
                    commands_accepted: msg.counters.commands_accepted,
                });
            }
            sh.snapshot = Some(ServerSnapshot { state: msg.to_arm_state(Instant::now()), peer: self.peer.as_ref().map(|p| p.addr) });
        }
    }

    /// Waits for datagrams until `deadline`, handling each on arrival. The wait
    /// is a futex with a high-resolution timeout (a socket timeout would be
    /// rounded to the kernel's tick, several milliseconds).
    fn receive_until(&mut self, datagrams: &mpsc::Receiver<Datagram>, deadline: Instant) {
        for _ in 0..DRAIN_MAX {
            let Some(left) = deadline.checked_duration_since(Instant::now()).filter(|d| *d > Duration::from_micros(20)) else { return };
            match datagrams.recv_timeout(left) {
                Ok(d) => self.handle(&d),
                Err(_) => return,
            }
        }
    }

    /// Sends `s`'s challenge, under the handshake key, with counter 0: the
    /// session's own datagrams count from 1.
    fn send_challenge(&mut self, s: &Session) {
        let env = Envelope { session: s.link.session(), counter: 0, message: Message::Challenge(s.challenge) };
        if protocol::encode_into(&env, &self.handshake_key, &mut self.out).is_ok() {
            let _ = self.socket.send_to(&self.out, s.addr);
        }
    }

    /// Judges one datagram: its structure, its source, its session and key, its
    /// MAC, its counter, then its message. Every rejection is counted once.
    fn handle(&mut self, d: &Datagram) {
        let at = match self.cfg.clock {
            ArmClock::Wall => d.at,
            // Within the cycle of the last state sent.
            ArmClock::Cycles => self.cycle_time,
        };
        let from = d.from;
        let header = match protocol::peek(&d.bytes) {
            Ok(h) => h,
            Err(e) => return self.sup.count_decode_error(&e),
        };
        if self.link.unkeyed && !self.link.insecure && !from.ip().is_loopback() {
            return bump(&mut self.sup.counters_mut().not_loopback);
        }
        match header.kind {
            Kind::State | Kind::Challenge => bump(&mut self.sup.counters_mut().wrong_direction),
            Kind::Hello => match protocol::decode(&d.bytes, &self.handshake_key) {
                Ok(Envelope { message: Message::Hello(h), .. }) => self.challenge(from, h.controller_nonce, at),
                Ok(_) => bump(&mut self.sup.counters_mut().malformed),
                Err(e) => self.sup.count_decode_error(&e),
            },
            Kind::Command | Kind::Request => {
                let open = self.peer.as_ref().is_some_and(|p| p.link.session() == header.session);
                let pending = self.pending.iter().position(|p| p.link.session() == header.session && p.addr == from);
                // The session's link checks the MAC and the counter.
                let opened = match (open, pending) {
                    (true, _) if self.peer.as_ref().is_some_and(|p| p.addr != from) => {
                        return bump(&mut self.sup.counters_mut().wrong_peer);
                    }
                    (true, _) => self.peer.as_mut().map(|p| p.link.open(&d.bytes)),
                    (false, Some(k)) => self.pending.get_mut(k).map(|p| p.link.open(&d.bytes)),
                    (false, None) => return bump(&mut self.sup.counters_mut().wrong_session),
                };
                let message = match opened {
                    None => return,
                    Some(Ok(m)) => m,
                    Some(Err(LinkError::Protocol(e))) => return self.sup.count_decode_error(&e),
                    Some(Err(LinkError::Replayed { .. })) => return bump(&mut self.sup.counters_mut().replayed),
                    Some(Err(LinkError::WrongSession { .. })) => return bump(&mut self.sup.counters_mut().wrong_session),
                };
                match (open, pending, message) {
                    (true, _, Message::Command(c)) => {
                        if self.sup.on_command(&c, at).is_ok()
                            && let Some(&(_, sent)) = self.sent_wall.iter().rev().find(|(q, _)| *q == c.state_sequence)
                        {
                            self.round_trip = Some(d.at.saturating_sub(sent));
                        }
                    }
                    (true, _, Message::Request(r)) => self.remote(r),
                    (false, Some(k), Message::Request(r)) if r.action == RequestAction::Connect => {
                        if let Some(s) = self.pending.remove(k) {
                            self.connect(s, r.id);
                        }
                    }
                    // Anything but a connect in a session not yet open.
                    _ => bump(&mut self.sup.counters_mut().wrong_session),
                }
            }
        }
    }

    /// Answers a hello: a new pending session with a fresh arm nonce and id,
    /// its key derived from both nonces, and a challenge to the sender.
    fn challenge(&mut self, from: SocketAddr, controller_nonce: [u8; protocol::NONCE_LEN], at: Duration) {
        if self.seen_hellos.contains(&controller_nonce) {
            // The controller resending its hello (our challenge was lost) gets
            // the same challenge again; anyone else replaying it gets nothing.
            let again = self.pending.iter().find(|p| p.addr == from && p.challenge.controller_nonce == controller_nonce).cloned();
            return match again {
                Some(p) => self.send_challenge(&p),
                None => bump(&mut self.sup.counters_mut().replayed),
            };
        }
        let (Ok(arm_nonce), Ok(id)) = (key::nonce(), key::session_id()) else {
            // No randomness, no session: the controller's handshake times out.
            return bump(&mut self.sup.counters_mut().requests_refused);
        };
        if self.seen_hellos.len() == HELLOS_REMEMBERED {
            self.seen_hellos.pop_front();
        }
        self.seen_hellos.push_back(controller_nonce);
        self.pending.retain(|p| at.saturating_sub(p.opened) < PENDING_TTL && p.addr != from);
        if self.pending.len() == PENDING_MAX {
            self.pending.pop_front();
        }
        let challenge = ChallengeMsg { controller_nonce, arm_nonce };
        let link = SessionLink::new(id, MacKey::session(&self.cfg.key, id, &arm_nonce, &controller_nonce), 0);
        let session = Session { addr: from, link, opened: at, challenge };
        bump(&mut self.sup.counters_mut().handshakes);
        self.send_challenge(&session);
        self.pending.push_back(session);
    }

    /// A connect in a pending session that proved the key: it becomes the
    /// session, unless another controller holds the arm enabled.
    fn connect(&mut self, new: Session, id: u32) {
        if matches!(&self.peer, Some(p) if p.addr != new.addr && self.sup.status(true).enabled) {
            // Tell the refused controller once, in a state of its own; the
            // session's acknowledgements are not touched.
            self.refusal = Some((new, id));
            bump(&mut self.sup.counters_mut().requests_refused);
            return;
        }
        if self.peer.as_ref().is_none_or(|p| p.addr != new.addr) {
            // Another controller: nothing of the old session carries over.
            self.sup.disarm();
        }
        // The connect's id starts the new session's id sequence.
        self.peer = Some(new);
        self.finish_request(id, RequestResult::Ok);
    }

    fn remote(&mut self, r: RequestMsg) {
        if r.action == RequestAction::Connect || r.id == self.ack.0 {
            return; // a retransmission: acknowledged in every state already
        }
        let result = if !self.cfg.remote_requests && r.action != RequestAction::Disconnect && r.action != RequestAction::Disable {
            RequestResult::RefusedRemote
        } else {
            self.apply(r.action)
        };
        if r.action == RequestAction::Disconnect {
            self.closing = self.peer.take();
        }
        self.finish_request(r.id, result);
    }

    fn finish_request(&mut self, id: u32, result: RequestResult) {
        let c = self.sup.counters_mut();
        bump(if result == RequestResult::Ok { &mut c.requests_accepted } else { &mut c.requests_refused });
        self.ack = (id, result);
    }

    fn local(&mut self, action: RequestAction) -> RequestResult {
        match action {
            RequestAction::Connect => RequestResult::Ok,
            RequestAction::Disconnect => {
                self.sup.disable();
                self.peer = None;
                RequestResult::Ok
            }
            other => self.apply(other),
        }
    }

    fn apply(&mut self, action: RequestAction) -> RequestResult {
        match action {
            RequestAction::Connect => RequestResult::Ok,
            RequestAction::Disconnect | RequestAction::Disable => self.sup.disable(),
            RequestAction::Enable => self.sup.enable(),
            RequestAction::Reset => self.sup.reset(),
            RequestAction::Home => match self.sup.may_home() {
                RequestResult::Ok => match self.driver.home() {
                    Ok(()) => RequestResult::Ok,
                    Err(_) => {
                        self.sup.driver_fault();
                        RequestResult::DriverError
                    }
                },
                refused => refused,
            },
        }
    }
}

/// Seals `message` in `to`'s session with its next counter and sends it.
fn send(socket: &UdpSocket, out: &mut Vec<u8>, to: &mut Session, message: Message) {
    if to.link.seal_into(message, out).is_ok() {
        let _ = socket.send_to(out, to.addr);
    }
}

/// The receiver thread: blocks on the socket, stamps each datagram with the
/// arm time of its receipt, and queues it for the cycle thread. Ends when the
/// server stops (checked every 50 ms) or the cycle thread is gone.
fn receive(socket: UdpSocket, start: Instant, queue: mpsc::SyncSender<Datagram>, stop: Arc<AtomicBool>) {
    let mut buf = vec![0u8; RECV_BUF];
    if socket.set_read_timeout(Some(Duration::from_millis(50))).is_err() {
        return;
    }
    while !stop.load(Ordering::Relaxed) {
        match socket.recv_from(&mut buf) {
            Ok((len, from)) => {
                let d = Datagram { bytes: buf[..len.min(RECV_BUF)].to_vec(), from, at: start.elapsed() };
                match queue.try_send(d) {
                    Ok(()) | Err(mpsc::TrySendError::Full(_)) => {}
                    Err(mpsc::TrySendError::Disconnected(_)) => return,
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => {} // e.g. an ICMP error surfacing; the loop is bounded by `stop`
        }
    }
}

/// The running server: its address, its state, its trace and the pendant.
/// Dropping it stops the server thread.
pub struct ArmServerHandle {
    addr: SocketAddr,
    start: Instant,
    requests: mpsc::Sender<LocalRequest>,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    join: Option<JoinHandle<()>>,
}

impl ArmServerHandle {
    /// The address controllers send to.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The host instant of the arm clock's zero (arm time = `start().elapsed()`).
    pub fn start(&self) -> Instant {
        self.start
    }

    /// The latest cycle's state and session (`None` before the first cycle).
    pub fn snapshot(&self) -> Option<ServerSnapshot> {
        self.shared.lock().ok().and_then(|s| s.snapshot.clone())
    }

    /// The last `trace_len` cycles, oldest first.
    pub fn trace(&self) -> Vec<TraceSample> {
        self.shared.lock().map(|s| s.trace.iter().cloned().collect()).unwrap_or_default()
    }

    /// Runs a pendant request at the next cycle and returns its result.
    pub fn request(&self, action: RequestAction) -> Result<RequestResult, ServerError> {
        let (reply, rx) = mpsc::channel();
        self.requests.send(LocalRequest { action, reply }).map_err(|_| ServerError::Stopped)?;
        rx.recv_timeout(Duration::from_secs(2)).map_err(|_| ServerError::Stopped)
    }

    /// Waits (polling, at most `timeout`) until `pred` holds for a snapshot.
    pub fn wait_for(&self, timeout: Duration, mut pred: impl FnMut(&ServerSnapshot) -> bool) -> Option<ServerSnapshot> {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if let Some(s) = self.snapshot()
                && pred(&s)
            {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }

    /// Stops the server thread and waits for it.
    pub fn shutdown(mut self) -> Result<(), ServerError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<(), ServerError> {
        self.stop.store(true, Ordering::Relaxed);
        match self.join.take() {
            Some(j) => j.join().map_err(|_| ServerError::Panicked),
            None => Ok(()),
        }
    }
}

impl Drop for ArmServerHandle {
    fn drop(&mut self) {
        let _ = self.stop_and_join();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver::KinematicDriver;
    use crate::protocol::{CommandMsg, RequestMsg};
    use proptest::prelude::*;

    const P: Duration = Duration::from_millis(2);

    fn server(homed: bool) -> ArmServerHandle {
        let d = KinematicDriver::new(vec![0.0; 6], P, 0.0);
        let d = if homed { d.homed() } else { d };
        ArmServer::new(d, ArmServerConfig::loopback(SafetyConfig::puma260(P))).unwrap().spawn().unwrap()
    }

    /// A controller by hand: a socket and its session.
    struct Raw {
        sock: UdpSocket,
        to: SocketAddr,
        link: protocol::SessionLink,
    }

    impl Raw {
        /// Handshakes with the arm at `to` holding `key`.
        fn connect(to: SocketAddr, key: &ArmKey) -> Raw {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            sock.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
            let hs = protocol::Handshake::new(key).unwrap();
            sock.send_to(&hs.hello(), to).unwrap();
            let mut buf = [0u8; 1024];
            let (n, _) = sock.recv_from(&mut buf).unwrap();
            let link = hs.accept(&buf[..n]).unwrap();
            let mut raw = Raw { sock, to, link };
            raw.send(Message::Request(RequestMsg { id: 1, action: RequestAction::Connect }));
            raw
        }

        fn send(&mut self, m: Message) {
            let b = self.link.seal(m).unwrap();
            self.sock.send_to(&b, self.to).unwrap();
        }

        fn recv_state(&mut self) -> StateMsg {
            let mut buf = [0u8; 1024];
            for _ in 0..100 {
                let (n, _) = self.sock.recv_from(&mut buf).unwrap();
                if let Ok(Message::State(s)) = self.link.open(&buf[..n]) {
                    return s;
                }
            }
            panic!("no state");
        }
    }

    #[test]
    fn config_and_driver_must_agree() {
        let d = KinematicDriver::new(vec![0.0; 5], P, 0.0);
        assert!(matches!(ArmServer::new(d, ArmServerConfig::loopback(SafetyConfig::puma260(P))), Err(ServerError::Config(_))));
        let d = KinematicDriver::new(vec![0.0; 6], Duration::from_millis(4), 0.0);
        assert!(matches!(ArmServer::new(d, ArmServerConfig::loopback(SafetyConfig::puma260(P))), Err(ServerError::PeriodMismatch { .. })));
    }

    #[test]
    fn session_streams_states_and_only_the_peer_commands() {
        let h = server(true);
        let mut a = Raw::connect(h.addr(), &ArmKey::UNKEYED);
        let s = a.recv_state();
        assert!(s.status.connected && s.link.unkeyed && !s.link.insecure);
        a.send(Message::Request(RequestMsg { id: 2, action: RequestAction::Enable }));
        let mut s = a.recv_state();
        while s.request_id != 2 {
            s = a.recv_state();
        }
        assert_eq!(s.request_result, RequestResult::Ok);
        assert!(s.status.enabled && s.status.homed);
        // b may neither command in a's session nor take over an enabled arm.
        let b_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        let cmd =
            a.link.seal(Message::Command(CommandMsg { state_sequence: s.sequence, validity_us: 20_000, qd_rad_s: vec![0.1; 6] })).unwrap();
        b_sock.send_to(&cmd, h.addr()).unwrap();
        let mut b = Raw::connect(h.addr(), &ArmKey::UNKEYED);
        let refusal = b.recv_state();
        assert_eq!((refusal.request_id, refusal.request_result), (1, RequestResult::RefusedSession));
        let s = h.wait_for(Duration::from_secs(1), |s| s.state.counters.wrong_peer >= 1).unwrap();
        assert_eq!(s.peer, Some(a.sock.local_addr().unwrap()));
        assert_eq!(s.state.counters.requests_refused, 1);
        assert_eq!(s.state.counters.handshakes, 2);
        h.shutdown().unwrap();
    }

    #[test]
    fn an_unkeyed_arm_binds_loopback_only_unless_insecure() {
        let d = || KinematicDriver::new(vec![0.0; 6], P, 0.0);
        let any = ArmServerConfig { bind: SocketAddr::from(([0, 0, 0, 0], 0)), ..ArmServerConfig::loopback(SafetyConfig::puma260(P)) };
        let e = ArmServer::new(d(), any.clone()).err().expect("bound beyond loopback without a key");
        assert!(matches!(e, ServerError::UnkeyedBeyondLoopback(_)), "{e}");
        assert!(e.to_string().contains("--insecure"), "{e}");
        let h = ArmServer::new(d(), ArmServerConfig { insecure: true, ..any.clone() }).unwrap().spawn().unwrap();
        let s = h.wait_for(Duration::from_secs(1), |_| true).unwrap();
        drop(s);
        let port = h.addr().port();
        let mut a = Raw::connect(SocketAddr::from(([127, 0, 0, 1], port)), &ArmKey::UNKEYED);
        let s = a.recv_state();
        assert!(s.link.unkeyed && s.link.insecure, "every state flags an insecure arm");
        let keyed = ArmServerConfig { key: ArmKey::from_bytes([5; 32]), ..any };
        assert!(ArmServer::new(d(), keyed).is_ok());
    }

    #[test]
    fn pendant_requests_work_without_a_controller() {
        let h = server(false);
        assert_eq!(h.request(RequestAction::Home).unwrap(), RequestResult::RefusedNotEnabled);
        assert_eq!(h.request(RequestAction::Enable).unwrap(), RequestResult::Ok);
        assert_eq!(h.request(RequestAction::Home).unwrap(), RequestResult::Ok);
        let s = h.wait_for(Duration::from_secs(1), |s| s.state.status.homed && s.state.sequence > 3).unwrap();
        assert!(s.state.status.enabled && !s.state.status.connected);
        assert!(h.trace().len() >= 3);
    }

    #[test]
    fn an_unkeyed_arm_drops_datagrams_from_beyond_loopback() {
        let d = KinematicDriver::new(vec![0.0; 6], P, 0.0).homed();
        let mut srv = ArmServer::new(d, ArmServerConfig::loopback(SafetyConfig::puma260(P))).unwrap();
        let hello = protocol::Handshake::new(&ArmKey::UNKEYED).unwrap().hello();
        let far = SocketAddr::from(([10, 0, 0, 7], 4000));
        srv.handle(&Datagram { bytes: hello.clone(), from: far, at: Duration::ZERO });
        assert_eq!((srv.sup.counters().not_loopback, srv.sup.counters().handshakes), (1, 0));
        // The same hello from loopback is answered.
        let near = UdpSocket::bind("127.0.0.1:0").unwrap();
        srv.handle(&Datagram { bytes: hello, from: near.local_addr().unwrap(), at: Duration::ZERO });
        assert_eq!(srv.sup.counters().handshakes, 1);
    }

    /// A keyed server, not spawned, stepped by hand: a controller's session
    /// opened through `handle`, the arm enabled and homed, one command accepted.
    struct Bench {
        srv: ArmServer<KinematicDriver>,
        shared: Mutex<Shared>,
        legit: Raw,
        /// The legitimate controller's hello, as an eavesdropper recorded it.
        hello: Vec<u8>,
        at: Duration,
    }

    const KEY: ArmKey = ArmKey::from_bytes([0x5a; 32]);

    impl Bench {
        fn new() -> Bench {
            let d = KinematicDriver::new(vec![0.0; 6], P, 0.0).homed();
            let cfg = ArmServerConfig { key: KEY, trace_len: 0, ..ArmServerConfig::loopback(SafetyConfig::puma260(P)) };
            let mut srv = ArmServer::new(d, cfg).unwrap();
            let to = srv.local_addr().unwrap();
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            sock.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
            let from = sock.local_addr().unwrap();
            let hs = protocol::Handshake::new(&KEY).unwrap();
            srv.handle(&Datagram { bytes: hs.hello(), from, at: Duration::ZERO });
            let mut buf = [0u8; 1024];
            let (n, _) = sock.recv_from(&mut buf).unwrap();
            let link = hs.accept(&buf[..n]).unwrap();
            let mut legit = Raw { sock, to, link };
            let connect = legit.link.seal(Message::Request(RequestMsg { id: 1, action: RequestAction::Connect })).unwrap();
            srv.handle(&Datagram { bytes: connect, from, at: Duration::ZERO });
            assert_eq!(srv.peer.as_ref().map(|p| p.addr), Some(from));
            assert_eq!(srv.sup.enable(), RequestResult::Ok);
            let shared = Mutex::new(Shared { snapshot: None, trace: VecDeque::new() });
            let mut b = Bench { srv, shared, legit, hello: hs.hello(), at: Duration::ZERO };
            b.cycle();
            let ok = b.command();
            b.deliver(ok, from);
            assert_eq!(b.srv.sup.counters().commands_accepted, 1, "{:?}", b.srv.sup.counters());
            b
        }

        fn cycle(&mut self) {
            self.at += P;
            self.srv.start = Instant::now() - self.at;
            self.srv.cycle(&self.shared);
        }

        /// A valid command in the legitimate session for the last state.
        fn command(&mut self) -> Vec<u8> {
            let c = CommandMsg { state_sequence: self.srv.sequence, validity_us: 20_000, qd_rad_s: vec![0.05; 6] };
            self.legit.link.seal(Message::Command(c)).unwrap()
        }

        fn deliver(&mut self, bytes: Vec<u8>, from: SocketAddr) {
            self.srv.handle(&Datagram { bytes, from, at: self.at + Duration::from_micros(100) });
        }
    }

    /// How an attacker without the key, or the network, turns datagrams.
    #[derive(Debug, Clone)]
    enum Attack {
        /// A valid command with bits flipped (at least one).
        Flip(Vec<(usize, u8)>),
        /// A valid command cut short.
        Truncate(usize),
        /// Random bytes.
        Noise(Vec<u8>),
        /// A valid header and body with a made-up MAC.
        ForgeMac([u8; protocol::MAC_LEN]),
        /// A command sealed under another key, in the session's id.
        WrongKey,
        /// The command accepted first, again.
        Replay,
        /// A valid command sent from another address.
        OtherAddress,
        /// A hello recorded earlier, replayed from another address.
        ReplayHello,
        /// A connect for a session the attacker made up.
        ForgeConnect(u64),
    }

    fn attack() -> impl Strategy<Value = Attack> {
        prop_oneof![
            proptest::collection::vec((0usize..200, 1u8..=255), 1..4).prop_map(Attack::Flip),
            (0usize..108).prop_map(Attack::Truncate),
            proptest::collection::vec(any::<u8>(), 0..400).prop_map(Attack::Noise),
            any::<[u8; protocol::MAC_LEN]>().prop_map(Attack::ForgeMac),
            Just(Attack::WrongKey),
            Just(Attack::Replay),
            Just(Attack::OtherAddress),
            Just(Attack::ReplayHello),
            any::<u64>().prop_map(Attack::ForgeConnect),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

        /// The server's handling of every datagram: no panic, nothing accepted
        /// without the session's key, each rejection counted once, and the
        /// session intact afterwards.
        #[test]
        fn no_datagram_without_the_session_key_is_accepted(attacks in proptest::collection::vec(attack(), 1..40)) {
            let mut b = Bench::new();
            let first = b.srv.sup.counters().commands_accepted;
            b.cycle();
            let recorded = b.command(); // delivered once, then replayed below
            let replay = { let c = recorded.clone(); b.deliver(c, b.legit.sock.local_addr().unwrap()); recorded };
            let accepted = b.srv.sup.counters().commands_accepted;
            prop_assert_eq!(accepted, first + 1);
            let from = b.legit.sock.local_addr().unwrap();
            let stranger = SocketAddr::from(([127, 0, 0, 1], 9));
            for (accepted, a) in (accepted + 1..).zip(&attacks) {
                // The controller keeps commanding through the attack.
                b.cycle();
                let ok = b.command();
                b.deliver(ok, from);
                let (bytes, src) = match a {
                    Attack::Flip(flips) => {
                        let mut c = b.command();
                        let mut changed = false;
                        for &(i, x) in flips {
                            let i = i % c.len();
                            c[i] ^= x;
                            changed = true;
                        }
                        prop_assume!(changed);
                        (c, from)
                    }
                    Attack::Truncate(n) => { let c = b.command(); (c[..(*n).min(c.len() - 1)].to_vec(), from) }
                    Attack::Noise(v) => (v.clone(), stranger),
                    Attack::ForgeMac(tag) => {
                        let mut c = b.command();
                        let body = c.len() - protocol::MAC_LEN;
                        c[body..].copy_from_slice(tag);
                        (c, from)
                    }
                    Attack::WrongKey => {
                        let mut other = protocol::SessionLink::new(b.legit.link.session(), MacKey::session(&ArmKey::from_bytes([1; 32]), b.legit.link.session(), &[0; 16], &[0; 16]), 0);
                        let c = CommandMsg { state_sequence: b.srv.sequence, validity_us: 20_000, qd_rad_s: vec![0.5; 6] };
                        (other.seal(Message::Command(c)).unwrap(), from)
                    }
                    Attack::Replay => (replay.clone(), from),
                    Attack::OtherAddress => (b.command(), stranger),
                    Attack::ReplayHello => (b.hello.clone(), stranger),
                    Attack::ForgeConnect(session) => {
                        let mut l = protocol::SessionLink::new(*session | 1, MacKey::handshake(&ArmKey::UNKEYED), 0);
                        (l.seal(Message::Request(RequestMsg { id: 1, action: RequestAction::Connect })).unwrap(), stranger)
                    }
                };
                let before = b.srv.sup.counters().rejected();
                b.deliver(bytes, src);
                let counted = b.srv.sup.counters().rejected() - before;
                prop_assert_eq!(counted, 1, "{:?} not counted once", a);
                prop_assert_eq!(b.srv.sup.counters().commands_accepted, accepted, "accepted after {:?}", a);
                prop_assert_eq!(b.srv.peer.as_ref().map(|p| p.addr), Some(from));
            }
            prop_assert_eq!(b.srv.sup.counters().watchdog_trips, 0);
        }
    }
}
