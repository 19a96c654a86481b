//! CI regression of the realistic camera: the paper's method on Task 1 and
//! Task 3 on the simulated arm, imaged by the JAI CM-030 GE model
//! (scenes/examples/task1_jai.toml, task3_jai.toml: blur, distortion,
//! vignetting, shot and read noise, quantization, motion blur and clutter,
//! segmented by the pipeline), against committed golden outcomes
//! (tests/golden/servo/outcomes_jai.json; tests/golden/README.md gives the
//! command). A change to the camera model, the pipeline or the loop that
//! breaks convergence, ends the run for another reason, or bends its path
//! fails.

use crate::common;

use moment_servo_core::estimator::{NetFile, NnTilt, TiltEstimator};
use moment_servo_core::scene::Scene;
use moment_servo_core::sensor::CameraModel;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{Method, Servo, StopReason};
use moment_servo_sim::render::RealisticCamera;
use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
use rayon::prelude::*;

#[derive(serde::Deserialize)]
struct Golden {
    scene: String,
    method: Method,
    reason: StopReason,
    time_s: f64,
    path_ratio: Option<f64>,
}

fn run(scene_name: &str, method: Method) -> Summary {
    let root = moment_servo_core::data_dir();
    let scene = Scene::load(&root.join(format!("scenes/examples/{scene_name}.toml"))).unwrap();
    let CameraModel::Realistic(model) = scene.camera_model else { panic!("{scene_name} has no realistic camera") };
    let src = RealisticCamera::new(scene.camera, model, scene.period_s, &scene.target).unwrap();
    let net: Option<Box<dyn TiltEstimator>> = method.needs_estimator().then(|| {
        Box::new(NnTilt::new(NetFile::read(&root.join(format!("scenes/nets/{}.json", scene.target.name))).unwrap()).unwrap())
            as Box<dyn TiltEstimator>
    });
    let servo = Servo::new(scene.servo_config(method), &scene.target, &src, net.as_deref(), &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
    common::run_summarised(&servo, &mut plant, scene_name, &scene.desired.c_t_o, |_| {}).0
}

#[test]
fn tasks_1_and_3_with_the_realistic_camera_match_their_golden_outcomes() {
    let golden: Vec<Golden> =
        serde_json::from_str(&std::fs::read_to_string(moment_servo_core::data_dir().join("tests/golden/servo/outcomes_jai.json")).unwrap())
            .unwrap();
    assert_eq!(golden.len(), 2);
    let results: Vec<Summary> = golden.par_iter().map(|g| run(&g.scene, g.method)).collect();
    let mut failures = Vec::new();
    for (g, s) in golden.iter().zip(&results) {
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
            // The realistic camera's bound: within the sweep's success bound of the desired pose.
            if s.final_pose_error_mm > 1.0 || s.final_pose_error_deg > 1.0 {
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
    assert!(failures.is_empty(), "{failures:#?}");
}
