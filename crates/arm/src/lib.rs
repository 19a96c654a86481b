//! The controller's side of the real cell: what the loop talks to, an [`Arm`]
//! (joint state in, joint velocity out) and a [`Camera`] (grey frames with
//! their capture time), with their implementations. The arm's side of the
//! link (the wire format, the key, the safety supervisor, the server) is the
//! `moment-servo-link` crate; this crate adds the client and the sources.
//!
//! - [`arm_plant`], [`frame_source`]: any [`Arm`] and [`Camera`] as the loop's
//!   plant and moment source (`moment-servo run --backend hardware`).
//! - [`joint_move`]: a supervised joint-space move of any [`Arm`]
//!   (`moment-servo move`, and the grid on the arm).
//! - [`sim_camera`]: the simulator's camera stream (`sim://HOST:PORT`): its
//!   format, and its client.
//! - `udp_arm` (feature `client`): the controller-side [`Arm`] over UDP.
//! - `camera_uri` (feature `client`): `aravis://...`, `v4l2://...` and
//!   `sim://...` URIs.
//! - `aravis_camera` (feature `camera-aravis`), `v4l2_camera` (feature
//!   `camera-v4l2`): [`Camera`] sources.

pub mod arm_plant;
pub mod frame_source;
pub mod joint_move;
pub mod sim_camera;

#[cfg(feature = "client")]
pub mod udp_arm;

#[cfg(feature = "client")]
pub mod camera_uri;

#[cfg(feature = "camera-aravis")]
pub mod aravis_camera;

#[cfg(feature = "camera-v4l2")]
pub mod v4l2_camera;

pub use moment_servo_link::{ArmCounters, ArmState, ArmStatus, FaultCode};
use moment_servo_link::{key, protocol};
/// The frame a [`Camera`] gives: the vision crate's, which the realistic
/// camera shares.
pub use moment_servo_vision::frame::{Frame, FrameError, Pixels};
use std::time::Duration;
use thiserror::Error;

/// What failed between the controller and the arm: the link's socket, a
/// command refused before it left, the arm's answer, the handshake, the key.
#[derive(Debug, Error)]
pub enum ArmError {
    /// A socket or thread operation of the link failed.
    #[error("{context}: {source}")]
    Io { context: &'static str, source: std::io::Error },
    /// A command (or an arm) with another joint count than the arm's.
    #[error("command has {found} joint velocities, the arm has {expected} joints")]
    JointCount { expected: usize, found: usize },
    /// A joint velocity of a command is NaN or infinite.
    #[error("joint velocity {index} is not finite ({value})")]
    NonFinite { index: usize, value: f64 },
    /// A command's validity is zero, negative or not finite.
    #[error("validity must be positive and finite, got {} ms", .0.as_secs_f64() * 1e3)]
    BadValidity(Duration),
    /// A message could not be put on the wire.
    #[error(transparent)]
    Encode(#[from] protocol::EncodeError),
    /// No state has come from the arm yet.
    #[error("no state from the arm yet")]
    NoState,
    /// The arm has been silent for longer than the link's timeout: its last
    /// state is stale.
    #[error("no state from the arm for {:.1} ms (link timeout {:.0} ms)", silent_for.as_secs_f64() * 1e3, timeout.as_secs_f64() * 1e3)]
    LinkLost { silent_for: Duration, timeout: Duration },
    /// The arm answered a request with a refusal.
    #[error("the arm refused {action:?}: {result:?}")]
    Refused { action: protocol::RequestAction, result: protocol::RequestResult },
    /// No answer (an acknowledgement, a new state) within the wait.
    #[error("timed out after {:.0} ms waiting for {what}", after.as_secs_f64() * 1e3)]
    Timeout { what: &'static str, after: Duration },
    /// The arm did not answer the handshake: another key, or no arm there.
    #[error(
        "no answer to the handshake from {server} within {:.0} ms: the arm holds another key (or none), or no arm listens there",
        after.as_secs_f64() * 1e3
    )]
    Handshake { server: std::net::SocketAddr, after: Duration },
    /// An unkeyed link to an address beyond loopback, refused.
    #[error("refusing to talk to {0} without a key: beyond loopback give --key FILE (the arm's key), or --insecure on a network you trust")]
    UnkeyedBeyondLoopback(std::net::SocketAddr),
    /// The link's key or randomness failed ([`key::KeyError`]).
    #[error(transparent)]
    Key(#[from] key::KeyError),
    /// The link's I/O thread has stopped (or its lock is poisoned).
    #[error("the backend's I/O thread has stopped")]
    Disconnected,
}

/// What failed on a camera: its connection, its device, or a frame it gave.
#[derive(Debug, Error)]
pub enum CameraError {
    /// A socket operation of a networked camera (`sim://`) failed.
    #[error("{context}: {source}")]
    Io { context: &'static str, source: std::io::Error },
    /// A frame whose pixels do not fit its size, window or bit depth.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A frame of another size than the camera's calibration.
    #[error("camera: a {width} x {height} frame from a camera calibrated at {calibrated_width} x {calibrated_height}")]
    Calibration { width: u32, height: u32, calibrated_width: u32, calibrated_height: u32 },
    /// A pixel format the sources do not read (not grey): the device, its
    /// format, the formats read.
    #[error("camera: {camera}: unsupported pixel format {format} (want {want})")]
    PixelFormat { camera: String, format: String, want: &'static str },
    /// A device operation failed with an I/O error (V4L2): what was done, and why.
    #[error("camera: {context}: {source}")]
    DeviceIo { context: String, source: std::io::Error },
    /// The device's library failed (aravis); its message.
    #[error("camera: {message}")]
    Device { camera: &'static str, message: String },
    /// A sim camera's message is malformed (magic, version, header, CRC).
    #[error("camera: sim camera: {0}")]
    SimStream(SimStreamError),
    /// No complete frame within the source's timeout.
    #[error("timed out after {:.0} ms waiting for {what}", after.as_secs_f64() * 1e3)]
    Timeout { what: &'static str, after: Duration },
    /// A camera URI that does not parse, or names a camera this build lacks.
    #[error("camera URI `{uri}`: {reason}")]
    CameraUri { uri: String, reason: String },
}

/// How a sim camera's frame message is malformed ([`sim_camera::read_frame`]).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SimStreamError {
    /// The message does not start with the format's magic.
    #[error("bad magic")]
    Magic,
    /// Another version of the format.
    #[error("version {found}, expected {expected}")]
    Version { found: u16, expected: u16 },
    /// A container other than 8 or 16 bits, or a size of 0 or beyond 16384.
    #[error("bad header: {container}-bit container, {width} x {height}")]
    Header { container: u8, width: u32, height: u32 },
    /// The CRC does not match the header and pixels.
    #[error("bad checksum")]
    Checksum,
}

/// The arm as the loop sees it. Object-safe, so the loop holds a `Box<dyn Arm>`
/// and never knows whether it drives the simulation or a real arm.
pub trait Arm: Send {
    /// Number of joints.
    fn joint_count(&self) -> usize;

    /// The latest state. An error when there is none, or (for a remote arm) when
    /// the link has been silent too long: a stale state must not pass as fresh.
    fn state(&mut self) -> Result<ArmState, ArmError>;

    /// Set the joint velocity (rad/s) to follow for at most `validity` from now;
    /// after that the arm stops by itself unless a newer command came. The arm
    /// enforces its own limits and may refuse the command (see its counters).
    fn command_joint_velocity(&mut self, qd_rad_s: &[f64], validity: Duration) -> Result<(), ArmError>;

    /// Command zero velocity: the arm ramps down at its acceleration limit and
    /// stays enabled.
    fn stop(&mut self) -> Result<(), ArmError>;

    /// A line on the link's health (states lost, late, round trips), for
    /// arms behind a link.
    fn link_report(&self) -> Option<String> {
        None
    }
}

/// A camera as the loop sees it: one call, the next frame. Object-safe.
pub trait Camera: Send {
    /// The next frame; blocks up to the source's own timeout.
    fn frame(&mut self) -> Result<Frame, CameraError>;
}

/// Checks a joint velocity command against a joint count: length and finiteness.
pub fn check_joint_velocity(qd_rad_s: &[f64], joints: usize) -> Result<(), ArmError> {
    if qd_rad_s.len() != joints {
        return Err(ArmError::JointCount { expected: joints, found: qd_rad_s.len() });
    }
    if let Some((index, &value)) = qd_rad_s.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ArmError::NonFinite { index, value });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_frame_is_a_camera_error_with_the_frame_s_message() {
        let e = Frame::new(2, 2, Pixels::Mono8(vec![0; 3]), 8, std::time::Instant::now(), 0).map_err(CameraError::from).unwrap_err();
        assert!(matches!(e, CameraError::Frame(FrameError::FrameSize { width: 2, height: 2, pixels: 3 })));
        assert_eq!(e.to_string(), "frame of 2 x 2 pixels has 3 pixel values");
    }

    #[test]
    fn joint_velocity_check_names_the_bad_joint() {
        assert!(check_joint_velocity(&[0.0; 6], 6).is_ok());
        assert!(matches!(check_joint_velocity(&[0.0; 5], 6), Err(ArmError::JointCount { expected: 6, found: 5 })));
        assert!(matches!(check_joint_velocity(&[0.0, f64::NAN], 2), Err(ArmError::NonFinite { index: 1, .. })));
    }
}
