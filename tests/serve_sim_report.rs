//! `serve-sim --start` and `--report`: the simulated cell as a cell whose
//! truth the controller never reads. Started at the desired view, the camera
//! is there to within the arm's hold; started at the initial view, the
//! report gives the initial view's pose error; and the report is written at
//! Ctrl-C as at `--duration-s`.
#![cfg(feature = "sim")]

use std::process::{Command, Stdio};

fn report(args: &[&str], name: &str) -> serde_json::Value {
    let path = std::env::temp_dir().join(format!("ms-serve-report-{}-{name}.json", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["serve-sim", "task1", "--ideal-camera", "--duration-s", "0.5", "--report"])
        .arg(&path)
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let _ = std::fs::remove_file(&path);
    v
}

#[test]
fn the_report_holds_the_true_pose_error_from_either_start() {
    let d = report(&["--start", "desired"], "desired");
    assert_eq!(d["start"], "desired");
    assert!(d["final_pose_error_mm"].as_f64().unwrap() < 0.5 && d["final_pose_error_deg"].as_f64().unwrap() < 0.05, "{d}");
    let i = report(&[], "initial");
    assert_eq!(i["start"], "initial");
    assert!(i["final_pose_error_mm"].as_f64().unwrap() > 10.0, "task 1 starts far from its desired view: {i}");
    assert_eq!(i["final_q_rad"].as_array().unwrap().len(), 6);
}

#[test]
fn ctrl_c_writes_the_report() {
    let path = std::env::temp_dir().join(format!("ms-serve-report-{}-int.json", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["serve-sim", "task1", "--ideal-camera", "--report"])
        .arg(&path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The addresses come once the cell serves.
    let mut stdout = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stdout, &mut line).unwrap();
    assert!(line.starts_with("arm udp://"), "{line}");
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let status = child.wait().unwrap();
    drop(stdout);
    assert!(status.success(), "{status}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(v["final_pose_error_mm"].as_f64().is_some(), "{v}");
    let _ = std::fs::remove_file(&path);
}
