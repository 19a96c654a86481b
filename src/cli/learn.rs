//! `moment-servo learn`: an outline or a mask to a tilt network, the recipe
//! chosen from the outline, with a verdict before training.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use moment_servo_core::camera::Intrinsics;
use moment_servo_workbench::learn::{Level, Options, Outline, Plan, generate, verdict};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// The object: a polygon file in metres (.poly, .txt; one `x y` per
    /// line), a mask image (.png, white is the object; give --mask-size-m),
    /// or `star`, `whale`.
    #[arg(long, value_name = "OUTLINE.poly|MASK.png", required_unless_present = "generate")]
    target: Option<String>,
    /// Learn nothing: write the seed's generated outline (a polygon file in
    /// metres, 8 to 60 vertices, elongation 1 to 10) to --out.
    #[arg(long, value_name = "SEED", conflicts_with = "target")]
    generate: Option<u64>,
    /// The network file to write (JSON; it carries the outline), or with
    /// --generate the polygon file.
    #[arg(long, value_name = "NET.json")]
    out: PathBuf,
    /// With a mask: the physical width and height the whole image covers, metres (needed).
    #[arg(long, value_name = "W,H", value_delimiter = ',')]
    mask_size_m: Option<Vec<f64>>,
    /// Z_d: depth of the object's centre at the desired pose, metres.
    #[arg(long, value_name = "Z", default_value_t = 0.1)]
    depth: f64,
    /// The depths the network should read, metres (min,max); trained on
    /// where the outline has no central symmetry.
    #[arg(long, value_name = "MIN,MAX", value_delimiter = ',', default_values_t = [0.1, 0.6])]
    depth_range: Vec<f64>,
    /// The grid's beta and gamma run over [-R, R] degrees.
    #[arg(long, value_name = "R", default_value_t = 40.0)]
    range_deg: f64,
    /// The grid's spacing, degrees.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    step_deg: f64,
    /// Camera intrinsics (TOML); default the JAI CM-030 GE with an 8 mm lens.
    #[arg(long, value_name = "FILE")]
    camera: Option<PathBuf>,
    /// Hidden units.
    #[arg(long, default_value_t = 40)]
    hidden: usize,
    /// Epochs of Levenberg-Marquardt; default the recipe's.
    #[arg(long)]
    max_epochs: Option<usize>,
    /// Wall-clock budget of the training, seconds.
    #[arg(long, default_value_t = 600.0)]
    time_limit_s: f64,
    /// Seed of the initial weights and of the validation split.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Train an outline the verdict refuses all the same (the file records the verdict).
    #[arg(long)]
    force: bool,
    /// Also write the training grid (CSV).
    #[arg(long, value_name = "FILE.csv")]
    grid_out: Option<PathBuf>,
}

fn bar(len: u64, what: &str) -> ProgressBar {
    ProgressBar::new(len)
        .with_style(ProgressStyle::with_template(&format!("{what} {{bar:40}} {{pos}}/{{len}} {{msg}} {{elapsed}}")).expect("template"))
}

pub fn run(args: Args) -> Result<()> {
    super::args::out_file(&args.out, "--out")?;
    if let Some(p) = &args.grid_out {
        super::args::out_file(p, "--grid-out")?;
    }
    if let Some(seed) = args.generate {
        let spec = generate::Spec::of_seed(seed);
        let text = generate::to_poly(seed, &spec, &generate::outline(seed, &spec));
        std::fs::write(&args.out, text).with_context(|| format!("cannot write {}", args.out.display()))?;
        println!("seed {seed} -> {}", args.out.display());
        return Ok(());
    }
    let target = args.target.as_deref().expect("clap requires --target without --generate");
    let t_all = Instant::now();
    let camera = match &args.camera {
        Some(p) => Intrinsics::from_toml_file(p)?,
        None => Intrinsics::default(),
    };
    anyhow::ensure!(args.depth_range.len() == 2, "--depth-range takes two depths, MIN,MAX, got {}", args.depth_range.len());
    if let Some(m) = &args.mask_size_m {
        anyhow::ensure!(m.len() == 2, "--mask-size-m takes a width and a height, W,H, got {} numbers", m.len());
    }
    let opts = Options {
        camera,
        depth_m: args.depth,
        depth_range_m: (args.depth_range[0], args.depth_range[1]),
        range_deg: args.range_deg,
        step_deg: args.step_deg,
        hidden: args.hidden,
        max_epochs: args.max_epochs,
        time_limit_s: args.time_limit_s,
        seed: args.seed,
        table_step_deg: 1.0,
        force: args.force,
    };
    let t = Instant::now();
    let mask = args.mask_size_m.as_ref().map(|v| (v[0], v[1]));
    let outline = Outline::read(target, mask)?;
    let plan = Plan::new(outline, &opts)?;
    let f = &plan.facts;
    eprintln!(
        "outline {}: {} vertices, {:.0} px at Z_d = {} m, elongation {:.3}, major axis at {:.1} deg, third-order asymmetry {:.2e}{} ({:.2} s)",
        plan.outline.path,
        f.vertices,
        f.area_px,
        opts.depth_m,
        f.elongation,
        f.alpha_deg,
        f.asymmetry,
        if f.centrally_symmetric { ", centrally symmetric" } else { "" },
        t.elapsed().as_secs_f64()
    );
    eprintln!("recipe: inputs {}, {} epochs", plan.recipe.inputs_text(), plan.recipe.max_epochs);
    for why in &plan.recipe.why {
        eprintln!("  - {why}");
    }
    let n = plan.spec.n_views()? as u64;
    let t = Instant::now();
    let b = bar(n, "grid ");
    let grid = plan.grid(&|| b.inc(1))?;
    b.finish_and_clear();
    eprintln!("grid: {} views in {:.2} s", grid.rows.len(), t.elapsed().as_secs_f64());
    if let Some(p) = &args.grid_out {
        std::fs::write(p, grid.to_csv()).with_context(|| format!("cannot write {}", p.display()))?;
        eprintln!("  -> {}", p.display());
    }
    let t = Instant::now();
    let (s, verdict) = plan.check_grid(&grid)?;
    eprintln!(
        "separability of {} at Z_d (normalized input units): sign gap median {:.3e}, min {:.3e} at ({}, {}) deg; closest views >= {} deg apart {:.3e}, ({}, {}) and ({}, {}) deg ({:.2} s)",
        plan.recipe.inputs_text(),
        s.sign_gap_median,
        s.sign_gap_min,
        s.sign_gap_min_at.0,
        s.sign_gap_min_at.1,
        s.min_apart_deg,
        s.confusion_distance,
        s.confusion_pair.0.0,
        s.confusion_pair.0.1,
        s.confusion_pair.1.0,
        s.confusion_pair.1.1,
        t.elapsed().as_secs_f64()
    );
    match verdict.level {
        Level::Accept => eprintln!("verdict: accepted"),
        Level::Marginal => eprintln!("warning: verdict {verdict}"),
        Level::Refuse if args.force => eprintln!("warning: verdict {verdict}; trained all the same (--force)"),
        Level::Refuse => anyhow::bail!("{}: {verdict}", plan.outline.path),
    }
    let t = Instant::now();
    let b = bar(plan.recipe.max_epochs as u64, "train");
    let file = plan.train(&grid, &verdict, &|epoch, v| {
        b.set_position(epoch as u64);
        b.set_message(format!("validation RMS {v:.2e}"));
    })?;
    b.finish_and_clear();
    let r = &file.training.report;
    eprintln!(
        "train: {}-{}-2, {} epochs (best {}), {}; validation RMS {:.4} / {:.4} deg; with the reference table {:.1} s",
        file.network.n_in,
        file.network.n_hidden,
        r.epochs,
        r.best_epoch,
        r.stop_reason,
        r.validation_rms[0],
        r.validation_rms[1],
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let axis_n = moment_servo_workbench::eval::half_step_axis(plan.spec.range_deg, plan.spec.step_deg).len() as u64;
    let b = bar(axis_n * axis_n, "eval ");
    let e = plan.evaluate(&file, &|| b.inc(1))?;
    b.finish_and_clear();
    let s = &e.stats;
    eprintln!("eval: {} views of the half-step grid at Z_d in {:.2} s", s.n, t.elapsed().as_secs_f64());
    let mut verdict = verdict;
    match verdict::of_errors(s.rms_beta_deg, s.rms_gamma_deg) {
        Some((Level::Refuse, why)) if !args.force => {
            anyhow::bail!("{}: no network written: {why}; {verdict}", plan.outline.path)
        }
        Some((level, why)) => {
            eprintln!("warning: {why}");
            verdict.level = verdict.level.max(level);
            verdict.reasons.push(why);
        }
        None => {}
    }
    std::fs::write(&args.out, file.to_json()).with_context(|| format!("cannot write {}", args.out.display()))?;
    println!("{} -> {}", plan.outline.path, args.out.display());
    println!(
        "  half-step grid: max {:.4} / {:.4} deg, RMS {:.4} / {:.4} deg (beta / gamma)",
        s.max_beta_deg, s.max_gamma_deg, s.rms_beta_deg, s.rms_gamma_deg
    );
    println!("  desired view: reads ({:.2e}, {:.2e}) deg", e.desired.beta_hat_deg, e.desired.gamma_hat_deg);
    println!("  verdict: {verdict}");
    println!("  total {:.1} s", t_all.elapsed().as_secs_f64());
    Ok(())
}
