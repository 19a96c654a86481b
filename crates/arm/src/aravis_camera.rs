//! GigE Vision (and USB3 Vision) cameras through aravis (feature
//! `camera-aravis`; Debian `libaravis-dev` 0.8.26, bound by the `aravis` crate
//! 0.11 with its 0.8.25 API level, the newest it offers at or below 0.8.26).
//!
//! The camera streams into a small pool of buffers; [`Camera::frame`] takes the
//! next complete buffer, copies its pixels into a [`Frame`] and gives the buffer
//! back to the stream. Incomplete buffers (lost GVSP packets) are skipped and
//! counted, never passed on: a half image would give wrong moments.
//!
//! Capture time: aravis stamps each buffer with the host's real-time clock when
//! its first packet arrived (`system_timestamp`) and with the camera's own
//! clock (`timestamp`); the first is mapped onto [`Instant`] through the
//! difference of the two host clocks, the second is kept as is.

use crate::{Camera, CameraError, Frame, FrameError, Pixels};
use aravis::prelude::*;
use aravis::{Buffer, BufferStatus, PixelFormat};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Which grey format to ask the camera for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MonoFormat {
    Mono8,
    /// Mono16 (full 16 bits).
    Mono16,
    /// Mono10 in 16-bit containers (the JAI CM-030 GE's deep mode).
    Mono10,
    /// Keep what the camera is set to (it must be one of the above).
    Keep,
}

/// How to open an aravis camera.
#[derive(Debug, Clone, PartialEq)]
pub struct AravisConfig {
    /// The camera's aravis id, name or IP address; `None`: the first found.
    pub device: Option<String>,
    pub format: MonoFormat,
    /// `frame()` gives up after this long without a complete frame.
    pub timeout: Duration,
    /// Buffers in the stream's pool.
    pub buffers: usize,
    /// Acquisition frame rate, Hz, where the camera lets it be set.
    pub frame_rate_hz: Option<f64>,
}

impl AravisConfig {
    pub fn new(device: Option<String>) -> Self {
        AravisConfig { device, format: MonoFormat::Mono8, timeout: Duration::from_secs(2), buffers: 4, frame_rate_hz: None }
    }
}

fn err(context: &str, e: impl std::fmt::Display) -> CameraError {
    CameraError::Device { camera: "aravis", message: format!("{context}: {e}") }
}

/// An open, streaming aravis camera.
pub struct AravisCamera {
    camera: aravis::Camera,
    stream: aravis::Stream,
    timeout: Duration,
    sequence: u64,
    /// Buffers skipped because they were incomplete.
    pub incomplete: u64,
}

impl AravisCamera {
    /// Opens the camera, sets the format, and starts acquisition.
    pub fn open(cfg: &AravisConfig) -> Result<Self, CameraError> {
        let camera = aravis::Camera::new(cfg.device.as_deref()).map_err(|e| err("opening the camera", e))?;
        match cfg.format {
            MonoFormat::Mono8 => camera.set_pixel_format(PixelFormat::MONO_8),
            MonoFormat::Mono16 => camera.set_pixel_format(PixelFormat::MONO_16),
            MonoFormat::Mono10 => camera.set_pixel_format(PixelFormat::MONO_10),
            MonoFormat::Keep => Ok(()),
        }
        .map_err(|e| err("setting the pixel format", e))?;
        if let Some(hz) = cfg.frame_rate_hz {
            camera.set_frame_rate(hz).map_err(|e| err("setting the frame rate", e))?;
        }
        camera.set_acquisition_mode(aravis::AcquisitionMode::Continuous).map_err(|e| err("setting continuous acquisition", e))?;
        let payload = camera.payload().map_err(|e| err("reading the payload size", e))? as usize;
        let stream = camera.create_stream().map_err(|e| err("creating the stream", e))?;
        for _ in 0..cfg.buffers.max(2) {
            stream.push_buffer(Buffer::new_allocate(payload));
        }
        camera.start_acquisition().map_err(|e| err("starting acquisition", e))?;
        Ok(AravisCamera { camera, stream, timeout: cfg.timeout, sequence: 0, incomplete: 0 })
    }

    /// The camera's model name.
    pub fn model(&self) -> Result<String, CameraError> {
        self.camera.model_name().map(|s| s.to_string()).map_err(|e| err("reading the model name", e))
    }

    fn frame_from(&mut self, b: &Buffer) -> Result<Frame, CameraError> {
        let (w, h) = (b.image_width(), b.image_height());
        let (width, height) = (u32::try_from(w).unwrap_or(0), u32::try_from(h).unwrap_or(0));
        let n = width as usize * height as usize;
        let data = b.image_data();
        let format = b.image_pixel_format();
        let (pixels, bits) = if format == PixelFormat::MONO_8 {
            let px = data.get(..n).ok_or(FrameError::FrameSize { width, height, pixels: data.len() })?.to_vec();
            (Pixels::Mono8(px), 8)
        } else {
            let bits = if format == PixelFormat::MONO_16 {
                16
            } else if format == PixelFormat::MONO_10 {
                10
            } else if format == PixelFormat::MONO_12 {
                12
            } else {
                return Err(CameraError::PixelFormat {
                    camera: "aravis".into(),
                    format: format!("0x{:08x}", format.raw()),
                    want: "Mono8, Mono10, Mono12 or Mono16",
                });
            };
            let bytes = data.get(..2 * n).ok_or(FrameError::FrameSize { width, height, pixels: data.len() / 2 })?;
            // GigE Vision pixel data is little-endian unless the device says otherwise.
            (Pixels::Mono16(bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect()), bits)
        };
        let captured_at = host_instant(b.system_timestamp());
        self.sequence += 1;
        let mut f = Frame::new(width, height, pixels, bits, captured_at, self.sequence)?;
        f.device_timestamp_ns = Some(b.timestamp());
        Ok(f)
    }
}

/// Maps a real-time-clock stamp (ns since the Unix epoch) onto `Instant`.
fn host_instant(system_ns: u64) -> Instant {
    let now = Instant::now();
    let Ok(since_epoch) = SystemTime::now().duration_since(UNIX_EPOCH) else { return now };
    let age = since_epoch.saturating_sub(Duration::from_nanos(system_ns));
    now.checked_sub(age).unwrap_or(now)
}

impl Camera for AravisCamera {
    fn frame(&mut self) -> Result<Frame, CameraError> {
        let deadline = Instant::now() + self.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(CameraError::Timeout { what: "a complete camera frame", after: self.timeout });
            }
            let Some(b) = self.stream.timeout_pop_buffer(u64::try_from(left.as_micros()).unwrap_or(u64::MAX)) else { continue };
            let r = if b.status() == BufferStatus::Success {
                Some(self.frame_from(&b))
            } else {
                self.incomplete += 1;
                None
            };
            self.stream.push_buffer(b);
            if let Some(r) = r {
                return r;
            }
        }
    }
}

impl Drop for AravisCamera {
    fn drop(&mut self) {
        let _ = self.camera.stop_acquisition();
    }
}
