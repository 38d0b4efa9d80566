#!/usr/bin/env python3
"""Independent cross-check of armctl with MuJoCo, and the peer timing the README quotes.

Builds the thesis arm (Table 5.1) in MJCF: two hinges about the world x axis, the arm in the y-z plane, gravity
along -z. A Python controller (the thesis's PD + gravity compensation, reference by the analytic inverse
kinematics of the circle) sets the joint torques before every mj_step (RK4, 0.1 ms), so the control is sampled at
10 kHz with a zero-order hold. Compare with

    armctl run --control-rate 10000 --integrator rk4 --dt 1e-4 --no-figures --out out/mj

    python3 scripts/crosscheck_mujoco.py out/mj/trajectory.csv [--tol 1e-6]

It prints the largest joint-position deviation over the 1 ms samples and the CPU time of the MuJoCo loop.
"""
import argparse
import csv
import sys
import time

import mujoco
import numpy as np

L1, L2, LC1, LC2, M1, M2, I1, I2, G = 0.25, 0.16, 0.2, 0.14, 9.5, 5.0, 4.3e-3, 6.1e-3, 9.8
KP = np.array([800.0, 600.0])
KD = np.array([140.0, 120.0])
W = 4.0 * np.pi
DT = 1e-4

MJCF = f"""
<mujoco model="thesis-planar2">
  <option timestep="{DT}" integrator="RK4" gravity="0 0 -{G}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="1 0 0"/>
      <inertial pos="0 {LC1} 0" mass="{M1}" diaginertia="{I1} {I1} {I1}"/>
      <body name="link2" pos="0 {L1} 0">
        <joint name="j2" type="hinge" axis="1 0 0"/>
        <inertial pos="0 {LC2} 0" mass="{M2}" diaginertia="{I2} {I2} {I2}"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" gear="1"/>
    <motor joint="j2" gear="1"/>
  </actuator>
</mujoco>
"""


def reference(t):
    s, c = np.sin(W * t), np.cos(W * t)
    p = np.array([0.2 + 0.075 * s, 0.2 + 0.075 * c])
    dp = np.array([0.075 * W * c, -0.075 * W * s])
    c2 = (p @ p - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = np.arccos(c2)
    q1 = np.arctan2(p[1], p[0]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    return np.array([q1, q2]), np.linalg.solve(J, dp)


def gravity(q):
    g2 = G * M2 * LC2 * np.cos(q[0] + q[1])
    return np.array([G * (M1 * LC1 + M2 * L1) * np.cos(q[0]) + g2, g2])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("trajectory", nargs="?")
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--t-end", type=float, default=5.0)
    args = ap.parse_args()
    model = mujoco.MjModel.from_xml_string(MJCF)
    data = mujoco.MjData(model)
    steps = int(round(args.t_end / DT))
    record = int(round(1e-3 / DT))
    qs = [data.qpos.copy()]
    start = time.process_time()
    for k in range(steps):
        q, v = data.qpos, data.qvel
        qd, vd = reference(k * DT)
        data.ctrl[:] = gravity(q) - KP * (q - qd) - KD * (v - vd)
        mujoco.mj_step(model, data)
        if (k + 1) % record == 0:
            qs.append(data.qpos.copy())
    cpu = time.process_time() - start
    qs = np.array(qs)
    print(f"MuJoCo {mujoco.__version__}: {steps} RK4 steps of {DT} s with a Python controller: {cpu:.3f} s CPU")
    if args.trajectory is None:
        return 0
    with open(args.trajectory) as f:
        rows = list(csv.DictReader(f))
    q_armctl = np.array([[float(r["q1"]), float(r["q2"])] for r in rows])
    n = min(len(q_armctl), len(qs))
    dev = np.abs(q_armctl[:n] - qs[:n]).max()
    print(f"max |q_armctl - q_mujoco| = {dev:.3e} rad over {n} samples (tolerance {args.tol:g})")
    return 0 if dev <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
