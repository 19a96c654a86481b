//! `teach`'s refusals on the simulated cell, the arm put where each comes
//! from by `moment-servo move` (Task 1's PUMA 260, the ideal camera): a
//! view without the object, and a view whose object the image border cuts.
//! Each is one line, exit status 2, and nothing is written. (An arm that
//! moves while the frames are taken: tests/ros2_loopback.rs, where teach
//! reads /joint_states while the node servos; the arm link admits one
//! controller at a time.)
#![cfg(feature = "hardware")]

mod support;

use moment_servo_core::target::view_margin_px;
use moment_servo_workbench::scene::Scene;
use std::path::Path;
use std::process::Command;
use support::serve;

fn deg_list(q: &[f64]) -> String {
    q.iter().map(|x| format!("{:.6}", x.to_degrees())).collect::<Vec<_>>().join(",")
}

#[test]
fn teach_refuses_an_empty_view_and_an_object_cut_by_the_border() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = support::scratch("teach-refusals");
    let s = |p: &Path| p.display().to_string();
    let info = tmp.join("camera_info.yaml");
    let served = serve(root, &["task1", "--start", "desired", "--ideal-camera", "--duration-s", "600", "--camera-info", &s(&info)]);
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let bin = env!("CARGO_BIN_EXE_moment-servo");
    let teach = |out: &Path| -> (i32, String) {
        let o = Command::new(bin)
            .current_dir(root)
            .args(["teach", "--camera", &served.camera, "--calib", &s(&info), "--depth-m", "0.1", "--no-learn"])
            .args(["--arm", &served.arm, "--robot", "puma260", "--out", &s(out)])
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&o.stderr).to_string();
        support::assert_user_text("teach", &said);
        assert!(!out.join("manifest.json").exists() && !out.join("outline.poly").exists(), "{said}");
        (o.status.code().unwrap_or(-1), said)
    };
    let move_to = |q: &[f64]| {
        let mut c = Command::new(bin);
        c.current_dir(root).args(["move", "--arm", &served.arm, "--robot", "puma260"]).arg(format!("--joints-deg={}", deg_list(q)));
        c
    };

    // No object in view: joint 1 turned 20 deg away.
    let mut away = scene.desired.q.as_slice().to_vec();
    away[0] += 20f64.to_radians();
    assert!(move_to(&away).output().unwrap().status.success());
    let (code, said) = teach(&tmp.join("empty"));
    println!("empty view: {said}");
    assert_eq!(code, 2, "{said}");
    assert!(said.contains("no object to teach") && said.lines().count() == 1, "{said}");

    // The border: the smallest turn of joint 1 from the desired view at
    // which the star's outline comes 5 px beyond the image's edge (the
    // cell's truth: its URDF and the star's pose).
    let q_d = scene.desired.q.clone();
    let cut = (1..2000)
        .map(|k| {
            let mut q = q_d.clone();
            q[0] += (f64::from(k) * 0.01).to_radians();
            q
        })
        .find(|q| {
            let c_t_o = (scene.w_t_b * scene.robot.fk(q)).inverse() * scene.w_t_o;
            view_margin_px(&scene.target, &scene.camera, &c_t_o).is_ok_and(|(m, _)| m < -5.0)
        })
        .expect("a turn that cuts the star");
    println!("joint 1 at {:.2} deg from the desired view cuts the star", (cut[0] - q_d[0]).to_degrees());
    assert!(move_to(cut.as_slice()).output().unwrap().status.success());
    let (code, said) = teach(&tmp.join("border"));
    println!("border: {said}");
    assert_eq!(code, 2, "{said}");
    // (The segmentation refuses a component the border cuts; an outline
    // that only reaches within a pixel of it is the tracer's refusal.)
    assert!(said.contains("image border") && said.lines().count() == 1, "{said}");
    drop(served);
    let _ = std::fs::remove_dir_all(&tmp);
}
