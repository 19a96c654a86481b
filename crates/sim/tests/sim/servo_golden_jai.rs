//! CI regression of the realistic camera: the paper's method on the four
//! tasks on the simulated arm, imaged as the task scenes set it, by the JAI
//! CM-030 GE model (blur, distortion, vignetting, shot and read noise,
//! quantization, motion blur and clutter, segmented by the pipeline),
//! against committed golden outcomes
//! (tests/golden/servo/outcomes_jai.json; tests/golden/README.md gives the
//! command). A change to the camera model, the pipeline or the loop that
//! breaks convergence, ends the run for another reason, or bends its path
//! fails.

use crate::servo_golden::{differences, read_golden, run_on_arm, task_scene};

use moment_servo_core::servo::Method;
use moment_servo_core::servo::log::Summary;
use moment_servo_sim::render::RealisticCamera;
use moment_servo_vision::sensor::CameraModel;
use rayon::prelude::*;

fn run(task: &str, method: Method) -> Summary {
    let scene = task_scene(task);
    let CameraModel::Realistic(model) = scene.camera_model else { panic!("{task} has no realistic camera") };
    let src = RealisticCamera::new(scene.camera, model, scene.period_s, &scene.target).unwrap();
    run_on_arm(&scene, task, method, &src)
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
