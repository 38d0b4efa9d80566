//! Joint-space control laws, one file each. Every law returns the joint torque `tau` (N) from the measured
//! state `(q, q')`, the reference sample `(q_d, q_d', q_d'')` and the controller's own model of the arm (which may
//! differ from the simulated plant). `e = q - q_d`, `e' = q' - q_d'`.

pub mod computed_torque;
pub mod pd;
pub mod pd_computed_feedforward;
pub mod pd_desired_gravity;
pub mod pd_feedforward;
pub mod pd_gravity;
pub mod pd_gravity_tracking;

use crate::reference::RefSample;
use crate::ControlError;
use armctl_dynamics::{Dynamics, MatN, VecN};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Proportional and derivative gains, each symmetric positive definite (N x N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains<const N: usize> {
    /// Proportional gain `Kp` (N m/rad).
    pub kp: MatN<N>,
    /// Derivative gain `Kd` (N m s/rad).
    pub kd: MatN<N>,
}

impl<const N: usize> Gains<N> {
    /// Validates and stores the gains.
    ///
    /// # Errors
    /// [`ControlError::Gain`] naming `Kp` or `Kd` when a matrix is not finite, not symmetric
    /// or not positive definite.
    pub fn new(kp: MatN<N>, kd: MatN<N>) -> Result<Self, ControlError> {
        check_spd("Kp", &kp)?;
        check_spd("Kd", &kd)?;
        Ok(Self { kp, kd })
    }

    /// Diagonal gains `Kp = diag(kp)`, `Kd = diag(kd)`.
    ///
    /// # Errors
    /// As [`Gains::new`]: every entry must be positive.
    pub fn diagonal(kp: &VecN<N>, kd: &VecN<N>) -> Result<Self, ControlError> {
        Self::new(MatN::from_diagonal(kp), MatN::from_diagonal(kd))
    }

    /// Both gains multiplied by `s`.
    pub fn scaled(&self, s: f64) -> Self {
        Self {
            kp: self.kp * s,
            kd: self.kd * s,
        }
    }
}

fn check_spd<const N: usize>(name: &str, m: &MatN<N>) -> Result<(), ControlError> {
    let err = |reason: String| ControlError::Gain {
        name: name.to_string(),
        reason,
    };
    if m.iter().any(|x| !x.is_finite()) {
        return Err(err("entries must be finite".into()));
    }
    let asym = (m - m.transpose()).amax();
    if asym > 1e-12 * m.amax().max(1.0) {
        return Err(err(format!(
            "not symmetric (largest |K - K^T| entry {asym:.3e})"
        )));
    }
    if let Some(j) = (0..N).find(|&j| m[(j, j)] <= 0.0) {
        return Err(err(format!(
            "entry for joint {} is {} (gains must be positive)",
            j + 1,
            m[(j, j)]
        )));
    }
    if m.cholesky().is_none() {
        return Err(err(
            "not positive definite (Cholesky factorisation fails)".into()
        ));
    }
    Ok(())
}

/// The classic joint-space control laws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControlLaw {
    /// [`pd`]: `tau = -Kp e - Kd e'`.
    Pd,
    /// [`pd_gravity`] (Takegaki-Arimoto, set point): `tau = G(q) - Kp e - Kd q'`.
    PdGravity,
    /// [`pd_gravity_tracking`] (thesis Theorem 4.1): `tau = G(q) - Kp e - Kd e'`.
    PdGravityTracking,
    /// [`pd_desired_gravity`]: `tau = G(q_d) - Kp e - Kd e'`.
    PdDesiredGravity,
    /// [`pd_feedforward`] (Chen et al.): `tau = M(q) q_d'' + C(q, q') q_d' + G(q) - Kp e - Kd e'`.
    PdFeedforward,
    /// [`pd_computed_feedforward`] (Kelly-Salgado):
    /// `tau = M(q_d) q_d'' + C(q_d, q_d') q_d' + G(q_d) - Kp e - Kd e'`.
    PdComputedFeedforward,
    /// [`computed_torque`]: `tau = M(q) (q_d'' - Kp e - Kd e') + C(q, q') q' + G(q)`.
    ComputedTorque,
}

impl ControlLaw {
    /// Every law, in documentation order.
    pub const ALL: [ControlLaw; 7] = [
        ControlLaw::Pd,
        ControlLaw::PdGravity,
        ControlLaw::PdGravityTracking,
        ControlLaw::PdDesiredGravity,
        ControlLaw::PdFeedforward,
        ControlLaw::PdComputedFeedforward,
        ControlLaw::ComputedTorque,
    ];

    /// The kebab-case name used in scenario files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ControlLaw::Pd => "pd",
            ControlLaw::PdGravity => "pd-gravity",
            ControlLaw::PdGravityTracking => "pd-gravity-tracking",
            ControlLaw::PdDesiredGravity => "pd-desired-gravity",
            ControlLaw::PdFeedforward => "pd-feedforward",
            ControlLaw::PdComputedFeedforward => "pd-computed-feedforward",
            ControlLaw::ComputedTorque => "computed-torque",
        }
    }

    /// The control law as a formula.
    pub fn formula(self) -> &'static str {
        match self {
            ControlLaw::Pd => "tau = -Kp e - Kd e'",
            ControlLaw::PdGravity => "tau = G(q) - Kp e - Kd q'",
            ControlLaw::PdGravityTracking => "tau = G(q) - Kp e - Kd e'",
            ControlLaw::PdDesiredGravity => "tau = G(q_d) - Kp e - Kd e'",
            ControlLaw::PdFeedforward => "tau = M(q) q_d'' + C(q,q') q_d' + G(q) - Kp e - Kd e'",
            ControlLaw::PdComputedFeedforward => {
                "tau = M(q_d) q_d'' + C(q_d,q_d') q_d' + G(q_d) - Kp e - Kd e'"
            }
            ControlLaw::ComputedTorque => "tau = M(q) (q_d'' - Kp e - Kd e') + C(q,q') q' + G(q)",
        }
    }
}

/// Where a law evaluates its gravity model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GravityTerm {
    /// `G(q)` at the measured position.
    Measured,
    /// `G(q_d)` at the desired position.
    Desired,
}

impl ControlLaw {
    /// Where the law evaluates `G`, or `None` for a law without gravity compensation (`pd`).
    pub fn gravity_term(self) -> Option<GravityTerm> {
        match self {
            ControlLaw::Pd => None,
            ControlLaw::PdGravity
            | ControlLaw::PdGravityTracking
            | ControlLaw::PdFeedforward
            | ControlLaw::ComputedTorque => Some(GravityTerm::Measured),
            ControlLaw::PdDesiredGravity | ControlLaw::PdComputedFeedforward => {
                Some(GravityTerm::Desired)
            }
        }
    }
}

impl fmt::Display for ControlLaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControlLaw {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControlLaw::ALL
            .into_iter()
            .find(|law| law.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = ControlLaw::ALL.iter().map(|l| l.name()).collect();
                format!(
                    "unknown controller `{s}`; expected one of: {}",
                    names.join(", ")
                )
            })
    }
}

/// A control law with its gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller<const N: usize> {
    /// Which law.
    pub law: ControlLaw,
    /// Its gains.
    pub gains: Gains<N>,
}

impl<const N: usize> Controller<N> {
    /// Joint torque `tau` (N) for the measured `q`, `v` (N each) and the reference sample `r`, computed with
    /// `model` (the controller's model of the arm) and its workspace `ws`.
    #[inline]
    pub fn torque<D: Dynamics<N>>(
        &self,
        model: &D,
        ws: &mut D::Workspace,
        q: &VecN<N>,
        v: &VecN<N>,
        r: &RefSample<N>,
    ) -> VecN<N> {
        let g = &self.gains;
        match self.law {
            ControlLaw::Pd => pd::torque(g, q, v, r),
            ControlLaw::PdGravity => pd_gravity::torque(g, model, ws, q, v, r),
            ControlLaw::PdGravityTracking => pd_gravity_tracking::torque(g, model, ws, q, v, r),
            ControlLaw::PdDesiredGravity => pd_desired_gravity::torque(g, model, ws, q, v, r),
            ControlLaw::PdFeedforward => pd_feedforward::torque(g, model, ws, q, v, r),
            ControlLaw::PdComputedFeedforward => {
                pd_computed_feedforward::torque(g, model, ws, q, v, r)
            }
            ControlLaw::ComputedTorque => computed_torque::torque(g, model, ws, q, v, r),
        }
    }
}

/// `-Kp e - Kd e'`, the feedback part shared by every law.
#[inline]
pub(crate) fn pd_feedback<const N: usize>(
    g: &Gains<N>,
    q: &VecN<N>,
    v: &VecN<N>,
    r: &RefSample<N>,
) -> VecN<N> {
    -(g.kp * (q - r.q)) - g.kd * (v - r.v)
}
