//! [`UrDriver`]: a UR e-Series as the arm server's [`JointDriver`], over RTDE
//! at 500 Hz, the [`super::script`] program and the dashboard.
//!
//! Connecting ([`UrDriver::connect`]):
//!
//! 1. the dashboard: the controller must be in remote control and its safety
//!    system in NORMAL (or REDUCED) mode; with `bring_up`, power on and
//!    release the brakes (waiting for RUNNING);
//! 2. RTDE: protocol version 2, the controller's version (an e-Series, major
//!    5 or later, for 500 Hz), the output recipe ([`OUTPUTS`]) at 1/period,
//!    the input recipe ([`INPUTS`]), start;
//! 3. the program, to the script port; the driver waits (sending zero
//!    velocities each period) until the program's status register says RUNNING.
//!
//! Then a reader thread keeps the newest data package. Each cycle `read`
//! returns it, and `write_velocity` sends one data package of the input
//! recipe: the command counter plus one and the six velocities. The arm
//! server's supervisor, key and limits own safety; the driver's part is to
//! see the controller fail and say how, as a [`DriverError`] (which latches
//! the server's driver fault and ramps the arm down) whose text
//! [`UrDriver::fault`] keeps:
//!
//! - the RTDE connection closed: "the controller dropped the RTDE connection";
//! - no data package for `stale_after`: "the controller stopped streaming";
//! - a safety mode that stops motion: "the controller reports PROTECTIVE_STOP";
//! - a robot mode other than RUNNING, and the program's own watchdog having
//!   fired, each by name;
//! - an emergency stop is read as the reading's `estop` (the server's e-stop fault).
//!
//! Dropped, the driver sends the stop program (`stopj`) to the script port.

use super::dashboard::{Dashboard, DashboardError, RobotMode, SafetyMode};
use super::rtde::{self, Incoming, Recipe, RtdeClient, RtdeError, Value};
use super::script::{self, SpeedjProgram};
use crate::driver::{DriverError, JointDriver, JointReading};
use std::io::Write;
use std::net::{IpAddr, SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// The output recipe the driver reads.
pub const OUTPUTS: [&str; 7] =
    ["timestamp", "actual_q", "actual_qd", "robot_mode", "safety_mode", "output_int_register_24", "output_int_register_25"];
/// The input recipe the driver writes: the command counter and the six velocities.
pub const INPUTS: [&str; 7] = [
    "input_int_register_24",
    "input_double_register_24",
    "input_double_register_25",
    "input_double_register_26",
    "input_double_register_27",
    "input_double_register_28",
    "input_double_register_29",
];

/// Where the UR is and how to drive it.
#[derive(Debug, Clone, PartialEq)]
pub struct UrConfig {
    pub host: IpAddr,
    pub rtde_port: u16,
    pub dashboard_port: u16,
    pub script_port: u16,
    /// The servo period: one RTDE cycle (2 ms on an e-Series).
    pub period: Duration,
    pub program: SpeedjProgram,
    /// No data package for this long is a fault.
    pub stale_after: Duration,
    /// Bound of each connect and each answer.
    pub timeout: Duration,
    /// Power on and release the brakes if the arm is not RUNNING.
    pub bring_up: bool,
}

/// Errors of connecting.
#[derive(Debug, Error)]
pub enum UrError {
    #[error("driver URI `{uri}`: {detail}")]
    Uri { uri: String, detail: String },
    #[error(transparent)]
    Dashboard(#[from] DashboardError),
    #[error(transparent)]
    Rtde(#[from] RtdeError),
    #[error("the UR at {0} is in local control: switch the pendant to remote control")]
    LocalControl(IpAddr),
    #[error("the UR at {host}: safety mode {mode}: clear it on the pendant first")]
    Safety { host: IpAddr, mode: &'static str },
    #[error("the UR at {host} runs controller {major}.{minor}: a CB3 streams at 125 Hz; an e-Series (5.x) is needed for {hz} Hz")]
    NotESeries { host: IpAddr, major: u32, minor: u32, hz: f64 },
    #[error("the UR at {host}: the program did not start within {timeout:?} ({detail})")]
    ProgramNotRunning { host: IpAddr, timeout: Duration, detail: String },
    #[error("the UR at {host}: {source}")]
    Script { host: IpAddr, source: std::io::Error },
}

impl UrConfig {
    /// UR's own ports at `host`, 2 ms, the default program, 50 ms staleness,
    /// 2 s timeouts, bring-up on.
    pub fn new(host: IpAddr) -> Self {
        Self {
            host,
            rtde_port: rtde::RTDE_PORT,
            dashboard_port: super::dashboard::DASHBOARD_PORT,
            script_port: script::SECONDARY_PORT,
            period: Duration::from_millis(2),
            program: SpeedjProgram::default(),
            stale_after: Duration::from_millis(50),
            timeout: Duration::from_secs(2),
            bring_up: true,
        }
    }

    /// `ur://HOST`, with optional `?rtde=P&dashboard=P&script=P` ports (UR's
    /// 30004, 29999 and 30002 by default), `watchdog_ms=MS` (the program's
    /// watchdog, 50 ms by default, a whole number of 2 ms cycles) and
    /// `stale_ms=MS` (no data package this long is a fault, 50 by default).
    /// HOST is an IP address.
    pub fn from_uri(uri: &str) -> Result<Self, UrError> {
        let bad = |detail: &str| UrError::Uri { uri: uri.into(), detail: detail.into() };
        let rest = uri.strip_prefix("ur://").ok_or_else(|| bad("expected ur://HOST"))?;
        let (host, query) = rest.split_once('?').unwrap_or((rest, ""));
        let host: IpAddr = host.trim_end_matches('/').parse().map_err(|_| bad("HOST must be an IP address, such as 192.168.1.10"))?;
        let mut cfg = Self::new(host);
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| bad("a query is key=value pairs"))?;
            let number: u16 = v.parse().map_err(|_| bad(&format!("`{k}` must be a whole number up to 65535, got `{v}`")))?;
            let ms = || -> Result<Duration, UrError> {
                if number == 0 {
                    return Err(bad(&format!("`{k}` must be at least 1 ms")));
                }
                Ok(Duration::from_millis(u64::from(number)))
            };
            match k {
                "rtde" => cfg.rtde_port = number,
                "dashboard" => cfg.dashboard_port = number,
                "script" => cfg.script_port = number,
                "watchdog_ms" => {
                    let cycles = ms()?.as_secs_f64() / cfg.program.cycle_s;
                    cfg.program.watchdog_cycles = (cycles.round() as u32).max(2);
                }
                "stale_ms" => cfg.stale_after = ms()?,
                _ => return Err(bad(&format!("unknown key `{k}` (rtde, dashboard, script, watchdog_ms, stale_ms)"))),
            }
        }
        Ok(cfg)
    }

    fn at(&self, port: u16) -> SocketAddr {
        SocketAddr::new(self.host, port)
    }
}

/// The newest data package, as the reader thread keeps it.
#[derive(Debug, Clone)]
struct Latest {
    received: Instant,
    timestamp_s: f64,
    q: [f64; 6],
    qd: [f64; 6],
    robot_mode: i32,
    safety_mode: i32,
    status: i32,
    echo: i32,
    /// Why the stream ended, if it has.
    ended: Option<String>,
}

impl Latest {
    fn from_values(v: &[Value], received: Instant) -> Option<Self> {
        let (
            Value::Double(t),
            Value::Vector6d(q),
            Value::Vector6d(qd),
            Value::Int32(rm),
            Value::Int32(sm),
            Value::Int32(st),
            Value::Int32(e),
        ) = (v.first()?, v.get(1)?, v.get(2)?, v.get(3)?, v.get(4)?, v.get(5)?, v.get(6)?)
        else {
            return None;
        };
        Some(Self { received, timestamp_s: *t, q: *q, qd: *qd, robot_mode: *rm, safety_mode: *sm, status: *st, echo: *e, ended: None })
    }
}

/// One row of the driver's log: what it sent and what the arm reported.
#[derive(Debug, Clone, PartialEq)]
pub struct UrLogRow {
    /// Host time since the driver connected, s.
    pub host_s: f64,
    /// The controller's `timestamp` of the newest package, s.
    pub controller_s: f64,
    /// The command counter sent.
    pub counter: i32,
    /// The velocities sent, rad/s.
    pub qd_sent: [f64; 6],
    /// The joints reported, rad and rad/s.
    pub q: [f64; 6],
    pub qd: [f64; 6],
    pub robot_mode: i32,
    pub safety_mode: i32,
    /// The program's status and the last counter it followed.
    pub status: i32,
    pub echo: i32,
}

impl UrLogRow {
    /// The CSV header of [`UrLogRow::csv`].
    pub fn csv_header() -> String {
        let j = |p: &str| (1..=6).map(|i| format!("{p}{i}")).collect::<Vec<_>>().join(",");
        format!(
            "host_s,controller_s,counter,{},{},{},robot_mode,safety_mode,program_status,program_counter",
            j("qd_sent_"),
            j("q_"),
            j("qd_")
        )
    }

    /// One CSV line (no newline).
    pub fn csv(&self) -> String {
        let v = |a: &[f64; 6]| a.iter().map(|x| format!("{x:.9}")).collect::<Vec<_>>().join(",");
        format!(
            "{:.6},{:.6},{},{},{},{},{},{},{},{}",
            self.host_s,
            self.controller_s,
            self.counter,
            v(&self.qd_sent),
            v(&self.q),
            v(&self.qd),
            self.robot_mode,
            self.safety_mode,
            self.status,
            self.echo
        )
    }
}

/// A UR e-Series behind the arm server. See the module doc.
pub struct UrDriver {
    cfg: UrConfig,
    writer: TcpStream,
    inputs: Recipe,
    counter: i32,
    latest: Arc<Mutex<Latest>>,
    fault: Arc<Mutex<Option<String>>>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    log: Option<mpsc::SyncSender<UrLogRow>>,
    log_dropped: u64,
    start: Instant,
    /// The controller's version, major, minor, bugfix, build.
    pub controller_version: (u32, u32, u32, u32),
}

fn now_values(counter: i32, qd: &[f64; 6]) -> Vec<Value> {
    std::iter::once(Value::Int32(counter)).chain(qd.iter().map(|&v| Value::Double(v))).collect()
}

impl UrDriver {
    /// Connects, sets up and starts the program. See the module doc.
    pub fn connect(cfg: UrConfig) -> Result<Self, UrError> {
        let host = cfg.host;
        let mut dash = Dashboard::connect(cfg.at(cfg.dashboard_port), cfg.timeout)?;
        if !dash.is_in_remote_control()? {
            return Err(UrError::LocalControl(host));
        }
        let safety = dash.safety_mode()?;
        if !safety.allows_motion() {
            return Err(UrError::Safety { host, mode: safety.name() });
        }
        if cfg.bring_up {
            dash.bring_up(Duration::from_secs(30).max(cfg.timeout))?;
        }
        let hz = 1.0 / cfg.period.as_secs_f64();
        let mut rtde = RtdeClient::connect(cfg.at(cfg.rtde_port), cfg.timeout)?;
        rtde.negotiate(rtde::PROTOCOL_VERSION)?;
        let version = rtde.controller_version()?;
        if version.0 < 5 {
            return Err(UrError::NotESeries { host, major: version.0, minor: version.1, hz });
        }
        rtde.setup_outputs(&OUTPUTS, hz)?;
        let inputs = rtde.setup_inputs(&INPUTS)?;
        rtde.start()?;
        let mut writer = rtde.try_clone_stream()?;
        let mut counter = 1;
        let zero = [0.0; 6];
        write_package(&mut writer, &inputs, counter, &zero).map_err(|source| RtdeError::Io { addr: rtde.addr(), source })?;
        script::send_program(cfg.at(cfg.script_port), &cfg.program.urscript(), cfg.timeout)
            .map_err(|source| UrError::Script { host, source })?;
        // Wait for the program, feeding its watchdog.
        let until = Instant::now() + cfg.timeout;
        let mut last: Option<Latest> = None;
        loop {
            if let Some(Incoming::Data(v)) = rtde.receive(cfg.period)? {
                last = Latest::from_values(&v, Instant::now());
                if last.as_ref().is_some_and(|l| l.status == script::status::RUNNING) {
                    break;
                }
            }
            counter += 1;
            write_package(&mut writer, &inputs, counter, &zero).map_err(|source| RtdeError::Io { addr: rtde.addr(), source })?;
            if Instant::now() >= until {
                let detail = match last {
                    Some(l) => format!("status register {}, robot mode {}, safety mode {}", l.status, l.robot_mode, l.safety_mode),
                    None => "no data package".into(),
                };
                return Err(UrError::ProgramNotRunning { host, timeout: cfg.timeout, detail });
            }
        }
        let latest = Arc::new(Mutex::new(last.expect("the loop breaks on a package")));
        let stop = Arc::new(AtomicBool::new(false));
        let reader = {
            let (latest, stop) = (latest.clone(), stop.clone());
            std::thread::Builder::new()
                .name("ur-rtde-reader".into())
                .spawn(move || read_stream(rtde, latest, stop))
                .map_err(|source| UrError::Script { host, source })?
        };
        Ok(Self {
            cfg,
            writer,
            inputs,
            counter,
            latest,
            fault: Arc::new(Mutex::new(None)),
            stop,
            reader: Some(reader),
            log: None,
            log_dropped: 0,
            start: Instant::now(),
            controller_version: version,
        })
    }

    /// The first fault the driver saw, in words; shared, so it can be read
    /// while the arm server owns the driver.
    pub fn fault(&self) -> Arc<Mutex<Option<String>>> {
        self.fault.clone()
    }

    /// Logs every cycle to `out` as CSV ([`UrLogRow`]), from a thread of its
    /// own: a cycle never waits on the file, and a row the thread cannot
    /// take is counted, not queued without bound. The thread flushes every
    /// 50 rows (0.1 s at 500 Hz) and when the driver goes.
    pub fn log_to(&mut self, out: Box<dyn Write + Send>) -> std::io::Result<JoinHandle<std::io::Result<()>>> {
        let (tx, rx) = mpsc::sync_channel::<UrLogRow>(4096);
        let mut out = std::io::BufWriter::new(out);
        writeln!(out, "{}", UrLogRow::csv_header())?;
        self.log = Some(tx);
        std::thread::Builder::new().name("ur-driver-log".into()).spawn(move || {
            for (i, row) in rx.iter().enumerate() {
                writeln!(out, "{}", row.csv())?;
                if i % 50 == 49 {
                    out.flush()?;
                }
            }
            out.flush()
        })
    }

    /// Rows the log thread could not take.
    pub fn log_dropped(&self) -> u64 {
        self.log_dropped
    }

    fn failed(&self, why: String) -> DriverError {
        if let Ok(mut f) = self.fault.lock()
            && f.is_none()
        {
            *f = Some(why.clone());
        }
        DriverError::Other(format!("UR at {}: {why}", self.cfg.host))
    }
}

fn write_package(w: &mut TcpStream, inputs: &Recipe, counter: i32, qd: &[f64; 6]) -> std::io::Result<()> {
    let p = inputs.pack(&now_values(counter, qd)).map_err(std::io::Error::other)?;
    w.write_all(&p.encode())
}

/// The reader thread: the newest package into `latest`, until `stop` or the
/// stream ends (its reason then in `latest.ended`). Each wait is 20 ms at most.
fn read_stream(mut rtde: RtdeClient, latest: Arc<Mutex<Latest>>, stop: Arc<AtomicBool>) {
    let host = rtde.addr().ip();
    let end = |why: String| {
        eprintln!("UR at {host}: the RTDE stream ended: {why}");
        if let Ok(mut l) = latest.lock() {
            l.ended = Some(why);
        }
    };
    while !stop.load(Ordering::Relaxed) {
        match rtde.receive(Duration::from_millis(20)) {
            Ok(Some(Incoming::Data(v))) => {
                if let Some(new) = Latest::from_values(&v, Instant::now())
                    && let Ok(mut l) = latest.lock()
                {
                    *l = new;
                }
            }
            Ok(Some(Incoming::Text { message, source, level })) if level <= rtde::level::ERROR => {
                return end(format!("the controller says ({source}): {message}"));
            }
            Ok(_) => {}
            Err(RtdeError::Closed(_)) => return end("the controller dropped the RTDE connection".into()),
            Err(e) => return end(e.to_string()),
        }
    }
}

impl JointDriver for UrDriver {
    fn joint_count(&self) -> usize {
        6
    }

    fn period(&self) -> Duration {
        self.cfg.period
    }

    fn read(&mut self) -> Result<JointReading, DriverError> {
        let l = self.latest.lock().map_err(|_| DriverError::Other("the UR reader's lock is poisoned".into()))?.clone();
        if let Some(why) = l.ended {
            return Err(self.failed(why));
        }
        let age = l.received.elapsed();
        if age > self.cfg.stale_after {
            return Err(self.failed(format!("the controller stopped streaming: no data package for {} ms", age.as_millis())));
        }
        // The program's own watchdog first: it also latches a protective stop.
        if l.status == script::status::WATCHDOG {
            return Err(self.failed("the program's watchdog stopped the arm (its registers went stale)".into()));
        }
        let safety = SafetyMode::from_code(l.safety_mode);
        let estop = matches!(safety, Some(SafetyMode::SystemEmergencyStop | SafetyMode::RobotEmergencyStop));
        if !estop {
            match safety {
                Some(s) if s.allows_motion() => {}
                Some(s) => return Err(self.failed(format!("the controller reports {}", s.name()))),
                None => return Err(self.failed(format!("the controller reports an unknown safety mode {}", l.safety_mode))),
            }
            if RobotMode::from_code(l.robot_mode) != Some(RobotMode::Running) {
                let name = RobotMode::from_code(l.robot_mode).map_or("an unknown mode", RobotMode::name);
                return Err(self.failed(format!("the robot mode is {name} ({}), not RUNNING", l.robot_mode)));
            }
            if l.status != script::status::RUNNING {
                return Err(self.failed(format!("the program is not running (status register {})", l.status)));
            }
        }
        Ok(JointReading { q_rad: l.q.to_vec(), qd_rad_s: l.qd.to_vec(), homed: true, estop })
    }

    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        let qd: [f64; 6] =
            qd_rad_s.try_into().map_err(|_| DriverError::Other(format!("{} velocities for the UR's 6 joints", qd_rad_s.len())))?;
        self.counter = self.counter.wrapping_add(1);
        if let Err(e) = write_package(&mut self.writer, &self.inputs, self.counter, &qd) {
            return Err(self.failed(format!("the controller dropped the RTDE connection ({e})")));
        }
        if let Some(log) = &self.log {
            let l = self.latest.lock().map(|l| l.clone()).ok();
            if let Some(l) = l {
                let row = UrLogRow {
                    host_s: self.start.elapsed().as_secs_f64(),
                    controller_s: l.timestamp_s,
                    counter: self.counter,
                    qd_sent: qd,
                    q: l.q,
                    qd: l.qd,
                    robot_mode: l.robot_mode,
                    safety_mode: l.safety_mode,
                    status: l.status,
                    echo: l.echo,
                };
                if log.try_send(row).is_err() {
                    self.log_dropped += 1;
                }
            }
        }
        Ok(())
    }
}

impl Drop for UrDriver {
    /// A safe stop: zero velocities, then the stop program (`stopj`), which
    /// replaces the speedj program on the controller.
    fn drop(&mut self) {
        self.counter = self.counter.wrapping_add(1);
        let _ = write_package(&mut self.writer, &self.inputs, self.counter, &[0.0; 6]);
        let _ = script::send_program(
            self.cfg.at(self.cfg.script_port),
            &script::stop_program(self.cfg.program.stop_deceleration),
            self.cfg.timeout,
        );
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
        self.log = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_name_the_host_and_ports() {
        let c = UrConfig::from_uri("ur://127.0.0.2").unwrap();
        assert_eq!((c.host, c.rtde_port, c.dashboard_port, c.script_port), ("127.0.0.2".parse().unwrap(), 30004, 29999, 30002));
        let c = UrConfig::from_uri("ur://127.0.0.3?rtde=40004&dashboard=39999&script=40002&watchdog_ms=200&stale_ms=80").unwrap();
        assert_eq!((c.rtde_port, c.dashboard_port, c.script_port), (40004, 39999, 40002));
        assert_eq!((c.program.watchdog_cycles, c.stale_after), (100, Duration::from_millis(80)));
        for bad in ["udp://127.0.0.1:1", "ur://robot.local", "ur://127.0.0.1?rtde=x", "ur://127.0.0.1?port=1", "ur://127.0.0.1?stale_ms=0"]
        {
            assert!(UrConfig::from_uri(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_log_row_has_a_field_per_header_column() {
        let row = UrLogRow {
            host_s: 0.0,
            controller_s: 1.0,
            counter: 2,
            qd_sent: [0.0; 6],
            q: [0.0; 6],
            qd: [0.0; 6],
            robot_mode: 7,
            safety_mode: 1,
            status: 1,
            echo: 2,
        };
        assert_eq!(UrLogRow::csv_header().split(',').count(), row.csv().split(',').count());
    }
}
