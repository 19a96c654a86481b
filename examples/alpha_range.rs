//! The range of image orientations alpha a target can show at the tilts of
//! Tasks 1-4, sweeping the rotation psi about the optical axis (the camera at
//! about the tasks' distance). `STRETCH=1.7 cargo run --example alpha_range`
//! tries a star stretched 1.7x instead of the shipped 1.3x (same area).
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_core::target::{Target, project_polygon};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
fn main() {
    for (shape, b, g, xg, yg) in [
        ("star", -30.0f64, 36.0f64, -152.0, 218.0),
        ("star", 38.0, -36.0, 156.0, -164.0),
        ("whale", -30.0, 36.0, -147.0, 218.0),
        ("whale", 38.0, -36.0, 154.0, -164.0),
    ] {
        let t = Target::by_name(shape).unwrap();
        let k: f64 = std::env::var("STRETCH").ok().map(|v| v.parse().unwrap()).unwrap_or(1.3) / 1.3;
        let t = if shape == "star" {
            Target::from_polygon("s", t.polygon().unwrap().iter().map(|p| nalgebra::Point2::new(p.x * k.sqrt(), p.y / k.sqrt())).collect())
                .unwrap()
        } else {
            t
        };
        let mut amin = f64::MAX;
        let mut amax = f64::MIN;
        let mut line = String::new();
        for k in 0..36 {
            let psi = (k as f64 * 10.0 - 180.0).to_radians();
            let cd_r_c = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(b.to_radians(), g.to_radians(), psi));
            let d = Vector3::new(xg / 1081.08, yg / 1081.08, 1.0).normalize() * 0.4;
            let c_t_o = Isometry3::from_parts(Translation3::from(d), cd_r_c.inverse());
            let img = project_polygon(&c_t_o, t.polygon().unwrap()).unwrap();
            let mu = CentralMoments::from_raw(&Moments::from_polygon(&img, 2).unwrap()).unwrap();
            let a = mu.alpha().unwrap().to_degrees();
            amin = amin.min(a);
            amax = amax.max(a);
            line += &format!("{:.0} ", a);
        }
        println!("{shape} b={b} g={g}: alpha range [{amin:.1}, {amax:.1}]\n  {line}");
    }
}
