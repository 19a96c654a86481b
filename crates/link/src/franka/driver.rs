//! [`FrankaDriver`]: an FR3 as the arm server's [`JointDriver`], over FCI
//! (server protocol version 10) in joint velocity control.
//!
//! Connecting ([`FrankaDriver::connect`]):
//!
//! 1. TCP to the robot's command port (1337) and a UDP socket on the same
//!    local address; Connect with version 10 and the UDP port (a robot that
//!    speaks another version is refused by name);
//! 2. the first robot state: a robot in Reflex is refused unless the URI asks
//!    for error recovery (`recover=1`: one AutomaticErrorRecovery, its answer
//!    named), a robot whose enabling device or e-stop is pressed is refused;
//! 3. Move, controller mode joint impedance, motion generator joint
//!    velocity; anything but MotionStarted is refused by name.
//!
//! Then the 1 kHz loop runs on its own thread: each robot state is answered
//! at once with a command of that state's message id, whose dq_c is the arm
//! server's 500 Hz setpoints interpolated and shaped ([`super::shaping`]).
//! `read` returns the newest state's joints; `write_velocity` hands the loop
//! a setpoint. The loop ends, and every later call of the driver fails with
//! its reason (latching the server's driver fault), on:
//!
//! - a reflex: "the robot stopped in a reflex: NAMES" (`robot_mode` Reflex,
//!   the state's errors or reflex reasons by libfranka's names);
//! - the robot ending the motion: "the robot ended the motion: STATUS" (a
//!   Move answer other than Success, such as ReflexAborted);
//! - lost states: "N consecutive robot states missed" when the message ids
//!   jump by `lost` (20 by default, FCI's own bound) or none comes for
//!   `lost` ms;
//! - a dropped connection: "the robot closed the FCI connection";
//! - a refused command: the answer's status by name;
//! - the user stop (the enabling device released or the e-stop pressed):
//!   "the robot reports UserStopped".
//!
//! Dropped (or at the end of a run), the loop brings dq_c to 0 within the
//! limits and sends the motion's last command (motion_generation_finished),
//! then waits for Move's Success, at most 1 s; on a fault with the
//! connection still up it sends StopMove.

use super::fci::{
    self, COMMAND_LEN, Command, ControllerMode, Header, JOINTS, MODE_REFLEX, MODE_USER_STOPPED, MotionGeneratorMode, MoveStatus,
    RobotCommand, RobotState, STATE_LEN,
};
use super::shaping::{FR3, Fr3Limits, Setpoints, Shaper};
use crate::driver::{DriverError, JointDriver, JointReading};
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// libfranka's default largest path and goal deviations of a Move
/// (translation m, rotation rad, elbow rad).
pub const DEFAULT_DEVIATION: [f64; 3] = [10.0, 3.12, 2.0 * std::f64::consts::PI];

/// AutomaticErrorRecovery's answers, by value.
pub const RECOVERY_STATUS: [&str; 6] =
    ["Success", "CommandNotPossibleRejected", "ManualErrorRecoveryRequiredRejected", "ReflexAborted", "EmergencyAborted", "Aborted"];

/// Where the FR3 is and how to drive it.
#[derive(Debug, Clone, PartialEq)]
pub struct FrankaConfig {
    pub host: IpAddr,
    pub port: u16,
    /// The arm server's period, the setpoints' (2 ms).
    pub period: Duration,
    /// Bound of the connect and of each answer.
    pub timeout: Duration,
    /// No setpoint for this long: the loop brings the arm to rest.
    pub stale_after: Duration,
    /// Consecutive robot states missed that end the run (FCI's own bound is 20).
    pub lost: u32,
    /// Fraction of the velocity limits allowed (0.1 for a first motion).
    pub speed: f64,
    /// Send one AutomaticErrorRecovery when the robot is found in a reflex.
    pub recover: bool,
    pub limits: Fr3Limits,
}

/// Errors of connecting.
#[derive(Debug, Error)]
pub enum FrankaError {
    #[error("driver URI `{uri}`: {detail}")]
    Uri { uri: String, detail: String },
    #[error("the FR3 at {host}: {context}: {source}")]
    Io { host: IpAddr, context: &'static str, source: std::io::Error },
    #[error("the FR3 at {host}: {detail}")]
    Protocol { host: IpAddr, detail: String },
    #[error("the FR3 at {host} speaks FCI version {server}, this driver version {}", fci::VERSION)]
    Version { host: IpAddr, server: u16 },
    #[error("the FR3 at {host} is in a reflex ({errors}): clear it in Desk, or ask for recovery (franka://HOST?recover=1)")]
    InReflex { host: IpAddr, errors: String },
    #[error("the FR3 at {host} reports UserStopped: release the e-stop and press the enabling device")]
    UserStopped { host: IpAddr },
    #[error("the FR3 at {host} refused {command}: {status}")]
    Refused { host: IpAddr, command: &'static str, status: String },
}

/// Why the FCI command connection gave no messages.
#[derive(Debug, Error)]
enum PollError {
    #[error("the robot closed the FCI connection")]
    Closed,
    #[error("the FCI connection failed: {0}")]
    Failed(std::io::Error),
    #[error("{0}")]
    Header(fci::FciError),
}

impl FrankaConfig {
    /// FCI's port at `host`, 2 ms setpoints, 2 s timeouts, 50 ms staleness,
    /// 20 lost states, full speed, no recovery.
    pub fn new(host: IpAddr) -> Self {
        Self {
            host,
            port: fci::COMMAND_PORT,
            period: Duration::from_millis(2),
            timeout: Duration::from_secs(2),
            stale_after: Duration::from_millis(50),
            lost: 20,
            speed: 1.0,
            recover: false,
            limits: FR3,
        }
    }

    /// `franka://HOST`, HOST an IP address, with optional `?port=P` (1337),
    /// `speed=F` (fraction of the velocity limits, 0 < F <= 1), `lost=N`
    /// (consecutive states missed that end the run, 20), `stale_ms=MS` (no
    /// setpoint this long brings the arm to rest, 50) and `recover=1` (one
    /// error recovery at connect).
    pub fn from_uri(uri: &str) -> Result<Self, FrankaError> {
        let bad = |detail: &str| FrankaError::Uri { uri: uri.into(), detail: detail.into() };
        let rest = uri.strip_prefix("franka://").ok_or_else(|| bad("expected franka://HOST"))?;
        let (host, query) = rest.split_once('?').unwrap_or((rest, ""));
        let host: IpAddr = host.trim_end_matches('/').parse().map_err(|_| bad("HOST must be an IP address, such as 172.16.0.2"))?;
        let mut cfg = Self::new(host);
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| bad("a query is key=value pairs"))?;
            let whole =
                || v.parse::<u32>().ok().filter(|n| *n > 0).ok_or_else(|| bad(&format!("`{k}` must be a whole number above 0, got `{v}`")));
            match k {
                "port" => cfg.port = u16::try_from(whole()?).map_err(|_| bad("`port` must be at most 65535"))?,
                "lost" => cfg.lost = whole()?,
                "stale_ms" => cfg.stale_after = Duration::from_millis(u64::from(whole()?)),
                "speed" => {
                    cfg.speed = v
                        .parse::<f64>()
                        .ok()
                        .filter(|s| *s > 0.0 && *s <= 1.0)
                        .ok_or_else(|| bad(&format!("`speed` must be in (0, 1], got `{v}`")))?
                }
                "recover" => {
                    cfg.recover = match v {
                        "1" | "true" => true,
                        "0" | "false" => false,
                        _ => return Err(bad(&format!("`recover` must be 0 or 1, got `{v}`"))),
                    }
                }
                _ => return Err(bad(&format!("unknown key `{k}` (port, speed, lost, stale_ms, recover)"))),
            }
        }
        Ok(cfg)
    }
}

/// One row of the driver's log, one per robot state: what the driver sent
/// and what the robot reported.
#[derive(Debug, Clone, PartialEq)]
pub struct FrankaLogRow {
    /// Host time since the driver connected, s.
    pub host_s: f64,
    pub message_id: u64,
    /// The dq_c sent in answer, rad/s.
    pub dq_c: [f64; JOINTS],
    /// The joints reported, rad and rad/s.
    pub q: [f64; JOINTS],
    pub dq: [f64; JOINTS],
    pub robot_mode: u8,
    pub success_rate: f64,
    /// States missed so far (message id gaps).
    pub missed: u64,
}

impl FrankaLogRow {
    pub fn csv_header() -> String {
        let mut h = vec!["host_s".to_string(), "message_id".into()];
        for name in ["dq_c", "q", "dq"] {
            h.extend((1..=JOINTS).map(|i| format!("{name}_{i}")));
        }
        h.extend(["robot_mode".into(), "success_rate".into(), "missed".into()]);
        h.join(",")
    }

    pub fn csv(&self) -> String {
        let mut s = format!("{:.6},{}", self.host_s, self.message_id);
        for v in self.dq_c.iter().chain(&self.q).chain(&self.dq) {
            s.push_str(&format!(",{v:.6}"));
        }
        s.push_str(&format!(",{},{:.3},{}", self.robot_mode, self.success_rate, self.missed));
        s
    }
}

/// The 1 kHz loop's timing: the host-time gaps between consecutive robot
/// states in 10 us bins up to 100 ms (the last bin holds longer ones), and
/// the states missed.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStats {
    bins: Vec<u64>,
    pub states: u64,
    pub missed: u64,
    pub max_ms: f64,
    /// Log rows the log thread could not take in time.
    pub log_dropped: u64,
}

impl Default for LoopStats {
    fn default() -> Self {
        Self { bins: vec![0; 10_000], states: 0, missed: 0, max_ms: 0.0, log_dropped: 0 }
    }
}

impl LoopStats {
    /// Counts one gap of `ms` milliseconds.
    pub fn add(&mut self, ms: f64) {
        let k = ((ms / 0.01) as usize).min(self.bins.len() - 1);
        self.bins[k] += 1;
        self.max_ms = self.max_ms.max(ms);
    }

    /// The p-th percentile of the gaps, ms (the bin's middle), if any.
    pub fn percentile_ms(&self, p: f64) -> Option<f64> {
        let n: u64 = self.bins.iter().sum();
        if n == 0 {
            return None;
        }
        let rank = ((p / 100.0) * (n - 1) as f64).round() as u64;
        let mut seen = 0;
        for (k, c) in self.bins.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Some((k as f64 + 0.5) * 0.01);
            }
        }
        None
    }

    /// One line: states, median, 99th percentile and largest period, missed.
    pub fn line(&self) -> String {
        let p = |x| self.percentile_ms(x).map_or("-".into(), |v| format!("{v:.2}"));
        format!(
            "FCI loop: {} robot states, period median {} ms, 99th percentile {} ms, max {:.2} ms; {} missed; {} log rows dropped",
            self.states,
            p(50.0),
            p(99.0),
            self.max_ms,
            self.missed,
            self.log_dropped
        )
    }
}

/// What the loop shares with the driver.
#[derive(Debug)]
struct Shared {
    latest: Mutex<RobotState>,
    setpoints: Mutex<Setpoints>,
    fault: Arc<Mutex<Option<String>>>,
    stats: Arc<Mutex<LoopStats>>,
    stop: AtomicBool,
    start: Instant,
}

impl Shared {
    fn fail(&self, why: String) {
        if let Ok(mut f) = self.fault.lock()
            && f.is_none()
        {
            *f = Some(why);
        }
    }
    fn fault(&self) -> Option<String> {
        self.fault.lock().ok().and_then(|f| f.clone())
    }
}

/// An FR3 in joint velocity control.
pub struct FrankaDriver {
    cfg: FrankaConfig,
    shared: Arc<Shared>,
    log: Arc<Mutex<Option<mpsc::SyncSender<FrankaLogRow>>>>,
    thread: Option<JoinHandle<()>>,
}

/// The TCP side: requests with increasing command ids and their answers.
struct Tcp {
    stream: TcpStream,
    host: IpAddr,
    next_id: u32,
    /// Bytes read and not yet parsed (the loop reads without blocking).
    pending: Vec<u8>,
}

impl Tcp {
    fn io(&self, context: &'static str) -> impl FnOnce(std::io::Error) -> FrankaError + '_ {
        move |source| FrankaError::Io { host: self.host, context, source }
    }

    fn send(&mut self, command: Command, payload: &[u8]) -> Result<u32, FrankaError> {
        let id = self.next_id;
        self.next_id += 1;
        let msg = fci::request(command, id, payload);
        self.stream.write_all(&msg).map_err(self.io("sending a command"))?;
        Ok(id)
    }

    /// Blocking: the next whole message (header, payload), within the stream's read timeout.
    fn receive(&mut self) -> Result<(Header, Vec<u8>), FrankaError> {
        let mut h = [0u8; fci::HEADER_LEN];
        self.stream.read_exact(&mut h).map_err(self.io("reading an answer"))?;
        let header = Header::decode(&h).map_err(|e| FrankaError::Protocol { host: self.host, detail: e.to_string() })?;
        let mut p = vec![0u8; header.payload_len()];
        self.stream.read_exact(&mut p).map_err(self.io("reading an answer"))?;
        Ok((header, p))
    }

    /// Blocking: the answer to `command` number `id`, skipping others.
    fn answer(&mut self, command: Command, id: u32) -> Result<Vec<u8>, FrankaError> {
        for _ in 0..16 {
            let (h, p) = self.receive()?;
            if h.command == command && h.command_id == id {
                return Ok(p);
            }
        }
        Err(FrankaError::Protocol { host: self.host, detail: format!("no answer to {command:?} among 16 messages") })
    }

    /// Without blocking: whole messages received so far; Err on a closed or failed connection.
    fn poll(&mut self) -> Result<Vec<(Header, Vec<u8>)>, PollError> {
        let mut buf = [0u8; 512];
        loop {
            match self.stream.read(&mut buf) {
                Ok(0) => return Err(PollError::Closed),
                Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => break,
                Err(e) => return Err(PollError::Failed(e)),
            }
        }
        let mut out = Vec::new();
        while self.pending.len() >= fci::HEADER_LEN {
            let h = Header::decode(self.pending[..fci::HEADER_LEN].try_into().expect("12 bytes")).map_err(PollError::Header)?;
            if self.pending.len() < h.size as usize {
                break;
            }
            let p = self.pending[fci::HEADER_LEN..h.size as usize].to_vec();
            self.pending.drain(..h.size as usize);
            out.push((h, p));
        }
        Ok(out)
    }
}

impl FrankaDriver {
    /// Connects and starts the motion (module doc); the 1 kHz loop runs from here.
    pub fn connect(cfg: FrankaConfig) -> Result<Self, FrankaError> {
        let host = cfg.host;
        let io = |context| move |source| FrankaError::Io { host, context, source };
        let stream = TcpStream::connect_timeout(&SocketAddr::new(host, cfg.port), cfg.timeout).map_err(io("connecting to FCI"))?;
        stream.set_nodelay(true).map_err(io("configuring TCP"))?;
        stream.set_read_timeout(Some(cfg.timeout)).map_err(io("configuring TCP"))?;
        let local = stream.local_addr().map_err(io("reading the local address"))?.ip();
        let udp = UdpSocket::bind(SocketAddr::new(local, 0)).map_err(io("binding the UDP socket"))?;
        udp.set_read_timeout(Some(cfg.timeout)).map_err(io("configuring UDP"))?;
        let udp_port = udp.local_addr().map_err(io("reading the UDP port"))?.port();
        let mut tcp = Tcp { stream, host, next_id: 1, pending: Vec::new() };
        let id = tcp.send(Command::Connect, &fci::connect_payload(udp_port))?;
        let p = tcp.answer(Command::Connect, id)?;
        let (status, server) = fci::decode_connect_answer(&p).map_err(|e| FrankaError::Protocol { host, detail: e.to_string() })?;
        match status {
            0 if server == fci::VERSION => {}
            0 | 1 => return Err(FrankaError::Version { host, server }),
            s => return Err(FrankaError::Refused { host, command: "Connect", status: format!("status {s}") }),
        }
        let (mut state, robot) = first_state(&udp, host)?;
        if state.robot_mode == MODE_USER_STOPPED {
            return Err(FrankaError::UserStopped { host });
        }
        if state.robot_mode == MODE_REFLEX || state.errors.iter().any(|e| *e) {
            let errors = fci::error_names(&state.errors);
            if !cfg.recover {
                return Err(FrankaError::InReflex { host, errors });
            }
            let id = tcp.send(Command::AutomaticErrorRecovery, &[])?;
            let s = fci::decode_status(&tcp.answer(Command::AutomaticErrorRecovery, id)?)
                .map_err(|e| FrankaError::Protocol { host, detail: e.to_string() })?;
            if s != 0 {
                let status = RECOVERY_STATUS.get(usize::from(s)).map_or_else(|| format!("status {s}"), |n| n.to_string());
                return Err(FrankaError::Refused { host, command: "AutomaticErrorRecovery", status });
            }
            state = first_state(&udp, host)?.0;
        }
        let payload =
            fci::move_payload(ControllerMode::JointImpedance, MotionGeneratorMode::JointVelocity, DEFAULT_DEVIATION, DEFAULT_DEVIATION);
        let move_id = tcp.send(Command::Move, &payload)?;
        let s = MoveStatus(
            fci::decode_status(&tcp.answer(Command::Move, move_id)?).map_err(|e| FrankaError::Protocol { host, detail: e.to_string() })?,
        );
        if s != MoveStatus::MOTION_STARTED {
            return Err(FrankaError::Refused { host, command: "Move", status: s.name() });
        }
        tcp.stream.set_nonblocking(true).map_err(io("configuring TCP"))?;
        udp.set_read_timeout(Some(Duration::from_millis(u64::from(cfg.lost)))).map_err(io("configuring UDP"))?;
        let shared = Arc::new(Shared {
            latest: Mutex::new(state),
            setpoints: Mutex::new(Setpoints::new(cfg.period.as_secs_f64(), cfg.stale_after.as_secs_f64())),
            fault: Arc::new(Mutex::new(None)),
            stats: Arc::new(Mutex::new(LoopStats::default())),
            stop: AtomicBool::new(false),
            start: Instant::now(),
        });
        let log: Arc<Mutex<Option<mpsc::SyncSender<FrankaLogRow>>>> = Arc::new(Mutex::new(None));
        let lp = Loop {
            udp,
            robot,
            tcp,
            move_id,
            shared: shared.clone(),
            log: log.clone(),
            shaper: Shaper::new(cfg.limits, cfg.speed),
            lost: cfg.lost,
        };
        let thread =
            std::thread::Builder::new().name("fci-1khz".into()).spawn(move || lp.run()).map_err(io("starting the 1 kHz thread"))?;
        Ok(Self { cfg, shared, log, thread: Some(thread) })
    }

    /// The reason the loop ended, once it has; shared, so it outlives the driver.
    pub fn fault(&self) -> Arc<Mutex<Option<String>>> {
        self.shared.fault.clone()
    }

    /// The loop's timing, shared, so it outlives the driver.
    pub fn stats(&self) -> Arc<Mutex<LoopStats>> {
        self.shared.stats.clone()
    }

    /// Logs every robot state (what was sent and reported) as CSV rows to
    /// `out`, from a thread of its own, until the loop ends; rows the thread
    /// cannot take in time are counted in the last line, never written half.
    pub fn log_to(&mut self, out: Box<dyn Write + Send>) -> std::io::Result<JoinHandle<std::io::Result<()>>> {
        let (tx, rx) = mpsc::sync_channel::<FrankaLogRow>(16_384);
        let mut out = std::io::BufWriter::new(out);
        writeln!(out, "{}", FrankaLogRow::csv_header())?;
        if let Ok(mut l) = self.log.lock() {
            *l = Some(tx);
        }
        std::thread::Builder::new().name("fci-log".into()).spawn(move || {
            for (i, row) in rx.iter().enumerate() {
                writeln!(out, "{}", row.csv())?;
                if i % 500 == 499 {
                    out.flush()?;
                }
            }
            out.flush()
        })
    }

    fn failed(&self, why: &str) -> DriverError {
        DriverError::Other(format!("FR3 at {}: {why}", self.cfg.host))
    }

    /// Ends the motion and waits for the loop (module doc).
    fn finish(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FrankaDriver {
    fn drop(&mut self) {
        self.finish();
    }
}

impl JointDriver for FrankaDriver {
    fn joint_count(&self) -> usize {
        JOINTS
    }

    fn period(&self) -> Duration {
        self.cfg.period
    }

    fn read(&mut self) -> Result<JointReading, DriverError> {
        if let Some(why) = self.shared.fault() {
            return Err(self.failed(&why));
        }
        let s = self.shared.latest.lock().map_err(|_| self.failed("the 1 kHz loop panicked"))?;
        // A user stop ends the loop as a fault before any reading shows it: estop stays false.
        Ok(JointReading { q_rad: s.q.to_vec(), qd_rad_s: s.dq.to_vec(), homed: true, estop: false })
    }

    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        if let Some(why) = self.shared.fault() {
            return Err(self.failed(&why));
        }
        let qd: [f64; JOINTS] = qd_rad_s.try_into().map_err(|_| self.failed(&format!("{} velocities for 7 joints", qd_rad_s.len())))?;
        if let Some(i) = qd.iter().position(|v| !v.is_finite()) {
            return Err(self.failed(&format!("velocity of joint {} is not finite", i + 1)));
        }
        let t = self.shared.start.elapsed().as_secs_f64();
        self.shared.setpoints.lock().map_err(|_| self.failed("the 1 kHz loop panicked"))?.push(t, qd);
        Ok(())
    }
}

/// The first robot state and where it came from, within the socket's timeout.
fn first_state(udp: &UdpSocket, host: IpAddr) -> Result<(RobotState, SocketAddr), FrankaError> {
    let mut buf = [0u8; STATE_LEN + 1];
    for _ in 0..100 {
        let (n, from) =
            udp.recv_from(&mut buf).map_err(|source| FrankaError::Io { host, context: "waiting for the first robot state", source })?;
        if from.ip() != host && !(from.ip().is_loopback() && host.is_loopback()) {
            continue;
        }
        let s = RobotState::decode(&buf[..n]).map_err(|e| FrankaError::Protocol { host, detail: e.to_string() })?;
        return Ok((s, from));
    }
    Err(FrankaError::Protocol { host, detail: "100 datagrams from elsewhere, no robot state".into() })
}

/// The 1 kHz loop's state.
struct Loop {
    udp: UdpSocket,
    robot: SocketAddr,
    tcp: Tcp,
    move_id: u32,
    shared: Arc<Shared>,
    log: Arc<Mutex<Option<mpsc::SyncSender<FrankaLogRow>>>>,
    shaper: Shaper,
    lost: u32,
}

impl Loop {
    /// Answers every state until a fault or the stop (module doc), then
    /// closes the log.
    fn run(mut self) {
        if let Some(why) = self.serve() {
            self.shared.fail(why);
        }
        if let Ok(mut l) = self.log.lock() {
            l.take();
        }
    }

    /// The loop; `Some(reason)` when it ends on a fault.
    fn serve(&mut self) -> Option<String> {
        let mut buf = [0u8; STATE_LEN + 1];
        let (mut last_id, mut last_t): (Option<u64>, Option<Instant>) = (None, None);
        let mut missed = 0u64;
        let mut finished_sent: Option<Instant> = None;
        loop {
            // TCP first: an answer ends the motion one way or the other.
            match self.tcp.poll() {
                Ok(msgs) => {
                    for (h, p) in msgs {
                        if h.command == Command::Move && h.command_id == self.move_id {
                            let s = MoveStatus(p.first().copied().unwrap_or(255));
                            if s == MoveStatus::SUCCESS && finished_sent.is_some() {
                                return None;
                            }
                            let errs = self.shared.latest.lock().map(|l| fci::error_names(&l.errors)).unwrap_or_default();
                            let detail = if errs.is_empty() { String::new() } else { format!(" ({errs})") };
                            return Some(format!("the robot ended the motion: {}{detail}", s.name()));
                        }
                    }
                }
                Err(why) => return Some(why.to_string()),
            }
            if finished_sent.is_some_and(|t| t.elapsed() > Duration::from_secs(1)) {
                return Some("the robot did not confirm the end of the motion within 1 s".into());
            }
            let n = match self.udp.recv_from(&mut buf) {
                Ok((n, from)) if from == self.robot => n,
                Ok(_) => continue,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    if finished_sent.is_some() {
                        continue;
                    }
                    // A closed connection explains the silence better than lost states.
                    if let Err(why) = self.tcp.poll() {
                        return Some(why.to_string());
                    }
                    self.stop_move();
                    return Some(format!("{} consecutive robot states missed: no state for {} ms", self.lost, self.lost));
                }
                Err(e) => return Some(format!("the FCI stream failed: {e}")),
            };
            let Ok(state) = RobotState::decode(&buf[..n]) else {
                self.stop_move();
                return Some(format!("a robot state of {n} bytes (version 10 has {STATE_LEN})"));
            };
            if last_id.is_some_and(|l| state.message_id <= l) {
                continue;
            }
            let now = Instant::now();
            let gap = last_id.map_or(0, |l| state.message_id - l - 1);
            missed += gap;
            if let Ok(mut st) = self.shared.stats.lock() {
                st.states += 1;
                st.missed = missed;
                if let Some(t) = last_t {
                    st.add((now - t).as_secs_f64() * 1e3);
                }
            }
            last_id = Some(state.message_id);
            last_t = Some(now);
            let mode = state.robot_mode;
            let reflex = mode == MODE_REFLEX || state.errors.iter().any(|e| *e);
            let names = {
                let r = fci::error_names(&state.reflex_reason);
                if r.is_empty() { fci::error_names(&state.errors) } else { r }
            };
            if let Ok(mut l) = self.shared.latest.lock() {
                *l = state.clone();
            }
            if reflex || mode == MODE_USER_STOPPED {
                self.log_row(self.shared.start.elapsed().as_secs_f64(), &state, [0.0; JOINTS], missed);
            }
            if reflex {
                return Some(format!("the robot stopped in a reflex: {}", if names.is_empty() { "no reason given".into() } else { names }));
            }
            if mode == MODE_USER_STOPPED {
                return Some("the robot reports UserStopped (enabling device released or e-stop pressed)".into());
            }
            if gap >= u64::from(self.lost) {
                self.stop_move();
                return Some(format!(
                    "{gap} consecutive robot states missed (message id {} after {})",
                    state.message_id,
                    state.message_id - gap - 1
                ));
            }
            if finished_sent.is_some() {
                continue;
            }
            let stopping = self.shared.stop.load(Ordering::SeqCst);
            let t = self.shared.start.elapsed().as_secs_f64();
            let target = if stopping { [0.0; JOINTS] } else { self.shared.setpoints.lock().map(|s| s.target(t)).unwrap_or([0.0; JOINTS]) };
            let dq_c = self.shaper.step(&target, &state.q, 1e-3);
            let finish = stopping && self.shaper.at_rest();
            let cmd = RobotCommand { message_id: state.message_id, dq_c, finished: finish };
            let bytes: [u8; COMMAND_LEN] = cmd.encode();
            if let Err(e) = self.udp.send_to(&bytes, self.robot) {
                return Some(format!("sending a command failed: {e}"));
            }
            if finish {
                finished_sent = Some(Instant::now());
            }
            self.log_row(t, &state, dq_c, missed);
        }
    }

    /// Hands the log thread the row of `state` answered with `dq_c` (zero
    /// for a state that ends the loop, which is answered by nothing); a row
    /// it cannot take in time is counted, never written half.
    fn log_row(&self, t: f64, state: &RobotState, dq_c: [f64; JOINTS], missed: u64) {
        if let Ok(l) = self.log.lock()
            && let Some(tx) = l.as_ref()
        {
            let row = FrankaLogRow {
                host_s: t,
                message_id: state.message_id,
                dq_c,
                q: state.q,
                dq: state.dq,
                robot_mode: state.robot_mode,
                success_rate: state.control_command_success_rate,
                missed,
            };
            if tx.try_send(row).is_err()
                && let Ok(mut st) = self.shared.stats.lock()
            {
                st.log_dropped += 1;
            }
        }
    }

    /// StopMove, without waiting for its answer: the safe stop when the
    /// stream can no longer be answered.
    fn stop_move(&mut self) {
        let _ = self.tcp.send(Command::StopMove, &[]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A fake robot on 127.0.0.1 for the connect sequence: answers Connect
    /// with `connect_status`, sends one state in `mode`, then answers
    /// AutomaticErrorRecovery with `recovery` and Move with `move_status`.
    fn fake(connect_status: u8, mode: u8, recovery: u8, move_status: u8) -> u16 {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        std::thread::spawn(move || {
            let (mut tcp, peer) = listener.accept().unwrap();
            let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
            tcp.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let mut client = Tcp { stream: tcp.try_clone().unwrap(), host: peer.ip(), next_id: 0, pending: Vec::new() };
            for _ in 0..4 {
                let Ok((h, p)) = client.receive() else { return };
                let answer = |payload: &[u8]| {
                    let mut m = Header { command: h.command, command_id: h.command_id, size: (fci::HEADER_LEN + payload.len()) as u32 }
                        .encode()
                        .to_vec();
                    m.extend_from_slice(payload);
                    m
                };
                match h.command {
                    Command::Connect => {
                        let port = u16::from_le_bytes([p[2], p[3]]);
                        // A server of another version answers with its own.
                        let version = if connect_status == 1 { 9 } else { 10 };
                        tcp.write_all(&answer(&[connect_status, version, 0])).unwrap();
                        let mut s = RobotState::at_rest(1, [0.0, 0.0, 0.0, -1.6, 0.0, 1.6, 0.8]);
                        s.robot_mode = mode;
                        s.errors[6] = mode == MODE_REFLEX;
                        udp.send_to(&s.encode(), (peer.ip(), port)).unwrap();
                        s.robot_mode = 1;
                        s.errors[6] = false;
                        s.message_id = 2;
                        std::thread::sleep(Duration::from_millis(50));
                        udp.send_to(&s.encode(), (peer.ip(), port)).unwrap();
                    }
                    Command::AutomaticErrorRecovery => tcp.write_all(&answer(&[recovery, 0, 0, 0])).unwrap(),
                    Command::Move => tcp.write_all(&answer(&[move_status, 0, 0, 0])).unwrap(),
                    _ => return,
                }
            }
        });
        port
    }

    fn connect(port: u16, recover: bool) -> Result<FrankaDriver, FrankaError> {
        let mut cfg = FrankaConfig::new(IpAddr::from([127, 0, 0, 1]));
        cfg.port = port;
        cfg.recover = recover;
        cfg.timeout = Duration::from_secs(2);
        FrankaDriver::connect(cfg)
    }

    #[test]
    fn refused_commands_are_named() {
        let e = connect(fake(1, 1, 0, 1), false).err().unwrap().to_string();
        assert!(e.contains("speaks FCI version 9, this driver version 10"), "{e}");
        let e = connect(fake(0, 1, 0, 4), false).err().unwrap().to_string();
        assert!(e.contains("refused Move: CommandRejectedDueToActivatedSafetyFunctions"), "{e}");
        let e = connect(fake(0, MODE_USER_STOPPED, 0, 1), false).err().unwrap().to_string();
        assert!(e.contains("UserStopped"), "{e}");
    }

    #[test]
    fn a_reflex_is_recovered_only_when_asked() {
        let e = connect(fake(0, MODE_REFLEX, 0, 1), false).err().unwrap().to_string();
        assert!(e.contains("in a reflex (joint_reflex)") && e.contains("recover=1"), "{e}");
        let e = connect(fake(0, MODE_REFLEX, 2, 1), true).err().unwrap().to_string();
        assert!(e.contains("refused AutomaticErrorRecovery: ManualErrorRecoveryRequiredRejected"), "{e}");
        // Recovered and started; the fake sends no more states, so the loop
        // ends on lost states, by name.
        let d = connect(fake(0, MODE_REFLEX, 0, 1), true).unwrap();
        let f = d.fault();
        let until = Instant::now() + Duration::from_secs(2);
        while f.lock().unwrap().is_none() {
            assert!(Instant::now() < until);
            std::thread::sleep(Duration::from_millis(5));
        }
        let why = f.lock().unwrap().clone().unwrap();
        assert!(why.contains("20 consecutive robot states missed") || why.contains("closed"), "{why}");
    }

    #[test]
    fn uris_are_checked_by_key() {
        let c = FrankaConfig::from_uri("franka://172.16.0.2?speed=0.1&recover=1&lost=30&port=1400&stale_ms=80").unwrap();
        assert_eq!((c.speed, c.recover, c.lost, c.port, c.stale_after), (0.1, true, 30, 1400, Duration::from_millis(80)));
        for (uri, want) in [
            ("ur://1.2.3.4", "franka://HOST"),
            ("franka://robot.local", "IP address"),
            ("franka://1.2.3.4?speed=2", "speed"),
            ("franka://1.2.3.4?recover=yes", "recover"),
            ("franka://1.2.3.4?lost=0", "lost"),
            ("franka://1.2.3.4?rate=1", "unknown key"),
        ] {
            let e = FrankaConfig::from_uri(uri).unwrap_err().to_string();
            assert!(e.contains(want), "{uri}: {e}");
        }
    }
}
