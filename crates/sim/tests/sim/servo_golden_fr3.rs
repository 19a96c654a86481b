//! CI regression of the FR3: the paper's method on the four tasks with the
//! FR3 in place of the PUMA 260 (robots/fr3.toml places it), on the
//! simulated arm through the ideal camera (the CPU rasterizer at the servo's
//! samples per pixel) and through the realistic camera the scenes set,
//! against committed golden outcomes (tests/golden/servo/outcomes_fr3.json
//! and outcomes_fr3_jai.json; tests/golden/README.md gives the commands). The tasks are their features, so they carry over; a change to
//! the FR3's model, its placement or the loop that breaks convergence or
//! bends a path fails.

use crate::servo_golden::{differences, read_golden, run_on_robot};

use moment_servo_core::servo::Method;
use moment_servo_core::servo::log::Summary;
use moment_servo_sim::assemble::RunSpec;
use moment_servo_sim::render::SERVO_SUPERSAMPLE;
use moment_servo_workbench::resolve::Imaging;
use rayon::prelude::*;

/// The task on the FR3, as `run TASK --robot fr3 --ideal-camera --renderer cpu` runs it.
fn run(task: &str, method: Method) -> Summary {
    run_spec(task, RunSpec { ideal_camera: true, supersample: SERVO_SUPERSAMPLE, ..RunSpec::new(method, Imaging::Cpu) })
}

fn run_spec(task: &str, spec: RunSpec) -> Summary {
    run_on_robot(task, "fr3", spec)
}

#[test]
fn the_four_tasks_on_the_fr3_match_their_golden_outcomes() {
    let golden = read_golden("outcomes_fr3.json");
    assert_eq!(golden.len(), 4);
    let results: Vec<Summary> = golden.par_iter().map(|g| run(&g.scene, g.method)).collect();
    let failures = differences(&golden, &results, 0.1);
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn the_four_tasks_on_the_fr3_with_the_realistic_camera_match_their_golden_outcomes() {
    let golden = read_golden("outcomes_fr3_jai.json");
    assert_eq!(golden.len(), 4);
    let results: Vec<Summary> = golden.par_iter().map(|g| run_spec(&g.scene, RunSpec::new(g.method, Imaging::Auto))).collect();
    // The realistic camera's bound on the final pose, as for the PUMA 260: 1 mm and 1 deg.
    let failures = differences(&golden, &results, 1.0);
    assert!(failures.is_empty(), "{failures:#?}");
}
