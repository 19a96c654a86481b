//! CI regression: the paper's tasks run headless on the simulated PUMA 260.

use crate::common;

use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{Method, Servo, StopReason};
use moment_servo_core::source::ExactCamera;
use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
use moment_servo_workbench::scene::Scene;
use nalgebra::DVector;

/// A run's summary and the smallest singular value of the arm's camera
/// Jacobian along it (the IK damps below 0.02).
fn run(task: &str, method: Method) -> (Summary, f64) {
    let scene = Scene::load(&moment_servo_core::data_dir().join(format!("scenes/{task}.toml"))).unwrap();
    let src = ExactCamera { cam: scene.camera };
    let config = scene.servo_config(method);
    let servo = Servo::new(config, &scene.target, &src, None, &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
    let mut arm_sigma_min = f64::INFINITY;
    let mut k = 0;
    let (sum, _) = common::run_summarised(&servo, &mut plant, task, &scene.desired.c_t_o, |s| {
        let (q, _) = s.joints.clone().expect("the arm reports its joints");
        let (_, j) = scene.robot.jacobian_tip(&DVector::from_vec(q.clone()));
        let sigma = j.svd(false, false).singular_values.min();
        arm_sigma_min = arm_sigma_min.min(sigma);
        k += 1;
        if std::env::var("SERVO_DEBUG").is_ok() && (k - 1) % 5 == 0 {
            eprintln!(
                "t {:.2} border {:.1} e {:?} u {:?} cond {:.1} | arm sigma_min {sigma:.4} theta5 {:.1} deg",
                s.t_s,
                s.border_px,
                s.e.as_slice().iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>(),
                s.u.as_slice().iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>(),
                s.cond,
                q[4].to_degrees()
            );
        }
    });
    eprintln!(
        "{task} {}: {:?} at {:.2} s ({}), pose error {:.4} mm {:.4} deg, path ratio {:.3}, rate {:?} R2 {:?}, max cond {:.2}, arm sigma_min {:.4}",
        method.name(),
        sum.reason,
        sum.time_s,
        sum.detail,
        sum.final_pose_error_mm,
        sum.final_pose_error_deg,
        sum.path_ratio,
        sum.exp_fit_rate_per_s,
        sum.exp_fit_r2,
        sum.max_cond_j,
        arm_sigma_min
    );
    (sum, arm_sigma_min)
}

/// The tasks to run: all, or those in SERVO_TASKS (comma-separated).
fn tasks() -> Vec<String> {
    match std::env::var("SERVO_TASKS") {
        Ok(v) => v.split(',').map(str::to_string).collect(),
        Err(_) => ["task1", "task2", "task3", "task4"].map(String::from).to_vec(),
    }
}

#[test]
fn true_angles_converge_on_every_task() {
    for task in tasks() {
        let (s, sigma) = run(&task, Method::TRUE_ANGLES);
        assert_eq!(s.reason, StopReason::Converged, "{task}: {}", s.detail);
        assert!(
            s.final_pose_error_mm <= 1.0 && s.final_pose_error_deg <= 0.1,
            "{task}: pose error {} mm {} deg",
            s.final_pose_error_mm,
            s.final_pose_error_deg
        );
        assert!(s.path_ratio <= 1.1, "{task}: camera path ratio {}", s.path_ratio);
        // The scenes keep the servo's path out of the IK's damped region.
        assert!(sigma > 0.02, "{task}: the arm came within sigma_min {sigma} of a singularity");
        // Nothing but the lens comes near the card: at the desired view its
        // front (the optical centre) is Z_d = 0.1 m from the card's face.
        let clearance = s.min_clearance_m.expect("the simulated arm knows its clearance");
        assert!((0.05..=0.1 + 1e-3).contains(&clearance), "{task}: smallest clearance {clearance} m");
    }
}

/// A scene made to collide: Task 1 with the card 13 cm below the table
/// top, so that the desired camera lies 3 cm inside the table. The run ends
/// `collision` when the camera reaches the table, with every step before it
/// logged and the clearance falling to it.
#[test]
fn a_run_into_the_table_ends_in_collision() {
    let scene = Scene::load(&moment_servo_core::data_dir().join("scenes/examples/collide.toml")).unwrap();
    let src = ExactCamera { cam: scene.camera };
    let servo = Servo::new(scene.servo_config(Method::TRUE_ANGLES), &scene.target, &src, None, &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
    let start = plant.sim.clearance().expect("the arm has collision geometry");
    assert!(start.distance_m > 0.1, "the run starts clear of the table: {start:?}");
    let (s, steps) = common::run_summarised(&servo, &mut plant, "collide", &scene.desired.c_t_o, |_| {});
    assert_eq!(s.reason, StopReason::Collision, "{}", s.detail);
    assert!(s.detail.contains("table") && s.detail.contains("camera"), "{}", s.detail);
    assert_eq!(s.min_clearance_m, Some(0.0));
    assert!(steps.len() > 10 && steps.len() == s.steps + 1, "{} steps logged for {}", steps.len(), s.steps);
    let last = steps.last().unwrap().clearance_m;
    assert!(last < 0.01 && last < steps[0].clearance_m, "clearance {} m at the start, {last} m at the last step", steps[0].clearance_m);
    assert_eq!(plant.sim.clearance().unwrap().distance_m, 0.0);
}
