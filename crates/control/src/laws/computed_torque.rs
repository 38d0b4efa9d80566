//! Computed torque (inverse dynamics, feedback linearisation):
//! `tau = M(q) (q_d'' - Kp e - Kd e') + C(q, q') q' + G(q)`.
//!
//! Assumptions: exact model, no friction. The closed loop is linear and decoupled, `e'' + Kd e' + Kp e = 0`,
//! so `Kp`, `Kd` here are in 1/s^2 and 1/s (an acceleration-level design), not N m/rad.

use super::Gains;
use crate::reference::RefSample;
use armctl_dynamics::{Dynamics, VecN};

/// `tau = M(q) (q_d'' - Kp e - Kd e') + C(q, q') q' + G(q)` (N), with `M`, `C`, `G` from `model`.
#[inline]
pub fn torque<const N: usize, D: Dynamics<N>>(
    g: &Gains<N>,
    model: &D,
    ws: &mut D::Workspace,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    let a_cmd = r.a - g.kp * (q - r.q) - g.kd * (v - r.v);
    model.mass_matrix(ws, q) * a_cmd + model.nonlinear_effects(ws, q, v)
}
