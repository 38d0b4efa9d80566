//! Desired trajectories: `q_d(t)`, `q_d'(t)` and `q_d''(t)`, all in closed form.

mod cartesian;
mod circle;
mod joint;
mod table;

pub use cartesian::{circle_ik_table, circles_ik_table, CircleSpec};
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

/// The closed form of a reference, for analyses that evaluate it in their own arithmetic (the rigorous trajectory
/// constants of docs/theory.md §8.4 evaluate it over intervals of time).
#[derive(Debug, Clone, PartialEq)]
pub enum Analytic<const N: usize> {
    /// `q_d` constant.
    SetPoint,
    /// `q_d,i = offset_i + amplitude_i sin(2 pi frequency_i t + phase_i)`.
    Sinusoid {
        /// Offsets (rad).
        offset: VecN<N>,
        /// Amplitudes (rad).
        amplitude: VecN<N>,
        /// Frequencies (Hz).
        frequency_hz: VecN<N>,
        /// Phases (rad).
        phase: VecN<N>,
    },
    /// `q_d = start + (goal - start) s(tau)`, `s = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = (t - t_start) / duration`
    /// clamped to [0, 1].
    Quintic {
        /// Start (rad).
        start: VecN<N>,
        /// Goal (rad).
        goal: VecN<N>,
        /// Start time (s).
        t_start: f64,
        /// Duration (s).
        duration: f64,
    },
    /// The 2-link arm's circle `p_d = center + radius (sin phi, cos phi)`, `phi = 2 pi frequency t + phase`, through
    /// the analytic inverse kinematics with links `l1`, `l2` (only for `N = 2`).
    PlanarCircle {
        /// First link length (m).
        l1: f64,
        /// Second link length (m).
        l2: f64,
        /// Centre `(y, z)` (m).
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
        /// Turns per second.
        frequency_hz: f64,
        /// Phase at t = 0 (rad).
        phase: f64,
        /// The `q2 < 0` branch.
        elbow_up: bool,
    },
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

    /// The closed form, when the reference has one that analyses can evaluate themselves (`None`: only samples,
    /// e.g. inverse kinematics solved numerically or a table).
    fn analytic(&self) -> Option<Analytic<N>> {
        None
    }
}
