//! PD with gravity compensation for regulation (Takegaki and Arimoto 1981): `tau = G(q) - Kp e - Kd q'`.
//!
//! Assumptions: a constant set point `q_d`; exact `G`. Then `V1 = e^T Kp e / 2 + q'^T M q' / 2` has
//! `V1' = -q'^T Kd q'` and LaSalle gives global asymptotic stability for any SPD gains (docs/theory.md §9.1).
//! The damping acts on `q'`, not on `e'`: with a moving reference this law lags behind it.

use super::Gains;
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = G(q) - Kp (q - q_d) - Kd q'` (N), with `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    model.gravity(ws, q) - g.kp * (q - r.q) - g.kd * v
}
