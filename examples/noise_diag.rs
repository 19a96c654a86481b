//! Tilt-estimate error from rendered images at the desired and initial views of Tasks 1 and 3, over 20 sub-pixel shifts, for the exact camera and each sample count (`cargo run --release --example noise_diag`).
use moment_servo_core::estimator::{NnTilt, TiltEstimator, View, pose};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_sim::render::{Renderer, RendererKind};
use moment_servo_workbench::scene::Scene;
use nalgebra::{Isometry3, Translation3};
fn main() {
    for k in [1, 3] {
        let sc = Scene::load(std::path::Path::new(&format!("scenes/task{k}.toml"))).unwrap();
        let nn = NnTilt::new(moment_servo_workbench::resolve::scene_net(&sc).unwrap().file).unwrap();
        let mut srcs: Vec<(String, Box<dyn MomentSource>)> = vec![("exact".into(), Box::new(ExactCamera { cam: sc.camera }))];
        for ss in [1u32, 4, 8, 16] {
            srcs.push((format!("cpu{ss}"), Box::new(Renderer::new(RendererKind::Cpu, sc.camera, ss).unwrap())));
        }
        srcs.push(("wgpu4".into(), Box::new(Renderer::new(RendererKind::Wgpu, sc.camera, 4).unwrap())));
        for (which, base) in [("desired", sc.desired.c_t_o), ("initial", sc.initial.c_t_o)] {
            for (name, src) in &srcs {
                let mut worst: f64 = 0.0;
                let mut sum = 0.0;
                let n = 20;
                for i in 0..n {
                    let d = 0.0003 * i as f64 / n as f64;
                    let p = Isometry3::from_parts(Translation3::new(d, -0.7 * d, 0.0), nalgebra::UnitQuaternion::identity()) * base;
                    let (truth, _) = pose::tilt_of_pose(&p);
                    let mu = CentralMoments::from_raw(&src.moments(&sc.target, &p, nn.moment_order()).unwrap()).unwrap();
                    let t = nn.estimate(&View { mu: &mu, c_t_o: None }).unwrap();
                    let e = (t.beta - truth.beta).abs().max((t.gamma - truth.gamma).abs()).to_degrees();
                    worst = worst.max(e);
                    sum += e * e;
                }
                println!("task{k} {which:8} {name:6}: max {worst:.3} deg rms {:.3}", (sum / n as f64).sqrt());
            }
        }
    }
}
