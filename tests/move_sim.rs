//! `moment-servo move` against the simulated cell (`serve-sim`): the arm
//! moved from Task 1's initial configuration to its desired one at the
//! default cap (10 % of the PUMA 260's speed limits) arrives within the
//! tolerance, and serve-sim's report puts the camera at the desired view;
//! an e-stop opened mid-move and an arm gone silent mid-move each stop it,
//! printing where the arm stands; a goal outside a joint's range is
//! refused before the arm is reached.
#![cfg(feature = "hardware")]

mod support;

use moment_servo_workbench::scene::Scene;
use std::path::Path;
use std::process::{Command, Output};
use support::serve;

fn move_arm(root: &Path, args: &[&str]) -> (Output, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo")).current_dir(root).arg("move").args(args).output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    support::assert_user_text("move", &said);
    (out, said)
}

fn deg_list(q: &[f64]) -> String {
    q.iter().map(|x| format!("{:.6}", x.to_degrees())).collect::<Vec<_>>().join(",")
}

#[test]
fn move_arrives_within_the_tolerance_and_stops_on_a_fault_or_a_silent_arm() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = support::scratch("move");
    let scene = Scene::load(&root.join("scenes/task1.toml")).unwrap();
    let goal = deg_list(scene.desired.q.as_slice());
    let report = tmp.join("report.json");
    let served = serve(root, &["task1", "--ideal-camera", "--duration-s", "300", "--report", report.to_str().unwrap()]);

    // Refused before the arm is reached.
    let mut far = scene.desired.q.as_slice().to_vec();
    far[1] = 4.5;
    let (out, said) = move_arm(root, &["--arm", &served.arm, "--robot", "puma260", "--joints-deg", &deg_list(&far)]);
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(said.contains("joint 2") && said.contains("range") && said.lines().count() == 1, "{said}");

    // Arrives.
    let (out, said) = move_arm(root, &["--arm", &served.arm, "--robot", "puma260", "--joints-deg", &goal]);
    println!("{said}");
    assert!(out.status.success(), "{said}");
    let line = String::from_utf8_lossy(&out.stdout);
    assert!(line.starts_with("moved; the arm stands at [") && line.contains("at 10 % of the speed limits"), "{line}");
    // "... [q] deg, OFF deg from the goal [...]"
    let off: f64 = line.split("] deg, ").nth(1).and_then(|r| r.split(" deg from the goal").next()).unwrap().parse().unwrap();
    assert!(off <= 0.05, "{line}");
    let (mm, deg, r) = served.stop_report(&report);
    println!("moved to Task 1's desired joints: the camera {mm:.3} mm and {deg:.3} deg from the desired view");
    assert!(mm < 0.5 && deg < 0.1, "{r}");

    // The e-stop, 1 s into the move.
    let served = serve(root, &["task1", "--ideal-camera", "--duration-s", "300", "--estop-after-s", "1"]);
    let (out, said) = move_arm(root, &["--arm", &served.arm, "--robot", "puma260", "--joints-deg", &goal]);
    println!("{said}");
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(said.contains("stopped: the arm reported a fault (e-stop)") && said.contains("the arm stands at ["), "{said}");
    assert!(said.contains("error: move stopped: the arm reported a fault (e-stop)"), "{said}");
    drop(served);

    // The arm gone silent, 1.5 s into the move.
    let mut served = serve(root, &["task1", "--ideal-camera", "--duration-s", "300"]);
    let args = ["move", "--arm", &served.arm.clone(), "--robot", "puma260", "--joints-deg", &goal].map(String::from);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, said) = support::with_cell_killed(root, &args, &mut served, std::time::Duration::from_millis(1500));
    support::assert_user_text("move", &said);
    println!("{said}");
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("stopped: the link to the arm failed") && said.contains("no state from the arm"), "{said}");
    let _ = std::fs::remove_dir_all(&tmp);
}
