//! The binary copied out of the checkout, as `cargo install` leaves it, and
//! run from an empty temporary directory: the shipped scenes, targets and
//! networks are found by name, and nothing is written but what was asked for.

use std::path::{Path, PathBuf};
use std::process::Command;

/// An empty directory holding a copy of the built binary.
fn sandbox(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("moment-servo-anywhere-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bin = dir.join("moment-servo");
    std::fs::copy(env!("CARGO_BIN_EXE_moment-servo"), &bin).unwrap();
    (dir, bin)
}

fn run(bin: &Path, dir: &Path, args: &[&str]) -> String {
    let out = Command::new(bin).args(args).current_dir(dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{args:?}: {err}");
    err
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn run_task1_and_a_whale_sweep_work_from_an_empty_directory() {
    let (dir, bin) = sandbox("run");
    let err = run(&bin, &dir, &["run", "task1", "--renderer", "exact", "--out", "r"]);
    assert!(err.contains("task1 nn converged"), "{err}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("r/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["outcome"], "converged");
    run(&bin, &dir, &["sweep", "--target", "whale", "--n", "3", "--renderer", "exact", "--out", "s"]);
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("s/summary.json")).unwrap()).unwrap();
    assert_eq!((stats[0]["method"].as_str(), stats[0]["runs"].as_u64()), (Some("nn"), Some(3)), "{stats}");
    assert!(dir.join("s/map_nn.png").exists());
    assert_eq!(entries(&dir), ["moment-servo", "r", "s"], "only the asked-for outputs");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn eval_writes_only_under_its_out_directory() {
    let (dir, bin) = sandbox("eval");
    run(&bin, &dir, &["eval", "star", "--out", "e"]);
    assert_eq!(entries(&dir.join("e")), ["star_star_dbeta.png", "star_star_dgamma.png", "star_star_eval.csv"]);
    assert_eq!(entries(&dir), ["e", "moment-servo"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_file_overrides_the_shipped_scene_of_the_same_name() {
    let (dir, bin) = sandbox("override");
    // A file called task1 (no extension) naming its task otherwise: the file is read.
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/task1.toml")).unwrap();
    let text = text.replace("urdf = \"../robots/puma260.urdf\"", "urdf = \"robot.urdf\"").replace("name = \"task1\"", "name = \"mine\"");
    std::fs::write(dir.join("task1"), text).unwrap();
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/puma260.urdf"), dir.join("robot.urdf")).unwrap();
    let out = Command::new(&bin)
        .args(["run", "task1", "--method", "nn", "--renderer", "exact", "--out", "r"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    // No nets/ beside the file: the shipped star network is used.
    assert!(out.status.success(), "{err}");
    assert!(err.contains("mine nn converged"), "{err}");
    let out = Command::new(&bin).args(["run", "task9"]).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("no shipped scene") && err.contains("task1, task2, task3, task4"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
