"""Task 3 (the whale) with two methods from Python, and their feature errors.

Runs the paper's method (`nn`: depth from the area, the plane from the
estimated tilt) and its ablation with the depth fixed at Z_d
(`nn-constant-depth`) on the simulated PUMA 260, both with the CPU
rasterizer at 15 x 15 samples per pixel, and plots the six feature errors
e = s - s* of each against time, in the paper's units.

    pip install ./python matplotlib
    python examples/task3_two_methods.py          # writes out/task3_two_methods.png
"""

import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import moment_servo as ms  # noqa: E402

METHODS = ["nn", "nn-constant-depth"]
PX = ms.Camera().px  # the scenes' camera: x = (u - u0) / px
DEG = 180.0 / np.pi
# The paper's features and how each error is shown.
FEATURES = [
    ("x_g", PX, "px"),
    ("y_g", PX, "px"),
    ("a", PX * PX, "px$^2$"),
    ("m_x", DEG, "deg"),
    ("m_y", DEG, "deg"),
    ("alpha", DEG, "deg"),
]


def main(out="out/task3_two_methods.png"):
    runs = {}
    for method in METHODS:
        log, summary = ms.run("task3", method)
        runs[method] = log
        print(
            f"{method:18s} {summary['outcome']:9s} after {summary['time_s']:.2f} s; "
            f"pose error {summary['final_pose_error_mm']:.3f} mm, {summary['final_pose_error_deg']:.3f} deg; "
            f"path ratio {summary['path_ratio']:.3f}"
        )
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for k, (ax, (name, scale, unit)) in enumerate(zip(axes.flat, FEATURES)):
        for method, log in runs.items():
            ax.plot(log["t_s"], log[f"e_{k + 1}"] * scale, label=method)
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set_title(f"$e$ of {name} ({unit})")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend()
    fig.suptitle("Task 3 (whale): feature errors e = s - s*")
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out, dpi=100)
    print(out)


if __name__ == "__main__":
    main(*sys.argv[1:])
