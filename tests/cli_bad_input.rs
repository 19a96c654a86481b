//! Bad input is refused before any work: exit status 2, one line that names
//! the argument and the rule, and nothing run. An output that cannot be
//! written fails before the first run of every command that writes one.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_moment-servo"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn refused(args: &[&str]) -> (String, Duration) {
    let t0 = Instant::now();
    let out: Output = bin().args(args).output().unwrap();
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "moment-servo {}: {err}", args.join(" "));
    assert_eq!(err.lines().filter(|l| l.starts_with("error: ")).count(), 1, "{err}");
    (err, took)
}

#[test]
fn a_sweep_of_no_starts_is_refused() {
    let (err, _) = refused(&["sweep", "--target", "star", "--methods", "nn", "--n", "0", "--out", "target/never"]);
    assert!(err.contains("nothing to sweep"), "{err}");
}

/// Every command that writes results checks its outputs first: none of
/// these renders a view, trains or runs a step (each would take seconds to
/// minutes), and none leaves a file behind.
#[test]
fn an_unwritable_output_fails_before_any_work() {
    let tmp = std::env::temp_dir().join(format!("ms-bad-out-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let grid = tmp.join("g.csv");
    std::fs::write(&grid, "not a grid").unwrap();
    let grid = grid.to_str().unwrap();
    let full = tmp.join("full");
    std::fs::create_dir_all(&full).unwrap();
    std::fs::write(full.join("x"), "").unwrap();
    let full = full.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "task1", "--out", "/proc/nowhere"], "--out /proc/nowhere"),
        (
            vec!["run", "task1", "--renderer", "exact", "--out", tmp.to_str().unwrap(), "--mcap", "/proc/nowhere/run.mcap"],
            "--mcap /proc/nowhere/run.mcap",
        ),
        (vec!["run", "task1", "--renderer", "exact", "--out", tmp.to_str().unwrap(), "--rosbag", full], "must be new or empty"),
        (vec!["compare", "task1", "--methods", "nn", "--out", "/proc/nowhere"], "--out /proc/nowhere"),
        (vec!["sweep", "--camera", "jai", "--n", "300", "--out", "/proc/nowhere"], "--out /proc/nowhere"),
        (vec!["grid", "--target", "star", "--out", "/proc/nowhere/g.csv"], "--out /proc/nowhere/g.csv"),
        (vec!["train", grid, "--out", "/proc/nowhere/n.json"], "--out /proc/nowhere/n.json"),
        (vec!["eval", "star", "--out", "/proc/nowhere"], "--out /proc/nowhere"),
        (vec!["learn", "--target", "tests/outlines/key.poly", "--out", "/proc/nowhere/n.json"], "--out /proc/nowhere/n.json"),
    ];
    for (args, want) in cases {
        let (err, took) = refused(&args);
        assert!(err.contains(want), "moment-servo {}: {err}", args.join(" "));
        eprintln!("moment-servo {}: refused in {:.0} ms: {}", args.join(" "), took.as_secs_f64() * 1e3, err.trim());
    }
    assert!(!Path::new("/proc/nowhere").exists());
    let left: Vec<_> = std::fs::read_dir(&tmp).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 2, "files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A URDF where a robot file goes: a run on a task, which must place the
/// arm, says what a robot file is and how to write one.
#[test]
fn a_urdf_for_a_task_says_what_a_robot_file_is() {
    let (err, _) = refused(&["run", "task1", "--robot", "robots/ur5e.urdf", "--renderer", "exact", "--out", "target/never"]);
    for want in ["robots/ur5e.urdf is a URDF alone", "robot file", "base_xyz_m", "robots/ur5e.toml"] {
        assert!(err.contains(want), "missing `{want}`: {err}");
    }
    assert!(!err.contains("not valid TOML"), "{err}");
}
