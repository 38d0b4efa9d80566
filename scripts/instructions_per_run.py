#!/usr/bin/env python3
"""Instructions per simulation run, and where they go, by valgrind's callgrind (an exact count, independent of the
machine's load).

Runs `armctl bench sim ARGS --runs 1` and `--runs 11` under callgrind (2 and 12 simulations: one warm-up each) and
divides the difference by 10, so that start-up, scenario building and warm-up cancel. Prints the per-run total, the
exclusive count of each function above 1 %, and the instructions per right-hand-side evaluation, per step and per
recorded sample as `bench sim` reports those counts.

With `--sweep [FILE]` it counts a sweep's runs instead: `armctl bench sweep [FILE] --threads 1` with `--runs 10`
and `--runs 30` (31 and 93 runs: `bench sweep` runs min(runs, 500) for its phase timing, max(runs / 10, 1) to warm
up, then `runs` on one thread and `runs` on all), the difference divided by 62: scenario, build, simulation,
metrics and the table row of one run, the sweep's start-up cancelled.

`bench sim` is counted with `--one-thread` (added where the binary has it): callgrind serializes threads, and a
two-thread run's waiting would be counted as work.

Usage: python3 scripts/instructions_per_run.py [--armctl target/release/armctl] [-- BENCH-SIM-ARGS...]
       python3 scripts/instructions_per_run.py [--armctl target/release/armctl] --sweep [FILE]
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile


def callgrind(armctl, args, runs, folder, command="sim"):
    out = os.path.join(folder, f"cg_{runs}.out")
    subprocess.run(
        ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", armctl, "bench", command, *args,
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


def bench_sweep_runs(runs):
    """Runs that `armctl bench sweep --runs RUNS` simulates: phase timing, warm-up, one thread, all threads."""
    return min(runs, 500) + max(runs // 10, 1) + 2 * runs


def sweep(armctl, file):
    args = ([file] if file else []) + ["--threads", "1"]
    with tempfile.TemporaryDirectory() as folder:
        t1, f1 = callgrind(armctl, args, 10, folder, "sweep")
        t2, f2 = callgrind(armctl, args, 30, folder, "sweep")
    runs = bench_sweep_runs(30) - bench_sweep_runs(10)
    per_run = (t2 - t1) / runs
    print(f"{file or 'thesis-initial-states (built in)'}: {per_run / 1e6:.2f} M instructions per sweep run")
    rows = sorted(((f2[k] - f1.get(k, 0)) / runs, k) for k in f2)
    for n, name in reversed(rows):
        if n >= 0.01 * per_run:
            print(f"  {n / 1e6:7.2f} M  {100 * n / per_run:5.1f} %  {name[:110]}")
    metrics = sum(n for n, name in rows if "armctl_sim::metrics::" in name)
    print(f"metrics (armctl_sim::metrics): {metrics / 1e6:.2f} M per run")
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--armctl", default="target/release/armctl")
    p.add_argument("--sweep", nargs="?", const="", default=None, metavar="FILE",
                   help="count the runs of `armctl bench sweep [FILE]` instead (default: its built-in sweep)")
    p.add_argument("rest", nargs="*", help="arguments of `armctl bench sim` (after --)")
    a = p.parse_args()
    if a.sweep is not None:
        return sweep(a.armctl, a.sweep)
    # A lone run records on a second thread; callgrind runs the threads one at a time, so the helper's spinning
    # would be counted as work. Count the one-thread run (the same arithmetic), where the binary has the flag.
    sim_help = subprocess.run([a.armctl, "bench", "sim", "--help"], capture_output=True, text=True).stdout
    if "--one-thread" in sim_help and "--one-thread" not in a.rest:
        a.rest.append("--one-thread")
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
