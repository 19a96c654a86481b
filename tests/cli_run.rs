//! `moment-servo run` on bad input and on a run that fails: a clear reason on
//! stderr or in summary.json, exit status 2 for bad input, the log intact, the
//! arm stopped.

mod support;

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_moment-servo"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("moment-servo-cli-run-{}-{name}", std::process::id()))
}

#[test]
fn an_unknown_method_is_a_usage_error() {
    let out = bin().args(["run", "scenes/task1.toml", "--method", "bogus"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'bogus'"));
}

#[test]
fn a_network_for_another_target_is_refused() {
    let out = bin()
        .args(["run", "scenes/task1.toml", "--method", "nn", "--net", "scenes/nets/whale.json", "--renderer", "exact", "--out"])
        .arg(tmp("net"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("trained for target `whale`") && err.contains("`star`"), "{err}");
}

#[test]
fn a_lost_target_ends_the_run_with_its_reason_and_an_intact_log() {
    let dir = tmp("lost");
    let out = bin().args(["run", "scenes/task2.toml", "--method", "tahri2005", "--renderer", "exact", "--out"]).arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "a failed run is a result: {err}");
    assert!(err.contains("FAILED: left_field_of_view after"), "{err}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["reason"], "left_field_of_view");
    assert_eq!(summary["outcome"], "failed");
    let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let lines: Vec<&str> = log.lines().collect();
    let cols = lines[0].split(',').count();
    assert!(lines.len() >= 2 && lines.iter().all(|l| l.split(',').count() == cols), "ragged or empty log");
    assert!(Path::new(&dir.join("images.png")).exists());
}

/// A simulated run writes its camera as a ROS camera_info YAML that the
/// calibration reader reads back: the realistic model's distortion where it
/// imaged the run, none for the ideal camera.
#[test]
fn a_run_writes_its_camera_as_camera_info() {
    use moment_servo_vision::calib::Calibration;
    use moment_servo_vision::lens::Distortion;
    use moment_servo_vision::sensor::{CameraModel, SensorModel};
    use moment_servo_workbench::scene::Scene;
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/task1.toml")).unwrap();
    assert_eq!(scene.camera_model, CameraModel::Realistic(SensorModel::default()), "the task scenes set the JAI model");
    for (name, extra, distortion) in
        [("info_real", &[][..], SensorModel::default().distortion), ("info_ideal", &["--renderer", "exact"][..], Distortion::NONE)]
    {
        let dir = tmp(name);
        let out = bin().args(["run", "scenes/task1.toml", "--method", "tahri2005"]).args(extra).arg("--out").arg(&dir).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        support::assert_user_text("run", &said);
        let c = Calibration::from_file(&dir.join("camera_info.yaml")).unwrap();
        assert_eq!(c.intrinsics, scene.camera, "{name}");
        assert_eq!(c.distortion, distortion, "{name}");
    }
}

/// After any end the arm is commanded to zero velocity and comes to rest: under
/// the command the run leaves held, its joints do not move over the next 0.2 s
/// and report zero velocity (rapier puts the resting arm to sleep and keeps
/// its last joint velocities; `SimWorld::joint_state` reports a sleeping link at rest).
#[test]
fn the_arm_is_stopped_after_a_failed_run() {
    use moment_servo_core::control::Law;
    use moment_servo_core::control::tahri::InvariantPair;
    use moment_servo_core::servo::{Method, Plant, Servo, ServoConfig, StopReason, StopRules};
    use moment_servo_core::source::ExactCamera;
    use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
    use moment_servo_workbench::scene::Scene;
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/task2.toml")).unwrap();
    let src = ExactCamera { cam: scene.camera };
    let config = ServoConfig {
        method: Method::TAHRI2005,
        law: Law::default(),
        period_s: 0.05,
        z_d: scene.depth_m,
        cx: 1.0,
        cy: 1.0,
        tahri_pair: InvariantPair::STAR,
        stop: StopRules::default(),
    };
    let servo = Servo::new(config, &scene.target, &src, None, &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
    let out = servo.run(&mut plant, |_| {});
    assert_eq!(out.reason, StopReason::LeftFieldOfView);
    let q0 = plant.joints().unwrap().0;
    // 0.2 s of physics under the command the run left held on the motors.
    for _ in 0..200 {
        plant.sim.step_physics();
    }
    let (q1, qd1) = plant.joints().unwrap();
    let dq: Vec<f64> = q1.iter().zip(&q0).map(|(a, b)| a - b).collect();
    assert!(dq.iter().all(|d| d.abs() < 1e-5), "the arm moved after the stop: {dq:?}");
    assert!(qd1.iter().all(|v| v.abs() < 1e-4), "the arm at rest reports joint velocities {qd1:?}");
}

/// A camera that breaks mid-run (non-finite moments from the 20th image on)
/// and a network that starts answering NaN: each run ends with its own
/// reason, in summary.json too, the log keeps every row written before, and
/// the arm is left commanded to rest.
#[test]
fn a_nan_in_the_loop_is_a_safe_stop() {
    use moment_servo::report::run_to_dir;
    use moment_servo_core::camera::Intrinsics;
    use moment_servo_core::estimator::{EstimateError, Tilt, TiltEstimator, TrueTilt, View};
    use moment_servo_core::moments::Moments;
    use moment_servo_core::servo::{Method, Plant, Servo, StopReason};
    use moment_servo_core::source::SourceError;
    use moment_servo_core::source::{ExactCamera, MomentSource};
    use moment_servo_core::target::Target;
    use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
    use moment_servo_workbench::scene::Scene;
    use nalgebra::Isometry3;
    use std::sync::atomic::{AtomicUsize, Ordering};

    struct Breaking {
        inner: ExactCamera,
        calls: AtomicUsize,
    }
    impl MomentSource for Breaking {
        fn moments(&self, t: &Target, p: &Isometry3<f64>, order: usize) -> Result<Moments, SourceError> {
            let m = self.inner.moments(t, p, order)?;
            if self.calls.fetch_add(1, Ordering::SeqCst) < 20 {
                return Ok(m);
            }
            Ok(Moments::from_data(order, m.data().iter().map(|_| f64::NAN).collect()))
        }
        fn intrinsics(&self) -> &Intrinsics {
            self.inner.intrinsics()
        }
    }
    struct Failing {
        calls: AtomicUsize,
    }
    impl TiltEstimator for Failing {
        fn name(&self) -> String {
            "failing".into()
        }
        fn estimate(&self, view: &View<'_>) -> Result<Tilt, EstimateError> {
            let t = TrueTilt.estimate(view)?;
            Ok(if self.calls.fetch_add(1, Ordering::SeqCst) < 20 { t } else { Tilt::new(f64::NAN, t.gamma) })
        }
    }

    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/task1.toml")).unwrap();
    let config = |method| scene.servo_config(method);
    let broken_camera = Breaking { inner: ExactCamera { cam: scene.camera }, calls: AtomicUsize::new(0) };
    let exact = ExactCamera { cam: scene.camera };
    let failing = Failing { calls: AtomicUsize::new(0) };
    let cases: [(&str, Servo, StopReason, &str); 2] = [
        (
            "camera",
            Servo::new(config(Method::TRUE_ANGLES), &scene.target, &broken_camera, None, &scene.desired.c_t_o).unwrap(),
            StopReason::BadImage,
            "bad_image",
        ),
        (
            "network",
            Servo::new(config(Method::NN), &scene.target, &exact, Some(&failing), &scene.desired.c_t_o).unwrap(),
            StopReason::EstimatorFailure,
            "estimator_failure",
        ),
    ];
    for (what, servo, reason, name) in cases {
        let dir = tmp(&format!("nan-{what}"));
        let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
        let (summary, _) = run_to_dir(&servo, &mut plant, &scene.name, &scene.desired.c_t_o, None, &dir).unwrap();
        assert_eq!(summary.reason, reason, "{what}: {}", summary.detail);
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(json["reason"], name);
        assert!(
            json["detail"].as_str().unwrap().contains("not finite") || json["detail"].as_str().unwrap().contains("non-finite"),
            "{what}: {json}"
        );
        let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
        let lines: Vec<&str> = log.lines().collect();
        let cols = lines[0].split(',').count();
        assert!(lines.len() >= 19 && lines.iter().all(|l| l.split(',').count() == cols), "{what}: {} rows", lines.len());
        let q0 = plant.joints().unwrap().0;
        for _ in 0..200 {
            plant.sim.step_physics();
        }
        let dq: Vec<f64> = plant.joints().unwrap().0.iter().zip(&q0).map(|(a, b)| a - b).collect();
        assert!(dq.iter().all(|d| d.abs() < 1e-5), "{what}: the arm moved after the stop: {dq:?}");
    }
}
