//! CI regression of the realistic camera: the paper's method on the four
//! tasks on the simulated arm, imaged as the task scenes set it, by the JAI
//! CM-030 GE model (blur, distortion, vignetting, shot and read noise,
//! quantization, motion blur and clutter, segmented by the pipeline),
//! against committed golden outcomes
//! (tests/golden/servo/outcomes_jai.json; tests/golden/README.md gives the
//! command). A change to the camera model, the pipeline or the loop that
//! breaks convergence, ends the run for another reason, or bends its path
//! fails.

use crate::servo_golden::{differences, read_golden, run_on_arm};

use moment_servo_core::servo::Method;
use moment_servo_core::servo::log::Summary;
use moment_servo_sim::assemble::RunSpec;
use moment_servo_workbench::resolve::Imaging;
use rayon::prelude::*;

/// The task through the camera its scene sets (the realistic JAI model),
/// as `run TASK` images it.
fn run(task: &str, method: Method) -> Summary {
    run_on_arm(task, RunSpec::new(method, Imaging::Auto))
}

#[test]
fn the_four_tasks_with_the_realistic_camera_match_their_golden_outcomes() {
    let golden = read_golden("outcomes_jai.json");
    assert_eq!(golden.len(), 4);
    let results: Vec<Summary> = golden.par_iter().map(|g| run(&g.scene, g.method)).collect();
    // The realistic camera's bound on the final pose: the sweep's success
    // bound, 1 mm and 1 deg.
    let failures = differences(&golden, &results, 1.0);
    assert!(failures.is_empty(), "{failures:#?}");
}
