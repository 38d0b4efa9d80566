//! The Lyapunov function of the thesis (eq. 4.3.7), with the saturated cross term of docs/theory.md §1:
//!
//! `V(t, e, e') = e^T Kp e / 2 + e'^T M(q) e' / 2 + e'^T M(q) e / (alpha + |e|)`, `q = q_d(t) + e`.
//!
//! Positive definite when `Kp > M(q) / alpha^2` for all `q` (docs/theory.md §4.1).

use armctl_dynamics::{MatN, VecN};

/// The default Lyapunov parameter `alpha` (docs/theory.md §12).
pub const DEFAULT_ALPHA: f64 = 2.0;

/// `V` of eq. 4.3.7 for the proportional gain `kp` (N x N), inertia `mass = M(q)` (N x N), error `e` and error
/// rate `de` (N each), and parameter `alpha > 0`.
pub fn thesis_v<const N: usize>(
    kp: &MatN<N>,
    mass: &MatN<N>,
    e: &VecN<N>,
    de: &VecN<N>,
    alpha: f64,
) -> f64 {
    // The cross term `(M e')^T e / (alpha + |e|)`: one division, not one per joint.
    let m_de = mass * de;
    0.5 * e.dot(&(kp * e)) + 0.5 * de.dot(&m_de) + m_de.dot(e) / (alpha + e.norm())
}

/// `V1 = e^T Kp e / 2 + q'^T M(q) q' / 2`, the Takegaki-Arimoto function for set points (docs/theory.md §9.1).
pub fn set_point_v1<const N: usize>(kp: &MatN<N>, mass: &MatN<N>, e: &VecN<N>, v: &VecN<N>) -> f64 {
    0.5 * e.dot(&(kp * e)) + 0.5 * v.dot(&(mass * v))
}
