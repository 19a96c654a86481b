"""A Task 1 run timed from Python and from the command line, on the same
release build, with the same renderer: the median of N runs of each.

    cargo build --release && pip install ./python
    python examples/python_vs_cli.py [N] [RENDERER]      # RENDERER: auto (default) or exact

The command line's time is the whole process (it also writes log.csv,
summary.json and four plots); Python's is the call to `moment_servo.run`,
which writes nothing. Both print the summary's numbers, which must agree.
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import moment_servo as ms

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), ".."))
CLI = os.path.join(ROOT, "target", "release", "moment-servo")


def main(n=5, renderer="auto"):
    n = int(n)
    py_times, cli_times = [], []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(n):
            t0 = time.perf_counter()
            subprocess.run(
                [CLI, "run", os.path.join(ROOT, "scenes/task1.toml"), "--method", "nn", "--renderer", renderer, "--out", out],
                check=True,
                capture_output=True,
            )
            cli_times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _, summary = ms.run("task1", "nn", renderer=renderer)
            py_times.append(time.perf_counter() - t0)
        with open(os.path.join(out, "summary.json")) as f:
            cli_summary = json.load(f)
    same = cli_summary == summary
    py, cli = statistics.median(py_times), statistics.median(cli_times)
    print(f"Task 1, nn, renderer {renderer}, {n} runs each: {summary['outcome']} after {summary['time_s']} s simulated")
    print(f"  Python  moment_servo.run        median {py:.3f} s  (runs: {', '.join(f'{t:.3f}' for t in py_times)})")
    print(f"  CLI     moment-servo run        median {cli:.3f} s  (runs: {', '.join(f'{t:.3f}' for t in cli_times)})")
    print(f"  Python / CLI = {py / cli:.3f}; summaries identical: {same}")


if __name__ == "__main__":
    main(*sys.argv[1:])
