//! The paper's four tasks: each scene's initial and desired views, imaged
//! through a `MomentSource` (the exact polygon camera) at the camera pose the
//! robot's joint angles give, against Tables 3-4; reachability; bad scenes.

use moment_servo_core::robot::se3;
use moment_servo_core::source::ExactCamera;
use moment_servo_sim::world::{SimConfig, SimWorld};
use moment_servo_workbench::scene::{Features, FeaturesPx, Scene, SceneError};
use nalgebra::{DVector, Isometry3, Translation3};
use std::path::PathBuf;

fn scene_path(name: &str) -> PathBuf {
    moment_servo_core::data_dir().join("scenes").join(name)
}

/// Tables 3-4 of the paper: initial features (x_g px, y_g px, a px^2, m_x deg,
/// m_y deg, alpha deg) and the desired area.
struct Paper {
    file: &'static str,
    initial: [f64; 6],
    desired_a_px2: f64,
    /// Features the scene deliberately sets apart from the table (index, value
    /// used), with the reason in the scene file.
    deviations: &'static [(usize, f64)],
}

const PAPER: [Paper; 4] = [
    // y_g = 275 px is outside a 494-px-high image (docs/explanation/paper.md, "The initial centroids lie outside the image").
    Paper { file: "task1.toml", initial: [-152.0, 275.0, 495.0, -30.0, 36.0, -43.6], desired_a_px2: 10138.0, deviations: &[(1, 217.0)] },
    // alpha = -70.4 deg: reachable with the 1.7x star.
    Paper { file: "task2.toml", initial: [156.0, -164.0, 235.0, 38.0, -36.0, -70.4], desired_a_px2: 10138.0, deviations: &[] },
    Paper { file: "task3.toml", initial: [-147.0, 267.0, 1148.0, -30.0, 36.0, 45.7], desired_a_px2: 16655.0, deviations: &[(1, 214.0)] },
    Paper { file: "task4.toml", initial: [154.0, -164.0, 558.0, 38.0, -36.0, -49.0], desired_a_px2: 16655.0, deviations: &[] },
];

fn as_array(f: &FeaturesPx) -> [f64; 6] {
    [f.x_g_px, f.y_g_px, f.a_px2, f.m_x_deg, f.m_y_deg, f.alpha_deg]
}

/// The tolerances: x_g, y_g 5 px; a 5 %; m_x, m_y, alpha 1 degree.
fn check(name: &str, what: &str, got: &[f64; 6], want: &[f64; 6]) {
    let labels = ["x_g_px", "y_g_px", "a_px2", "m_x_deg", "m_y_deg", "alpha_deg"];
    for k in 0..6 {
        let ok = match k {
            0 | 1 => (got[k] - want[k]).abs() <= 5.0,
            2 => (got[k] / want[k] - 1.0).abs() <= 0.05,
            _ => (got[k] - want[k]).abs() <= 1.0,
        };
        assert!(ok, "{name} {what}: {} = {:.2}, want {:.2}", labels[k], got[k], want[k]);
    }
}

fn features_through_camera(scene: &Scene, q: &DVector<f64>) -> Features {
    let source = ExactCamera { cam: scene.camera };
    let w_t_c = scene.w_t_b * scene.robot.fk(q);
    scene.features_at(&source, &w_t_c).unwrap()
}

#[test]
fn each_task_shows_the_papers_initial_and_desired_features() {
    for p in &PAPER {
        let scene = Scene::load(&scene_path(p.file)).unwrap();
        let mut want = p.initial;
        for &(k, v) in p.deviations {
            want[k] = v;
        }
        // The view from the initial joint angles.
        let init = features_through_camera(&scene, &scene.initial.q).to_px(&scene.camera);
        let got = as_array(&init);
        println!(
            "{}: initial x_g {:.1} px, y_g {:.1} px, a {:.0} px^2, m_x {:.2} deg, m_y {:.2} deg, alpha {:.2} deg (paper {:?})",
            p.file, got[0], got[1], got[2], got[3], got[4], got[5], p.initial
        );
        check(p.file, "initial", &got, &want);
        // Every feature not listed as a deviation matches the paper's table itself.
        for (k, (w, paper)) in want.iter().zip(&p.initial).enumerate() {
            if !p.deviations.iter().any(|d| d.0 == k) {
                assert_eq!(w, paper);
            }
        }
        // The desired view: centred, fronto-parallel, the paper's desired area.
        let des = features_through_camera(&scene, &scene.desired.q).to_px(&scene.camera);
        let got = as_array(&des);
        println!("{}: desired x_g {:.2} px, y_g {:.2} px, a {:.0} px^2, alpha {:.3} deg", p.file, got[0], got[1], got[2], got[5]);
        check(p.file, "desired", &got, &[0.0, 0.0, p.desired_a_px2, 0.0, 0.0, 0.0]);
    }
}

#[test]
fn the_simulated_arm_at_each_task_start_sees_the_initial_features() {
    for p in &PAPER {
        let scene = Scene::load(&scene_path(p.file)).unwrap();
        let sim = SimWorld::for_scene(&scene, SimConfig::default()).unwrap();
        // c_T_o from the simulated state gives the same view as the scene.
        let (dp, dr) = se3::pose_distance(&sim.c_t_o(), &scene.initial.c_t_o);
        assert!(dp < 1e-5 && dr < 1e-5, "{}: {dp} m {dr} rad", p.file);
        let w_t_c = sim.w_t_c_rapier().unwrap();
        let f = scene.features_at(&ExactCamera { cam: scene.camera }, &w_t_c).unwrap().to_px(&scene.camera);
        let asked = as_array(&scene.initial_asked);
        check(p.file, "initial (rapier camera pose)", &as_array(&f), &asked);
        // Nothing touches the arm at either end of the task (contacts are
        // found by a physics step).
        let mut probe = SimWorld::for_scene(&scene, SimConfig::default()).unwrap();
        for q in [&scene.initial.q, &scene.desired.q] {
            probe.set_configuration(q).unwrap();
            probe.step_control_period(&DVector::zeros(6)).unwrap();
            assert_eq!(probe.arm_contacts(), 0, "{}: the arm touches something", p.file);
        }
        // The image of the simulated state, through the MomentSource seam.
        let m = sim.moments(&ExactCamera { cam: scene.camera }, &scene.target, 2).unwrap();
        assert!((m.area() * scene.camera.px * scene.camera.py / scene.initial_asked.a_px2 - 1.0).abs() < 1e-4);
    }
}

#[test]
fn every_pose_of_each_task_is_reachable_within_joint_limits() {
    for p in &PAPER {
        let scene = Scene::load(&scene_path(p.file)).unwrap();
        for (what, pose) in [("initial", &scene.initial), ("desired", &scene.desired)] {
            scene.robot.check_limits(&pose.q).unwrap();
            let (dp, dr) = se3::pose_distance(&(scene.w_t_b * scene.robot.fk(&pose.q)), &pose.w_t_c);
            assert!(dp < 1e-9 && dr < 1e-9, "{} {what}", p.file);
        }
        // And the straight camera path between them (the proposed method's
        // path), followed by continuation from the initial joint angles.
        let (a, b) = (scene.initial.w_t_c, scene.desired.w_t_c);
        let mut q = scene.initial.q.clone();
        for k in 1..=50 {
            let t = k as f64 / 50.0;
            let pose = Isometry3::from_parts(
                Translation3::from(a.translation.vector.lerp(&b.translation.vector, t)),
                a.rotation.slerp(&b.rotation, t),
            );
            let next = scene.robot.inverse_kinematics(&(scene.w_t_b.inverse() * pose), &q, &Default::default());
            let next = next.unwrap_or_else(|e| panic!("{}: straight path at t = {t}: {e}", p.file));
            assert!((&next - &q).amax() < 0.3, "{}: the path jumps branches at t = {t}", p.file);
            q = next;
        }
        assert!((&q - &scene.desired.q).amax() < 1e-6, "{}: the path ends on another branch", p.file);
    }
}

fn task1_text() -> String {
    std::fs::read_to_string(scene_path("task1.toml")).unwrap()
}

/// Loads `text` as if it were scenes/<name>.
fn load_as(name: &str, text: &str) -> Result<Scene, SceneError> {
    Scene::from_str(text, &scene_path(name))
}

#[test]
fn a_missing_field_is_named() {
    let text: String = task1_text().lines().filter(|l| !l.trim_start().starts_with("a_px2")).collect::<Vec<_>>().join("\n");
    let msg = load_as("no_area.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("no_area.toml") && msg.contains("initial.a_px2"), "{msg}");
    let text: String = task1_text().lines().filter(|l| !l.trim_start().starts_with("depth_m")).collect::<Vec<_>>().join("\n");
    let msg = load_as("no_depth.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("no_depth.toml") && msg.contains("desired.depth_m"), "{msg}");
    // A typo is caught too, and a syntax error.
    let text = task1_text().replace("gain =", "gian =");
    let msg = load_as("typo.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("typo.toml") && msg.contains("control.gian"), "{msg}");
    let msg = load_as("syntax.toml", "name = \"x\"\n[target\n").unwrap_err().to_string();
    assert!(msg.contains("syntax.toml"), "{msg}");
    let text = task1_text().replace("gain = 0.6", "gain = nan");
    let msg = load_as("nan.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("control.gain"), "{msg}");
}

#[test]
fn an_unreachable_pose_is_named() {
    // Move the robot 2 m away from the table.
    let text = task1_text();
    let line = text.lines().find(|l| l.trim_start().starts_with("base_xyz_m")).unwrap();
    let far = text.replace(line, "base_xyz_m = [-2.0, 0.0, 0.0]");
    let e = load_as("far.toml", &far).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SceneError::Unreachable { .. }), "{e:?}");
    assert!(msg.contains("far.toml") && msg.contains("desired") && msg.contains("unreachable"), "{msg}");
}

#[test]
fn a_target_out_of_view_is_named() {
    // The paper's own y_g = 275 px for Task 1: below the bottom of the image.
    let text = task1_text();
    let line = text.lines().find(|l| l.trim_start().starts_with("y_g_px")).unwrap();
    let e = load_as("paper_yg.toml", &text.replace(line, "y_g_px = 275.0")).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SceneError::OutOfView { .. }), "{e:?}");
    assert!(msg.contains("paper_yg.toml") && msg.contains("initial.y_g_px"), "{msg}");
    // Centroid inside, outline over the edge.
    let e = load_as("edge.toml", &text.replace(line, "y_g_px = 240.0")).unwrap_err();
    assert!(matches!(e, SceneError::OutOfView { .. }) && e.to_string().contains("initial.y_g_px"), "{e}");
    // A desired depth so close that the target overflows the image.
    let line = text.lines().find(|l| l.trim_start().starts_with("depth_m")).unwrap();
    let e = load_as("close.toml", &text.replace(line, "depth_m = 0.02")).unwrap_err();
    assert!(matches!(e, SceneError::OutOfView { .. }) && e.to_string().contains("desired.depth_m"), "{e}");
}

#[test]
fn a_bad_robot_reference_is_named() {
    let text = task1_text().replace("puma260.urdf", "nope.urdf");
    let msg = load_as("nourdf.toml", &text).unwrap_err().to_string();
    assert!(msg.contains("nourdf.toml") && msg.contains("robot.urdf") && msg.contains("nope.urdf"), "{msg}");
}
