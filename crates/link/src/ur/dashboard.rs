//! A client of UR's dashboard server (TCP 29999): one line of text per
//! command, one line of answer, after a greeting line on connecting
//! ("Connected: Universal Robots Dashboard Server").
//!
//! The commands used here and the answers a PolyScope 5 controller gives:
//!
//! | command | answer |
//! |---|---|
//! | `power on` | `Powering on` |
//! | `brake release` | `Brake releasing` |
//! | `play` | `Starting program` (or `Failed to execute: play`) |
//! | `stop` | `Stopped` (or `Failed to execute: stop`) |
//! | `robotmode` | `Robotmode: RUNNING` (a [`RobotMode`] name) |
//! | `safetystatus` | `Safetystatus: NORMAL` (a [`SafetyMode`] name) |
//! | `is in remote control` | `true` or `false` |
//! | `unlock protective stop` | `Protective stop releasing` |
//! | `close safety popup` | `closing safety popup` |

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The dashboard server's port.
pub const DASHBOARD_PORT: u16 = 29999;

/// The robot's mode, as RTDE's `robot_mode` (INT32) and the dashboard's
/// `robotmode` give it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotMode {
    NoController,
    Disconnected,
    ConfirmSafety,
    Booting,
    PowerOff,
    PowerOn,
    Idle,
    Backdrive,
    Running,
    UpdatingFirmware,
}

/// The row of a mode's table (mode, RTDE's number, the dashboard's name)
/// that `pick` picks. Every mode is in its table (the tests check it).
fn row<T>(
    all: &'static [(T, i32, &'static str)],
    pick: impl Fn(&(T, i32, &'static str)) -> bool,
) -> Option<&'static (T, i32, &'static str)> {
    all.iter().find(|m| pick(m))
}

impl RobotMode {
    const ALL: [(RobotMode, i32, &'static str); 10] = [
        (RobotMode::NoController, -1, "NO_CONTROLLER"),
        (RobotMode::Disconnected, 0, "DISCONNECTED"),
        (RobotMode::ConfirmSafety, 1, "CONFIRM_SAFETY"),
        (RobotMode::Booting, 2, "BOOTING"),
        (RobotMode::PowerOff, 3, "POWER_OFF"),
        (RobotMode::PowerOn, 4, "POWER_ON"),
        (RobotMode::Idle, 5, "IDLE"),
        (RobotMode::Backdrive, 6, "BACKDRIVE"),
        (RobotMode::Running, 7, "RUNNING"),
        (RobotMode::UpdatingFirmware, 8, "UPDATING_FIRMWARE"),
    ];

    /// RTDE's number.
    pub fn code(self) -> i32 {
        row(&Self::ALL, |m| m.0 == self).map_or(i32::MIN, |m| m.1)
    }
    pub fn from_code(c: i32) -> Option<Self> {
        row(&Self::ALL, |m| m.1 == c).map(|m| m.0)
    }
    /// The dashboard's name.
    pub fn name(self) -> &'static str {
        row(&Self::ALL, |m| m.0 == self).map_or("?", |m| m.2)
    }
    pub fn from_name(n: &str) -> Option<Self> {
        row(&Self::ALL, |m| m.2 == n).map(|m| m.0)
    }
}

/// The safety system's mode, as RTDE's `safety_mode` (INT32) and the
/// dashboard's `safetystatus` give it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyMode {
    Normal,
    Reduced,
    ProtectiveStop,
    Recovery,
    SafeguardStop,
    SystemEmergencyStop,
    RobotEmergencyStop,
    Violation,
    Fault,
    ValidateJointId,
    Undefined,
    AutomaticModeSafeguardStop,
    SystemThreePositionEnablingStop,
}

impl SafetyMode {
    const ALL: [(SafetyMode, i32, &'static str); 13] = [
        (SafetyMode::Normal, 1, "NORMAL"),
        (SafetyMode::Reduced, 2, "REDUCED"),
        (SafetyMode::ProtectiveStop, 3, "PROTECTIVE_STOP"),
        (SafetyMode::Recovery, 4, "RECOVERY"),
        (SafetyMode::SafeguardStop, 5, "SAFEGUARD_STOP"),
        (SafetyMode::SystemEmergencyStop, 6, "SYSTEM_EMERGENCY_STOP"),
        (SafetyMode::RobotEmergencyStop, 7, "ROBOT_EMERGENCY_STOP"),
        (SafetyMode::Violation, 8, "VIOLATION"),
        (SafetyMode::Fault, 9, "FAULT"),
        (SafetyMode::ValidateJointId, 10, "VALIDATE_JOINT_ID"),
        (SafetyMode::Undefined, 11, "UNDEFINED_SAFETY_MODE"),
        (SafetyMode::AutomaticModeSafeguardStop, 12, "AUTOMATIC_MODE_SAFEGUARD_STOP"),
        (SafetyMode::SystemThreePositionEnablingStop, 13, "SYSTEM_THREE_POSITION_ENABLING_STOP"),
    ];

    /// RTDE's number.
    pub fn code(self) -> i32 {
        row(&Self::ALL, |m| m.0 == self).map_or(i32::MIN, |m| m.1)
    }
    pub fn from_code(c: i32) -> Option<Self> {
        row(&Self::ALL, |m| m.1 == c).map(|m| m.0)
    }
    /// The dashboard's name.
    pub fn name(self) -> &'static str {
        row(&Self::ALL, |m| m.0 == self).map_or("?", |m| m.2)
    }
    pub fn from_name(n: &str) -> Option<Self> {
        row(&Self::ALL, |m| m.2 == n).map(|m| m.0)
    }
    /// The arm may move in this mode.
    pub fn allows_motion(self) -> bool {
        matches!(self, SafetyMode::Normal | SafetyMode::Reduced)
    }
}

/// Errors of the dashboard client.
#[derive(Debug, Error)]
pub enum DashboardError {
    #[error("UR dashboard at {addr}: {source}")]
    Io { addr: SocketAddr, source: std::io::Error },
    #[error("UR dashboard at {addr}: the server closed the connection")]
    Closed { addr: SocketAddr },
    #[error("UR dashboard at {addr}: `{command}` answered `{answer}`")]
    Refused { addr: SocketAddr, command: String, answer: String },
    #[error("UR dashboard at {addr}: the robot did not reach {want} within {timeout:?} (it is {got})")]
    Timeout { addr: SocketAddr, want: &'static str, got: String, timeout: Duration },
}

/// A connected dashboard client. Every read is bounded by its timeout.
pub struct Dashboard {
    addr: SocketAddr,
    stream: TcpStream,
    reader: BufReader<TcpStream>,
    /// The greeting the server sent.
    pub greeting: String,
}

impl Dashboard {
    /// Connects and reads the greeting.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, DashboardError> {
        let io = |source| DashboardError::Io { addr, source };
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(io)?;
        stream.set_read_timeout(Some(timeout)).map_err(io)?;
        stream.set_write_timeout(Some(timeout)).map_err(io)?;
        let reader = BufReader::new(stream.try_clone().map_err(io)?);
        let mut d = Self { addr, stream, reader, greeting: String::new() };
        d.greeting = d.line()?;
        Ok(d)
    }

    fn line(&mut self) -> Result<String, DashboardError> {
        let mut s = String::new();
        match self.reader.read_line(&mut s) {
            Ok(0) => Err(DashboardError::Closed { addr: self.addr }),
            Ok(_) => Ok(s.trim_end().to_string()),
            Err(source) => Err(DashboardError::Io { addr: self.addr, source }),
        }
    }

    /// Sends one command line and returns the answer line.
    pub fn command(&mut self, command: &str) -> Result<String, DashboardError> {
        let addr = self.addr;
        self.stream.write_all(format!("{command}\n").as_bytes()).map_err(|source| DashboardError::Io { addr, source })?;
        self.line()
    }

    /// Sends `command` and checks the answer starts with `expect`.
    fn expect(&mut self, command: &str, expect: &str) -> Result<String, DashboardError> {
        let answer = self.command(command)?;
        if answer.starts_with(expect) {
            Ok(answer)
        } else {
            Err(DashboardError::Refused { addr: self.addr, command: command.into(), answer })
        }
    }

    pub fn power_on(&mut self) -> Result<(), DashboardError> {
        self.expect("power on", "Powering on").map(|_| ())
    }
    pub fn brake_release(&mut self) -> Result<(), DashboardError> {
        self.expect("brake release", "Brake releasing").map(|_| ())
    }
    pub fn play(&mut self) -> Result<(), DashboardError> {
        self.expect("play", "Starting program").map(|_| ())
    }
    pub fn stop(&mut self) -> Result<(), DashboardError> {
        self.expect("stop", "Stopped").map(|_| ())
    }
    pub fn unlock_protective_stop(&mut self) -> Result<(), DashboardError> {
        self.expect("unlock protective stop", "Protective stop releasing").map(|_| ())
    }

    /// Whether the controller is in remote control (an external program may
    /// run only then).
    pub fn is_in_remote_control(&mut self) -> Result<bool, DashboardError> {
        let a = self.command("is in remote control")?;
        match a.as_str() {
            "true" => Ok(true),
            "false" => Ok(false),
            _ => Err(DashboardError::Refused { addr: self.addr, command: "is in remote control".into(), answer: a }),
        }
    }

    /// The robot's mode.
    pub fn robot_mode(&mut self) -> Result<RobotMode, DashboardError> {
        let a = self.command("robotmode")?;
        a.strip_prefix("Robotmode: ").and_then(|m| RobotMode::from_name(m.trim())).ok_or_else(|| DashboardError::Refused {
            addr: self.addr,
            command: "robotmode".into(),
            answer: a.clone(),
        })
    }

    /// The safety system's mode.
    pub fn safety_mode(&mut self) -> Result<SafetyMode, DashboardError> {
        let a = self.command("safetystatus")?;
        a.strip_prefix("Safetystatus: ").and_then(|m| SafetyMode::from_name(m.trim())).ok_or_else(|| DashboardError::Refused {
            addr: self.addr,
            command: "safetystatus".into(),
            answer: a.clone(),
        })
    }

    /// Powers the arm on and releases its brakes, waiting (polling every
    /// 50 ms, at most `timeout` each) for IDLE, then RUNNING. An arm already
    /// RUNNING is left as it is.
    pub fn bring_up(&mut self, timeout: Duration) -> Result<(), DashboardError> {
        if self.robot_mode()? == RobotMode::Running {
            return Ok(());
        }
        self.power_on()?;
        self.wait_mode(&[RobotMode::Idle, RobotMode::Running], "IDLE", timeout)?;
        self.brake_release()?;
        self.wait_mode(&[RobotMode::Running], "RUNNING", timeout)
    }

    fn wait_mode(&mut self, modes: &[RobotMode], want: &'static str, timeout: Duration) -> Result<(), DashboardError> {
        let until = Instant::now() + timeout;
        loop {
            let m = self.robot_mode()?;
            if modes.contains(&m) {
                return Ok(());
            }
            if Instant::now() >= until {
                return Err(DashboardError::Timeout { addr: self.addr, want, got: m.name().into(), timeout });
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_their_codes_and_names() {
        for (m, c, n) in RobotMode::ALL {
            assert_eq!((RobotMode::from_code(c), RobotMode::from_name(n), m.code(), m.name()), (Some(m), Some(m), c, n));
        }
        for (m, c, n) in SafetyMode::ALL {
            assert_eq!((SafetyMode::from_code(c), SafetyMode::from_name(n), m.code(), m.name()), (Some(m), Some(m), c, n));
        }
        assert!(SafetyMode::Normal.allows_motion() && !SafetyMode::ProtectiveStop.allows_motion());
    }
}
