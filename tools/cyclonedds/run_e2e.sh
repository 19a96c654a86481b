#!/bin/sh
# End to end through Eclipse Cyclone DDS: serve-sim (RustDDS) publishes on
# /sim/*, tools/cyclonedds/relay.py (Cyclone DDS, Python `cyclonedds`)
# republishes every sample on the node's default topics and relays its
# command back, and the `ros2` servo node (RustDDS) hears nothing but Cyclone.
#
#   tools/cyclonedds/run_e2e.sh [BIN [TAUGHT [SCENE [PYTHON]]]]
#
# or by environment: MS_BIN (moment-servo built with feature ros2),
# MS_TAUGHT (a taught folder), MS_SCENE (serve-sim's scene), MS_CYCLONE_PYTHON
# (a python with `cyclonedds`); also MS_OUT (the run's folder, default a new
# /tmp/ms-cyclone-e2e.XXXXXX), MS_ROBOT (puma260), MS_IMAGE_QOS (reliable or
# sensor-data; default reliable), MS_MAX_TIME_S (the node's bound, 90).
#
# Everything runs in one new network namespace (`unshare -rn`) that holds only
# loopback. In it, net.ipv4.igmp_max_memberships is 0: no socket there can join
# a multicast group, which also stops Cyclone's multicast self-test of a
# loopback interface without the MULTICAST flag (ddsrt_getifaddrs sends one
# TTL-0 datagram to a multicast group unless the join fails) -- so IpExt
# OutMcastPkts, printed at the end, is 0. Cyclone runs with multicast off and
# 127.0.0.1 as its only interface and unicast peer.
#
# Run it from anywhere: the node runs in the repository root (robots/).
# Exit status: 0 when the node converged, the final pose error is < 2 mm and
# no multicast was sent; 1 otherwise.
set -u

here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)

if [ "${1:-}" = "--inner" ]; then
  # ---------------------------------------------------------- in the namespace
  set -u
  ip link set lo up || exit 2
  echo 0 > /proc/sys/net/ipv4/igmp_max_memberships || exit 2
  cd "$root" || exit 2

  # Bounded wait for a process: up to $2 tenths of a second, then SIGKILL.
  reap() {
    n=0
    while kill -0 "$1" 2>/dev/null && [ "$n" -lt "$2" ]; do sleep 0.1; n=$((n + 1)); done
    if kill -0 "$1" 2>/dev/null; then echo "run_e2e: pid $1 still up after $(($2 / 10)) s: SIGKILL" >&2; kill -KILL "$1" 2>/dev/null; fi
    wait "$1" 2>/dev/null
  }

  "$MS_BIN" serve-sim "$MS_SCENE" --ros2 --image-qos "$MS_IMAGE_QOS" \
    --image-topic /sim/image_raw --camera-info-topic /sim/camera_info \
    --joint-states-topic /sim/joint_states --joint-command-topic /sim/joint_velocity \
    --report "$MS_OUT/report.json" --duration-s $((MS_MAX_TIME_S + 60)) \
    > "$MS_OUT/sim.out" 2> "$MS_OUT/sim.err" &
  SIM=$!

  "$MS_CYCLONE_PYTHON" "$here/relay.py" --image-qos "$MS_IMAGE_QOS" --sim-prefix /sim \
    --duration-s $((MS_MAX_TIME_S + 60)) --verbose \
    > "$MS_OUT/relay.out" 2> "$MS_OUT/relay.err" &
  RELAY=$!
  sleep 1

  timeout $((MS_MAX_TIME_S + 30)) "$MS_BIN" ros2 --taught "$MS_TAUGHT" --robot "$MS_ROBOT" \
    --image-qos "$MS_IMAGE_QOS" --image-timeout-ms 1000 --joint-timeout-ms 1000 \
    --startup-timeout-s 20 --max-time-s "$MS_MAX_TIME_S" --out "$MS_OUT/run" \
    > "$MS_OUT/node.out" 2> "$MS_OUT/node.err"
  echo "$?" > "$MS_OUT/node.rc"

  ss -uanp > "$MS_OUT/sockets.txt" 2>&1
  kill -INT "$RELAY" 2>/dev/null; reap "$RELAY" 50
  kill -INT "$SIM" 2>/dev/null; reap "$SIM" 100
  cat /proc/net/netstat > "$MS_OUT/netstat.txt"
  exit 0
fi

# -------------------------------------------------------------- on the host
MS_BIN=${1:-${MS_BIN:-/tmp/ms-ros2-bin}}
MS_TAUGHT=${2:-${MS_TAUGHT:-/tmp/ros2-taught-cell}}
MS_SCENE=${3:-${MS_SCENE:-$root/tests/cells/unmodelled.toml}}
MS_CYCLONE_PYTHON=${4:-${MS_CYCLONE_PYTHON:-python3}}
MS_ROBOT=${MS_ROBOT:-puma260}
MS_IMAGE_QOS=${MS_IMAGE_QOS:-reliable}
MS_MAX_TIME_S=${MS_MAX_TIME_S:-90}
MS_OUT=${MS_OUT:-$(mktemp -d /tmp/ms-cyclone-e2e.XXXXXX)}
mkdir -p "$MS_OUT" || exit 2
MS_OUT=$(cd "$MS_OUT" && pwd)
for f in "$MS_BIN" "$MS_CYCLONE_PYTHON"; do command -v "$f" > /dev/null || { echo "run_e2e: $f: not found" >&2; exit 2; }; done
[ -d "$MS_TAUGHT" ] || { echo "run_e2e: $MS_TAUGHT: no taught folder" >&2; exit 2; }
"$MS_CYCLONE_PYTHON" -c 'import cyclonedds' || { echo "run_e2e: $MS_CYCLONE_PYTHON has no cyclonedds" >&2; exit 2; }

# Cyclone: loopback only, multicast off, peers by unicast on 127.0.0.1 (the
# well-known ports of participant indices 0..20); the interface's multicast
# is declared off too.
CYCLONEDDS_URI='<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1" multicast="false"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
export MS_BIN MS_TAUGHT MS_SCENE MS_CYCLONE_PYTHON MS_ROBOT MS_IMAGE_QOS MS_MAX_TIME_S MS_OUT CYCLONEDDS_URI
unset ROS_DOMAIN_ID

echo "run_e2e: $MS_OUT (image QoS $MS_IMAGE_QOS)"
timeout $((MS_MAX_TIME_S + 120)) unshare -rn sh "$here/run_e2e.sh" --inner
echo "run_e2e: namespace exited $?"

echo "== relay counts (relay.out)"; cat "$MS_OUT/relay.out" 2>/dev/null
"$MS_CYCLONE_PYTHON" - "$MS_OUT/relay.out" <<'PY' 2>/dev/null
import json, sys
r = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
print(f"relay stopped by {r['stopped_by']} after {r['ran_s']} s")
for k, v in r["routes"].items():
    print(f"  {k:12s} {v['from']} -> {v['to']}: taken {v['taken']}, written {v['written']}, invalid {v['invalid']}, "
          f"write errors {v['write_errors']}; matched writers {v['matched_writers_peak']}, readers {v['matched_readers_peak']}")
d = r["discovery"]
inputs = ("rt/camera/image_raw", "rt/camera/camera_info", "rt/joint_states")
print(f"  remote participants {d['remote_participants']}; remote (non-Cyclone) writers of the node's inputs: "
      + str([p for p in d["remote_publications"] if p.split()[0] in inputs]))
PY
echo "== relay.err (discovery)"; cat "$MS_OUT/relay.err" 2>/dev/null
echo "== node.out (exit $(cat "$MS_OUT/node.rc" 2>/dev/null))"; cat "$MS_OUT/node.out" 2>/dev/null
echo "== sim.out"; cat "$MS_OUT/sim.out" 2>/dev/null
echo "== report.json"; cat "$MS_OUT/report.json" 2>/dev/null; echo
mcast=$(awk '/^IpExt:/ { if (!h) { for (i = 1; i <= NF; i++) if ($i == "OutMcastPkts") c = i; h = 1 } else print $c }' "$MS_OUT/netstat.txt" 2>/dev/null)
echo "== namespace IpExt OutMcastPkts: ${mcast:-?}"

ok=1
grep -q "ros2: converged" "$MS_OUT/node.out" 2>/dev/null || { echo "run_e2e: FAIL: the node did not converge"; ok=0; }
err=$(sed -n 's/.*"final_pose_error_mm": *\([0-9.eE+-]*\).*/\1/p' "$MS_OUT/report.json" 2>/dev/null)
awk -v e="${err:-nan}" 'BEGIN { exit !(e + 0 < 2 && e != "nan") }' || { echo "run_e2e: FAIL: final_pose_error_mm ${err:-missing} (want < 2)"; ok=0; }
[ "${mcast:-x}" = 0 ] || { echo "run_e2e: FAIL: OutMcastPkts ${mcast:-missing} (want 0)"; ok=0; }
[ "$ok" = 1 ] && echo "run_e2e: PASS: converged through Cyclone DDS, final_pose_error_mm $err, OutMcastPkts 0"
[ "$ok" = 1 ]
