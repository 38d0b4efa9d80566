//! PD plus computed feedforward (Kelly and Salgado 1994):
//! `tau = M(q_d) q_d'' + C(q_d, q_d') q_d' + G(q_d) - Kp e - Kd e'`.
//!
//! The feedforward depends on the reference only, so it can be computed offline. Assumptions: exact model;
//! `e = 0` is an equilibrium, and it is asymptotically stable when the gains dominate the model's Lipschitz and
//! Coriolis bounds (a semi-global condition, unlike PD+).

use super::{pd_feedback, Gains};
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = M(q_d) q_d'' + C(q_d, q_d') q_d' + G(q_d) - Kp e - Kd e'` (N), with `M`, `C`, `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    model.mass_matrix(ws, &r.q) * r.a
        + model.coriolis_matrix(ws, &r.q, &r.v) * r.v
        + model.gravity(ws, &r.q)
        + pd_feedback(g, q, v, r)
}
