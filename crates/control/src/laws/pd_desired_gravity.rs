//! PD with desired gravity compensation: `tau = G(q_d) - Kp e - Kd e'`.
//!
//! Gravity is evaluated on the reference, so it can be precomputed along the path. Not covered by Theorem 4.1:
//! at a set point it needs `lambda_min(Kp) > k_g` (a unique equilibrium; Kelly 1997, docs/theory.md §9.2), and in
//! tracking the certificate of docs/theory.md §9.3.

use super::{pd_feedback, Gains};
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = G(q_d) - Kp (q - q_d) - Kd (q' - q_d')` (N), with `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    model.gravity(ws, &r.q) + pd_feedback(g, q, v, r)
}
