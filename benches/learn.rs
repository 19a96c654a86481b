//! `learn`'s two costs, each as a ratio to a baseline measured in the same
//! run, so that the figures compare across machines: the training grid's
//! rendering (the whale's recipe on a +-10 degree grid: 441 views at Z_d and
//! six depths on the 4-degree grid to +-20, re-centred), and one epoch of
//! Levenberg-Marquardt (7-40-2 on that grid). The baseline is the exact
//! moments of one view (order 11, as a re-centred grid asks), what a grid
//! repeats per view. The ratios are printed after criterion's figures.

use criterion::{Criterion, criterion_group, criterion_main};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::pose::{Tilt, grid_pose};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_workbench::grid::generate;
use moment_servo_workbench::learn::{Options, Outline, Plan};
use moment_servo_workbench::train::{TrainConfig, train};
use std::hint::black_box;
use std::time::{Duration, Instant};

fn per_iter(f: &mut dyn FnMut(), min: Duration) -> f64 {
    f();
    let t0 = Instant::now();
    let mut n = 0u32;
    while t0.elapsed() < min {
        f();
        n += 1;
    }
    t0.elapsed().as_secs_f64() / n as f64
}

fn bench(c: &mut Criterion) {
    let src = ExactCamera { cam: Intrinsics::default() };
    let opts = Options { range_deg: 10.0, ..Options::default() };
    let plan = Plan::new(Outline::read("whale", None).unwrap(), &opts).unwrap();
    let pose = grid_pose(Tilt::from_deg(12.0, -20.0), 0.1);
    let mut baseline = || {
        black_box(src.moments(&plan.target, black_box(&pose), 11).unwrap());
    };
    let mut grid = || {
        black_box(generate(&plan.spec, &plan.target, &src, &|| {}).unwrap());
    };
    let g = generate(&plan.spec, &plan.target, &src, &|| {}).unwrap();
    let names: Vec<String> = plan.recipe.inputs.iter().map(|f| f.to_string()).collect();
    let x = g.select(&names, "bench").unwrap();
    let t = g.select(&["beta_v_deg".into(), "gamma_v_deg".into()], "bench").unwrap();
    let cfg = TrainConfig { max_epochs: 1, ..TrainConfig::default() };
    let mut epoch = || {
        black_box(train(&x, &t, &cfg).unwrap());
    };
    c.bench_function("baseline: exact moments of one whale view, order 11", |b| b.iter(&mut baseline));
    let mut group = c.benchmark_group("learn");
    group.sample_size(10);
    group.bench_function(format!("grid, whale recipe at +-10 deg ({} views)", g.rows.len()), |b| b.iter(&mut grid));
    group.bench_function(format!("one LM epoch, 7-40-2 on {} views", g.rows.len()), |b| b.iter(&mut epoch));
    group.finish();
    let base = per_iter(&mut baseline, Duration::from_secs(1));
    let tg = per_iter(&mut grid, Duration::from_secs(2));
    let te = per_iter(&mut epoch, Duration::from_secs(2));
    println!("baseline (one view's exact moments): {:.2} us", base * 1e6);
    println!("grid of {} views: {:.0} x the baseline ({:.2} x per view)", g.rows.len(), tg / base, tg / base / g.rows.len() as f64);
    println!("one LM epoch on {} views: {:.0} x the baseline", g.rows.len(), te / base);
}

criterion_group!(benches, bench);
criterion_main!(benches);
