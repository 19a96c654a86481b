#!/usr/bin/env python3
"""Reads back the MCAP of a `moment-servo run --mcap` with Python's `mcap`
package (pip install mcap; for the ROS 2 profile also rosbags, whose
typestore decodes the CDR) and checks it against the run's log.csv.

usage: mcap_check.py RUN.mcap LOG.csv

The file's profile says which form it is: `ros2` (the default of
`--mcap-profile`: ROS 2 messages, CDR under ros2msg schemas) or none (JSON
under Foxglove's JSON schemas). Checks: the channels, their schemas and
encodings; one mono8 image per step (the rows of log.csv) of width x height
bytes, its log time and stamp the step's t; log times non-decreasing in file
order; the frame tree from world to the camera. Prints what it found; exits
1 on the first failure.
"""

import base64
import csv
import json
import sys

from mcap.reader import make_reader

EXPECTED_ROS2 = {
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/servo/image_annotated": "sensor_msgs/msg/Image",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/servo/joint_velocity": "std_msgs/msg/Float64MultiArray",
    "/servo/twist": "geometry_msgs/msg/TwistStamped",
    "/servo/features": "std_msgs/msg/Float64MultiArray",
    "/servo/error": "std_msgs/msg/Float64MultiArray",
    "/servo/estimate": "std_msgs/msg/Float64MultiArray",
    "/servo/truth": "std_msgs/msg/Float64MultiArray",
}

EXPECTED = {
    "/camera/image": "foxglove.RawImage",
    "/camera/calibration": "foxglove.CameraCalibration",
    "/camera/annotations": "foxglove.ImageAnnotations",
    "/tf": "foxglove.FrameTransform",
    "/joint_states": "moment_servo.JointState",
    "/servo/features": "moment_servo.Features",
    "/servo/error": "moment_servo.FeatureError",
    "/servo/twist": "moment_servo.Twist",
    "/servo/estimate": "moment_servo.Estimate",
    "/servo/truth": "moment_servo.Estimate",
}


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def check_steps(images, times, children):
    """One image per step, logged and stamped at the step's t (stamps in
    ns), not all black; the frame tree from the camera up to the world,
    with the target in it. Returns the camera's chain of frames."""
    if len(images) != len(times):
        fail(f"{len(images)} images for {len(times)} steps")
    for (log_time, stamp, _), t in zip(images, times):
        if abs(log_time - t * 1e9) > 1.0 or stamp != log_time:
            fail(f"image at {log_time} ns for the step at {t} s (stamp {stamp})")
    if not any(peak > 0 for _, _, peak in images):
        fail("every image is black")
    frame, chain = "camera", ["camera"]
    while frame in children:
        frame = children[frame]
        chain.append(frame)
    if chain[-1] != "world" or "target" not in children:
        fail(f"frame tree: camera -> {' -> '.join(chain[1:])}; target {'in' if 'target' in children else 'missing'}")
    return chain


def report(counts, expected, topic_width, type_width, images, times, chain):
    """The messages per topic, the images and the frame tree, as read."""
    for topic in sorted(counts):
        print(f"  {topic:{topic_width}} {expected[topic]:{type_width}} {counts[topic]}")
    print(f"  {len(images)} images for {len(times)} steps, log times non-decreasing, t = {times[0]:.2f}..{times[-1]:.2f} s")
    print(f"  frames: {' -> '.join(chain)}; world -> target")


def main(mcap_path, log_path):
    with open(log_path, newline="") as f:
        times = [float(r["t_s"]) for r in csv.DictReader(f)]
    counts = {}
    images = []
    last = -1
    children = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        if reader.get_header().profile == "ros2":
            return check_ros2(reader, mcap_path, times)
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        if channels != EXPECTED:
            fail(f"channels {channels}")
        for c in summary.channels.values():
            if c.message_encoding != "json" or summary.schemas[c.schema_id].encoding != "jsonschema":
                fail(f"{c.topic}: encoding {c.message_encoding} / {summary.schemas[c.schema_id].encoding}")
        # File order (not sorted by time): the order a viewer streams.
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if message.log_time < last:
                fail(f"log time {message.log_time} after {last} on {channel.topic}")
            last = message.log_time
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/camera/image":
                m = json.loads(message.data)
                data = base64.b64decode(m["data"])
                if m["encoding"] != "mono8" or len(data) != m["width"] * m["height"] or m["step"] != m["width"]:
                    fail(f"image {m['width']}x{m['height']} {m['encoding']} with {len(data)} bytes")
                stamp = m["timestamp"]
                images.append((message.log_time, stamp["sec"] * 10**9 + stamp["nsec"], max(data)))
            elif channel.topic == "/tf" and len(children) < 64:
                m = json.loads(message.data)
                children[m["child_frame_id"]] = m["parent_frame_id"]
    chain = check_steps(images, times, children)
    print(f"{mcap_path}: {len(channels)} channels, {sum(counts.values())} messages")
    report(counts, EXPECTED, 22, 28, images, times, chain)

def check_ros2(reader, mcap_path, times):
    """The ROS 2 profile: schemas `ros2msg`, messages `cdr`, each decoded by
    rosbags' ROS 2 Humble typestore."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    summary = reader.get_summary()
    channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    if channels != EXPECTED_ROS2:
        fail(f"channels {channels}")
    for c in summary.channels.values():
        if c.message_encoding != "cdr" or summary.schemas[c.schema_id].encoding != "ros2msg":
            fail(f"{c.topic}: encoding {c.message_encoding} / {summary.schemas[c.schema_id].encoding}")
    counts, images, children, last = {}, [], {}, -1
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        if message.log_time < last:
            fail(f"log time {message.log_time} after {last} on {channel.topic}")
        last = message.log_time
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        m = store.deserialize_cdr(message.data, schema.name)
        if channel.topic == "/camera/image_raw":
            if m.encoding != "mono8" or len(m.data) != m.width * m.height or m.step != m.width:
                fail(f"image {m.width}x{m.height} {m.encoding} with {len(m.data)} bytes")
            stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            images.append((message.log_time, stamp, int(m.data.max())))
        elif channel.topic == "/tf" and not children:
            children = {t.child_frame_id: t.header.frame_id for t in m.transforms}
    chain = check_steps(images, times, children)
    print(f"{mcap_path}: profile ros2, {len(channels)} channels, {sum(counts.values())} messages, each decoded from CDR")
    report(counts, EXPECTED_ROS2, 24, 32, images, times, chain)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__)
        sys.exit(2)
    main(sys.argv[1], sys.argv[2])
