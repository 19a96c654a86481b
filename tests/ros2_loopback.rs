//! Task 1 end to end on ROS 2: `serve-sim --ros2` and the servo node, each
//! a DDS participant on loopback only, inside a network namespace of their
//! own (`unshare -rn`, then `ip link set lo up`), so no datagram can leave
//! the machine; the namespace's counters (`/proc/net/netstat` IpExt
//! OutMcastPkts, `/proc/net/snmp` Udp) then show that no multicast datagram
//! was sent. Also the stall: the camera stops mid-run, and the cell reports
//! how long after its last image the command went to zero.
//!
//! Needs `unshare` (util-linux) and `ip` (iproute2), and user namespaces.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_moment-servo"))
}

fn sandbox(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ms-ros2-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `script` (sh) in a new user and network namespace with only `lo` up;
/// returns its stdout, which ends with the namespace's counters.
fn in_namespace(dir: &Path, script: &str) -> String {
    let full =
        format!("set -e; ip link set lo up; cd {}; {script}; echo '== counters'; cat /proc/net/netstat /proc/net/snmp", dir.display());
    let out = Command::new("timeout").args(["300", "unshare", "-rn", "sh", "-c", &full]).output().expect("unshare (util-linux) runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "namespace script failed ({}):\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    stdout
}

/// The value of `field` on the `prefix` lines of /proc/net/netstat or snmp
/// (a header line of names, then a line of values).
fn counter(text: &str, prefix: &str, field: &str) -> u64 {
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with(prefix)).collect();
    let names: Vec<&str> = lines[0].split_whitespace().collect();
    let values: Vec<&str> = lines[1].split_whitespace().collect();
    let k = names.iter().position(|n| *n == field).unwrap_or_else(|| panic!("{prefix} has no {field}"));
    values[k].parse().unwrap()
}

/// The number after `key` in `line` (e.g. "frames received 123,").
fn number_after(text: &str, key: &str) -> f64 {
    let at = text.find(key).unwrap_or_else(|| panic!("no `{key}` in\n{text}")) + key.len();
    let rest = text[at..].trim_start();
    let end = rest.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(rest.len());
    rest[..end].parse().unwrap_or_else(|_| panic!("no number after `{key}` in\n{text}"))
}

/// The number before `key` in `text` (e.g. "318 commands received").
fn number_before(text: &str, key: &str) -> f64 {
    let at = text.find(key).unwrap_or_else(|| panic!("no `{key}` in\n{text}"));
    let head = text[..at].trim_end();
    let start = head.rfind(|c: char| !(c.is_ascii_digit() || c == '.')).map_or(0, |k| k + 1);
    head[start..].parse().unwrap_or_else(|_| panic!("no number before `{key}` in\n{text}"))
}

const COMMON: &str = "--ideal-camera --image-qos reliable";

#[test]
fn task1_through_the_node_and_serve_sim_on_loopback_sends_no_multicast() {
    let dir = sandbox("task1");
    let b = bin();
    let b = b.display();
    let script = format!(
        "{b} serve-sim task1 --ros2 {COMMON} --duration-s 200 > sim.out 2> sim.err & SIM=$!; \
         {b} ros2 task1 --method nn {COMMON} --image-timeout-ms 1000 --joint-timeout-ms 1000 --max-time-s 90 --out run --rosbag run/rosbag > node.out 2> node.err || true; \
         kill -INT $SIM; wait $SIM || true; cat node.out sim.out"
    );
    let out = in_namespace(&dir, &script);
    println!("{out}");
    let node: String = out.lines().filter(|l| l.starts_with("ros2:")).collect::<Vec<_>>().join("\n");
    let err = std::fs::read_to_string(dir.join("node.err")).unwrap_or_default();
    assert!(node.contains("ros2: converged"), "the node did not converge:\n{node}\n{err}");
    let sim_err = std::fs::read_to_string(dir.join("sim.err")).unwrap_or_default();
    support::assert_user_text("ros2", &format!("{node}\n{err}"));
    support::assert_user_text("serve-sim --ros2", &sim_err);
    let mm = number_after(&node, "final pose error");
    assert!(mm < 5.0, "final pose error {mm} mm");
    let frames = number_after(&node, "frames received");
    let commands = number_after(&node, "commands sent");
    assert!(frames >= 20.0 && commands >= 20.0, "{frames} frames, {commands} commands");
    let sim_cmds = number_before(&out, "commands received");
    assert!(sim_cmds >= commands, "the cell took {sim_cmds} commands of {commands} sent");
    assert!(out.contains("held at the end: zero velocity"), "the cell was left moving:\n{out}");
    let mcast = counter(&out, "IpExt:", "OutMcastPkts");
    let udp_out = counter(&out, "Udp:", "OutDatagrams");
    println!("multicast datagrams sent: {mcast} (OutMcastPkts; UDP datagrams sent: {udp_out}, all on lo)");
    assert_eq!(mcast, 0, "a multicast datagram left a participant");
    assert!(udp_out > 0, "no UDP at all: the counters are not the namespace's");
    // The node's rosbag2 folder: its metadata, and (with MS_ROSBAGS_PYTEST, a
    // pytest beside the rosbags package) every message decoded by rosbags
    // against the node's log.csv. The bag's CDR is the serializer's output
    // for the values the node publishes, the same crate (cdr-encoding) and
    // types RustDDS puts on the wire.
    let meta = std::fs::read_to_string(dir.join("run/rosbag/metadata.yaml")).unwrap();
    assert!(meta.contains("name: /servo/joint_velocity"), "{meta}");
    if let Some(pytest) = std::env::var_os("MS_ROSBAGS_PYTEST") {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let r = Command::new(pytest)
            .args(["tools/rosbag", "-q", "-s", "-p", "no:cacheprovider", "-k", "rosbags"])
            .env("MS_RUN", dir.join("run"))
            .current_dir(root)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&r.stdout);
        println!("rosbags on the node's bag:\n{text}");
        assert!(r.status.success(), "rosbags on the node's bag:\n{text}{}", String::from_utf8_lossy(&r.stderr));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stalled_image_stream_zeroes_the_command_within_the_image_timeout() {
    let dir = sandbox("stall");
    let b = bin();
    let b = b.display();
    let timeout_ms = 300.0;
    let script = format!(
        "{b} serve-sim task1 --ros2 {COMMON} --duration-s 60 --camera-stops-after-s 4 > sim.out 2> sim.err & SIM=$!; \
         {b} ros2 task1 --method nn {COMMON} --image-timeout-ms {timeout_ms} --joint-timeout-ms 1000 --out run > node.out 2> node.err || true; \
         sleep 1; kill -INT $SIM; wait $SIM || true; cat node.out sim.out"
    );
    let out = in_namespace(&dir, &script);
    println!("{out}");
    assert!(out.contains("timed out after 300 ms waiting for an image"), "the node did not stop on the stall:\n{out}");
    let zero_ms = number_after(&out, "zero velocity received");
    println!("stall: zero velocity {zero_ms:.1} ms after the last image (image timeout {timeout_ms} ms)");
    // At most the image timeout, plus the step in progress and a period of
    // the cell, plus scheduling (the watchdog zeroes sooner, once the last
    // command's 2 to 4 periods of validity are over).
    assert!(zero_ms <= timeout_ms + 500.0, "zero velocity {zero_ms} ms after the last image");
    assert_eq!(counter(&out, "IpExt:", "OutMcastPkts"), 0);
    assert!(out.contains("held at the end: zero velocity"), "the cell was left moving:\n{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ctrl_c_stops_the_node_with_zero_velocity() {
    let dir = sandbox("sigint");
    let b = bin();
    let b = b.display();
    let script = format!(
        "{b} serve-sim task1 --ros2 {COMMON} --duration-s 60 > sim.out 2> sim.err & SIM=$!; \
         {b} ros2 task1 --method nn {COMMON} --image-timeout-ms 1000 --joint-timeout-ms 1000 --out run > node.out 2> node.err & NODE=$!; \
         sleep 4; kill -INT $NODE; wait $NODE || true; kill -INT $SIM; wait $SIM || true; cat node.out node.err sim.out"
    );
    let out = in_namespace(&dir, &script);
    println!("{out}");
    assert!(out.contains("stopped by Ctrl-C; zero velocity sent"), "{out}");
    assert!(out.contains("held at the end: zero velocity"), "the cell was left moving:\n{out}");
    assert!(number_after(&out, "zero commands") >= 1.0, "{out}");
    assert!(number_after(&out, "commands sent") >= 1.0, "the node never moved before the stop:\n{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A cell taught, then servoed over ROS 2 from the taught folder alone
/// (`ros2 --taught`): tests/cells/unmodelled.toml (a generated outline off
/// the origin, a camera mount the controller's URDF does not know) taught
/// at its desired view on ROS 2 (`teach --camera ros2:///camera/image_raw
/// --arm ros2:///joint_states`: the images, the CameraInfo for the
/// calibration, the joint states), its network learnt on a coarse grid, and
/// refused while the arm moves (taught again while the node servos); then `serve-sim --ros2` from the initial view, whose report gives
/// the camera's true end. With MS_CYCLONE_PYTHON (a Python with PyPI's
/// `cyclonedds`), again with every input the node hears published by
/// Cyclone DDS and its command read by it.
#[test]
fn a_taught_cell_servoed_over_ros2_ends_at_the_desired_view() {
    let dir = sandbox("taught");
    let b = bin();
    let b = b.display();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = root.join("tests/cells/unmodelled.toml");
    let scene = scene.display();
    let script = format!(
        "{b} serve-sim {scene} --ros2 --start desired --image-qos reliable --duration-s 300 > t.out 2> t.err & T=$!; \
         {b} teach --camera ros2:///camera/image_raw --arm ros2:///joint_states --robot puma260 --depth-m 0.1 \
           --range-deg 40 --step-deg 5 --max-epochs 150 --time-limit-s 120 --out cell > teach.out 2> teach.err; \
         kill -INT $T; wait $T || true; \
         {b} serve-sim {scene} --ros2 --image-qos reliable --report report.json --duration-s 200 > sim.out 2> sim.err & SIM=$!; \
         {b} ros2 --taught cell --robot puma260 --image-qos reliable --image-timeout-ms 1000 --joint-timeout-ms 1000 --max-time-s 90 --out run > node.out 2> node.err & NODE=$!; \
         sleep 4; {b} teach --camera ros2:///camera/image_raw --arm ros2:///joint_states --robot puma260 --depth-m 0.1 --no-learn --out moving > moving.out 2> moving.err || true; \
         wait $NODE || true; \
         kill -INT $SIM; wait $SIM || true; cat teach.err node.out node.err sim.out; echo '== moving'; cat moving.err"
    );
    let out = in_namespace(&dir, &script);
    println!("{out}");
    let node: String = out.lines().filter(|l| l.starts_with("ros2:")).collect::<Vec<_>>().join("\n");
    assert!(node.contains("ros2: converged") && node.contains("no truth"), "the node did not converge:\n{out}");
    assert!(out.contains("no truth: the object's pose is not known"), "{out}");
    assert!(out.contains("taught: ") && out.contains("learn: "), "teach did not finish:\n{out}");
    // teach while the node servos: the arm moved between its readings.
    let moving = std::fs::read_to_string(dir.join("moving.err")).unwrap_or_default();
    support::assert_user_text("teach", &moving);
    assert!(moving.contains("the arm moved while the frames were taken") && moving.lines().count() == 1, "{moving}");
    assert!(!dir.join("moving/manifest.json").exists());
    let poly = std::fs::read_to_string(dir.join("cell/outline.poly")).unwrap();
    assert!(poly.contains("calibration its CameraInfo"), "{poly}");
    let info = std::fs::read_to_string(dir.join("cell/camera_info.yaml")).unwrap();
    assert!(info.contains("image_width: 656") && info.contains("1081.08"), "{info}");
    support::assert_user_text("ros2 --taught", &std::fs::read_to_string(dir.join("node.err")).unwrap_or_default());
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let (mm, deg) = (r["final_pose_error_mm"].as_f64().unwrap(), r["final_pose_error_deg"].as_f64().unwrap());
    println!("ros2 --taught: serve-sim's report: the camera {mm:.3} mm and {deg:.3} deg from the desired view");
    assert!(mm < 2.0 && deg < 1.0, "{r}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap()).unwrap();
    assert!(summary["final_pose_error_mm"].is_null() && summary["taught"]["robot"] == "puma260", "{summary}");
    let mcast = counter(&out, "IpExt:", "OutMcastPkts");
    assert_eq!(mcast, 0, "a multicast datagram left a participant");
    // The same cell with the camera and the velocity controller on the far
    // side of an Eclipse Cyclone DDS participant (PyPI `cyclonedds`, the
    // DDS under rmw_cyclonedds_cpp): tools/cyclonedds/relay.py republishes
    // serve-sim's topics on the node's, and the node's command back, in a
    // namespace of its own (tools/cyclonedds/run_e2e.sh).
    match std::env::var_os("MS_CYCLONE_PYTHON") {
        Some(py) => {
            let r = Command::new("sh")
                .arg(root.join("tools/cyclonedds/run_e2e.sh"))
                .env("MS_BIN", bin())
                .env("MS_TAUGHT", dir.join("cell"))
                .env("MS_SCENE", root.join("tests/cells/unmodelled.toml"))
                .env("MS_CYCLONE_PYTHON", py)
                .env("MS_OUT", dir.join("cyclone"))
                .current_dir(root)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&r.stdout);
            println!("through Cyclone DDS:\n{text}");
            assert!(r.status.success(), "through Cyclone DDS:\n{text}{}", String::from_utf8_lossy(&r.stderr));
            assert!(text.contains("run_e2e: PASS"), "{text}");
        }
        None if std::env::var_os("MS_REQUIRE_CYCLONE").is_some() => panic!("MS_REQUIRE_CYCLONE is set and MS_CYCLONE_PYTHON is not"),
        None => println!("not through Cyclone DDS: MS_CYCLONE_PYTHON names no Python with `cyclonedds`"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
