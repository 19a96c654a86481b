//! The aravis camera source against `arv-fake-gv-camera-0.8` (Debian
//! `aravis-tools`), a simulated GigE Vision camera, on loopback.
//!
//! GigE Vision fixes the control port (GVCP, UDP 3956) and the fake camera only
//! listens on a real interface address, so it runs on 127.0.0.1:3956; this file
//! holds one test so that no two fake cameras compete for the port.
#![cfg(feature = "camera-aravis")]

use moment_servo_arm::aravis_camera::{AravisCamera, AravisConfig, MonoFormat};
use moment_servo_arm::camera_uri::open_camera;
use moment_servo_arm::{Camera, CameraError, Pixels};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const TOOL: &str = "arv-fake-gv-camera-0.8";

fn find_tool() -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join(TOOL)).find(|f| f.is_file()))
}

/// The fake camera process; killed and reaped on drop.
struct FakeCamera(Child);

impl Drop for FakeCamera {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn open_retrying(cfg: &AravisConfig) -> Result<AravisCamera, CameraError> {
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        match AravisCamera::open(cfg) {
            Ok(c) => return Ok(c),
            Err(e) if Instant::now() > until => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

#[test]
fn aravis_source_reads_mono8_and_mono16_frames_from_the_fake_gige_camera() {
    let Some(tool) = find_tool() else {
        // Not silently green in CI: .ci/run installs aravis-tools and sets this.
        assert!(std::env::var_os("MS_REQUIRE_ARAVIS").is_none(), "{TOOL} not found but MS_REQUIRE_ARAVIS is set");
        eprintln!("skipped: {TOOL} not installed (Debian package aravis-tools)");
        return;
    };
    let serial = format!("MS{}", std::process::id());
    let _fake = FakeCamera(
        Command::new(tool)
            .args(["-i", "127.0.0.1", "-s", &serial])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting the fake camera"),
    );
    let mut cfg = AravisConfig::new(Some("127.0.0.1".into()));
    cfg.timeout = Duration::from_secs(3);

    let mut cam = open_retrying(&cfg).expect("opening the fake camera");
    eprintln!("aravis: opened '{}'", cam.model().unwrap_or_default());
    let t0 = Instant::now();
    let frames: Vec<_> = (0..5).map(|_| cam.frame().expect("Mono8 frame")).collect();
    let per_frame = t0.elapsed() / 5;
    let f = &frames[0];
    assert!(f.width > 0 && f.height > 0);
    let Pixels::Mono8(px) = &f.pixels else { panic!("asked for Mono8, got {:?}", f.significant_bits) };
    assert_eq!(px.len(), (f.width * f.height) as usize);
    assert_eq!(f.significant_bits, 8);
    let (lo, hi) = px.iter().fold((255u8, 0u8), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    assert!(hi > lo, "a flat image: the pixels were not copied");
    for w in frames.windows(2) {
        assert!(w[1].sequence > w[0].sequence);
        assert!(w[1].captured_at >= w[0].captured_at, "capture times go backwards");
        let (a, b) = (w[0].device_timestamp_ns.unwrap(), w[1].device_timestamp_ns.unwrap());
        assert!(b > a, "device timestamps go backwards: {a} then {b}");
    }
    let age = Instant::now().saturating_duration_since(frames[4].captured_at);
    assert!(age < Duration::from_secs(2), "capture time {age:?} old");
    eprintln!(
        "aravis Mono8: {} x {}, {:.1} ms per frame, pixel range {lo}..{hi}, last frame captured {:.1} ms before it was returned",
        f.width,
        f.height,
        per_frame.as_secs_f64() * 1e3,
        age.as_secs_f64() * 1e3
    );
    drop(cam);

    cfg.format = MonoFormat::Mono16;
    let mut cam = open_retrying(&cfg).expect("reopening the fake camera");
    let f = cam.frame().expect("Mono16 frame");
    let Pixels::Mono16(px) = &f.pixels else { panic!("asked for Mono16, got 8-bit pixels") };
    assert_eq!(px.len(), (f.width * f.height) as usize);
    assert_eq!(f.significant_bits, 16);
    assert!(px.iter().any(|&p| p > 255), "16-bit pixels that fit in 8 bits: not a 16-bit image");
    eprintln!("aravis Mono16: {} x {}, max pixel {}", f.width, f.height, px.iter().max().unwrap());
    drop(cam);

    // The same through a URI, as `run --camera` will open it.
    let mut cam = open_camera("aravis://127.0.0.1?format=mono8").expect("open by URI");
    assert!(matches!(cam.frame().expect("frame").pixels, Pixels::Mono8(_)));
}
