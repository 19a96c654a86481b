//! How the scenes' robot bases and IK branches were chosen for the closed
//! loop: the camera path the arm must follow is the servo's own, not a
//! straight line. For each task this runs the law (true-angles, exact camera)
//! on a free-flying camera from the task's initial view, samples the camera
//! path o_T_c(t) (4 samples per control period, exact: the twist is held
//! constant over a period), then for base placements around the target and
//! every IK branch of the initial pose follows the path by continuation and
//! scores it: the smallest singular value of the camera Jacobian (the damped
//! least squares IK damps below 0.02), joint limit margins, joint speeds
//! against their limits and the elbow / wrist heights above the table.
//!
//! `cargo run --profile test --example servo_placement [--robot ur5e|fr3] [TASK 1-4]`
//! prints the best layouts per task with the base pose and joint seeds to
//! paste into scenes/taskN.toml (the PUMA 260) or robots/ROBOT.toml (another
//! arm); `... servo_placement [--robot ur5e] scenes/task1.toml ...` scores the
//! layouts the scene files (or the robot file, for that scene) hold.
use moment_servo_core::control::Law;
use moment_servo_core::control::tahri::InvariantPair;
use moment_servo_core::robot::{PoseIkOptions, Robot, fr3_urdf_path, puma260_urdf_path, se3, ur5e_urdf_path};
use moment_servo_core::servo::{FreeCamera, Method, Servo, ServoConfig, StopRules};
use moment_servo_core::source::ExactCamera;
use moment_servo_core::target::Target;
use moment_servo_workbench::scene::{FeaturesPx, solve_initial_pose};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

/// The tasks' initial features as the scene files ask for them.
pub const TASKS: [(&str, &str, FeaturesPx); 4] = [
    ("task1", "star", FeaturesPx { x_g_px: -152.0, y_g_px: 217.0, a_px2: 495.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: -43.6 }),
    ("task2", "star", FeaturesPx { x_g_px: 156.0, y_g_px: -164.0, a_px2: 235.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -70.4 }),
    ("task3", "whale", FeaturesPx { x_g_px: -147.0, y_g_px: 214.0, a_px2: 1148.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: 45.7 }),
    ("task4", "whale", FeaturesPx { x_g_px: 154.0, y_g_px: -164.0, a_px2: 558.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -49.0 }),
];

const Z_D: f64 = 0.1;
const PERIOD: f64 = 0.05;
const SUB: usize = 4;

/// The servo's camera path o_T_c on a free camera, SUB samples per period.
fn servo_path(target: &Target, c_t_o0: &Isometry3<f64>) -> (Vec<Isometry3<f64>>, String) {
    let cam = moment_servo_core::camera::Intrinsics::default();
    let src = ExactCamera { cam };
    let pair = if target.name == "star" { InvariantPair::STAR } else { InvariantPair::WHALE };
    let config = ServoConfig {
        method: Method::TRUE_ANGLES,
        law: Law { gain: 0.6, ..Law::default() },
        period_s: PERIOD,
        z_d: Z_D,
        cx: 1.0,
        cy: 1.0,
        tahri_pair: pair,
        stop: StopRules::default(),
    };
    let cd_t_o = Isometry3::from_parts(Translation3::new(0.0, 0.0, Z_D), UnitQuaternion::identity());
    let servo = Servo::new(config, target, &src, None, &cd_t_o).unwrap();
    let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: *c_t_o0 };
    let mut steps = Vec::new();
    let out = servo.run(&mut plant, |s| steps.push((s.b_t_c, s.u)));
    let o_t_b = c_t_o0.inverse();
    let mut path = Vec::new();
    for (b_t_c, u) in &steps {
        for j in 0..SUB {
            path.push(o_t_b * b_t_c * se3::exp(&(u * (PERIOD * j as f64 / SUB as f64))));
        }
    }
    let len: f64 = path.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum();
    let straight = (path[path.len() - 1].translation.vector - path[0].translation.vector).norm();
    (path.clone(), format!("{:?} at {:.2} s, {} samples, path ratio {:.3}", out.reason, out.t_s, path.len(), len / straight))
}

struct Track {
    score: f64,
    sigma_min: f64,
    margin_rad: f64,
    speed_ratio: f64,
    low_z: f64,
    th5_min: f64,
    q0: DVector<f64>,
    q1: DVector<f64>,
}

fn sigma_min(r: &Robot, q: &DVector<f64>) -> f64 {
    let (_, j) = r.jacobian_tip(q);
    j.svd(false, false).singular_values.min()
}

fn margin(r: &Robot, q: &DVector<f64>) -> f64 {
    r.limits().iter().zip(q.iter()).map(|(l, &v)| (v - l.lower).min(l.upper - v)).fold(f64::INFINITY, f64::min)
}

/// Lowest elbow / wrist origin above the table (link3..link5), base at table height.
fn lowest_z(r: &Robot, w_t_b: &Isometry3<f64>, q: &DVector<f64>) -> f64 {
    r.link_poses(q).iter().skip(3).take(3).map(|p| (w_t_b * p).translation.vector.z).fold(f64::INFINITY, f64::min)
}

/// Follows the path from q0 by continuation; None if it fails or jumps.
fn track(
    r: &Robot,
    w_t_b: &Isometry3<f64>,
    w_t_o: &Isometry3<f64>,
    path: &[Isometry3<f64>],
    q0: &DVector<f64>,
    stride: usize,
) -> Option<Track> {
    let opts = PoseIkOptions { max_iterations: 100, ..Default::default() };
    let b_t_o = w_t_b.inverse() * w_t_o;
    let mut q = q0.clone();
    let (mut smin, mut marg, mut speed, mut lz, mut th5) = (f64::INFINITY, f64::INFINITY, 0.0f64, f64::INFINITY, f64::INFINITY);
    let dt = PERIOD / SUB as f64 * stride as f64;
    for k in (0..path.len()).step_by(stride).chain(std::iter::once(path.len() - 1)) {
        let qn = r.inverse_kinematics(&(b_t_o * path[k]), &q, &opts).ok()?;
        if (&qn - &q).amax() > 0.3 {
            return None;
        }
        for (i, l) in r.limits().iter().enumerate() {
            speed = speed.max((qn[i] - q[i]).abs() / dt / l.velocity);
        }
        q = qn;
        smin = smin.min(sigma_min(r, &q));
        marg = marg.min(margin(r, &q));
        lz = lz.min(lowest_z(r, w_t_b, &q));
        th5 = th5.min(q[4].sin().abs());
    }
    // Joint speeds above 0.8 of a limit, links lower than 5 cm: rejected.
    if speed > 0.8 || lz < 0.05 {
        return None;
    }
    let score = (smin / 0.02).min(marg / 0.3).min(lz / 0.05);
    Some(Track { score, sigma_min: smin, margin_rad: marg, speed_ratio: speed, low_z: lz, th5_min: th5, q0: q0.clone(), q1: q })
}

fn deg(q: &DVector<f64>) -> String {
    q.iter().map(|v| format!("{:.1}", v.to_degrees())).collect::<Vec<_>>().join(", ")
}

/// Scores the layout of scene files along their servo paths.
fn check_scenes(files: &[String], robot: Option<&str>) {
    for f in files {
        let scene = moment_servo_workbench::scene::Scene::open_on(std::path::Path::new(f), robot.map(std::path::Path::new)).unwrap();
        let (path, what) = servo_path(&scene.target, &scene.initial.c_t_o);
        match track(&scene.robot, &scene.w_t_b, &scene.w_t_o, &path, &scene.initial.q, 1) {
            Some(t) => println!(
                "{f}: {what}; sigma_min {:.4}, margin {:.1} deg, speed {:.2} of limit, lowest link {:.3} m, min |sin th5| {:.2}, on the desired branch: {}",
                t.sigma_min,
                t.margin_rad.to_degrees(),
                t.speed_ratio,
                t.low_z,
                t.th5_min,
                (&t.q1 - &scene.desired.q).amax() < 0.01
            ),
            None => println!("{f}: {what}; the arm cannot follow the path (IK fails, jumps, or a speed / height limit)"),
        }
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let robot_name = args.iter().position(|a| a == "--robot").map(|i| {
        let name = args.remove(i + 1);
        args.remove(i);
        name
    });
    let files: Vec<String> = args.iter().filter(|a| a.ends_with(".toml")).cloned().collect();
    if !files.is_empty() {
        return check_scenes(&files, robot_name.as_deref());
    }
    let (urdf, radii): (_, &[f64]) = match robot_name.as_deref() {
        // The UR5e and the FR3 reach 0.85 m: their bases stand further off.
        Some("ur5e") => (ur5e_urdf_path(), &[0.35, 0.40, 0.45, 0.50, 0.55]),
        Some("fr3") => (fr3_urdf_path(), &[0.35, 0.40, 0.45, 0.50]),
        _ => (puma260_urdf_path(), &[0.25, 0.30, 0.35, 0.40, 0.45]),
    };
    let robot = Robot::from_urdf_file(&urdf, "camera").unwrap();
    let cam = moment_servo_core::camera::Intrinsics::default();
    let only: Option<usize> = args.first().map(|s| s.parse().unwrap());
    let w_t_o = se3::pose_from_xyz_rpy([0.0, 0.0, 0.002], [std::f64::consts::PI, 0.0, 0.0]);
    let mut state = 12345u64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let seeds: Vec<DVector<f64>> = (0..32)
        .map(|_| DVector::from_iterator(robot.dof(), robot.limits().iter().map(|l| l.lower + (l.upper - l.lower) * (0.1 + 0.8 * rnd()))))
        .collect();
    for (ti, (name, shape, f)) in TASKS.iter().enumerate() {
        if only.is_some_and(|o| o != ti + 1) {
            continue;
        }
        let target = Target::by_name(shape).unwrap();
        let c_t_o0 = solve_initial_pose(&target, &f.to_normalized(&cam), Z_D).unwrap();
        let (path, what) = servo_path(&target, &c_t_o0);
        let o_t_c0 = c_t_o0.inverse();
        println!("{name}: free-camera servo {what}; camera starts {:.3} m from the target", o_t_c0.translation.vector.norm());
        let mut results: Vec<(Track, f64, f64, f64)> = Vec::new();
        // Target in the base frame: at distance r along direction phi, turned by yaw.
        for &r_m in radii {
            for phi_deg in [-60.0f64, -30.0, 0.0] {
                for yaw_k in 0..24 {
                    let yaw = (yaw_k as f64 * 15.0).to_radians();
                    let phi = phi_deg.to_radians();
                    let b_t_o = Isometry3::from_parts(
                        Translation3::new(r_m * phi.cos(), r_m * phi.sin(), 0.002),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
                    );
                    let w_t_b = w_t_o * b_t_o.inverse();
                    let b_t_c0 = w_t_b.inverse() * w_t_o * o_t_c0;
                    let mut branches: Vec<DVector<f64>> = Vec::new();
                    for s in &seeds {
                        if let Ok(q) = robot.inverse_kinematics(&b_t_c0, s, &PoseIkOptions { max_iterations: 200, ..Default::default() })
                            && !branches.iter().any(|b| (b - &q).amax() < 1e-3)
                        {
                            branches.push(q);
                        }
                    }
                    let mut best: Option<Track> = None;
                    for q0 in &branches {
                        // Coarse first, then the full path for the survivors.
                        let Some(c) = track(&robot, &w_t_b, &w_t_o, &path, q0, 8) else { continue };
                        if best.as_ref().is_some_and(|b| c.score <= b.score) {
                            continue;
                        }
                        if let Some(t) = track(&robot, &w_t_b, &w_t_o, &path, q0, 1)
                            && best.as_ref().is_none_or(|b| t.score > b.score)
                        {
                            best = Some(t);
                        }
                    }
                    if let Some(b) = best {
                        results.push((b, r_m, phi_deg, yaw_k as f64 * 15.0));
                    }
                }
            }
        }
        results.sort_by(|a, b| b.0.score.total_cmp(&a.0.score));
        for (t, r_m, phi, yaw) in results.iter().take(5) {
            let b_t_o = Isometry3::from_parts(
                Translation3::new(r_m * phi.to_radians().cos(), r_m * phi.to_radians().sin(), 0.002),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians())
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            );
            let w_t_b = w_t_o * b_t_o.inverse();
            let rpy = se3::Zyx::of_quaternion(&w_t_b.rotation).rpy();
            println!(
                "  score {:.2} (sigma_min {:.4}, margin {:.1} deg, speed {:.2} of limit, lowest link {:.3} m, min |sin th5| {:.2}): r {r_m} phi {phi} yaw {yaw}",
                t.score,
                t.sigma_min,
                t.margin_rad.to_degrees(),
                t.speed_ratio,
                t.low_z,
                t.th5_min
            );
            println!(
                "    base_xyz_m = [{:.4}, {:.4}, {:.4}]  base_rpy_deg = [{:.1}, {:.1}, {:.1}]",
                w_t_b.translation.x,
                w_t_b.translation.y,
                w_t_b.translation.z,
                rpy[0].to_degrees(),
                rpy[1].to_degrees(),
                rpy[2].to_degrees()
            );
            println!("    initial q_seed_deg = [{}]\n    desired q_seed_deg = [{}]", deg(&t.q0), deg(&t.q1));
        }
    }
}
