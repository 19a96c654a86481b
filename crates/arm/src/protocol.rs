//! The arm wire protocol: fixed-size, versioned, little-endian UDP datagrams;
//! encoding and decoding are pure functions, and decoding never panics on any
//! input: it returns a typed [`ProtocolError`] that the arm counts under one kind.
//!
//! The specification below is `docs/protocol.md`, the one copy of it.
//!
#![doc = include_str!("../../../docs/protocol.md")]

use crate::{ArmCounters, ArmStatus, FaultCode};
use thiserror::Error;

/// `MSRV`.
pub const MAGIC: [u8; 4] = *b"MSRV";
/// The protocol version this build speaks.
pub const VERSION: u16 = 1;
/// Header size in bytes.
pub const HEADER_LEN: usize = 12;
/// Trailer (CRC-32) size in bytes.
pub const CRC_LEN: usize = 4;
/// The most joints a message carries.
pub const MAX_JOINTS: usize = 16;
/// A buffer this large holds any version-1 message.
pub const MAX_MESSAGE_LEN: usize = state_len(MAX_JOINTS);

const TYPE_STATE: u8 = 1;
const TYPE_COMMAND: u8 = 2;
const TYPE_REQUEST: u8 = 3;
const MODE_JOINT_VELOCITY: u32 = 1;
const NO_LATENCY: u32 = u32::MAX;

const FLAG_ENABLED: u32 = 1 << 0;
const FLAG_HOMED: u32 = 1 << 1;
const FLAG_FAULT: u32 = 1 << 2;
const FLAG_ESTOP: u32 = 1 << 3;
const FLAG_COMMAND_ACTIVE: u32 = 1 << 4;
const FLAG_SOFT_LIMITED: u32 = 1 << 5;
const FLAG_CONNECTED: u32 = 1 << 6;
const FLAGS_KNOWN: u32 = (1 << 7) - 1;

/// Length of a state message for `n` joints.
pub const fn state_len(n: usize) -> usize {
    56 + 24 * n + 4 * ArmCounters::COUNT + CRC_LEN
}

/// Length of a command message for `n` joints.
pub const fn command_len(n: usize) -> usize {
    28 + 8 * n + CRC_LEN
}

/// Length of a request message.
pub const REQUEST_LEN: usize = 20 + CRC_LEN;

/// What a controller asks of the arm besides motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RequestAction {
    /// Open a session: the arm streams its state to the sender from now on.
    Connect,
    /// Close the session gracefully: the arm stops (no fault) and stops streaming.
    Disconnect,
    Enable,
    /// Stop (at the acceleration limit) and disable.
    Disable,
    /// Start homing (needs enabled drives, as a real arm's index search does).
    Home,
    /// Clear a latched fault; the arm stays disabled until enabled again.
    Reset,
}

impl RequestAction {
    pub const fn code(self) -> u16 {
        match self {
            RequestAction::Connect => 1,
            RequestAction::Disconnect => 2,
            RequestAction::Enable => 3,
            RequestAction::Disable => 4,
            RequestAction::Home => 5,
            RequestAction::Reset => 6,
        }
    }

    pub const fn from_code(code: u16) -> Option<Self> {
        match code {
            1 => Some(RequestAction::Connect),
            2 => Some(RequestAction::Disconnect),
            3 => Some(RequestAction::Enable),
            4 => Some(RequestAction::Disable),
            5 => Some(RequestAction::Home),
            6 => Some(RequestAction::Reset),
            _ => None,
        }
    }
}

/// The arm's answer to a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RequestResult {
    /// No request answered yet.
    None,
    Ok,
    RefusedFault,
    RefusedEStop,
    /// Another controller holds the session.
    RefusedSession,
    /// The arm takes this request from its local pendant only.
    RefusedRemote,
    /// Homing needs enabled drives.
    RefusedNotEnabled,
    DriverError,
}

impl RequestResult {
    pub const fn code(self) -> u16 {
        match self {
            RequestResult::None => 0,
            RequestResult::Ok => 1,
            RequestResult::RefusedFault => 2,
            RequestResult::RefusedEStop => 3,
            RequestResult::RefusedSession => 4,
            RequestResult::RefusedRemote => 5,
            RequestResult::RefusedNotEnabled => 6,
            RequestResult::DriverError => 7,
        }
    }

    pub const fn from_code(code: u16) -> Option<Self> {
        match code {
            0 => Some(RequestResult::None),
            1 => Some(RequestResult::Ok),
            2 => Some(RequestResult::RefusedFault),
            3 => Some(RequestResult::RefusedEStop),
            4 => Some(RequestResult::RefusedSession),
            5 => Some(RequestResult::RefusedRemote),
            6 => Some(RequestResult::RefusedNotEnabled),
            7 => Some(RequestResult::DriverError),
            _ => None,
        }
    }
}

/// The arm's state, sent every cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct StateMsg {
    pub sequence: u64,
    pub arm_time_ns: u64,
    pub period_us: u32,
    pub status: ArmStatus,
    pub request_id: u32,
    pub request_result: RequestResult,
    /// Round trip of the last accepted command, µs, on the arm's clock.
    pub last_command_latency_us: Option<u32>,
    /// State sequence the last accepted command answered (0 none).
    pub last_command_sequence: u64,
    pub q_rad: Vec<f64>,
    pub qd_rad_s: Vec<f64>,
    pub qd_out_rad_s: Vec<f64>,
    pub counters: ArmCounters,
}

impl StateMsg {
    /// The loop's view of this state, obtained by this host at `host_time`.
    pub fn to_arm_state(&self, host_time: std::time::Instant) -> crate::ArmState {
        crate::ArmState {
            sequence: self.sequence,
            arm_time: std::time::Duration::from_nanos(self.arm_time_ns),
            host_time,
            q_rad: self.q_rad.clone(),
            qd_rad_s: self.qd_rad_s.clone(),
            qd_out_rad_s: self.qd_out_rad_s.clone(),
            status: self.status,
            counters: self.counters,
            last_command_latency: self.last_command_latency_us.map(|us| std::time::Duration::from_micros(us.into())),
        }
    }
}

/// A joint velocity command answering one state.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandMsg {
    /// The sequence of the state this command answers.
    pub state_sequence: u64,
    /// How long after the arm sent that state the velocity may be followed, µs.
    pub validity_us: u32,
    pub qd_rad_s: Vec<f64>,
}

/// A request besides motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestMsg {
    /// Non-zero; chosen by the controller, unique per session.
    pub id: u32,
    pub action: RequestAction,
}

/// Any message of the protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    State(StateMsg),
    Command(CommandMsg),
    Request(RequestMsg),
}

/// Why a datagram was not a valid message. Each variant is one arm-side counter.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ProtocolError {
    #[error("truncated datagram: {len} bytes, need {need}")]
    Truncated { len: usize, need: usize },
    #[error("bad magic {found:02x?} (expected \"MSRV\")")]
    BadMagic { found: [u8; 4] },
    #[error("unsupported protocol version {found} (this build speaks {VERSION})")]
    UnsupportedVersion { found: u16 },
    #[error("bad length: declared {declared} bytes, datagram {actual}, expected {expected}")]
    BadLength { declared: usize, actual: usize, expected: usize },
    #[error("bad checksum: computed {computed:08x}, found {found:08x}")]
    BadChecksum { computed: u32, found: u32 },
    #[error("malformed {field}: {value}")]
    Malformed { field: &'static str, value: u64 },
    #[error("non-finite {field}[{index}]")]
    NonFinite { field: &'static str, index: usize },
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("{n} joints: the protocol carries 1..={MAX_JOINTS}")]
    JointCount { n: usize },
    #[error("{field} has {found} values, q has {expected}")]
    Mismatch { field: &'static str, expected: usize, found: usize },
    #[error("non-finite {field}[{index}]: refusing to send it")]
    NonFinite { field: &'static str, index: usize },
    #[error("request id 0 is reserved for 'none'")]
    ZeroRequestId,
}

/// CRC-32 (IEEE) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// Writes the CRC of `buf[..len - 4]` into its last 4 bytes. For encoders and
/// for tests that patch a valid message (e.g. to plant a NaN behind a good CRC).
/// Does nothing on a buffer shorter than the CRC.
pub fn seal(buf: &mut [u8]) {
    let Some(body) = buf.len().checked_sub(CRC_LEN) else { return };
    let crc = crc32(&buf[..body]);
    buf[body..].copy_from_slice(&crc.to_le_bytes());
}

fn check_finite(field: &'static str, v: &[f64]) -> Result<(), EncodeError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(EncodeError::NonFinite { field, index }),
        None => Ok(()),
    }
}

fn check_n(n: usize) -> Result<(), EncodeError> {
    if n == 0 || n > MAX_JOINTS { Err(EncodeError::JointCount { n }) } else { Ok(()) }
}

fn header(out: &mut Vec<u8>, ty: u8, n: usize, len: usize) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(ty);
    out.push(n as u8);
    out.extend_from_slice(&(len as u16).to_le_bytes());
    out.extend_from_slice(&[0, 0]);
}

fn finish(out: &mut Vec<u8>) {
    out.extend_from_slice(&[0; CRC_LEN]);
    seal(out);
}

fn put_f64s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn status_flags(s: &ArmStatus) -> u32 {
    let mut f = 0;
    for (on, bit) in [
        (s.enabled, FLAG_ENABLED),
        (s.homed, FLAG_HOMED),
        (s.fault.is_some(), FLAG_FAULT),
        (s.estop, FLAG_ESTOP),
        (s.command_active, FLAG_COMMAND_ACTIVE),
        (s.soft_limited, FLAG_SOFT_LIMITED),
        (s.connected, FLAG_CONNECTED),
    ] {
        if on {
            f |= bit;
        }
    }
    f
}

/// Encodes a state into `out` (cleared first).
pub fn encode_state_into(m: &StateMsg, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let n = m.q_rad.len();
    check_n(n)?;
    for (field, v) in [("qd", &m.qd_rad_s), ("qd_out", &m.qd_out_rad_s)] {
        if v.len() != n {
            return Err(EncodeError::Mismatch { field, expected: n, found: v.len() });
        }
    }
    check_finite("q", &m.q_rad)?;
    check_finite("qd", &m.qd_rad_s)?;
    check_finite("qd_out", &m.qd_out_rad_s)?;
    let len = state_len(n);
    header(out, TYPE_STATE, n, len);
    out.extend_from_slice(&m.sequence.to_le_bytes());
    out.extend_from_slice(&m.arm_time_ns.to_le_bytes());
    out.extend_from_slice(&m.period_us.to_le_bytes());
    out.extend_from_slice(&status_flags(&m.status).to_le_bytes());
    out.extend_from_slice(&m.status.fault.map_or(0, FaultCode::code).to_le_bytes());
    out.extend_from_slice(&m.request_result.code().to_le_bytes());
    out.extend_from_slice(&m.request_id.to_le_bytes());
    out.extend_from_slice(&m.last_command_latency_us.map_or(NO_LATENCY, |l| l.min(NO_LATENCY - 1)).to_le_bytes());
    out.extend_from_slice(&m.last_command_sequence.to_le_bytes());
    put_f64s(out, &m.q_rad);
    put_f64s(out, &m.qd_rad_s);
    put_f64s(out, &m.qd_out_rad_s);
    for c in m.counters.to_array() {
        out.extend_from_slice(&c.to_le_bytes());
    }
    finish(out);
    debug_assert_eq!(out.len(), len);
    Ok(())
}

/// Encodes a command into `out` (cleared first). Refuses NaN and infinity: a
/// controller bug stops at the sender, and the arm rejects it again anyway.
pub fn encode_command_into(m: &CommandMsg, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let n = m.qd_rad_s.len();
    check_n(n)?;
    check_finite("qd", &m.qd_rad_s)?;
    let len = command_len(n);
    header(out, TYPE_COMMAND, n, len);
    out.extend_from_slice(&m.state_sequence.to_le_bytes());
    out.extend_from_slice(&m.validity_us.to_le_bytes());
    out.extend_from_slice(&MODE_JOINT_VELOCITY.to_le_bytes());
    put_f64s(out, &m.qd_rad_s);
    finish(out);
    debug_assert_eq!(out.len(), len);
    Ok(())
}

/// Encodes a request into `out` (cleared first).
pub fn encode_request_into(m: &RequestMsg, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    if m.id == 0 {
        return Err(EncodeError::ZeroRequestId);
    }
    header(out, TYPE_REQUEST, 0, REQUEST_LEN);
    out.extend_from_slice(&m.id.to_le_bytes());
    out.extend_from_slice(&m.action.code().to_le_bytes());
    out.extend_from_slice(&[0, 0]);
    finish(out);
    Ok(())
}

/// Encodes any message into a new buffer.
pub fn encode(m: &Message) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::with_capacity(MAX_MESSAGE_LEN);
    match m {
        Message::State(s) => encode_state_into(s, &mut out)?,
        Message::Command(c) => encode_command_into(c, &mut out)?,
        Message::Request(r) => encode_request_into(r, &mut out)?,
    }
    Ok(out)
}

/// A bounds-checked little-endian reader over a datagram whose length has
/// already been validated; every read is still checked, so no input can panic.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn bytes<const N: usize>(&mut self) -> Result<[u8; N], ProtocolError> {
        let end = self.pos + N;
        let s = self.buf.get(self.pos..end).ok_or(ProtocolError::Truncated { len: self.buf.len(), need: end })?;
        self.pos = end;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u16(&mut self) -> Result<u16, ProtocolError> {
        self.bytes::<2>().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Result<u32, ProtocolError> {
        self.bytes::<4>().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64, ProtocolError> {
        self.bytes::<8>().map(u64::from_le_bytes)
    }
    fn f64s(&mut self, field: &'static str, n: usize) -> Result<Vec<f64>, ProtocolError> {
        let mut v = Vec::with_capacity(n);
        for index in 0..n {
            let x = f64::from_le_bytes(self.bytes::<8>()?);
            if !x.is_finite() {
                return Err(ProtocolError::NonFinite { field, index });
            }
            v.push(x);
        }
        Ok(v)
    }
}

/// Decodes one datagram. Never panics; see the module doc for the order of checks.
pub fn decode(buf: &[u8]) -> Result<Message, ProtocolError> {
    let len = buf.len();
    let min = HEADER_LEN + CRC_LEN;
    if len < min {
        return Err(ProtocolError::Truncated { len, need: min });
    }
    let mut r = Reader { buf, pos: 0 };
    let magic = r.bytes::<4>()?;
    if magic != MAGIC {
        return Err(ProtocolError::BadMagic { found: magic });
    }
    let version = r.u16()?;
    if version != VERSION {
        return Err(ProtocolError::UnsupportedVersion { found: version });
    }
    let ty = r.bytes::<1>()?[0];
    let n = r.bytes::<1>()?[0] as usize;
    let declared = r.u16()? as usize;
    if len < declared {
        return Err(ProtocolError::Truncated { len, need: declared });
    }
    if len > declared || declared < min {
        return Err(ProtocolError::BadLength { declared, actual: len, expected: declared.max(min) });
    }
    let body = declared - CRC_LEN;
    let computed = crc32(&buf[..body]);
    let found = u32::from_le_bytes([buf[body], buf[body + 1], buf[body + 2], buf[body + 3]]);
    if computed != found {
        return Err(ProtocolError::BadChecksum { computed, found });
    }
    let reserved = r.u16()?;
    if reserved != 0 {
        return Err(ProtocolError::Malformed { field: "header reserved", value: reserved.into() });
    }
    let expected = match ty {
        TYPE_STATE | TYPE_COMMAND if n == 0 || n > MAX_JOINTS => {
            return Err(ProtocolError::Malformed { field: "joint count", value: n as u64 });
        }
        TYPE_STATE => state_len(n),
        TYPE_COMMAND => command_len(n),
        TYPE_REQUEST if n != 0 => return Err(ProtocolError::Malformed { field: "joint count", value: n as u64 }),
        TYPE_REQUEST => REQUEST_LEN,
        other => return Err(ProtocolError::Malformed { field: "message type", value: other.into() }),
    };
    if declared != expected {
        return Err(ProtocolError::BadLength { declared, actual: len, expected });
    }
    match ty {
        TYPE_STATE => decode_state(&mut r, n).map(Message::State),
        TYPE_COMMAND => decode_command(&mut r, n).map(Message::Command),
        _ => decode_request(&mut r).map(Message::Request),
    }
}

fn decode_state(r: &mut Reader<'_>, n: usize) -> Result<StateMsg, ProtocolError> {
    let sequence = r.u64()?;
    let arm_time_ns = r.u64()?;
    let period_us = r.u32()?;
    let flags = r.u32()?;
    if flags & !FLAGS_KNOWN != 0 {
        return Err(ProtocolError::Malformed { field: "status flags", value: flags.into() });
    }
    let fault_code = r.u16()?;
    let fault = FaultCode::from_code(fault_code).map_err(|c| ProtocolError::Malformed { field: "fault code", value: c.into() })?;
    if fault.is_some() != (flags & FLAG_FAULT != 0) {
        return Err(ProtocolError::Malformed { field: "fault flag vs code", value: fault_code.into() });
    }
    let result_code = r.u16()?;
    let request_result =
        RequestResult::from_code(result_code).ok_or(ProtocolError::Malformed { field: "request result", value: result_code.into() })?;
    let request_id = r.u32()?;
    let latency = r.u32()?;
    let last_command_sequence = r.u64()?;
    let q_rad = r.f64s("q", n)?;
    let qd_rad_s = r.f64s("qd", n)?;
    let qd_out_rad_s = r.f64s("qd_out", n)?;
    let mut counters = [0u32; ArmCounters::COUNT];
    for c in counters.iter_mut() {
        *c = r.u32()?;
    }
    let status = ArmStatus {
        enabled: flags & FLAG_ENABLED != 0,
        homed: flags & FLAG_HOMED != 0,
        fault,
        estop: flags & FLAG_ESTOP != 0,
        command_active: flags & FLAG_COMMAND_ACTIVE != 0,
        soft_limited: flags & FLAG_SOFT_LIMITED != 0,
        connected: flags & FLAG_CONNECTED != 0,
    };
    Ok(StateMsg {
        sequence,
        arm_time_ns,
        period_us,
        status,
        request_id,
        request_result,
        last_command_latency_us: (latency != NO_LATENCY).then_some(latency),
        last_command_sequence,
        q_rad,
        qd_rad_s,
        qd_out_rad_s,
        counters: ArmCounters::from_array(&counters),
    })
}

fn decode_command(r: &mut Reader<'_>, n: usize) -> Result<CommandMsg, ProtocolError> {
    let state_sequence = r.u64()?;
    let validity_us = r.u32()?;
    let mode = r.u32()?;
    if mode != MODE_JOINT_VELOCITY {
        return Err(ProtocolError::Malformed { field: "command mode", value: mode.into() });
    }
    let qd_rad_s = r.f64s("qd", n)?;
    Ok(CommandMsg { state_sequence, validity_us, qd_rad_s })
}

fn decode_request(r: &mut Reader<'_>) -> Result<RequestMsg, ProtocolError> {
    let id = r.u32()?;
    if id == 0 {
        return Err(ProtocolError::Malformed { field: "request id", value: 0 });
    }
    let code = r.u16()?;
    let action = RequestAction::from_code(code).ok_or(ProtocolError::Malformed { field: "request action", value: code.into() })?;
    let reserved = r.u16()?;
    if reserved != 0 {
        return Err(ProtocolError::Malformed { field: "request reserved", value: reserved.into() });
    }
    Ok(RequestMsg { id, action })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(n: usize) -> StateMsg {
        StateMsg {
            sequence: 42,
            arm_time_ns: 123_456_789,
            period_us: 2000,
            status: ArmStatus {
                enabled: true,
                homed: true,
                fault: Some(FaultCode::Watchdog),
                estop: false,
                command_active: false,
                soft_limited: true,
                connected: true,
            },
            request_id: 7,
            request_result: RequestResult::RefusedEStop,
            last_command_latency_us: Some(85),
            last_command_sequence: 41,
            q_rad: (0..n).map(|i| i as f64 * 0.1 - 0.2).collect(),
            qd_rad_s: (0..n).map(|i| -(i as f64) * 0.01).collect(),
            qd_out_rad_s: (0..n).map(|i| i as f64 * 0.02).collect(),
            counters: ArmCounters { states_sent: 42, bad_checksum: 3, requests_refused: 1, ..Default::default() },
        }
    }

    fn command(n: usize) -> CommandMsg {
        CommandMsg { state_sequence: 42, validity_us: 20_000, qd_rad_s: (0..n).map(|i| 0.1 * i as f64 - 0.25).collect() }
    }

    #[test]
    fn every_message_round_trips_at_its_documented_length() {
        for n in [1, 6, MAX_JOINTS] {
            let s = Message::State(state(n));
            let b = encode(&s).unwrap();
            assert_eq!(b.len(), state_len(n));
            assert_eq!(decode(&b).unwrap(), s);
            let c = Message::Command(command(n));
            let b = encode(&c).unwrap();
            assert_eq!(b.len(), command_len(n));
            assert_eq!(decode(&b).unwrap(), c);
        }
        assert_eq!(state_len(6), 304);
        assert_eq!(command_len(6), 80);
        for action in [
            RequestAction::Connect,
            RequestAction::Disconnect,
            RequestAction::Enable,
            RequestAction::Disable,
            RequestAction::Home,
            RequestAction::Reset,
        ] {
            let r = Message::Request(RequestMsg { id: 9, action });
            let b = encode(&r).unwrap();
            assert_eq!(b.len(), REQUEST_LEN);
            assert_eq!(decode(&b).unwrap(), r);
        }
    }

    #[test]
    fn layout_matches_the_documented_offsets() {
        let b = encode(&Message::Command(command(6))).unwrap();
        assert_eq!(&b[0..4], b"MSRV");
        assert_eq!(u16::from_le_bytes([b[4], b[5]]), 1);
        assert_eq!(b[6], 2);
        assert_eq!(b[7], 6);
        assert_eq!(u16::from_le_bytes([b[8], b[9]]) as usize, b.len());
        assert_eq!(u64::from_le_bytes(b[12..20].try_into().unwrap()), 42);
        assert_eq!(u32::from_le_bytes(b[20..24].try_into().unwrap()), 20_000);
        assert_eq!(u32::from_le_bytes(b[24..28].try_into().unwrap()), 1);
        assert_eq!(f64::from_le_bytes(b[28..36].try_into().unwrap()), -0.25);
        assert_eq!(u32::from_le_bytes(b[76..80].try_into().unwrap()), crc32(&b[..76]));
        let s = encode(&Message::State(state(6))).unwrap();
        assert_eq!(u32::from_le_bytes(s[32..36].try_into().unwrap()), 0b110_0111);
        assert_eq!(u16::from_le_bytes([s[36], s[37]]), 1);
        assert_eq!(u32::from_le_bytes(s[44..48].try_into().unwrap()), 85);
        assert_eq!(f64::from_le_bytes(s[56..64].try_into().unwrap()), -0.2);
        // counters start at 56 + 24 n: states_sent first.
        assert_eq!(u32::from_le_bytes(s[200..204].try_into().unwrap()), 42);
    }

    #[test]
    fn decode_reports_each_defect_by_kind() {
        let good = encode(&Message::Command(command(6))).unwrap();
        assert!(matches!(decode(&good[..10]), Err(ProtocolError::Truncated { len: 10, need: 16 })));
        assert!(matches!(decode(&good[..good.len() - 1]), Err(ProtocolError::Truncated { need: 80, .. })));
        let mut b = good.clone();
        b[0] = b'X';
        assert!(matches!(decode(&b), Err(ProtocolError::BadMagic { .. })));
        let mut b = good.clone();
        b[4] = 2;
        seal(&mut b);
        assert_eq!(decode(&b), Err(ProtocolError::UnsupportedVersion { found: 2 }));
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(decode(&b), Err(ProtocolError::BadLength { declared: 80, actual: 81, .. })));
        let mut b = good.clone();
        b[30] ^= 0x40;
        assert!(matches!(decode(&b), Err(ProtocolError::BadChecksum { .. })));
        let mut b = good.clone();
        b[28..36].copy_from_slice(&f64::NAN.to_le_bytes());
        seal(&mut b);
        assert_eq!(decode(&b), Err(ProtocolError::NonFinite { field: "qd", index: 0 }));
        let mut b = good.clone();
        b[36..44].copy_from_slice(&f64::NEG_INFINITY.to_le_bytes());
        seal(&mut b);
        assert_eq!(decode(&b), Err(ProtocolError::NonFinite { field: "qd", index: 1 }));
        let mut b = good.clone();
        b[24] = 2;
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::Malformed { field: "command mode", .. })));
        let mut b = good.clone();
        b[6] = 9;
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::Malformed { field: "message type", .. })));
        let mut b = good.clone();
        b[7] = 5; // 5 joints in a 6-joint-sized datagram
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::BadLength { expected: 72, .. })));
        let mut b = good;
        b[7] = 0;
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::Malformed { field: "joint count", .. })));
    }

    #[test]
    fn state_flags_must_agree_with_the_fault_code() {
        let mut b = encode(&Message::State(state(6))).unwrap();
        b[36] = 0; // fault code none, fault bit set
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::Malformed { field: "fault flag vs code", .. })));
        let mut b = encode(&Message::State(state(6))).unwrap();
        b[33] = 0x80; // unknown flag bit 15
        seal(&mut b);
        assert!(matches!(decode(&b), Err(ProtocolError::Malformed { field: "status flags", .. })));
    }

    #[test]
    fn encode_refuses_what_decode_would_reject() {
        let mut c = command(6);
        c.qd_rad_s[3] = f64::NAN;
        assert_eq!(encode(&Message::Command(c)), Err(EncodeError::NonFinite { field: "qd", index: 3 }));
        assert_eq!(encode(&Message::Command(command(0))), Err(EncodeError::JointCount { n: 0 }));
        assert_eq!(encode(&Message::Command(command(17))), Err(EncodeError::JointCount { n: 17 }));
        assert_eq!(encode(&Message::Request(RequestMsg { id: 0, action: RequestAction::Enable })), Err(EncodeError::ZeroRequestId));
        let mut s = state(6);
        s.qd_out_rad_s.pop();
        assert!(matches!(encode(&Message::State(s)), Err(EncodeError::Mismatch { field: "qd_out", .. })));
    }

    /// Every prefix and every single-byte corruption of valid messages decodes to
    /// an error or to a message, never a panic; a corruption that leaves the CRC
    /// valid is impossible for single-byte flips (CRC-32 detects all of them).
    #[test]
    fn no_prefix_or_byte_flip_panics_or_passes() {
        let msgs = [
            encode(&Message::State(state(6))).unwrap(),
            encode(&Message::Command(command(6))).unwrap(),
            encode(&Message::Request(RequestMsg { id: 3, action: RequestAction::Home })).unwrap(),
        ];
        for m in &msgs {
            for cut in 0..m.len() {
                assert!(decode(&m[..cut]).is_err());
            }
            for i in 0..m.len() {
                for bit in 0..8 {
                    let mut b = m.clone();
                    b[i] ^= 1 << bit;
                    assert!(decode(&b).is_err(), "flip of byte {i} bit {bit} passed");
                }
            }
        }
    }
}
