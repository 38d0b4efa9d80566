//! armctl-control: classic joint-space controllers and the desired trajectories they track.
//!
//! * [`reference`](mod@reference): desired trajectories `q_d(t)`, `q_d'(t)`, `q_d''(t)`, all exact (no finite differences):
//!   joint set point, joint sinusoid, quintic point-to-point move, and a Cartesian circle through the analytic
//!   inverse kinematics of the 2-link arm.
//! * [`laws`]: one file per control law; [`Controller`] dispatches on [`ControlLaw`].
//! * [`lyapunov`]: the Lyapunov function of the thesis (eq. 4.3.7).
//!
//! Sign convention everywhere: `e = q - q_d`, `e' = q' - q_d'`.
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod laws;
pub mod lyapunov;
pub mod reference;

pub use laws::{ControlLaw, Controller, Gains, GravityTerm};
pub use reference::{RefSample, Reference};

/// Errors of controllers and references.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A gain matrix is not symmetric positive definite.
    #[error("`{name}` must be symmetric positive definite: {reason}")]
    Gain {
        /// Which gain: `Kp` or `Kd`.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The desired path leaves the reachable workspace.
    #[error("the reference is out of reach at t = {t:.6} s: {source}")]
    Unreachable {
        /// Time of the first unreachable sample.
        t: f64,
        /// The kinematics error, naming the point.
        source: armctl_dynamics::DynamicsError,
    },
    /// The desired path passes (too near) a kinematic singularity.
    #[error("the reference passes a singularity at t = {t:.6} s: point ({y:.6}, {z:.6}) m, |det J| = {det_j:.3e} m^2 (|sin q2| = {sin_q2:.3e} < {limit:.1e})")]
    Singular {
        /// Time of the first singular sample.
        t: f64,
        /// First coordinate of the point.
        y: f64,
        /// Second coordinate of the point.
        z: f64,
        /// `|det J|` there.
        det_j: f64,
        /// `|sin q2|` there.
        sin_q2: f64,
        /// The threshold on `|sin q2|`.
        limit: f64,
    },
    /// Inverse kinematics failed along a Cartesian reference.
    #[error("inverse kinematics fails at t = {t:.6} s for the target ({:.6}, {:.6}, {:.6}) m: {reason}", target[0], target[1], target[2])]
    Ik {
        /// Time of the failing node.
        t: f64,
        /// The target position.
        target: [f64; 3],
        /// Why it failed.
        reason: String,
    },
    /// A reference parameter is invalid.
    #[error("invalid reference parameter `{name}`: {reason}")]
    Parameter {
        /// The parameter's name in the constructor that rejects it (`radius`, `duration`, `max_spacing`, ...).
        name: String,
        /// Why it is rejected.
        reason: String,
    },
}
