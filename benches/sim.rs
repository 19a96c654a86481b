//! `cargo bench --bench sim`: the rapier world of scenes/task1.toml (PUMA 260
//! multibody with six motors, table, target card) at 1 kHz.
//!
//! - `physics_step`: one 1 ms physics step (motors set, rapier step).
//! - `control_period`: one 50 ms control period as the servo loop runs it:
//!   the damped least squares IK of a camera twist from the measured joints,
//!   then 50 physics steps; the arm is put back at the initial pose every 20
//!   periods so it never runs into a limit.
//!
//! The budgets: under 50 us and under 3 ms.

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use moment_servo_core::robot::DiffIk;
use moment_servo_sim::world::{SimConfig, SimWorld};
use moment_servo_workbench::scene::Scene;
use nalgebra::{DVector, Vector6};
use std::path::Path;

fn scene() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/task1.toml")).expect("scenes/task1.toml")
}

fn physics_step(c: &mut Criterion) {
    let s = scene();
    let mut sim = SimWorld::for_scene(&s, SimConfig::default()).unwrap();
    let mut qd = DVector::zeros(6);
    qd[0] = 0.05;
    sim.step_control_period(&qd).unwrap();
    let mut n = 0usize;
    c.bench_function("physics_step", |b| {
        b.iter(|| {
            sim.step_physics();
            n += 1;
            if n.is_multiple_of(20_000) {
                sim.set_configuration(&s.initial.q).unwrap();
                sim.step_control_period(&qd).unwrap();
            }
        })
    });
}

fn control_period(c: &mut Criterion) {
    let s = scene();
    let mut sim = SimWorld::for_scene(&s, SimConfig::default()).unwrap();
    let robot = sim.robot.clone();
    let ik = DiffIk::new(&robot);
    let twist = Vector6::new(0.01, -0.01, 0.03, 0.05, -0.05, 0.1);
    let mut k = 0usize;
    c.bench_function("control_period", |b| {
        b.iter(|| {
            let q = sim.joint_state().q;
            let step = ik.solve_clamped(&q, black_box(&twist), 0.05).unwrap();
            black_box(sim.step_control_period(&step.qd).unwrap());
            k += 1;
            if k.is_multiple_of(20) {
                sim.set_configuration(&s.initial.q).unwrap();
            }
        })
    });
}

criterion_group!(benches, physics_step, control_period);
criterion_main!(benches);
