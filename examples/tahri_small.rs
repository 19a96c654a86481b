//! tahri2005 from small displacements on the free camera with the analytic camera (`cargo run --release --example tahri_small`): the star's c4, c6 rows are singular at its symmetric desired view.
use moment_servo_core::servo::Method;
use moment_servo_core::source::ExactCamera;
use moment_servo_core::target::Target;
use moment_servo_workbench::sweep::{InitialPose, SweepSpec, run_one, servo_for};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
fn main() {
    let cam = moment_servo_core::camera::Intrinsics::default();
    let src = ExactCamera { cam };
    for name in ["star", "whale"] {
        let t = Target::by_name(name).unwrap();
        let spec = SweepSpec::new(name, vec![Method::TAHRI2005], 1, 0, "exact".into());
        for (tilt, z, dx, roll) in [
            (0.0, 0.11, 0.0, 0.0),
            (0.0, 0.1, 0.005, 0.0),
            (0.0, 0.1, 0.0, 10.0),
            (5.0f64, 0.1, 0.0, 0.0),
            (10.0, 0.12, 0.005, 10.0),
            (20.0, 0.15, 0.01, 20.0),
        ] {
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f64::to_radians(roll))
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt.to_radians());
            let c_t_o = Isometry3::from_parts(Translation3::new(dx, 0.0, z), r.inverse());
            let pose = InitialPose { index: 0, depth_m: z, tilt_deg: tilt, tilt_dir_deg: 0.0, roll_deg: roll, u_px: 0.0, v_px: 0.0, c_t_o };
            let servo = servo_for(&spec, Method::TAHRI2005, &t, &src, None).expect("the loop sets up");
            let row = run_one(&spec, Method::TAHRI2005, &servo, &pose);
            println!(
                "{name} tilt {tilt} z {z} dx {dx} roll {roll}: {:?} at {:.2} s, {:.3} mm {:.3} deg",
                row.reason, row.time_s, row.pose_error_mm, row.pose_error_deg
            );
        }
    }
}
