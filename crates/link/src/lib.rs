//! moment-servo-link: the arm's side of the link between a controller and a
//! real arm, and the wire format both sides speak. It depends on no other
//! crate of the workspace: the arm's limits arrive as plain values
//! ([`safety::SafetyConfig`]), so the program that sits next to a real arm
//! compiles the protocol, the supervisor and nothing of the vision or the
//! method.
//!
//! The split follows the interfaces real arms offer an external PC (UR RTDE,
//! KUKA RSI, ABB EGM, Franka FCI): the arm owns the clock and streams its
//! state; the controller answers each state with a joint velocity tagged by
//! that state's sequence and a validity time; every safety rule (watchdog,
//! limits, enable, homing, fault latch) lives on the arm side, in
//! [`arm_server`], so a dead or confused controller cannot move the arm.
//!
//! - [`protocol`]: the wire format (fixed-size, versioned, little-endian UDP
//!   datagrams, each with a MAC under a per-session key), pure encode/decode.
//! - [`key`]: the link's pre-shared key, its file, nonces.
//! - [`driver`]: the [`driver::JointDriver`] seam under the arm server (a real
//!   motion controller, the rapier simulation, or the
//!   [`driver::KinematicDriver`]).
//! - [`safety`]: the arm-side supervisor, a deterministic state machine.
//! - [`arm_server`]: the supervisor and a driver behind a UDP socket.
//! - [`proxy`]: a loopback fault-injection proxy (drop, delay, duplicate,
//!   reorder, corrupt) for tests.
//! - [`ur`]: a UR e-Series as a joint driver: the RTDE client, the URScript
//!   program, the dashboard client and [`ur::driver::UrDriver`].
//! - [`uri`]: joint drivers by URI (`ur://HOST`).
//!
//! The controller's side (the UDP client, the camera sources, the loop's
//! plant) is the `moment-servo-arm` crate, above this one.

pub mod arm_server;
pub mod driver;
pub mod franka;
pub mod key;
pub mod protocol;
pub mod proxy;
pub mod safety;
pub mod ur;
pub mod uri;

use std::time::{Duration, Instant};

/// Why the arm latched a fault. The latch holds until an explicit reset, and a
/// reset never re-enables: the operator (or controller) must enable again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultCode {
    /// No valid command within the watchdog bound while commands were expected.
    Watchdog,
    /// The e-stop chain opened (read from the driver; the e-stop itself is
    /// hardware, outside the protocol).
    EStop,
    /// The joint driver reported an error (encoder, amplifier, bus).
    Driver,
}

impl FaultCode {
    /// The wire code (0 is "no fault").
    pub const fn code(self) -> u16 {
        match self {
            FaultCode::Watchdog => 1,
            FaultCode::EStop => 2,
            FaultCode::Driver => 3,
        }
    }

    /// The fault of a wire code; `Ok(None)` for 0, `Err(code)` for an unknown one.
    pub const fn from_code(code: u16) -> Result<Option<FaultCode>, u16> {
        match code {
            0 => Ok(None),
            1 => Ok(Some(FaultCode::Watchdog)),
            2 => Ok(Some(FaultCode::EStop)),
            3 => Ok(Some(FaultCode::Driver)),
            other => Err(other),
        }
    }
}

/// The arm's status flags, as reported with every state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ArmStatus {
    /// Drives enabled (by an explicit request; never by a command).
    pub enabled: bool,
    /// Joint positions are referenced (incremental encoders need homing).
    pub homed: bool,
    /// The latched fault, if any. While set, the arm stops and ignores commands.
    pub fault: Option<FaultCode>,
    /// The e-stop chain is open right now.
    pub estop: bool,
    /// A valid, unexpired command is being followed.
    pub command_active: bool,
    /// A joint soft limit is braking the arm this cycle.
    pub soft_limited: bool,
    /// A controller session is open (the arm knows whom to stream to).
    pub connected: bool,
}

/// The fault's name: `watchdog`, `e-stop`, `driver`.
impl std::fmt::Display for FaultCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FaultCode::Watchdog => "watchdog",
            FaultCode::EStop => "e-stop",
            FaultCode::Driver => "driver",
        })
    }
}

/// The flags in words: `enabled, homed, connected`, `disabled, not homed,
/// fault watchdog, e-stop open`.
impl std::fmt::Display for ArmStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.enabled { "enabled" } else { "disabled" })?;
        f.write_str(if self.homed { ", homed" } else { ", not homed" })?;
        if let Some(fault) = self.fault {
            write!(f, ", fault {fault}")?;
        }
        for (set, what) in [(self.estop, "e-stop open"), (self.command_active, "following a command"), (self.soft_limited, "soft-limited")]
        {
            if set {
                write!(f, ", {what}")?;
            }
        }
        f.write_str(if self.connected { ", connected" } else { ", not connected" })
    }
}

/// The counters that are not zero, `name count` each, comma-separated
/// (`none` where all are zero).
impl std::fmt::Display for ArmCounters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let set: Vec<String> = Self::NAMES.iter().zip(self.to_array()).filter(|(_, c)| *c != 0).map(|(n, c)| format!("{n} {c}")).collect();
        f.write_str(if set.is_empty() { "none" } else { "" })?;
        f.write_str(&set.join(", "))
    }
}

impl ArmStatus {
    /// Whether the arm would follow a valid command now.
    pub fn ready(&self) -> bool {
        self.enabled && self.homed && self.fault.is_none() && !self.estop
    }
}

/// Declares [`ArmCounters`] from one list: the struct's fields, their names
/// and their wire order come from the same lines.
macro_rules! arm_counters {
    ($($(#[$doc:meta])* $name:ident,)*) => {
        /// Arm-side counters: every rejected packet is counted under exactly one kind,
        /// checked in the order the fields are listed (decode errors first, then
        /// session, then sequence, then limits, then readiness). Counts saturate.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
        pub struct ArmCounters {
            $($(#[$doc])* pub $name: u32,)*
        }

        impl ArmCounters {
            /// Number of counters on the wire (29 in protocol version 2).
            pub const COUNT: usize = [$(stringify!($name)),*].len();

            /// The counters' names, in wire order.
            pub const NAMES: [&'static str; Self::COUNT] = [$(stringify!($name)),*];

            /// The counters in wire order.
            pub fn to_array(&self) -> [u32; Self::COUNT] {
                [$(self.$name),*]
            }

            /// The counters from wire order.
            pub fn from_array(a: &[u32; Self::COUNT]) -> Self {
                let mut it = a.iter().copied();
                ArmCounters { $($name: it.next().expect("COUNT values")),* }
            }
        }
    };
}

arm_counters! {
    /// Cycles run (a state is produced each cycle and sent while a session is open).
    states_sent,
    commands_accepted,
    /// Shorter than its header or its declared length.
    truncated,
    bad_magic,
    bad_version,
    /// Longer than declared, or a length that does not fit its type and joint count.
    bad_length,
    /// A MAC that does not match: forged, corrupted, another session's, or
    /// sent with another key.
    bad_mac,
    /// Unknown type, mode or action, non-zero reserved bytes, joint count out of range.
    malformed,
    /// A NaN or infinite number in the payload.
    non_finite,
    /// A session id that is neither the open session's nor a pending
    /// handshake's, or a pending handshake's datagram other than its connect.
    wrong_session,
    /// A valid MAC on a counter not above the last accepted one: a replayed,
    /// duplicated or reordered datagram.
    replayed,
    /// From beyond loopback to an arm without a key (and without `--insecure`).
    not_loopback,
    /// From an address other than the open session's.
    wrong_peer,
    /// A state message sent to the arm.
    wrong_direction,
    /// A command for another number of joints than the arm has.
    wrong_joint_count,
    /// Tagged with a sequence the arm has not sent yet.
    future_sequence,
    /// A second command for the state sequence of an accepted one.
    duplicate,
    /// Tagged with a sequence older than the last accepted command's.
    out_of_order,
    /// Tagged with a state too many cycles old.
    stale,
    /// Arrived after its validity ran out.
    expired,
    /// A joint velocity above the arm's limit: rejected whole, never clamped.
    over_velocity_limit,
    /// Valid, but the arm is not enabled, not homed, faulted or e-stopped.
    not_ready,
    /// Cycles in which the acceleration limit shaped the output (not a rejection).
    accel_limited_cycles,
    /// Cycles in which a soft limit braked the arm (not a rejection).
    soft_limit_cycles,
    watchdog_trips,
    /// Cycles that started more than one period late.
    overrun_cycles,
    requests_accepted,
    requests_refused,
    /// Hellos answered with a challenge (not a rejection).
    handshakes,
}

const _: () = assert!(ArmCounters::COUNT == 29, "protocol version 2 carries 29 counters");

impl ArmCounters {
    /// The counter named `name` (one of [`ArmCounters::NAMES`]).
    pub fn get(&self, name: &str) -> Option<u32> {
        Self::NAMES.iter().position(|n| *n == name).map(|k| self.to_array()[k])
    }

    /// All rejected packets and commands, of every kind.
    pub fn rejected(&self) -> u64 {
        let a = self.to_array();
        // truncated ..= not_ready (pinned by a test)
        a[2..=21].iter().map(|&c| u64::from(c)).sum()
    }
}

/// One joint state of the arm, as the loop sees it. A plain value.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState {
    /// The arm's sequence number of this state (strictly increasing per session).
    pub sequence: u64,
    /// The arm's own clock when the joints were read.
    pub arm_time: Duration,
    /// When this host obtained the state (receipt for a remote arm).
    pub host_time: Instant,
    /// Joint positions, rad; `q_rad.len()` is the joint count.
    pub q_rad: Vec<f64>,
    /// Measured joint velocities, rad/s.
    pub qd_rad_s: Vec<f64>,
    /// The velocity the arm sent to its drives this cycle, after all limits, rad/s.
    pub qd_out_rad_s: Vec<f64>,
    pub status: ArmStatus,
    /// Arm-side counters (zero for arms that do not report them).
    pub counters: ArmCounters,
    /// Round trip the arm measured for the last accepted command: its state's
    /// send time to the command's receipt, on the arm's clock.
    pub last_command_latency: Option<Duration>,
}

impl ArmState {
    pub fn joint_count(&self) -> usize {
        self.q_rad.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_round_trip_through_wire_order() {
        let mut a = [0u32; ArmCounters::COUNT];
        for (i, x) in a.iter_mut().enumerate() {
            *x = i as u32 * 7 + 1;
        }
        let c = ArmCounters::from_array(&a);
        assert_eq!(c.to_array(), a);
        assert_eq!(c.bad_mac, 6 * 7 + 1);
        assert_eq!(c.handshakes, 28 * 7 + 1);
        assert_eq!(c.get("bad_mac"), Some(c.bad_mac));
        assert_eq!(c.get("no_such_counter"), None);
        // The slice that rejected() sums.
        assert_eq!((ArmCounters::NAMES[2], ArmCounters::NAMES[21]), ("truncated", "not_ready"));
    }

    #[test]
    fn rejected_sums_exactly_the_rejection_kinds() {
        let c = ArmCounters {
            states_sent: 100,
            commands_accepted: 50,
            truncated: 1,
            not_ready: 2,
            accel_limited_cycles: 9,
            handshakes: 4,
            replayed: 5,
            ..Default::default()
        };
        assert_eq!(c.rejected(), 8);
    }
}
