#!/usr/bin/env python3
"""Parity of a moment-servo sweep method with visp_servo on the same poses.

Usage: parity.py RUNS.csv METHOD VISP.csv [LABEL] [--without-visp-exceptions]

RUNS.csv is a sweep's runs.csv, METHOD one of its methods, VISP.csv the
output of visp_servo on that runs.csv. Prints one Markdown table row: poses,
both success rates with Wilson 95 % intervals, the per-pose agreement of the
outcomes (success or not), and the disagreements counted by (our reason,
ViSP's reason), then a line per disagreeing pose for the record.

--without-visp-exceptions compares only the poses on which ViSP ran to the
end (ViSP 3.5 throws on the star's nearly isotropic views: its S_x, S_y
rows divide a vpMatrix by II_1 = (mu20 - mu02)^2 + 4 mu11^2, and
vpMatrix::operator/ refuses any divisor below DBL_EPSILON); the number left
out is printed.
"""
import csv
import math
import sys


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def outcome(reason, success, converged_name="converged"):
    if success:
        return "success"
    return "false_convergence" if reason == converged_name else reason


def main():
    flags = [a for a in sys.argv[1:] if a.startswith("--")]
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) < 3 or any(f != "--without-visp-exceptions" for f in flags):
        sys.exit(__doc__)
    runs, method, visp = args[0], args[1], args[2]
    label = args[3] if len(args) > 3 else method
    without_exceptions = "--without-visp-exceptions" in flags
    ours = {}
    with open(runs) as f:
        for r in csv.DictReader(f):
            if r["method"] == method:
                ours[int(r["index"])] = (r["reason"], r["success"] == "true", r)
    theirs = {}
    with open(visp) as f:
        for r in csv.DictReader(f):
            theirs[int(r["index"])] = (r["reason"], r["success"] == "true", r)
    common = sorted(set(ours) & set(theirs))
    if without_exceptions:
        left_out = [i for i in common if theirs[i][0] == "exception"]
        common = [i for i in common if theirs[i][0] != "exception"]
        print(f"# left out: {len(left_out)} poses on which ViSP threw")
    if not common:
        sys.exit("no pose in both files")
    n = len(common)
    ko = sum(ours[i][1] for i in common)
    kv = sum(theirs[i][1] for i in common)
    agree = sum(ours[i][1] == theirs[i][1] for i in common)
    classes = {}
    for i in common:
        if ours[i][1] != theirs[i][1]:
            key = (outcome(ours[i][0], ours[i][1]), outcome(theirs[i][0], theirs[i][1]))
            classes.setdefault(key, []).append(i)
    lo, hi = wilson(ko, n)
    vlo, vhi = wilson(kv, n)
    cls = ", ".join(f"ours {a} / ViSP {b}: {len(v)}" for (a, b), v in sorted(classes.items(), key=lambda kv: -len(kv[1])))
    print(
        f"| {label} | {n} | {ko} ({100*ko/n:.1f} %, {100*lo:.1f}-{100*hi:.1f}) | "
        f"{kv} ({100*kv/n:.1f} %, {100*vlo:.1f}-{100*vhi:.1f}) | {agree} ({100*agree/n:.1f} %) | {cls} |"
    )
    for (a, b), v in sorted(classes.items()):
        for i in v:
            o, t = ours[i][2], theirs[i][2]
            print(
                f"#  pose {i}: ours {a} at {o['time_s']} s ({float(o['pose_error_mm']):.3g} mm, {float(o['pose_error_deg']):.3g} deg), "
                f"ViSP {b} at {t['time_s']} s ({float(t['pose_error_mm']):.3g} mm, {float(t['pose_error_deg']):.3g} deg); "
                f"roll {float(o['roll_deg']):.1f} deg, tilt {float(o['tilt_deg']):.1f} deg, depth {float(o['depth_m']):.3f} m"
            )


if __name__ == "__main__":
    main()
