//! The arm side: a [`Supervisor`] and a [`JointDriver`] behind a UDP socket,
//! on a thread that owns the clock.
//!
//! Each cycle (the driver's period): take pending datagrams, read the driver,
//! let the supervisor pick the output velocity, write it, and send the state to
//! the session's controller. Between cycles the thread waits on the socket until
//! the next deadline, so a command is judged (and its round trip measured) the
//! moment it arrives, and followed from the next cycle on.
//!
//! Sessions: a controller opens one with a `Connect` request and receives the
//! state stream from then on. Only that address may command; a second
//! controller can take over only while the arm is disabled (as after a
//! watchdog fault), so two controllers can never command one moving arm.
//!
//! The local handle ([`ArmServerHandle`]) is the pendant: it can always enable,
//! home, reset and disable, also when `remote_requests` is off.
//!
//! `ArmServer::new(driver, config)` is the seam for `serve-sim` (the rapier
//! simulation as a [`JointDriver`]) and for a real motion controller.

use crate::driver::{JointDriver, JointReading};
use crate::protocol::{self, Message, RequestAction, RequestMsg, RequestResult, StateMsg};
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
    peer: Option<SocketAddr>,
    /// The old peer after a disconnect: it gets one last state (with its ack).
    closing: Option<SocketAddr>,
    /// A controller refused a session: it gets one state answering its request.
    refusal: Option<(SocketAddr, u32)>,
    start: Instant,
    sequence: u64,
    ack: (u32, RequestResult),
    last_good: JointReading,
    /// Arm time of the last cycle (its `now`).
    cycle_time: Duration,
    out: Vec<u8>,
}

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
        let socket = UdpSocket::bind(cfg.bind).map_err(|source| ServerError::Io { context: "binding the arm socket", source })?;
        Ok(ArmServer {
            driver,
            sup,
            socket,
            peer: None,
            closing: None,
            refusal: None,
            start: Instant::now(),
            sequence: 0,
            ack: (0, RequestResult::None),
            last_good: JointReading { q_rad: vec![0.0; n], qd_rad_s: vec![0.0; n], homed: false, estop: false },
            cycle_time: Duration::ZERO,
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
        let msg = StateMsg {
            sequence: self.sequence,
            arm_time_ns: u64::try_from(now.as_nanos()).unwrap_or(u64::MAX),
            period_us: u32::try_from(self.cfg.safety.period.as_micros()).unwrap_or(u32::MAX),
            status: self.sup.status(self.peer.is_some()),
            request_id: self.ack.0,
            request_result: self.ack.1,
            last_command_latency_us: self.sup.last_latency().map(|d| u32::try_from(d.as_micros()).unwrap_or(u32::MAX - 1)),
            last_command_sequence: self.sup.last_accepted(),
            q_rad: self.last_good.q_rad.clone(),
            qd_rad_s: self.last_good.qd_rad_s.clone(),
            qd_out_rad_s: out,
            counters: *self.sup.counters(),
        };
        if protocol::encode_state_into(&msg, &mut self.out).is_ok() {
            for to in self.peer.iter().chain(self.closing.iter()) {
                // A send error (no route, buffer full) is a lost state: the
                // controller's silence then trips the watchdog if it lasts.
                let _ = self.socket.send_to(&self.out, to);
            }
        }
        self.closing = None;
        if let Some((to, id)) = self.refusal.take() {
            let refused = StateMsg {
                request_id: id,
                request_result: RequestResult::RefusedSession,
                status: ArmStatus { connected: false, ..msg.status },
                ..msg.clone()
            };
            if protocol::encode_state_into(&refused, &mut self.out).is_ok() {
                let _ = self.socket.send_to(&self.out, to);
            }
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
            sh.snapshot = Some(ServerSnapshot { state: msg.to_arm_state(Instant::now()), peer: self.peer });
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

    fn handle(&mut self, d: &Datagram) {
        let at = match self.cfg.clock {
            ArmClock::Wall => d.at,
            // Within the cycle of the last state sent.
            ArmClock::Cycles => self.cycle_time,
        };
        let from = d.from;
        match protocol::decode(&d.bytes) {
            Err(e) => self.sup.count_decode_error(&e),
            Ok(Message::State(_)) => bump(&mut self.sup.counters_mut().wrong_direction),
            Ok(Message::Request(r)) => self.remote(r, from),
            Ok(Message::Command(c)) => {
                if self.peer == Some(from) {
                    let _ = self.sup.on_command(&c, at);
                } else {
                    bump(&mut self.sup.counters_mut().wrong_peer);
                }
            }
        }
    }

    fn remote(&mut self, r: RequestMsg, from: SocketAddr) {
        if r.action == RequestAction::Connect {
            if matches!(self.peer, Some(p) if p != from && self.sup.status(true).enabled) {
                // Tell the refused controller once, in a state of its own; the
                // session's acknowledgements are not touched.
                self.refusal = Some((from, r.id));
                bump(&mut self.sup.counters_mut().requests_refused);
                return;
            }
            if self.peer != Some(from) {
                // A new session: nothing of the old one carries over, and its
                // acknowledgement (the connect's id) starts the new id sequence.
                self.sup.disarm();
                self.peer = Some(from);
            }
            self.finish_request(r.id, RequestResult::Ok);
            return;
        }
        if self.peer != Some(from) {
            bump(&mut self.sup.counters_mut().wrong_peer);
            return;
        }
        if r.id == self.ack.0 {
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

    const P: Duration = Duration::from_millis(2);

    fn server(homed: bool) -> ArmServerHandle {
        let d = KinematicDriver::new(vec![0.0; 6], P, 0.0);
        let d = if homed { d.homed() } else { d };
        ArmServer::new(d, ArmServerConfig::loopback(SafetyConfig::puma260(P))).unwrap().spawn().unwrap()
    }

    fn recv_state(sock: &UdpSocket) -> StateMsg {
        let mut buf = [0u8; 1024];
        for _ in 0..100 {
            let (n, _) = sock.recv_from(&mut buf).unwrap();
            if let Ok(Message::State(s)) = protocol::decode(&buf[..n]) {
                return s;
            }
        }
        panic!("no state");
    }

    fn send(sock: &UdpSocket, to: SocketAddr, m: &Message) {
        sock.send_to(&protocol::encode(m).unwrap(), to).unwrap();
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
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        a.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        b.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        send(&a, h.addr(), &Message::Request(RequestMsg { id: 1, action: RequestAction::Connect }));
        let s = recv_state(&a);
        assert!(s.status.connected);
        send(&a, h.addr(), &Message::Request(RequestMsg { id: 2, action: RequestAction::Enable }));
        let mut s = recv_state(&a);
        while s.request_id != 2 {
            s = recv_state(&a);
        }
        assert_eq!(s.request_result, RequestResult::Ok);
        assert!(s.status.enabled && s.status.homed);
        // b may neither command nor take over an enabled arm.
        send(&b, h.addr(), &Message::Command(CommandMsg { state_sequence: s.sequence, validity_us: 20_000, qd_rad_s: vec![0.1; 6] }));
        send(&b, h.addr(), &Message::Request(RequestMsg { id: 1, action: RequestAction::Connect }));
        let refusal = recv_state(&b);
        assert_eq!((refusal.request_id, refusal.request_result), (1, RequestResult::RefusedSession));
        let s = h.wait_for(Duration::from_secs(1), |s| s.state.counters.wrong_peer >= 1).unwrap();
        assert_eq!(s.peer, Some(a.local_addr().unwrap()));
        assert_eq!(s.state.counters.requests_refused, 1);
        h.shutdown().unwrap();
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
}
