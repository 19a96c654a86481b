//! Camera frames as the loop's [`MomentSource`]: each call takes the next
//! frame and segments it with the image pipeline the simulator's realistic
//! camera uses ([`moment_servo_vision::segment`]: threshold, components, the
//! target's region tracked by continuity, holes filled, sub-pixel edges,
//! moments in undistorted normalized coordinates through the camera's
//! calibration). The pose argument is ignored: the image is whatever the
//! camera sees. A frame in which the tracked region is gone is a lost
//! target (the loop's `lost_target` stop). It also records how close the
//! region came to the border, which the loop takes over the projection of a
//! pose it does not know.

use crate::{Camera, CameraError, Frame, Pixels};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::Moments;
use moment_servo_core::source::{MomentSource, SegmentedImage, SourceError};
use moment_servo_core::target::Target;
use moment_servo_vision::lens::Distortion;
use moment_servo_vision::segment::{Pipeline, PipelineConfig, Region, SegmentError, segmented_image};
use nalgebra::Isometry3;
use std::sync::Mutex;
use std::time::Instant;

/// A camera as a moment source.
pub struct FrameSource {
    camera: Mutex<Box<dyn Camera>>,
    cam: Intrinsics,
    /// Intensities at or below this (of full scale) are background: they are
    /// zeroed before integrating (0 keeps every pixel; a real camera needs its
    /// black level here).
    pub black_level: f64,
    last: Mutex<Option<FrameInfo>>,
    pipeline: Mutex<Option<Pipeline>>,
    /// The lens' distortion (from the calibration file), which the pipeline undoes.
    pub distortion: Distortion,
    /// The segmentation's settings, where the camera's are known (a
    /// simulated camera's model, a calibrated cell); `None`: Otsu's defaults
    /// over `black_level` and `distortion` ([`PipelineConfig::new`]).
    pub config: Option<PipelineConfig>,
    /// Where the target first appears, pixels: the acquisition picks the
    /// component nearest it ([`Pipeline::seed`]), as an operator's selection
    /// of the target would.
    pub seed_px: Option<(f64, f64)>,
    captured_at: Mutex<Option<Instant>>,
    /// The last frame segmented and the region found in it (the report's
    /// and the MCAP's images).
    segmented: Mutex<Option<(Frame, Option<Region>)>>,
}

/// What the last frame showed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameInfo {
    pub sequence: u64,
    /// Smallest distance from the region's pixels to the image border, pixels.
    pub border_px: f64,
}

impl FrameSource {
    pub fn new(camera: Box<dyn Camera>, cam: Intrinsics) -> Self {
        Self {
            camera: Mutex::new(camera),
            cam,
            black_level: 0.0,
            last: Mutex::new(None),
            segmented: Mutex::new(None),
            pipeline: Mutex::new(None),
            distortion: Distortion::NONE,
            config: None,
            seed_px: None,
            captured_at: Mutex::new(None),
        }
    }

    /// What the last frame showed.
    pub fn last(&self) -> Option<FrameInfo> {
        *self.last.lock().expect("frame info lock")
    }

    /// The 8-bit image of a frame's window, background zeroed, and its
    /// region's distance to the sensor's border (-inf when it has no region).
    pub fn to_gray(&self, f: &Frame) -> Result<(Vec<u8>, f64), CameraError> {
        if (f.width, f.height) != (self.cam.width, self.cam.height) {
            return Err(CameraError::Calibration {
                width: f.width,
                height: f.height,
                calibrated_width: self.cam.width,
                calibrated_height: self.cam.height,
            });
        }
        let full = f64::from((1u32 << f.significant_bits) - 1);
        let black = self.black_level;
        let to8 = |x: f64| -> u8 {
            let v = x / full;
            if v <= black { 0 } else { (v * 255.0).round().clamp(0.0, 255.0) as u8 }
        };
        let px: Vec<u8> = match &f.pixels {
            Pixels::Mono8(p) => p.iter().map(|&x| to8(f64::from(x))).collect(),
            Pixels::Mono16(p) => p.iter().map(|&x| to8(f64::from(x))).collect(),
        };
        let (w, h) = (f.width as usize, f.height as usize);
        let (x0, y0, ww) = (f.x0 as usize, f.y0 as usize, f.w as usize);
        let mut border = f64::INFINITY;
        for (k, row) in px.chunks_exact(ww.max(1)).enumerate() {
            if let (Some(first), Some(last)) = (row.iter().position(|&x| x > 0), row.iter().rposition(|&x| x > 0)) {
                let (u0, u1, v) = (x0 + first, x0 + last, y0 + k);
                let d = (u0 as f64).min((w - 1 - u1) as f64).min(v as f64).min((h - 1 - v) as f64);
                border = border.min(d);
            }
        }
        Ok((px, if border.is_finite() { border } else { f64::NEG_INFINITY }))
    }
}

impl MomentSource for FrameSource {
    fn moments(&self, _target: &Target, _c_t_o: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        let frame = self.camera.lock().map_err(|_| SourceError::Frame("the camera lock is poisoned".into()))?.frame();
        let frame = frame.map_err(|e| SourceError::Frame(e.to_string()))?;
        if (frame.width, frame.height) != (self.cam.width, self.cam.height) {
            return Err(SourceError::Frame(format!(
                "a {} x {} frame from a camera calibrated at {} x {}",
                frame.width, frame.height, self.cam.width, self.cam.height
            )));
        }
        if let Ok(mut c) = self.captured_at.lock() {
            *c = Some(frame.captured_at);
        }
        let full = f64::from((1u32 << frame.significant_bits) - 1);
        let mut guard = self.pipeline.lock().map_err(|_| SourceError::Frame("the pipeline lock is poisoned".into()))?;
        let pipeline = guard.get_or_insert_with(|| {
            let cfg = self.config.unwrap_or_else(|| {
                let mut cfg = PipelineConfig::new(self.black_level * full, full);
                cfg.distortion = self.distortion;
                cfg
            });
            let mut p = Pipeline::new(cfg, self.cam);
            if let Some(seed) = self.seed_px {
                p.seed(seed);
            }
            p
        });
        let (out, region) = match pipeline.process(&frame.view(), order) {
            Ok((m, region)) => {
                *self.last.lock().expect("frame info lock") = Some(FrameInfo { sequence: frame.sequence, border_px: region.border_px });
                (Ok(m), Some(region))
            }
            Err(SegmentError::BadFrame(e)) => return Err(SourceError::Frame(e)),
            Err(e) => {
                *self.last.lock().expect("frame info lock") = None;
                (Err(SourceError::LostTarget(e.to_string())), None)
            }
        };
        // Kept (moved, not copied) for the report's and the MCAP's images.
        if let Ok(mut s) = self.segmented.lock() {
            *s = Some((frame, region));
        }
        out
    }

    fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    fn image_border_px(&self) -> Option<f64> {
        self.last().map(|l| l.border_px)
    }

    fn last_segmented(&self) -> Option<SegmentedImage> {
        let s = self.segmented.lock().ok()?;
        let (f, region) = s.as_ref()?;
        Some(segmented_image(f, region.as_ref()))
    }

    /// The last frame's capture time, as its camera dated it on this host's clock.
    fn capture_time(&self) -> Option<Instant> {
        *self.captured_at.lock().ok()?
    }
}
