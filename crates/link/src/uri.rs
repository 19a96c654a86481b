//! Joint drivers by URI, so the arm server's program takes its arm as text
//! (`serve-arm --driver ur://192.168.1.10`) and a further arm is one more
//! scheme here:
//!
//! | URI | driver |
//! |---|---|
//! | `ur://HOST[?rtde=P&dashboard=P&script=P]` | [`crate::ur::driver::UrDriver`]: a UR e-Series over RTDE |
//! | `franka://HOST[?speed=F&recover=1&port=P]` | [`crate::franka::driver::FrankaDriver`]: a Franka Research 3 over FCI |
//!
//! A boxed driver is itself a [`JointDriver`], so the server takes either.
//! [`connect`] is the one way the arm server's program opens any of them:
//! each make's driver is an [`ArmDriver`] (a fault line and a per-cycle log
//! besides the seam), and comes back as one [`Connected`].

use crate::driver::{DriverError, JointDriver, JointReading};
use crate::franka::driver::{FrankaConfig, FrankaDriver, FrankaError, LoopStats};
use crate::ur::driver::{UrConfig, UrDriver, UrError};
use std::io::Write;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use thiserror::Error;

/// A real arm's driver beyond the [`JointDriver`] seam: what the arm
/// server's program watches and records, the same for every make.
pub trait ArmDriver: JointDriver {
    /// Set once, with the reason, when the driver fails (the arm server
    /// then ramps the arm to rest and latches a driver fault).
    fn fault(&self) -> Arc<Mutex<Option<String>>>;
    /// Writes one CSV row per cycle (what was sent, what the arm reported)
    /// to `out`, on a thread that ends when the driver is dropped.
    fn log_to(&mut self, out: Box<dyn Write + Send>) -> std::io::Result<JoinHandle<std::io::Result<()>>>;
}

impl ArmDriver for UrDriver {
    fn fault(&self) -> Arc<Mutex<Option<String>>> {
        UrDriver::fault(self)
    }
    fn log_to(&mut self, out: Box<dyn Write + Send>) -> std::io::Result<JoinHandle<std::io::Result<()>>> {
        UrDriver::log_to(self, out)
    }
}

impl ArmDriver for FrankaDriver {
    fn fault(&self) -> Arc<Mutex<Option<String>>> {
        FrankaDriver::fault(self)
    }
    fn log_to(&mut self, out: Box<dyn Write + Send>) -> std::io::Result<JoinHandle<std::io::Result<()>>> {
        FrankaDriver::log_to(self, out)
    }
}

/// A driver connected by [`connect`], whatever its make.
pub struct Connected {
    pub driver: Box<dyn JointDriver>,
    /// See [`ArmDriver::fault`].
    pub fault: Arc<Mutex<Option<String>>>,
    /// The log's thread, where a log was asked for.
    pub log: Option<JoinHandle<std::io::Result<()>>>,
    /// What the driver's own loop measured, as a line for the end of the
    /// run, where it keeps such figures (the FR3's 1 kHz loop).
    pub loop_stats: Option<Arc<Mutex<LoopStats>>>,
}

/// Errors of [`connect`]; each names the URI.
#[derive(Debug, Error)]
pub enum ConnectError {
    #[error("--driver `{uri}`: expected one of {}", SCHEMES.map(|s| format!("{s}://")).join(", "))]
    Scheme { uri: String },
    #[error("--driver {uri}: {source}")]
    Ur { uri: String, source: UrError },
    #[error("--driver {uri}: {source}")]
    Franka { uri: String, source: FrankaError },
    #[error("--driver {uri}: starting its log: {source}")]
    Log { uri: String, source: std::io::Error },
}

/// Connects the driver of `uri` (one of [`SCHEMES`]), its log going to
/// `log` where given; `say` hears what it does, a line at a time.
pub fn connect(uri: &str, log: Option<Box<dyn Write + Send>>, say: &dyn Fn(&str)) -> Result<Connected, ConnectError> {
    let ur = |source| ConnectError::Ur { uri: uri.into(), source };
    let franka = |source| ConnectError::Franka { uri: uri.into(), source };
    match scheme(uri) {
        Some("ur") => {
            let cfg = UrConfig::from_uri(uri).map_err(ur)?;
            say(&format!("connecting to the UR at {} (dashboard, RTDE, the speedj program)", cfg.host));
            let d = UrDriver::connect(cfg).map_err(ur)?;
            let (a, b, c, v) = d.controller_version;
            say(&format!("UR controller {a}.{b}.{c}.{v}: the program runs; RTDE at 500 Hz"));
            finish(uri, d, log, None)
        }
        Some("franka") => {
            let cfg = FrankaConfig::from_uri(uri).map_err(franka)?;
            say(&format!(
                "connecting to the FR3 at {} (FCI version 10, joint velocity control at {:.0} % speed)",
                cfg.host,
                cfg.speed * 100.0
            ));
            let d = FrankaDriver::connect(cfg).map_err(franka)?;
            say("FR3: motion started; the 1 kHz loop answers every robot state");
            let stats = d.stats();
            finish(uri, d, log, Some(stats))
        }
        _ => Err(ConnectError::Scheme { uri: uri.into() }),
    }
}

/// The shape every make's driver leaves [`connect`] in.
fn finish<D: ArmDriver + 'static>(
    uri: &str,
    mut d: D,
    log: Option<Box<dyn Write + Send>>,
    loop_stats: Option<Arc<Mutex<LoopStats>>>,
) -> Result<Connected, ConnectError> {
    let log = log.map(|w| d.log_to(w)).transpose().map_err(|source| ConnectError::Log { uri: uri.into(), source })?;
    let fault = d.fault();
    Ok(Connected { driver: Box::new(d), fault, log, loop_stats })
}

impl JointDriver for Box<dyn JointDriver> {
    fn joint_count(&self) -> usize {
        (**self).joint_count()
    }
    fn period(&self) -> Duration {
        (**self).period()
    }
    fn read(&mut self) -> Result<JointReading, DriverError> {
        (**self).read()
    }
    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        (**self).write_velocity(qd_rad_s)
    }
    fn home(&mut self) -> Result<(), DriverError> {
        (**self).home()
    }
}

/// The schemes [`scheme`] knows.
pub const SCHEMES: [&str; 2] = ["ur", "franka"];

/// The scheme of a driver URI, if it is one of [`SCHEMES`].
pub fn scheme(uri: &str) -> Option<&'static str> {
    let s = uri.split_once("://")?.0;
    SCHEMES.iter().copied().find(|k| *k == s)
}
