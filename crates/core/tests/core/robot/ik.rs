//! The differential and pose IK of `robot::ik` on the PUMA 260 and the FR3:
//! twists met, limits kept, bad inputs refused.

use moment_servo_core::robot::{DiffIk, PoseIkOptions, Robot, RobotError, fr3_urdf_path, puma260_urdf_path, se3};
use nalgebra::{DVector, Vector6};

fn puma() -> Robot {
    Robot::from_urdf_file(&puma260_urdf_path(), "camera").unwrap()
}

fn q0() -> DVector<f64> {
    DVector::from_vec(vec![0.2, 0.5, -0.9, -0.3, 1.2, -0.4])
}

#[test]
fn one_step_reaches_the_exponential_of_the_twist() {
    let r = puma();
    let ik = DiffIk::new(&r);
    let tw = Vector6::new(0.05, -0.02, 0.03, 0.2, -0.1, 0.3);
    let s = ik.solve(&q0(), &tw, 0.05).unwrap();
    let reached = r.fk(&(q0() + &s.qd * 0.05));
    let want = r.fk(&q0()) * se3::exp(&(tw * 0.05));
    let (dp, dr) = se3::pose_distance(&reached, &want);
    assert!(dp < 1e-10 && dr < 1e-10, "{dp} {dr}");
}

#[test]
fn checked_solver_names_the_joint_over_its_speed() {
    let r = puma();
    let ik = DiffIk::new(&r);
    let tw = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 10.0);
    match ik.solve(&q0(), &tw, 0.05) {
        Err(RobotError::VelocityLimit { joint, .. }) => assert!(joint.starts_with("joint")),
        other => panic!("expected a velocity limit error, got {other:?}"),
    }
    // Clamped: scaled to the limit, direction kept.
    let s = ik.solve_clamped(&q0(), &tw, 0.05).unwrap();
    assert!(s.twist_scale < 1.0);
    for (v, l) in s.qd.iter().zip(r.limits()) {
        assert!(v.abs() <= l.velocity * (1.0 + 1e-9));
    }
}

#[test]
fn clamped_solver_stops_at_position_limits() {
    let r = puma();
    let ik = DiffIk::new(&r);
    let mut q = q0();
    q[4] = r.limits()[4].lower + 1e-4; // joint5 near its lower limit
    // Push joint5 down: a rotation about its axis expressed in the tip frame.
    let (_, j) = r.jacobian_tip(&q);
    let tw = Vector6::from_column_slice(j.column(4).as_slice()) * -0.5;
    let s = ik.solve_clamped(&q, &tw, 0.05).unwrap();
    assert!(q[4] + s.qd[4] * 0.05 >= r.limits()[4].lower - 1e-12);
    assert!(s.clamped.contains(&4));
    assert!(matches!(ik.solve(&q, &tw, 0.05), Err(RobotError::PositionLimit { .. })));
}

#[test]
fn pose_ik_round_trip() {
    let r = puma();
    let q = q0();
    let t = r.fk(&q);
    let seed = &q + DVector::from_vec(vec![0.1, -0.1, 0.1, 0.1, -0.1, 0.1]);
    let back = r.inverse_kinematics(&t, &seed, &PoseIkOptions::default()).unwrap();
    assert!((back - q).amax() < 1e-8);
}

#[test]
fn unreachable_pose_is_an_error() {
    let r = puma();
    let far = r.fk(&q0()) * nalgebra::Translation3::new(0.0, 0.0, 2.0);
    assert!(matches!(r.inverse_kinematics(&far, &q0(), &PoseIkOptions::default()), Err(RobotError::Unreachable { .. })));
}

fn fr3() -> Robot {
    Robot::from_urdf_file(&fr3_urdf_path(), "camera").unwrap()
}

/// Franka's ready pose, turned a little so no joint sits at mid-range.
fn fr3_q0() -> DVector<f64> {
    DVector::from_vec(vec![0.3, -0.6, 0.4, -2.2, 0.2, 1.9, 0.5])
}

/// Smallest distance of any joint to either end of its range, rad.
fn margin(r: &Robot, q: &DVector<f64>) -> f64 {
    r.limits().iter().zip(q.iter()).map(|(l, &v)| (v - l.lower).min(l.upper - v)).fold(f64::INFINITY, f64::min)
}

/// On the FR3 the step still reaches exp(dt [twist]) to the 6-joint
/// arms' 1e-10, and the extra joint moves towards mid-range: H(q) falls
/// where the minimum-norm step (gain 0) leaves it.
#[test]
fn redundant_arm_meets_the_twist_and_pulls_towards_mid_range() {
    let r = fr3();
    let q = fr3_q0();
    let tw = Vector6::new(0.05, -0.02, 0.03, 0.2, -0.1, 0.3);
    let h = |q: &DVector<f64>| -> f64 {
        r.limits().iter().zip(q.iter()).map(|(l, &v)| ((v - 0.5 * (l.upper + l.lower)) / (0.5 * (l.upper - l.lower))).powi(2)).sum::<f64>()
            / 2.0
    };
    let want = r.fk(&q) * se3::exp(&(tw * 0.05));
    let mut ik = DiffIk::new(&r);
    let s = ik.solve(&q, &tw, 0.05).unwrap();
    let (dp, dr) = se3::pose_distance(&r.fk(&(&q + &s.qd * 0.05)), &want);
    assert!(dp < 1e-10 && dr < 1e-10, "{dp} {dr}");
    ik.options.null_space_gain = 0.0;
    let m = ik.solve(&q, &tw, 0.05).unwrap();
    let (dp, dr) = se3::pose_distance(&r.fk(&(&q + &m.qd * 0.05)), &want);
    assert!(dp < 1e-10 && dr < 1e-10, "{dp} {dr}");
    assert!((&s.qd - &m.qd).norm() > 1e-3, "the null-space term moved nothing");
    assert!(h(&(&q + &s.qd * 0.05)) < h(&(&q + &m.qd * 0.05)));
}

/// A long run on the FR3: 200 s (25 laps) of a closed camera path,
/// T(t) = T0 exp(xi(t)) with xi periodic (5 cm and 0.3 rad), at 100 Hz
/// through the checked solver (which fails on any limit), each step the
/// body twist log(T_c(q)^-1 T(t + dt)) / dt. Every step meets its twist to
/// the 6-joint arms' 1e-10 and every joint stays inside its range with a
/// margin; the minimum-norm solver (gain 0) on the same camera path
/// drifts further through the null space and comes closer to a limit.
#[test]
fn a_long_run_keeps_every_fr3_joint_inside_its_limits() {
    let r = fr3();
    let dt = 0.01;
    let t0 = r.fk(&fr3_q0());
    let w = 2.0 * std::f64::consts::PI / 8.0;
    let path = |t: f64| {
        let (s1, s2, c1) = ((w * t).sin(), (2.0 * w * t).sin(), (w * t).cos() - 1.0);
        t0 * se3::exp(&Vector6::new(0.05 * s1, 0.05 * s2, 0.03 * c1, 0.3 * s2, 0.2 * c1, 0.3 * s1))
    };
    let run = |gain: f64| -> (f64, f64, f64, Result<(), RobotError>) {
        let mut ik = DiffIk::new(&r);
        ik.options.null_space_gain = gain;
        let mut q = fr3_q0();
        let (mut worst, mut min_margin, mut drift) = (0.0f64, margin(&r, &q), 0.0f64);
        for k in 0..20_000 {
            let want = path((k + 1) as f64 * dt);
            let tw = se3::log(&(r.fk(&q).inverse() * want)) / dt;
            match ik.solve(&q, &tw, dt) {
                Ok(s) => q += s.qd * dt,
                Err(e) => return (worst, min_margin, drift, Err(e)),
            }
            let (dp, dr) = se3::pose_distance(&r.fk(&q), &want);
            worst = worst.max(dp).max(dr);
            min_margin = min_margin.min(margin(&r, &q));
            if k % 800 == 799 {
                // Back at T0 after each lap: how far the joints have wandered.
                drift = drift.max((&q - fr3_q0()).amax());
            }
        }
        (worst, min_margin, drift, Ok(()))
    };
    let (worst, min_margin, drift, result) = run(DiffIk::new(&r).options.null_space_gain);
    let (worst0, min_margin0, drift0, result0) = run(0.0);
    println!(
        "FR3, 25 laps of a closed camera path, 20000 steps of 10 ms:\n  null-space gain 1: largest pose error per step {worst:.2e}, \
         smallest limit margin {min_margin:.3} rad, largest joint drift after a lap {drift:.3} rad, {result:?}\n  \
         gain 0 (minimum norm): {worst0:.2e}, {min_margin0:.3} rad, {drift0:.3} rad, {result0:?}"
    );
    result.unwrap();
    assert!(worst < 1e-10, "{worst}");
    assert!(min_margin > 0.1 && min_margin > min_margin0, "{min_margin} {min_margin0}");
    assert!(drift < 0.1 && drift < drift0, "{drift} {drift0}");
}

#[test]
fn bad_inputs_are_errors() {
    let r = puma();
    let ik = DiffIk::new(&r);
    let tw = Vector6::zeros();
    assert!(matches!(ik.solve(&DVector::zeros(5), &tw, 0.05), Err(RobotError::WrongDof { .. })));
    let mut q = q0();
    q[2] = f64::NAN;
    assert!(matches!(ik.solve(&q, &tw, 0.05), Err(RobotError::NonFinite { .. })));
    assert!(matches!(ik.solve(&q0(), &tw, 0.0), Err(RobotError::BadPeriod { .. })));
    let mut bad = tw;
    bad[3] = f64::INFINITY;
    assert!(matches!(ik.solve_clamped(&q0(), &bad, 0.05), Err(RobotError::BadTwist { .. })));
}
