#!/usr/bin/env python3
"""A Cyclone DDS relay between `serve-sim --ros2` and the `ros2` servo node.

Every sample the servo node hears is published by an Eclipse Cyclone DDS
writer, and its command is read by a Cyclone DDS reader:

    serve-sim (RustDDS)          relay (Cyclone DDS)             ros2 node (RustDDS)
    /sim/image_raw        --->   reader -> writer  --->   /camera/image_raw
    /sim/camera_info      --->   reader -> writer  --->   /camera/camera_info
    /sim/joint_states     --->   reader -> writer  --->   /joint_states
    /sim/joint_velocity   <---   writer <- reader  <---   /forward_velocity_controller/commands

The ROS 2 messages are defined here with `cyclonedds.idl` as the .msg files
define them, under the DDS type names rmw uses (`pkg::msg::dds_::T_`), on
the DDS topics rmw uses (`rt/` + the ROS name without its leading slash).
Each sample is deserialized and serialized again (plain CDR, XCDR1, which
Cyclone uses for final types): what the node reads is Cyclone's own encoding.

Cyclone is configured by CYCLONEDDS_URI (run_e2e.sh sets loopback only,
multicast off, unicast peer 127.0.0.1); the relay refuses to start under a
configuration that does not turn multicast off.

At exit (SIGINT, SIGTERM or --duration-s) it prints one JSON line on stdout:
per route, the samples taken and written, plus the matched remote endpoints.
"""

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._machinery import BytesMachine
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

# ---------------------------------------------------------------- messages


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    # sequence<uint8>, as the .msg says (and as the XTypes type object says).
    # Its (de)serializer is swapped below for one that moves the pixels as one
    # `bytes` buffer: the same CDR (a uint32 length, then the octets), but
    # ~1 ms a 656x494 mono16 frame instead of ~37 ms as a list of ints.
    data: sequence[uint8] = field(default_factory=bytes)


def _pixels_as_bytes(msg_type, member):
    """Serialize `member` (a sequence<uint8>) of `msg_type` from and to bytes."""
    msg_type.__idl__.populate()
    for m in (msg_type.__idl__.v1_machine, msg_type.__idl__.v2_machine):
        m.members_machines[member] = BytesMachine()


_pixels_as_bytes(Image, "data")


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    r: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    p: array[float64, 12] = field(default_factory=lambda: [0.0] * 12)
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = field(default_factory=RegionOfInterest)


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


# ---------------------------------------------------------------- QoS


def reliable_qos():
    """rmw_qos_profile_default: reliable, volatile, keep last 10."""
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
    )


def sensor_data_qos():
    """rmw_qos_profile_sensor_data: best effort, volatile, keep last 5."""
    return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5))


def qos_brief(qos):
    """Reliability, durability and history of a discovered endpoint, in short."""
    out = []
    for scope in ("Reliability", "Durability", "History"):
        try:
            out.append(repr(qos[getattr(Policy, scope)]))
        except Exception:
            out.append(f"{scope}=?")
    return " ".join(out)


def dds_topic(ros_name):
    """The DDS topic of a ROS 2 topic: `/a/b` -> `rt/a/b`."""
    return "rt/" + ros_name.lstrip("/")


# ---------------------------------------------------------------- relay


class Route:
    def __init__(self, dp, label, msg_type, src, dst, qos):
        self.label, self.src, self.dst = label, src, dst
        self.reader = DataReader(dp, Topic(dp, dds_topic(src), msg_type, qos=qos), qos=qos)
        self.writer = DataWriter(dp, Topic(dp, dds_topic(dst), msg_type, qos=qos), qos=qos)
        self.cond = ReadCondition(self.reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self.taken = self.written = self.invalid = self.errors = 0
        self.first_s = self.last_s = None
        self.peak_writers = self.peak_readers = 0

    def poll_matches(self):
        """The most remote writers (of src) and readers (of dst) matched at once."""
        self.peak_writers = max(self.peak_writers, len(self.reader.get_matched_publications()))
        self.peak_readers = max(self.peak_readers, len(self.writer.get_matched_subscriptions()))

    def pump(self, t0):
        n = 0
        for s in self.reader.take(N=64):
            if isinstance(s, InvalidSample):
                self.invalid += 1
                continue
            self.taken += 1
            try:
                self.writer.write(s)
                self.written += 1
            except Exception as e:  # a full reliable history past max_blocking_time
                self.errors += 1
                if self.errors <= 3:
                    print(f"relay: writing {self.dst}: {e}", file=sys.stderr)
            now = time.monotonic() - t0
            self.first_s = now if self.first_s is None else self.first_s
            self.last_s = now
            n += 1
        return n

    def report(self):
        return {
            "from": self.src,
            "to": self.dst,
            "taken": self.taken,
            "written": self.written,
            "invalid": self.invalid,
            "write_errors": self.errors,
            "first_s": None if self.first_s is None else round(self.first_s, 3),
            "last_s": None if self.last_s is None else round(self.last_s, 3),
            # peak over the run, polled every 0.5 s: the writers of `from`
            # this relay's reader matched, the readers of `to` its writer matched
            "matched_writers_peak": self.peak_writers,
            "matched_readers_peak": self.peak_readers,
        }


class Discovery:
    """What Cyclone discovered: remote participants and endpoints (builtin topics)."""

    def __init__(self, dp, verbose):
        self.dp, self.verbose = dp, verbose
        self.own = dp.guid
        self.participants = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
        self.pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)
        self.subs = BuiltinDataReader(dp, BuiltinTopicDcpsSubscription)
        self.seen_participants, self.seen_pubs, self.seen_subs = {}, {}, {}

    def poll(self, t0):
        for p in self.participants.take(N=64):
            if isinstance(p, InvalidSample) or p.key == self.own or p.key in self.seen_participants:
                continue
            self.seen_participants[p.key] = round(time.monotonic() - t0, 3)
            if self.verbose:
                print(f"relay: +{self.seen_participants[p.key]:.3f}s participant {p.key}", file=sys.stderr)
        for kind, rd, seen in (("publication", self.pubs, self.seen_pubs), ("subscription", self.subs, self.seen_subs)):
            for e in rd.take(N=256):
                if isinstance(e, InvalidSample) or e.participant_key == self.own or e.key in seen:
                    continue
                seen[e.key] = (e.topic_name, e.type_name)
                if self.verbose:
                    print(f"relay: +{time.monotonic() - t0:.3f}s remote {kind} {e.topic_name} [{e.type_name}] {qos_brief(e.qos)}", file=sys.stderr)

    def report(self):
        return {
            "remote_participants": len(self.seen_participants),
            "remote_publications": sorted(f"{t} [{ty}]" for t, ty in self.seen_pubs.values()),
            "remote_subscriptions": sorted(f"{t} [{ty}]" for t, ty in self.seen_subs.values()),
        }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    ap.add_argument("--image-qos", choices=("reliable", "sensor-data"), default="sensor-data")
    ap.add_argument("--sim-prefix", default="/sim", help="the namespace serve-sim publishes in (default /sim)")
    ap.add_argument("--sim-image-topic", default=None, help="default: PREFIX/image_raw")
    ap.add_argument("--sim-camera-info-topic", default=None, help="default: PREFIX/camera_info")
    ap.add_argument("--sim-joint-states-topic", default=None, help="default: PREFIX/joint_states")
    ap.add_argument("--sim-joint-command-topic", default=None, help="default: PREFIX/joint_velocity")
    ap.add_argument("--image-topic", default="/camera/image_raw")
    ap.add_argument("--camera-info-topic", default="/camera/camera_info")
    ap.add_argument("--joint-states-topic", default="/joint_states")
    ap.add_argument("--joint-command-topic", default="/forward_velocity_controller/commands")
    ap.add_argument("--duration-s", type=float, default=600.0, help="stop after this long (default 600 s)")
    ap.add_argument("--verbose", action="store_true", help="log discovered participants and endpoints on stderr")
    a = ap.parse_args()

    uri = os.environ.get("CYCLONEDDS_URI", "")
    if "<AllowMulticast>false</AllowMulticast>" not in uri.replace(" ", ""):
        sys.exit("relay: CYCLONEDDS_URI must turn multicast off (<AllowMulticast>false</AllowMulticast>); Cyclone's default uses it (see run_e2e.sh)")

    p = a.sim_prefix.rstrip("/")
    sim = {
        "image": a.sim_image_topic or f"{p}/image_raw",
        "info": a.sim_camera_info_topic or f"{p}/camera_info",
        "joints": a.sim_joint_states_topic or f"{p}/joint_states",
        "cmd": a.sim_joint_command_topic or f"{p}/joint_velocity",
    }
    image_qos = reliable_qos() if a.image_qos == "reliable" else sensor_data_qos()

    dp = DomainParticipant(a.domain_id)
    routes = [
        Route(dp, "image", Image, sim["image"], a.image_topic, image_qos),
        Route(dp, "camera_info", CameraInfo, sim["info"], a.camera_info_topic, reliable_qos()),
        Route(dp, "joint_states", JointState, sim["joints"], a.joint_states_topic, reliable_qos()),
        Route(dp, "command", Float64MultiArray, a.joint_command_topic, sim["cmd"], reliable_qos()),
    ]
    disc = Discovery(dp, a.verbose)
    ws = WaitSet(dp)
    for r in routes:
        ws.attach(r.cond)

    stop = {"why": None}

    def on_signal(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    t0 = time.monotonic()
    deadline = t0 + a.duration_s
    print(f"relay: Cyclone DDS on domain {a.domain_id}, image QoS {a.image_qos}; "
          + ", ".join(f"{r.src} -> {r.dst}" for r in routes), file=sys.stderr, flush=True)
    next_disc = t0
    while stop["why"] is None:  # bounded: --duration-s
        now = time.monotonic()
        if now >= deadline:
            stop["why"] = "duration"
            break
        ws.wait(duration(milliseconds=min(100, max(1, int((deadline - now) * 1000)))))
        for r in routes:
            r.pump(t0)
        if now >= next_disc:
            disc.poll(t0)
            for r in routes:
                r.poll_matches()
            next_disc = now + 0.5
    disc.poll(t0)
    for r in routes:
        r.poll_matches()

    out = {"relay": "cyclonedds", "stopped_by": stop["why"], "ran_s": round(time.monotonic() - t0, 3)}
    out["routes"] = {r.label: r.report() for r in routes}
    out["discovery"] = disc.report()
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
