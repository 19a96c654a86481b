#![allow(dead_code)]
//! What the integration tests share: the check that a command's output, as
//! its user reads it, shows no Rust `Debug` rendering.

/// The first Debug rendering in `text`, if any: a struct (`Name { field: `),
/// an `Option` or `Result` (`Some(`, `Ok(`, `Err(`), a `Duration` (`100ms`,
/// `1.5s`, `20µs`: digits and unit with no space), a vector of strings
/// (`["`) or of numbers (`[0.1, 0.2`).
pub fn debug_rendering(text: &str) -> Option<String> {
    let words: Vec<&str> = text.split_whitespace().collect();
    for w in words.windows(3) {
        let capitalized = w[0].chars().next().is_some_and(|c| c.is_ascii_uppercase()) && w[0].chars().all(|c| c.is_ascii_alphanumeric());
        let field = w[2].strip_suffix(':').is_some_and(|f| !f.is_empty() && f.chars().all(|c| c.is_ascii_lowercase() || c == '_'));
        if capitalized && w[1] == "{" && field {
            return Some(w.join(" "));
        }
    }
    for pat in ["Some(", "Ok(", "Err(", "[\""] {
        if let Some(i) = text.find(pat) {
            return Some(snippet(text, i));
        }
    }
    let b = text.as_bytes();
    for (i, c) in text.char_indices() {
        if !c.is_ascii_digit() {
            continue;
        }
        let rest = &text[i + 1..];
        for unit in ["ms", "µs", "ns", "s"] {
            if let Some(after) = rest.strip_prefix(unit) {
                let ends = after.chars().next().is_none_or(|n| !n.is_alphanumeric());
                // A digit run right before the unit, not a word like "2nd" or "3s-rule".
                let starts = text[..=i]
                    .trim_end_matches(|ch: char| ch.is_ascii_digit() || ch == '.')
                    .chars()
                    .last()
                    .is_none_or(|p| !p.is_alphanumeric());
                if ends && starts {
                    return Some(snippet(text, i));
                }
            }
        }
        if i > 0 && b[i - 1] == b'[' {
            let tail = text[i..].trim_start_matches(|ch: char| ch.is_ascii_digit() || ch == '.' || ch == '-' || ch == 'e');
            if tail.starts_with(", ") && tail[2..].starts_with(|ch: char| ch.is_ascii_digit() || ch == '-') {
                return Some(snippet(text, i - 1));
            }
        }
    }
    None
}

fn snippet(text: &str, at: usize) -> String {
    let start = text[..at].char_indices().rev().nth(20).map_or(0, |(i, _)| i);
    text[start..].chars().take(60).collect()
}

/// Fails when what `command` printed shows a Debug rendering.
pub fn assert_user_text(command: &str, text: &str) {
    if let Some(found) = debug_rendering(text) {
        panic!("`{command}` shows its user a Debug rendering: `{found}`\nin:\n{text}");
    }
}

/// Expects `out`, what `moment-servo ARGS` gave, to be a refusal: exit
/// status 2, no panic, one line on stderr (clap's "For more information"
/// hint aside), and every needle in it.
pub fn assert_refused(args: &[&str], out: &std::process::Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("For more information")).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr for {args:?} lacks `{n}`: {err}");
    }
}

#[test]
fn the_check_finds_debug_and_passes_sentences() {
    for bad in [
        "link: LinkStats { states_received: 7974, states_lost: 0 }",
        "latency 100ms +- 10ms",
        "interfaces [127.0.0.1]; feature error [0.1, 0.2, 0.3]",
        "net Some(\"x\")",
        "tags [\"a\", \"b\"]",
        "period 1.5s",
    ] {
        assert!(debug_rendering(bad).is_some(), "missed: {bad}");
    }
    for good in [
        "7974 states received (0 lost, 0 late), 7974 commands sent; arm round trip p50 0.21 ms, p99 0.48 ms over 4096 cycles",
        "serving task1 (camera at 20.0 ms per servo cycle); Ctrl-C stops",
        "arm at 127.0.0.1:4000: 6 joints, status ready; camera sim://127.0.0.1:5000",
        "the 2nd frame, within [2 T, 4 T], a 3-sigma band",
    ] {
        assert_eq!(debug_rendering(good), None, "{good}");
    }
}

/// A `moment-servo serve-sim` cell, killed when dropped: the child and the
/// addresses it printed.
pub struct Served {
    pub child: std::process::Child,
    pub arm: String,
    pub camera: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Served {
    /// Stops the cell as Ctrl-C does (SIGINT), which must exit cleanly, and
    /// reads the `--report` it wrote at `path`: final_pose_error_mm,
    /// final_pose_error_deg, and the whole report.
    pub fn stop_report(mut self, path: &std::path::Path) -> (f64, f64, serde_json::Value) {
        let pid = self.child.id().to_string();
        assert!(std::process::Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
        assert!(self.child.wait().unwrap().success());
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        (r["final_pose_error_mm"].as_f64().unwrap(), r["final_pose_error_deg"].as_f64().unwrap(), r)
    }
}

/// Starts `moment-servo serve-sim ARGS` in `root` and waits for its `arm`
/// and `camera` lines.
pub fn serve(root: &std::path::Path, args: &[&str]) -> Served {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .arg("serve-sim")
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let (mut arm, mut camera) = (String::new(), String::new());
    while arm.is_empty() || camera.is_empty() {
        let line = lines.next().expect("serve-sim printed its addresses").unwrap();
        if let Some(a) = line.strip_prefix("arm ") {
            arm = a.to_string();
        } else if let Some(c) = line.strip_prefix("camera ") {
            camera = c.to_string();
        }
    }
    // The rest of its stdout read to the end: a later line must not meet a closed pipe.
    std::thread::spawn(move || lines.for_each(drop));
    Served { child, arm, camera }
}

/// Runs `moment-servo ARGS` in `root`, kills the cell `after` into it (a
/// camera or an arm that stops), and returns its exit status and what it
/// said (stdout, then stderr).
pub fn with_cell_killed(root: &std::path::Path, args: &[&str], served: &mut Served, after: std::time::Duration) -> (Option<i32>, String) {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    served.child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code(), said)
}

/// The area of a polygon file's outline (`x y` a line, `#` comments),
/// m^2 (the shoelace formula), and its vertex count.
pub fn poly_area_m2(text: &str) -> (f64, usize) {
    let p: Vec<[f64; 2]> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1]]
        })
        .collect();
    let n = p.len();
    (((0..n).map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1]).sum::<f64>() / 2.0).abs(), n)
}

/// A fresh scratch directory for a test, `moment-servo-NAME-PID` under the
/// system's temporary directory (emptied if a run before left it).
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("moment-servo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
