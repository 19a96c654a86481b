#!/usr/bin/env bash
# results/calibration.md: what calibration errors do to a taught cell.
#
# For each error, alone and together: serve-sim holds Task 1's PUMA 260 at
# the desired view (the ideal camera, so that only the calibration is
# wrong); `teach` takes the view with the calibration the controller
# believes (focal length 2 % long, principal point 5 px off, Z_d 10 %
# long); a fresh serve-sim starts the arm at Task 1's initial view and
# `run --backend hardware --taught` servos it with the arm model the
# controller believes (the camera mount 5 mm and 3 deg from the true one);
# serve-sim's report gives the true final error. The controller never reads
# the scene.
#
#   results/calibration.sh [--bin PATH] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MS_BIN:-target/release/moment-servo}
OUT=target/calibration
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) BIN=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    *) echo "usage: results/calibration.sh [--bin PATH] [--out DIR]" >&2; exit 2 ;;
  esac
done
[ -x "$BIN" ] || { echo "no binary at $BIN: cargo build --release --features hardware" >&2; exit 2; }
rm -rf "$OUT" && mkdir -p "$OUT"
export NODEVICE_SELECT=1

# serve ARGS...: starts serve-sim, sets ARM, CAMERA and PID.
serve() {
  local log="$OUT/serve.$RANDOM.out"
  "$BIN" serve-sim task1 --ideal-camera --duration-s 600 "$@" >"$log" 2>/dev/null &
  PID=$!
  for _ in $(seq 1 600); do
    ARM=$(sed -n 's/^arm //p' "$log"); CAMERA=$(sed -n 's/^camera //p' "$log")
    [ -n "$ARM" ] && [ -n "$CAMERA" ] && return 0
    sleep 0.1
  done
  echo "serve-sim did not start" >&2; exit 1
}
stop() { kill -INT "$PID"; wait "$PID" || true; }

# The true calibration, and the controller's beliefs.
serve --start desired --camera-info "$OUT/true.yaml"; stop
python3 - "$OUT" <<'PY'
import sys, yaml, re
out = sys.argv[1]
text = open(f"{out}/true.yaml").read()
def calib(name, f=1.0, dc=0.0):
    d = yaml.safe_load(text)
    k = d["camera_matrix"]["data"]; p = d["projection_matrix"]["data"]
    k[0] *= f; k[4] *= f; k[2] += dc
    p[0] *= f; p[5] *= f; p[2] += dc
    open(f"{out}/{name}.yaml", "w").write(yaml.safe_dump(d, default_flow_style=None, sort_keys=False))
calib("focal", f=1.02); calib("principal", dc=5.0); calib("both", f=1.02, dc=5.0)
calib("focal10", f=1.10); calib("principal25", dc=25.0)
urdf = open("robots/puma260.urdf").read()
old = '<origin xyz="0 0 0.105" rpy="0 0 0"/>'
assert urdf.count(old) == 1
# 5 mm across the optical axis, 3 deg about the mount's x axis.
open(f"{out}/mount.urdf", "w").write(urdf.replace(old, '<origin xyz="0.003 0.004 0.105" rpy="0.05235987756 0 0"/>'))
# Four times as far: 20 mm, 12 deg.
open(f"{out}/mount4.urdf", "w").write(urdf.replace(old, '<origin xyz="0.012 0.016 0.105" rpy="0.20943951024 0 0"/>'))
PY

# case NAME CALIB DEPTH ROBOT: one row.
ROWS=()
case_() {
  local name=$1 calib=$2 depth=$3 robot=$4 dir="$OUT/$1"
  mkdir -p "$dir"
  serve --start desired
  "$BIN" teach --camera "$CAMERA" --calib "$calib" --depth-m "$depth" --arm "$ARM" --robot puma260 \
    --net scenes/nets/star.json --out "$dir/cell" 2>"$dir/teach.err" >/dev/null
  stop
  serve --report "$dir/report.json"
  local t0=$(date +%s.%N) ok=0
  "$BIN" run --backend hardware --taught "$dir/cell" --robot "$robot" --arm "$ARM" --camera "$CAMERA" \
    --link-timeout-ms 500 --out "$dir/run" >"$dir/run.out" 2>&1 && ok=1
  stop
  python3 - "$dir" "$name" "$ok" >>"$OUT/rows.md" <<'PY'
import json, sys
d, name, ok = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
r = json.load(open(f"{d}/report.json"))
s = json.load(open(f"{d}/run/summary.json")) if ok else {}
outcome = s.get("outcome", "refused")
if outcome != "converged" and s.get("reason"):
    outcome = f"{outcome} ({s['reason'].replace('_', ' ')})"
t, steps = s.get("time_s"), s.get("steps")
fmt = lambda v, f: f.format(v) if isinstance(v, (int, float)) else "-"
print(f"| {name} | {outcome} | {fmt(t, '{:.2f}')} | {fmt(steps, '{}')} | {r['final_pose_error_mm']:.3f} | {r['final_pose_error_deg']:.3f} |")
PY
}
case_ "none" "$OUT/true.yaml" 0.1 puma260
case_ "camera mount 5 mm, 3 deg" "$OUT/true.yaml" 0.1 "$OUT/mount.urdf"
case_ "focal length +2 %" "$OUT/focal.yaml" 0.1 puma260
case_ "principal point +5 px" "$OUT/principal.yaml" 0.1 puma260
case_ "Z_d +10 %" "$OUT/true.yaml" 0.11 puma260
case_ "all together" "$OUT/both.yaml" 0.11 "$OUT/mount.urdf"
# Beyond what a calibration leaves: where the errors start to tell.
case_ "camera mount 20 mm, 12 deg" "$OUT/true.yaml" 0.1 "$OUT/mount4.urdf"
case_ "focal length +10 %" "$OUT/focal10.yaml" 0.1 puma260
case_ "principal point +25 px" "$OUT/principal25.yaml" 0.1 puma260
case_ "Z_d +50 %" "$OUT/true.yaml" 0.15 puma260
case_ "Z_d -30 %" "$OUT/true.yaml" 0.07 puma260
echo "| error (the controller's belief against the truth) | outcome | time (s) | steps | final error (mm) | final error (deg) |"
echo "|---|---|---:|---:|---:|---:|"
cat "$OUT/rows.md"
