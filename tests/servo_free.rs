//! The loop on a free-flying camera (no arm): the control law alone, with the
//! analytic camera, from the paper's Task 1 tilt.

#[path = "../crates/core/tests/common/mod.rs"]
mod common;

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::control::Law;
use moment_servo_core::control::tahri::InvariantPair;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{FreeCamera, Method, Servo, ServoConfig, StopReason, StopRules};
use moment_servo_core::source::ExactCamera;
use moment_servo_core::target::Target;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn rzyx(alpha: f64, gamma: f64, beta: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), alpha)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), gamma)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), beta)
}

/// Initial: cd_R_c = Rz(-43.6) Ry(36) Rx(-30) degrees, target off-centre at 0.3 m.
fn task1_like() -> Isometry3<f64> {
    let cd_r_c = rzyx((-43.6f64).to_radians(), 36f64.to_radians(), (-30f64).to_radians());
    Isometry3::from_parts(Translation3::new(-0.03, 0.04, 0.3), cd_r_c.inverse())
}

fn run(method: Method, target: &Target, pair: InvariantPair) -> Summary {
    run_from(method, target, pair, task1_like())
}

fn run_from(method: Method, target: &Target, pair: InvariantPair, c_t_o: Isometry3<f64>) -> Summary {
    let cam = Intrinsics::default();
    let src = ExactCamera { cam };
    let cd_t_o = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
    let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: c_t_o };
    let config = ServoConfig {
        method,
        law: Law::default(),
        period_s: 0.05,
        z_d: 0.1,
        cx: 1.0,
        cy: 1.0,
        tahri_pair: pair,
        stop: StopRules::default(),
    };
    let servo = Servo::new(config, target, &src, None, &cd_t_o).unwrap();
    let (sum, _) = common::run_summarised(&servo, &mut plant, "free", &cd_t_o, |_| {});
    eprintln!(
        "{} on {}: {:?} after {:.2} s, pose error {:.4} mm {:.4} deg, path ratio {:.3}, fit {:?} R2 {:?}",
        method.name(),
        target.name,
        sum.reason,
        sum.time_s,
        sum.final_pose_error_mm,
        sum.final_pose_error_deg,
        sum.path_ratio,
        sum.exp_fit_rate_per_s,
        sum.exp_fit_r2
    );
    eprintln!("  detail: {}", sum.detail);
    sum
}

#[test]
fn true_angles_converge_straight() {
    for t in [Target::star().unwrap(), Target::whale().unwrap()] {
        let s = run(Method::TRUE_ANGLES, &t, InvariantPair::STAR);
        assert_eq!(s.reason, StopReason::Converged);
        assert!(s.final_pose_error_mm < 1.0 && s.final_pose_error_deg < 0.1);
    }
}

#[test]
fn a_run_writes_its_files() {
    use moment_servo::report::{FILES, run_to_dir};
    use moment_servo_sim::render::{CpuRenderer, Renderer};
    let cam = Intrinsics::default();
    let src = ExactCamera { cam };
    let star = Target::star().unwrap();
    let cd_t_o = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
    let c_t_o = Isometry3::from_parts(Translation3::new(0.01, -0.01, 0.2), rzyx(0.3, 0.2, -0.25).inverse());
    let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: c_t_o };
    let config = ServoConfig {
        method: Method::TRUE_ANGLES,
        law: Law::default(),
        period_s: 0.05,
        z_d: 0.1,
        cx: 1.0,
        cy: 1.0,
        tahri_pair: InvariantPair::STAR,
        stop: StopRules::default(),
    };
    let servo = Servo::new(config, &star, &src, None, &cd_t_o).unwrap();
    let dir = std::env::temp_dir().join(format!("moment-servo-run-{}", std::process::id()));
    let images = Renderer::Cpu(CpuRenderer::new(cam, 4).unwrap());
    let (sum, warnings) = run_to_dir(&servo, &mut plant, "free", &cd_t_o, Some(&images), &dir).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(sum.reason, StopReason::Converged);
    for f in FILES {
        assert!(std::fs::metadata(dir.join(f)).map(|m| m.len() > 0).unwrap_or(false), "{f} missing");
    }
    let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), sum.steps + 2, "header + one row per step");
}

/// Tahri-Chaumette 2005 is a local method: near the goal (10 deg of tilt,
/// 15 deg of roll, 1 cm off-centre, 20 % farther) it converges to the desired
/// pose on the whale with the paper's invariants c9, c10.
#[test]
fn tahri_baseline_converges_near_the_goal() {
    let cd_r_c = rzyx(15f64.to_radians(), 6f64.to_radians(), (-8f64).to_radians());
    let c_t_o = Isometry3::from_parts(Translation3::new(0.01, -0.005, 0.12), cd_r_c.inverse());
    let s = run_from(Method::TAHRI2005, &Target::whale().unwrap(), InvariantPair::WHALE, c_t_o);
    assert_eq!(s.reason, StopReason::Converged, "{}", s.detail);
    assert!(
        s.final_pose_error_mm < 1.0 && s.final_pose_error_deg < 1.0,
        "pose error {} mm {} deg",
        s.final_pose_error_mm,
        s.final_pose_error_deg
    );
}
