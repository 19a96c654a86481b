#!/usr/bin/env bash
# The training grid taken on the arm against the rendered grid, row by row
# (results/hardware.md, "The grid on the arm").
#
# serve-sim holds a UR5e at Task 1's desired view (scenes/examples/ur5e_grid.toml,
# the ideal camera);
# `teach` takes the star there; `grid --backend hardware` turns the camera
# through a 5-degree grid over +-40 deg and records each node; `grid
# --target star` renders the same grid with exact moments. Per grid row
# (one beta): the largest difference of the tilt by the measured joints
# from the node's, and of each invariant c1..c10, as a fraction of its range
# over the rendered grid.
#
#   results/arm_grid.sh [--bin PATH] [--out DIR] [--range-deg R] [--step-deg S]
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MS_BIN:-target/release/moment-servo}
OUT=target/arm_grid
RANGE=40
STEP=5
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) BIN=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --range-deg) RANGE=$2; shift 2 ;;
    --step-deg) STEP=$2; shift 2 ;;
    *) echo "usage: results/arm_grid.sh [--bin PATH] [--out DIR] [--range-deg R] [--step-deg S]" >&2; exit 2 ;;
  esac
done
[ -x "$BIN" ] || { echo "no binary at $BIN: cargo build --release --features hardware" >&2; exit 2; }
rm -rf "$OUT" && mkdir -p "$OUT"
export NODEVICE_SELECT=1

"$BIN" serve-sim scenes/examples/ur5e_grid.toml --start desired --ideal-camera --duration-s 3600 --camera-info "$OUT/camera_info.yaml" >"$OUT/serve.out" 2>/dev/null &
PID=$!
trap 'kill $PID 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do
  ARM=$(sed -n 's/^arm //p' "$OUT/serve.out"); CAMERA=$(sed -n 's/^camera //p' "$OUT/serve.out")
  [ -n "$ARM" ] && [ -n "$CAMERA" ] && break
  sleep 0.1
done
"$BIN" teach --camera "$CAMERA" --calib "$OUT/camera_info.yaml" --depth-m 0.1 --arm "$ARM" --robot ur5e --no-learn --out "$OUT/cell" >/dev/null
t0=$(date +%s)
"$BIN" grid --backend hardware --taught "$OUT/cell" --robot ur5e --arm "$ARM" --camera "$CAMERA" \
  --range-deg "$RANGE" --step-deg "$STEP" --speed-fraction 0.2 --settle-s 0.1 --out "$OUT/arm.csv"
t1=$(date +%s)
"$BIN" grid --target star --range-deg "$RANGE" --step-deg "$STEP" --out "$OUT/rendered.csv" 2>/dev/null
python3 - "$OUT" "$((t1 - t0))" <<'PY'
import csv, sys
out, secs = sys.argv[1], sys.argv[2]
def rows(path):
    lines = [l for l in open(path) if not l.startswith("#")]
    return list(csv.DictReader(lines))
arm, ren, nodes = rows(f"{out}/arm.csv"), rows(f"{out}/rendered.csv"), rows(f"{out}/arm.nodes.csv")
assert len(arm) == len(ren)
by_node = {(float(n["beta_deg"]), float(n["gamma_deg"])): n for n in nodes}
inv = [f"c{k}" for k in range(1, 11)]
span = {c: max(float(r[c]) for r in ren) - min(float(r[c]) for r in ren) for c in inv}
print(f"{len(arm)} nodes on the arm in {secs} s; the invariants' differences as a fraction of their range over the rendered grid.\n")
print("| beta (deg) | max \\|d beta\\| (deg) | max \\|d gamma\\| (deg) | " + " | ".join(inv) + " |")
print("|---:|---:|---:|" + "---:|" * len(inv))
betas = sorted({float(r["beta_deg"]) for r in arm})
for b in betas:
    idx = [i for i, r in enumerate(arm) if float(r["beta_deg"]) == b]
    db = max(abs(float(by_node[(b, float(arm[i]["gamma_deg"]))]["beta_joints_deg"]) - b) for i in idx)
    dg = max(abs(float(by_node[(b, float(arm[i]["gamma_deg"]))]["gamma_joints_deg"]) - float(arm[i]["gamma_deg"])) for i in idx)
    dc = [max(abs(float(arm[i][c]) - float(ren[i][c])) / span[c] for i in idx) for c in inv]
    print(f"| {b:+.0f} | {db:.4f} | {dg:.4f} | " + " | ".join(f"{d:.4f}" for d in dc) + " |")
    if b == 0:
        rest = [i for i in idx if float(arm[i]["gamma_deg"]) != 0]
        dc = [max(abs(float(arm[i][c]) - float(ren[i][c])) / span[c] for i in rest) for c in inv]
        print("| +0 without (0, 0) | | | " + " | ".join(f"{d:.4f}" for d in dc) + " |")
PY
