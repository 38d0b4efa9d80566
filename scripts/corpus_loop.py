#!/usr/bin/env python3
"""Closed loops on every example-robot-data URDF: run, check-model and certify a set point on each one armctl loads.

`urdf_corpus.py` compares the dynamics with Pinocchio; this script drives the rest of armctl on the same files, as a
user with a new robot would. For each file it writes a scenario (a set point halfway between each joint's limits,
nudged by a seeded offset, PD + gravity compensation with the same gains on every joint, `mimic` joints coupled) and
runs

* `armctl run`: exit 0, `metrics.json` and `trajectory.csv` without a NaN or an infinity, and the error at the end
  below its start (PD + gravity compensation drives any arm to a set point: Takegaki-Arimoto);
* `armctl check-model`: exit 0, every property PASS;
* `armctl certify` (no simulation): exit 0 and one of the statuses it documents.

A robot with more joints than the compiled sizes must be refused with an error that names its joint count, and one
whose links carry no inertia (M singular, which armctl warns about at load) with that reason. Every
command has a time limit. One table; exit status 1 on any failure.

Usage: scripts/corpus_loop.py [--armctl target/release/armctl] [--t-end 1.0] [--samples 200] [URDF ...]
(default files: every `*.urdf` of the installed example-robot-data wheel, as `urdf_corpus.py` finds it)
"""

import argparse
import csv
import glob
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile

from robot_data import robots_dir  # the same corpus as the Pinocchio comparison (urdf_corpus.py)

STATUSES = {"CERTIFIED", "CERTIFIED (numerical constants)", "NOT CERTIFIED", "NOT APPLICABLE"}
KP, KD = 100.0, 10.0
TIMEOUT_S = 60


def call(exe, args, timeout=TIMEOUT_S):
    try:
        p = subprocess.run([exe] + args, capture_output=True, text=True, timeout=timeout)
        return p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired:
        return None, "", f"no answer within {timeout} s"


def last_line(text):
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][-90:] if lines else ""


def set_point(joints, rng):
    """Halfway between the limits of each independent coordinate, plus a seeded nudge; near 0 for unbounded ones and
    for ranges wider than a turn (vendor files write continuous joints as `lower="-1e+16" upper="1e+16"`)."""
    q = []
    for j in sorted((j for j in joints if j.get("coordinate") is not None), key=lambda j: j["coordinate"]):
        lo, hi = j.get("lower"), j.get("upper")
        if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi) and 0 < hi - lo <= 2 * math.pi:
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            q.append(mid + 0.2 * half * rng.uniform(-1.0, 1.0))
        else:
            q.append(0.3 * rng.uniform(-1.0, 1.0))
    return q


def finite_files(folder):
    """`None` when metrics.json and trajectory.csv hold only finite numbers, else what is not."""
    with open(os.path.join(folder, "metrics.json")) as fh:
        text = fh.read()
    if "NaN" in text or "Infinity" in text:
        return "metrics.json holds a NaN or an infinity"
    with open(os.path.join(folder, "trajectory.csv")) as fh:
        for k, row in enumerate(csv.reader(fh)):
            if k == 0:
                continue
            for x in row:
                try:
                    if not math.isfinite(float(x)):
                        return f"trajectory.csv row {k}: {x}"
                except ValueError:
                    pass
    return None


def error_norms(folder, nv):
    """|e| at the first and the last recorded sample (columns e1..eN of trajectory.csv)."""
    with open(os.path.join(folder, "trajectory.csv")) as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    cols = [head.index(f"e{i + 1}") for i in range(nv) if f"e{i + 1}" in head]
    if len(cols) != nv:
        return None
    norm = lambda r: math.sqrt(sum(float(r[c]) ** 2 for c in cols))  # noqa: E731
    return norm(rows[1]), norm(rows[-1])


def check_file(exe, path, rel, work, seed, t_end, samples):
    row = {"file": rel, "nv": "-", "run": "-", "check": "-", "certify": "-", "note": ""}
    problems = []
    rc, out, err = call(exe, ["inspect", "--urdf", path, "--json"])
    if rc != 0:
        row["note"] = "not loaded: " + last_line(err)
        return row, problems
    info = json.loads(out)
    nv = info["nv"]
    row["nv"] = nv
    if nv == 0:
        row["note"] = "no moving joint"
        return row, problems
    rng = random.Random(seed)
    name = f"corpus-{seed}"
    scen = os.path.join(work, f"{name}.toml")
    with open(scen, "w") as fh:
        fh.write(f'name = "{name}"\ndescription = "{rel}: set point"\n\n[robot]\nurdf = {json.dumps(path)}\n\n')
        fh.write(f'[reference]\ntype = "set-point"\nq = {json.dumps(set_point(info["joints"], rng))}\n\n')
        fh.write(f'[controller]\ntype = "pd-gravity"\nkp = {json.dumps([KP] * nv)}\nkd = {json.dumps([KD] * nv)}\n\n')
        fh.write(f"[simulation]\nt_end = {t_end}\n")
    out_dir = os.path.join(work, name)
    rc, out, err = call(exe, ["run", scen, "--out", out_dir, "-q", "--no-figures"])
    # A file whose links carry no inertia (a kinematics-only description) has a singular M: armctl warns at load
    # and must refuse to simulate it with that reason.
    singular = any("moves no mass or inertia" in w for w in info["warnings"])
    if rc != 0:
        big = rc == 1 and f"has {nv} independent joints" in err
        refused = big or (singular and rc == 1 and "cannot be simulated" in err)
        row["run"] = ("refused" if big else "singular") if refused else "FAIL"
        row["note"] = last_line(err)
        if not refused:
            problems.append(f"{rel}: run exit {rc}: {last_line(err)}")
        return row, problems
    bad = finite_files(out_dir)
    e = error_norms(out_dir, nv)
    if bad:
        row["run"] = "FAIL"
        problems.append(f"{rel}: run wrote {bad}")
    elif e is None or not e[1] < e[0]:
        row["run"] = "FAIL"
        problems.append(f"{rel}: the set-point error did not shrink: {e}")
    else:
        row["run"] = f"{e[0]:.2g}->{e[1]:.2g}"
    rc, out, err = call(exe, ["check-model", scen, "--samples", str(samples), "--json"])
    if rc != 0:
        row["check"] = "FAIL"
        failed = ""
        try:
            failed = ", ".join(c["property"] for c in json.loads(out)["checks"] if not c["pass"])
        except (ValueError, KeyError, TypeError):
            failed = last_line(err)
        problems.append(f"{rel}: check-model exit {rc}: {failed}")
    else:
        row["check"] = "pass"
    rc, out, err = call(exe, ["certify", scen, "--json"])
    status = None
    if rc == 0:
        try:
            status = json.loads(out)["status"]
        except (ValueError, KeyError, TypeError):
            status = None
    if status in STATUSES:
        row["certify"] = status.replace("CERTIFIED (numerical constants)", "CERTIFIED (num.)")
    else:
        row["certify"] = "FAIL"
        problems.append(f"{rel}: certify exit {rc}, status {status}: {last_line(err)}")
    return row, problems


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--armctl", default="target/release/armctl")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--samples", type=int, default=200, help="check-model's random states per robot")
    ap.add_argument("--keep", help="folder for the scenarios and outputs (default: a temporary folder)")
    ap.add_argument("files", nargs="*")
    args = ap.parse_args()
    files = [os.path.abspath(f) for f in args.files]
    root = None
    if not files:
        root = robots_dir()
        files = sorted(glob.glob(os.path.join(root, "**", "*.urdf"), recursive=True))
    work = args.keep or tempfile.mkdtemp(prefix="armctl-loop-")
    os.makedirs(work, exist_ok=True)
    rows, problems = [], []
    try:
        for seed, path in enumerate(files):
            rel = os.path.relpath(path, root) if root else os.path.relpath(path)
            row, p = check_file(args.armctl, path, rel, work, seed, args.t_end, args.samples)
            rows.append(row)
            problems += p
    finally:
        if not args.keep:
            shutil.rmtree(work, True)
    w = max(len(r["file"]) for r in rows)
    print(f"{'file':{w}}  {'nv':>3}  {'run: |e| start->end':20}  {'check':5}  {'certify':16}  note")
    for r in rows:
        print(f"{r['file']:{w}}  {r['nv']:>3}  {r['run']:20}  {r['check']:5}  {r['certify']:16}  {r['note']}")
    ran = sum(1 for r in rows if r["run"] not in ("-", "refused", "singular", "FAIL"))
    refused = sum(1 for r in rows if r["run"] == "refused")
    singular = sum(1 for r in rows if r["run"] == "singular")
    print(f"{len(rows)} files: {ran} closed loops run and checked, certify answered; {refused} refused for their joint "
          f"count; {singular} refused as M is singular (links without inertia); {len(problems)} failures")
    for p in problems:
        print("FAIL", p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
