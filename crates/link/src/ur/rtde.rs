//! UR's Real-Time Data Exchange (RTDE), protocol version 2, both sides of
//! the wire: the packets, their framing, the recipes and their data
//! packages, sans I/O; and [`RtdeClient`], a blocking client over TCP.
//!
//! The wire (UR's RTDE guide): every packet is a header, `size: u16` (the
//! whole packet, header included) and `type: u8` (an ASCII letter), then a
//! payload; every number is big-endian.
//!
//! | type | to the controller | from the controller |
//! |---|---|---|
//! | `V` request protocol version | `u16` version | `u8` accepted |
//! | `v` get URControl version | (none) | `u32` major, minor, bugfix, build |
//! | `M` text message | `u8` len, message, `u8` len, source, `u8` level | the same |
//! | `O` setup outputs | `f64` frequency, names (comma-separated) | `u8` recipe id, types |
//! | `I` setup inputs | names | `u8` recipe id, types |
//! | `S` start | (none) | `u8` accepted |
//! | `P` pause | (none) | `u8` accepted |
//! | `U` data package | `u8` recipe id, the recipe's values | the same |
//!
//! A setup's answer lists one type per name: `BOOL`, `UINT8`, `UINT32`,
//! `UINT64`, `INT32`, `DOUBLE`, `VECTOR3D`, `VECTOR6D`, `VECTOR6INT32`,
//! `VECTOR6UINT32`; or `NOT_FOUND` for a name the controller does not know,
//! `IN_USE` for an input another client already writes. Such a recipe (and a
//! failed one, id 0) cannot be used. [`RecipeError`] names each such field.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use thiserror::Error;

/// The controller's RTDE port.
pub const RTDE_PORT: u16 = 30004;
/// The protocol version this module speaks.
pub const PROTOCOL_VERSION: u16 = 2;
/// The header: `size: u16`, `type: u8`.
pub const HEADER_LEN: usize = 3;
/// The e-Series controller's output rate, Hz (a CB3's is 125).
pub const E_SERIES_HZ: f64 = 500.0;

/// The packet types (their ASCII letters).
pub mod kind {
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    pub const TEXT_MESSAGE: u8 = b'M';
    pub const DATA_PACKAGE: u8 = b'U';
    pub const SETUP_OUTPUTS: u8 = b'O';
    pub const SETUP_INPUTS: u8 = b'I';
    pub const START: u8 = b'S';
    pub const PAUSE: u8 = b'P';
}

/// A text message's level (v2).
pub mod level {
    pub const EXCEPTION: u8 = 0;
    pub const ERROR: u8 = 1;
    pub const WARNING: u8 = 2;
    pub const INFO: u8 = 3;
}

/// Which way a packet goes: the same letter means a request one way and its
/// answer the other.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    ToController,
    FromController,
}

/// One RTDE packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    RequestProtocolVersion {
        version: u16,
    },
    ProtocolVersionAccepted {
        accepted: bool,
    },
    GetControllerVersion,
    ControllerVersion {
        major: u32,
        minor: u32,
        bugfix: u32,
        build: u32,
    },
    Text {
        message: String,
        source: String,
        level: u8,
    },
    SetupOutputs {
        frequency_hz: f64,
        names: Vec<String>,
    },
    SetupInputs {
        names: Vec<String>,
    },
    /// The answer to either setup: the recipe's id (0: refused) and one type per name.
    SetupAnswer {
        setup: u8,
        recipe_id: u8,
        types: Vec<String>,
    },
    Start,
    Pause,
    /// The answer to start or pause.
    Accepted {
        of: u8,
        accepted: bool,
    },
    Data {
        recipe_id: u8,
        payload: Vec<u8>,
    },
}

/// What cannot be decoded.
#[derive(Debug, Error, PartialEq)]
pub enum DecodeError {
    #[error("RTDE packet of {0} bytes: shorter than its header")]
    Short(usize),
    #[error("RTDE packet type {0:?} ({1}) is not one of V, v, M, O, I, S, P, U")]
    UnknownType(char, u8),
    #[error("RTDE packet `{kind}`: {detail}")]
    Malformed { kind: char, detail: String },
}

impl Packet {
    /// The packet's type letter.
    pub fn kind(&self) -> u8 {
        match self {
            Packet::RequestProtocolVersion { .. } | Packet::ProtocolVersionAccepted { .. } => kind::REQUEST_PROTOCOL_VERSION,
            Packet::GetControllerVersion | Packet::ControllerVersion { .. } => kind::GET_URCONTROL_VERSION,
            Packet::Text { .. } => kind::TEXT_MESSAGE,
            Packet::SetupOutputs { .. } => kind::SETUP_OUTPUTS,
            Packet::SetupInputs { .. } => kind::SETUP_INPUTS,
            Packet::SetupAnswer { setup, .. } => *setup,
            Packet::Start => kind::START,
            Packet::Pause => kind::PAUSE,
            Packet::Accepted { of, .. } => *of,
            Packet::Data { .. } => kind::DATA_PACKAGE,
        }
    }

    /// Appends the whole packet, header first, to `out`. A payload longer
    /// than a packet can say (65532 bytes) is cut there; no packet this
    /// module builds comes near it.
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        let start = out.len();
        out.extend_from_slice(&[0, 0, self.kind()]);
        let short = |out: &mut Vec<u8>, s: &str| {
            let b = &s.as_bytes()[..s.len().min(255)];
            out.push(b.len() as u8);
            out.extend_from_slice(b);
        };
        match self {
            Packet::RequestProtocolVersion { version } => out.extend_from_slice(&version.to_be_bytes()),
            Packet::ProtocolVersionAccepted { accepted } | Packet::Accepted { accepted, .. } => out.push(u8::from(*accepted)),
            Packet::GetControllerVersion | Packet::Start | Packet::Pause => {}
            Packet::ControllerVersion { major, minor, bugfix, build } => {
                for v in [major, minor, bugfix, build] {
                    out.extend_from_slice(&v.to_be_bytes());
                }
            }
            Packet::Text { message, source, level } => {
                short(out, message);
                short(out, source);
                out.push(*level);
            }
            Packet::SetupOutputs { frequency_hz, names } => {
                out.extend_from_slice(&frequency_hz.to_be_bytes());
                out.extend_from_slice(names.join(",").as_bytes());
            }
            Packet::SetupInputs { names } => out.extend_from_slice(names.join(",").as_bytes()),
            Packet::SetupAnswer { recipe_id, types, .. } => {
                out.push(*recipe_id);
                out.extend_from_slice(types.join(",").as_bytes());
            }
            Packet::Data { recipe_id, payload } => {
                out.push(*recipe_id);
                out.extend_from_slice(payload);
            }
        }
        let max = usize::from(u16::MAX);
        out.truncate(start + max);
        let size = (out.len() - start) as u16;
        out[start..start + 2].copy_from_slice(&size.to_be_bytes());
    }

    /// The packet as bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.encode_into(&mut out);
        out
    }

    /// Decodes one whole packet (header included), going `dir`.
    pub fn decode(bytes: &[u8], dir: Direction) -> Result<Packet, DecodeError> {
        if bytes.len() < HEADER_LEN {
            return Err(DecodeError::Short(bytes.len()));
        }
        let k = bytes[2];
        let p = &bytes[HEADER_LEN..];
        let bad = |detail: &str| DecodeError::Malformed { kind: k as char, detail: detail.into() };
        let exact = |n: usize| if p.len() == n { Ok(()) } else { Err(bad(&format!("payload of {} bytes, expected {n}", p.len()))) };
        let names = |b: &[u8]| -> Result<Vec<String>, DecodeError> {
            let s = std::str::from_utf8(b).map_err(|_| bad("names are not UTF-8"))?;
            Ok(s.split(',').map(str::trim).filter(|n| !n.is_empty()).map(str::to_string).collect())
        };
        use Direction::*;
        Ok(match (k, dir) {
            (kind::REQUEST_PROTOCOL_VERSION, ToController) => {
                exact(2)?;
                Packet::RequestProtocolVersion { version: u16::from_be_bytes([p[0], p[1]]) }
            }
            (kind::REQUEST_PROTOCOL_VERSION, FromController) => {
                exact(1)?;
                Packet::ProtocolVersionAccepted { accepted: p[0] != 0 }
            }
            (kind::GET_URCONTROL_VERSION, ToController) => {
                exact(0)?;
                Packet::GetControllerVersion
            }
            (kind::GET_URCONTROL_VERSION, FromController) => {
                exact(16)?;
                let u = |i: usize| u32::from_be_bytes([p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]]);
                Packet::ControllerVersion { major: u(0), minor: u(1), bugfix: u(2), build: u(3) }
            }
            (kind::TEXT_MESSAGE, _) => {
                let mut at = 0;
                let mut short = || -> Result<String, DecodeError> {
                    let n = usize::from(*p.get(at).ok_or_else(|| bad("cut short"))?);
                    let s = p.get(at + 1..at + 1 + n).ok_or_else(|| bad("cut short"))?;
                    at += 1 + n;
                    Ok(String::from_utf8_lossy(s).into_owned())
                };
                let message = short()?;
                let source = short()?;
                let level = *p.get(at).ok_or_else(|| bad("no warning level"))?;
                Packet::Text { message, source, level }
            }
            (kind::SETUP_OUTPUTS, ToController) => {
                if p.len() < 8 {
                    return Err(bad("no frequency"));
                }
                let f = f64::from_be_bytes(p[..8].try_into().expect("8 bytes"));
                Packet::SetupOutputs { frequency_hz: f, names: names(&p[8..])? }
            }
            (kind::SETUP_INPUTS, ToController) => Packet::SetupInputs { names: names(p)? },
            (kind::SETUP_OUTPUTS | kind::SETUP_INPUTS, FromController) => {
                let (&id, rest) = p.split_first().ok_or_else(|| bad("no recipe id"))?;
                Packet::SetupAnswer { setup: k, recipe_id: id, types: names(rest)? }
            }
            (kind::START, ToController) => {
                exact(0)?;
                Packet::Start
            }
            (kind::PAUSE, ToController) => {
                exact(0)?;
                Packet::Pause
            }
            (kind::START | kind::PAUSE, FromController) => {
                exact(1)?;
                Packet::Accepted { of: k, accepted: p[0] != 0 }
            }
            (kind::DATA_PACKAGE, _) => {
                let (&id, rest) = p.split_first().ok_or_else(|| bad("no recipe id"))?;
                Packet::Data { recipe_id: id, payload: rest.to_vec() }
            }
            _ => return Err(DecodeError::UnknownType(k as char, k)),
        })
    }
}

/// Cuts a byte stream into whole packets.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
}

impl Framer {
    /// Appends bytes read from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next whole packet, if one is buffered. A header whose size is
    /// below the header's own is an error: the stream has lost its framing.
    pub fn next_packet(&mut self) -> Result<Option<Vec<u8>>, DecodeError> {
        if self.buf.len() < HEADER_LEN {
            return Ok(None);
        }
        let size = usize::from(u16::from_be_bytes([self.buf[0], self.buf[1]]));
        if size < HEADER_LEN {
            return Err(DecodeError::Short(size));
        }
        if self.buf.len() < size {
            return Ok(None);
        }
        let rest = self.buf.split_off(size);
        Ok(Some(std::mem::replace(&mut self.buf, rest)))
    }
}

/// The RTDE value types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtdeType {
    Bool,
    Uint8,
    Uint32,
    Uint64,
    Int32,
    Double,
    Vector3d,
    Vector6d,
    Vector6Int32,
    Vector6Uint32,
}

impl RtdeType {
    /// Every type, with its name on the wire.
    pub const ALL: [(RtdeType, &'static str); 10] = [
        (RtdeType::Bool, "BOOL"),
        (RtdeType::Uint8, "UINT8"),
        (RtdeType::Uint32, "UINT32"),
        (RtdeType::Uint64, "UINT64"),
        (RtdeType::Int32, "INT32"),
        (RtdeType::Double, "DOUBLE"),
        (RtdeType::Vector3d, "VECTOR3D"),
        (RtdeType::Vector6d, "VECTOR6D"),
        (RtdeType::Vector6Int32, "VECTOR6INT32"),
        (RtdeType::Vector6Uint32, "VECTOR6UINT32"),
    ];

    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(t, _)| *t == self).map(|(_, n)| *n).expect("every type is listed")
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(t, _)| *t)
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            RtdeType::Bool | RtdeType::Uint8 => 1,
            RtdeType::Uint32 | RtdeType::Int32 => 4,
            RtdeType::Uint64 | RtdeType::Double => 8,
            RtdeType::Vector3d => 24,
            RtdeType::Vector6d => 48,
            RtdeType::Vector6Int32 | RtdeType::Vector6Uint32 => 24,
        }
    }
}

/// One value of a data package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Bool(bool),
    Uint8(u8),
    Uint32(u32),
    Uint64(u64),
    Int32(i32),
    Double(f64),
    Vector3d([f64; 3]),
    Vector6d([f64; 6]),
    Vector6Int32([i32; 6]),
    Vector6Uint32([u32; 6]),
}

impl Value {
    pub fn rtde_type(&self) -> RtdeType {
        match self {
            Value::Bool(_) => RtdeType::Bool,
            Value::Uint8(_) => RtdeType::Uint8,
            Value::Uint32(_) => RtdeType::Uint32,
            Value::Uint64(_) => RtdeType::Uint64,
            Value::Int32(_) => RtdeType::Int32,
            Value::Double(_) => RtdeType::Double,
            Value::Vector3d(_) => RtdeType::Vector3d,
            Value::Vector6d(_) => RtdeType::Vector6d,
            Value::Vector6Int32(_) => RtdeType::Vector6Int32,
            Value::Vector6Uint32(_) => RtdeType::Vector6Uint32,
        }
    }

    /// The zero of type `t`.
    pub fn zero(t: RtdeType) -> Value {
        match t {
            RtdeType::Bool => Value::Bool(false),
            RtdeType::Uint8 => Value::Uint8(0),
            RtdeType::Uint32 => Value::Uint32(0),
            RtdeType::Uint64 => Value::Uint64(0),
            RtdeType::Int32 => Value::Int32(0),
            RtdeType::Double => Value::Double(0.0),
            RtdeType::Vector3d => Value::Vector3d([0.0; 3]),
            RtdeType::Vector6d => Value::Vector6d([0.0; 6]),
            RtdeType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            RtdeType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }

    fn encode_into(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    fn decode(t: RtdeType, b: &[u8]) -> Value {
        let f = |i: usize| f64::from_be_bytes(b[8 * i..8 * i + 8].try_into().expect("8 bytes"));
        let u = |i: usize| u32::from_be_bytes(b[4 * i..4 * i + 4].try_into().expect("4 bytes"));
        match t {
            RtdeType::Bool => Value::Bool(b[0] != 0),
            RtdeType::Uint8 => Value::Uint8(b[0]),
            RtdeType::Uint32 => Value::Uint32(u(0)),
            RtdeType::Uint64 => Value::Uint64(u64::from_be_bytes(b[..8].try_into().expect("8 bytes"))),
            RtdeType::Int32 => Value::Int32(u(0) as i32),
            RtdeType::Double => Value::Double(f(0)),
            RtdeType::Vector3d => Value::Vector3d(std::array::from_fn(f)),
            RtdeType::Vector6d => Value::Vector6d(std::array::from_fn(f)),
            RtdeType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| u(i) as i32)),
            RtdeType::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(u)),
        }
    }

    /// A number or a vector as f64s (integers widened, a bool as 0 or 1).
    pub fn as_f64s(&self) -> Vec<f64> {
        match *self {
            Value::Bool(b) => vec![f64::from(u8::from(b))],
            Value::Uint8(v) => vec![f64::from(v)],
            Value::Uint32(v) => vec![f64::from(v)],
            Value::Uint64(v) => vec![v as f64],
            Value::Int32(v) => vec![f64::from(v)],
            Value::Double(v) => vec![v],
            Value::Vector3d(v) => v.to_vec(),
            Value::Vector6d(v) => v.to_vec(),
            Value::Vector6Int32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            Value::Vector6Uint32(v) => v.iter().map(|&x| f64::from(x)).collect(),
        }
    }
}

/// Why a recipe cannot be used.
#[derive(Debug, Error, PartialEq)]
pub enum RecipeError {
    #[error("the controller does not know {0:?} (NOT_FOUND)")]
    NotFound(Vec<String>),
    #[error("another client already writes {0:?} (IN_USE)")]
    InUse(Vec<String>),
    #[error("the controller refused the recipe (id 0){0}")]
    Refused(String),
    #[error("the controller answered {got} types for {asked} names")]
    Count { asked: usize, got: usize },
    #[error("the controller answered an unknown type `{ty}` for `{name}`")]
    UnknownType { name: String, ty: String },
}

/// A recipe the controller accepted: its id and its fields' names and types.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    pub id: u8,
    pub names: Vec<String>,
    pub types: Vec<RtdeType>,
}

impl Recipe {
    /// The recipe of a setup answer for `names`: `NOT_FOUND` and `IN_USE`
    /// are errors naming the fields, as is a refused recipe (id 0).
    pub fn from_answer(names: &[String], recipe_id: u8, types: &[String]) -> Result<Recipe, RecipeError> {
        let pick =
            |what: &str| -> Vec<String> { names.iter().zip(types).filter(|(_, t)| t.as_str() == what).map(|(n, _)| n.clone()).collect() };
        let not_found = pick("NOT_FOUND");
        if !not_found.is_empty() {
            return Err(RecipeError::NotFound(not_found));
        }
        let in_use = pick("IN_USE");
        if !in_use.is_empty() {
            return Err(RecipeError::InUse(in_use));
        }
        if recipe_id == 0 {
            return Err(RecipeError::Refused(String::new()));
        }
        if types.len() != names.len() {
            return Err(RecipeError::Count { asked: names.len(), got: types.len() });
        }
        let types = names
            .iter()
            .zip(types)
            .map(|(n, t)| RtdeType::from_name(t).ok_or_else(|| RecipeError::UnknownType { name: n.clone(), ty: t.clone() }))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Recipe { id: recipe_id, names: names.to_vec(), types })
    }

    /// Bytes of one data package's values.
    pub fn payload_len(&self) -> usize {
        self.types.iter().map(|t| t.size()).sum()
    }

    /// The data package of `values`, which must match the recipe's types.
    pub fn pack(&self, values: &[Value]) -> Result<Packet, PackError> {
        if values.len() != self.types.len() || values.iter().zip(&self.types).any(|(v, t)| v.rtde_type() != *t) {
            let types = self.types.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ");
            return Err(PackError::Values { got: values.len(), recipe: self.id, types });
        }
        let mut payload = Vec::with_capacity(self.payload_len());
        values.iter().for_each(|v| v.encode_into(&mut payload));
        Ok(Packet::Data { recipe_id: self.id, payload })
    }

    /// The values of a data package's payload.
    pub fn unpack(&self, payload: &[u8]) -> Result<Vec<Value>, PackError> {
        if payload.len() != self.payload_len() {
            return Err(PackError::Length { got: payload.len(), recipe: self.id, takes: self.payload_len() });
        }
        let mut at = 0;
        Ok(self
            .types
            .iter()
            .map(|&t| {
                let v = Value::decode(t, &payload[at..at + t.size()]);
                at += t.size();
                v
            })
            .collect())
    }

    /// The index of field `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// A data package that does not fit its recipe.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PackError {
    #[error("{got} values do not fit recipe {recipe} ({types})")]
    Values { got: usize, recipe: u8, types: String },
    #[error("a data package of {got} bytes for recipe {recipe}, which takes {takes}")]
    Length { got: usize, recipe: u8, takes: usize },
}

/// Errors of the RTDE client.
#[derive(Debug, Error)]
pub enum RtdeError {
    #[error("RTDE at {addr}: {source}")]
    Io { addr: SocketAddr, source: std::io::Error },
    #[error("RTDE at {0}: the controller closed the connection")]
    Closed(SocketAddr),
    #[error("RTDE at {addr}: no answer to `{what}` within {timeout:?}")]
    Timeout { addr: SocketAddr, what: &'static str, timeout: Duration },
    #[error("RTDE at {addr}: {source}")]
    Decode { addr: SocketAddr, source: DecodeError },
    #[error("RTDE at {addr}: the controller refused protocol version {version}")]
    VersionRefused { addr: SocketAddr, version: u16 },
    #[error("RTDE at {addr}: the {which} recipe: {source}")]
    Recipe { addr: SocketAddr, which: &'static str, source: RecipeError },
    #[error("RTDE at {addr}: the controller refused to {what}")]
    Refused { addr: SocketAddr, what: &'static str },
    #[error("RTDE at {addr}: {detail}")]
    Protocol { addr: SocketAddr, detail: String },
    #[error("RTDE at {addr}: {source}")]
    Pack { addr: SocketAddr, source: PackError },
    #[error("RTDE at {addr}: the controller says ({origin}, level {level}): {message}")]
    Message { addr: SocketAddr, message: String, origin: String, level: u8 },
}

/// What a receive brings.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    /// A data package of the output recipe.
    Data(Vec<Value>),
    /// A text message (warnings and information; errors end the setup).
    Text { message: String, source: String, level: u8 },
}

/// A blocking RTDE client: connect, [`RtdeClient::negotiate`],
/// [`RtdeClient::controller_version`], the recipes, [`RtdeClient::start`],
/// then [`RtdeClient::receive`] and [`RtdeClient::send`]. Every wait is
/// bounded by `timeout`.
pub struct RtdeClient {
    addr: SocketAddr,
    stream: TcpStream,
    framer: Framer,
    timeout: Duration,
    output: Option<Recipe>,
    /// Text messages received while waiting for an answer.
    pub messages: Vec<(String, String, u8)>,
}

impl RtdeClient {
    /// Connects to `addr` (the controller's [`RTDE_PORT`]) within `timeout`.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, RtdeError> {
        let io = |source| RtdeError::Io { addr, source };
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(io)?;
        stream.set_nodelay(true).map_err(io)?;
        Ok(Self { addr, stream, framer: Framer::default(), timeout, output: None, messages: Vec::new() })
    }

    /// The controller's address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A second handle on the socket, for writing from another thread.
    pub fn try_clone_stream(&self) -> Result<TcpStream, RtdeError> {
        self.stream.try_clone().map_err(|source| RtdeError::Io { addr: self.addr, source })
    }

    fn send_packet(&mut self, p: &Packet) -> Result<(), RtdeError> {
        let addr = self.addr;
        self.stream.write_all(&p.encode()).map_err(|source| RtdeError::Io { addr, source })
    }

    /// The next packet, waiting at most until `deadline`; `None` at the deadline.
    fn next(&mut self, deadline: Instant) -> Result<Option<Packet>, RtdeError> {
        let addr = self.addr;
        let mut buf = [0u8; 4096];
        loop {
            if let Some(bytes) = self.framer.next_packet().map_err(|source| RtdeError::Decode { addr, source })? {
                return Packet::decode(&bytes, Direction::FromController).map(Some).map_err(|source| RtdeError::Decode { addr, source });
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let wait = (deadline - now).max(Duration::from_micros(100));
            self.stream.set_read_timeout(Some(wait)).map_err(|source| RtdeError::Io { addr, source })?;
            match self.stream.read(&mut buf) {
                Ok(0) => return Err(RtdeError::Closed(addr)),
                Ok(n) => self.framer.push(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => return Ok(None),
                Err(e) if matches!(e.kind(), ErrorKind::ConnectionReset | ErrorKind::ConnectionAborted | ErrorKind::BrokenPipe) => {
                    return Err(RtdeError::Closed(addr));
                }
                Err(source) => return Err(RtdeError::Io { addr, source }),
            }
        }
    }

    /// Sends `p` and waits for the answer of type `answer`, keeping text
    /// messages; an error or exception message ends the wait as an error.
    fn request(&mut self, p: &Packet, answer: u8, what: &'static str) -> Result<Packet, RtdeError> {
        self.send_packet(p)?;
        let deadline = Instant::now() + self.timeout;
        loop {
            match self.next(deadline)? {
                None => return Err(RtdeError::Timeout { addr: self.addr, what, timeout: self.timeout }),
                Some(Packet::Text { message, source, level }) => {
                    if level <= level::ERROR {
                        return Err(RtdeError::Message { addr: self.addr, message, origin: source, level });
                    }
                    self.messages.push((message, source, level));
                }
                Some(p) if p.kind() == answer => return Ok(p),
                // Data of an earlier start, while pausing or setting up: dropped.
                Some(Packet::Data { .. }) => {}
                Some(other) => {
                    return Err(RtdeError::Protocol { addr: self.addr, detail: format!("`{}` answered `{what}`", other.kind() as char) });
                }
            }
        }
    }

    /// Asks for protocol `version` (2).
    pub fn negotiate(&mut self, version: u16) -> Result<(), RtdeError> {
        match self.request(&Packet::RequestProtocolVersion { version }, kind::REQUEST_PROTOCOL_VERSION, "request protocol version")? {
            Packet::ProtocolVersionAccepted { accepted: true } => Ok(()),
            _ => Err(RtdeError::VersionRefused { addr: self.addr, version }),
        }
    }

    /// The controller's software version (major, minor, bugfix, build).
    pub fn controller_version(&mut self) -> Result<(u32, u32, u32, u32), RtdeError> {
        match self.request(&Packet::GetControllerVersion, kind::GET_URCONTROL_VERSION, "get URControl version")? {
            Packet::ControllerVersion { major, minor, bugfix, build } => Ok((major, minor, bugfix, build)),
            _ => Err(RtdeError::Protocol { addr: self.addr, detail: "a bad controller version".into() }),
        }
    }

    fn setup(&mut self, p: Packet, names: &[String], which: &'static str) -> Result<Recipe, RtdeError> {
        let k = p.kind();
        match self.request(&p, k, "setup")? {
            Packet::SetupAnswer { recipe_id, types, .. } => {
                Recipe::from_answer(names, recipe_id, &types).map_err(|source| RtdeError::Recipe { addr: self.addr, which, source })
            }
            _ => Err(RtdeError::Protocol { addr: self.addr, detail: format!("a bad answer to the {which} setup") }),
        }
    }

    /// Sets up the output recipe: `names` at `frequency_hz`.
    pub fn setup_outputs(&mut self, names: &[&str], frequency_hz: f64) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let r = self.setup(Packet::SetupOutputs { frequency_hz, names: names.clone() }, &names, "output")?;
        self.output = Some(r.clone());
        Ok(r)
    }

    /// Sets up an input recipe of `names`.
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        self.setup(Packet::SetupInputs { names: names.clone() }, &names, "input")
    }

    /// Starts the output stream.
    pub fn start(&mut self) -> Result<(), RtdeError> {
        match self.request(&Packet::Start, kind::START, "start")? {
            Packet::Accepted { accepted: true, .. } => Ok(()),
            _ => Err(RtdeError::Refused { addr: self.addr, what: "start" }),
        }
    }

    /// Pauses the output stream.
    pub fn pause(&mut self) -> Result<(), RtdeError> {
        match self.request(&Packet::Pause, kind::PAUSE, "pause")? {
            Packet::Accepted { accepted: true, .. } => Ok(()),
            _ => Err(RtdeError::Refused { addr: self.addr, what: "pause" }),
        }
    }

    /// Sends a text message to the controller's log.
    pub fn send_text(&mut self, message: &str, source: &str, level: u8) -> Result<(), RtdeError> {
        self.send_packet(&Packet::Text { message: message.into(), source: source.into(), level })
    }

    /// Sends one data package of the input `recipe`.
    pub fn send(&mut self, recipe: &Recipe, values: &[Value]) -> Result<(), RtdeError> {
        let p = recipe.pack(values).map_err(|source| RtdeError::Pack { addr: self.addr, source })?;
        self.send_packet(&p)
    }

    /// The next data package or text message, waiting at most `timeout`
    /// (`None` then).
    pub fn receive(&mut self, timeout: Duration) -> Result<Option<Incoming>, RtdeError> {
        match self.next(Instant::now() + timeout)? {
            None => Ok(None),
            Some(Packet::Text { message, source, level }) => Ok(Some(Incoming::Text { message, source, level })),
            Some(Packet::Data { recipe_id, payload }) => {
                let Some(r) = self.output.as_ref() else {
                    return Err(RtdeError::Protocol { addr: self.addr, detail: "a data package before any output recipe".into() });
                };
                if recipe_id != r.id {
                    return Err(RtdeError::Protocol {
                        addr: self.addr,
                        detail: format!("a data package of recipe {recipe_id}, not the output recipe {}", r.id),
                    });
                }
                r.unpack(&payload).map(|v| Some(Incoming::Data(v))).map_err(|source| RtdeError::Pack { addr: self.addr, source })
            }
            Some(other) => Err(RtdeError::Protocol { addr: self.addr, detail: format!("an unexpected `{}` packet", other.kind() as char) }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_round_trip_both_ways() {
        let to = [
            Packet::RequestProtocolVersion { version: 2 },
            Packet::GetControllerVersion,
            Packet::Text { message: "hi".into(), source: "ms".into(), level: level::INFO },
            Packet::SetupOutputs { frequency_hz: 500.0, names: vec!["timestamp".into(), "actual_q".into()] },
            Packet::SetupInputs { names: vec!["input_int_register_24".into()] },
            Packet::Start,
            Packet::Pause,
            Packet::Data { recipe_id: 2, payload: vec![0, 0, 0, 7] },
        ];
        for p in to {
            assert_eq!(Packet::decode(&p.encode(), Direction::ToController).unwrap(), p);
        }
        let from = [
            Packet::ProtocolVersionAccepted { accepted: true },
            Packet::ControllerVersion { major: 5, minor: 11, bugfix: 1, build: 108318 },
            Packet::SetupAnswer { setup: kind::SETUP_OUTPUTS, recipe_id: 1, types: vec!["DOUBLE".into(), "VECTOR6D".into()] },
            Packet::Accepted { of: kind::START, accepted: true },
        ];
        for p in from {
            assert_eq!(Packet::decode(&p.encode(), Direction::FromController).unwrap(), p);
        }
    }

    /// The bytes of UR's guide: a protocol version request is 00 05 56 00 02.
    #[test]
    fn the_header_is_big_endian_and_counts_itself() {
        assert_eq!(Packet::RequestProtocolVersion { version: 2 }.encode(), [0, 5, b'V', 0, 2]);
        let p = Packet::SetupOutputs { frequency_hz: 500.0, names: vec!["a".into(), "b".into()] }.encode();
        assert_eq!(&p[..3], &[0, 3 + 8 + 3, b'O']);
        assert_eq!(&p[3..11], &500.0f64.to_be_bytes());
        assert_eq!(&p[11..], b"a,b");
    }

    #[test]
    fn the_framer_cuts_a_stream_at_its_sizes() {
        let mut f = Framer::default();
        let a = Packet::Start.encode();
        let b = Packet::RequestProtocolVersion { version: 2 }.encode();
        let all = [a.clone(), b.clone()].concat();
        f.push(&all[..4]);
        assert_eq!(f.next_packet().unwrap(), Some(a));
        assert_eq!(f.next_packet().unwrap(), None);
        f.push(&all[4..]);
        assert_eq!(f.next_packet().unwrap(), Some(b));
        f.push(&[0, 1, b'U']);
        assert!(f.next_packet().is_err());
    }

    #[test]
    fn recipes_name_their_refused_fields() {
        let names: Vec<String> = ["timestamp", "actual_qq", "input_int_register_24"].iter().map(|s| s.to_string()).collect();
        let types: Vec<String> = ["DOUBLE", "NOT_FOUND", "INT32"].iter().map(|s| s.to_string()).collect();
        assert_eq!(Recipe::from_answer(&names, 0, &types), Err(RecipeError::NotFound(vec!["actual_qq".into()])));
        let types: Vec<String> = ["DOUBLE", "VECTOR6D", "IN_USE"].iter().map(|s| s.to_string()).collect();
        assert_eq!(Recipe::from_answer(&names, 0, &types), Err(RecipeError::InUse(vec!["input_int_register_24".into()])));
        let types: Vec<String> = ["DOUBLE", "VECTOR6D", "INT32"].iter().map(|s| s.to_string()).collect();
        let r = Recipe::from_answer(&names, 3, &types).unwrap();
        let v = [Value::Double(1.5), Value::Vector6d([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), Value::Int32(-7)];
        let Packet::Data { recipe_id: 3, payload } = r.pack(&v).unwrap() else { panic!() };
        assert_eq!(payload.len(), 8 + 48 + 4);
        assert_eq!(r.unpack(&payload).unwrap(), v);
        assert!(r.unpack(&payload[1..]).is_err());
        assert!(r.pack(&v[..2]).is_err());
    }

    #[test]
    fn malformed_packets_are_errors_not_panics() {
        for bytes in [&[0u8, 3][..], &[0, 3, b'V'], &[0, 3, b'X'], &[0, 4, b'M', 9], &[0, 3, b'O'], &[0, 19, b'v', 0, 0]] {
            for dir in [Direction::ToController, Direction::FromController] {
                assert!(Packet::decode(bytes, dir).is_err(), "{bytes:?}");
            }
        }
    }
}
