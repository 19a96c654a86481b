//! `moment-servo compare`: Tasks 1-4 x every method, in parallel, to one table.

use super::args::{self, ImagingArgs, RobotArg};
use crate::report::figures::{MethodRun, write_task_figures};
use crate::report::{McapOut, RecordFormat, mcap_scene, open_records, run_to_dir_with};
use anyhow::{Context, Result};
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{Method, Step};
use moment_servo_sim::assemble::{RunSpec, SimRun};
use moment_servo_workbench::resolve::{self, Net};
use moment_servo_workbench::scene::Scene;
use rayon::prelude::*;
use std::fmt::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Scenes to run: files, or shipped tasks by name (default: the paper's four tasks, shipped).
    #[arg(default_values = ["task1", "task2", "task3", "task4"])]
    scenes: Vec<PathBuf>,
    #[command(flatten)]
    robot: RobotArg,
    /// Methods to run (default: all).
    #[arg(long, value_parser = super::choice::<Method>(), value_delimiter = ',')]
    methods: Vec<Method>,
    /// The tilt network of every run: a file, or a shipped network by name
    /// (default: each scene's, nets/<target>.json beside a scene file, else
    /// the shipped <target>).
    #[arg(long, value_name = "NET.json")]
    net: Option<PathBuf>,
    /// Output directory: compare.md, compare.json, one run directory
    /// SCENE_METHOD/ per cell (the files of `run`), and with --figures figures/.
    #[arg(long, default_value = "out/compare")]
    out: PathBuf,
    #[command(flatten)]
    imaging: ImagingArgs,
    /// Also write the paper's figures of each scene, PNG and SVG, to
    /// figures/SCENE/: views, depth, feature_errors_METHOD, camera_paths.
    #[arg(long)]
    figures: bool,
    /// Also write each run as SCENE_METHOD/run.mcap (ROS 2 messages, as `run --mcap`).
    #[arg(long)]
    mcap: bool,
}

/// One cell of the comparison.
#[derive(serde::Serialize)]
struct Cell {
    scene: String,
    method: Method,
    dir: String,
    summary: Option<Summary>,
    error: Option<String>,
}

fn one(scene_path: &Path, method: Method, net: Option<&Net>, args: &Args) -> (Cell, Vec<Step>) {
    let (renderer, supersample, out) = (args.imaging.renderer, args.imaging.camera.supersample, &args.out);
    let name = scene_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let dir = out.join(format!("{name}_{}", method.name()));
    let result = (|| -> Result<(Summary, Vec<Step>)> {
        let net = if method.needs_estimator() { net.cloned() } else { None };
        let spec = RunSpec { supersample, ideal_camera: args.imaging.camera.ideal_camera, net, ..RunSpec::new(method, renderer) };
        let run = SimRun::new(Scene::open_on(scene_path, args.robot.robot.as_deref())?, spec)?;
        let scene = &run.scene;
        let servo = run.servo()?;
        let mut plant = run.plant()?;
        let images = moment_servo_sim::assemble::report_renderer(scene.camera)?;
        let mcap: Vec<McapOut> = args
            .mcap
            .then(|| McapOut { path: dir.join("run.mcap"), format: RecordFormat::McapRos2, scene: mcap_scene(scene, method) })
            .into_iter()
            .collect();
        let sinks = open_records(mcap).with_context(|| format!("writing {}", dir.display()))?;
        let (summary, _, steps) = run_to_dir_with(&servo, &mut plant, &scene.name, &scene.desired.c_t_o, Some(&images), &dir, sinks)
            .with_context(|| format!("writing {}", dir.display()))?;
        Ok((summary, steps))
    })();
    match result {
        Ok((s, steps)) => (Cell { scene: name, method, dir: dir.display().to_string(), summary: Some(s), error: None }, steps),
        Err(e) => {
            (Cell { scene: name, method, dir: dir.display().to_string(), summary: None, error: Some(super::error_line(&e)) }, Vec::new())
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    let methods = if args.methods.is_empty() { Method::ALL.to_vec() } else { args.methods.clone() };
    args::out_dir(&args.out, "--out")?;
    let net = args.net.as_deref().map(resolve::open_net).transpose()?;
    let jobs: Vec<(PathBuf, Method)> = args.scenes.iter().flat_map(|s| methods.iter().map(move |m| (s.clone(), *m))).collect();
    let (cells, steps): (Vec<Cell>, Vec<Vec<Step>>) = jobs.par_iter().map(|(s, m)| one(s, *m, net.as_ref(), &args)).unzip();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| scene | method | outcome | reason | time (s) | pose error (mm) | pose error (deg) | path ratio | min border (px) | max cond(J) | max beta err (deg) | max gamma err (deg) | max Z err (mm) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for c in &cells {
        match &c.summary {
            Some(s) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.1} | {:.1} | {:.2} | {:.2} | {:.1} |",
                    c.scene,
                    c.method.name(),
                    s.outcome,
                    s.reason,
                    s.time_s,
                    s.final_pose_error_mm,
                    s.final_pose_error_deg,
                    s.path_ratio,
                    s.min_border_distance_px,
                    s.max_cond_j,
                    s.max_beta_error_deg,
                    s.max_gamma_error_deg,
                    s.max_depth_error_m * 1e3
                );
            }
            None => {
                let _ =
                    writeln!(md, "| {} | {} | error | {} | | | | | | | | | |", c.scene, c.method.name(), c.error.as_deref().unwrap_or(""));
            }
        }
    }
    std::fs::write(args.out.join("compare.md"), &md)?;
    std::fs::write(args.out.join("compare.json"), serde_json::to_string_pretty(&cells)?)?;
    print!("{md}");
    println!("\n{}\n{}", args.out.join("compare.md").display(), args.out.join("compare.json").display());
    if args.figures {
        for path in &args.scenes {
            let scene = Scene::open_on(path, args.robot.robot.as_deref())?;
            let runs: Vec<MethodRun> = jobs
                .iter()
                .zip(&steps)
                .filter(|((s, _), st)| s == path && !st.is_empty())
                .map(|((_, m), st)| MethodRun { method: *m, steps: st })
                .collect();
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let dir = args.out.join("figures").join(&stem);
            let files = write_task_figures(&dir, &scene, &runs).map_err(|e| anyhow::anyhow!("the figures of {stem}: {e}"))?;
            println!("{}: {} figures", dir.display(), files.len());
        }
    }
    Ok(())
}
