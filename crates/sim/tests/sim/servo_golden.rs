//! CI regression: every task x method, headless (the CPU rasterizer at the
//! servo's 15 x 15 samples per pixel, which `run` and `compare` use here, and
//! the simulated arm), against committed golden outcomes
//! (tests/golden/servo/outcomes.json: `moment-servo compare --renderer cpu`,
//! its compare.json cut to scene, method, reason, time_s and, for converged
//! runs, path_ratio). A change that breaks or newly wins convergence, ends a
//! run for another reason, or bends a converged path fails.

use crate::common;

use moment_servo_core::servo::Method;
use moment_servo_core::servo::log::Summary;
use moment_servo_sim::assemble::{RunSpec, SimRun};
use moment_servo_sim::render::SERVO_SUPERSAMPLE;
use moment_servo_workbench::resolve::Imaging;
use moment_servo_workbench::scene::Scene;
use rayon::prelude::*;
use std::path::Path;

/// One golden outcome: a run's stop reason and time, and for a converged
/// run its path ratio.
#[derive(serde::Deserialize)]
pub struct Golden {
    pub scene: String,
    pub method: Method,
    pub reason: moment_servo_core::servo::StopReason,
    pub time_s: f64,
    pub path_ratio: Option<f64>,
}

/// The golden file `tests/golden/servo/NAME`.
pub fn read_golden(name: &str) -> Vec<Golden> {
    let path = moment_servo_core::data_dir().join("tests/golden/servo").join(name);
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Each run against its golden outcome: the same reason, the time within
/// 1 s, and for a converged golden run a final pose within 1 mm and
/// `max_deg` of the goal on a path ratio within 0.02. The failures, in words.
pub fn differences(golden: &[Golden], results: &[Summary], max_deg: f64) -> Vec<String> {
    let mut failures = Vec::new();
    for (g, s) in golden.iter().zip(results) {
        eprintln!(
            "{} {}: {:?} at {:.2} s, pose error {:.3} mm {:.3} deg, path ratio {:.3}",
            g.scene,
            g.method.name(),
            s.reason,
            s.time_s,
            s.final_pose_error_mm,
            s.final_pose_error_deg,
            s.path_ratio
        );
        if s.reason != g.reason {
            failures.push(format!("{} {}: {:?}, golden {:?}", g.scene, g.method.name(), s.reason, g.reason));
            continue;
        }
        if (s.time_s - g.time_s).abs() > 1.0 {
            failures.push(format!("{} {}: ended at {:.2} s, golden {:.2} s", g.scene, g.method.name(), s.time_s, g.time_s));
        }
        if let Some(r) = g.path_ratio {
            if s.final_pose_error_mm > 1.0 || s.final_pose_error_deg > max_deg {
                failures.push(format!(
                    "{} {}: pose error {:.3} mm {:.3} deg",
                    g.scene,
                    g.method.name(),
                    s.final_pose_error_mm,
                    s.final_pose_error_deg
                ));
            }
            if (s.path_ratio - r).abs() > 0.02 {
                failures.push(format!("{} {}: path ratio {:.3}, golden {r:.3}", g.scene, g.method.name(), s.path_ratio));
            }
        }
    }
    failures
}

/// The task scene `scenes/TASK.toml`.
pub fn task_scene(task: &str) -> Scene {
    Scene::load(&moment_servo_core::data_dir().join(format!("scenes/{task}.toml"))).unwrap()
}

/// The run `spec` of the task's scene on the simulated arm from its start,
/// assembled as `run` and `compare` assemble it (the shipped network of the
/// scene's target).
pub fn run_on_arm(task: &str, spec: RunSpec) -> Summary {
    run_scene(task_scene(task), task, spec)
}

/// [`run_on_arm`] with the shipped robot `robot` in place of the scene's
/// arm, as `run TASK --robot ROBOT` places it.
pub fn run_on_robot(task: &str, robot: &str, spec: RunSpec) -> Summary {
    let scene = Scene::open_on(&moment_servo_core::data_dir().join(format!("scenes/{task}.toml")), Some(Path::new(robot))).unwrap();
    assert_eq!(scene.robot.model.name, robot);
    run_scene(scene, task, spec)
}

fn run_scene(scene: Scene, task: &str, spec: RunSpec) -> Summary {
    let run = SimRun::new(scene, spec).unwrap();
    let servo = run.servo().unwrap();
    let mut plant = run.plant().unwrap();
    common::run_summarised(&servo, &mut plant, task, &run.scene.desired.c_t_o, |_| {}).0
}

/// The task through the ideal camera: the CPU rasterizer at the servo's
/// samples per pixel, whatever camera the scene sets.
fn run(task: &str, method: Method) -> Summary {
    run_on_arm(task, RunSpec { ideal_camera: true, supersample: SERVO_SUPERSAMPLE, ..RunSpec::new(method, Imaging::Cpu) })
}

#[test]
fn every_task_and_method_matches_its_golden_outcome() {
    let golden = read_golden("outcomes.json");
    // The golden file covers the paper's method, its ablations and the
    // baseline as the paper runs it (the first six methods); the baseline's
    // other forms are measured by `compare` (results/tasks.md).
    assert_eq!(golden.len(), 4 * 6);
    assert!(Method::ALL[..6].iter().all(|m| golden.iter().filter(|g| g.method == *m).count() == 4));
    let results: Vec<Summary> = golden.par_iter().map(|g| run(&g.scene, g.method)).collect();
    let mut failures = differences(&golden, &results, 0.1);
    // The bar for the paper's method: converged on every task,
    // within 1 mm and 0.1 deg (checked above), on a path at most 1.1 times
    // the straight line.
    for (g, s) in golden.iter().zip(&results) {
        if g.method == Method::NN && !(s.reason == moment_servo_core::servo::StopReason::Converged && s.path_ratio <= 1.1) {
            failures.push(format!("{} nn: {:?}, path ratio {:.3} (must converge, path ratio <= 1.1)", g.scene, s.reason, s.path_ratio));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
