"""The emulated UR (`moment-servo serve-sim --emulate ur`) against a client
nobody here wrote: SDU's ur_rtde (PyPI `ur-rtde`), its RTDE receive
interface and its dashboard client, on a loopback address.

It checks what the client reads against the simulated arm: `actual_q` is
the joints the emulator started the arm at (printed on its stdout), and
`actual_TCP_pose` is the flange pose of those joints by UR's own DH table
of the UR5e (computed here, independently of the Rust code); `timestamp`
steps by the 2 ms controller cycle at 500 Hz; the robot mode follows the
dashboard's power on and brake release; an unknown variable is refused.
It prints the stream's period as the client sees it (median and 99th
percentile), which it does not assert: that is the host's timing.

Run: MS_BIN=target/debug/moment-servo target/ur-venv/bin/pytest tools/ur-rtde -q -s
"""

import math
import os
import statistics
import subprocess
import time

import pytest

HOST = os.environ.get("MS_UR_HOST", "127.0.0.2")
BIN = os.environ.get("MS_BIN", "target/debug/moment-servo")

# UR's DH table of the UR5e: (a, d, alpha), metres and radians.
UR5E_DH = [
    (0.0, 0.1625, math.pi / 2),
    (-0.425, 0.0, 0.0),
    (-0.3922, 0.0, 0.0),
    (0.0, 0.1333, math.pi / 2),
    (0.0, 0.0997, -math.pi / 2),
    (0.0, 0.0996, 0.0),
]


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def dh_fk(q):
    """prod A_i, A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha): the flange in the base."""
    t = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
    for (a, d, alpha), th in zip(UR5E_DH, q):
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(alpha), math.sin(alpha)
        t = matmul(t, [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return t


def rotation_of_vector(r):
    """Rodrigues: the rotation matrix of UR's axis-angle vector."""
    th = math.sqrt(sum(x * x for x in r))
    if th < 1e-12:
        return [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    k = [x / th for x in r]
    c, s, v = math.cos(th), math.sin(th), 1 - math.cos(th)
    x, y, z = k
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ]


@pytest.fixture(scope="module")
def emulator():
    p = subprocess.Popen(
        [BIN, "serve-sim", "task1", "--robot", "ur5e", "--emulate", "ur", "--bind", HOST, "--duration-s", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = {}
    deadline = time.monotonic() + 60
    while len(lines) < 3 and time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        key, _, rest = line.strip().partition(" ")
        lines[key] = rest
    if "joints" not in lines:
        p.kill()
        raise RuntimeError(f"the emulator did not start: {p.stderr.read()}")
    yield [float(x) for x in lines["joints"].split()]
    p.terminate()
    p.wait(timeout=10)


def test_receive_reads_the_simulated_arm_at_500_hz(emulator):
    import rtde_receive

    r = rtde_receive.RTDEReceiveInterface(HOST, 500.0, ["timestamp", "actual_q", "actual_TCP_pose", "robot_mode"])
    try:
        # Poll for 2 s: each new timestamp with the host time it was seen at.
        seen, t_end = [], time.perf_counter() + 2.0
        while time.perf_counter() < t_end:
            ts = r.getTimestamp()
            if not seen or ts != seen[-1][0]:
                seen.append((ts, time.perf_counter()))
        q, pose, mode = r.getActualQ(), r.getActualTCPPose(), r.getRobotMode()
    finally:
        r.disconnect()
    # The joints: where the emulator put the arm (the simulated arm at rest
    # holds them to ~1e-5 rad under gravity).
    assert len(q) == 6
    assert max(abs(a - b) for a, b in zip(q, emulator)) < 1e-4, (q, emulator)
    # The TCP: the flange by UR's DH table of those joints.
    t = dh_fk(q)
    assert max(abs(pose[i] - t[i][3]) for i in range(3)) < 1e-9, (pose, t)
    rot = rotation_of_vector(pose[3:])
    assert max(abs(rot[i][j] - t[i][j]) for i in range(3) for j in range(3)) < 1e-9
    assert mode == 3, "a booted controller is POWER_OFF (3)"
    # The stream: timestamps on the 2 ms cycle, increasing.
    steps = [b[0] - a[0] for a, b in zip(seen, seen[1:])]
    assert len(steps) > 100
    assert all(s > 0 and abs(s / 0.002 - round(s / 0.002)) < 1e-6 for s in steps), steps[:20]
    one_cycle = [b[1] - a[1] for a, b in zip(seen, seen[1:]) if abs((b[0] - a[0]) - 0.002) < 1e-9]
    ms = sorted(1e3 * x for x in one_cycle)
    print(
        f"\nur_rtde at 500 Hz: {len(seen)} packages in 2 s of polling, {len(ms)} one cycle apart; "
        f"their period as the client sees it: median {statistics.median(ms):.3f} ms, "
        f"99th percentile {ms[int(0.99 * (len(ms) - 1))]:.3f} ms, max {ms[-1]:.3f} ms"
    )


def test_the_dashboard_powers_the_arm_and_rtde_sees_it(emulator):
    import dashboard_client
    import rtde_receive

    d = dashboard_client.DashboardClient(HOST)
    d.connect()
    try:
        assert d.isInRemoteControl()
        d.powerOn()
        d.brakeRelease()
        r = rtde_receive.RTDEReceiveInterface(HOST)  # the default recipe: every variable ur_rtde knows
        try:
            deadline = time.monotonic() + 5
            while r.getRobotMode() != 7 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert r.getRobotMode() == 7, "RUNNING after power on and brake release"
            assert r.getSafetyMode() == 1, "NORMAL"
            assert max(abs(a - b) for a, b in zip(r.getActualQ(), emulator)) < 1e-4
        finally:
            r.disconnect()
        assert "RUNNING" in d.robotmode()
    finally:
        d.disconnect()


def test_an_unknown_variable_is_refused(emulator):
    import rtde_receive

    with pytest.raises(Exception) as e:
        rtde_receive.RTDEReceiveInterface(HOST, 500.0, ["timestamp", "actual_qq"])
    assert "actual_qq" in str(e.value) or "not found" in str(e.value).lower(), str(e.value)
