//! PD plus feedforward (Chen et al.; Paden and Panja's PD+):
//! `tau = M(q) q_d'' + C(q, q') q_d' + G(q) - Kp e - Kd e'`.
//!
//! Assumptions: exact model and Christoffel `C`. The closed loop is `M e'' + (C + Kd) e' + Kp e = 0`, so `e = 0` is
//! an equilibrium and the error converges to zero for any SPD gains (`V = e'^T M e' / 2 + e^T Kp e / 2`).

use super::{pd_feedback, Gains};
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = M(q) q_d'' + C(q, q') q_d' + G(q) - Kp e - Kd e'` (N), with `M`, `C`, `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    model.mass_matrix(ws, q) * r.a
        + model.coriolis_matrix(ws, q, v) * r.v
        + model.gravity(ws, q)
        + pd_feedback(g, q, v, r)
}
