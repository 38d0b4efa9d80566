#!/usr/bin/env python3
"""Instructions per simulation run, and where they go, by valgrind's callgrind (an exact count, independent of the
machine's load).

Runs `armctl bench sim ARGS --runs 1` and `--runs 11` under callgrind (2 and 12 simulations: one warm-up each) and
divides the difference by 10, so that start-up, scenario building and warm-up cancel. Prints the per-run total, the
exclusive count of each function above 1 %, and the instructions per right-hand-side evaluation, per step and per
recorded sample as `bench sim` reports those counts.

Usage: python3 scripts/instructions_per_run.py [--armctl target/release/armctl] [-- BENCH-SIM-ARGS...]
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile


def callgrind(armctl, args, runs, folder):
    out = os.path.join(folder, f"cg_{runs}.out")
    subprocess.run(
        ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", armctl, "bench", "sim", *args,
         "--runs", str(runs)],
        check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    text = subprocess.run(["callgrind_annotate", "--inclusive=no", out], check=True, capture_output=True,
                          text=True).stdout
    functions = {}
    total = None
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+) \([^)]*\)\s+(.*)", line)
        if not m:
            continue
        count = int(m.group(1).replace(",", ""))
        name = m.group(2).split(" [")[0]
        if name == "PROGRAM TOTALS":
            total = count
        else:
            functions[name] = functions.get(name, 0) + count
    return total, functions


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--armctl", default="target/release/armctl")
    p.add_argument("rest", nargs="*", help="arguments of `armctl bench sim` (after --)")
    a = p.parse_args()
    counts = json.loads(subprocess.run([a.armctl, "bench", "sim", *a.rest, "--runs", "1", "--json"], check=True,
                                       capture_output=True, text=True).stdout)
    with tempfile.TemporaryDirectory() as folder:
        t1, f1 = callgrind(a.armctl, a.rest, 1, folder)
        t11, f11 = callgrind(a.armctl, a.rest, 11, folder)
    per_run = (t11 - t1) / 10
    print(f"{counts['scenario']}, {counts['integrator']}: {per_run / 1e6:.2f} M instructions per run")
    rows = sorted(((f11[k] - f1.get(k, 0)) / 10, k) for k in f11)
    for n, name in reversed(rows):
        if n >= 0.01 * per_run:
            print(f"  {n / 1e6:7.2f} M  {100 * n / per_run:5.1f} %  {name[:110]}")
    steps, rhs, samples = counts["steps_per_run"], counts["rhs_evals_per_run"], counts["samples_per_run"]
    print(f"per run: {steps} steps, {rhs} right-hand-side evaluations, {samples} samples: "
          f"{per_run / rhs:.0f} instructions per evaluation, {per_run / steps:.0f} per step (everything included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
