#!/usr/bin/env python3
"""armctl's Python package against Pinocchio's (`pin`) per call, its batch API against the Rust per-state time,
and Scenario.run() against `armctl bench sim`, measured side by side in one run.

    python3 scripts/python_bench.py --armctl target/release/armctl [--urdf assets/urdf/panda.urdf]

Per call: the best of 7 repeats of `calls` calls on one seeded random state (the same state for both engines;
Pinocchio with its Data created once, as armctl's Model holds its own). Batch: one call on `batch` seeded states
in a fresh process per thread count (RAYON_NUM_THREADS), the best of 5, divided by the batch size; the Rust
per-state figure is `armctl bench dynamics` on the same file (median of 21 batches of 1000 states). Thesis run:
median of 50 `Scenario.thesis().run()` (the simulation only, as `Run.wall_time_s`) against `armctl bench sim`.
Prints a Markdown table (the README's) and, with --json, the numbers as JSON.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import timeit

import numpy as np

ALGOS = ["rnea", "crba", "aba"]
SEED = 7


def per_call(urdf, calls):
    import armctl

    m = armctl.Model.from_urdf(urdf, mimic="independent")
    rng = np.random.default_rng(SEED)
    q, v, a = (rng.uniform(-1, 1, m.nv) for _ in range(3))
    ours = {
        "rnea": lambda: m.rnea(q, v, a),
        "crba": lambda: m.crba(q),
        "aba": lambda: m.aba(q, v, a),
    }
    out = {"armctl": {k: min(timeit.repeat(f, number=calls, repeat=7)) / calls * 1e9 for k, f in ours.items()}}
    try:
        import pinocchio as pin
    except ImportError:
        return out, None
    pm = pin.buildModelFromUrdf(urdf)
    if pm.nq != pm.nv:
        return out, None
    d = pm.createData()
    theirs = {
        "rnea": lambda: pin.rnea(pm, d, q, v, a),
        "crba": lambda: pin.crba(pm, d, q),
        "aba": lambda: pin.aba(pm, d, q, v, a),
    }
    out["pin"] = {k: min(timeit.repeat(f, number=calls, repeat=7)) / calls * 1e9 for k, f in theirs.items()}
    return out, pin.__version__


BATCH_CHILD = """
import sys, timeit, numpy as np, armctl
urdf, n = sys.argv[1], int(sys.argv[2])
m = armctl.Model.from_urdf(urdf, mimic="independent")
rng = np.random.default_rng(7)
Q, V, A = (rng.uniform(-1, 1, (n, m.nv)) for _ in range(3))
f = {"rnea": lambda: m.rnea(Q, V, A), "crba": lambda: m.crba(Q), "aba": lambda: m.aba(Q, V, A)}
print({k: min(timeit.repeat(g, number=1, repeat=5)) / n * 1e9 for k, g in f.items()})
"""


def batch(urdf, n, threads):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run(
        [sys.executable, "-c", BATCH_CHILD, urdf, str(n)], env=env, capture_output=True, text=True, check=True
    )
    return eval(out.stdout)  # a dict literal printed by the child above


def rust_dynamics(exe, urdf):
    out = subprocess.run(
        [exe, "bench", "dynamics", "--urdf", urdf, "--mimic", "independent", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def thesis(exe, runs):
    import armctl

    sc = armctl.Scenario.thesis()
    sc.run()
    walls = [sc.run().wall_time_s for _ in range(runs)]
    out = subprocess.run(
        [exe, "bench", "sim", "--json", "--runs", str(runs)], capture_output=True, text=True, check=True
    )
    cli = json.loads(out.stdout)
    return (statistics.median(walls), min(walls)), (cli["median_s_per_run"], cli["min_s_per_run"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--armctl", required=True, help="the armctl binary (target/release/armctl)")
    ap.add_argument("--urdf", default="assets/urdf/panda.urdf")
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=20000)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    calls, pin_version = per_call(args.urdf, args.calls)
    rust = rust_dynamics(args.armctl, args.urdf)
    cores = os.cpu_count() or 1
    b1 = batch(args.urdf, args.batch, 1)
    bn = batch(args.urdf, args.batch, cores)
    py_run, cli_run = thesis(args.armctl, args.runs)
    res = {
        "robot": args.urdf,
        "cpu": rust.get("cpu"),
        "cores": cores,
        "pin_version": pin_version,
        "per_call_ns": calls,
        "rust_per_state_ns": {k: rust["ns_per_call"][k] for k in ALGOS},
        "batch_ns_per_state_1_thread": b1,
        f"batch_ns_per_state_{cores}_threads": bn,
        "thesis_run_s": {
            "python_median": py_run[0],
            "python_min": py_run[1],
            "armctl_bench_sim_median": cli_run[0],
            "armctl_bench_sim_min": cli_run[1],
        },
    }
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{args.urdf} on {rust.get('cpu')} ({cores} cores); Pinocchio {pin_version or 'not installed'}\n")
    head = f"| ns per state | armctl from Python | pin from Python | Rust per state | batch, 1 thread | batch, {cores} threads |"
    print(head)
    print("|" + "---|" * 6)
    for k in ALGOS:
        p = calls.get("pin", {}).get(k)
        print(
            f"| {k} | {calls['armctl'][k]:.0f} | {p:.0f} | {rust['ns_per_call'][k]:.0f} | {b1[k]:.0f} | {bn[k]:.0f} |"
            if p is not None
            else f"| {k} | {calls['armctl'][k]:.0f} | - | {rust['ns_per_call'][k]:.0f} | {b1[k]:.0f} | {bn[k]:.0f} |"
        )
    print(
        f"\nthesis scenario, simulation only, {args.runs} runs each: Scenario.run() median {py_run[0] * 1e3:.3f} ms, "
        f"min {py_run[1] * 1e3:.3f} ms; armctl bench sim median {cli_run[0] * 1e3:.3f} ms, min {cli_run[1] * 1e3:.3f} ms "
        f"(min against min: {(py_run[1] / cli_run[1] - 1) * 100:+.1f} %)"
    )


if __name__ == "__main__":
    main()
