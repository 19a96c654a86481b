//! `learn` end to end on a coarse grid: the network it writes carries its
//! outline, so `eval` reads it with no target file; and bad outlines, and
//! outlines that cannot be learned, are one clear line on stderr and exit
//! status 2 before any work.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_moment-servo")).args(args).output().unwrap()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("moment-servo-cli-learn-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn repo(rel: &str) -> String {
    format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn learn_then_eval_without_the_outline_file() {
    let d = dir("coarse");
    // The outline under a name no built-in target has, in a directory of its own.
    let outline = d.join("boot_copy.poly");
    std::fs::copy(repo("tests/outlines/boot.poly"), &outline).unwrap();
    let net = d.join("boot.json");
    let out = run(&[
        "learn",
        "--target",
        s(&outline),
        "--out",
        s(&net),
        "--range-deg",
        "10",
        "--step-deg",
        "2",
        "--depth-range",
        "0.1,0.2",
        "--hidden",
        "6",
        "--max-epochs",
        "30",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{err}");
    for needle in ["recipe: inputs pa20,pa02,pa30,pa21,pa12,pa03,sa", "grid: ", "separability of", "verdict: ", "train: "] {
        assert!(err.contains(needle), "stderr lacks `{needle}`: {err}");
    }
    assert!(text.contains("half-step grid: max") && text.contains("desired view: reads"), "{text}");
    assert_eq!(support::debug_rendering(&format!("{err}{text}")), None, "{err}{text}");
    std::fs::remove_file(&outline).unwrap();
    let eval_dir = d.join("eval");
    let out = run(&["eval", s(&net), "--out", s(&eval_dir)]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{e}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("on boot_copy: 100 views"), "{text}");
    assert!(eval_dir.join("boot_copy_boot_eval.csv").exists());
    // A sweep with the network alone servos on the outline it carries.
    let out = run(&["sweep", "--net", s(&net), "--methods", "nn", "--n", "1", "--renderer", "exact", "--out", s(&d.join("sweep"))]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && e.contains("sweep: boot_copy on 1 poses"), "{e}");
}

/// Expects exit 2 and one stderr line containing every needle.
fn fails(args: &[&str], needles: &[&str]) {
    support::assert_refused(args, &run(args), needles);
}

#[test]
fn bad_and_unlearnable_outlines_are_refused_before_any_work() {
    let d = dir("bad");
    let net = d.join("x.json");
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let two = write("two.poly", "0 0\n0.01 0\n");
    fails(&["learn", "--target", s(&two), "--out", s(&net)], &["two.poly: 2 vertices"]);
    let bowtie = write("bowtie.poly", "# a bow tie\n0 0\n0.01 0.01\n0.01 0\n0 0.01\n");
    fails(&["learn", "--target", s(&bowtie), "--out", s(&net)], &["bowtie.poly:2:", "intersects itself"]);
    let mm = write("square_mm.poly", "-5 -3\n5 -3\n5 3\n-5 3\n");
    fails(&["learn", "--target", s(&mm), "--out", s(&net)], &["square_mm.poly:", "outside the image", "metres"]);
    let square = write("square.poly", "-0.005 -0.005\n0.005 -0.005\n0.005 0.005\n-0.005 0.005\n");
    fails(&["learn", "--target", s(&square), "--out", s(&net)], &["square.poly: refused", "alpha is undefined", "tahri2005"]);
    assert!(!net.exists());
}
