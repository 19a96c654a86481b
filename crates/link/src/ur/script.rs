//! The URScript program that gives the arm server's velocities to a UR: a
//! `speedj` loop on RTDE input registers, with its own watchdog, sent as
//! text to the controller's secondary (30002) or real-time (30003) port,
//! where it replaces whatever program runs.
//!
//! The registers (the upper range, 24 and on, which SDU's ur_rtde and UR's
//! fieldbus adapters leave free by default):
//!
//! | register | direction | meaning |
//! |---|---|---|
//! | `input_int_register_24` | in | the command counter: the client adds 1 to it with every command |
//! | `input_double_register_24..29` | in | the joint velocities, rad/s |
//! | `output_int_register_24` | out | the program's status ([`status`]) |
//! | `output_int_register_25` | out | the last command counter the program followed |
//!
//! Each controller cycle (2 ms on an e-Series) the program reads the
//! counter. While it changes, the program calls `speedj(qd, a, t)` with the
//! velocities, the acceleration `a` of the leading joint and `t` one cycle,
//! so the arm ramps to them at `a`. When the counter has not changed for
//! `watchdog_cycles` cycles the registers are stale (the client is dead or
//! its link is): the program calls `stopj(stop_deceleration)`, sets the
//! status to [`status::WATCHDOG`] and halts. The arm server's own watchdog
//! fires first (20 ms against this one's default 50 ms); this one is the
//! last line should the server's host stop altogether.

use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

/// The controller's secondary interface (URScript in, at 10 Hz state out).
pub const SECONDARY_PORT: u16 = 30002;
/// The controller's real-time interface (URScript in, at 500 Hz state out).
pub const REALTIME_PORT: u16 = 30003;
/// The first register of the program.
pub const REGISTER_BASE: u32 = 24;
/// The line that marks the program, with its version.
pub const MARKER: &str = "# moment-servo speedj program v1";

/// The values of `output_int_register_24`.
pub mod status {
    /// Not yet started (the register's value at power-on).
    pub const IDLE: i32 = 0;
    /// Following the registers.
    pub const RUNNING: i32 = 1;
    /// Its watchdog fired: `stopj`, then halted.
    pub const WATCHDOG: i32 = 2;
}

/// The program's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedjProgram {
    /// `speedj`'s acceleration of the leading joint, rad/s^2.
    pub acceleration: f64,
    /// `stopj`'s deceleration, rad/s^2.
    pub stop_deceleration: f64,
    /// `speedj`'s time per call: one controller cycle, s.
    pub cycle_s: f64,
    /// Controller cycles without a new command before the program stops the arm.
    pub watchdog_cycles: u32,
}

impl Default for SpeedjProgram {
    /// 8 rad/s^2 (the arm server's supervisor shapes at 4, so it leads),
    /// stops at 10 rad/s^2, 2 ms cycles, a 50 ms watchdog.
    fn default() -> Self {
        Self { acceleration: 8.0, stop_deceleration: 10.0, cycle_s: 0.002, watchdog_cycles: 25 }
    }
}

impl SpeedjProgram {
    /// The program's URScript text. Its first lines are [`MARKER`] and one
    /// `ms_NAME = VALUE` line per parameter, so that a reader (the
    /// controller emulator) can tell it and its parameters.
    pub fn urscript(&self) -> String {
        let b = REGISTER_BASE;
        let qd: Vec<String> = (0..6).map(|i| format!("read_input_float_register({})", b + i)).collect();
        format!(
            "def ms_speedj():
  {MARKER}
  ms_acceleration = {a:?}
  ms_stop_deceleration = {d:?}
  ms_cycle_s = {t:?}
  ms_watchdog_cycles = {w}
  write_output_integer_register({st}, {running})
  last = read_input_integer_register({b})
  stale = 0
  while True:
    counter = read_input_integer_register({b})
    if counter != last:
      last = counter
      stale = 0
    else:
      stale = stale + 1
    end
    if stale > ms_watchdog_cycles:
      stopj(ms_stop_deceleration)
      write_output_integer_register({st}, {watchdog})
      halt
    end
    speedj([{qd}], ms_acceleration, ms_cycle_s)
    write_output_integer_register({echo}, counter)
  end
end
",
            a = self.acceleration,
            d = self.stop_deceleration,
            t = self.cycle_s,
            w = self.watchdog_cycles,
            st = b,
            echo = b + 1,
            running = status::RUNNING,
            watchdog = status::WATCHDOG,
            qd = qd.join(", "),
        )
    }

    /// Reads the parameters back from a program's text: `None` if it is not
    /// this program (no [`MARKER`], or a parameter missing or not a number).
    pub fn parse(text: &str) -> Option<Self> {
        if !text.lines().any(|l| l.trim() == MARKER) {
            return None;
        }
        let value = |name: &str| -> Option<f64> {
            text.lines().find_map(|l| l.trim().strip_prefix(name)?.trim().strip_prefix('=')?.trim().parse::<f64>().ok())
        };
        let w = value("ms_watchdog_cycles ")?;
        let p = Self {
            acceleration: value("ms_acceleration ")?,
            stop_deceleration: value("ms_stop_deceleration ")?,
            cycle_s: value("ms_cycle_s ")?,
            watchdog_cycles: if w >= 1.0 && w.fract() == 0.0 && w <= f64::from(u32::MAX) { w as u32 } else { return None },
        };
        (p.acceleration > 0.0 && p.stop_deceleration > 0.0 && p.cycle_s > 0.0).then_some(p)
    }
}

/// The one-line program that stops the arm at `deceleration` (rad/s^2):
/// sent to the script port, it replaces the running program.
pub fn stop_program(deceleration: f64) -> String {
    format!("def ms_stop():\n  stopj({deceleration:?})\nend\n")
}

/// Sends URScript `program` to a script port (`addr`: the controller's
/// [`SECONDARY_PORT`] or [`REALTIME_PORT`]); the controller runs it at once.
pub fn send_program(addr: SocketAddr, program: &str, timeout: Duration) -> std::io::Result<()> {
    let mut s = TcpStream::connect_timeout(&addr, timeout)?;
    s.set_write_timeout(Some(timeout))?;
    s.write_all(program.as_bytes())?;
    s.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_program_reads_back_its_parameters() {
        let p = SpeedjProgram { watchdog_cycles: 7, ..SpeedjProgram::default() };
        let text = p.urscript();
        assert!(text.starts_with("def ms_speedj():\n"));
        assert!(text.contains("speedj([read_input_float_register(24), ") && text.contains("read_input_float_register(29)], "));
        assert!(text.contains("stopj(ms_stop_deceleration)") && text.contains("write_output_integer_register(24, 2)"));
        assert_eq!(SpeedjProgram::parse(&text), Some(p));
        assert_eq!(SpeedjProgram::parse("def x():\n  speedj([0,0,0,0,0,0], 1, 0.002)\nend\n"), None);
        assert_eq!(SpeedjProgram::parse(&text.replace("ms_watchdog_cycles = 7", "ms_watchdog_cycles = -1")), None);
        assert!(stop_program(10.0).contains("stopj(10.0)"));
    }
}
