//! The realistic camera against the exact projected polygon: a frame of
//! Task 1's initial and desired views with its segmentation (PNG files in
//! the directory given, default out/camera), and the pipeline's feature
//! errors over depth, tilt and noise level
//! (`cargo run --release --example camera_check -- out/camera`).
use image::{Rgb, RgbImage};
use moment_servo_core::estimator::{NnTilt, TiltEstimator, View, pose};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_sim::render::{RealisticCamera, gray_image};
use moment_servo_vision::frame::Frame;
use moment_servo_vision::sensor::SensorModel;
use moment_servo_workbench::scene::Scene;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::PathBuf;

fn overlay(f: &Frame, region: Option<&moment_servo_vision::segment::Region>) -> RgbImage {
    let g = gray_image(f);
    let mut out = RgbImage::from_fn(g.width(), g.height(), |x, y| {
        let v = g.get_pixel(x, y)[0];
        Rgb([v, v, v])
    });
    if let Some(r) = region {
        let [x0, y0, x1, _] = r.weights_box;
        let bw = x1 - x0 + 1;
        for (i, &w) in r.weights.iter().enumerate() {
            let (x, y) = ((x0 + i % bw) as u32, (y0 + i / bw) as u32);
            if w >= 0.999 {
                let p = out.get_pixel_mut(x, y);
                p[0] = p[0] / 2 + 127;
                p[2] /= 2;
            } else if w != 0.0 {
                *out.get_pixel_mut(x, y) = Rgb([0, (w.clamp(0.0, 1.0) * 255.0) as u8, 255]);
            }
        }
    }
    out
}

fn main() {
    let dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "out/camera".into()));
    std::fs::create_dir_all(&dir).unwrap();
    let sc = Scene::shipped("task1").unwrap();
    let model = SensorModel::default();
    let cam = RealisticCamera::new(sc.camera, model, sc.period_s, &sc.target).unwrap();
    // The desired view sets the acquisition template, as the servo's first image does.
    cam.moments(&sc.target, &sc.desired.c_t_o, 2).unwrap();
    for (name, p) in [("initial", sc.initial.c_t_o), ("desired", sc.desired.c_t_o)] {
        let (f, r) = cam.frame_and_region(&sc.target, &p).unwrap();
        gray_image(&f).save(dir.join(format!("task1_{name}_frame.png"))).unwrap();
        overlay(&f, r.as_ref()).save(dir.join(format!("task1_{name}_segmentation.png"))).unwrap();
        match r {
            Some(r) => println!(
                "task1 {name}: region {} px at ({:.1}, {:.1}), threshold {:.1} DN, fg {:.1}, bg {:.1}, {} components",
                r.pixels, r.centroid_px.0, r.centroid_px.1, r.threshold, r.fg, r.bg, r.components
            ),
            None => println!("task1 {name}: no region"),
        }
    }
    // Feature errors against the exact polygon.
    let nn = NnTilt::new(moment_servo_workbench::resolve::open_net(std::path::Path::new("star")).unwrap().file).unwrap();
    let exact = ExactCamera { cam: sc.camera };
    println!("| depth m | tilt deg | noise x | area rel err | centroid err px | alpha err deg | NN tilt err deg (exact -> realistic) |");
    println!("|---|---|---|---|---|---|---|");
    for &z in &[0.1, 0.2, 0.3, 0.5] {
        for &tilt in &[0.0f64, 20.0, 40.0] {
            for &noise in &[0.0, 1.0, 4.0] {
                let m = SensorModel { noise_scale: noise, ..model };
                let (mut ea, mut ec, mut eal, mut et0, mut et1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
                let n = 5;
                for k in 0..n {
                    let m = SensorModel { seed: k as u64 + 1, ..m };
                    let src = RealisticCamera::new(sc.camera, m, sc.period_s, &sc.target).unwrap();
                    src.moments(&sc.target, &sc.desired.c_t_o, 2).unwrap();
                    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt.to_radians())
                        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * k as f64);
                    let p = Isometry3::from_parts(Translation3::new(0.003 * k as f64, -0.002 * k as f64, z), rot);
                    let (truth, _) = pose::tilt_of_pose(&p);
                    let a = CentralMoments::from_raw(&exact.moments(&sc.target, &p, 9).unwrap()).unwrap();
                    let b = match src
                        .moments(&sc.target, &p, 9)
                        .map_err(|e| e.to_string())
                        .and_then(|b| CentralMoments::from_raw(&b).map_err(|e| e.to_string()))
                    {
                        Ok(b) => b,
                        Err(e) => {
                            println!("| {z} | {tilt} | {noise} | {e} |");
                            continue;
                        }
                    };
                    ea = ea.max((b.area() / a.area() - 1.0).abs());
                    ec = ec.max(((b.xg() - a.xg()) * sc.camera.px).hypot((b.yg() - a.yg()) * sc.camera.py));
                    let (aa, ab) = (a.alpha().unwrap_or(0.0), b.alpha().unwrap_or(0.0));
                    let mut d = (ab - aa).to_degrees();
                    d = (d + 90.0).rem_euclid(180.0) - 90.0;
                    eal = eal.max(d.abs());
                    let te = |mu: &CentralMoments| {
                        let t = nn.estimate(&View { mu, c_t_o: None }).unwrap();
                        (t.beta - truth.beta).abs().max((t.gamma - truth.gamma).abs()).to_degrees()
                    };
                    et0 = et0.max(te(&a));
                    et1 = et1.max(te(&b));
                }
                println!("| {z} | {tilt} | {noise} | {ea:.2e} | {ec:.3} | {eal:.3} | {et0:.2} -> {et1:.2} |");
            }
        }
    }
}
