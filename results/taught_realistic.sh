#!/usr/bin/env bash
# The realistic camera: s* taught from frames against s* imaged from the
# model (results/taught.md, "The realistic camera").
#
# For generated outlines (`learn --generate SEED`) and their networks: a
# Task 1 scene with the outline through the realistic camera (the JAI
# model) and a milder initial view (0.6 of the desired area, turned 20 deg
# or more about the optical axis, the first turn the arm reaches); `run SCENE` servos with the model's s*
# (m_x* = m_y* = 0 and the rest imaged from the outline), and a taught
# cell (`teach --net` at `serve-sim --start desired`, then `run --backend
# hardware --taught`) with the s* measured on the camera's frames. The
# final errors: the run's own for the model, serve-sim's report for the
# taught cell.
#
#   results/taught_realistic.sh [--bin PATH] [--out DIR] [SEED...]
#
# MS_SHAPES_DIR (as regenerate.sh's shapes section keeps them): the
# outlines and networks shape_SEED.poly, shape_SEED.json are taken from
# there when present, else made (learn's default recipe, minutes each).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MS_BIN:-target/release/moment-servo}
OUT=target/taught_realistic
seeds=()
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) BIN=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    *) seeds+=("$1"); shift ;;
  esac
done
[ ${#seeds[@]} -gt 0 ] || seeds=(2 4 6 8)
[ -x "$BIN" ] || { echo "no binary at $BIN: cargo build --release --features hardware" >&2; exit 2; }
rm -rf "$OUT" && mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export NODEVICE_SELECT=1

serve() { # ARGS...: serve-sim, sets ARM, CAMERA, PID
  local log="$OUT/serve.$RANDOM.out"
  "$BIN" serve-sim "$@" --duration-s 600 >"$log" 2>/dev/null &
  PID=$!
  for _ in $(seq 1 600); do
    ARM=$(sed -n 's/^arm //p' "$log"); CAMERA=$(sed -n 's/^camera //p' "$log")
    [ -n "$ARM" ] && [ -n "$CAMERA" ] && return 0
    sleep 0.1
  done
  echo "serve-sim did not start" >&2; exit 1
}
stop() { kill -INT "$PID"; wait "$PID" || true; }

echo "| seed | network's reading at the desired view, through the camera (deg) | model's s*: final error | taught s*: final error |"
echo "|---:|---|---|---|"
for S in "${seeds[@]}"; do
  d=$OUT/s$S
  mkdir -p "$d"
  if [ -n "${MS_SHAPES_DIR:-}" ] && [ -f "$MS_SHAPES_DIR/shape_$S.json" ] && [ -f "$MS_SHAPES_DIR/shape_$S.poly" ]; then
    cp "$MS_SHAPES_DIR/shape_$S.poly" "$MS_SHAPES_DIR/shape_$S.json" "$d/"
  else
    "$BIN" learn --generate "$S" --out "$d/shape_$S.poly" >/dev/null 2>&1
    "$BIN" learn --target "$d/shape_$S.poly" --force --out "$d/shape_$S.json" >/dev/null 2>"$d/learn.err"
  fi
  # The scene: Task 1's arm and desired view, the outline through the JAI
  # model, an initial view at 0.6 of the desired area.
  for turn in -20 20 -40 40 -60 60; do
  python3 - "$d" "$S" "$turn" <<'PY'
import sys
d, s, turn = sys.argv[1], sys.argv[2], float(sys.argv[3])
p = [tuple(map(float, l.split()[:2])) for l in open(f"{d}/shape_{s}.poly") if l.strip() and not l.startswith("#")]
n = len(p)
area = abs(sum(p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1] for i in range(n)) / 2)
f = 1081.081081081081
a_px2 = 0.6 * area / 0.01 * f * f
# The image's orientation at the desired view (the card face down, rpy 180
# about x: the image's y is the outline's -y), and the initial view's
# `turn` from it about the optical axis, in (-90, 90].
import math
cx = sum((p[i][0] + p[(i + 1) % n][0]) * (p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1]) for i in range(n))
cy = sum((p[i][1] + p[(i + 1) % n][1]) * (p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1]) for i in range(n))
sa = sum(p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1] for i in range(n)) / 2
cx, cy = cx / (6 * sa), cy / (6 * sa)
q = [(x - cx, y - cy) for x, y in p]
m20 = m02 = m11 = 0.0
for i in range(n):
    (x0, y0), (x1, y1) = q[i], q[(i + 1) % n]
    c = x0 * y1 - x1 * y0
    m20 += c * (x0 * x0 + x0 * x1 + x1 * x1) / 12
    m02 += c * (y0 * y0 + y0 * y1 + y1 * y1) / 12
    m11 += c * (x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) / 24
alpha_d = -math.degrees(0.5 * math.atan2(2 * m11, m20 - m02))
alpha_i = (alpha_d + turn + 90.0) % 180.0 - 90.0
scene = f"""name = "shape{s}"
[target]
shape = "shape_{s}.poly"
xyz_m = [0.0, 0.0, 0.002]
rpy_deg = [180.0, 0.0, 0.0]
[camera]
model = "jai"
[robot]
urdf = "ROBOT"
camera_link = "camera"
base_xyz_m = [0.2475, 0.2475, 0.0]
base_rpy_deg = [0.0, 0.0, -135.0]
[desired]
depth_m = 0.1
q_seed_deg = [-21.3, 25.0, -160.7, -180.0, 44.3, 203.7]
[initial]
x_g_px = -60.0
y_g_px = 50.0
a_px2 = {a_px2:.1f}
m_x_deg = -15.0
m_y_deg = 12.0
alpha_deg = {alpha_i:.1f}
q_seed_deg = [-97.8, 54.8, -177.6, -165.7, 100.7, 162.3]
[control]
gain = 0.6
period_s = 0.05
"""
open(f"{d}/scene.toml", "w").write(scene)
PY
  sed -i "s|ROBOT|$PWD/robots/puma260.urdf|" "$d/scene.toml"
  # The first turn whose initial view the arm reaches.
  "$BIN" serve-sim "$d/scene.toml" --duration-s 0.1 >/dev/null 2>&1 && break
  done
  "$BIN" run "$d/scene.toml" --method nn --net "$d/shape_$S.json" --out "$d/modelled" >"$d/modelled.out" 2>&1 || true
  serve "$d/scene.toml" --start desired --camera-info "$d/camera_info.yaml"
  "$BIN" teach --camera "$CAMERA" --calib "$d/camera_info.yaml" --depth-m 0.1 --arm "$ARM" --robot puma260 \
    --net "$d/shape_$S.json" --out "$d/cell" >/dev/null 2>"$d/teach.err"
  stop
  serve "$d/scene.toml" --report "$d/report.json"
  "$BIN" run --backend hardware --taught "$d/cell" --robot puma260 --arm "$ARM" --camera "$CAMERA" \
    --link-timeout-ms 500 --out "$d/taught" >"$d/taught.out" 2>&1 || true
  stop
  python3 - "$d" "$S" <<'PY'
import json, sys
d, s = sys.argv[1], sys.argv[2]
m = json.load(open(f"{d}/modelled/summary.json"))
t = json.load(open(f"{d}/taught/summary.json"))
r = json.load(open(f"{d}/report.json"))
desired = json.load(open(f"{d}/cell/desired.json"))
def end(outcome, mm, deg):
    return f"{mm:.3f} mm, {deg:.3f} deg" + ("" if outcome == "converged" else f" ({outcome})")
print(f"| {s} | ({desired['beta_deg']:+.2f}, {desired['gamma_deg']:+.2f}) | {end(m['outcome'], m['final_pose_error_mm'], m['final_pose_error_deg'])} | {end(t['outcome'], r['final_pose_error_mm'], r['final_pose_error_deg'])} |")
PY
done
