//! `cargo bench --bench render`: one 656 x 494 camera frame of the whale at a
//! tilted pose, render + readback + order-5 moments, for each image source.
//! The renderers are set up once, outside the timed loop. The analytic
//! camera (exact polygon moments) is the baseline of the same run.

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::Target;
use moment_servo_sim::render::{CpuRenderer, GpuRenderer, Renderer};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn bench(c: &mut Criterion) {
    let cam = Intrinsics::default();
    let whale = Target::whale().expect("shipped whale");
    let pose = Isometry3::from_parts(Translation3::new(0.01, -0.005, 0.12), UnitQuaternion::from_euler_angles(0.35, -0.25, 0.6));
    let mut g = c.benchmark_group("frame_656x494_whale");
    let exact = ExactCamera { cam };
    g.bench_function("exact polygon (baseline)", |b| b.iter(|| exact.moments(black_box(&whale), &pose, 5)));
    for s in [1u32, 4, 15] {
        match GpuRenderer::new(cam, s) {
            Ok(gpu) => {
                let r = Renderer::Gpu(gpu);
                eprintln!("wgpu adapter: {}", r.describe());
                g.bench_function(format!("wgpu {s}x{s} render+readback+moments"), |b| b.iter(|| r.moments(black_box(&whale), &pose, 5)));
            }
            Err(e) => eprintln!("no wgpu benchmark: {e}"),
        }
        let r = Renderer::Cpu(CpuRenderer::new(cam, s).expect("valid camera"));
        g.bench_function(format!("cpu {s}x{s} render+moments"), |b| b.iter(|| r.moments(black_box(&whale), &pose, 5)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
