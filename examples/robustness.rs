//! The methods' robustness to the camera: every method from the same random
//! initial poses (the sweep's distribution, `moment_servo_core::sweep`) on
//! the free camera, under each image condition, and Task 1 and Task 3 from
//! their initial views (free camera) with the realistic camera
//! (`cargo run --release --example robustness -- N [star|whale]`, default 8 star).
use moment_servo_core::estimator::{NetFile, NnTilt};
use moment_servo_core::scene::Scene;
use moment_servo_core::sensor::SensorModel;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{FreeCamera, Method, Plant, Servo, TiltEstimator};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::sweep::{SweepSpec, initial_pose, run_one, servo_for, wilson};
use moment_servo_sim::render::RealisticCamera;
use nalgebra::Isometry3;
use rayon::prelude::*;

fn conditions() -> Vec<(&'static str, Option<SensorModel>)> {
    let d = SensorModel::default();
    vec![
        ("ideal (exact polygon)", None),
        ("JAI defaults", Some(d)),
        ("noise x4", Some(SensorModel { noise_scale: 4.0, ..d })),
        ("no defocus (sharp at all depths)", Some(SensorModel { blur_scale: 0.0, ..d })),
        ("distortion not corrected", Some(SensorModel { correct_distortion: false, ..d })),
        ("no clutter (black card fills the view)", Some(SensorModel { clutter: false, ..d })),
    ]
}

fn source(
    cam: moment_servo_core::camera::Intrinsics,
    m: Option<SensorModel>,
    period: f64,
    t: &moment_servo_core::target::Target,
    seed: u64,
) -> Box<dyn MomentSource> {
    match m {
        None => Box::new(ExactCamera { cam }),
        Some(m) => Box::new(RealisticCamera::new(cam, SensorModel { seed, ..m }, period, t).unwrap()),
    }
}

fn main() {
    let n: usize = std::env::args().nth(1).map_or(8, |s| s.parse().unwrap());
    let which = std::env::args().nth(2).unwrap_or_else(|| "star".into());
    let task = if which == "whale" { "task3" } else { "task1" };
    let sc = Scene::shipped(task).unwrap();
    let net = NnTilt::with_target(
        NetFile::read(std::path::Path::new(&format!("scenes/nets/{}.json", sc.target.name))).unwrap(),
        sc.target.clone(),
    )
    .unwrap();
    let methods = Method::ALL.to_vec();
    let spec = SweepSpec {
        target: sc.target.name.clone(),
        methods: methods.clone(),
        n,
        seed: 1,
        images: "robustness".into(),
        z_d_m: sc.depth_m,
        gain: sc.gain,
        period_s: sc.period_s,
        unsaturated: false,
        border_margin_px: moment_servo_core::servo::StopRules::default().border_margin_px,
        inverse: None,
    };
    // The task from its initial view, every method, the realistic camera.
    println!("## {task} from its initial view, free camera, JAI defaults\n");
    println!("| method | outcome | time s | final error mm | deg | detail |");
    println!("|---|---|---|---|---|---|");
    let rows: Vec<String> = methods
        .par_iter()
        .map(|&method| {
            let src = source(sc.camera, Some(SensorModel::default()), sc.period_s, &sc.target, 1);
            let est: Option<&dyn TiltEstimator> = if method.needs_estimator() { Some(&net) } else { None };
            let servo = match Servo::new(sc.servo_config(method), &sc.target, src.as_ref(), est, &sc.desired.c_t_o) {
                Ok(s) => s,
                Err(e) => return format!("| {} | {e} | | | |", method.name()),
            };
            let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: sc.initial.c_t_o };
            let mut steps = Vec::new();
            let out = servo.run(&mut plant, |s| steps.push(s.clone()));
            let s = Summary::new(method, task, &out, &steps, &plant.c_t_o(), &sc.desired.c_t_o, &[]);
            format!(
                "| {} | {} | {:.2} | {:.3} | {:.3} | {} |",
                method.name(),
                out.reason.name(),
                out.t_s,
                s.final_pose_error_mm,
                s.final_pose_error_deg,
                out.detail
            )
        })
        .collect();
    for r in rows {
        println!("{r}");
    }
    println!("\n## robustness, {which}, {n} initial poses (sweep seed 1), free camera\n");
    println!("| condition | method | success | 95% interval | median final error mm | outcomes |");
    println!("|---|---|---|---|---|---|");
    for (name, model) in conditions() {
        for &method in &methods {
            let est: Option<&dyn TiltEstimator> = if method.needs_estimator() { Some(&net) } else { None };
            let runs: Vec<_> = (0..n)
                .into_par_iter()
                .map(|i| {
                    let src = source(sc.camera, model, sc.period_s, &sc.target, 1 + i as u64);
                    let pose = initial_pose(spec.seed, i, &sc.target, &sc.camera);
                    let servo = servo_for(&spec, method, &sc.target, src.as_ref(), est);
                    run_one(&spec, method, servo.as_ref(), &pose)
                })
                .collect();
            let ok = runs.iter().filter(|r| r.success).count();
            let (lo, hi) = wilson(ok, n);
            let mut err: Vec<f64> = runs.iter().map(|r| r.pose_error_mm).filter(|x| x.is_finite()).collect();
            err.sort_by(f64::total_cmp);
            let med = if err.is_empty() { f64::NAN } else { err[err.len() / 2] };
            let mut reasons: Vec<String> = runs.iter().map(|r| r.reason.name()).collect();
            reasons.sort();
            reasons.dedup_by(|a, b| a == b);
            let counts: Vec<String> =
                reasons.iter().map(|x| format!("{x} {}", runs.iter().filter(|r| &r.reason.name() == x).count())).collect();
            println!("| {name} | {} | {ok}/{n} | [{lo:.2}, {hi:.2}] | {med:.3} | {} |", method.name(), counts.join(", "));
        }
    }
}
