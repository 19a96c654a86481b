//! The methods' robustness to the camera: every method from the same random
//! initial poses (the sweep's distribution, `moment_servo_workbench::sweep`) on
//! the free camera, under each image condition, with the success rate's
//! Wilson 95 % interval and the median final error; the tilt network's error
//! against the noise level; and a task from its initial view (free camera)
//! with the realistic camera.
//!
//! ```text
//! cargo run --release --example robustness -- --n 30 --target star \
//!     --methods nn,nn-full-turn,nn-constant-depth,tahri2005,tahri2005-sxsy-desired \
//!     --conditions ideal,jai,noisy,defocus,strong-distortion,strong-distortion-uncorrected,no-clutter
//! cargo run --release --example robustness -- --tilt [--net NET.json]
//! cargo run --release --example robustness -- --task task1
//! ```
//!
//! `--conditions list` prints the conditions. Runs are independent and
//! deterministic (run i's noise and clutter seed is 1 + i); rayon spreads
//! them over `RAYON_NUM_THREADS` threads.
use clap::Parser;
use moment_servo_core::estimator::{NnTilt, View, pose};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{FreeCamera, Method, Plant, Servo, TiltEstimator};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_sim::render::RealisticCamera;
use moment_servo_vision::lens::Distortion;
use moment_servo_vision::sensor::SensorModel;
use moment_servo_workbench::resolve;
use moment_servo_workbench::scene::Scene;
use moment_servo_workbench::sweep::{RunRow, SweepSpec, initial_pose, run_one, servo_for, wilson};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

#[derive(Parser)]
struct Args {
    /// Initial poses per (condition, method).
    #[arg(long, default_value_t = 30)]
    n: usize,
    /// star (Task 1's scene) or whale (Task 3's).
    #[arg(long, default_value = "star")]
    target: String,
    /// Comma-separated method names.
    #[arg(long, default_value = "nn,nn-full-turn,nn-constant-depth,tahri2005,tahri2005-sxsy-desired")]
    methods: String,
    /// Comma-separated condition names (`list` prints them).
    #[arg(long, default_value = "ideal,jai,noisy,defocus,strong-distortion,strong-distortion-uncorrected,no-clutter")]
    conditions: String,
    /// Write every run's row (CSV, the sweep's columns after the condition) here.
    #[arg(long)]
    csv: Option<std::path::PathBuf>,
    /// Print the tilt network's error against the noise level instead.
    #[arg(long)]
    tilt: bool,
    /// The tilt network (default: the shipped one of the target, scenes/nets/<target>.json).
    #[arg(long, value_name = "NET.json")]
    net: Option<std::path::PathBuf>,
    /// Run this task (task1..task4) from its initial view, free camera, every method, JAI defaults, instead.
    #[arg(long)]
    task: Option<String>,
}

/// The image conditions: a name, what it is, and the camera (`None`: the ideal one).
fn conditions() -> Vec<(&'static str, &'static str, Option<SensorModel>)> {
    let d = SensorModel::default();
    let strong = Distortion { k1: -0.3, k2: 0.12, p1: 0.0, p2: 0.0, k3: 0.0 };
    vec![
        ("ideal", "the exact polygon", None),
        ("jai", "JAI defaults", Some(d)),
        (
            "noisy",
            "4x read noise (48 e-), exposure 1/4 (white at 17.5 % of full well)",
            Some(SensorModel { read_noise_e: 4.0 * d.read_noise_e, exposure_fill: d.exposure_fill / 4.0, ..d }),
        ),
        ("defocus", "f/5.6 focused at 0.1 m (blur disc 11 px at 0.3 m)", Some(SensorModel { f_number: 5.6, focus_m: 0.1, ..d })),
        (
            "distortion-uncorrected",
            "the default distortion (k1 -0.12, k2 0.08), moments not corrected",
            Some(SensorModel { correct_distortion: false, ..d }),
        ),
        ("strong-distortion", "k1 -0.30, k2 0.12, corrected", Some(SensorModel { distortion: strong, ..d })),
        (
            "strong-distortion-uncorrected",
            "k1 -0.30, k2 0.12, not corrected",
            Some(SensorModel { distortion: strong, correct_distortion: false, ..d }),
        ),
        ("no-clutter", "black card fills the view (no table, no distractors)", Some(SensorModel { clutter: false, ..d })),
        ("no-noise", "JAI defaults without shot and read noise", Some(SensorModel { noise_scale: 0.0, ..d })),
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

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn main() {
    let args = Args::parse();
    if args.conditions == "list" {
        for (k, what, _) in conditions() {
            println!("{k}: {what}");
        }
        return;
    }
    let task = match args.task.as_deref() {
        Some(t) => t.to_string(),
        None if args.target == "whale" => "task3".into(),
        None => "task1".into(),
    };
    let sc = Scene::shipped(&task).unwrap();
    let net = match &args.net {
        Some(p) => resolve::open_net(p).unwrap(),
        None => resolve::scene_net(&sc).unwrap(),
    };
    eprintln!("tilt network: {}", net.shown);
    let net = resolve::estimator(net, &sc.target, &format!("scene {task}")).unwrap();
    if args.tilt {
        tilt_table(&sc, &net);
        return;
    }
    if args.task.is_some() {
        task_table(&task, &sc, &net);
        return;
    }
    let methods: Vec<Method> =
        args.methods.split(',').map(|m| Method::from_name(m.trim()).unwrap_or_else(|| panic!("unknown method `{m}`"))).collect();
    let all = conditions();
    let chosen: Vec<_> = args
        .conditions
        .split(',')
        .map(|c| *all.iter().find(|x| x.0 == c.trim()).unwrap_or_else(|| panic!("unknown condition `{c}` (--conditions list)")))
        .collect();
    let n = args.n;
    let spec = SweepSpec {
        z_d_m: sc.depth_m,
        gain: sc.gain,
        period_s: sc.period_s,
        ..SweepSpec::new(&sc.target.name, methods.clone(), n, 1, "robustness".into())
    };
    let mut csv = String::from("condition,");
    csv.push_str(moment_servo_workbench::sweep::CSV_HEADER);
    csv.push('\n');
    println!("## robustness, {}, {n} initial poses (sweep seed 1), free camera\n", sc.target.name);
    println!("| condition | method | success | 95% interval | median final error mm | outcomes |");
    println!("|---|---|---|---|---|---|");
    for (name, _, model) in &chosen {
        for &method in &methods {
            let est: Option<&dyn TiltEstimator> = if method.needs_estimator() { Some(&net) } else { None };
            let runs: Vec<RunRow> = (0..n)
                .into_par_iter()
                .map(|i| {
                    let src = source(sc.camera, *model, sc.period_s, &sc.target, 1 + i as u64);
                    let pose = initial_pose(spec.seed, i, &sc.target, &sc.camera);
                    let servo = servo_for(&spec, method, &sc.target, src.as_ref(), est).expect("the loop sets up");
                    run_one(&spec, method, &servo, &pose)
                })
                .collect();
            for r in &runs {
                csv.push_str(&format!("{name},{}\n", r.to_csv()));
            }
            let ok = runs.iter().filter(|r| r.success).count();
            let (lo, hi) = wilson(ok, n);
            let med = median(runs.iter().map(|r| r.pose_error_mm).collect());
            let mut reasons: Vec<String> = runs.iter().map(|r| r.outcome()).collect();
            reasons.sort();
            reasons.dedup();
            let counts: Vec<String> =
                reasons.iter().map(|x| format!("{x} {}", runs.iter().filter(|r| &r.outcome() == x).count())).collect();
            println!("| {name} | {} | {ok}/{n} | [{lo:.2}, {hi:.2}] | {med:.3} | {} |", method.name(), counts.join(", "));
        }
    }
    if let Some(p) = args.csv {
        std::fs::write(&p, csv).unwrap();
    }
}

/// The task from its initial view, every method, free camera, JAI defaults.
fn task_table(task: &str, sc: &Scene, net: &NnTilt) {
    println!("## {task} from its initial view, free camera, JAI defaults\n");
    println!("| method | outcome | time s | final error mm | deg | detail |");
    println!("|---|---|---|---|---|---|");
    let rows: Vec<String> = Method::ALL
        .par_iter()
        .map(|&method| {
            let src = source(sc.camera, Some(SensorModel::default()), sc.period_s, &sc.target, 1);
            let est: Option<&dyn TiltEstimator> = if method.needs_estimator() { Some(net) } else { None };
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
}

/// The tilt network's error against the noise level: views of the target
/// at depth Z (its centre on the optical axis, tilt theta about a random
/// axis, a random roll), the network on the exact polygon's moments and on
/// the realistic camera's; the error is max(|d beta|, |d gamma|) against the
/// true tilt (`pose::tilt_of_pose`), median and 90th percentile over 24 views.
fn tilt_table(sc: &Scene, net: &NnTilt) {
    let exact = ExactCamera { cam: sc.camera };
    let base = SensorModel::default();
    println!("## tilt network error against noise, {} (24 views per line, tilt 5-35 deg)\n", sc.target.name);
    println!("| depth m | noise x | read noise e- | exposure fill | median err deg | 90% err deg | exact: median, 90% |");
    println!("|---|---|---|---|---|---|---|");
    let n = 24;
    for &z in &[0.1, 0.2, 0.3] {
        for &(noise, read_x, fill_x) in
            &[(0.0, 1.0, 1.0), (1.0, 1.0, 1.0), (2.0, 1.0, 1.0), (4.0, 1.0, 1.0), (1.0, 4.0, 0.25), (8.0, 1.0, 1.0)]
        {
            let m = SensorModel {
                noise_scale: noise,
                read_noise_e: base.read_noise_e * read_x,
                exposure_fill: base.exposure_fill * fill_x,
                ..base
            };
            let errs: Vec<(f64, f64)> = (0..n)
                .into_par_iter()
                .filter_map(|k| {
                    let mut rng = moment_servo_core::rng::SplitMix64::new(1000 + k as u64);
                    let tilt = rng.uniform(5.0, 35.0).to_radians();
                    let dir = rng.uniform(0.0, std::f64::consts::TAU);
                    let roll = rng.uniform(-1.5, 1.5);
                    let axis = nalgebra::Unit::new_normalize(Vector3::new(dir.cos(), dir.sin(), 0.0));
                    let rot = UnitQuaternion::from_axis_angle(&axis, tilt) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
                    let p = Isometry3::from_parts(Translation3::new(0.0, 0.0, z), rot);
                    let src = RealisticCamera::new(sc.camera, SensorModel { seed: k as u64 + 1, ..m }, sc.period_s, &sc.target).ok()?;
                    src.moments(&sc.target, &sc.desired.c_t_o, 2).ok()?;
                    let (truth, _) = pose::tilt_of_pose(&p);
                    let te = |mu: &CentralMoments| {
                        let t = net.estimate(&View { mu, c_t_o: None }).ok()?;
                        Some((t.beta - truth.beta).abs().max((t.gamma - truth.gamma).abs()).to_degrees())
                    };
                    let a = CentralMoments::from_raw(&exact.moments(&sc.target, &p, 9).ok()?).ok()?;
                    let b = CentralMoments::from_raw(&src.moments(&sc.target, &p, 9).ok()?).ok()?;
                    Some((te(&b)?, te(&a)?))
                })
                .collect();
            let q = |mut v: Vec<f64>, f: f64| {
                v.sort_by(f64::total_cmp);
                if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * f).round() as usize] }
            };
            let (r, e): (Vec<f64>, Vec<f64>) = errs.into_iter().unzip();
            let ok = r.len();
            println!(
                "| {z} | {noise} | {:.0} | {:.3} | {:.2} | {:.2} | {:.2}, {:.2} |{}",
                m.read_noise_e,
                m.exposure_fill,
                q(r.clone(), 0.5),
                q(r, 0.9),
                q(e.clone(), 0.5),
                q(e, 0.9),
                if ok < n { format!(" ({} of {n} views segmented)", ok) } else { String::new() }
            );
        }
    }
}
