//! `cargo bench --bench frame`: the controller's compute per camera frame,
//! from the image to the joint command, as `run --backend hardware` does it:
//! a Mono8 frame (Task 1's initial view, 656 x 494, rendered once) -> 8-bit
//! grey image and its border distance -> image moments to order 11 (every
//! pixel's square integrated) -> tilt network with its reference views ->
//! features, interaction matrix, law -> checked IK of the arm. A camera that
//! replays the frame and a plant that stays put run the real loop for 50
//! steps; the figure is per step.
//!
//! - `frame_to_command`: the above.
//! - `pose_to_command`: the same loop with the analytic camera (moments of
//!   the projected outline, no image), the baseline in the same run.
//!
//! Each prints its share of the 50 ms control period.

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_arm::frame_source::FrameSource;
use moment_servo_arm::{Camera, CameraError, Frame, Pixels};
use moment_servo_core::estimator::{NetFile, NnTilt};
use moment_servo_core::robot::{IkOptions, Robot};
use moment_servo_core::servo::joint_velocity_for;
use moment_servo_core::servo::{Method, Plant, PlantError, Servo, ServoConfig, StopRules};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_sim::render::{Renderer, RendererKind, SERVO_SUPERSAMPLE};
use moment_servo_workbench::scene::Scene;
use nalgebra::{DVector, Isometry3, Vector6};
use std::path::Path;
use std::time::{Duration, Instant};

const STEPS: usize = 50;

struct Replay(Frame);

impl Camera for Replay {
    fn frame(&mut self) -> Result<Frame, CameraError> {
        Ok(self.0.clone())
    }
}

/// Holds the initial pose; `apply` solves the IK the hardware plant solves.
struct Still {
    robot: Robot,
    q: DVector<f64>,
    w_t_b: Isometry3<f64>,
    w_t_o: Isometry3<f64>,
}

impl Plant for Still {
    fn c_t_o(&self) -> Isometry3<f64> {
        self.b_t_c().inverse() * self.w_t_o
    }
    fn b_t_c(&self) -> Isometry3<f64> {
        self.w_t_b * self.robot.fk(&self.q)
    }
    fn apply(&mut self, u: &Vector6<f64>, dt_s: f64) -> Result<(), PlantError> {
        std::hint::black_box(joint_velocity_for(&self.robot, IkOptions::default(), &self.q, u, dt_s)?);
        Ok(())
    }
    fn stop(&mut self) {}
}

fn steps(servo: &Servo, scene: &Scene) {
    let mut plant = Still { robot: scene.robot.clone(), q: scene.initial.q.clone(), w_t_b: scene.w_t_b, w_t_o: scene.w_t_o };
    let mut n = 0;
    servo.run(&mut plant, |_| n += 1);
    assert_eq!(n, STEPS + 1, "the loop stopped early");
}

fn frame(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let nn = NnTilt::new(NetFile::read(&root.join("scenes/nets/star.json")).unwrap()).unwrap();
    let cpu = Renderer::new(RendererKind::Cpu, scene.camera, SERVO_SUPERSAMPLE).unwrap();
    let img = cpu.render(&scene.target, &scene.initial.c_t_o).unwrap();
    let (w, h) = img.dimensions();
    let frames =
        FrameSource::new(Box::new(Replay(Frame::new(w, h, Pixels::Mono8(img.into_raw()), 8, Instant::now(), 1).unwrap())), scene.camera);
    let exact = ExactCamera { cam: scene.camera };
    let stop = StopRules { timeout_s: STEPS as f64 * scene.period_s, divergence_factor: f64::INFINITY, ..StopRules::default() };
    let config = ServoConfig { stop, ..scene.servo_config(Method::NN) };
    let mut g = c.benchmark_group("frame");
    g.sample_size(10);
    for (name, src) in [("frame_to_command", &frames as &dyn MomentSource), ("pose_to_command", &exact)] {
        let mut servo = Servo::new(config.clone(), &scene.target, &cpu, Some(&nn), &scene.desired.c_t_o).unwrap();
        servo.source = src;
        let t0 = Instant::now();
        steps(&servo, &scene);
        let per = t0.elapsed() / (STEPS as u32 + 1);
        eprintln!(
            "{name}: {per:?} per frame, {:.1} % of the {:?} period",
            100.0 * per.as_secs_f64() / scene.period_s,
            Duration::from_secs_f64(scene.period_s)
        );
        g.bench_function(name, |b| b.iter(|| steps(&servo, &scene)));
    }
    g.finish();
}

criterion_group!(benches, frame);
criterion_main!(benches);
