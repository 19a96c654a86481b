//! The sweeps' scoring and a small CI sweep: every baseline variant and the
//! paper's method from the same 30 starts per target (exact camera, seed 1),
//! against golden success counts (tests/golden/sweep/counts.json, made by
//! `moment-servo sweep --n 30 --seed 1 --renderer exact`: see
//! tests/golden/README.md); and the rule that a run ending within the
//! success bound is never a failure, whatever stopped the loop.

use moment_servo_core::estimator::{NetFile, NnTilt, TiltEstimator};
use moment_servo_core::servo::{Method, Servo, ServoConfig, StopReason};
use moment_servo_core::source::ExactCamera;
use moment_servo_core::target::Target;
use moment_servo_workbench::scene::desired_c_t_o;
use moment_servo_workbench::sweep::{InitialPose, SweepSpec, initial_pose, run_one, servo_for, within_success_bound};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;

fn spec(target: &str, methods: Vec<Method>, n: usize) -> SweepSpec {
    SweepSpec::new(target, methods, n, 1, "exact".into())
}

fn net(target: &Target) -> NnTilt {
    let f = NetFile::read(&moment_servo_core::data_dir().join(format!("scenes/nets/{}.json", target.name))).unwrap();
    NnTilt::with_target(f, target.clone()).unwrap()
}

#[test]
fn a_ci_sweep_matches_its_golden_success_counts() {
    let path = moment_servo_core::data_dir().join("tests/golden/sweep/counts.json");
    let golden: BTreeMap<String, BTreeMap<String, usize>> = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut failures = Vec::new();
    for (name, counts) in &golden {
        let target = Target::by_name(name).unwrap();
        let methods: Vec<Method> = counts.keys().map(|m| <Method as moment_servo_core::Named>::from_name(m).unwrap()).collect();
        let n = 30;
        let spec = spec(name, methods.clone(), n);
        let cam = moment_servo_core::camera::Intrinsics::default();
        let src = ExactCamera { cam };
        let nn = net(&target);
        let est = Some(&nn as &dyn TiltEstimator);
        let servos: Vec<_> = methods.iter().map(|&m| (m, servo_for(&spec, m, &target, &src, est).unwrap())).collect();
        let rows: Vec<_> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let pose = initial_pose(spec.seed, i, &target, &cam);
                servos.iter().map(|(m, s)| run_one(&spec, *m, s, &pose)).collect::<Vec<_>>()
            })
            .collect();
        for (m, want) in counts {
            let got = rows.iter().filter(|r| r.method.name() == m && r.success).count();
            eprintln!("{name} {m}: {got}/{n} succeed (golden {want})");
            if got != *want {
                failures.push(format!("{name} {m}: {got} of {n} succeed, golden {want}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A run the loop ends as `timeout` (a zero timeout) 0.05 mm from the
/// desired pose is a success; the same stop 5 mm away is not.
#[test]
fn a_run_ending_within_the_success_bound_is_never_a_failure() {
    let target = Target::whale().unwrap();
    let cam = moment_servo_core::camera::Intrinsics::default();
    let src = ExactCamera { cam };
    let spec = spec("whale", vec![Method::TAHRI2005], 1);
    let mut config = ServoConfig::new(Method::TAHRI2005, 0.6, 0.05, 0.1, &target);
    config.stop.timeout_s = 0.0;
    let servo = Servo::new(config, &target, &src, None, &desired_c_t_o(0.1)).unwrap();
    for (dx_m, ok) in [(5e-5, true), (5e-3, false)] {
        let c_t_o = Isometry3::from_parts(Translation3::new(dx_m, 0.0, 0.1), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1e-3));
        let pose = InitialPose { index: 0, depth_m: 0.1, tilt_deg: 0.0, tilt_dir_deg: 0.0, roll_deg: 0.0, u_px: 0.0, v_px: 0.0, c_t_o };
        let row = run_one(&spec, Method::TAHRI2005, &servo, &pose);
        assert_eq!(row.reason, StopReason::Timeout, "dx {dx_m}");
        assert_eq!(row.success, ok, "dx {dx_m}: {} mm, {} deg", row.pose_error_mm, row.pose_error_deg);
        assert_eq!(row.success, within_success_bound(row.pose_error_mm, row.pose_error_deg));
    }
    assert!(!within_success_bound(f64::NAN, 0.0));
}
