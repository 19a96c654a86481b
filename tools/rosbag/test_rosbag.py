"""A Task 1 run's rosbag2 folder and MCAP, read by readers nobody here wrote:
rosbags (PyPI; its ROS 2 Humble typestore) opens the folder and decodes
every message, and the values match the run's log.csv; Rerun's MCAP import
(`rerun mcap convert`, from the rerun-sdk wheel) decodes the same messages
into images, transforms, the camera's pinhole and scalars.

MS_RUN names the run's folder: log.csv, rosbag/ (`run --rosbag`) and
run.mcap (`run --mcap`, profile ros2). MS_RERUN names the rerun binary
(default: `rerun` beside this Python). Run with `pytest -s` to see the
counts.
"""

import csv
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

RUN = Path(os.environ.get("MS_RUN", "target/ci/task1"))

# The ROS 2 topics and their types: the table the MCAP check holds the
# MCAP's channels to (tools/mcap_check.py), here held to the rosbag2 folder.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mcap_check import EXPECTED_ROS2 as TYPES  # noqa: E402


def log_rows():
    with open(RUN / "log.csv", newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def stamp_ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def close(a, b, tol=1e-9):
    return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=0, atol=tol)


def test_rosbags_decodes_every_message_and_the_values_match_the_log():
    rows = log_rows()
    times = [round(r["t_s"] * 1e9) for r in rows]
    n_joints = sum(1 for k in rows[0] if k.startswith("qd") and k.endswith("_rad_s"))
    store = get_typestore(Stores.ROS2_HUMBLE)
    decoded = {}
    with AnyReader([RUN / "rosbag"], default_typestore=store) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == TYPES
        for conn, t_ns, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            decoded.setdefault(conn.topic, []).append((t_ns, m))
    assert {k: len(v) for k, v in decoded.items()} == {k: len(rows) for k in TYPES}, "one message per step on each topic"
    for k, r in enumerate(rows):
        t = times[k]
        msg = {topic: v[k] for topic, v in decoded.items()}
        assert all(t_ns == t for t_ns, _ in msg.values()), f"step {k}: log times"
        img = msg["/camera/image_raw"][1]
        assert (img.encoding, img.step, len(img.data)) == ("mono8", img.width, img.width * img.height)
        assert stamp_ns(img.header) == t and img.header.frame_id == "camera"
        ann = msg["/servo/image_annotated"][1]
        assert (ann.encoding, ann.width, ann.height, len(ann.data)) == ("rgb8", img.width, img.height, 3 * img.width * img.height)
        info = msg["/camera/camera_info"][1]
        assert (info.width, info.height) == (img.width, img.height) and info.k[8] == 1.0 and info.k[0] > 0
        js = msg["/joint_states"][1]
        assert len(js.name) == n_joints and stamp_ns(js.header) == t
        assert close(js.position, [r[f"q{j + 1}_rad"] for j in range(n_joints)])
        assert close(js.velocity, [r[f"qd{j + 1}_rad_s"] for j in range(n_joints)])
        assert close(msg["/servo/joint_velocity"][1].data, js.velocity)
        tw = msg["/servo/twist"][1]
        assert tw.header.frame_id == "camera"
        lin, ang = tw.twist.linear, tw.twist.angular
        assert close([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], [r[f"u_{c}"] for c in ("vx", "vy", "vz", "wx", "wy", "wz")])
        feat = msg["/servo/features"][1]
        assert [d.size for d in feat.layout.dim] == [2, 6]
        assert close(feat.data[:6], [r[f"s_{i}"] for i in range(1, 7)])
        assert close(feat.data[6:], [r[f"s_star_{i}"] for i in range(1, 7)])
        assert close(msg["/servo/error"][1].data, [r[f"e_{i}"] for i in range(1, 7)])
        est = msg["/servo/estimate"][1].data
        assert close(np.degrees(est[:2]), [r["beta_est_deg"], r["gamma_est_deg"]], 1e-6) and close(est[2:], [r["z_est_m"], r["a_est"], r["b_est"], r["c_est"]])
        tru = msg["/servo/truth"][1].data
        assert close(np.degrees(tru[:2]), [r["beta_true_deg"], r["gamma_true_deg"]], 1e-6) and close(tru[2:], [r["z_true_m"], r["a_true"], r["b_true"], r["c_true"]])
        # The camera in the world, chained through the frame tree, where the log has it.
        frames = {tf.child_frame_id: tf for tf in msg["/tf"][1].transforms}
        assert "target" in frames and frames["target"].header.frame_id == "world"
        p, frame = np.zeros(3), "camera"
        while frame != "world":
            tf = frames[frame].transform
            q = tf.rotation
            rot = quat_matrix(q.w, q.x, q.y, q.z)
            p = rot @ p + np.array([tf.translation.x, tf.translation.y, tf.translation.z])
            frame = frames[frame].header.frame_id
        assert close(p, [r["cam_x_m"], r["cam_y_m"], r["cam_z_m"]], 1e-6), f"step {k}: camera at {p}"
    print(f"\nrosbags {RUN / 'rosbag'}: {sum(len(v) for v in decoded.values())} messages on {len(decoded)} topics, each decoded; {len(rows)} steps match log.csv")
    for topic in sorted(decoded):
        print(f"  {topic:24} {TYPES[topic]:32} {len(decoded[topic])}")


def quat_matrix(w, x, y, z):
    """The rotation matrix of the unit quaternion w + x i + y j + z k."""
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rerun_bin():
    b = os.environ.get("MS_RERUN") or str(Path(sys.executable).with_name("rerun"))
    if not Path(b).exists() and shutil.which("rerun") is None:
        pytest.fail(f"no rerun binary at {b} (pip install rerun-sdk)")
    return b if Path(b).exists() else "rerun"


def test_rerun_decodes_images_transforms_pinhole_and_scalars(tmp_path):
    rrd = tmp_path / "run.rrd"
    rerun = rerun_bin()
    subprocess.run([rerun, "mcap", "convert", str(RUN / "run.mcap"), "-o", str(rrd)], check=True, capture_output=True, timeout=300)
    out = subprocess.run([rerun, "rrd", "print", "-v", str(rrd)], check=True, capture_output=True, text=True, timeout=300).stdout
    steps = len(log_rows())
    counts = {c: len(re.findall(rf"(?<![A-Za-z]){c}", out)) for c in ("Image:buffer", "DepthImage:buffer", "Transform3D:translation", "Pinhole:image_from_camera", "Scalars:scalars", "McapMessage")}
    print(f"\nrerun rrd print -v {rrd.name}: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    # mono8 /camera/image_raw as a DepthImage, rgb8 /servo/image_annotated as an
    # Image, /tf as transforms, /camera/camera_info as a pinhole, JointState as scalars.
    assert counts["DepthImage:buffer"] >= steps and counts["Image:buffer"] >= steps
    assert counts["Transform3D:translation"] >= steps and counts["Pinhole:image_from_camera"] >= steps
    assert counts["Scalars:scalars"] >= steps
    # The servo's numbers (Float64MultiArray) as scalars per step, to plot.
    for topic in ("/servo/features", "/servo/error", "/servo/joint_velocity"):
        n = out.count(f"{topic}@Scalars:scalars")
        assert n >= steps, f"{topic}: {n} Scalars chunks for {steps} steps"
