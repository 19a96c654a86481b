//! `moment-servo train`: fit a tilt network to a grid CSV.

use anyhow::{Context, Result, bail};
use moment_servo_core::estimator::Feature;
use moment_servo_core::estimator::netfile::NetFile;
use moment_servo_workbench::fit::{self, fit_grid};
use moment_servo_workbench::grid::Grid;
use moment_servo_workbench::train::TrainConfig;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Grid CSV written by `moment-servo grid`.
    grid: PathBuf,
    /// Network file to write (JSON).
    #[arg(long, value_name = "NET.json", required_unless_present = "check")]
    out: Option<PathBuf>,
    /// Inputs, comma-separated: `paper` (c1,c2,c3,c4), `principal`
    /// (pa20,pa02,pa30,pa21,pa12,pa03), `depth` (pa20,pa02,pd30,pd21,pd12,pd03),
    /// or names from c1..c10, paIJ, pdIJ.
    #[arg(long, default_value = "paper")]
    inputs: String,
    /// Hidden units.
    #[arg(long, default_value_t = 40)]
    hidden: usize,
    /// Seed of the initial weights and of the validation split.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fraction of the grid held out for validation (early stopping).
    #[arg(long, default_value_t = 0.15)]
    validation: f64,
    /// Most epochs of Levenberg-Marquardt.
    #[arg(long, default_value_t = 1000)]
    max_epochs: usize,
    /// Epochs without a better validation error before stopping.
    #[arg(long, default_value_t = 6)]
    max_fail: usize,
    /// Wall-clock budget, seconds.
    #[arg(long, default_value_t = 50.0)]
    time_limit_s: f64,
    /// Spacing of the reference table stored with the network (the
    /// estimator's roll reference over its reading: docs/explanation/estimator.md),
    /// degrees; 0 stores none (the estimator then computes it exactly, 14-58
    /// times slower).
    #[arg(long, default_value_t = 1.0)]
    table_step_deg: f64,
    /// Only measure whether the inputs determine (beta, gamma) on this grid
    /// (sign gap, worst confusion at least 5 degrees apart); train nothing.
    #[arg(long)]
    check: bool,
}

/// `paper`, `principal` or a comma-separated list of feature names.
pub fn parse_inputs(s: &str) -> Result<Vec<Feature>> {
    match s {
        "paper" => Ok(Feature::paper()),
        "principal" => Ok(Feature::principal()),
        "depth" => Ok(Feature::depth_normalized()),
        list => {
            let v = list.split(',').map(|t| t.trim().parse::<Feature>()).collect::<Result<Vec<_>, _>>()?;
            if v.is_empty() {
                bail!("--inputs is empty");
            }
            Ok(v)
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    if let Some(out) = &args.out {
        super::args::out_file(out, "--out")?;
    }
    let inputs = parse_inputs(&args.inputs)?;
    let shown = args.grid.display().to_string();
    let (grid, sha) = Grid::read(&args.grid)?;
    if args.check {
        let names: Vec<String> = inputs.iter().map(|f| f.to_string()).collect();
        let x = grid.select(&names, &shown)?;
        let pose = grid.select(&["beta_deg".into(), "gamma_deg".into(), "depth_m".into()], &shown)?;
        let at_zd: Vec<usize> = (0..pose.len()).filter(|&k| pose[k][2] == grid.spec.depth_m).collect();
        let angles: Vec<(f64, f64)> = at_zd.iter().map(|&k| (pose[k][0], pose[k][1])).collect();
        let x: Vec<Vec<f64>> = at_zd.iter().map(|&k| x[k].clone()).collect();
        let s = moment_servo_workbench::separability::measure(&angles, &x, 5.0);
        println!("inputs {} on {shown} ({} views), distances in min-max normalized input units:", names.join(","), x.len());
        println!(
            "  sign gap |x(b, g) - x(-b, -g)|: median {:.3e}, min {:.3e} at ({}, {}) deg",
            s.sign_gap_median, s.sign_gap_min, s.sign_gap_min_at.0, s.sign_gap_min_at.1
        );
        println!(
            "  closest views >= {} deg apart: {:.3e} between ({}, {}) and ({}, {}) deg",
            s.min_apart_deg, s.confusion_distance, s.confusion_pair.0.0, s.confusion_pair.0.1, s.confusion_pair.1.0, s.confusion_pair.1.1
        );
        return Ok(());
    }
    let cfg = TrainConfig {
        hidden: args.hidden,
        seed: args.seed,
        validation_fraction: args.validation,
        max_epochs: args.max_epochs,
        max_fail: args.max_fail,
        time_limit_s: args.time_limit_s,
        ..TrainConfig::default()
    };
    let grid_file = args.grid.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let trained_by = format!("moment-servo {}", env!("CARGO_PKG_VERSION"));
    let mut file = fit_grid(&grid, &shown, &grid_file, &sha, inputs, &cfg, &trained_by)?;
    let (net, report) = (&file.network, &file.training.report);
    eprintln!(
        "{}-{}-{} on {} views ({} train, {} validation): {} epochs (best {}), {}; RMS train {:.4} / {:.4} deg, validation {:.4} / {:.4} deg (beta / gamma), {:.1} s",
        net.n_in,
        net.n_hidden,
        net.n_out,
        grid.rows.len(),
        report.n_train,
        report.n_validation,
        report.epochs,
        report.best_epoch,
        report.stop_reason,
        report.train_rms[0],
        report.train_rms[1],
        report.validation_rms[0],
        report.validation_rms[1],
        report.seconds
    );
    let out = args.out.as_ref().expect("clap requires --out without --check");
    if args.table_step_deg > 0.0 {
        // The trained weights are not lost to a table that cannot be made.
        if let Err(e) = add_table(&mut file, args.table_step_deg) {
            eprintln!("warning: writing the network without a reference table: {}", super::error_line(&e));
        }
    }
    write(&file, out)
}

fn write(file: &NetFile, out: &Path) -> Result<()> {
    std::fs::write(out, file.to_json()).with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!("-> {}", out.display());
    Ok(())
}

/// Tabulates the estimator's reference values at `step_deg` into the file.
fn add_table(file: &mut NetFile, step_deg: f64) -> Result<()> {
    let t0 = std::time::Instant::now();
    fit::add_table(file, step_deg)?;
    let table = file.reference.as_ref().expect("add_table stores a table");
    eprintln!(
        "reference table: {} x {} nodes over +-{} deg at {} deg, {:.2} s",
        table.n,
        table.n,
        table.half_range_deg,
        table.step_deg,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `moment-servo tabulate`: (re)computes the reference table of a network
/// file, leaving its weights as they are (for files written without one).
#[derive(clap::Args)]
pub struct TabulateArgs {
    /// Network file.
    net: PathBuf,
    /// Where to write the network with its table (may be the input).
    #[arg(long, value_name = "NET.json")]
    out: PathBuf,
    /// Spacing of the table, degrees.
    #[arg(long, default_value_t = 1.0)]
    step_deg: f64,
}

pub fn tabulate(args: TabulateArgs) -> Result<()> {
    let mut file = NetFile::read(&args.net)?;
    add_table(&mut file, args.step_deg)?;
    write(&file, &args.out)
}
