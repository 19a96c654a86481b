//! `cargo bench --bench realistic`: the realistic camera per frame, on the
//! frames of Task 1 as the loop takes them. Task 1 (`nn`, realistic JAI
//! camera, simulated PUMA 260) is run once, recording the camera poses the
//! loop imaged; the benchmarks replay them in order, cyclically, through a
//! fresh camera (which shares the lens's per-pixel statics with the
//! cameras before it in the process, as the runs of a sweep do: the first
//! cycle builds them):
//!
//! - `realistic render`: [`RealisticCamera::capture`], the frame rendered
//!   over the window the tracker searches (the whole sensor when it acquires),
//!   with the scene, motion blur, distortion, optical blur, vignetting,
//!   noise and quantization; the segmentation runs untimed;
//! - `realistic segment`: [`RealisticCamera::segment`] of those frames, the
//!   image pipeline to the moments of the order the loop asks (11 for the
//!   shipped re-centred networks: the hardware path's per-frame cost); the
//!   rendering runs untimed;
//! - `ideal cpu render (baseline)`: the ideal camera's CPU rasterizer at the
//!   servo's samples per pixel, render and moments of the same poses.
//!
//! Each figure is per frame, on one core; the ratios to the baseline are
//! printed at the end, from one pass over the run timed by the thread's CPU
//! clock (`CLOCK_THREAD_CPUTIME_ID`, which other processes on a busy
//! machine do not inflate) as well as by the wall clock.

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_core::moments::Moments;
use moment_servo_core::servo::{Method, Servo};
use moment_servo_core::source::{MomentSource, SERVO_SUPERSAMPLE, SourceError};
use moment_servo_core::target::Target;
use moment_servo_sim::assemble::{RunSpec, SimRun};
use moment_servo_sim::render::{CpuRenderer, RealisticCamera};
use moment_servo_vision::sensor::CameraModel;
use moment_servo_workbench::resolve::{self, Imaging};
use moment_servo_workbench::scene::Scene;
use nalgebra::Isometry3;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The realistic camera, recording the poses it is asked to image and the
/// order of the moments asked.
struct Recorder<'a> {
    cam: &'a RealisticCamera,
    poses: Mutex<Vec<Isometry3<f64>>>,
    order: Mutex<usize>,
}

impl MomentSource for Recorder<'_> {
    fn moments(&self, t: &Target, p: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
        self.poses.lock().unwrap().push(*p);
        *self.order.lock().unwrap() = order;
        self.cam.moments(t, p, order)
    }
    fn intrinsics(&self) -> &moment_servo_core::camera::Intrinsics {
        self.cam.intrinsics()
    }
    fn image_border_px(&self) -> Option<f64> {
        self.cam.image_border_px()
    }
}

fn camera(scene: &Scene) -> RealisticCamera {
    let CameraModel::Realistic(m) = resolve::camera_model(scene, Imaging::Auto, false) else { panic!("task1 images with the JAI model") };
    RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target).expect("task1's camera")
}

/// Task 1's loop poses (the desired view first, as the loop images it) and
/// the order of the moments it takes of each frame.
fn task1_poses() -> (Scene, Vec<Isometry3<f64>>, usize) {
    let run = SimRun::new(Scene::shipped("task1").unwrap(), RunSpec::new(Method::NN, Imaging::Auto)).expect("task1 assembles");
    let cam = camera(&run.scene);
    let rec = Recorder { cam: &cam, poses: Mutex::new(Vec::new()), order: Mutex::new(0) };
    let servo = Servo::new(run.scene.servo_config(Method::NN), &run.scene.target, &rec, run.tilt_estimator(), &run.scene.desired.c_t_o)
        .expect("task1's loop");
    let mut plant = run.plant().expect("task1's arm");
    let out = servo.run(&mut plant, |_| {});
    eprintln!("task1: {} after {} steps ({:.2} s simulated)", out.reason.name(), out.steps, out.t_s);
    let order = rec.order.into_inner().unwrap();
    eprintln!("moments of order {order} per frame");
    (run.scene, rec.poses.into_inner().unwrap(), order)
}

/// The calling thread's CPU time.
fn thread_cpu() -> Duration {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec it is given, nothing else.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Replays `poses` through `cam` for `iters` frames, cyclically (a fresh
/// camera each cycle), and returns the time spent in render and in segment
/// by `clock`.
fn replay_by(scene: &Scene, poses: &[Isometry3<f64>], order: usize, iters: u64, clock: &dyn Fn() -> Duration) -> (Duration, Duration) {
    let (mut tr, mut ts) = (Duration::ZERO, Duration::ZERO);
    let mut cam = camera(scene);
    for k in 0..iters as usize {
        if k > 0 && k % poses.len() == 0 {
            cam = camera(scene);
        }
        let t0 = clock();
        let f = cam.capture(&scene.target, &poses[k % poses.len()]).expect("a frame");
        let t1 = clock();
        let _ = std::hint::black_box(cam.segment(f, order));
        ts += clock() - t1;
        tr += t1 - t0;
    }
    (tr, ts)
}

fn wall() -> Duration {
    thread_local!(static T0: Instant = Instant::now());
    T0.with(|t| t.elapsed())
}

fn replay(scene: &Scene, poses: &[Isometry3<f64>], order: usize, iters: u64) -> (Duration, Duration) {
    replay_by(scene, poses, order, iters, &wall)
}

fn bench(c: &mut Criterion) {
    let (scene, poses, order) = task1_poses();
    let mut g = c.benchmark_group("realistic_task1_per_frame");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.bench_function("realistic render", |b| b.iter_custom(|n| replay(&scene, &poses, order, n).0));
    g.bench_function("realistic segment", |b| b.iter_custom(|n| replay(&scene, &poses, order, n).1));
    let cpu = CpuRenderer::new(scene.camera, SERVO_SUPERSAMPLE).expect("valid camera");
    let r = moment_servo_sim::render::Renderer::Cpu(cpu);
    let mut k = 0usize;
    g.bench_function("ideal cpu render (baseline)", |b| {
        b.iter(|| {
            k += 1;
            std::hint::black_box(r.moments(&scene.target, &poses[k % poses.len()], order))
        })
    });
    g.finish();
    // The same figures once more over one pass of the run, for the ratios,
    // by the wall clock and by the thread's CPU clock.
    let per = |d: Duration| d.as_secs_f64() * 1e3 / poses.len() as f64;
    for (name, clock) in [("wall", &wall as &dyn Fn() -> Duration), ("thread cpu", &thread_cpu)] {
        let (tr, ts) = replay_by(&scene, &poses, order, poses.len() as u64, clock);
        let t0 = clock();
        for p in &poses {
            let _ = std::hint::black_box(r.moments(&scene.target, p, order));
        }
        let ti = clock() - t0;
        eprintln!(
            "{name} clock, one pass of {} frames, per frame: render {:.3} ms, segment {:.3} ms, ideal cpu render {:.3} ms; \
             ratios to the ideal: render {:.2}, segment {:.2}",
            poses.len(),
            per(tr),
            per(ts),
            per(ti),
            per(tr) / per(ti),
            per(ts) / per(ti)
        );
    }
    let cam = camera(&scene);
    let px: usize = poses
        .iter()
        .map(|p| {
            let f = cam.capture(&scene.target, p).expect("a frame");
            let n = (f.w * f.h) as usize;
            let _ = cam.segment(f, order);
            n
        })
        .sum();
    eprintln!("mean window {:.0} px of the sensor's {}", px as f64 / poses.len() as f64, scene.camera.width * scene.camera.height);
    let t0 = thread_cpu();
    let _ = std::hint::black_box(camera(&scene));
    eprintln!("a camera made in {:.1} ms (thread cpu)", (thread_cpu() - t0).as_secs_f64() * 1e3);
}

criterion_group!(benches, bench);
criterion_main!(benches);
