#!/usr/bin/env python3
"""Independent cross-check of `armctl run` on the thesis scenario with SciPy.

Re-implements the thesis experiment from its equations (Table 5.1 arm, analytic inverse kinematics of the circle,
PD + gravity compensation), solves it with scipy's solve_ivp, and compares with armctl's trajectory.csv:

    python3 scripts/crosscheck_scipy.py out/thesis/trajectory.csv [--tol 1e-6] [--timing]

Exits non-zero when the largest joint-position deviation exceeds --tol. With --timing it also reports the CPU time
of solve_ivp(RK45, rtol=1e-6) on the same ODE, the figure the README compares armctl's speed with.
"""
import argparse
import csv
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

L1, L2, LC1, LC2, M1, M2, I1, I2, G = 0.25, 0.16, 0.2, 0.14, 9.5, 5.0, 4.3e-3, 6.1e-3, 9.8
P1 = M1 * LC1**2 + M2 * (L1**2 + LC2**2) + I1 + I2
P2 = M2 * L1 * LC2
P3 = M2 * LC2**2 + I2
KP = np.diag([800.0, 600.0])
KD = np.diag([140.0, 120.0])
W = 4.0 * np.pi


def reference(t):
    """q_d, q_d', q_d'' of the circle y = 0.2 + 0.075 sin 4 pi t, z = 0.2 + 0.075 cos 4 pi t (elbow down)."""
    s, c = np.sin(W * t), np.cos(W * t)
    p = np.array([0.2 + 0.075 * s, 0.2 + 0.075 * c])
    dp = np.array([0.075 * W * c, -0.075 * W * s])
    ddp = np.array([-0.075 * W * W * s, -0.075 * W * W * c])
    c2 = (p @ p - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = np.arccos(c2)
    q1 = np.arctan2(p[1], p[0]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    q = np.array([q1, q2])
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    v = np.linalg.solve(J, dp)
    w12 = v[0] + v[1]
    jdot_v = np.array([-L1 * c1 * v[0] ** 2 - L2 * c12 * w12**2, -L1 * s1 * v[0] ** 2 - L2 * s12 * w12**2])
    a = np.linalg.solve(J, ddp - jdot_v)
    return q, v, a


def gravity(q):
    g2 = G * M2 * LC2 * np.cos(q[0] + q[1])
    return np.array([G * (M1 * LC1 + M2 * L1) * np.cos(q[0]) + g2, g2])


def rhs(t, x):
    q, dq = x[:2], x[2:]
    qd, vd, _ = reference(t)
    tau = gravity(q) - KP @ (q - qd) - KD @ (dq - vd)
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array([[P1 + 2 * P2 * c2, P3 + P2 * c2], [P3 + P2 * c2, P3]])
    h = P2 * s2
    C = np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])
    ddq = np.linalg.solve(M, tau - C @ dq - gravity(q))
    return np.concatenate([dq, ddq])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("trajectory")
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--timing", action="store_true")
    args = ap.parse_args()
    with open(args.trajectory) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    q = np.array([[float(r["q1"]), float(r["q2"])] for r in rows])
    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t)
    if not sol.success:
        print("scipy failed:", sol.message)
        return 2
    dev = np.abs(sol.y[:2].T - q).max()
    e = sol.y[:2].T - np.array([reference(tt)[0] for tt in t])
    band = np.linalg.norm(e[t >= 2.0], axis=1).max()
    print(f"max |q_armctl - q_scipy| = {dev:.3e} rad over {len(t)} samples (tolerance {args.tol:g})")
    print(f"scipy steady band max |e| over [2, 5] s = {band:.5f} rad")
    if args.timing:
        start = time.process_time()
        solve_ivp(rhs, (0.0, 5.0), [0.0, 0.0, 0.0, 0.0], method="RK45", rtol=1e-6)
        print(f"scipy solve_ivp RK45 rtol 1e-6: {time.process_time() - start:.3f} s CPU")
    return 0 if dev <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
