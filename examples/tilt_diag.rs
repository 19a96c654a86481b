//! What the tilt network reads at each task's initial view (exact moments): the truth, the ideal and actual reading in the re-centred virtual camera, and the full estimate (`cargo run --release --example tilt_diag`).
use moment_servo_core::estimator::{NnTilt, TiltEstimator, View, features, pose, recentre};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_workbench::scene::Scene;
fn main() {
    for k in 1..=4 {
        let sc = Scene::load(std::path::Path::new(&format!("scenes/task{k}.toml"))).unwrap();
        let net = moment_servo_workbench::resolve::scene_net(&sc).unwrap().file;
        let nn = NnTilt::new(net).unwrap();
        let src = ExactCamera { cam: sc.camera };
        let c_t_o = sc.initial.c_t_o;
        let mu = CentralMoments::from_raw(&src.moments(&sc.target, &c_t_o, 11).unwrap()).unwrap();
        let (truth, ealpha) = pose::tilt_of_pose(&c_t_o);
        let c_r_v = recentre::virtual_rotation(mu.xg(), mu.yg());
        let cd_r_v = c_t_o.rotation.to_rotation_matrix().inverse() * c_r_v;
        let ideal = pose::yx_part(&cd_r_v);
        let mu_v = recentre::rotate_view(&mu, &c_r_v, 5).unwrap();
        let x = features::compute(&mu_v, &nn.net.inputs, &nn.context()).unwrap();
        let read = nn.from_inputs(&x);
        // the grid view at the ideal tilt
        let g = pose::grid_pose(ideal, sc.depth_m);
        let mu_g = CentralMoments::from_raw(&src.moments(&sc.target, &g, 5).unwrap()).unwrap();
        let xg = features::compute(&mu_g, &nn.net.inputs, &nn.context()).unwrap();
        let read_g = nn.from_inputs(&xg);
        let full = nn.estimate(&View { mu: &mu, c_t_o: None }).unwrap();
        let d = |t: pose::Tilt| format!("({:.2}, {:.2})", t.beta.to_degrees(), t.gamma.to_degrees());
        println!(
            "task{k} {}: truth {} euler-alpha {:.1} | ideal v-read {} net v-read {} | net on grid view {} | alpha_v {:.1} alpha_grid {:.1} | estimate() {}",
            sc.target.name,
            d(truth),
            ealpha.to_degrees(),
            d(ideal),
            d(read),
            d(read_g),
            mu_v.alpha().unwrap().to_degrees(),
            mu_g.alpha().unwrap().to_degrees(),
            d(full)
        );
        println!(
            "   x_view {:?}\n   x_grid {:?}",
            x.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>(),
            xg.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>()
        );
    }
}
