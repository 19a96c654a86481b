//! The renderers against the exact projected polygon, and against each other.
//! The wgpu tests need an adapter and fail without one (CI installs Mesa's
//! lavapipe): they never skip.

#[path = "../crates/core/tests/common/mod.rs"]
mod common;
use moment_servo_vision::{Density, FrameView, ImageMoments};

use common::Rng;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::{Target, TargetError};
use moment_servo_sim::render::{CpuRenderer, GpuRenderer, Renderer, RendererKind};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::sync::OnceLock;

/// One wgpu renderer per supersampling, set up once for the whole test binary.
fn gpu(s: u32) -> &'static Renderer {
    static G1: OnceLock<Renderer> = OnceLock::new();
    static G4: OnceLock<Renderer> = OnceLock::new();
    let cell = if s == 1 { &G1 } else { &G4 };
    cell.get_or_init(|| Renderer::Gpu(GpuRenderer::new(Intrinsics::default(), s).unwrap_or_else(|e| panic!("wgpu renderer: {e}"))))
}

fn cpu(s: u32) -> Renderer {
    Renderer::Cpu(CpuRenderer::new(Intrinsics::default(), s).unwrap())
}

/// A random pose c_T_o: depth z, tilt up to `tilt_deg` about a random in-plane
/// axis, any rotation about the normal, centroid anywhere within `margin` of
/// the image border (normalized), so the whole target stays in view.
fn pose(rng: &mut Rng, z: f64, tilt_deg: f64, reach: f64) -> Isometry3<f64> {
    let cam = Intrinsics::default();
    let dir = rng.uniform(0.0, std::f64::consts::TAU);
    let axis = Unit::new_normalize(Vector3::new(dir.cos(), dir.sin(), 0.0));
    let rot = UnitQuaternion::from_axis_angle(&axis, rng.uniform(0.0, tilt_deg).to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.uniform(-std::f64::consts::PI, std::f64::consts::PI));
    let (hx, hy) = (reach * cam.u0 / cam.px, reach * cam.v0 / cam.py);
    let t = Vector3::new(rng.uniform(-hx, hx) * z, rng.uniform(-hy, hy) * z, z);
    Isometry3::from_parts(Translation3::from(t), rot)
}

/// Errors of rendered against exact: |da|/a, |dx_g| px, |dy_g| px, |dalpha| deg.
fn errors(src: &dyn MomentSource, target: &Target, c_t_o: &Isometry3<f64>) -> [f64; 4] {
    let cam = Intrinsics::default();
    let exact = CentralMoments::from_raw(&ExactCamera { cam }.moments(target, c_t_o, 2).unwrap()).unwrap();
    let got = CentralMoments::from_raw(&src.moments(target, c_t_o, 2).unwrap()).unwrap();
    let mut da = got.alpha().unwrap() - exact.alpha().unwrap();
    if da > std::f64::consts::FRAC_PI_2 {
        da -= std::f64::consts::PI;
    } else if da < -std::f64::consts::FRAC_PI_2 {
        da += std::f64::consts::PI;
    }
    [
        (got.area() - exact.area()).abs() / exact.area(),
        (got.xg() - exact.xg()).abs() * cam.px,
        (got.yg() - exact.yg()).abs() * cam.py,
        da.abs().to_degrees(),
    ]
}

fn worst_and_rms(src: &dyn MomentSource, depth: (f64, f64), n: usize, seed: u64) -> ([f64; 4], [f64; 4]) {
    let mut rng = Rng(seed);
    let (mut worst, mut sq) = ([0.0f64; 4], [0.0f64; 4]);
    let targets = [Target::star().unwrap(), Target::whale().unwrap()];
    for k in 0..n {
        let z = rng.uniform(depth.0, depth.1);
        let p = pose(&mut rng, z, 40.0, 0.6);
        let e = errors(src, &targets[k % 2], &p);
        for q in 0..4 {
            worst[q] = worst[q].max(e[q]);
            sq[q] += e[q] * e[q];
        }
    }
    (worst, sq.map(|s| (s / n as f64).sqrt()))
}

fn f4(v: &[f64; 4]) -> String {
    format!("[area {:.2e}, xg {:.3} px, yg {:.3} px, alpha {:.3} deg]", v[0], v[1], v[2], v[3])
}

fn check_against_exact(name: &str, s4: &dyn MomentSource, s1: &dyn MomentSource) {
    // At the desired pose's size (depth 0.1 m), anti-aliased.
    let (w, r) = worst_and_rms(s4, (0.1, 0.1), 40, 7);
    eprintln!("{name} 4x4 at 0.1 m: worst {}; rms {}", f4(&w), f4(&r));
    assert!(w[0] < 5e-3 && w[1] < 0.05 && w[2] < 0.05 && w[3] < 0.1, "{name}: {w:?}");
    // Anti-aliased closer than binary, over depths 0.1 - 0.6 m.
    let (w4, r4) = worst_and_rms(s4, (0.1, 0.6), 40, 8);
    let (w1, r1) = worst_and_rms(s1, (0.1, 0.6), 40, 8);
    eprintln!("{name} 0.1-0.6 m: 4x4 worst {} rms {}; binary worst {} rms {}", f4(&w4), f4(&r4), f4(&w1), f4(&r1));
    for q in 0..4 {
        assert!(r4[q] < r1[q], "{name}: anti-aliased not closer than binary in quantity {q}: {r4:?} vs {r1:?}");
    }
}

#[test]
fn cpu_moments_match_exact_projection() {
    check_against_exact("cpu", &cpu(4), &cpu(1));
}

#[test]
fn wgpu_moments_match_exact_projection() {
    check_against_exact("wgpu", gpu(4), gpu(1));
}

#[test]
fn wgpu_and_cpu_images_agree() {
    let mut rng = Rng(99);
    let targets = [Target::star().unwrap(), Target::whale().unwrap()];
    let mut worst = 0.0f64;
    for s in [1, 4] {
        let c = cpu(s);
        for k in 0..20 {
            let z = rng.uniform(0.1, 0.6);
            let p = pose(&mut rng, z, 40.0, 0.6);
            let (a, b) = (gpu(s).render(&targets[k % 2], &p).unwrap(), c.render(&targets[k % 2], &p).unwrap());
            let differ = a.as_raw().iter().zip(b.as_raw()).filter(|(x, y)| x != y).count();
            let frac = differ as f64 / a.as_raw().len() as f64;
            worst = worst.max(frac);
            assert!(frac <= 1e-3, "supersample {s}, pose {k}: {differ} pixels differ ({:.3} %)", 100.0 * frac);
        }
    }
    eprintln!("wgpu vs cpu: worst fraction of differing pixels {:.4} %", 100.0 * worst);
}

#[test]
fn auto_takes_the_cpu_over_a_software_adapter() {
    let gpu = GpuRenderer::new(Intrinsics::default(), 1).unwrap();
    let r = Renderer::new(RendererKind::Auto, Intrinsics::default(), 1).unwrap();
    let want = if gpu.is_software() { "cpu" } else { "wgpu" };
    assert!(r.describe().starts_with(want), "{} on {}", r.describe(), gpu.adapter_name());
}

#[test]
fn bad_inputs_are_errors() {
    let star = Target::star().unwrap();
    let behind = Isometry3::from_parts(Translation3::new(0.0, 0.0, -0.1), UnitQuaternion::identity());
    assert!(cpu(1).render(&star, &behind).is_err());
    assert!(gpu(1).render(&star, &behind).is_err());
    let mut cam = Intrinsics { px: f64::NAN, ..Intrinsics::default() };
    assert!(CpuRenderer::new(cam, 1).is_err());
    assert!(GpuRenderer::new(cam, 1).is_err());
    cam = Intrinsics { width: 0, ..Intrinsics::default() };
    assert!(CpuRenderer::new(cam, 1).is_err());
    assert!(CpuRenderer::new(Intrinsics::default(), 0).is_err());
    let dir = std::env::temp_dir().join(format!("moment-servo-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let empty = dir.join("empty.png");
    image::GrayImage::new(8, 8).save(&empty).unwrap();
    assert!(matches!(Target::from_mask_png(&empty, 0.01, 0.01), Err(TargetError::EmptyMask { .. })));
    let junk = dir.join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    assert!(matches!(Target::from_mask_png(&junk, 0.01, 0.01), Err(TargetError::MaskRead { .. })));
    assert!(matches!(Target::from_mask_png(&junk, f64::NAN, 0.01), Err(TargetError::MaskSize { .. })));
}

#[test]
fn mask_targets_render_alike_on_both_renderers() {
    // A mask drawn from the star's own outline: its rendered moments must be
    // close to the polygon star's.
    let dir = std::env::temp_dir().join(format!("moment-servo-mask-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let star = Target::star().unwrap();
    let (size, n) = (0.02, 400u32);
    let top = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), UnitQuaternion::identity());
    let cam = Intrinsics {
        width: n,
        height: n,
        px: n as f64 / size,
        py: n as f64 / size,
        u0: (n as f64 - 1.0) / 2.0,
        v0: (n as f64 - 1.0) / 2.0,
    };
    let img = CpuRenderer::new(cam, 1).unwrap().render(&star, &top).unwrap();
    let png = dir.join("star_mask.png");
    img.save(&png).unwrap();
    let mask = Target::from_mask_png(&png, size, size).unwrap();
    let p = Isometry3::from_parts(Translation3::new(0.004, -0.003, 0.12), UnitQuaternion::from_euler_angles(0.3, -0.2, 0.5));
    let (a, b) = (gpu(4).render(&mask, &p).unwrap(), cpu(4).render(&mask, &p).unwrap());
    let differ = a.as_raw().iter().zip(b.as_raw()).filter(|(x, y)| x != y).count();
    assert!(differ as f64 <= 1e-3 * a.as_raw().len() as f64, "{differ} pixels differ");
    let exact = CentralMoments::from_raw(&ExactCamera { cam: Intrinsics::default() }.moments(&star, &p, 2).unwrap()).unwrap();
    let got = CentralMoments::from_raw(&cpu(4).moments(&mask, &p, 2).unwrap()).unwrap();
    assert!((got.area() - exact.area()).abs() < 0.01 * exact.area());
    assert!((got.xg() - exact.xg()).abs() * 1081.0 < 0.2);
}

/// `render SCENE --at initial|desired` draws the task views (the paper's
/// Figs. 10, 14, 18, 22); their moments are the scene's features.
#[test]
fn render_draws_each_tasks_views() {
    use moment_servo_core::moments::Moments;
    use moment_servo_workbench::scene::Scene;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("moment-servo-views-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for t in 1..=4 {
        let scene_path = root.join(format!("scenes/task{t}.toml"));
        let scene = Scene::load(&scene_path).unwrap();
        for (at, pose) in [("initial", &scene.initial), ("desired", &scene.desired)] {
            let png = dir.join(format!("task{t}_{at}.png"));
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_moment-servo"))
                .arg("render")
                .arg(&scene_path)
                .args(["--at", at, "--ideal-camera", "--renderer", "cpu", "--out"])
                .arg(&png)
                .output()
                .unwrap();
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let img = image::open(&png).unwrap().to_luma8();
            let view = FrameView::mono8(img.width() as usize, img.height() as usize, img.as_raw());
            let mu = CentralMoments::from_raw(&Moments::from_image(&view, &scene.camera, Density::Grey, 2).unwrap()).unwrap();
            let exact =
                CentralMoments::from_raw(&ExactCamera { cam: scene.camera }.moments(&scene.target, &pose.c_t_o, 2).unwrap()).unwrap();
            assert!((mu.xg() - exact.xg()).abs() * scene.camera.px < 0.1, "task{t} {at} x_g");
            assert!((mu.yg() - exact.yg()).abs() * scene.camera.py < 0.1, "task{t} {at} y_g");
            assert!((mu.area() - exact.area()).abs() < 0.01 * exact.area(), "task{t} {at} area");
        }
    }
}

/// Without `--ideal-camera` a task scene is imaged by its own camera, the
/// realistic one: the card on a textured, cluttered table, and the pipeline
/// finds the target where it projects.
#[test]
fn render_images_a_scene_with_its_camera() {
    use moment_servo_workbench::scene::Scene;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("moment-servo-scene-camera-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_path = root.join("scenes/task3.toml");
    let scene = Scene::load(&scene_path).unwrap();
    let png = dir.join("task3_initial.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .arg("render")
        .arg(&scene_path)
        .args(["--at", "initial", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("realistic JAI CM-030 GE"), "{err}");
    // The table fills most of the frame: far from the ideal image's black.
    let img = image::open(&png).unwrap().to_luma8();
    let lit = img.pixels().filter(|p| p.0[0] > 20).count();
    assert!(lit > img.len() / 2, "{lit} of {} pixels above 20 DN", img.len());
    // "segmented: N px at (u, v) px, ...": the target's centroid within 1 px of its projection's.
    let at = err.split("segmented: ").nth(1).and_then(|s| s.split(" at (").nth(1)).expect("the segmentation line");
    let uv: Vec<f64> = at.split(") px").next().unwrap().split(", ").map(|x| x.parse().unwrap()).collect();
    let exact =
        CentralMoments::from_raw(&ExactCamera { cam: scene.camera }.moments(&scene.target, &scene.initial.c_t_o, 1).unwrap()).unwrap();
    // Projected through the lens (the segmented centroid is in the frame's distorted pixels).
    let moment_servo_vision::sensor::CameraModel::Realistic(m) =
        moment_servo_workbench::resolve::camera_model(&scene, moment_servo_workbench::resolve::Imaging::Auto, false)
    else {
        panic!("task3 images with the realistic camera")
    };
    let q = m.distortion.project(&scene.camera, moment_servo_core::camera::NormalizedPoint::new(exact.xg(), exact.yg()));
    assert!((uv[0] - q.u).hypot(uv[1] - q.v) < 1.0, "segmented at {uv:?}, projected at ({:.1}, {:.1})", q.u, q.v);
}
