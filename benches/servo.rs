//! `cargo bench --bench servo`: one whole simulated servo run, everything
//! included: rapier at 1 kHz, the camera image (CPU rasterizer at the servo's
//! 15 x 15 samples per pixel, what `run` uses where no hardware GPU is),
//! image moments to order 11, the network with its reference views, features,
//! interaction matrix, law and inverse kinematics, every 50 ms.
//!
//! - `task1_nn`: Task 1 with `nn`, to convergence (about 16 s simulated).
//! - `task1_nn_exact_camera`: the same with the analytic camera (no
//!   pixels), the baseline that shows what the rasterizer costs.
//!
//! Each bench prints its real-time factor, simulated seconds over wall
//! seconds (the issue asks for at least 20 on this machine).

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_core::estimator::{NetFile, NnTilt};
use moment_servo_core::servo::{Method, Servo, StopReason};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_sim::render::{Renderer, RendererKind, SERVO_SUPERSAMPLE};
use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
use moment_servo_workbench::scene::Scene;
use std::path::Path;
use std::time::Instant;

fn one_run(scene: &Scene, src: &dyn MomentSource, nn: &NnTilt) -> f64 {
    let config = scene.servo_config(Method::NN);
    let servo = Servo::new(config, &scene.target, src, Some(nn), &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(scene, SimConfig::default()).unwrap());
    let out = servo.run(&mut plant, |_| {});
    assert_eq!(out.reason, StopReason::Converged, "{}", out.detail);
    out.t_s
}

fn servo(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let nn = NnTilt::new(NetFile::read(&root.join("scenes/nets/star.json")).unwrap()).unwrap();
    let cpu = Renderer::new(RendererKind::Cpu, scene.camera, SERVO_SUPERSAMPLE).unwrap();
    let exact = ExactCamera { cam: scene.camera };
    let mut g = c.benchmark_group("servo");
    g.sample_size(10);
    for (name, src) in [("task1_nn", &cpu as &dyn MomentSource), ("task1_nn_exact_camera", &exact)] {
        let t0 = Instant::now();
        let sim_s = one_run(&scene, src, &nn);
        let wall = t0.elapsed().as_secs_f64();
        eprintln!("{name}: {sim_s:.2} s simulated in {wall:.3} s wall: {:.1} x real time", sim_s / wall);
        g.bench_function(name, |b| b.iter(|| one_run(&scene, src, &nn)));
    }
    g.finish();
}

criterion_group!(benches, servo);
criterion_main!(benches);
