//! The arm wire protocol: fixed-size, versioned, little-endian UDP datagrams;
//! encoding and decoding are pure functions, and decoding never panics on any
//! input: it returns a typed [`ProtocolError`] that the arm counts under one kind.
//!
//! The specification below is `docs/reference/protocol.md`, the one copy of it.
//!
#![doc = include_str!("../../../docs/reference/protocol.md")]

use crate::key::ArmKey;
pub use crate::key::NONCE_LEN;
use crate::{ArmCounters, ArmStatus, FaultCode};
use hmac::{Hmac, Mac};
use sha2::Sha256;
use thiserror::Error;

/// `MSRV`.
pub const MAGIC: [u8; 4] = *b"MSRV";
/// The protocol version this build speaks.
pub const VERSION: u16 = 2;
/// Header size in bytes.
pub const HEADER_LEN: usize = 28;
/// Trailer (the MAC: HMAC-SHA256 truncated to its first 16 bytes) size in bytes.
pub const MAC_LEN: usize = 16;
/// The most joints a message carries.
pub const MAX_JOINTS: usize = 16;
/// A buffer this large holds any version-2 message.
pub const MAX_MESSAGE_LEN: usize = state_len(MAX_JOINTS);

const TYPE_STATE: u8 = 1;
const TYPE_COMMAND: u8 = 2;
const TYPE_REQUEST: u8 = 3;
const TYPE_HELLO: u8 = 4;
const TYPE_CHALLENGE: u8 = 5;
const MODE_JOINT_VELOCITY: u32 = 1;
const NO_LATENCY: u32 = u32::MAX;

const FLAG_ENABLED: u32 = 1 << 0;
const FLAG_HOMED: u32 = 1 << 1;
const FLAG_FAULT: u32 = 1 << 2;
const FLAG_ESTOP: u32 = 1 << 3;
const FLAG_COMMAND_ACTIVE: u32 = 1 << 4;
const FLAG_SOFT_LIMITED: u32 = 1 << 5;
const FLAG_CONNECTED: u32 = 1 << 6;
const FLAG_UNKEYED: u32 = 1 << 7;
const FLAG_INSECURE: u32 = 1 << 8;
const FLAGS_KNOWN: u32 = (1 << 9) - 1;

/// The label of the session-key derivation.
const SESSION_LABEL: &[u8] = b"MSRV v2 session key";

/// Length of a state message for `n` joints.
pub const fn state_len(n: usize) -> usize {
    HEADER_LEN + 44 + 24 * n + 4 * ArmCounters::COUNT + MAC_LEN
}

/// Length of a command message for `n` joints.
pub const fn command_len(n: usize) -> usize {
    HEADER_LEN + 16 + 8 * n + MAC_LEN
}

/// Length of a request message.
pub const REQUEST_LEN: usize = HEADER_LEN + 8 + MAC_LEN;
/// Length of a hello message.
pub const HELLO_LEN: usize = HEADER_LEN + NONCE_LEN + MAC_LEN;
/// Length of a challenge message.
pub const CHALLENGE_LEN: usize = HEADER_LEN + 2 * NONCE_LEN + MAC_LEN;

/// The MAC key of a datagram: the handshake key (the pre-shared key itself)
/// for hello and challenge messages, a session key for everything else. Holds
/// HMAC-SHA256's keyed state, so each MAC costs two compressions fewer. Its
/// `Debug` form does not print it.
#[derive(Clone)]
pub struct MacKey {
    mac: Hmac<Sha256>,
}

impl MacKey {
    /// The key of the handshake: `K`, the pre-shared key.
    pub fn handshake(key: &ArmKey) -> Self {
        MacKey::from_bytes(key.bytes())
    }

    /// The key of one session:
    /// `K_s = HMAC-SHA256(K, "MSRV v2 session key" || session (u64 LE) || N_arm || N_controller)`.
    /// A fresh arm nonce per connect makes every session's key new, so a datagram
    /// recorded in one session fails the MAC in every other.
    pub fn session(key: &ArmKey, session: u64, arm_nonce: &[u8; NONCE_LEN], controller_nonce: &[u8; NONCE_LEN]) -> Self {
        let mut h = MacKey::handshake(key).mac;
        h.update(SESSION_LABEL);
        h.update(&session.to_le_bytes());
        h.update(arm_nonce);
        h.update(controller_nonce);
        let k: [u8; 32] = h.finalize().into_bytes().into();
        MacKey::from_bytes(&k)
    }

    fn from_bytes(k: &[u8; 32]) -> Self {
        // HMAC takes a key of any length: this cannot fail.
        MacKey { mac: <Hmac<Sha256> as Mac>::new_from_slice(k).unwrap_or_else(|_| unreachable!("HMAC accepts any key length")) }
    }

    /// `HMAC-SHA256(key, bytes)`, its first [`MAC_LEN`] bytes.
    pub fn tag(&self, bytes: &[u8]) -> [u8; MAC_LEN] {
        let mut h = self.mac.clone();
        h.update(bytes);
        let full = h.finalize().into_bytes();
        let mut t = [0u8; MAC_LEN];
        t.copy_from_slice(&full[..MAC_LEN]);
        t
    }

    /// Whether `tag` is the MAC of `bytes`, compared in constant time.
    pub fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut h = self.mac.clone();
        h.update(bytes);
        tag.len() == MAC_LEN && h.verify_truncated_left(tag).is_ok()
    }
}

impl std::fmt::Debug for MacKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("MacKey(..)")
    }
}

/// What a controller asks of the arm besides motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RequestAction {
    /// Open the session that the handshake prepared: the arm streams its state
    /// to the sender from now on.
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
    /// Whether the arm has a key (flags bits 7 and 8).
    pub link: LinkFlags,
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

/// The controller's opening of a handshake: its fresh nonce. MACed with the
/// pre-shared key, so an arm answers only controllers that hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloMsg {
    pub controller_nonce: [u8; NONCE_LEN],
}

/// The arm's answer to a hello: the controller's nonce echoed (which makes the
/// answer fresh for the controller) and the arm's own fresh nonce; the
/// envelope's session is the new session's id. MACed with the pre-shared key,
/// so a controller talks only to an arm that holds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChallengeMsg {
    pub controller_nonce: [u8; NONCE_LEN],
    pub arm_nonce: [u8; NONCE_LEN],
}

/// Any message of the protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    State(StateMsg),
    Command(CommandMsg),
    Request(RequestMsg),
    Hello(HelloMsg),
    Challenge(ChallengeMsg),
}

/// The type of a message, as its header gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    State,
    Command,
    Request,
    Hello,
    Challenge,
}

impl Kind {
    const fn code(self) -> u8 {
        match self {
            Kind::State => TYPE_STATE,
            Kind::Command => TYPE_COMMAND,
            Kind::Request => TYPE_REQUEST,
            Kind::Hello => TYPE_HELLO,
            Kind::Challenge => TYPE_CHALLENGE,
        }
    }
}

impl Message {
    pub fn kind(&self) -> Kind {
        match self {
            Message::State(_) => Kind::State,
            Message::Command(_) => Kind::Command,
            Message::Request(_) => Kind::Request,
            Message::Hello(_) => Kind::Hello,
            Message::Challenge(_) => Kind::Challenge,
        }
    }
}

/// A message with its place in a session: the session's id (0 in a hello)
/// and the sender's counter, which goes up by at least 1 with every datagram
/// it sends, so the receiver rejects a repeated or older one.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    pub session: u64,
    pub counter: u64,
    pub message: Message,
}

/// A datagram's header, read before its MAC is checked so that the receiver
/// can choose the key. Nothing in it is authenticated until [`decode`] says so.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub kind: Kind,
    /// The joint count `n`.
    pub joints: usize,
    pub session: u64,
    pub counter: u64,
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
    /// The MAC does not match: a forged or corrupted datagram, one of another
    /// session, or a sender holding another key.
    #[error("bad MAC: forged, corrupted, of another session, or sent with another key")]
    BadMac,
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
    #[error("a hello's session field must be zero, and every other message's non-zero")]
    Session,
}

/// Writes the MAC of `buf[..len - 16]` under `key` into its last 16 bytes. For
/// encoders and for tests that patch a valid message (e.g. to plant a NaN
/// behind a good MAC). Does nothing on a buffer shorter than the MAC.
pub fn seal(buf: &mut [u8], key: &MacKey) {
    let Some(body) = buf.len().checked_sub(MAC_LEN) else { return };
    let tag = key.tag(&buf[..body]);
    buf[body..].copy_from_slice(&tag);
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

fn header(out: &mut Vec<u8>, kind: Kind, n: usize, len: usize, session: u64, counter: u64) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(kind.code());
    out.push(n as u8);
    out.extend_from_slice(&(len as u16).to_le_bytes());
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(&session.to_le_bytes());
    out.extend_from_slice(&counter.to_le_bytes());
}

fn put_f64s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// The state's status flags: the arm's [`ArmStatus`] and the link's keying.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkFlags {
    /// The arm has no key: its MACs are under the public all-zero key.
    pub unkeyed: bool,
    /// The arm has no key and takes datagrams from beyond loopback (`--insecure`).
    pub insecure: bool,
}

fn status_flags(s: &ArmStatus, link: LinkFlags) -> u32 {
    let mut f = 0;
    for (on, bit) in [
        (s.enabled, FLAG_ENABLED),
        (s.homed, FLAG_HOMED),
        (s.fault.is_some(), FLAG_FAULT),
        (s.estop, FLAG_ESTOP),
        (s.command_active, FLAG_COMMAND_ACTIVE),
        (s.soft_limited, FLAG_SOFT_LIMITED),
        (s.connected, FLAG_CONNECTED),
        (link.unkeyed, FLAG_UNKEYED),
        (link.insecure, FLAG_INSECURE),
    ] {
        if on {
            f |= bit;
        }
    }
    f
}

/// Encodes a message into `out` (cleared first), sealed with `key`.
pub fn encode_into(env: &Envelope, key: &MacKey, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let (session, counter) = (env.session, env.counter);
    if (env.message.kind() == Kind::Hello) != (session == 0) {
        return Err(EncodeError::Session);
    }
    match &env.message {
        Message::State(m) => {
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
            header(out, Kind::State, n, state_len(n), session, counter);
            out.extend_from_slice(&m.sequence.to_le_bytes());
            out.extend_from_slice(&m.arm_time_ns.to_le_bytes());
            out.extend_from_slice(&m.period_us.to_le_bytes());
            out.extend_from_slice(&status_flags(&m.status, m.link).to_le_bytes());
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
        }
        Message::Command(m) => {
            let n = m.qd_rad_s.len();
            check_n(n)?;
            check_finite("qd", &m.qd_rad_s)?;
            header(out, Kind::Command, n, command_len(n), session, counter);
            out.extend_from_slice(&m.state_sequence.to_le_bytes());
            out.extend_from_slice(&m.validity_us.to_le_bytes());
            out.extend_from_slice(&MODE_JOINT_VELOCITY.to_le_bytes());
            put_f64s(out, &m.qd_rad_s);
        }
        Message::Request(m) => {
            if m.id == 0 {
                return Err(EncodeError::ZeroRequestId);
            }
            header(out, Kind::Request, 0, REQUEST_LEN, session, counter);
            out.extend_from_slice(&m.id.to_le_bytes());
            out.extend_from_slice(&m.action.code().to_le_bytes());
            out.extend_from_slice(&[0, 0]);
        }
        Message::Hello(m) => {
            header(out, Kind::Hello, 0, HELLO_LEN, session, counter);
            out.extend_from_slice(&m.controller_nonce);
        }
        Message::Challenge(m) => {
            header(out, Kind::Challenge, 0, CHALLENGE_LEN, session, counter);
            out.extend_from_slice(&m.controller_nonce);
            out.extend_from_slice(&m.arm_nonce);
        }
    }
    out.extend_from_slice(&[0; MAC_LEN]);
    seal(out, key);
    debug_assert_eq!(u16::from_le_bytes([out[8], out[9]]) as usize, out.len());
    Ok(())
}

/// Encodes a message into a new buffer, sealed with `key`.
pub fn encode(env: &Envelope, key: &MacKey) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::with_capacity(MAX_MESSAGE_LEN);
    encode_into(env, key, &mut out)?;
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

/// Reads a datagram's header and checks its structure (steps 1 to 6 of the
/// module doc's order), without the MAC. Never panics.
pub fn peek(buf: &[u8]) -> Result<Header, ProtocolError> {
    let len = buf.len();
    let min = HEADER_LEN + MAC_LEN;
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
    let (kind, expected) = match ty {
        TYPE_STATE | TYPE_COMMAND if n == 0 || n > MAX_JOINTS => {
            return Err(ProtocolError::Malformed { field: "joint count", value: n as u64 });
        }
        TYPE_STATE => (Kind::State, state_len(n)),
        TYPE_COMMAND => (Kind::Command, command_len(n)),
        TYPE_REQUEST | TYPE_HELLO | TYPE_CHALLENGE if n != 0 => {
            return Err(ProtocolError::Malformed { field: "joint count", value: n as u64 });
        }
        TYPE_REQUEST => (Kind::Request, REQUEST_LEN),
        TYPE_HELLO => (Kind::Hello, HELLO_LEN),
        TYPE_CHALLENGE => (Kind::Challenge, CHALLENGE_LEN),
        other => return Err(ProtocolError::Malformed { field: "message type", value: other.into() }),
    };
    if declared != expected {
        return Err(ProtocolError::BadLength { declared, actual: len, expected });
    }
    let _reserved = r.u16()?;
    let session = r.u64()?;
    let counter = r.u64()?;
    Ok(Header { kind, joints: n, session, counter })
}

/// Decodes one datagram sealed with `key`. Never panics; see the module doc
/// for the order of checks. Nothing of a datagram whose MAC fails is read
/// beyond its header.
pub fn decode(buf: &[u8], key: &MacKey) -> Result<Envelope, ProtocolError> {
    let h = peek(buf)?;
    let body = buf.len() - MAC_LEN;
    if !key.verify(&buf[..body], &buf[body..]) {
        return Err(ProtocolError::BadMac);
    }
    let mut r = Reader { buf, pos: 10 };
    let reserved = r.u16()?;
    if reserved != 0 {
        return Err(ProtocolError::Malformed { field: "header reserved", value: reserved.into() });
    }
    if (h.kind == Kind::Hello) != (h.session == 0) {
        return Err(ProtocolError::Malformed { field: "session", value: h.session });
    }
    r.pos = HEADER_LEN;
    let message = match h.kind {
        Kind::State => decode_state(&mut r, h.joints).map(Message::State)?,
        Kind::Command => decode_command(&mut r, h.joints).map(Message::Command)?,
        Kind::Request => decode_request(&mut r).map(Message::Request)?,
        Kind::Hello => Message::Hello(HelloMsg { controller_nonce: r.bytes()? }),
        Kind::Challenge => Message::Challenge(ChallengeMsg { controller_nonce: r.bytes()?, arm_nonce: r.bytes()? }),
    };
    Ok(Envelope { session: h.session, counter: h.counter, message })
}

fn decode_state(r: &mut Reader<'_>, n: usize) -> Result<StateMsg, ProtocolError> {
    let sequence = r.u64()?;
    let arm_time_ns = r.u64()?;
    let period_us = r.u32()?;
    let flags = r.u32()?;
    if flags & !FLAGS_KNOWN != 0 {
        return Err(ProtocolError::Malformed { field: "status flags", value: flags.into() });
    }
    if flags & FLAG_INSECURE != 0 && flags & FLAG_UNKEYED == 0 {
        return Err(ProtocolError::Malformed { field: "insecure flag without unkeyed", value: flags.into() });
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
        link: LinkFlags { unkeyed: flags & FLAG_UNKEYED != 0, insecure: flags & FLAG_INSECURE != 0 },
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

/// Why a datagram was refused by a [`SessionLink`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LinkError {
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    #[error("a datagram of session {found:#x}, not of the open session {expected:#x}")]
    WrongSession { expected: u64, found: u64 },
    #[error("counter {counter} is not above the last accepted {last}: a replayed, duplicated or reordered datagram")]
    Replayed { counter: u64, last: u64 },
}

/// One end of an open session, without I/O: seals what it sends with the
/// session's key and its own counter, and opens what it receives, refusing
/// another session's datagrams and any counter not above the last accepted.
/// The arm server keeps the same rules; [`Handshake`] makes one.
#[derive(Debug, Clone)]
pub struct SessionLink {
    session: u64,
    key: MacKey,
    tx_counter: u64,
    rx_counter: u64,
}

impl SessionLink {
    /// A session `session` under `key`, having accepted the peer's counter `rx_counter`.
    pub fn new(session: u64, key: MacKey, rx_counter: u64) -> Self {
        SessionLink { session, key, tx_counter: 0, rx_counter }
    }

    /// The session's id.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// The session's MAC key (to [`seal`] a datagram by hand, as a test does).
    pub fn key(&self) -> &MacKey {
        &self.key
    }

    /// Seals `message` into `out` with the next counter.
    pub fn seal_into(&mut self, message: Message, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        self.tx_counter += 1;
        encode_into(&Envelope { session: self.session, counter: self.tx_counter, message }, &self.key, out)
    }

    /// Seals `message` into a new buffer with the next counter.
    pub fn seal(&mut self, message: Message) -> Result<Vec<u8>, EncodeError> {
        let mut out = Vec::with_capacity(MAX_MESSAGE_LEN);
        self.seal_into(message, &mut out)?;
        Ok(out)
    }

    /// Opens a datagram of the link's session: its MAC, then its counter (which it
    /// then records).
    pub fn open(&mut self, bytes: &[u8]) -> Result<Message, LinkError> {
        let h = peek(bytes)?;
        if h.session != self.session {
            return Err(LinkError::WrongSession { expected: self.session, found: h.session });
        }
        let env = decode(bytes, &self.key)?;
        if env.counter <= self.rx_counter {
            return Err(LinkError::Replayed { counter: env.counter, last: self.rx_counter });
        }
        self.rx_counter = env.counter;
        Ok(env.message)
    }
}

/// Why a handshake failed.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum HandshakeError {
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    #[error("not a challenge")]
    NotAChallenge,
    #[error("a challenge to another hello (a replay, or another controller's)")]
    Stale,
}

/// The controller's side of the handshake, without I/O: send [`Handshake::hello`],
/// give the arm's answer to [`Handshake::accept`], and the session is open
/// (the arm then expects a connect request in it).
#[derive(Debug, Clone)]
pub struct Handshake {
    key: ArmKey,
    handshake_key: MacKey,
    nonce: [u8; NONCE_LEN],
}

impl Handshake {
    /// A handshake with a fresh nonce.
    pub fn new(key: &ArmKey) -> Result<Self, crate::key::KeyError> {
        Ok(Handshake { key: key.clone(), handshake_key: MacKey::handshake(key), nonce: crate::key::nonce()? })
    }

    /// The hello datagram (the same bytes every time: resend it as it is).
    pub fn hello(&self) -> Vec<u8> {
        let env = Envelope { session: 0, counter: 0, message: Message::Hello(HelloMsg { controller_nonce: self.nonce }) };
        encode(&env, &self.handshake_key).unwrap_or_else(|_| unreachable!("a hello always encodes"))
    }

    /// Checks the arm's challenge (its MAC under the pre-shared key, our nonce
    /// echoed) and derives the session.
    pub fn accept(&self, bytes: &[u8]) -> Result<SessionLink, HandshakeError> {
        if peek(bytes)?.kind != Kind::Challenge {
            return Err(HandshakeError::NotAChallenge);
        }
        let env = decode(bytes, &self.handshake_key)?;
        let Message::Challenge(c) = env.message else { return Err(HandshakeError::NotAChallenge) };
        if c.controller_nonce != self.nonce {
            return Err(HandshakeError::Stale);
        }
        Ok(SessionLink::new(env.session, MacKey::session(&self.key, env.session, &c.arm_nonce, &c.controller_nonce), env.counter))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> ArmKey {
        ArmKey::from_bytes(*b"0123456789abcdef0123456789abcdef")
    }

    fn skey() -> MacKey {
        MacKey::session(&key(), 77, &[1; NONCE_LEN], &[2; NONCE_LEN])
    }

    fn env(message: Message) -> Envelope {
        let session = if message.kind() == Kind::Hello { 0 } else { 77 };
        Envelope { session, counter: 5, message }
    }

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
            link: LinkFlags { unkeyed: true, insecure: false },
            request_id: 7,
            request_result: RequestResult::RefusedEStop,
            last_command_latency_us: Some(85),
            last_command_sequence: 41,
            q_rad: (0..n).map(|i| i as f64 * 0.1 - 0.2).collect(),
            qd_rad_s: (0..n).map(|i| -(i as f64) * 0.01).collect(),
            qd_out_rad_s: (0..n).map(|i| i as f64 * 0.02).collect(),
            counters: ArmCounters { states_sent: 42, bad_mac: 3, requests_refused: 1, ..Default::default() },
        }
    }

    fn command(n: usize) -> CommandMsg {
        CommandMsg { state_sequence: 42, validity_us: 20_000, qd_rad_s: (0..n).map(|i| 0.1 * i as f64 - 0.25).collect() }
    }

    fn handshakes() -> [Message; 2] {
        [
            Message::Hello(HelloMsg { controller_nonce: [9; NONCE_LEN] }),
            Message::Challenge(ChallengeMsg { controller_nonce: [9; NONCE_LEN], arm_nonce: [4; NONCE_LEN] }),
        ]
    }

    #[test]
    fn every_message_round_trips_at_its_documented_length() {
        let k = skey();
        for n in [1, 6, MAX_JOINTS] {
            let s = env(Message::State(state(n)));
            let b = encode(&s, &k).unwrap();
            assert_eq!(b.len(), state_len(n));
            assert_eq!(decode(&b, &k).unwrap(), s);
            let c = env(Message::Command(command(n)));
            let b = encode(&c, &k).unwrap();
            assert_eq!(b.len(), command_len(n));
            assert_eq!(decode(&b, &k).unwrap(), c);
        }
        assert_eq!(state_len(6), 348);
        assert_eq!(command_len(6), 108);
        assert_eq!((REQUEST_LEN, HELLO_LEN, CHALLENGE_LEN), (52, 60, 76));
        for action in [
            RequestAction::Connect,
            RequestAction::Disconnect,
            RequestAction::Enable,
            RequestAction::Disable,
            RequestAction::Home,
            RequestAction::Reset,
        ] {
            let r = env(Message::Request(RequestMsg { id: 9, action }));
            let b = encode(&r, &k).unwrap();
            assert_eq!(b.len(), REQUEST_LEN);
            assert_eq!(decode(&b, &k).unwrap(), r);
        }
        let hk = MacKey::handshake(&key());
        for m in handshakes() {
            let e = env(m);
            let b = encode(&e, &hk).unwrap();
            assert_eq!(decode(&b, &hk).unwrap(), e);
            assert_eq!(peek(&b).unwrap().kind, e.message.kind());
        }
    }

    #[test]
    fn layout_matches_the_documented_offsets() {
        let k = skey();
        let b = encode(&env(Message::Command(command(6))), &k).unwrap();
        assert_eq!(&b[0..4], b"MSRV");
        assert_eq!(u16::from_le_bytes([b[4], b[5]]), 2);
        assert_eq!(b[6], 2);
        assert_eq!(b[7], 6);
        assert_eq!(u16::from_le_bytes([b[8], b[9]]) as usize, b.len());
        assert_eq!(u64::from_le_bytes(b[12..20].try_into().unwrap()), 77);
        assert_eq!(u64::from_le_bytes(b[20..28].try_into().unwrap()), 5);
        assert_eq!(u64::from_le_bytes(b[28..36].try_into().unwrap()), 42);
        assert_eq!(u32::from_le_bytes(b[36..40].try_into().unwrap()), 20_000);
        assert_eq!(u32::from_le_bytes(b[40..44].try_into().unwrap()), 1);
        assert_eq!(f64::from_le_bytes(b[44..52].try_into().unwrap()), -0.25);
        assert_eq!(b[92..108], k.tag(&b[..92]));
        let s = encode(&env(Message::State(state(6))), &k).unwrap();
        assert_eq!(u32::from_le_bytes(s[48..52].try_into().unwrap()), 0b1110_0111);
        assert_eq!(u16::from_le_bytes([s[52], s[53]]), 1);
        assert_eq!(u32::from_le_bytes(s[60..64].try_into().unwrap()), 85);
        assert_eq!(f64::from_le_bytes(s[72..80].try_into().unwrap()), -0.2);
        // counters start at 72 + 24 n: states_sent first.
        assert_eq!(u32::from_le_bytes(s[216..220].try_into().unwrap()), 42);
    }

    #[test]
    fn the_mac_binds_the_key_the_session_and_both_nonces() {
        let b = encode(&env(Message::Command(command(6))), &skey()).unwrap();
        assert!(decode(&b, &skey()).is_ok());
        let other_key = ArmKey::from_bytes([7; 32]);
        for wrong in [
            MacKey::session(&other_key, 77, &[1; NONCE_LEN], &[2; NONCE_LEN]),
            MacKey::session(&key(), 78, &[1; NONCE_LEN], &[2; NONCE_LEN]),
            MacKey::session(&key(), 77, &[3; NONCE_LEN], &[2; NONCE_LEN]),
            MacKey::session(&key(), 77, &[1; NONCE_LEN], &[3; NONCE_LEN]),
            MacKey::handshake(&key()),
            MacKey::handshake(&ArmKey::UNKEYED),
        ] {
            assert_eq!(decode(&b, &wrong), Err(ProtocolError::BadMac));
        }
        // The session id and counter are covered by the MAC.
        for at in [12, 20] {
            let mut c = b.clone();
            c[at] ^= 1;
            assert_eq!(decode(&c, &skey()), Err(ProtocolError::BadMac));
        }
    }

    #[test]
    fn decode_reports_each_defect_by_kind() {
        let k = skey();
        let good = encode(&env(Message::Command(command(6))), &k).unwrap();
        let n = good.len();
        assert!(matches!(decode(&good[..10], &k), Err(ProtocolError::Truncated { len: 10, need: 44 })));
        assert!(matches!(decode(&good[..n - 1], &k), Err(ProtocolError::Truncated { need: 108, .. })));
        let mut b = good.clone();
        b[0] = b'X';
        assert!(matches!(decode(&b, &k), Err(ProtocolError::BadMagic { .. })));
        let mut b = good.clone();
        b[4] = 3;
        seal(&mut b, &k);
        assert_eq!(decode(&b, &k), Err(ProtocolError::UnsupportedVersion { found: 3 }));
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::BadLength { declared: 108, actual: 109, .. })));
        let mut b = good.clone();
        b[46] ^= 0x40;
        assert_eq!(decode(&b, &k), Err(ProtocolError::BadMac));
        let mut b = good.clone();
        b[44..52].copy_from_slice(&f64::NAN.to_le_bytes());
        seal(&mut b, &k);
        assert_eq!(decode(&b, &k), Err(ProtocolError::NonFinite { field: "qd", index: 0 }));
        let mut b = good.clone();
        b[52..60].copy_from_slice(&f64::NEG_INFINITY.to_le_bytes());
        seal(&mut b, &k);
        assert_eq!(decode(&b, &k), Err(ProtocolError::NonFinite { field: "qd", index: 1 }));
        let mut b = good.clone();
        b[40] = 2;
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "command mode", .. })));
        let mut b = good.clone();
        b[6] = 9;
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "message type", .. })));
        let mut b = good.clone();
        b[7] = 5; // 5 joints in a 6-joint-sized datagram
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::BadLength { expected: 100, .. })));
        let mut b = good.clone();
        b[7] = 0;
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "joint count", .. })));
        let mut b = good.clone();
        b[10] = 1;
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "header reserved", .. })));
        let mut b = good;
        b[12..20].copy_from_slice(&0u64.to_le_bytes());
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "session", .. })));
    }

    #[test]
    fn state_flags_must_agree_with_the_fault_code_and_each_other() {
        let k = skey();
        let mut b = encode(&env(Message::State(state(6))), &k).unwrap();
        b[52] = 0; // fault code none, fault bit set
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "fault flag vs code", .. })));
        let mut b = encode(&env(Message::State(state(6))), &k).unwrap();
        b[49] |= 0x80; // unknown flag bit 15
        seal(&mut b, &k);
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "status flags", .. })));
        let mut s = state(6);
        s.link = LinkFlags { unkeyed: false, insecure: true };
        let b = encode(&env(Message::State(s)), &k).unwrap();
        assert!(matches!(decode(&b, &k), Err(ProtocolError::Malformed { field: "insecure flag without unkeyed", .. })));
    }

    #[test]
    fn encode_refuses_what_decode_would_reject() {
        let k = skey();
        let mut c = command(6);
        c.qd_rad_s[3] = f64::NAN;
        assert_eq!(encode(&env(Message::Command(c)), &k), Err(EncodeError::NonFinite { field: "qd", index: 3 }));
        assert_eq!(encode(&env(Message::Command(command(0))), &k), Err(EncodeError::JointCount { n: 0 }));
        assert_eq!(encode(&env(Message::Command(command(17))), &k), Err(EncodeError::JointCount { n: 17 }));
        assert_eq!(
            encode(&env(Message::Request(RequestMsg { id: 0, action: RequestAction::Enable })), &k),
            Err(EncodeError::ZeroRequestId)
        );
        let mut s = state(6);
        s.qd_out_rad_s.pop();
        assert!(matches!(encode(&env(Message::State(s)), &k), Err(EncodeError::Mismatch { field: "qd_out", .. })));
        let hello = Envelope { session: 3, counter: 1, message: handshakes()[0].clone() };
        assert_eq!(encode(&hello, &k), Err(EncodeError::Session));
        let cmd = Envelope { session: 0, counter: 1, message: Message::Command(command(6)) };
        assert_eq!(encode(&cmd, &k), Err(EncodeError::Session));
    }

    /// Every prefix and every single-bit corruption of valid messages decodes to
    /// an error, never a panic and never a message.
    #[test]
    fn no_prefix_or_bit_flip_panics_or_passes() {
        let (k, hk) = (skey(), MacKey::handshake(&key()));
        let [hello, challenge] = handshakes();
        let msgs = [
            (encode(&env(Message::State(state(6))), &k).unwrap(), &k),
            (encode(&env(Message::Command(command(6))), &k).unwrap(), &k),
            (encode(&env(Message::Request(RequestMsg { id: 3, action: RequestAction::Home })), &k).unwrap(), &k),
            (encode(&env(hello), &hk).unwrap(), &hk),
            (encode(&env(challenge), &hk).unwrap(), &hk),
        ];
        for (m, key) in &msgs {
            for cut in 0..m.len() {
                assert!(decode(&m[..cut], key).is_err());
            }
            for i in 0..m.len() {
                for bit in 0..8 {
                    let mut b = m.clone();
                    b[i] ^= 1 << bit;
                    assert!(decode(&b, key).is_err(), "flip of byte {i} bit {bit} passed");
                }
            }
        }
    }
}
