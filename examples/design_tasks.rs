//! How the scenes' initial poses were chosen: solves the pose for each task's
//! Table 3-4 features, and for y_g beyond the image the largest y_g that keeps
//! the outline 10 px inside (`cargo run --example design_tasks [MARGIN_PX]`).
//! Task 2 uses the table's alpha = -70.4 deg, reachable with the 1.7x star
//! (examples/alpha_range.rs).
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::robot::se3;
use moment_servo_core::target::Target;
use moment_servo_core::target::view_margin_px;
use moment_servo_workbench::scene::{FeaturesPx, desired_c_t_o, solve_initial_pose};
fn main() {
    let cam = Intrinsics::default();
    let tasks = [
        ("task1", "star", FeaturesPx { x_g_px: -152.0, y_g_px: 275.0, a_px2: 495.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: -43.6 }),
        ("task2", "star", FeaturesPx { x_g_px: 156.0, y_g_px: -164.0, a_px2: 235.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -70.4 }),
        ("task3", "whale", FeaturesPx { x_g_px: -147.0, y_g_px: 267.0, a_px2: 1148.0, m_x_deg: -30.0, m_y_deg: 36.0, alpha_deg: 45.7 }),
        ("task4", "whale", FeaturesPx { x_g_px: 154.0, y_g_px: -164.0, a_px2: 558.0, m_x_deg: 38.0, m_y_deg: -36.0, alpha_deg: -49.0 }),
    ];
    let margin: f64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(10.0);
    for (name, shape, f) in tasks {
        let t = Target::by_name(shape).unwrap();
        let mut f = f;
        let solve = |f: &FeaturesPx| solve_initial_pose(&t, &f.to_normalized(&cam), 0.1);
        let c_t_o = solve(&f).unwrap();
        let (m, axis) = view_margin_px(&t, &cam, &c_t_o).unwrap();
        println!("{name}: table features: margin {m:.1} px ({axis})");
        if m < margin {
            // bisection on |y_g|
            let (mut lo, mut hi) = (0.0, f.y_g_px.abs());
            let s = f.y_g_px.signum();
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                let mut g = f;
                g.y_g_px = s * mid;
                let ok = solve(&g).ok().and_then(|p| view_margin_px(&t, &cam, &p).ok()).is_some_and(|(m, _)| m >= margin);
                if ok { lo = mid } else { hi = mid }
            }
            f.y_g_px = s * lo;
            println!("  largest |y_g| with >= {margin} px margin: {:.2}", f.y_g_px);
        }
        let c_t_o = solve(&f).unwrap();
        let cd_t_c = desired_c_t_o(0.1) * c_t_o.inverse();
        let rpy = se3::Zyx::of_quaternion(&cd_t_c.rotation).rpy();
        println!(
            "  cd_T_c xyz {:?} rpy_deg {:?} depth {:.4}",
            cd_t_c.translation.vector.as_slice(),
            rpy.map(f64::to_degrees),
            c_t_o.translation.vector.z
        );
        let o_t_c = c_t_o.inverse();
        println!("  camera in target frame {:?} (dist {:.3})", o_t_c.translation.vector.as_slice(), o_t_c.translation.vector.norm());
    }
}
