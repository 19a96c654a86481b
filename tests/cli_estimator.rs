//! `grid`, `train`, `eval` end to end on a small grid, and every kind of bad
//! input (grid CSV: missing column, NaN, too few rows; network file:
//! truncated, another version, other inputs) answered by one clear line on
//! stderr and exit status 2, never a panic.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_moment-servo"))
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("moment-servo-cli-est-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// Expects exit 2 and one stderr line containing every needle.
fn fails(args: &[&str], needles: &[&str]) {
    support::assert_refused(args, &run(args), needles);
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 21 x 21 whale grid, made once per test that needs it.
fn small_grid(name: &str) -> PathBuf {
    let p = dir().join(name);
    ok(&["grid", "--target", "whale", "--range-deg", "10", "--step-deg", "1", "--out", s(&p)]);
    p
}

#[test]
fn grid_is_byte_identical_on_every_run() {
    let (a, b) = (small_grid("a.csv"), small_grid("b.csv"));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let text = std::fs::read_to_string(&a).unwrap();
    assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 1 + 21 * 21);
    let header = text.lines().find(|l| !l.starts_with('#')).unwrap();
    for col in ["beta_deg", "gamma_deg", "c1", "c10", "area_px", "area_ratio", "pa30"] {
        assert!(header.split(',').any(|c| c == col), "{col}");
    }
}

#[test]
fn grid_train_eval_round_trip() {
    let g = small_grid("rt.csv");
    let net = dir().join("rt.json");
    let out = ok(&["train", s(&g), "--out", s(&net), "--inputs", "principal", "--hidden", "8", "--max-epochs", "30"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("6-8-2"));
    let text = std::fs::read_to_string(&net).unwrap();
    for key in ["\"format\"", "\"version\"", "\"inputs\"", "\"grid_sha256\"", "\"range_deg\"", "\"camera\"", "\"w1\"", "\"reference\""] {
        assert!(text.contains(key), "{key}");
    }
    // The table `train` wrote is what `tabulate` computes from the weights.
    let again = dir().join("rt_tabulated.json");
    let out = ok(&["tabulate", s(&net), "--out", s(&again)]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("reference table:"));
    assert_eq!(std::fs::read_to_string(&again).unwrap(), text);
    let ev = dir().join("ev");
    let out = ok(&["eval", s(&net), "--target", "whale", "--out-dir", s(&ev)]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("max |d beta|") && stdout.contains("RMS"), "{stdout}");
    assert!(ev.join("whale_rt_dbeta.png").exists() && ev.join("whale_rt_eval.csv").exists());
}

#[test]
fn bad_grids_are_clear_errors() {
    let g = small_grid("bad.csv");
    let text = std::fs::read_to_string(&g).unwrap();
    let d = dir();
    // Missing column.
    let no_c2 = text.replace(",c2,", ",cc2,");
    std::fs::write(d.join("noc2.csv"), no_c2).unwrap();
    fails(&["train", s(&d.join("noc2.csv")), "--out", "x.json"], &["noc2.csv", "column `c2` is missing"]);
    // NaN in a used input.
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: Vec<&str> = lines.iter().find(|l| !l.starts_with('#')).unwrap().split(',').collect();
    let k = header.iter().position(|c| *c == "c3").unwrap();
    let first = lines.iter().position(|l| l.starts_with("-10.0,")).unwrap();
    let mut f: Vec<String> = lines[first + 5].split(',').map(String::from).collect();
    f[k] = "NaN".into();
    lines[first + 5] = f.join(",");
    std::fs::write(d.join("nan.csv"), lines.join("\n")).unwrap();
    fails(&["train", s(&d.join("nan.csv")), "--out", "x.json"], &["nan.csv", &format!("line {}", first + 6), "`c3`", "not finite"]);
    // Too few rows for a 4-40-2 network.
    let few: Vec<&str> = text.lines().take(first + 50).collect();
    std::fs::write(d.join("few.csv"), few.join("\n")).unwrap();
    fails(&["train", s(&d.join("few.csv")), "--out", "x.json"], &["few.csv", "50 data rows", "at least"]);
    // Not a number, ragged row, not a grid.
    std::fs::write(d.join("word.csv"), text.replacen("\n-10.0,", "\nten,", 1)).unwrap();
    fails(&["train", s(&d.join("word.csv")), "--out", "x.json"], &["word.csv", "`ten` is not a number", "beta_deg"]);
    std::fs::write(d.join("short.csv"), format!("{}\n1,2,3\n", text.trim_end())).unwrap();
    fails(&["train", s(&d.join("short.csv")), "--out", "x.json"], &["short.csv", "3 fields"]);
    std::fs::write(d.join("other.csv"), "a,b\n1,2\n").unwrap();
    fails(&["train", s(&d.join("other.csv")), "--out", "x.json"], &["other.csv", "not a moment-servo grid"]);
    fails(&["train", s(&d.join("missing.csv")), "--out", "x.json"], &["missing.csv", "cannot read"]);
    fails(&["train", s(&g), "--out", "x.json", "--inputs", "c1,q7"], &["unknown input `q7`"]);
}

#[test]
fn bad_networks_are_clear_errors() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/nets/whale.json");
    let text = std::fs::read_to_string(&shipped).unwrap();
    let d = dir();
    std::fs::write(d.join("trunc.json"), &text[..text.len() / 2]).unwrap();
    fails(&["eval", s(&d.join("trunc.json"))], &["trunc.json", "not valid JSON"]);
    std::fs::write(d.join("v2.json"), text.replacen("\"version\": 1", "\"version\": 2", 1)).unwrap();
    fails(&["eval", s(&d.join("v2.json"))], &["v2.json", "version 2", "reads version 1"]);
    std::fs::write(d.join("inputs.json"), text.replacen("\"pa20\"", "\"q20\"", 1)).unwrap();
    fails(&["eval", s(&d.join("inputs.json"))], &["inputs.json", "unknown input `q20`"]);
    let fewer = text.replacen("\"pa20\",", "", 1);
    std::fs::write(d.join("fewer.json"), fewer).unwrap();
    fails(&["eval", s(&d.join("fewer.json"))], &["fewer.json", "inputs listed for a network with"]);
    std::fs::write(d.join("width.json"), text.replacen("\"width\": 8", "\"width\": 7", 1)).unwrap();
    fails(&["eval", s(&d.join("width.json"))], &["width.json", "reference table", "7 values per node", "expected 8"]);
    std::fs::write(d.join("other.json"), "{\"format\": \"something else\"}").unwrap();
    fails(&["eval", s(&d.join("other.json"))], &["other.json", "not a moment-servo tilt network"]);
    fails(&["eval", s(&shipped), "--target", "nosuch"], &["unknown target `nosuch`"]);
}
