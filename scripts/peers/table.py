"""Joins criterion's medians (armctl, dynibo) and the Pinocchio timing program's output into one Markdown table.

Usage: table.py CRITERION_DIR PINOCCHIO_JSONL
PINOCCHIO_JSONL may hold several runs; the fastest time of each entry is used. The ratio column is the fastest
peer's time over armctl's (above 1: armctl is faster).
"""
import json
import os
import platform
import sys

ALGORITHMS = ["rnea", "crba", "aba", "gravity", "nle", "coriolis", "jacobian"]
ROBOTS = ["planar2", "ur5", "panda"]


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def criterion_median(root, group, function):
    path = os.path.join(root, group, function, "new", "estimates.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)["median"]["point_estimate"]


def main():
    crit, pin_path = sys.argv[1], sys.argv[2]
    pin = {}
    with open(pin_path) as f:
        for line in f:
            if line.strip():
                row = json.loads(line)
                best = pin.setdefault(row["robot"], {})
                for alg, ns in row["ns_per_call"].items():
                    best[alg] = min(ns, best.get(alg, ns))
    print(f"ns per call (median), {cpu_name()}, {os.cpu_count()} logical cores; "
          "armctl and dynibo: criterion, Rust release + thin LTO, baseline x86-64; "
          "Pinocchio 4.1: C++ -O3, baseline x86-64, fastest of three runs.\n")
    print("| robot | algorithm | armctl | Pinocchio | dynibo | fastest peer / armctl |")
    print("|---|---|---:|---:|---:|---:|")
    for robot in ROBOTS:
        for alg in ALGORITHMS:
            group = f"{alg}_{robot}"
            ours = criterion_median(crit, group, "armctl")
            dyn = criterion_median(crit, group, "dynibo")
            p = pin.get(robot, {}).get(alg)
            peers = [x for x in (p, dyn) if x is not None]
            ratio = f"{min(peers) / ours:.2f}" if ours and peers else "-"
            cell = lambda x: f"{x:.0f}" if x is not None else "-"
            print(f"| {robot} | {alg} | {cell(ours)} | {cell(p)} | {cell(dyn)} | {ratio} |")


if __name__ == "__main__":
    main()
