//! The simulator's camera server: each request gets the target imaged at
//! the simulated arm's pose at that moment (the CPU rasterizer), in the wire
//! format of `moment_servo_arm::sim_camera`.

use moment_servo_arm::CameraError;
use moment_servo_arm::sim_camera::{REQUEST, encode_frame};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::MomentSource;
use moment_servo_core::target::Target;
use moment_servo_sim::render::{RenderError, Renderer, RendererKind};
use moment_servo_sim::world::SimWorld;
use moment_servo_vision::frame::{Frame, Pixels};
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

/// Serves frames of `target` seen from the world's camera, rendered by the
/// CPU rasterizer at `supersample`, to one controller at a time.
pub fn spawn_sim_camera(
    world: Arc<Mutex<SimWorld>>,
    target: Target,
    renderer: Renderer,
    bind: SocketAddr,
) -> Result<SimCameraHandle, CameraError> {
    let io = |context| move |source| CameraError::Io { context, source };
    let listener = TcpListener::bind(bind).map_err(io("binding the sim camera"))?;
    listener.set_nonblocking(true).map_err(io("configuring the sim camera listener"))?;
    let addr = listener.local_addr().map_err(io("reading the sim camera's address"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let start = Instant::now();
    let thread = std::thread::Builder::new()
        .name("sim-camera".into())
        .spawn(move || {
            let mut sequence = 0u64;
            while !st.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((stream, _)) => serve_client(stream, &world, &target, &renderer, &st, start, &mut sequence),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        })
        .map_err(io("starting the sim camera thread"))?;
    Ok(SimCameraHandle { addr, stop, thread: Some(thread) })
}

/// A renderer for the sim camera: the CPU twin (see `render::RendererKind::Auto`).
pub fn sim_camera_renderer(cam: Intrinsics, supersample: u32) -> Result<Renderer, RenderError> {
    Renderer::new(RendererKind::Cpu, cam, supersample)
}

fn serve_client(
    mut stream: TcpStream,
    world: &Mutex<SimWorld>,
    target: &Target,
    renderer: &Renderer,
    stop: &AtomicBool,
    start: Instant,
    sequence: &mut u64,
) {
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
        // The pose at the request, then render outside the lock.
        let Ok(c_t_o) = world.lock().map(|w| w.c_t_o()) else { return };
        let ns = start.elapsed().as_nanos() as u64;
        let img = match renderer.render(target, &c_t_o) {
            Ok(img) => img,
            Err(_) => image::GrayImage::new(renderer.intrinsics().width, renderer.intrinsics().height),
        };
        *sequence += 1;
        let (w, h) = img.dimensions();
        let Ok(frame) = Frame::new(w, h, Pixels::Mono8(img.into_raw()), 8, Instant::now(), *sequence) else { return };
        if stream.write_all(&encode_frame(&frame, ns)).is_err() {
            return;
        }
    }
}
