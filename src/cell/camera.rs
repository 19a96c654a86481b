//! The simulator's camera server: each request gets the target imaged at the
//! simulated arm's pose at the frame's capture, in the wire format of
//! `moment_servo_arm::sim_camera`: through the scene's camera model (the
//! realistic camera's frames, Mono8) or the ideal camera (the CPU
//! rasterizer's coverage).
//!
//! **Time.** The arm's driver records the camera's pose every servo cycle
//! ([`PoseHistory`]), so a frame can be captured in the past: a request at
//! t_req is answered with the frame captured at t_cap = t_req - L_k, L_k =
//! L + J (2 r_k - 1) (clamped at 0; r_k uniform in [0, 1) from a SplitMix64
//! seeded by the frame's sequence k; and never before the last frame's
//! capture), as a camera whose pipeline delivers frames L late ([`CameraTiming`]).
//! Every `slow_every`-th frame is held `slow` longer before it leaves, which
//! makes its step slow. The frame's age at sending, t_send - t_cap, goes on
//! the wire, and the controller dates the frame by it.

use moment_servo_arm::CameraError;
use moment_servo_arm::sim_camera::{REQUEST, encode_frame};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::rng::SplitMix64;
use moment_servo_core::source::MomentSource;
use moment_servo_core::target::Target;
use moment_servo_sim::render::{RealisticCamera, RenderError, Renderer, RendererKind};
use moment_servo_sim::world::SimWorld;
use moment_servo_vision::frame::{Frame, Pixels};
use nalgebra::Isometry3;
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A running sim camera server.
pub struct SimCameraHandle {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl SimCameraHandle {
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for SimCameraHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// How the sim camera makes its frames.
pub enum SimImaging {
    /// The ideal camera: the CPU rasterizer's coverage (Mono8).
    Ideal(Box<Renderer>),
    /// The scene's camera model: the realistic camera's whole frames, the
    /// exposure spanning the poses the arm really went through, and frame
    /// k's noise drawn for frame number k (sequences from 1), as an
    /// in-process run numbers its frames after the desired view's 0. Mono8
    /// for a model of 8 bits, else Mono16.
    Realistic(Box<RealisticCamera>),
}

/// When the sim camera's frames are captured and answered (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraTiming {
    /// L: how old a frame is when its request comes.
    pub latency: Duration,
    /// J: L varies by up to this either way, uniformly.
    pub jitter: Duration,
    /// Every `slow_every`-th frame (0: none) leaves `slow` late.
    pub slow_every: u64,
    pub slow: Duration,
    /// The seed of the jitter's generator.
    pub seed: u64,
}

impl Default for CameraTiming {
    /// Frames of the moment of the request, answered at once.
    fn default() -> Self {
        Self { latency: Duration::ZERO, jitter: Duration::ZERO, slow_every: 0, slow: Duration::ZERO, seed: 1 }
    }
}

impl CameraTiming {
    /// L_k = max(0, L + J (2 r_k - 1)), r_k the first draw of SplitMix64 seeded
    /// with the seed and the frame's sequence k.
    pub fn latency_of(&self, sequence: u64) -> Duration {
        if self.jitter.is_zero() {
            return self.latency;
        }
        let r = SplitMix64::new(self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ sequence).next_f64();
        let l = self.latency.as_secs_f64() + self.jitter.as_secs_f64() * (2.0 * r - 1.0);
        Duration::from_secs_f64(l.max(0.0))
    }
}

/// The camera's pose c_T_o over the last `span`, one sample per servo cycle
/// (the driver records it), so a frame can be captured in the past.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    samples: VecDeque<(Instant, Isometry3<f64>)>,
    span: Duration,
}

impl PoseHistory {
    /// A history that keeps `span` of poses (at least the two newest).
    pub fn new(span: Duration) -> Self {
        Self { samples: VecDeque::new(), span }
    }

    /// Records c_T_o at `t` (samples come in time order).
    pub fn push(&mut self, t: Instant, c_t_o: Isometry3<f64>) {
        self.samples.push_back((t, c_t_o));
        while self.samples.len() > 2 && self.samples.front().is_some_and(|(t0, _)| t.saturating_duration_since(*t0) > self.span) {
            self.samples.pop_front();
        }
    }

    /// c_T_o at `t`: between the samples around it, the translation linear
    /// and the rotation by slerp in the fraction s = (t - t_a) / (t_b - t_a);
    /// before the oldest sample the oldest, after the newest the newest.
    pub fn at(&self, t: Instant) -> Option<Isometry3<f64>> {
        let (&(t_new, newest), &(t_old, oldest)) = (self.samples.back()?, self.samples.front()?);
        if t >= t_new {
            return Some(newest);
        }
        if t <= t_old {
            return Some(oldest);
        }
        let k = self.samples.partition_point(|(ts, _)| *ts <= t);
        let ((ta, a), (tb, b)) = (self.samples[k - 1], self.samples[k]);
        let s = (t - ta).as_secs_f64() / (tb - ta).as_secs_f64().max(1e-12);
        let tr = a.translation.vector.lerp(&b.translation.vector, s);
        Some(Isometry3::from_parts(tr.into(), a.rotation.slerp(&b.rotation, s)))
    }
}

/// Serves frames of `target` made by `imaging` at the poses of `history`
/// (the world's pose where it has none yet), timed by `timing`, to one
/// controller at a time.
pub fn spawn_sim_camera(
    world: Arc<Mutex<SimWorld>>,
    history: Arc<Mutex<PoseHistory>>,
    target: Target,
    imaging: SimImaging,
    timing: CameraTiming,
    bind: SocketAddr,
) -> Result<SimCameraHandle, CameraError> {
    let io = |context| move |source| CameraError::Io { context, source };
    let listener = TcpListener::bind(bind).map_err(io("binding the sim camera"))?;
    listener.set_nonblocking(true).map_err(io("configuring the sim camera listener"))?;
    let addr = listener.local_addr().map_err(io("reading the sim camera's address"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let thread = std::thread::Builder::new()
        .name("sim-camera".into())
        .spawn(move || {
            let mut cam = Served { world, history, target, imaging, timing, start: Instant::now(), sequence: 0, last_capture: None };
            while !st.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((stream, _)) => cam.serve_client(stream, &st),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        })
        .map_err(io("starting the sim camera thread"))?;
    Ok(SimCameraHandle { addr, stop, thread: Some(thread) })
}

/// A renderer for the ideal sim camera: the CPU twin (see `render::RendererKind::Auto`).
pub fn sim_camera_renderer(cam: Intrinsics, supersample: u32) -> Result<Renderer, RenderError> {
    Renderer::new(RendererKind::Cpu, cam, supersample)
}

/// The camera server's state.
struct Served {
    world: Arc<Mutex<SimWorld>>,
    history: Arc<Mutex<PoseHistory>>,
    target: Target,
    imaging: SimImaging,
    timing: CameraTiming,
    /// The origin of the capture times on the wire.
    start: Instant,
    sequence: u64,
    last_capture: Option<Instant>,
}

impl Served {
    fn serve_client(&mut self, mut stream: TcpStream, stop: &AtomicBool) {
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
        let _ = stream.set_nodelay(true);
        let mut req = [0u8; 4];
        while !stop.load(Ordering::SeqCst) {
            match stream.read_exact(&mut req) {
                Ok(()) if &req == REQUEST => {}
                Ok(()) => return, // not our protocol: drop the client
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
                Err(_) => return,
            }
            let Some(msg) = self.frame(Instant::now()) else { return };
            if stream.write_all(&msg).is_err() {
                return;
            }
        }
    }

    /// The pose at `t`: from the history, else the world's now.
    fn pose_at(&self, t: Instant) -> Option<Isometry3<f64>> {
        match self.history.lock().ok()?.at(t) {
            Some(p) => Some(p),
            None => self.world.lock().ok().map(|w| w.c_t_o()),
        }
    }

    /// The frame message answering a request at `t_req` (module doc).
    fn frame(&mut self, t_req: Instant) -> Option<Vec<u8>> {
        self.sequence += 1;
        let k = self.sequence;
        let t_cap = t_req.checked_sub(self.timing.latency_of(k)).unwrap_or(t_req);
        let t_cap = self.last_capture.map_or(t_cap, |l| t_cap.max(l));
        self.last_capture = Some(t_cap);
        let c_t_o = self.pose_at(t_cap)?;
        let poses = match &self.imaging {
            SimImaging::Realistic(cam) => self.exposure_poses(cam, t_cap, &c_t_o),
            SimImaging::Ideal(_) => vec![c_t_o],
        };
        let frame = render_frame(&self.imaging, &self.target, &poses, k, t_cap)?;
        if self.timing.slow_every > 0 && k.is_multiple_of(self.timing.slow_every) {
            std::thread::sleep(self.timing.slow);
        }
        let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let (capture_ns, age_ns) = (ns(t_cap.saturating_duration_since(self.start)), ns(t_cap.elapsed()));
        Some(encode_frame(&frame, capture_ns, age_ns))
    }

    /// The poses the exposure spans, as the realistic camera spreads them
    /// in process (`RealisticCamera`'s motion over the exposure), but from
    /// the poses the arm went through: c_T_o at t_cap first, then m poses at
    /// t_cap - (j + 1/2) / m exposure, m the pixels the target's centre
    /// moved over the exposure (1 to 8; one pose when under a pixel).
    fn exposure_poses(&self, cam: &RealisticCamera, t_cap: Instant, c_t_o: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
        let exposure = Duration::from_secs_f64(cam.model().exposure_s.min(cam.period_s).max(0.0));
        let k = cam.intrinsics();
        let proj = |p: &Isometry3<f64>| {
            let c = p.translation.vector;
            nalgebra::Vector2::new(k.px * c.x / c.z, k.py * c.y / c.z)
        };
        let Some(before) = t_cap.checked_sub(exposure).and_then(|t| self.pose_at(t)) else { return vec![*c_t_o] };
        let m = ((proj(c_t_o) - proj(&before)).norm().ceil() as usize).clamp(1, 8);
        if m == 1 {
            return vec![*c_t_o];
        }
        (0..m).filter_map(|j| t_cap.checked_sub(exposure.mul_f64((j as f64 + 0.5) / m as f64)).and_then(|t| self.pose_at(t))).collect()
    }
}

/// Frame `k` of `target` at `poses` (c_T_o at the capture first, then the
/// poses over the exposure for the realistic camera), dated `t_cap`: the
/// ideal camera's coverage as Mono8, or the realistic camera's frame (Mono8
/// when of at most 8 bits); a view the model cannot render (the target
/// behind the camera) is a dark frame, which the pipeline reads as lost.
pub fn render_frame(imaging: &SimImaging, target: &Target, poses: &[Isometry3<f64>], k: u64, t_cap: Instant) -> Option<Frame> {
    let c_t_o = poses.first()?;
    match imaging {
        SimImaging::Ideal(r) => {
            let img = r.render(target, c_t_o).unwrap_or_else(|_| {
                let cam = r.intrinsics();
                image::GrayImage::new(cam.width, cam.height)
            });
            let (w, h) = img.dimensions();
            Frame::new(w, h, Pixels::Mono8(img.into_raw()), 8, t_cap, k).ok()
        }
        SimImaging::Realistic(cam) => {
            let cam_px = *cam.intrinsics();
            match cam.render(target, poses, None, k) {
                Ok(f) => mono8(f, t_cap),
                Err(_) => Frame::new(
                    cam_px.width,
                    cam_px.height,
                    Pixels::Mono8(vec![0; cam_px.width as usize * cam_px.height as usize]),
                    8,
                    t_cap,
                    k,
                )
                .ok(),
            }
        }
    }
}

/// A realistic frame of at most 8 bits as a Mono8 frame dated `t_cap`; a
/// deeper one as it is.
fn mono8(f: Frame, t_cap: Instant) -> Option<Frame> {
    let (w, h, seq, bits) = (f.w, f.h, f.sequence, f.significant_bits);
    let pixels = match f.pixels {
        Pixels::Mono16(p) if bits <= 8 => Pixels::Mono8(p.iter().map(|&x| x.min(255) as u8).collect()),
        p => p,
    };
    Frame::new(w, h, pixels, bits, t_cap, seq).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn the_history_interpolates_between_cycles_and_holds_its_ends() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let pose = |x: f64| Isometry3::from_parts(Translation3::new(x, 0.0, 0.2), UnitQuaternion::identity());
        let mut h = PoseHistory::new(ms(10));
        assert!(h.at(t0).is_none());
        for k in 0..10u32 {
            h.push(t0 + ms(2) * k, pose(f64::from(k)));
        }
        // 10 ms kept: the samples at 8..18 ms.
        assert_eq!(h.samples.len(), 6);
        assert_eq!(h.at(t0).unwrap(), pose(4.0));
        assert!((h.at(t0 + ms(13)).unwrap().translation.x - 6.5).abs() < 1e-9);
        assert_eq!(h.at(t0 + ms(40)).unwrap(), pose(9.0));
    }

    #[test]
    fn the_latency_jitters_within_its_bounds_by_the_frame_s_sequence() {
        let t = CameraTiming { latency: Duration::from_millis(60), jitter: Duration::from_millis(10), ..CameraTiming::default() };
        let l: Vec<f64> = (1..=200).map(|k| t.latency_of(k).as_secs_f64()).collect();
        assert!(l.iter().all(|x| (0.05..=0.07).contains(x)));
        let mean = l.iter().sum::<f64>() / l.len() as f64;
        assert!((mean - 0.06).abs() < 0.002, "{mean}");
        assert_eq!(t.latency_of(7), t.latency_of(7));
        assert_eq!(CameraTiming::default().latency_of(3), Duration::ZERO);
    }
}
