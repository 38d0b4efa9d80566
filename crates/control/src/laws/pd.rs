//! Plain PD control: `tau = -Kp e - Kd e'`.
//!
//! Assumptions: none on the model (it is not used). Under gravity it leaves a steady-state error of about
//! `Kp^-1 G(q*)` at a set point; it is the baseline the other laws improve on.

use super::{pd_feedback, Gains};
use crate::reference::RefSample;
use armctl_dynamics::VecN;

/// `tau = -Kp (q - q_d) - Kd (q' - q_d')` (N).
#[inline]
pub fn torque<const N: usize>(g: &Gains<N>, q: &VecN<N>, v: &VecN<N>, r: &RefSample<N>) -> VecN<N> {
    pd_feedback(g, q, v, r)
}
