//! How the scenes' robot base and target placement were chosen: a grid
//! search over the target's position and yaw on the table (base at the world
//! origin) for the layout whose four tasks (initial and desired poses, and the
//! straight camera path between them) stay farthest inside the joint limits
//! and away from singularities. Prints the best layouts and their joint seeds.
//! The first layouts; the scenes now take theirs from examples/servo_placement.rs,
//! which checks the servo's actual camera path instead of the straight one.
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::robot::{PoseIkOptions, Robot, puma260_urdf_path};
use moment_servo_core::target::Target;
use moment_servo_workbench::scene::{FeaturesPx, desired_c_t_o, solve_initial_pose};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

fn margin(r: &Robot, q: &DVector<f64>) -> f64 {
    r.limits().iter().zip(q.iter()).map(|(l, &v)| ((v - l.lower).min(l.upper - v)) / (l.upper - l.lower)).fold(f64::INFINITY, f64::min)
}
fn sigma_min(r: &Robot, q: &DVector<f64>) -> f64 {
    let (_, j) = r.jacobian_tip(q);
    j.svd(false, false).singular_values.min()
}
fn lowest_z(r: &Robot, q: &DVector<f64>, h: f64) -> f64 {
    // lowest elbow / wrist origin above the table (link3, link4, link5)
    r.link_poses(q).iter().skip(3).take(3).map(|p| p.translation.vector.z + h).fold(f64::INFINITY, f64::min)
}

fn main() {
    let robot = Robot::from_urdf_file(&puma260_urdf_path(), "camera").unwrap();
    let cam = Intrinsics::default();
    let tasks = [
        ("star", FeaturesPx { x_g_px: -152.0, y_g_px: 217.0, a_px2: 495.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: -43.6 }),
        ("star", FeaturesPx { x_g_px: 156.0, y_g_px: -164.0, a_px2: 235.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -70.4 }),
        ("whale", FeaturesPx { x_g_px: -147.0, y_g_px: 214.0, a_px2: 1148.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: 45.7 }),
        ("whale", FeaturesPx { x_g_px: 154.0, y_g_px: -164.0, a_px2: 558.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -49.0 }),
    ];
    let o_t_cs: Vec<Isometry3<f64>> = tasks
        .iter()
        .map(|(s, f)| solve_initial_pose(&Target::by_name(s).unwrap(), &f.to_normalized(&cam), 0.1).unwrap().inverse())
        .collect();
    let o_t_cd = desired_c_t_o(0.1).inverse();
    // deterministic pseudo-random seeds
    let mut state = 12345u64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let seeds: Vec<DVector<f64>> = (0..24)
        .map(|_| DVector::from_iterator(6, robot.limits().iter().map(|l| l.lower + (l.upper - l.lower) * (0.1 + 0.8 * rnd()))))
        .collect();
    let opts = PoseIkOptions { max_iterations: 200, ..Default::default() };
    let only: Option<usize> = std::env::args().nth(1).map(|s| s.parse().unwrap());
    let mut results = Vec::new();
    let heights: Vec<f64> = std::env::var("HEIGHTS").ok().map(|v| v.split(',').map(|x| x.parse().unwrap()).collect()).unwrap_or(vec![0.0]);
    for &h in &heights {
        for r_m in [0.25, 0.30, 0.35, 0.40] {
            for phi_deg in [-90.0f64, -60.0, -30.0, 0.0, 30.0, 60.0] {
                for yaw_k in 0..24 {
                    let yaw = (yaw_k as f64 * 15.0).to_radians();
                    let phi = phi_deg.to_radians();
                    let w_t_o = Isometry3::from_parts(
                        Translation3::new(r_m * phi.cos(), r_m * phi.sin(), 0.002 - h),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
                    );
                    let mut worst = f64::INFINITY;
                    let mut qs = Vec::new();
                    for (ti, o_t_c) in o_t_cs.iter().enumerate() {
                        if only.is_some_and(|o| o != ti) {
                            continue;
                        }
                        let w_t_c = w_t_o * o_t_c;
                        let w_t_cd = w_t_o * o_t_cd;
                        // best initial solution over seeds whose straight path to the desired pose is feasible
                        let mut best: Option<(f64, DVector<f64>, DVector<f64>)> = None;
                        for s in &seeds {
                            let Ok(qi) = robot.inverse_kinematics(&w_t_c, s, &opts) else { continue };
                            let mut q = qi.clone();
                            let mut score = margin(&robot, &q).min(sigma_min(&robot, &q) * 2.0).min(lowest_z(&robot, &q, h));
                            let mut ok = true;
                            for k in 1..=20 {
                                let t = k as f64 / 20.0;
                                let p = w_t_c.translation.vector.lerp(&w_t_cd.translation.vector, t);
                                let rot = w_t_c.rotation.slerp(&w_t_cd.rotation, t);
                                match robot.inverse_kinematics(&Isometry3::from_parts(Translation3::from(p), rot), &q, &opts) {
                                    Ok(qn) if (&qn - &q).amax() < 0.5 => {
                                        q = qn;
                                        score = score.min(margin(&robot, &q)).min(sigma_min(&robot, &q) * 2.0).min(lowest_z(&robot, &q, h));
                                    }
                                    _ => {
                                        ok = false;
                                        break;
                                    }
                                }
                            }
                            if ok && best.as_ref().is_none_or(|b| score > b.0) {
                                best = Some((score, qi, q));
                            }
                        }
                        match best {
                            Some((s, qi, qd)) => {
                                worst = worst.min(s);
                                qs.push((qi, qd));
                            }
                            None => {
                                worst = f64::NEG_INFINITY;
                                break;
                            }
                        }
                    }
                    if worst > 0.0 {
                        results.push((worst, r_m, phi_deg, yaw_k as f64 * 15.0 + 1000.0 * h, qs));
                    }
                }
            }
        }
    }
    results.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (score, r_m, phi, yaw, qs) in results.iter().take(12) {
        println!("score {score:.3}: target at r={r_m} phi={phi} deg, yaw {yaw} deg");
        for (qi, qd) in qs {
            let d = |q: &DVector<f64>| q.iter().map(|v| format!("{:.1}", v.to_degrees())).collect::<Vec<_>>().join(", ");
            println!("   initial [{}]  desired [{}]", d(qi), d(qd));
        }
    }
}
