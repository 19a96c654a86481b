//! End to end on a cell the controller never reads (tests/cells/): a
//! generated outline off the world's origin, turned on the table, and a
//! camera mounted 5 mm and 2.6 deg from where the controller's URDF puts
//! it. Each path teaches the cell at its desired view (learning the
//! outline on a coarse grid, +-40 deg at 5 deg), rehearses the run on the
//! simulated arm (`run --taught DIR --start-joints-deg`), then servos the
//! cell from the scene's initial view from the taught folder alone, and
//! reads the cell's truth from serve-sim's report:
//! - the PUMA 260 over the UDP arm link (`serve-sim`);
//! - the UR5e through the emulated UR and `serve-arm --driver ur://`.
#![cfg(feature = "hardware")]

mod support;

use moment_servo_workbench::scene::Scene;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// One test at a time: each runs three processes' worth of work on 2 cores.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A child killed when dropped.
struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `moment-servo ARGS` and reads its stdout until each of `keys`
/// (line prefixes) has been seen: the child and the lines' rests.
fn spawn(root: &Path, args: &[&str], keys: &[&str]) -> (Kill, Vec<String>) {
    let err = std::env::temp_dir().join(format!("moment-servo-e2e-{}-{}.err", args[0], std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_moment-servo"))
        .current_dir(root)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut found = vec![String::new(); keys.len()];
    while found.iter().any(String::is_empty) {
        let line = lines
            .next()
            .unwrap_or_else(|| panic!("{args:?} stopped before printing {keys:?}: {}", std::fs::read_to_string(&err).unwrap_or_default()))
            .unwrap();
        for (k, key) in keys.iter().enumerate() {
            if let Some(rest) = line.strip_prefix(key) {
                found[k] = rest.split_whitespace().next().unwrap_or_default().to_string();
            }
        }
    }
    // The rest of its stdout read to the end, so that a later line (the
    // emulated UR's `joints`) does not meet a closed pipe.
    std::thread::spawn(move || lines.for_each(drop));
    (Kill(child), found)
}

fn cli(root: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo")).current_dir(root).args(args).output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    support::assert_user_text(args[0], &said);
    (out.status.code().unwrap_or(-1), said)
}

/// The served cell: serve-sim (and serve-arm for the UR) at `start`;
/// the processes, the arm's and the camera's URIs.
fn cell(root: &Path, scene: &str, ur: Option<&str>, start: &str, extra: &[&str]) -> (Vec<Kill>, String, String) {
    let mut args = vec!["serve-sim", scene, "--start", start, "--duration-s", "600"];
    args.extend(extra);
    match ur {
        None => {
            let (k, f) = spawn(root, &args, &["arm ", "camera "]);
            (vec![k], f[0].clone(), f[1].clone())
        }
        Some(host) => {
            args.extend(["--emulate", "ur", "--bind", host]);
            let (sim, f) = spawn(root, &args, &["ur ", "camera "]);
            let driver = format!("{}?watchdog_ms=500&stale_ms=500", f[0]);
            let (arm, a) = spawn(
                root,
                &["serve-arm", "--driver", &driver, "--robot", "ur5e", "--watchdog-ms", "300", "--duration-s", "600"],
                &["arm "],
            );
            // serve-arm first, so that it stops before the UR it drives.
            (vec![arm, sim], a[0].clone(), f[1].clone())
        }
    }
}

/// Stops the cell: SIGINT to serve-sim (its report), then the rest.
fn stop(mut procs: Vec<Kill>) {
    let sim = procs.pop().unwrap();
    drop(procs);
    let mut sim = sim;
    assert!(Command::new("kill").args(["-INT", &sim.0.id().to_string()]).status().unwrap().success());
    assert!(sim.0.wait().unwrap().success());
}

/// Teach, learn, servo and the cell's truth, on one path.
fn end_to_end(name: &str, scene: &str, robot: &str, ur: Option<&str>) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp: PathBuf = support::scratch(&format!("e2e-{name}"));
    let s = |p: &Path| p.display().to_string();
    let (info, taught, report) = (tmp.join("camera_info.yaml"), tmp.join("cell"), tmp.join("report.json"));
    let truth = Scene::load(&root.join(scene)).unwrap();

    // Teach at the desired view, learning the outline on a coarse grid.
    let (procs, arm, camera) = cell(root, scene, ur, "desired", &["--camera-info", &s(&info)]);
    let (code, said) = cli(
        root,
        &[
            &["teach", "--camera", &camera, "--calib", &s(&info), "--depth-m", "0.1", "--arm", &arm, "--robot", robot][..],
            &["--range-deg", "40", "--step-deg", "5", "--max-epochs", "150", "--time-limit-s", "120", "--out", &s(&taught)],
        ]
        .concat(),
    );
    println!("{name}: teach:\n{said}");
    assert_eq!(code, 0, "{said}");
    stop(procs);
    let (area, _) = support::poly_area_m2(&std::fs::read_to_string(taught.join("outline.poly")).unwrap());
    let true_area = truth.target.area_m2();
    println!(
        "{name}: taught area {:.4} cm^2, the true outline's {:.4} cm^2 ({:+.3} %)",
        area * 1e4,
        true_area * 1e4,
        (area / true_area - 1.0) * 100.0
    );
    assert!((area / true_area - 1.0).abs() < 0.01, "{area} vs {true_area}");
    let learn = said.lines().find(|l| l.starts_with("learn: ") && l.contains("RMS")).expect("teach printed learn's errors");
    println!("{name}: {learn}");

    // Rehearsed on the simulated arm first, from the joints the cell starts at.
    let start: Vec<String> = truth.initial.q.iter().map(|q| format!("{:.6}", q.to_degrees())).collect();
    let (code, said) = cli(
        root,
        &[
            &["run", "--taught", &s(&taught), "--robot", robot, "--out", &s(&tmp.join("rehearsal"))][..],
            &[&format!("--start-joints-deg={}", start.join(","))],
        ]
        .concat(),
    );
    println!("{name}: rehearsal:\n{said}");
    assert_eq!(code, 0, "{said}");
    assert!(said.contains("rehearsal converged"), "{said}");

    // Servo from the initial view with the taught folder alone.
    let (procs, arm, camera) = cell(root, scene, ur, "initial", &["--report", &s(&report)]);
    let run_out = tmp.join("run");
    let (code, said) = cli(
        root,
        &[
            &["run", "--backend", "hardware", "--taught", &s(&taught), "--robot", robot, "--link-timeout-ms", "500"][..],
            &["--arm", &arm, "--camera", &camera, "--out", &s(&run_out)],
        ]
        .concat(),
    );
    println!("{name}: run:\n{said}");
    assert_eq!(code, 0, "{said}");
    assert!(said.contains(" converged: converged"), "{said}");
    stop(procs);
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let (mm, deg) = (r["final_pose_error_mm"].as_f64().unwrap(), r["final_pose_error_deg"].as_f64().unwrap());
    println!("{name}: serve-sim's report: the camera {mm:.3} mm and {deg:.3} deg from the desired view");
    assert!(mm < 2.0 && deg < 1.0, "{r}");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn the_puma_cell_taught_and_servoed_over_the_udp_link() {
    end_to_end("puma260", "tests/cells/unmodelled.toml", "puma260", None);
}

#[test]
fn the_ur5e_cell_taught_and_servoed_through_the_emulated_ur_and_serve_arm() {
    end_to_end("ur5e", "tests/cells/unmodelled_ur5e.toml", "ur5e", Some("127.0.0.3"));
}
