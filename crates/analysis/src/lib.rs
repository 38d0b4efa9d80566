//! armctl-analysis: what Lyapunov theory guarantees for a gain choice, computed with labelled constants.
//!
//! * [`constants`]: robot constants (`lambda_m`, `lambda_M`, `k_C`, `k_g`, `G-bar`) and trajectory constants
//!   (`v_d`, `a_d`), each a [`constants::Labeled`] value: EXACT, RIGOROUS or ESTIMATE, with its method.
//! * [`certificate`]: the corrected Theorem 4.1 of docs/theory.md (§4-§6), its desired-gravity variant (§9.3),
//!   the set-point results (§9.1, §9.2), the tightenings of §7.1, §7.2 and §7.4, and the reporting rules of §11.2.
//! * [`evidence`]: the Lyapunov function's derivative along a simulated run and the count of samples that violate
//!   the proven inequality (4.4).
//! * [`tune`]: smallest certifying gain scale, scale for a target radius, pole placement on the linearised model,
//!   and the continuous Lyapunov equation.
//! * [`certify`]: `certify` for a whole scenario (applicability, the fitting result, evidence).
//! * [`check_model`]: the model properties the proof needs, checked numerically with the worst residual.
//! * [`studies`]: `check-model` and `tune` on a whole scenario (the reports behind their `--json`).
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod certificate;
pub mod certify;
pub mod check_model;
pub mod constants;
pub mod evidence;
pub mod interval;
pub mod reference_bounds;
pub mod rigorous;
pub mod sampled;
pub mod studies;
pub mod tune;

/// Errors of the analyses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// An input is invalid.
    #[error("invalid `{key}`: {reason}")]
    Invalid {
        /// The key or argument.
        key: String,
        /// Why it is rejected.
        reason: String,
    },
    /// A linear system that must be solvable is singular.
    #[error("{what} is singular")]
    Singular {
        /// What was being solved.
        what: String,
    },
}
