//! `teach` against the simulated cell: `serve-sim task1 --start desired
//! --ideal-camera --camera-info FILE` holds the arm at Task 1's desired
//! view; `teach` takes its frames and the arm's joints, and writes the
//! taught cell. The taught outline's area is within 1 % of the star's, the
//! measured s* near the scene's desired features, every file of the
//! manifest present with its digest; a depth of 0 and a calibration of
//! another size are refused with exit status 2 and nothing written. Then
//! the taught folder alone servos a fresh cell from Task 1's initial view
//! (`run --backend hardware --taught DIR`): it converges, and the cell's
//! own report puts the camera within 2 mm and 0.5 deg of the desired view;
//! a folder without desired.json is refused with exit status 2 before the
//! arm is reached. A camera that stops mid-teach is one line, and nothing
//! is written.
#![cfg(feature = "hardware")]

mod support;

use moment_servo_workbench::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;
use support::serve;

fn teach(root: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo")).current_dir(root).arg("teach").args(args).output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    support::assert_user_text("teach", &said);
    (out.status.code().unwrap_or(-1), said)
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn teach_learns_task1_s_star_from_the_served_desired_view_and_refuses_bad_input() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = support::scratch("teach-sim");
    let info = tmp.join("camera_info.yaml");
    let s = |p: &Path| p.display().to_string();
    let served = serve(root, &["task1", "--start", "desired", "--ideal-camera", "--duration-s", "600", "--camera-info", &s(&info)]);
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let out: PathBuf = tmp.join("cell");
    let (info_s, out_s) = (s(&info), s(&out));
    let common = ["--camera", served.camera.as_str(), "--calib", info_s.as_str()];
    let (code, said) = teach(
        root,
        &[
            &common[..],
            &["--depth-m", "0.1", "--arm", &served.arm, "--robot", "puma260", "--out", &out_s],
            &["--range-deg", "20", "--step-deg", "5", "--max-epochs", "30", "--time-limit-s", "60"],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{said}");

    // The outline against the star.
    let poly = std::fs::read_to_string(out.join("outline.poly")).unwrap();
    assert!(poly.starts_with("# "), "{poly}");
    let ((taught, vertices), truth) = (support::poly_area_m2(&poly), scene.target.area_m2());
    println!(
        "taught area {:.4} cm^2, the star's {:.4} cm^2 ({:+.3} %), {} vertices",
        taught * 1e4,
        truth * 1e4,
        (taught / truth - 1.0) * 100.0,
        vertices
    );
    assert!((taught / truth - 1.0).abs() < 0.01, "taught {taught} vs {truth}");

    // s* against the scene's desired features.
    let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("desired.json")).unwrap()).unwrap();
    let f = |k: &str| d[k].as_f64().unwrap_or(f64::NAN);
    let want = scene.desired.features;
    let (px, py) = (scene.camera.px, scene.camera.py);
    println!(
        "desired: x_g {:.3} px (scene {:.3}), y_g {:.3} px (scene {:.3}), a {:.1} px^2 (scene {:.1}), alpha {:.3} deg (scene {:.3}); network reads ({:.3}, {:.3}) deg",
        f("x_g") * px,
        want.x_g * px,
        f("y_g") * py,
        want.y_g * py,
        f("a") * px * py,
        want.a * px * py,
        f("alpha").to_degrees(),
        want.alpha.to_degrees(),
        f("beta_deg"),
        f("gamma_deg")
    );
    // The served arm holds the desired view as its joint servo does (a
    // fraction of a pixel off it), not exactly.
    assert!((f("x_g") - want.x_g).abs() * px < 0.5, "x_g {}", f("x_g"));
    assert!((f("y_g") - want.y_g).abs() * py < 0.5, "y_g {}", f("y_g"));
    assert!((f("a") / want.a - 1.0).abs() < 0.005, "a {}", f("a"));
    assert!((f("alpha") - want.alpha).abs().to_degrees() < 0.2, "alpha {}", f("alpha"));
    assert!(f("beta_deg").abs() < 5.0 && f("gamma_deg").abs() < 5.0, "{d}");
    assert!(d["spread"]["x_g_px"].as_f64().unwrap() < 0.1, "{d}");

    // The manifest: every file present, with its digest.
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["moment_servo_version"], env!("CARGO_PKG_VERSION"));
    let files: Vec<&str> = m["files"].as_array().unwrap().iter().map(|e| e["file"].as_str().unwrap()).collect();
    for want in [
        "outline.poly",
        "desired.json",
        "net.json",
        "camera_info.yaml",
        "joints.json",
        "frames/frame_0.png",
        "frames/frame_4.png",
        "overlay.png",
    ] {
        assert!(files.contains(&want), "{want} not in the manifest: {files:?}");
    }
    for e in m["files"].as_array().unwrap() {
        let bytes = std::fs::read(out.join(e["file"].as_str().unwrap())).unwrap();
        assert_eq!(e["sha256"].as_str().unwrap(), sha256_hex(&bytes), "{e}");
    }
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("joints.json")).unwrap()).unwrap();
    assert_eq!(j["before_rad"].as_array().unwrap().len(), 6, "{j}");
    // The taught network reads its own outline.
    let net = moment_servo_core::estimator::NetFile::read(&out.join("net.json")).unwrap();
    drop(net);

    // Refusals: nothing written, exit status 2, one line saying why.
    let bad_out = tmp.join("refused");
    let bad_s = s(&bad_out);
    let (code, said) = teach(root, &[&common[..], &["--depth-m", "0", "--no-learn", "--out", &bad_s]].concat());
    assert_eq!(code, 2, "{said}");
    assert!(said.contains("--depth-m") && said.lines().count() == 1, "{said}");
    let other = tmp.join("other.yaml");
    let text = std::fs::read_to_string(&info)
        .unwrap()
        .replace("image_width: 656", "image_width: 640")
        .replace("image_height: 494", "image_height: 480");
    std::fs::write(&other, text).unwrap();
    let (code, said) = teach(root, &["--camera", &served.camera, "--calib", &s(&other), "--depth-m", "0.1", "--no-learn", "--out", &bad_s]);
    assert_eq!(code, 2, "{said}");
    assert!(said.contains("656 x 494") && said.contains("640 x 480"), "{said}");
    assert!(!bad_out.join("outline.poly").exists() && !bad_out.join("manifest.json").exists());
    // The cell taught again with the shipped star network (--net): the
    // coarse network above reads a tilt of a few degrees as the desired
    // view's within the tilt tolerance, so the servo would end a few
    // degrees off; a network trained on the full grid does not.
    let cell = tmp.join("cell-net");
    let (code, said) = teach(
        root,
        &[
            &common[..],
            &["--depth-m", "0.1", "--arm", &served.arm, "--robot", "puma260", "--net", "scenes/nets/star.json", "--out", &s(&cell)],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{said}");
    drop(served);

    // The taught folder alone, on a fresh cell at Task 1's initial view.
    let report = tmp.join("R.json");
    let served = serve(root, &["task1", "--ideal-camera", "--duration-s", "600", "--report", &s(&report)]);
    let run = |dir: &Path, out: &Path| -> (i32, String) {
        let o = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
            .current_dir(root)
            .args(["run", "--backend", "hardware", "--taught", &s(dir), "--robot", "puma260", "--link-timeout-ms", "500"])
            .args(["--arm", &served.arm, "--camera", &served.camera, "--out", &s(out)])
            .output()
            .unwrap();
        let said = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        support::assert_user_text("run --taught", &said);
        (o.status.code().unwrap_or(-1), said)
    };
    // Refused before the arm is reached: one line naming the missing file.
    let bad = tmp.join("no-desired");
    std::fs::create_dir_all(&bad).unwrap();
    for f in ["outline.poly", "net.json", "camera_info.yaml", "joints.json"] {
        std::fs::copy(out.join(f), bad.join(f)).unwrap();
    }
    let refused = |what: &str, needle: &[&str]| {
        let (code, said) = run(&bad, &tmp.join("run-refused"));
        println!("{what}: {said}");
        assert_eq!(code, 2, "{what}: {said}");
        assert!(needle.iter().all(|n| said.contains(n)) && said.lines().count() == 1, "{what}: {said}");
        assert!(!tmp.join("run-refused").exists(), "{what}: {said}");
    };
    refused("no desired.json", &["desired.json", "missing"]);
    let desired = std::fs::read_to_string(out.join("desired.json")).unwrap();
    std::fs::write(bad.join("desired.json"), desired.replace("\"depth_m\": 0.1", "\"depth_m\": 0.0")).unwrap();
    refused("depth 0", &["desired.json", "depth_m"]);
    std::fs::write(bad.join("desired.json"), &desired).unwrap();
    let scaled: String = poly
        .lines()
        .map(|l| match l.split_whitespace().map(|x| x.parse::<f64>()).collect::<Result<Vec<_>, _>>() {
            Ok(v) if v.len() == 2 => format!("{} {}\n", v[0] * 1.1, v[1]),
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(bad.join("outline.poly"), scaled).unwrap();
    refused("another outline", &["net.json", "outline.poly"]);
    std::fs::copy(out.join("outline.poly"), bad.join("outline.poly")).unwrap();
    std::fs::copy(&other, bad.join("camera_info.yaml")).unwrap();
    refused("another camera", &["camera_info.yaml", "656 x 494", "640 x 480"]);
    let run_out = tmp.join("run");
    let (code, said) = run(&cell, &run_out);
    println!("{said}");
    assert_eq!(code, 0, "{said}");
    assert!(said.contains(" converged: converged"), "{said}");
    assert!(said.contains("no truth: the object's pose is not known"), "{said}");
    assert!(said.contains("from the taught view, by the arm's joints"), "{said}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["final_pose_error_mm"].is_null() && summary["max_beta_error_deg"].is_null(), "{summary}");
    let to_taught_mm = summary["taught"]["camera_from_taught_view_mm"].as_f64().unwrap();
    let log = std::fs::read_to_string(run_out.join("log.csv")).unwrap();
    let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "beta_true_deg").unwrap();
    let last: Vec<&str> = log.lines().last().unwrap().split(',').collect();
    assert_eq!(last.len(), header.len());
    assert!(last[col].is_empty() && !last[header.iter().position(|h| *h == "beta_est_deg").unwrap()].is_empty(), "{log}");
    // The cell's truth, written as it stops.
    let (mm, deg, r) = served.stop_report(&report);
    println!(
        "run --taught: the camera {mm:.3} mm and {deg:.3} deg from Task 1's desired view (the cell's truth); {to_taught_mm:.3} mm from the taught view by the joints"
    );
    assert!(mm < 2.0 && deg < 0.5, "{r}");
    assert!(to_taught_mm < 2.0, "{summary}");

    // A camera that stops mid-teach: one line naming the frame, nothing written.
    // (every frame leaves 50 ms late, so that 1000 frames take 50 s)
    let mut served = serve(
        root,
        &["task1", "--start", "desired", "--ideal-camera", "--duration-s", "600", "--slow-frame-every", "1", "--slow-frame-ms", "50"],
    );
    let stopped = tmp.join("camera-stopped");
    let (camera, stopped_s) = (served.camera.clone(), s(&stopped));
    let args =
        ["teach", "--camera", &camera, "--calib", &info_s, "--depth-m", "0.1", "--no-learn", "--frames", "1000", "--out", &stopped_s];
    let (code, said) = support::with_cell_killed(root, &args, &mut served, std::time::Duration::from_millis(1500));
    println!("camera stopped mid-teach: {said}");
    support::assert_user_text("teach", &said);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("frame ") && said.contains(&served.camera) && said.lines().count() == 1, "{said}");
    assert!(!stopped.join("manifest.json").exists() && !stopped.join("outline.poly").exists());
    drop(served);
    let _ = std::fs::remove_dir_all(&tmp);
}
