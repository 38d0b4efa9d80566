//! Desired trajectories: `q_d(t)`, `q_d'(t)` and `q_d''(t)`, all in closed form.

mod cartesian;
mod circle;
mod joint;
mod table;

pub use cartesian::{circle_ik_table, CircleSpec};
pub use circle::{CircleParams, PlanarCircle};
pub use joint::{JointSetPoint, JointSinusoid, Quintic};
pub use table::Tabulated;

use crate::ControlError;
use armctl_dynamics::VecN;

/// One sample of a desired trajectory (each of length N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample<const N: usize> {
    /// Desired joint positions `q_d` (rad).
    pub q: VecN<N>,
    /// Desired joint velocities `q_d'` (rad/s).
    pub v: VecN<N>,
    /// Desired joint accelerations `q_d''` (rad/s^2).
    pub a: VecN<N>,
}

/// A desired joint trajectory.
pub trait Reference<const N: usize>: Send + Sync {
    /// The desired state at time `t` (s).
    fn sample(&self, t: f64) -> RefSample<N>;

    /// Whether `q_d` is constant (a regulation task rather than tracking).
    fn is_set_point(&self) -> bool {
        false
    }

    /// One-line human description (for reports).
    fn describe(&self) -> String;

    /// Checks that the reference is defined on `[t0, t1]` (reachable, away from singularities).
    ///
    /// # Errors
    /// [`ControlError::Unreachable`] or [`ControlError::Singular`] naming the first bad time and point.
    fn validate(&self, _t0: f64, _t1: f64) -> Result<(), ControlError> {
        Ok(())
    }

    /// The period of a periodic reference (s), if any.
    fn period(&self) -> Option<f64> {
        None
    }
}
