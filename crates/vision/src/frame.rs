//! The two frame types every camera shares: [`Frame`], an owned grey frame
//! (the hardware sources' and the realistic camera's), and [`FrameView`], a
//! borrowed one (what the segmentation and the image moments read).
//!
//! Both cover a window of a sensor: the pixels of columns x0..x0+w and rows
//! y0..y0+h of a `width` x `height` sensor, row-major. A whole frame has
//! x0 = y0 = 0, w = width and h = height. Pixels are 8-bit (Mono8) or 16-bit
//! containers (Mono16) holding `significant_bits` bits.

use std::time::Instant;
use thiserror::Error;

/// Pixels of a grey frame, row-major, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Pixels {
    Mono8(Vec<u8>),
    /// 16-bit containers; [`Frame::significant_bits`] tells how many are used
    /// (10 for the JAI CM-030 GE's Mono10).
    Mono16(Vec<u16>),
}

impl Pixels {
    /// Number of pixel values.
    pub fn len(&self) -> usize {
        match self {
            Pixels::Mono8(p) => p.len(),
            Pixels::Mono16(p) => p.len(),
        }
    }

    /// Whether there is no pixel value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bits per container: 8 or 16.
    pub fn container_bits(&self) -> u8 {
        match self {
            Pixels::Mono8(_) => 8,
            Pixels::Mono16(_) => 16,
        }
    }
}

/// Borrowed pixels of a [`FrameView`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelsRef<'a> {
    Mono8(&'a [u8]),
    Mono16(&'a [u16]),
}

impl PixelsRef<'_> {
    /// Number of pixel values.
    pub fn len(&self) -> usize {
        match self {
            PixelsRef::Mono8(p) => p.len(),
            PixelsRef::Mono16(p) => p.len(),
        }
    }

    /// Whether there is no pixel value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What is wrong with a frame's pixels.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    /// A frame whose pixel count is not its width x height (or zero).
    #[error("frame of {width} x {height} pixels has {pixels} pixel values")]
    FrameSize { width: u32, height: u32, pixels: usize },
    /// A frame whose bit depth does not fit its container.
    #[error("frame with {bits} significant bits in a {container}-bit container")]
    FrameBits { bits: u8, container: u8 },
    /// A window that does not lie within its sensor.
    #[error("window of {w} x {h} pixels at ({x0}, {y0}) is outside the {width} x {height} sensor")]
    FrameWindow { width: u32, height: u32, x0: u32, y0: u32, w: u32, h: u32 },
}

/// One grey camera frame, or a window of one. A plain value.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The sensor's size, pixels (the frame's, for a whole frame).
    pub width: u32,
    pub height: u32,
    /// The window the pixels cover: columns x0..x0+w, rows y0..y0+h.
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
    /// w x h pixels, row-major.
    pub pixels: Pixels,
    /// Bits used per pixel (8 for Mono8; 8 to 16 in Mono16 containers).
    pub significant_bits: u8,
    /// Host time of the exposure, as well as the source can tell (a camera's
    /// timestamp mapped to the host clock, or the receipt time minus a known delay).
    pub captured_at: Instant,
    /// The device's own timestamp, ns, where it gives one.
    pub device_timestamp_ns: Option<u64>,
    /// The source's frame counter.
    pub sequence: u64,
}

impl Frame {
    /// A whole frame, after checking that the pixel count is width x height
    /// and that the bit depth fits the container.
    pub fn new(
        width: u32,
        height: u32,
        pixels: Pixels,
        significant_bits: u8,
        captured_at: Instant,
        sequence: u64,
    ) -> Result<Self, FrameError> {
        Self::window(width, height, [0, 0, width, height], pixels, significant_bits, captured_at, sequence)
    }

    /// The window `[x0, y0, w, h]` of a `width` x `height` sensor, after
    /// checking that it lies within the sensor, that the pixel count is w x h
    /// and that the bit depth fits the container.
    pub fn window(
        width: u32,
        height: u32,
        [x0, y0, w, h]: [u32; 4],
        pixels: Pixels,
        significant_bits: u8,
        captured_at: Instant,
        sequence: u64,
    ) -> Result<Self, FrameError> {
        let expected = w as usize * h as usize;
        let found = pixels.len();
        if found != expected || expected == 0 {
            return Err(FrameError::FrameSize { width: w, height: h, pixels: found });
        }
        if u64::from(x0) + u64::from(w) > u64::from(width) || u64::from(y0) + u64::from(h) > u64::from(height) {
            return Err(FrameError::FrameWindow { width, height, x0, y0, w, h });
        }
        let container = pixels.container_bits();
        if significant_bits == 0 || significant_bits > container {
            return Err(FrameError::FrameBits { bits: significant_bits, container });
        }
        Ok(Frame { width, height, x0, y0, w, h, pixels, significant_bits, captured_at, device_timestamp_ns: None, sequence })
    }

    /// Whether the pixels cover the whole sensor.
    pub fn is_whole(&self) -> bool {
        (self.x0, self.y0, self.w, self.h) == (0, 0, self.width, self.height)
    }

    /// The borrowed view of the frame (tightly packed: stride w).
    pub fn view(&self) -> FrameView<'_> {
        let pixels = match &self.pixels {
            Pixels::Mono8(p) => PixelsRef::Mono8(p),
            Pixels::Mono16(p) => PixelsRef::Mono16(p),
        };
        FrameView {
            width: self.width as usize,
            height: self.height as usize,
            x0: self.x0 as usize,
            y0: self.y0 as usize,
            w: self.w as usize,
            h: self.h as usize,
            stride: self.w as usize,
            pixels,
        }
    }

    /// The sensor pixel at column `u`, row `v`, scaled to [0, 1]; `None`
    /// outside the window.
    pub fn intensity(&self, u: u32, v: u32) -> Option<f64> {
        if u < self.x0 || v < self.y0 || u - self.x0 >= self.w || v - self.y0 >= self.h {
            return None;
        }
        let i = (v - self.y0) as usize * self.w as usize + (u - self.x0) as usize;
        let full = f64::from((1u32 << self.significant_bits) - 1);
        match &self.pixels {
            Pixels::Mono8(p) => p.get(i).map(|&x| f64::from(x) / full),
            Pixels::Mono16(p) => p.get(i).map(|&x| f64::from(x) / full),
        }
    }

    /// The window's pixels in 8 bits (the top 8 of the bit depth), row-major.
    pub fn to_gray8(&self) -> Vec<u8> {
        let shift = self.significant_bits.saturating_sub(8);
        match &self.pixels {
            Pixels::Mono8(p) => p.clone(),
            Pixels::Mono16(p) => p.iter().map(|&p| (p >> shift).min(255) as u8).collect(),
        }
    }
}

/// A borrowed grey frame, or a window of one: `pixels` (row-major, `stride`
/// values from one row to the next) are the pixels x0..x0+w, y0..y0+h of a
/// `width` x `height` sensor. The segmentation reads either depth; the
/// image moments read Mono8.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub width: usize,
    pub height: usize,
    pub x0: usize,
    pub y0: usize,
    pub w: usize,
    pub h: usize,
    pub stride: usize,
    pub pixels: PixelsRef<'a>,
}

impl<'a> FrameView<'a> {
    /// A whole, tightly packed 8-bit frame.
    pub fn mono8(width: usize, height: usize, pixels: &'a [u8]) -> Self {
        Self::whole(width, height, PixelsRef::Mono8(pixels))
    }

    /// A whole, tightly packed frame of 16-bit containers.
    pub fn mono16(width: usize, height: usize, pixels: &'a [u16]) -> Self {
        Self::whole(width, height, PixelsRef::Mono16(pixels))
    }

    fn whole(width: usize, height: usize, pixels: PixelsRef<'a>) -> Self {
        Self { width, height, x0: 0, y0: 0, w: width, h: height, stride: width, pixels }
    }

    /// Whether the pixels hold the window: a stride of at least w, and
    /// (h - 1) stride + w values.
    pub fn holds_window(&self) -> bool {
        let need = if self.h == 0 { 0 } else { (self.h - 1) * self.stride + self.w };
        self.stride >= self.w && self.pixels.len() >= need
    }

    /// Row `y` of the window of an 8-bit view (`None` for 16-bit pixels);
    /// the view must hold its window ([`FrameView::holds_window`]).
    pub fn row8(&self, y: usize) -> Option<&'a [u8]> {
        match self.pixels {
            PixelsRef::Mono8(p) => Some(&p[y * self.stride..y * self.stride + self.w]),
            PixelsRef::Mono16(_) => None,
        }
    }

    /// The pixel at column `x`, row `y` of the window, in a 16-bit container.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> u16 {
        let i = y * self.stride + x;
        match self.pixels {
            PixelsRef::Mono8(p) => u16::from(p[i]),
            PixelsRef::Mono16(p) => p[i],
        }
    }

    /// Appends `f` of the pixels xs of window row `y` to `out`, in 16-bit
    /// containers (one branch per row, not per pixel).
    #[inline]
    pub fn extend_row<T>(&self, y: usize, xs: std::ops::RangeInclusive<usize>, out: &mut Vec<T>, f: impl Fn(u16) -> T) {
        let (a, b) = (y * self.stride + xs.start(), y * self.stride + xs.end());
        match self.pixels {
            PixelsRef::Mono8(p) => out.extend(p[a..=b].iter().map(|&p| f(u16::from(p)))),
            PixelsRef::Mono16(p) => out.extend(p[a..=b].iter().map(|&p| f(p))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_checks_size_window_and_depth() {
        let t = Instant::now();
        assert!(Frame::new(2, 2, Pixels::Mono8(vec![0; 4]), 8, t, 0).is_ok());
        assert!(matches!(Frame::new(2, 2, Pixels::Mono8(vec![0; 3]), 8, t, 0), Err(FrameError::FrameSize { .. })));
        assert!(matches!(Frame::new(2, 1, Pixels::Mono8(vec![0; 2]), 10, t, 0), Err(FrameError::FrameBits { .. })));
        assert!(matches!(Frame::window(4, 4, [3, 0, 2, 1], Pixels::Mono8(vec![0; 2]), 8, t, 0), Err(FrameError::FrameWindow { .. })));
        let f = Frame::new(2, 1, Pixels::Mono16(vec![0, 1023]), 10, t, 0).unwrap();
        assert!(f.is_whole());
        assert_eq!(f.intensity(1, 0), Some(1.0));
        assert_eq!(f.intensity(2, 0), None);
        assert_eq!(f.to_gray8(), vec![0, 255]);
    }

    #[test]
    fn a_window_reads_in_sensor_coordinates() {
        let f = Frame::window(6, 5, [2, 1, 3, 2], Pixels::Mono16(vec![1, 2, 3, 4, 5, 6]), 16, Instant::now(), 0).unwrap();
        assert!(!f.is_whole());
        assert_eq!(f.intensity(4, 2), Some(6.0 / 65535.0));
        assert_eq!((f.intensity(1, 1), f.intensity(5, 1), f.intensity(2, 3)), (None, None, None));
        let v = f.view();
        assert!(v.holds_window());
        assert_eq!((v.x0, v.y0, v.w, v.h, v.get(2, 1)), (2, 1, 3, 2, 6));
        let mut row = Vec::new();
        v.extend_row(1, 0..=1, &mut row, |p| p * 10);
        assert_eq!(row, vec![40, 50]);
        assert_eq!(v.row8(0), None);
    }

    #[test]
    fn a_strided_view_skips_the_padding() {
        let px = [1u8, 2, 3, 99, 4, 5, 6];
        let v = FrameView { stride: 4, ..FrameView::mono8(3, 2, &px) };
        assert!(v.holds_window());
        assert_eq!((v.row8(0), v.row8(1)), (Some(&px[0..3]), Some(&px[4..7])));
        assert!(!FrameView { stride: 2, ..v }.holds_window());
        assert!(!FrameView::mono8(3, 3, &px).holds_window());
    }
}
