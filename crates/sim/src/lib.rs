//! armctl-sim: the simulation engine, closed-loop simulation of a robot arm under a joint-space controller. Scenario
//! and sweep files, the configuration layer over it, are `armctl-scenario`.
//!
//! * [`ode`]: RK4 and adaptive Dormand-Prince 5(4) with dense output.
//! * [`radau`], [`bdf`]: the implicit methods for stiff closed loops (Radau IIA of order 5, variable-order NDF).
//! * [`closed_loop`]: plant + controller + reference, continuous or sampled (zero-order hold) control,
//!   the recorder, divergence detection.
//! * [`trajectory`]: the recorded samples (columnar, preallocated).
//! * [`format`](mod@format): numbers for people ([`format::sig`]) and for files ([`format::round_trip`]).
//! * [`metrics`]: settling times, steady-state band, peak torques.
//! * [`effects`]: saturation, sensors, delay, two-rate control, friction, elasticity, model error.
//! * [`stick`]: the sticking band of exact-sign Coulomb friction.
//! * [`helper`]: the helper thread a lone run records on while it integrates, and the queue between them.
//! * [`watch`]: progress of a run and a way to stop it from another thread (a stop request, a deadline).
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod bdf;
pub mod closed_loop;
pub mod effects;
pub mod format;
pub mod helper;
mod implicit;
pub mod metrics;
pub mod ode;
pub mod radau;
pub mod stick;
#[cfg(test)]
mod test_state;
pub mod trajectory;
pub mod watch;

pub use closed_loop::{
    simulate, ArmState, ClosedLoop, ControlTiming, Integrator, RunOptions, SimConfig, SimStats,
};
pub use implicit::ImplicitOptions;
pub use metrics::Metrics;
pub use ode::AdaptiveOptions;
pub use trajectory::{ReferenceGrid, Trajectory};
pub use watch::Watch;

/// Errors of a simulation run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A simulation setting is invalid.
    #[error("invalid setting `{key}`: {reason}")]
    InvalidConfig {
        /// The scenario key (`simulation.dt`, ...).
        key: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The state or torque became non-finite or exceeded the blow-up limit.
    #[error("simulation diverged at t = {t:.6} s: {reason}; state (q then q') = {state:?}")]
    Diverged {
        /// Time of the first bad sample.
        t: f64,
        /// The state there (q then q').
        state: Vec<f64>,
        /// What went wrong.
        reason: String,
    },
    /// The integrator failed.
    #[error(transparent)]
    Ode(#[from] ode::OdeError),
    /// The integrator failed on a plant with exact-sign Coulomb friction and the sticking band off
    /// ([`stick`]), its likely cause: a joint that comes to rest makes the sign flip at every step (without the band
    /// the ODE has no sticking state), so the steps shrink until they fail.
    #[error(
        "{source}; the likely cause: the joints {joints} have Coulomb friction with the exact sign (`{key}` = 0), \
         with the sticking band off (`simulation.stick_velocity` = 0), which an ODE solver cannot hold at rest (as a \
         joint sticks, the friction flips sign at every step); set `simulation.stick_velocity` to a band (default \
         1e-3 rad/s) to let joints stick, or `{key}` to a smoothing velocity (e.g. 1e-3 rad/s, friction = \
         Fc tanh(v / eps))"
    )]
    CoulombChatter {
        /// The integrator's error.
        source: ode::OdeError,
        /// The joints with Coulomb friction, comma-separated.
        joints: String,
        /// The scenario key of the smoothing velocity.
        key: String,
    },
    /// The reference is not defined over the horizon.
    #[error(transparent)]
    Reference(#[from] armctl_control::ControlError),
    /// A watched run was stopped before its end (see [`watch::Watch`]).
    #[error("{}", stopped_message(*.t, *.reason))]
    Stopped {
        /// The simulated time reached (s).
        t: f64,
        /// A stop request or the deadline.
        reason: watch::StopReason,
    },
}

fn stopped_message(t: f64, reason: watch::StopReason) -> String {
    match reason {
        watch::StopReason::Requested => format!("the run was stopped at t = {t:.6} s"),
        watch::StopReason::Deadline => {
            format!("the run took longer than its time budget and was stopped at t = {t:.6} s")
        }
    }
}
