//! The simulated arm: a constant camera twist through the IK and the joint
//! motors moves the simulated camera as the twist predicts; the joint state is
//! rapier's.

use moment_servo_core::robot::{DiffIk, puma260_urdf_path, se3};
use moment_servo_sim::world::{Props, SimConfig, SimWorld};
use nalgebra::{DVector, Isometry3, Vector6};

fn deg(v: &[f64]) -> DVector<f64> {
    DVector::from_iterator(v.len(), v.iter().map(|x| x.to_radians()))
}

/// Commands the camera twist `twist` (camera frame) for `periods` control
/// periods from `q0`; returns the worst (m, rad) gap between rapier's camera
/// pose and the prediction w_T_c(0) exp(t twist) at the end of each period.
fn track(q0: &DVector<f64>, twist: &Vector6<f64>, periods: usize) -> (f64, f64, SimWorld) {
    let mut sim = SimWorld::new(&puma260_urdf_path(), "camera", Isometry3::identity(), Props::default(), SimConfig::default()).unwrap();
    sim.set_configuration(q0).unwrap();
    // Let the arm settle under gravity on its servos before the clock starts.
    let zero = DVector::zeros(6);
    for _ in 0..4 {
        sim.step_control_period(&zero).unwrap();
    }
    let robot = sim.robot.clone();
    let ik = DiffIk::new(&robot);
    let dt = sim.config.control_period_s;
    let w_t_c0 = sim.w_t_c_rapier().unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for k in 1..=periods {
        let q = sim.joint_state().q;
        let step = ik.solve(&q, twist, dt).unwrap();
        sim.step_control_period(&step.qd).unwrap();
        let predicted = w_t_c0 * se3::exp(&(twist * (dt * k as f64)));
        let (dp, dr) = se3::pose_distance(&predicted, &sim.w_t_c_rapier().unwrap());
        worst = (worst.0.max(dp), worst.1.max(dr));
    }
    (worst.0, worst.1, sim)
}

#[test]
fn a_constant_camera_twist_for_one_second_moves_the_camera_as_predicted() {
    // A Task-like configuration (camera looking down at the table) and a twist
    // that approaches and turns: 5.5 cm and 16 degrees in 1 s.
    let q0 = deg(&[-20.0, 25.0, -160.0, -180.0, 45.0, -20.0]);
    let twist = Vector6::new(0.01, -0.02, 0.05, 0.1, -0.15, 0.2);
    let (dp, dr, sim) = track(&q0, &twist, 20);
    println!("constant twist for {:.2} s: worst gap {:.3} mm, {:.4} deg", 20.0 * sim.config.control_period_s, dp * 1e3, dr.to_degrees());
    assert!(dp < 1e-3, "{dp} m");
    assert!(dr.to_degrees() < 0.1, "{} deg", dr.to_degrees());
    // The motion really happened.
    let moved = se3::pose_distance(&sim.w_t_c_rapier().unwrap(), &(sim.w_t_b * sim.robot.fk(&q0)));
    assert!(moved.0 > 0.04 && moved.1 > 0.2, "{moved:?}");
}

#[test]
fn an_approach_from_a_task_start_moves_the_camera_as_predicted() {
    // Task 2's initial configuration (camera 0.53 m from the target, tilted):
    // 10 cm along the optical axis while turning about x and y.
    let scene = moment_servo_workbench::scene::Scene::load(&moment_servo_core::data_dir().join("scenes/task2.toml")).unwrap();
    let twist = Vector6::new(0.0, 0.0, 0.1, 0.05, 0.05, 0.0);
    let (dp, dr, _) = track(&scene.initial.q, &twist, 20);
    println!("approach from task 2's start for 1 s: worst gap {:.3} mm, {:.4} deg", dp * 1e3, dr.to_degrees());
    assert!(dp < 1e-3 && dr.to_degrees() < 0.1);
}

#[test]
fn the_joint_state_is_rapiers_not_the_integrated_command() {
    // Drive joint 5 toward its lower limit for longer than it can go: the
    // integrated command would pass the limit; rapier's joint stops at it.
    let mut sim = SimWorld::new(&puma260_urdf_path(), "camera", Isometry3::identity(), Props::default(), SimConfig::default()).unwrap();
    let q0 = deg(&[0.0, 40.0, -150.0, -170.0, -20.0, 0.0]);
    sim.set_configuration(&q0).unwrap();
    let lower = sim.robot.limits()[4].lower;
    let mut qd = DVector::zeros(6);
    qd[4] = -1.0;
    let mut commanded = q0[4];
    for _ in 0..10 {
        sim.step_control_period(&qd).unwrap();
        commanded += qd[4] * sim.config.control_period_s;
    }
    let q = sim.joint_state().q;
    assert!(commanded < lower - 0.3, "the command runs past the limit");
    assert!(q[4] >= lower - 2e-3 && q[4] < lower + 0.01, "joint5 {} vs lower limit {lower}", q[4]);
    // And the other joints held still.
    for i in [0, 1, 2, 3, 5] {
        assert!((q[i] - q0[i]).abs() < 1e-3, "joint {} drifted by {}", i + 1, q[i] - q0[i]);
    }
}

#[test]
fn commands_over_the_velocity_limit_are_refused() {
    let mut sim = SimWorld::new(&puma260_urdf_path(), "camera", Isometry3::identity(), Props::default(), SimConfig::default()).unwrap();
    let mut qd = DVector::zeros(6);
    qd[1] = 10.0;
    let e = sim.step_control_period(&qd).unwrap_err();
    assert!(e.to_string().contains("joint2"), "{e}");
    qd[1] = f64::NAN;
    assert!(sim.step_control_period(&qd).is_err());
    assert!(sim.step_control_period(&DVector::zeros(5)).is_err());
}

#[test]
fn contacts_with_the_table_are_seen() {
    // The base sunk 0.25 m into the table: the waist column meets the table top.
    let w_t_b = Isometry3::translation(0.0, 0.0, -0.25);
    let mut sim = SimWorld::new(&puma260_urdf_path(), "camera", w_t_b, Props::default(), SimConfig::default()).unwrap();
    sim.step_control_period(&DVector::zeros(6)).unwrap();
    assert!(sim.arm_contacts() > 0);
    // At a normal height, none.
    let mut sim = SimWorld::new(&puma260_urdf_path(), "camera", Isometry3::identity(), Props::default(), SimConfig::default()).unwrap();
    sim.step_control_period(&DVector::zeros(6)).unwrap();
    assert_eq!(sim.arm_contacts(), 0);
}

#[test]
fn a_joint_that_moves_no_mass_is_refused() {
    let dir = std::env::temp_dir().join(format!("moment-servo-massless-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("massless.urdf");
    std::fs::write(
        &path,
        r#"<robot name="r"><link name="base"/><link name="arm"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
           <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
           <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
    )
    .unwrap();
    let e = SimWorld::new(&path, "arm", Isometry3::identity(), Props::default(), SimConfig::default()).err().unwrap();
    let msg = e.to_string();
    assert!(msg.contains("massless.urdf") && msg.contains("j1"), "{msg}");
    std::fs::remove_dir_all(&dir).ok();
}
