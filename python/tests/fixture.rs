//! The values the pytest suite compares the Python package with, bit for
//! bit: computed here by the Rust crates, from inputs stored beside them,
//! in `tests/data/rust_values.json` (floats written to round-trip exactly).
//! This test fails when the file no longer matches what the crates compute;
//! `MS_BLESS=1 cargo test -p moment-servo-py --test fixture` rewrites it.
use moment_servo_vision::{Density, FrameView, ImageMoments};

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::control::{paper_features, paper_interaction, tahri};
use moment_servo_core::estimator::{NetFile, NnTilt, TiltEstimator, View};
use moment_servo_core::moments::{CentralMoments, Moments};
use moment_servo_core::plane::Plane;
use moment_servo_core::robot::se3;
use moment_servo_core::servo::log::{Summary, header, row};
use moment_servo_core::servo::{Method, Plant, Servo};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::{Target, image_polygon};
use moment_servo_sim::render::CpuRenderer;
use moment_servo_sim::world::{RobotPlant, SimConfig, SimWorld};
use moment_servo_workbench::inspect::Report;
use moment_servo_workbench::scene::Scene;
use nalgebra::{Isometry3, Matrix4};
use serde_json::{Value, json};

/// A pose as the Python side receives it: its 4 x 4 matrix, read back by
/// the same function the package reads a matrix with.
fn pose(xyz: [f64; 3], rpy_deg: [f64; 3]) -> (Matrix4<f64>, Isometry3<f64>) {
    let m = se3::pose_from_xyz_rpy(xyz, rpy_deg.map(f64::to_radians)).to_homogeneous();
    (m, se3::from_homogeneous(&m, 1e-9).unwrap())
}

fn rows(m: &Matrix4<f64>) -> Value {
    json!((0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

fn matrix6(j: &nalgebra::Matrix6<f64>) -> Value {
    json!((0..6).map(|i| (0..6).map(|k| j[(i, k)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

fn net(name: &str) -> NnTilt {
    let path = moment_servo_core::data_dir().join(format!("scenes/nets/{name}.json"));
    NnTilt::new(NetFile::read(&path).unwrap()).unwrap()
}

fn polygon_section() -> Value {
    let cam = Intrinsics::default();
    let (m, iso) = pose([0.012, -0.006, 0.13], [17.0, -11.0, 40.0]);
    let v = image_polygon(&Target::whale().unwrap(), &cam, &iso).unwrap();
    let plane = Plane::new(0.4, -0.3, 7.5);
    let report = Report::from_polygon(&v, &plane).unwrap();
    let mu = CentralMoments::from_polygon(&v, 6).unwrap();
    let (beta, gamma) = (0.21, -0.13);
    let pair = tahri::InvariantPair::WHALE;
    let (a_star, z_star) = (3.1e-3, 0.1);
    json!({
        "c_T_o": rows(&m),
        "vertices": v.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
        "plane": [plane.a, plane.b, plane.c],
        "report": report,
        "beta": beta,
        "gamma": gamma,
        "features": paper_features(&mu, beta, gamma, 1.0, 1.0).unwrap().as_slice(),
        "interaction": matrix6(&paper_interaction(&mu, &plane, beta, gamma, 1.0, 1.0).unwrap()),
        "tahri": {
            "pair": [pair.0, pair.1],
            "a_star": a_star,
            "z_star": z_star,
            "features": tahri::features(&mu, pair, a_star, z_star).unwrap().as_slice(),
            "interaction": matrix6(&tahri::interaction(&mu, &plane, pair, a_star, z_star).unwrap()),
        },
    })
}

fn image_section() -> Value {
    let cam = Intrinsics::default();
    let (m, iso) = pose([0.004, 0.003, 0.11], [-12.0, 20.0, -25.0]);
    let whale = Target::whale().unwrap();
    let img = CpuRenderer::new(cam, 4).unwrap().render(&whale, &iso).unwrap();
    let view = FrameView::mono8(img.width() as usize, img.height() as usize, img.as_raw());
    let report = |d| Report::from_moments(&Moments::from_image(&view, &cam, d, 6).unwrap(), &Plane::default()).unwrap();
    let est = net("whale");
    let mi = Moments::from_image(&view, &cam, Density::Grey, est.moment_order()).unwrap();
    let t = est.estimate(&View { mu: &CentralMoments::from_raw(&mi).unwrap(), c_t_o: None }).unwrap();
    json!({
        "target": "whale",
        "c_T_o": rows(&m),
        "supersample": 4,
        "sha256": moment_servo_workbench::grid::sha256_hex(img.as_raw()),
        "grey": report(Density::Grey),
        "binary": report(Density::Binary { threshold: 127 }),
        "estimate_whale_grey": [t.beta, t.gamma],
    })
}

fn estimate_section() -> Value {
    let cam = Intrinsics::default();
    let mut out = serde_json::Map::new();
    for (name, xyz, rpy) in [("star", [0.01, 0.008, 0.14], [22.0, -15.0, 60.0]), ("whale", [-0.012, 0.005, 0.12], [-18.0, 25.0, -70.0])] {
        let est = net(name);
        let (m, iso) = pose(xyz, rpy);
        let mo = ExactCamera { cam }.moments(est.target(), &iso, est.moment_order()).unwrap();
        let t = est.estimate(&View { mu: &CentralMoments::from_raw(&mo).unwrap(), c_t_o: None }).unwrap();
        out.insert(name.into(), json!({ "c_T_o": rows(&m), "order": est.moment_order(), "beta": t.beta, "gamma": t.gamma }));
    }
    Value::Object(out)
}

fn run_section() -> Value {
    let scene = Scene::load(&moment_servo_core::data_dir().join("scenes/task1.toml")).unwrap();
    let est = net("star");
    let src = ExactCamera { cam: scene.camera };
    let servo = Servo::new(scene.servo_config(Method::NN), &scene.target, &src, Some(&est), &scene.desired.c_t_o).unwrap();
    let mut plant = RobotPlant::new(SimWorld::for_scene(&scene, SimConfig::default()).unwrap());
    let n_joints = plant.joints().map_or(0, |(q, _)| q.len());
    let (mut steps, mut norms, mut log) = (Vec::new(), Vec::new(), Vec::new());
    let outcome = servo.run(&mut plant, |s| {
        log.push(row(s, n_joints));
        norms.push(servo.scaled(&s.e).norm());
        steps.push(s.clone());
    });
    let summary = Summary::new(Method::NN, &scene.name, &outcome, &steps, &plant.c_t_o(), &scene.desired.c_t_o, &norms);
    json!({
        "scene": "task1",
        "method": "nn",
        "renderer": "exact",
        "summary": summary,
        "columns": header(n_joints),
        "first_row": log.first(),
        "last_row": log.last(),
        "rows": log.len(),
    })
}

#[test]
fn python_fixture_matches_the_crates() {
    let now = json!({
        "polygon": polygon_section(),
        "image": image_section(),
        "estimate": estimate_section(),
        "run": run_section(),
    });
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/rust_values.json");
    if std::env::var_os("MS_BLESS").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path).expect("tests/data/rust_values.json (MS_BLESS=1 writes it)");
    let stored: Value = serde_json::from_str(&text).unwrap();
    for key in ["polygon", "image", "estimate", "run"] {
        assert!(stored[key] == now[key], "{key}: the stored values differ from the crates'; rerun with MS_BLESS=1 if the change is meant");
    }
}
