//! The simulator's camera over loopback TCP, the controller's side: a
//! [`Camera`] like the GigE Vision and V4L2 sources, opened by the URI
//! `sim://HOST:PORT`. The server images the target at the simulated arm's
//! pose at the moment of the request (`moment-servo serve-sim`).
//!
//! Wire format (little-endian). Request: the 4 bytes `MSCR`. Frame:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `MSCF` |
//! | 4 | 2 | version, u16 = 1 |
//! | 6 | 1 | container bits, u8: 8 (Mono8) or 16 (Mono16) |
//! | 7 | 1 | significant bits, u8 |
//! | 8 | 4 | width, u32 |
//! | 12 | 4 | height, u32 |
//! | 16 | 8 | frame sequence, u64, from 1 |
//! | 24 | 8 | capture time, u64 ns on the server's clock |
//! | 32 | 8 | age, u64 ns: the server's time of sending less the capture time |
//! | 40 | w h c / 8 | pixels, row-major |
//! | end | 4 | CRC-32 of all the bytes before |
//!
//! The client dates a frame on its own clock by the age: captured at its
//! arrival less the age (the transfer over loopback is not counted), so the
//! two processes need no common clock.

use crate::{Camera, CameraError, Frame, Pixels, SimStreamError};
use std::io::Read;
use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

pub const REQUEST: &[u8; 4] = b"MSCR";
pub const MAGIC: &[u8; 4] = b"MSCF";
pub const VERSION: u16 = 2;
const HEADER: usize = 40;

/// Encodes a Mono8 or Mono16 frame captured at `capture_ns` on the server's
/// clock and `age_ns` old as it leaves. The format carries whole frames: a
/// window of a sensor goes as a frame of the window's size.
pub fn encode_frame(frame: &Frame, capture_ns: u64, age_ns: u64) -> Vec<u8> {
    let (container, body): (u8, Vec<u8>) = match &frame.pixels {
        Pixels::Mono8(p) => (8, p.clone()),
        Pixels::Mono16(p) => (16, p.iter().flat_map(|x| x.to_le_bytes()).collect()),
    };
    let mut out = Vec::with_capacity(HEADER + body.len() + 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.push(container);
    out.push(frame.significant_bits);
    out.extend_from_slice(&frame.w.to_le_bytes());
    out.extend_from_slice(&frame.h.to_le_bytes());
    out.extend_from_slice(&frame.sequence.to_le_bytes());
    out.extend_from_slice(&capture_ns.to_le_bytes());
    out.extend_from_slice(&age_ns.to_le_bytes());
    out.extend_from_slice(&body);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

fn bad(why: SimStreamError) -> CameraError {
    CameraError::SimStream(why)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Reads one frame message: header checks, then the body and the CRC.
/// Returns the frame, dated on this host's clock at its header's arrival
/// less its age (t_capture = t_arrival - age), and its capture time in ns on
/// the server's clock.
pub fn read_frame(r: &mut impl Read) -> Result<(Frame, u64), CameraError> {
    let io = |source: std::io::Error| match source.kind() {
        std::io::ErrorKind::UnexpectedEof => CameraError::Io { context: "the camera closed the stream mid-frame (it stopped)", source },
        _ => CameraError::Io { context: "reading a sim camera frame", source },
    };
    let mut head = [0u8; HEADER];
    r.read_exact(&mut head).map_err(io)?;
    let arrived = Instant::now();
    if &head[0..4] != MAGIC {
        return Err(bad(SimStreamError::Magic));
    }
    let version = u16::from_le_bytes([head[4], head[5]]);
    if version != VERSION {
        return Err(bad(SimStreamError::Version { found: version, expected: VERSION }));
    }
    let (container, bits) = (head[6], head[7]);
    let (w, h) = (u32_at(&head, 8), u32_at(&head, 12));
    if !(container == 8 || container == 16) || w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(bad(SimStreamError::Header { container, width: w, height: h }));
    }
    let n = w as usize * h as usize * (container as usize / 8);
    let mut body = vec![0u8; n + 4];
    r.read_exact(&mut body).map_err(io)?;
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&head);
    hasher.update(&body[..n]);
    if hasher.finalize() != u32_at(&body, n) {
        return Err(bad(SimStreamError::Checksum));
    }
    body.truncate(n);
    let pixels = if container == 8 {
        Pixels::Mono8(body)
    } else {
        Pixels::Mono16(body.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect())
    };
    let age = Duration::from_nanos(u64_at(&head, 32));
    let captured_at = arrived.checked_sub(age).unwrap_or(arrived);
    let mut f = Frame::new(w, h, pixels, bits, captured_at, u64_at(&head, 16))?;
    let ns = u64_at(&head, 24);
    f.device_timestamp_ns = Some(ns);
    Ok((f, ns))
}

/// The controller's side: a [`Camera`] on a sim camera server.
pub struct SimCamera {
    stream: TcpStream,
}

impl SimCamera {
    /// Connects, with `timeout` on the connection and on each frame.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, CameraError> {
        let stream = TcpStream::connect_timeout(&addr, timeout)
            .map_err(|source| CameraError::Io { context: "connecting to the sim camera", source })?;
        let set = |e| CameraError::Io { context: "configuring the sim camera socket", source: e };
        stream.set_read_timeout(Some(timeout)).map_err(set)?;
        stream.set_write_timeout(Some(timeout)).map_err(set)?;
        stream.set_nodelay(true).map_err(set)?;
        Ok(Self { stream })
    }
}

impl Camera for SimCamera {
    fn frame(&mut self) -> Result<Frame, CameraError> {
        self.stream.write_all(REQUEST).map_err(|source| CameraError::Io { context: "requesting a sim camera frame", source })?;
        Ok(read_frame(&mut self.stream)?.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_damage_is_caught() {
        let t = Instant::now();
        for f in [
            Frame::new(3, 2, Pixels::Mono8(vec![0, 1, 2, 3, 4, 255]), 8, t, 7).unwrap(),
            Frame::new(2, 2, Pixels::Mono16(vec![0, 1023, 512, 3]), 10, t, 9).unwrap(),
        ] {
            let bytes = encode_frame(&f, 42, 30_000_000);
            let before = Instant::now();
            let (back, ns) = read_frame(&mut bytes.as_slice()).unwrap();
            assert_eq!(
                (back.pixels.clone(), back.width, back.height, back.sequence, back.significant_bits, ns),
                (f.pixels.clone(), f.width, f.height, f.sequence, f.significant_bits, 42)
            );
            // Dated 30 ms before its arrival, on this host's clock.
            assert!(back.captured_at + Duration::from_millis(30) >= before);
            assert!(back.captured_at + Duration::from_millis(30) <= Instant::now());
            let mut bad = bytes.clone();
            bad[HEADER] ^= 1;
            assert!(matches!(read_frame(&mut bad.as_slice()), Err(CameraError::SimStream(SimStreamError::Checksum))));
            let mut v1 = bytes.clone();
            v1[4] = 1;
            assert!(matches!(read_frame(&mut v1.as_slice()), Err(CameraError::SimStream(SimStreamError::Version { found: 1, .. }))));
            assert!(read_frame(&mut &bytes[..bytes.len() - 1]).is_err());
        }
    }
}
