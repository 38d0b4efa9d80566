#!/usr/bin/env python3
"""Corpus check: every URDF of the `example-robot-data` package, loaded by armctl and by Pinocchio.

For every file Pinocchio (the `pin` wheel) loads, `armctl dynamics` is run on seeded random states and every key it
writes (M, G, nle, C, Mdot, rnea, aba, ee_pos, ee_rot, J_ee) is compared with Pinocchio, both ways of reading mimic
joints:

* `--mimic independent` (mimic tags ignored) against Pinocchio's default model, key by key;
* armctl's default (`coupled`: q_m = multiplier q_p + offset) against Pinocchio's default model pushed through the
  mimic map read here from the URDF text (M_red = G^T M G, nle_red = G^T nle, C_red = G^T C G,
  Mdot_red = G^T Mdot G, J_red = J G, aba_red = M_red^-1 (tau - nle_red)), and against
  `buildModelFromUrdf(path, mimic=True)` where Pinocchio builds that model (M, G, nle, rnea, kinematics, J; its C
  and aba are not usable on mimic models, see assets/reference/MIMIC.md).

Pinocchio's continuous joints have two position coordinates (cos, sin); the angle is mapped to them. The default
tip of armctl (`inspect --json`) is the frame of ee_*/J_ee. ABA is checked by the normwise backward error of
armctl's accelerations in Pinocchio's equations, |M a - (tau - nle)| / (|M| |a| + |tau - nle|) (max norms), since
forward dynamics is only as well-conditioned as M (on the iCub, cond M reaches 1e7 and accelerations 1e8 rad/s^2,
so two correct solvers differ in the 9th digit); it is not compared where M is singular (a joint that moves no mass: armctl
omits `aba` there and says so). Every other key: max |x - x_ref| / max(1, max |x_ref|).

Prints one table (file, nv, loaded?, worst key and relative error, warnings) and exits 1 on any disagreement above
--tol or on any file Pinocchio loads that armctl refuses.

    python3 scripts/urdf_corpus.py [--armctl target/release/armctl] [--samples 8] [--tol 1e-9] [--keep DIR] [FILE...]
"""

import argparse
import atexit
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from robot_data import robots_dir

KEYS = ["M", "G", "nle", "C", "Mdot", "rnea", "aba", "ee_pos", "ee_rot", "J_ee"]


def mimic_tags(path):
    """{joint name: (source, multiplier, offset)} of the URDF's moving joints with a <mimic> tag."""
    tags = {}
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:  # not XML that Python reads: both loaders decide on the file itself
        return tags
    for j in root.iter("joint"):
        m = j.find("mimic")
        if m is None or j.get("type") == "fixed":
            continue
        tags[j.get("name")] = (
            m.get("joint"),
            float(m.get("multiplier", "1")),
            float(m.get("offset", "0")),
        )
    return tags


def pin_q(model, angles):
    """Pinocchio's configuration from one number per velocity coordinate (continuous joints: cos, sin)."""
    q = np.zeros(model.nq)
    for j in model.joints[1:]:
        if j.nq == 2 and j.nv == 1:
            t = angles[j.idx_v]
            q[j.idx_q : j.idx_q + 2] = [np.cos(t), np.sin(t)]
        elif j.nq == j.nv:
            q[j.idx_q : j.idx_q + j.nq] = angles[j.idx_v : j.idx_v + j.nv]
    return q


def joint_names(model):
    """Names of the joints with a velocity coordinate, in coordinate order."""
    return [model.names[i] for i in range(1, model.njoints) if model.joints[i].nv > 0]


def pin_keys(model, q, v, a, tau, frame, with_c=True, with_aba=True):
    """Every key, computed by Pinocchio."""
    d = model.createData()
    out = {}
    M = pin.crba(model, d, q).copy()
    out["M"] = np.triu(M) + np.triu(M, 1).T
    out["G"] = pin.computeGeneralizedGravity(model, d, q).copy()
    out["nle"] = pin.nonLinearEffects(model, d, q, v).copy()
    out["rnea"] = pin.rnea(model, d, q, v, a).copy()
    if with_c:
        C = pin.computeCoriolisMatrix(model, d, q, v).copy()
        out["C"] = C
        out["Mdot"] = C + C.T
    if with_aba:
        out["aba"] = pin.aba(model, d, q, v, tau).copy()
        out["M_aba"], out["b_aba"] = out["M"], tau - out["nle"]
    fid = model.getFrameId(frame, pin.FrameType.BODY)
    if fid >= model.nframes:
        fid = model.getFrameId(frame)
    pin.forwardKinematics(model, d, q)
    pin.updateFramePlacements(model, d)
    out["ee_pos"] = d.oMf[fid].translation.copy()
    out["ee_rot"] = d.oMf[fid].rotation.copy()
    # eigenpy hands a one-column matrix back as a vector: the Jacobian is 6 x nv whatever nv is.
    J = pin.computeFrameJacobian(model, d, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    out["J_ee"] = np.reshape(J, (6, model.nv)).copy()
    return out


def mimic_map(full, tags):
    """The affine map from the independent coordinates to all of `full`'s: (Gmat, offset, free names)."""
    names = joint_names(full)

    def resolve(n, depth=0):
        if n not in tags or depth > len(names):
            return n, 1.0, 0.0
        src, mult, off = tags[n]
        if src not in names:
            return None
        r = resolve(src, depth + 1)
        if r is None:
            return None
        root, m2, o2 = r
        return root, mult * m2, mult * o2 + off

    free = [n for n in names if n not in tags]
    G = np.zeros((len(names), len(free)))
    off = np.zeros(len(names))
    for i, n in enumerate(names):
        r = resolve(n)
        if r is None:
            return None
        root, m, o = r
        G[i, free.index(root)] = m
        off[i] = o
    return G, off, free


def armctl_json(exe, args):
    r = subprocess.run([exe] + args, capture_output=True, text=True)
    return r.returncode, r.stdout, r.stderr


def compare(ours, ref, keys):
    """Worst relative error over keys: |x - y| / max(1, max |y|) per key."""
    worst = (0.0, "-")
    for k in keys:
        if k not in ref:
            continue
        x, y = np.asarray(ours[k], dtype=float), np.asarray(ref[k], dtype=float)
        if x.size == 0 and y.size == 0:
            continue
        if x.shape != y.shape:
            return (float("inf"), f"{k} shape {x.shape} vs {y.shape}")
        if x.size == 0:
            continue
        if k == "aba" and "M_aba" in ref:
            # Forward dynamics is only as well-conditioned as M: check the normwise backward error of armctl's
            # accelerations in Pinocchio's equations, |M a - b| / (|M| |a| + |b|) with b = tau - nle (max norms).
            M, b = ref["M_aba"], ref["b_aba"]
            den = float(np.max(np.abs(M))) * float(np.max(np.abs(x))) + float(np.max(np.abs(b)))
            e = float(np.max(np.abs(M @ x - b))) / max(den, 1e-300)
        else:
            e = float(np.max(np.abs(x - y)) / max(1.0, float(np.max(np.abs(y)))))
        if not np.isfinite(e) or e > worst[0]:
            worst = (e if np.isfinite(e) else float("inf"), k)
    return worst


def run_file(exe, path, rel, mode, ref_model, samples, rng_seed, workdir, tags):
    """Runs armctl on one file in one mimic mode; returns a row dict."""
    row = {"file": rel, "mode": mode, "nv": "-", "loaded": "no", "worst": 0.0, "key": "-", "warnings": 0, "note": ""}
    rc, out, err = armctl_json(exe, ["inspect", "--urdf", path, "--mimic", mode, "--json"])
    if rc != 0:
        row["note"] = err.strip().splitlines()[-1][:110] if err.strip() else f"exit {rc}"
        return row
    info = json.loads(out)
    row["loaded"] = "yes"
    row["nv"] = info["nv"]
    row["warnings"] = len(info["warnings"])
    tip = info["default_tip"]
    singular = any("moves no mass" in w for w in info["warnings"])
    n = info["nv"]
    rng = np.random.default_rng(rng_seed)
    if mode == "independent":
        names = joint_names(ref_model)
        ref_of = lambda q, v, a, tau: pin_keys(ref_model, pin_q(ref_model, q), v, a, tau, tip, with_aba=not singular)
    else:
        mm = mimic_map(ref_model, tags)
        if mm is None:
            row["note"] = "mimic source missing; armctl loaded it anyway"
            row["worst"], row["key"] = float("inf"), "mimic map"
            return row
        Gm, off, names = mm

        def ref_of(q, v, a, tau):
            qb, vb, ab = Gm @ q + off, Gm @ v, Gm @ a
            full = pin_keys(ref_model, pin_q(ref_model, qb), vb, ab, np.zeros(len(qb)), tip, with_aba=False)
            r = {
                "M": Gm.T @ full["M"] @ Gm,
                "G": Gm.T @ full["G"],
                "nle": Gm.T @ full["nle"],
                "rnea": Gm.T @ full["rnea"],
                "C": Gm.T @ full["C"] @ Gm,
                "Mdot": Gm.T @ full["Mdot"] @ Gm,
                "ee_pos": full["ee_pos"],
                "ee_rot": full["ee_rot"],
                "J_ee": full["J_ee"] @ Gm,
            }
            if not singular:
                r["aba"] = np.linalg.solve(r["M"], tau - r["nle"])
                r["M_aba"], r["b_aba"] = r["M"], tau - r["nle"]
            return r

    if len(names) != n:
        row["worst"], row["key"] = float("inf"), f"nv {n} vs {len(names)}"
        return row
    states = []
    for _ in range(samples):
        states.append(
            {
                "q": rng.uniform(-np.pi, np.pi, n).tolist(),
                "v": rng.uniform(-2, 2, n).tolist(),
                "a": rng.uniform(-2, 2, n).tolist(),
                "tau": rng.uniform(-10, 10, n).tolist(),
            }
        )
    doc = {"gravity": [0.0, 0.0, -9.81], "ee_frame": tip, "joints": names, "samples": states}
    sfile = os.path.join(workdir, "states.json")
    ofile = os.path.join(workdir, "out.json")
    with open(sfile, "w") as fh:
        json.dump(doc, fh)
    rc, _, err = armctl_json(exe, ["dynamics", "--urdf", path, "--mimic", mode, "--states", sfile, "--out", ofile])
    if rc != 0:
        row["worst"], row["key"] = float("inf"), "dynamics failed"
        row["note"] = err.strip().splitlines()[-1][:110] if err.strip() else f"exit {rc}"
        return row
    with open(ofile) as fh:
        ours = json.load(fh)["samples"]
    worst = (0.0, "-")
    keys = [k for k in KEYS if not (k == "aba" and singular)]
    for s, o in zip(states, ours):
        q, v, a, tau = (np.array(s[k]) for k in ("q", "v", "a", "tau"))
        w = compare(o, ref_of(q, v, a, tau), keys)
        if w[0] > worst[0]:
            worst = w
    row["worst"], row["key"] = worst
    if singular:
        row["note"] = "M singular (massless joint): aba not compared"
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--armctl", default="target/release/armctl")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("extra", nargs="*", help="more URDF files to check the same way (e.g. assets/urdf/*.urdf)")
    ap.add_argument("--keep", help="folder for the last states and outputs (default: a temporary folder)")
    args = ap.parse_args()
    root = robots_dir()
    files = sorted(glob.glob(os.path.join(root, "**", "*.urdf"), recursive=True))
    n_corpus = len(files)
    files += [os.path.abspath(f) for f in args.extra]
    work = args.keep or tempfile.mkdtemp(prefix="armctl-corpus-")
    os.makedirs(work, exist_ok=True)
    if not args.keep:
        atexit.register(shutil.rmtree, work, True)
    rows, failures = [], []
    pin_loads = {"independent": 0, "coupled": 0}
    arm_loads = {"independent": 0, "coupled": 0}
    for seed, path in enumerate(files):
        rel = os.path.relpath(path, root) if path.startswith(root) else os.path.relpath(path)
        tags = mimic_tags(path)
        try:
            full = pin.buildModelFromUrdf(path)
        except Exception as e:  # noqa: BLE001 - any Pinocchio refusal is a row
            full = None
            pin_err = str(e).splitlines()[0][:60]
        try:
            coupled_pin = pin.buildModelFromUrdf(path, mimic=True) if tags else full
        except Exception:  # noqa: BLE001
            coupled_pin = None
        for mode in ("independent", "coupled"):
            if full is None:
                row = {"file": rel, "mode": mode, "nv": "-", "loaded": "-", "worst": 0.0, "key": "-",
                       "warnings": 0, "note": f"Pinocchio refuses: {pin_err}"}
                rc, _, err = armctl_json(args.armctl, ["inspect", "--urdf", path, "--mimic", mode, "--json"])
                row["loaded"] = "yes" if rc == 0 else "no"
                if rc != 0:
                    row["note"] += " | armctl: " + err.strip().splitlines()[-1][-60:]
                rows.append(row)
                continue
            pin_ok = mode == "independent" or not tags or coupled_pin is not None
            pin_loads[mode] += pin_ok
            try:
                res = run_file(args.armctl, path, rel, mode, full, args.samples, 1000 + seed, work, tags)
            except Exception as e:  # noqa: BLE001 - a file this script cannot compare is a failure row, not a crash
                res = {"file": rel, "mode": mode, "nv": full.nv, "loaded": "yes", "worst": float("inf"),
                       "key": "script error", "warnings": 0, "note": f"{type(e).__name__}: {str(e)[:80]}"}
            row = res
            if row["loaded"] == "yes":
                arm_loads[mode] += 1
            # Against Pinocchio's own coupled model where it builds one (M, G, nle, rnea, kinematics, J).
            if mode == "coupled" and tags and coupled_pin is not None and row["loaded"] == "yes" and row["worst"] < float("inf"):
                with open(os.path.join(work, "states.json")) as fh:
                    st = json.load(fh)
                with open(os.path.join(work, "out.json")) as fh:
                    ours = json.load(fh)["samples"]
                if joint_names(coupled_pin) != st["joints"]:
                    row["worst"], row["key"] = float("inf"), "coupled order vs pin mimic=True"
                else:
                    for s, o in zip(st["samples"], ours):
                        ref = pin_keys(coupled_pin, pin_q(coupled_pin, np.array(s["q"])), np.array(s["v"]),
                                       np.array(s["a"]), np.array(s["tau"]), st["ee_frame"], with_c=False, with_aba=False)
                        w = compare(o, ref, ["M", "G", "nle", "rnea", "ee_pos", "ee_rot", "J_ee"])
                        if w[0] > row["worst"]:
                            row["worst"], row["key"] = w[0], w[1] + " (pin mimic=True)"
                    row["note"] = (row["note"] + "; " if row["note"] else "") + "also vs pin mimic=True"
            if not tags and mode == "coupled":
                row["note"] = (row["note"] + "; " if row["note"] else "") + "no mimic joints"
            if row["loaded"] != "yes" and pin_ok:
                failures.append(f"{rel} [{mode}]: Pinocchio loads it, armctl refuses: {row['note']}")
            elif row["loaded"] != "yes" and not pin_ok:
                row["note"] = "both refuse the coupled model: " + row["note"]
            elif row["worst"] > args.tol:
                failures.append(f"{rel} [{mode}]: {row['key']} differs by {row['worst']:.3e}")
            rows.append(row)
    w = max(len(r["file"]) for r in rows)
    print(f"{'file':{w}}  {'mimic':11}  {'nv':>3}  loaded  {'worst key':24}  {'rel. error':>10}  warn  note")
    for r in rows:
        err = "-" if r["loaded"] != "yes" else f"{r['worst']:.1e}"
        print(f"{r['file']:{w}}  {r['mode']:11}  {str(r['nv']):>3}  {r['loaded']:6}  {r['key']:24}  {err:>10}  "
              f"{r['warnings']:4}  {r['note']}")
    print(
        f"\n{n_corpus} URDF files of example-robot-data + {len(files) - n_corpus} more; Pinocchio {pin.__version__} loads {pin_loads['independent']} "
        f"(mimic=True or no mimic joint: {pin_loads['coupled']}); armctl loads {arm_loads['independent']} with "
        f"--mimic independent and {arm_loads['coupled']} coupled; every key compared on {args.samples} seeded states "
        f"per file and mode, tolerance {args.tol:g}"
    )
    compared = [r for r in rows if r["loaded"] == "yes" and r["worst"] < float("inf") and r["key"] != "-"]
    if compared:
        top = max(compared, key=lambda r: r["worst"])
        print(f"worst relative error over all files and keys: {top['worst']:.1e} ({top['file']}, {top['mode']}, {top['key']})")
    if failures:
        print(f"\n{len(failures)} failures:")
        for f in failures:
            print("  " + f)
        return 1
    print("no disagreement")
    return 0


if __name__ == "__main__":
    sys.exit(main())
