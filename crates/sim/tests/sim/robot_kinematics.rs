//! The f64 kinematics against rapier and against finite differences; bad URDFs.

use moment_servo_core::robot::{DiffIk, Robot, RobotError, RobotModel, puma260_urdf_path, se3};
use moment_servo_sim::world::{Props, SimConfig, SimWorld};
use nalgebra::{DVector, Isometry3, Vector6};

/// Deterministic xorshift, uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn config(&mut self, r: &Robot) -> DVector<f64> {
        DVector::from_iterator(r.dof(), r.limits().iter().map(|l| l.lower + (l.upper - l.lower) * self.next()))
    }
}

fn world() -> SimWorld {
    let w_t_b = se3::pose_from_xyz_rpy([-0.3, 0.1, 0.0], [0.0, 0.0, 0.4]);
    SimWorld::new(&puma260_urdf_path(), "camera", w_t_b, Props::default(), SimConfig::default()).unwrap()
}

/// Largest (position, rotation) gap between the f64 FK of every link and the
/// pose rapier holds for it.
fn worst_gap(sim: &SimWorld, q: &DVector<f64>) -> (f64, f64) {
    let poses = sim.robot.link_poses(q);
    let mut worst = (0.0f64, 0.0f64);
    let mut compared = 0;
    for (i, l) in sim.robot.model.links.iter().enumerate() {
        if let Some(p) = sim.link_pose_rapier(&l.name) {
            let (dp, dr) = se3::pose_distance(&(sim.w_t_b * poses[i]), &p);
            worst = (worst.0.max(dp), worst.1.max(dr));
            compared += 1;
        }
    }
    assert!(compared >= 8, "only {compared} links compared");
    worst
}

#[test]
fn fk_agrees_with_rapier_link_poses_over_random_configurations() {
    let mut sim = world();
    let mut rng = Rng(0x5eed);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..50 {
        let q = rng.config(&sim.robot);
        sim.set_configuration(&q).unwrap();
        let (dp, dr) = worst_gap(&sim, &sim.joint_state().q);
        worst = (worst.0.max(dp), worst.1.max(dr));
    }
    println!("FK vs rapier, 50 random configurations: worst {:.2e} m, {:.2e} rad", worst.0, worst.1);
    assert!(worst.0 < 1e-5 && worst.1 < 1e-5, "{worst:?}");
}

#[test]
fn fk_of_the_measured_joints_agrees_with_rapier_while_moving() {
    // The joint state read from rapier reproduces rapier's own link poses
    // after the motors have driven the arm under gravity.
    let mut sim = world();
    let mut rng = Rng(42);
    let q0 = DVector::from_vec(vec![0.2, 0.5, -2.0, -1.0, 1.2, -0.4]);
    sim.set_configuration(&q0).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..10 {
        let qd = DVector::from_iterator(6, sim.robot.limits().iter().map(|l| (rng.next() - 0.5) * 0.4 * l.velocity));
        let st = sim.step_control_period(&qd).unwrap();
        let (dp, dr) = worst_gap(&sim, &st.q);
        worst = (worst.0.max(dp), worst.1.max(dr));
    }
    println!("FK vs rapier while moving: worst {:.2e} m, {:.2e} rad", worst.0, worst.1);
    assert!(worst.0 < 1e-5 && worst.1 < 1e-5, "{worst:?}");
}

#[test]
fn camera_jacobian_agrees_with_finite_differences_of_fk() {
    let robot = Robot::from_urdf_file(&puma260_urdf_path(), "camera").unwrap();
    let mut rng = Rng(7);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for _ in 0..100 {
        let q = rng.config(&robot);
        let (t0, j) = robot.jacobian_tip(&q);
        let (_, jb) = robot.jacobian_base(&q);
        for i in 0..6 {
            let mut qp = q.clone();
            qp[i] += h;
            let mut qm = q.clone();
            qm[i] -= h;
            // Camera frame: the body twist log(T0^-1 T(q +- h e_i)) / h.
            let xi: Vector6<f64> = (se3::log(&(t0.inverse() * robot.fk(&qp))) - se3::log(&(t0.inverse() * robot.fk(&qm)))) / (2.0 * h);
            // Base frame: the tip origin's velocity and the angular velocity in b.
            let (tp, tm) = (robot.fk(&qp), robot.fk(&qm));
            let v_b = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let w_b = se3::rotation_log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
            for k in 0..3 {
                worst = worst
                    .max((xi[k] - j[(k, i)]).abs())
                    .max((xi[k + 3] - j[(k + 3, i)]).abs())
                    .max((v_b[k] - jb[(k, i)]).abs())
                    .max((w_b[k] - jb[(k + 3, i)]).abs());
            }
        }
    }
    println!("Jacobian vs finite differences, 100 configurations: worst {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn round_trip_angles_fk_ik_angles() {
    let robot = Robot::from_urdf_file(&puma260_urdf_path(), "camera").unwrap();
    let mut rng = Rng(99);
    for _ in 0..20 {
        let q = rng.config(&robot);
        let t = robot.fk(&q);
        let seed = DVector::from_iterator(6, q.iter().map(|v| v + 0.05 * (rng.next() - 0.5)));
        let back = robot.inverse_kinematics(&t, &robot.clamp_to_limits(&seed), &Default::default()).unwrap();
        let (dp, dr) = se3::pose_distance(&robot.fk(&back), &t);
        assert!(dp < 1e-9 && dr < 1e-9);
    }
    // Differential: q -> twist of a small step -> IK -> q again.
    let q = DVector::from_vec(vec![0.2, 0.5, -2.0, -1.0, 1.2, -0.4]);
    let dq = DVector::from_vec(vec![0.01, -0.02, 0.015, 0.03, -0.01, 0.02]);
    let twist = se3::log(&(robot.fk(&q).inverse() * robot.fk(&(&q + &dq)))) / 0.05;
    let s = DiffIk::new(&robot).solve(&q, &twist, 0.05).unwrap();
    assert!((s.qd * 0.05 - dq).amax() < 1e-9);
}

const GOOD_HEAD: &str = r#"<robot name="r">
  <link name="base"/>
  <link name="a"/>
  <link name="b"/>
"#;

fn joint(name: &str, parent: &str, child: &str, limit: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
           <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>{limit}</joint>
"#
    )
}

const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#;

fn parse(name: &str, text: &str) -> Result<RobotModel, RobotError> {
    RobotModel::from_urdf_str(text, name)
}

#[test]
fn a_good_small_urdf_loads() {
    let text = format!("{GOOD_HEAD}{}{}</robot>", joint("j1", "base", "a", LIMIT), joint("j2", "a", "b", LIMIT));
    let m = parse("good.urdf", &text).unwrap();
    assert_eq!(m.joints.len(), 2);
    let r = Robot::new(m, "b").unwrap();
    assert_eq!(r.dof(), 2);
}

#[test]
fn malformed_urdf_is_a_clear_error() {
    let e = parse("malformed.urdf", "<robot name=\"r\"><link name=\"a\"></robot>").unwrap_err();
    assert!(matches!(e, RobotError::Malformed { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("malformed.urdf"), "{msg}");
    // Not XML at all, and an empty file.
    assert!(matches!(parse("x.urdf", "hello"), Err(RobotError::Malformed { .. })));
    assert!(parse("empty.urdf", "").is_err());
}

#[test]
fn a_kinematic_loop_is_named() {
    // base -> a -> b -> a again.
    let text =
        format!("{GOOD_HEAD}{}{}{}</robot>", joint("j1", "base", "a", LIMIT), joint("j2", "a", "b", LIMIT), joint("j3", "b", "a", LIMIT));
    let e = parse("loop.urdf", &text).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::Loop { .. }), "{e:?}");
    assert!(msg.contains("loop.urdf") && msg.contains("j3") && msg.contains("`a`") || msg.contains("a ("), "{msg}");
    // A cycle with no root at all.
    let text = format!(
        "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/>{}{}</robot>",
        joint("j1", "a", "b", LIMIT),
        joint("j2", "b", "a", LIMIT)
    );
    assert!(matches!(parse("cycle.urdf", &text), Err(RobotError::Loop { .. })));
}

#[test]
fn a_missing_joint_is_named() {
    // Link b is not connected: two roots.
    let text = format!("{GOOD_HEAD}{}</robot>", joint("j1", "base", "a", LIMIT));
    let e = parse("missing_joint.urdf", &text).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, RobotError::Disconnected { .. }), "{e:?}");
    assert!(msg.contains("missing_joint.urdf") && msg.contains("\"b\"") && msg.contains("joint is missing"), "{msg}");
    // A joint that names a link that does not exist.
    let text = format!("{GOOD_HEAD}{}{}</robot>", joint("j1", "base", "a", LIMIT), joint("j2", "a", "nowhere", LIMIT));
    let msg = parse("dangling.urdf", &text).unwrap_err().to_string();
    assert!(msg.contains("dangling.urdf") && msg.contains("j2") && msg.contains("child") && msg.contains("nowhere"), "{msg}");
    // The shipped arm without its camera mount: the camera link is cut off.
    let text = std::fs::read_to_string(puma260_urdf_path()).unwrap();
    let start = text.find("<joint name=\"camera_mount\"").unwrap();
    let end = start + text[start..].find("</joint>").unwrap() + "</joint>".len();
    let cut = format!("{}{}", &text[..start], &text[end..]);
    let msg = parse("puma_no_mount.urdf", &cut).unwrap_err().to_string();
    assert!(msg.contains("camera") && msg.contains("joint is missing"), "{msg}");
}

#[test]
fn nan_and_bad_limits_are_named() {
    for (limit, field) in [
        (r#"<limit lower="nan" upper="1" effort="1" velocity="1"/>"#, "limit.lower"),
        (r#"<limit lower="-1" upper="NaN" effort="1" velocity="1"/>"#, "limit.upper"),
        (r#"<limit lower="-1" upper="1" effort="1" velocity="nan"/>"#, "limit.velocity"),
        (r#"<limit lower="-1" upper="1" effort="inf" velocity="1"/>"#, "limit.effort"),
        (r#"<limit lower="1" upper="-1" effort="1" velocity="1"/>"#, "limit.upper"),
        (r#"<limit lower="-1" upper="1" effort="1" velocity="0"/>"#, "limit.velocity"),
    ] {
        let text = format!("{GOOD_HEAD}{}{}</robot>", joint("j1", "base", "a", LIMIT), joint("elbow", "a", "b", limit));
        let e = parse("nan.urdf", &text).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, RobotError::BadValue { .. }), "{limit}: {e:?}");
        assert!(msg.contains("nan.urdf") && msg.contains("elbow") && msg.contains(field), "{limit}: {msg}");
    }
    // A NaN in an origin.
    let text = format!("{GOOD_HEAD}{}</robot>", joint("j1", "base", "a", LIMIT)).replace("0 0 0.1", "0 nan 0.1");
    let msg = parse("nan_origin.urdf", &text).unwrap_err().to_string();
    assert!(msg.contains("origin.xyz[1]"), "{msg}");
}

#[test]
fn bad_urdf_files_fail_the_sim_cleanly() {
    let dir = std::env::temp_dir().join(format!("moment-servo-bad-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("loop.urdf");
    let text =
        format!("{GOOD_HEAD}{}{}{}</robot>", joint("j1", "base", "a", LIMIT), joint("j2", "a", "b", LIMIT), joint("j3", "b", "a", LIMIT));
    std::fs::write(&path, text).unwrap();
    let e = SimWorld::new(&path, "b", Isometry3::identity(), Props::default(), SimConfig::default()).err().unwrap();
    assert!(e.to_string().contains("loop.urdf"), "{e}");
    let e = SimWorld::new(&dir.join("absent.urdf"), "b", Isometry3::identity(), Props::default(), SimConfig::default()).err().unwrap();
    assert!(e.to_string().contains("absent.urdf"), "{e}");
    // A tip that is not in the model.
    let e = Robot::from_urdf_file(&puma260_urdf_path(), "gripper").unwrap_err();
    assert!(matches!(e, RobotError::MissingTipLink { .. }) && e.to_string().contains("gripper"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_urdf_loads_in_the_standard_urdf_parser() {
    // urdfdom's check_urdf (Debian: liburdfdom-tools), where installed.
    match std::process::Command::new("check_urdf").arg(puma260_urdf_path()).output() {
        Ok(out) => {
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "check_urdf failed: {text}{}", String::from_utf8_lossy(&out.stderr));
            assert!(text.contains("Successfully Parsed XML") && text.contains("camera"), "{text}");
        }
        Err(_) => println!("check_urdf not installed (apt-get install liburdfdom-tools): only urdf-rs checked"),
    }
    // urdf-rs, the parser rapier3d-urdf uses.
    let robot = urdf_rs::read_file(puma260_urdf_path()).unwrap();
    assert_eq!(robot.links.len(), 9);
}
