//! Helpers shared by the integration tests: random planar polygons placed in
//! 3D in front of a camera, and their exact perspective projection.
#![allow(dead_code)]

use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::plane::Plane;
use moment_servo_core::servo::log::Summary;
use moment_servo_core::servo::{Plant, Servo, Step};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

/// The library's seedable generator, so tests need no seed plumbing.
pub use moment_servo_core::rng::SplitMix64 as Rng;

/// A star-shaped, non-symmetric simple polygon in the object plane z = 0,
/// `n` vertices, radius about `r` metres.
pub fn random_polygon(rng: &mut Rng, n: usize, r: f64) -> Vec<Point3<f64>> {
    let mut angles: Vec<f64> = (0..n).map(|k| (k as f64 + rng.uniform(-0.35, 0.35)) / n as f64 * std::f64::consts::TAU).collect();
    angles.sort_by(f64::total_cmp);
    angles
        .into_iter()
        .map(|t| {
            let rho = r * rng.uniform(0.45, 1.0);
            Point3::new(rho * t.cos(), 0.8 * rho * t.sin(), 0.0)
        })
        .collect()
}

/// A random pose c_T_o of the object in the camera frame: depth `z` metres,
/// tilt up to `tilt_deg`, any rotation about the normal, lateral offset that
/// keeps the centre within `view` (normalized units) of the optical axis.
pub fn random_pose(rng: &mut Rng, z: f64, tilt_deg: f64, view: f64) -> Isometry3<f64> {
    let tilt = rng.uniform(0.0, tilt_deg).to_radians();
    let dir = rng.uniform(0.0, std::f64::consts::TAU);
    let axis = Unit::new_normalize(Vector3::new(dir.cos(), dir.sin(), 0.0));
    let rot = UnitQuaternion::from_axis_angle(&axis, tilt) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.uniform(-3.1, 3.1));
    let t = Vector3::new(rng.uniform(-view, view) * z, rng.uniform(-view, view) * z, z);
    Isometry3::from_parts(Translation3::from(t), rot)
}

/// The plane 1/Z = A x + B y + C of the object plane z_o = 0 seen at c_T_o.
pub fn plane_of(c_t_o: &Isometry3<f64>) -> Plane {
    let n = c_t_o.rotation * Vector3::z();
    let d = n.dot(&c_t_o.translation.vector);
    let (n, d) = if d < 0.0 { (-n, -d) } else { (n, d) };
    Plane::from_normal_distance(Unit::new_normalize(n), d)
}

/// Exact perspective projection of the polygon (straight edges stay straight).
pub fn project(c_t_o: &Isometry3<f64>, poly: &[Point3<f64>]) -> Vec<NormalizedPoint> {
    poly.iter()
        .map(|p| {
            let q = c_t_o * p;
            NormalizedPoint::new(q.x / q.z, q.y / q.z)
        })
        .collect()
}

/// The object pose after the camera moves by the twist h ξ (ξ = [v; ω] in the
/// camera frame): c'_T_o = exp(h ξ)^-1 c_T_o, with exp taken as
/// (Rodrigues(h ω), h v). Its difference from the true exponential is even in
/// h, so central differences still give the derivative to O(h^2).
pub fn moved(c_t_o: &Isometry3<f64>, xi: &[f64; 6], h: f64) -> Isometry3<f64> {
    let rot = Rotation3::new(Vector3::new(xi[3], xi[4], xi[5]) * h);
    let motion = Isometry3::from_parts(Translation3::new(xi[0] * h, xi[1] * h, xi[2] * h), UnitQuaternion::from_rotation_matrix(&rot));
    motion.inverse() * c_t_o
}

/// The tests' one run harness: runs `servo` on `plant` to its end, calling
/// `on_step` after every step, and summarises it as `run` does (the scene
/// named `scene`, the desired pose `cd_t_o`). Returns the summary and the steps.
pub fn run_summarised(
    servo: &Servo,
    plant: &mut dyn Plant,
    scene: &str,
    cd_t_o: &Isometry3<f64>,
    mut on_step: impl FnMut(&Step),
) -> (Summary, Vec<Step>) {
    let (mut steps, mut norms) = (Vec::new(), Vec::new());
    let out = servo.run(plant, |s| {
        on_step(s);
        norms.push(servo.scaled(&s.e).norm());
        steps.push(s.clone());
    });
    let summary = Summary::new(servo.config.method, scene, &out, &steps, &plant.c_t_o(), cd_t_o, &norms);
    (summary, steps)
}

/// A binary image (0 or 255) of a polygon in normalized coordinates: the
/// pixels whose centre lies inside it (even-odd scanline fill), row-major.
pub fn rasterize(poly: &[NormalizedPoint], cam: &Intrinsics) -> Vec<u8> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut img = vec![0u8; w * h];
    for v in 0..h {
        let y = (v as f64 - cam.v0) / cam.py;
        let mut xs: Vec<f64> = Vec::new();
        for k in 0..poly.len() {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            if (a.y <= y) != (b.y <= y) {
                xs.push(a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x));
            }
        }
        xs.sort_by(f64::total_cmp);
        for p in xs.chunks(2) {
            let u0 = (cam.u0 + p[0] * cam.px).ceil().max(0.0) as usize;
            let u1 = ((cam.u0 + p[1] * cam.px).ceil().max(0.0) as usize).min(w);
            for u in u0..u1 {
                img[v * w + u] = 255;
            }
        }
    }
    img
}
