//! `sweep` and `merge`: a sweep split into shards and merged gives the bytes
//! of the unsharded sweep; a merge with a shard missing or repeated is
//! refused; the pose distribution keeps every start in view.

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::servo::border_distance_px;
use moment_servo_core::target::Target;
use moment_servo_workbench::sweep::{MARGIN_PX, initial_pose, wilson};
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_moment-servo"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("moment-servo-sweep-{}-{name}", std::process::id()))
}

fn sweep(out: &Path, extra: &[&str]) {
    let o = bin()
        .args(["sweep", "--target", "whale", "--methods", "nn,tahri2005", "--n", "12", "--seed", "5", "--renderer", "exact", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn four_shards_merged_are_the_bytes_of_one_sweep() {
    let whole = tmp("whole");
    sweep(&whole, &[]);
    let shards: Vec<PathBuf> = (1..=4).map(|k| tmp(&format!("shard{k}"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        sweep(dir, &["--shard", &format!("{}/4", k + 1)]);
    }
    let merged = tmp("merged");
    let o = bin().arg("merge").args(&shards).arg("--out").arg(&merged).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["runs.csv", "spec.json", "summary.json", "summary.md", "map_nn.png", "map_tahri2005.png"] {
        let (a, b) = (std::fs::read(whole.join(f)).unwrap(), std::fs::read(merged.join(f)).unwrap());
        assert!(a == b, "{f} differs between the sweep and the merge of its shards");
    }
    let runs = std::fs::read_to_string(whole.join("runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 1 + 12 * 2);

    // A shard missing, or given twice: refused with a reason.
    let o = bin().arg("merge").args(&shards[..3]).arg("--out").arg(tmp("bad1")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("has 0 runs"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin().arg("merge").args([&shards[0], &shards[0]]).arg("--out").arg(tmp("bad2")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
    for d in shards.iter().chain([&whole, &merged]) {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn initial_poses_are_deterministic_and_in_view() {
    let cam = Intrinsics::default();
    for name in ["star", "whale"] {
        let t = Target::by_name(name).unwrap();
        for i in 0..200 {
            let p = initial_pose(3, i, &t, &cam);
            assert_eq!(p, initial_pose(3, i, &t, &cam));
            assert!((0.2..0.6).contains(&p.depth_m) && p.tilt_deg <= 40.0 && p.roll_deg.abs() <= 90.0);
            assert!(border_distance_px(&t, &cam, &p.c_t_o) >= MARGIN_PX);
        }
    }
}

#[test]
fn wilson_interval() {
    // 99 of 100: (0.9455, 0.9982), the textbook values.
    let (lo, hi) = wilson(99, 100);
    assert!((lo - 0.9455).abs() < 1e-4 && (hi - 0.9982).abs() < 1e-4, "{lo} {hi}");
    assert_eq!(wilson(0, 0), (0.0, 1.0));
}

#[test]
fn the_star_is_centrally_symmetric_and_the_whale_is_not() {
    assert!(Target::star().unwrap().is_centrally_symmetric());
    assert!(!Target::whale().unwrap().is_centrally_symmetric());
}

/// A method whose loop cannot be set up (a square's desired view has no
/// orientation alpha, so tahri2005 has no s*) fails the sweep before any
/// run, with exit status 2 and the reason, rather than a runs.csv of
/// `estimator_failure` rows.
#[test]
fn a_sweep_whose_setup_fails_exits_2_and_writes_no_rows() {
    let dir = tmp("setup");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let square = dir.join("square.poly");
    std::fs::write(&square, "# a square, metres\n-0.02 -0.02\n0.02 -0.02\n0.02 0.02\n-0.02 0.02\n").unwrap();
    let out = dir.join("out");
    let o = bin()
        .args(["sweep", "--target"])
        .arg(&square)
        .args(["--methods", "tahri2005", "--n", "3", "--renderer", "exact", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("error: sweep: method tahri2005: the desired view gives no features"), "{err}");
    assert!(!err.contains("runs in"), "runs were made: {err}");
    assert!(!out.join("runs.csv").exists(), "a runs.csv was written");
    let _ = std::fs::remove_dir_all(&dir);
}
