"""Joins criterion's medians (armctl, dynibo) and the Pinocchio timing program's output into one Markdown table.

Usage: table.py --collect CRITERION_DIR   prints one JSON line of criterion's medians ({"group/function": ns})
       table.py CRITERION_JSONL PINOCCHIO_JSONL
Both files may hold several rounds; each entry's fastest median is used. The ratio column is the fastest peer's
time over armctl's (above 1: armctl is faster).
"""
import json
import os
import platform
import sys

ALGORITHMS = ["rnea", "crba", "aba", "gravity", "nle", "coriolis", "jacobian"]
ROBOTS = ["planar2", "ur5", "panda", "dual_panda"]


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def collect(root):
    medians = {}
    for group in sorted(os.listdir(root)):
        for function in ("armctl", "dynibo"):
            path = os.path.join(root, group, function, "new", "estimates.json")
            if os.path.exists(path):
                with open(path) as f:
                    medians[f"{group}/{function}"] = json.load(f)["median"]["point_estimate"]
    print(json.dumps(medians))


def fastest(path):
    best = {}
    with open(path) as f:
        for line in f:
            if line.strip():
                for key, ns in json.loads(line).items():
                    best[key] = min(ns, best.get(key, ns))
    return best


def main():
    if sys.argv[1] == "--collect":
        collect(sys.argv[2])
        return
    crit, pin_path = fastest(sys.argv[1]), sys.argv[2]
    criterion_median = lambda group, function: crit.get(f"{group}/{function}")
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
          "Pinocchio 4.1: C++ -O3, baseline x86-64; each entry the fastest of three rounds.\n")
    print("| robot | algorithm | armctl | Pinocchio | dynibo | fastest peer / armctl |")
    print("|---|---|---:|---:|---:|---:|")
    for robot in ROBOTS:
        for alg in ALGORITHMS:
            group = f"{alg}_{robot}"
            ours = criterion_median(group, "armctl")
            dyn = criterion_median(group, "dynibo")
            p = pin.get(robot, {}).get(alg)
            peers = [x for x in (p, dyn) if x is not None]
            ratio = f"{min(peers) / ours:.2f}" if ours and peers else "-"
            cell = lambda x: f"{x:.0f}" if x is not None else "-"
            print(f"| {robot} | {alg} | {cell(ours)} | {cell(p)} | {cell(dyn)} | {ratio} |")


if __name__ == "__main__":
    main()
