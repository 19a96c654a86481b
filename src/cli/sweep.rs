//! `moment-servo sweep` and `moment-servo merge`: a method's basin of
//! convergence over random initial poses (`moment_servo_workbench::sweep`), sharded for
//! clusters.

use super::source::{Imaging, SERVO_SUPERSAMPLE, make_source, realistic_source};
use anyhow::{Context, Result, bail, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use moment_servo_core::estimator::NnTilt;
use moment_servo_core::servo::{Method, TiltEstimator};
use moment_servo_core::target::Target;
use moment_servo_workbench::resolve;
use moment_servo_workbench::sweep::{RunRow, SweepSpec, images_label, initial_pose, run_one};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// star, whale, or a polygon file (default: the outline the network of
    /// --net carries, else star).
    #[arg(long)]
    target: Option<String>,
    /// Methods, comma-separated; every method runs from the same poses.
    #[arg(long = "methods", alias = "method", value_parser = super::choice::<Method>(), value_delimiter = ',', default_value = "nn")]
    methods: Vec<Method>,
    /// Number of initial poses.
    #[arg(long, default_value_t = 1000)]
    n: usize,
    /// Seed of the initial poses: the same seed gives the same poses.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Camera images: `exact` (the analytic camera, the fast path) or a rasterizer.
    #[arg(long, value_parser = super::choice::<Imaging>(), default_value = "auto")]
    renderer: Imaging,
    /// Samples per pixel side of the rasterizers.
    #[arg(long, default_value_t = SERVO_SUPERSAMPLE)]
    supersample: u32,
    /// The camera: `ideal` (the `--renderer`'s images) or `jai`, the
    /// realistic JAI CM-030 GE model of the task scenes (optics, noise,
    /// clutter, segmented by the image pipeline), run i imaged with seed
    /// `--camera-seed` + i.
    #[arg(long, value_parser = ["ideal", "jai"], default_value = "ideal")]
    camera: String,
    /// The realistic camera's seed of run 0.
    #[arg(long, default_value_t = 1)]
    camera_seed: u64,
    /// The tilt network: a file or a shipped network by name (default: the
    /// shipped network of a star or whale target).
    #[arg(long, value_name = "NET.json")]
    net: Option<PathBuf>,
    /// The law without speed limits (ViSP's vpServo has none; default: 0.1 m/s, 0.8 rad/s).
    #[arg(long)]
    unsaturated: bool,
    /// The field-of-view stop: the outline this close to the image border, pixels (0: a vertex leaves the image, as ViSP).
    #[arg(long, default_value_t = moment_servo_core::servo::StopRules::default().border_margin_px)]
    border_margin_px: f64,
    /// How the law inverts J, for every method in place of its own: `lu`
    /// (J^-1, the paper's) or `pinv` (the pseudo-inverse without singular
    /// values below 1e-6 of the largest, ViSP's vpServo).
    #[arg(long, value_parser = parse_inverse)]
    inverse: Option<moment_servo_core::control::Inverse>,
    /// Run only shard K of N (1-based): the poses i with i mod N = K - 1.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Output directory: spec.json, runs.csv, summary.json, summary.md and
    /// map_METHOD.png; a shard writes spec.json, runs.csv and shard.json.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The shards' output directories.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Output directory: the files of an unsharded sweep (spec.json,
    /// runs.csv, summary.json, summary.md, map_METHOD.png), byte for byte.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

#[derive(serde::Serialize, serde::Deserialize, PartialEq)]
struct ShardInfo {
    k: usize,
    n: usize,
}

fn parse_inverse(s: &str) -> Result<moment_servo_core::control::Inverse> {
    moment_servo_core::control::Inverse::parse(s).with_context(|| format!("`{s}`: expected lu or pinv"))
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (k, n) = s.split_once('/').with_context(|| format!("--shard `{s}`: expected K/N"))?;
    let (k, n): (usize, usize) =
        (k.parse().with_context(|| format!("--shard `{s}`: K"))?, n.parse().with_context(|| format!("--shard `{s}`: N"))?);
    ensure!(n >= 1 && (1..=n).contains(&k), "--shard `{s}`: need 1 <= K <= N");
    Ok((k, n))
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// spec.json and runs.csv; summary.json, summary.md and the maps when the
/// rows are the whole sweep.
fn write_results(dir: &Path, spec: &SweepSpec, rows: &[RunRow], shard: Option<(usize, usize)>) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write(&dir.join("spec.json"), &serde_json::to_string_pretty(spec)?)?;
    let text = moment_servo_workbench::sweep::runs_csv(spec, rows);
    write(&dir.join("runs.csv"), &text)?;
    // Everything else from the rows as written: a merge reads them back from
    // the shards' text, and must give the same bytes.
    let rows = &moment_servo_workbench::sweep::parse_runs_csv(&text).context("re-reading runs.csv")?;
    if let Some((k, n)) = shard {
        write(&dir.join("shard.json"), &serde_json::to_string(&ShardInfo { k, n })?)?;
        return Ok(());
    }
    let stats = moment_servo_workbench::sweep::stats(spec, rows);
    write(&dir.join("summary.json"), &serde_json::to_string_pretty(&stats)?)?;
    let md = moment_servo_workbench::sweep::summary_md(spec, &stats);
    write(&dir.join("summary.md"), &md)?;
    let cam = moment_servo_core::camera::Intrinsics::default();
    for &m in &spec.methods {
        crate::report::maps::write_map(dir, m, rows, cam.width, cam.height).with_context(|| format!("the map of {}", m.name()))?;
    }
    print!("{md}");
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    if args.n == 0 {
        bail!("--n 0: nothing to sweep (give the number of random starts, 1 or more)");
    }
    ensure!(!args.methods.is_empty(), "--methods: nothing to sweep (name one method or more)");
    super::args::out_dir(&args.out, "--out")?;
    let net = args.net.as_deref().map(resolve::open_net).transpose()?;
    let target = match (&args.target, &net) {
        (Some(name), _) => Target::by_name(name)?,
        (None, Some(n)) if n.file.outline.is_some() => {
            NnTilt::new(n.file.clone()).with_context(|| format!("{}: the outline it carries", n.shown))?.target().clone()
        }
        (None, _) => Target::by_name("star")?,
    };
    let cam = moment_servo_core::camera::Intrinsics::default();
    let sensor =
        (args.camera == "jai").then_some(moment_servo_vision::sensor::SensorModel { seed: args.camera_seed, ..Default::default() });
    let mut spec = SweepSpec {
        unsaturated: args.unsaturated,
        border_margin_px: args.border_margin_px,
        inverse: args.inverse,
        sensor,
        ..SweepSpec::new(&target.name, args.methods.clone(), args.n, args.seed, String::new())
    };
    let source = match sensor {
        // The setup's camera (run 0's): the desired views are checked with it before any run.
        Some(m) => {
            spec.images = format!("realistic JAI CM-030 GE model (f/{}, {} bits, seed {} + i)", m.f_number, m.bit_depth, m.seed);
            realistic_source(cam, m, spec.period_s, &target)?
        }
        None => {
            let (s, d) = make_source(args.renderer, cam, args.supersample)?;
            spec.images = images_label(args.renderer, d);
            s
        }
    };
    let nn: Option<NnTilt> = if args.methods.iter().any(|m| m.needs_estimator()) {
        let net = match net {
            Some(n) => n,
            None => resolve::default_net(&target.name, None)?,
        };
        Some(resolve::estimator(net, &target, "the sweep")?)
    } else {
        None
    };
    ensure!(spec.border_margin_px.is_finite(), "--border-margin-px must be a finite number of pixels");
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let indices: Vec<usize> = match shard {
        Some((k, n)) => moment_servo_workbench::sweep::shard_indices(args.n, k, n).collect(),
        None => (0..args.n).collect(),
    };
    eprintln!(
        "sweep: {} on {} poses ({} in this run), methods {}, images: {}",
        spec.target,
        spec.n,
        indices.len(),
        spec.methods.iter().map(|m| m.name()).collect::<Vec<_>>().join(","),
        spec.images
    );
    let bar = ProgressBar::new((indices.len() * spec.methods.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let est = nn.as_ref().map(|n| n as &dyn TiltEstimator);
    let servos = moment_servo_workbench::sweep::servos_for(&spec, &target, source.as_ref(), est).context("sweep")?;
    let t0 = std::time::Instant::now();
    let rows: Vec<RunRow> = if spec.sensor.is_some() {
        // A realistic camera tracks its target from frame to frame: every
        // run has its own, of its own seed, for each method.
        let runs: Vec<Vec<RunRow>> = indices
            .par_iter()
            .map(|&i| -> Result<Vec<RunRow>> {
                let pose = initial_pose(spec.seed, i, &target, &cam);
                let model = spec.run_sensor(i).context("the sweep's camera model")?;
                let out = spec
                    .methods
                    .iter()
                    .map(|&m| {
                        let camera = realistic_source(cam, model, spec.period_s, &target)?;
                        let servo = moment_servo_workbench::sweep::servo_for(&spec, m, &target, camera.as_ref(), est)
                            .with_context(|| format!("start {i}, method {}", m.name()))?;
                        Ok(run_one(&spec, m, &servo, &pose))
                    })
                    .collect::<Result<Vec<RunRow>>>()?;
                bar.inc(out.len() as u64);
                Ok(out)
            })
            .collect::<Result<_>>()?;
        runs.into_iter().flatten().collect()
    } else {
        indices
            .par_iter()
            .flat_map_iter(|&i| {
                let pose = initial_pose(spec.seed, i, &target, &cam);
                let out: Vec<RunRow> = servos.iter().map(|(m, servo)| run_one(&spec, *m, servo, &pose)).collect();
                bar.inc(out.len() as u64);
                out
            })
            .collect()
    };
    bar.finish_and_clear();
    eprintln!("{} runs in {:.1} s", rows.len(), t0.elapsed().as_secs_f64());
    write_results(&args.out, &spec, &rows, shard)?;
    eprintln!("results: {}", args.out.display());
    Ok(())
}

pub fn merge(args: MergeArgs) -> Result<()> {
    let mut spec: Option<SweepSpec> = None;
    let mut seen_shards: Vec<(usize, usize)> = Vec::new();
    let mut rows = Vec::new();
    for dir in &args.shards {
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).with_context(|| format!("reading {}", dir.join(f).display()));
        let s: SweepSpec = serde_json::from_str(&read("spec.json")?).with_context(|| format!("{}: spec.json", dir.display()))?;
        let sh: ShardInfo =
            serde_json::from_str(&read("shard.json")?).with_context(|| format!("{}: shard.json (not a shard?)", dir.display()))?;
        match &spec {
            None => spec = Some(s),
            Some(first) if *first != s => bail!("{}: another sweep (its spec.json differs from the first shard's)", dir.display()),
            Some(_) => {}
        }
        if seen_shards.contains(&(sh.k, sh.n)) {
            bail!("{}: shard {}/{} given twice", dir.display(), sh.k, sh.n);
        }
        seen_shards.push((sh.k, sh.n));
        rows.extend(
            moment_servo_workbench::sweep::parse_runs_csv(&read("runs.csv")?).with_context(|| format!("{}: runs.csv", dir.display()))?,
        );
    }
    let spec = spec.context("no shards")?;
    // Every pose of the sweep, every method, exactly once.
    let mut count = vec![0usize; spec.n];
    for r in &rows {
        ensure!(r.pose.index < spec.n, "a run with index {} in a sweep of {}", r.pose.index, spec.n);
        count[r.pose.index] += 1;
    }
    if let Some((i, c)) = count.iter().enumerate().find(|(_, c)| **c != spec.methods.len()) {
        bail!("pose {i} has {c} runs, expected {} (a shard missing or repeated?)", spec.methods.len());
    }
    // Rows re-read from text: rewrite them through the same formatter.
    write_results(&args.out, &spec, &rows, None)?;
    eprintln!("merged {} shards, {} runs: {}", args.shards.len(), rows.len(), args.out.display());
    Ok(())
}
