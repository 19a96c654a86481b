//! The binary copied out of the checkout, as `cargo install` leaves it, and
//! run from an empty temporary directory: the shipped scenes, targets and
//! networks are found by name, and nothing is written but what was asked for.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::RwLock;

/// Copies of the binary are written under this lock for writing, and
/// children spawned under it for reading. A child forked while another
/// test's copy is open for writing holds that file open until it execs, and
/// running the copy then fails with ETXTBSY ("Text file busy").
static EXEC: RwLock<()> = RwLock::new(());

/// An empty directory holding a copy of the built binary.
fn sandbox(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("moment-servo-anywhere-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bin = dir.join("moment-servo");
    let _copying = EXEC.write().unwrap_or_else(|e| e.into_inner());
    std::fs::copy(env!("CARGO_BIN_EXE_moment-servo"), &bin).unwrap();
    (dir, bin)
}

/// `cmd.output()`, spawned under [`EXEC`].
fn output(cmd: &mut Command) -> Output {
    let child = {
        let _spawning = EXEC.read().unwrap_or_else(|e| e.into_inner());
        cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    };
    child.wait_with_output().unwrap()
}

fn run(bin: &Path, dir: &Path, args: &[&str]) -> String {
    let out = output(Command::new(bin).args(args).current_dir(dir));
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
    let out = output(Command::new(&bin).args(["run", "task1", "--method", "nn", "--renderer", "exact", "--out", "r"]).current_dir(&dir));
    let err = String::from_utf8_lossy(&out.stderr);
    // No nets/ beside the file: the shipped star network is used.
    assert!(out.status.success(), "{err}");
    assert!(err.contains("mine nn converged"), "{err}");
    let out = output(Command::new(&bin).args(["run", "task9"]).current_dir(&dir));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("no shipped scene") && err.contains("task1, task2, task3, task4"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One step's frames: child frame -> (parent, pose in parent).
type Frames = std::collections::HashMap<String, (String, nalgebra::Isometry3<f64>)>;

/// `run --mcap` with `profile`: read back with the mcap crate, the images'
/// log times and each step's frame tree, decoded from JSON or from CDR.
fn mcap_of_a_run(profile: &str) -> (Vec<u64>, Vec<Frames>, Vec<Vec<f64>>, Vec<String>) {
    use moment_servo::ros2::msg::{Image, TfMessage, from_cdr};
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    let (dir, bin) = sandbox(&format!("mcap-{profile}"));
    run(&bin, &dir, &["run", "task1", "--renderer", "exact", "--out", "r", "--mcap", "r/run.mcap", "--mcap-profile", profile]);
    let bytes = std::fs::read(dir.join("r/run.mcap")).unwrap();
    let log = std::fs::read_to_string(dir.join("r/log.csv")).unwrap();
    let head: Vec<String> = log.lines().next().unwrap().split(',').map(String::from).collect();
    let rows: Vec<Vec<f64>> = log.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let mut images = Vec::new();
    let mut last = 0;
    let mut tf: Vec<Frames> = Vec::new();
    let pose = |t: [f64; 3], q: [f64; 4]| {
        Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])))
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last, "time went back");
        last = m.log_time;
        let schema = m.channel.schema.as_ref().unwrap();
        match (profile, m.channel.topic.as_str()) {
            ("json", "/camera/image") => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(schema.name, "foxglove.RawImage");
                assert_eq!((v["encoding"].as_str(), v["width"].as_u64(), v["height"].as_u64()), (Some("mono8"), Some(656), Some(494)));
                images.push(m.log_time);
                tf.push(Frames::new());
            }
            ("json", "/tf") => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let f = |k: &str, c: &str| v[k][c].as_f64().unwrap();
                let p = pose(
                    [f("translation", "x"), f("translation", "y"), f("translation", "z")],
                    [f("rotation", "x"), f("rotation", "y"), f("rotation", "z"), f("rotation", "w")],
                );
                let step = tf.last_mut().expect("an image opens each step");
                step.insert(v["child_frame_id"].as_str().unwrap().into(), (v["parent_frame_id"].as_str().unwrap().into(), p));
            }
            ("ros2", "/camera/image_raw") => {
                assert_eq!(
                    (schema.name.as_str(), schema.encoding.as_str(), m.channel.message_encoding.as_str()),
                    ("sensor_msgs/msg/Image", "ros2msg", "cdr")
                );
                let img: Image = from_cdr(&m.data).unwrap();
                assert_eq!((img.encoding.as_str(), img.width, img.height, img.data.len()), ("mono8", 656, 494, 656 * 494));
                assert_eq!(img.header.stamp.nanos(), m.log_time);
                images.push(m.log_time);
            }
            ("ros2", "/tf") => {
                let msg: TfMessage = from_cdr(&m.data).unwrap();
                let mut step = Frames::new();
                for t in msg.transforms {
                    let (v, q) = (t.transform.translation, t.transform.rotation);
                    step.insert(t.child_frame_id, (t.header.frame_id, pose([v.x, v.y, v.z], [q.x, q.y, q.z, q.w])));
                }
                tf.push(step);
            }
            _ => {}
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
    (images, tf, rows, head)
}

/// `run --mcap`, both profiles: one image per step at the step's time, time
/// never going back, and the camera the frame tree places (world ->
/// base_link -> links -> camera) where the log has it.
#[test]
fn the_mcap_of_a_run_holds_each_step_and_its_frames() {
    use nalgebra::Isometry3;
    for profile in ["ros2", "json"] {
        let (images, tf, rows, head) = mcap_of_a_run(profile);
        let col = |name: &str| head.iter().position(|h| h == name).unwrap();
        assert_eq!(images.len(), rows.len(), "{profile}: one image per step");
        assert_eq!(tf.len(), rows.len(), "{profile}: one frame tree per step");
        for (k, row) in rows.iter().enumerate() {
            assert_eq!(images[k], (row[col("t_s")] * 1e9).round() as u64);
            let (mut frame, mut w_t_c) = ("camera".to_string(), Isometry3::identity());
            while frame != "world" {
                let (parent, pose) = tf[k][&frame].clone();
                w_t_c = pose * w_t_c;
                frame = parent;
            }
            let p = w_t_c.translation.vector;
            let want = [row[col("cam_x_m")], row[col("cam_y_m")], row[col("cam_z_m")]];
            for i in 0..3 {
                assert!((p[i] - want[i]).abs() < 1e-6, "{profile} step {k}: camera at {p:?}, log {want:?}");
            }
            assert!(tf[k].contains_key("target"));
        }
    }
}
