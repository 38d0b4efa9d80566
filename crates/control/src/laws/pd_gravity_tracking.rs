//! PD with gravity compensation for tracking (the thesis's Theorem 4.1): `tau = G(q) - Kp e - Kd e'`.
//!
//! Assumptions (docs/theory.md §1): revolute joints, exact `G`, `q_d` of class C^2 with bounded `q_d'` and `q_d''`.
//! The origin `e = 0` is not an equilibrium; under the gain conditions (C0)-(C2) the error is ultimately bounded
//! in a ball that shrinks as the gains grow (`armctl certify`).

use super::{pd_feedback, Gains};
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = G(q) - Kp (q - q_d) - Kd (q' - q_d')` (N), with `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    model.gravity(ws, q) + pd_feedback(g, q, v, r)
}
