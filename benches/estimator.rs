//! Tilt estimator benchmarks: one estimate from an image's central moments
//! (the shipped networks: features, re-centring where the net asks for it,
//! the MLP, the reference table; against the exact reference views), the
//! MLP alone, and the whole default training grid.

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::pose::view_pose;
use moment_servo_core::estimator::{NetFile, NnTilt, Tilt, TiltEstimator, View};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::Target;
use moment_servo_workbench::grid::{GridSpec, generate};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let src = ExactCamera { cam: Intrinsics::default() };
    for name in ["star", "whale", "whale_paper"] {
        let net = NetFile::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenes/nets/{name}.json"))).unwrap();
        let nn = NnTilt::new(net).unwrap();
        let target = Target::by_name(name.trim_end_matches("_paper")).unwrap();
        let pose = view_pose(Tilt::from_deg(12.0, -20.0), 0.05, -0.03, 0.2);
        let mu = CentralMoments::from_raw(&src.moments(&target, &pose, nn.moment_order()).unwrap()).unwrap();
        c.bench_function(&format!("estimate {name} ({})", nn.name()), |b| {
            b.iter(|| nn.estimate(&View { mu: black_box(&mu), c_t_o: None }).unwrap())
        });
        // Baseline: the same estimate with the reference views computed
        // exactly (the network file without its table).
        let exact = NnTilt::new(NetFile { reference: None, ..nn.net.clone() }).unwrap();
        c.bench_function(&format!("estimate {name}, exact reference (no table)"), |b| {
            b.iter(|| exact.estimate(&View { mu: black_box(&mu), c_t_o: None }).unwrap())
        });
        let x = vec![0.1; nn.net.network.n_in];
        c.bench_function(&format!("mlp {name}"), |b| b.iter(|| nn.net.network.eval(black_box(&x))));
    }
    let mut g = c.benchmark_group("grid");
    g.sample_size(10);
    for name in ["star", "whale"] {
        let target = Target::by_name(name).unwrap();
        let spec = GridSpec { recentred: true, ..GridSpec::paper(name, src.cam) };
        g.bench_function(format!("default grid {name}, recentred (6561 views)"), |b| {
            b.iter(|| generate(&spec, &target, &src, &|| {}).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
