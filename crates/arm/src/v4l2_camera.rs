//! V4L2 cameras (feature `camera-v4l2`; the `v4l` crate 0.14, which runs
//! bindgen and so needs libclang-dev at build time).
//!
//! Grey formats only: `GREY` (Mono8), `Y10 ` and `Y12 ` (10 and 12 bits in
//! little-endian 16-bit containers) and `Y16 `. Rows are copied without the
//! driver's line padding (`stride`).
//!
//! Capture time: V4L2 stamps each buffer with the driver's clock (usually
//! CLOCK_MONOTONIC at the end of exposure or the start of transfer). Instead of
//! assuming which clock, the source keeps `epoch` = min over frames of
//! (receipt - driver stamp): the receipt is never earlier than the capture, so
//! the minimum is the tightest estimate, off by the smallest transfer delay seen.
//!
//! Not tested against a device here: no V4L2 device (nor v4l2loopback) exists
//! on the build machines; the pixel conversion is unit-tested.

use crate::{Camera, CameraError, Frame, FrameError, Pixels};
use std::time::{Duration, Instant};
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

/// Grey formats to ask a V4L2 device for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum V4l2Format {
    Grey,
    Y10,
    Y12,
    Y16,
}

impl V4l2Format {
    fn fourcc(self) -> FourCC {
        FourCC::new(match self {
            V4l2Format::Grey => b"GREY",
            V4l2Format::Y10 => b"Y10 ",
            V4l2Format::Y12 => b"Y12 ",
            V4l2Format::Y16 => b"Y16 ",
        })
    }

    fn of(f: FourCC) -> Option<Self> {
        [V4l2Format::Grey, V4l2Format::Y10, V4l2Format::Y12, V4l2Format::Y16].into_iter().find(|g| g.fourcc() == f)
    }

    fn bits(self) -> u8 {
        match self {
            V4l2Format::Grey => 8,
            V4l2Format::Y10 => 10,
            V4l2Format::Y12 => 12,
            V4l2Format::Y16 => 16,
        }
    }
}

fn io(context: &str, e: std::io::Error) -> CameraError {
    CameraError::DeviceIo { context: context.to_string(), source: e }
}

/// Copies a grey V4L2 buffer into pixels, dropping the line padding.
pub fn convert(buf: &[u8], width: u32, height: u32, stride: u32, format: V4l2Format) -> Result<(Pixels, u8), CameraError> {
    let (w, h, stride) = (width as usize, height as usize, stride as usize);
    let bpp = if format == V4l2Format::Grey { 1 } else { 2 };
    if stride < w * bpp || h == 0 || w == 0 || buf.len() < stride * (h - 1) + w * bpp {
        return Err(FrameError::FrameSize { width, height, pixels: buf.len() / bpp }.into());
    }
    let rows = (0..h).map(|r| &buf[r * stride..r * stride + w * bpp]);
    let pixels = if bpp == 1 {
        Pixels::Mono8(rows.flat_map(|r| r.iter().copied()).collect())
    } else {
        Pixels::Mono16(rows.flat_map(|r| r.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]]))).collect())
    };
    Ok((pixels, format.bits()))
}

/// An open, streaming V4L2 camera.
pub struct V4l2Camera {
    stream: Stream<'static>,
    _device: Device,
    width: u32,
    height: u32,
    stride: u32,
    format: V4l2Format,
    epoch: Option<Instant>,
}

impl V4l2Camera {
    /// Opens the device with the grey format it is set to.
    pub fn open(path: &str) -> Result<Self, CameraError> {
        Self::open_with(path, None)
    }

    /// Opens the device, asking for `format` if given.
    pub fn open_with(path: &str, format: Option<V4l2Format>) -> Result<Self, CameraError> {
        let device = Device::with_path(path).map_err(|e| io(&format!("opening {path}"), e))?;
        let mut fmt = device.format().map_err(|e| io("reading the format", e))?;
        if let Some(f) = format {
            fmt.fourcc = f.fourcc();
            fmt = device.set_format(&fmt).map_err(|e| io("setting the format", e))?;
        }
        let format = V4l2Format::of(fmt.fourcc).ok_or_else(|| CameraError::PixelFormat {
            camera: path.to_string(),
            format: format!("{:?}", fmt.fourcc.str().unwrap_or("?")),
            want: "GREY, Y10, Y12 or Y16",
        })?;
        let mut stream = Stream::with_buffers(&device, Type::VideoCapture, 4).map_err(|e| io("mapping buffers", e))?;
        stream.set_timeout(Duration::from_secs(2));
        Ok(V4l2Camera { stream, _device: device, width: fmt.width, height: fmt.height, stride: fmt.stride, format, epoch: None })
    }
}

impl Camera for V4l2Camera {
    fn frame(&mut self) -> Result<Frame, CameraError> {
        let (buf, meta) = self.stream.next().map_err(|e| io("capturing a frame", e))?;
        let received = Instant::now();
        let used = (meta.bytesused as usize).min(buf.len());
        let (pixels, bits) = convert(&buf[..used], self.width, self.height, self.stride, self.format)?;
        let stamp: Duration = meta.timestamp.into();
        if let Some(e) = received.checked_sub(stamp) {
            self.epoch = Some(self.epoch.map_or(e, |old| old.min(e)));
        }
        let captured_at = self.epoch.and_then(|e| e.checked_add(stamp)).unwrap_or(received).min(received);
        let mut f = Frame::new(self.width, self.height, pixels, bits, captured_at, u64::from(meta.sequence))?;
        f.device_timestamp_ns = u64::try_from(stamp.as_nanos()).ok();
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversion_drops_line_padding_and_reads_little_endian() {
        // 3 x 2 GREY with a stride of 4.
        let buf = [1, 2, 3, 0xEE, 4, 5, 6];
        let (p, bits) = convert(&buf, 3, 2, 4, V4l2Format::Grey).unwrap();
        assert_eq!((p, bits), (Pixels::Mono8(vec![1, 2, 3, 4, 5, 6]), 8));
        // 2 x 1 Y10.
        let (p, bits) = convert(&[0xFF, 0x03, 0x01, 0x00], 2, 1, 4, V4l2Format::Y10).unwrap();
        assert_eq!((p, bits), (Pixels::Mono16(vec![1023, 1]), 10));
        assert!(convert(&buf[..5], 3, 2, 4, V4l2Format::Grey).is_err());
        assert!(convert(&buf, 3, 2, 2, V4l2Format::Grey).is_err());
    }
}
