//! The scenario-level analyses behind `armctl check-model` and `armctl tune` (and Python's `check_model`, `tune`):
//! each takes a built [`Setup`] and returns a report whose serialisation is the command's `--json` output.

use crate::certificate::{min_scale, GainBounds, Inputs, Knobs, Variant};
use crate::check_model::{check_model, PropertyCheck};
use crate::constants::{
    fmt_sig, model_constants, model_constants_and_estimates, planar2_constants,
    trajectory_constants, RobotConstants,
};
use crate::rigorous::RigorOptions;
use crate::sampled::{SampledLoop, SampledReport};
use crate::tune::{
    characteristic_polynomial, closed_loop_matrix, eigenvalues, lyapunov_equation, place_poles,
    requested_polynomial, scale_for_r1, PolePair,
};
use crate::AnalysisError;
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::Dynamics;
use armctl_scenario::{ArmSetup, ArmVisitor, Setup};
use nalgebra::DMatrix;
use serde::Serialize;

/// Default random states per property of `check-model`.
pub const DEFAULT_SAMPLES: usize = 2000;
/// Default seed of `check-model`'s states.
pub const DEFAULT_SEED: u64 = 1;
/// Default largest measurement delay (samples) the sampled analysis of `check-model` tries.
pub const DEFAULT_MAX_DELAY: usize = 16;

/// Settings of [`check_setup`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckModelOptions {
    /// Random states per property.
    pub samples: usize,
    /// Seed of the states.
    pub seed: u64,
    /// Budget of the interval branch-and-bound of the robot constants.
    pub rigor: RigorOptions,
    /// A control rate (Hz) to analyse the sampled loop at (its stable rates, the orbit), if any.
    pub control_rate_hz: Option<f64>,
    /// Largest control delay (samples) the sampled analysis considers.
    pub max_delay: usize,
}

/// What `check-model` finds: every property with its worst residual, the robot constants, and the sampled-data
/// analysis when a control rate is given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckModelReport {
    /// The plant's name.
    pub robot: String,
    /// The property checks.
    pub checks: Vec<PropertyCheck>,
    /// The robot constants, labelled EXACT, RIGOROUS or ESTIMATE.
    pub constants: RobotConstants,
    /// The sampled-data analysis at the control rate.
    pub sampled: Option<SampledReport>,
    /// Every check passes.
    pub pass: bool,
}

/// Checks the plant of `setup` (docs/theory.md A1, A2), computes its constants and, for a control rate, analyses
/// the sampled loop.
///
/// # Errors
/// [`AnalysisError::Invalid`] naming `max_delay` or the control rate when the sampled analysis refuses it.
pub fn check_setup(
    setup: &Setup,
    opts: &CheckModelOptions,
) -> Result<CheckModelReport, AnalysisError> {
    if opts.max_delay > armctl_sim::effects::MAX_DELAY_SAMPLES {
        return Err(AnalysisError::Invalid {
            key: "max_delay".into(),
            reason: format!(
                "must be at most {} samples, got {}",
                armctl_sim::effects::MAX_DELAY_SAMPLES,
                opts.max_delay
            ),
        });
    }
    struct Visit<'a>(&'a CheckModelOptions);
    impl Visit<'_> {
        fn found<const N: usize, D: Dynamics<N>>(
            &self,
            s: &ArmSetup<N, D>,
            constants: RobotConstants,
        ) -> Result<CheckModelReport, AnalysisError> {
            let o = self.0;
            let sampled = match o.control_rate_hz {
                Some(hz) => Some(
                    SampledLoop {
                        plant: &s.plant,
                        model: s.model.as_ref().unwrap_or(&s.plant),
                        controller: s.controller,
                        reference: &*s.reference,
                        x0: (s.x0.q, s.x0.v),
                    }
                    .analyse(hz, o.max_delay)
                    .map_err(|e| AnalysisError::Invalid {
                        key: "control_rate_hz".into(),
                        reason: e.to_string(),
                    })?,
                ),
                None => None,
            };
            let checks = check_model(&s.plant, o.samples, o.seed);
            let pass = checks.iter().all(|c| c.pass);
            Ok(CheckModelReport {
                robot: s.plant.name().to_string(),
                checks,
                constants,
                sampled,
                pass,
            })
        }
    }
    impl ArmVisitor for Visit<'_> {
        type Output = Result<CheckModelReport, AnalysisError>;
        fn arm<const N: usize, D: Dynamics<N>>(self, s: &ArmSetup<N, D>) -> Self::Output {
            self.found(s, model_constants(&s.plant, &self.0.rigor))
        }
        fn planar2(self, s: &ArmSetup<2, Planar2>) -> Self::Output {
            self.found(s, planar2_constants(&s.plant))
        }
    }
    setup.visit(Visit(opts))
}

/// Settings of [`tune_setup`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TuneOptions {
    /// `alpha` of the certificate (default 2).
    pub alpha: Option<f64>,
    /// Also find the smallest scale whose ultimate bound `r1*` is at most this (rad).
    pub target_r1: Option<f64>,
    /// Place these closed-loop poles (one pair per joint) ...
    pub poles: Option<Vec<PolePair>>,
    /// ... or a critically damped pair at `-bandwidth` (rad/s) for every joint.
    pub bandwidth: Option<f64>,
    /// The joint angles of the linearisation (default: the scenario's initial `q`).
    pub at: Option<Vec<f64>>,
}

/// Pole placement on the model linearised at `q0` (docs/theory.md §11, thesis §5.4.5).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Placement {
    /// The joint angles of the linearisation.
    pub linearised_at: Vec<f64>,
    /// `Kp`, row by row.
    pub kp: Vec<Vec<f64>>,
    /// `Kd`, row by row.
    pub kd: Vec<Vec<f64>>,
    /// The closed-loop eigenvalues, `[re, im]` each.
    pub achieved_poles: Vec<[f64; 2]>,
    /// Coefficients of the achieved characteristic polynomial (highest power first).
    pub characteristic_polynomial: Vec<f64>,
    /// Coefficients of the requested one.
    pub requested_polynomial: Vec<f64>,
    /// `P` of `A_cl' P + P A_cl = -I`, row by row.
    pub lyapunov_p: Vec<Vec<f64>>,
}

/// What `tune` finds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneReport {
    /// The smallest uniform scale of the scenario's gains that certifies (docs/theory.md 11.1), if any.
    pub s_min: Option<f64>,
    /// How the robot constants were obtained.
    pub robot_constants: String,
    /// The certificate's `alpha`.
    pub alpha: f64,
    /// The requested `r1*` (rad), when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_r1: Option<f64>,
    /// The smallest scale reaching it (`null`: none does), when a target was given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub s_for_target_r1: Option<Option<f64>>,
    /// The pole placement, when poles or a bandwidth were given.
    #[serde(flatten)]
    pub placement: Option<Placement>,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// Certified gain scales of `setup`'s gains and, when asked, pole placement on its linearised plant.
///
/// # Errors
/// [`AnalysisError::Invalid`] naming `poles`, `bandwidth` or `at`; [`AnalysisError::Singular`] from the placement.
pub fn tune_setup(setup: &Setup, opts: &TuneOptions) -> Result<TuneReport, AnalysisError> {
    struct Visit<'a>(&'a TuneOptions);
    impl ArmVisitor for Visit<'_> {
        type Output = Result<TuneReport, AnalysisError>;
        fn arm<const N: usize, D: Dynamics<N>>(self, s: &ArmSetup<N, D>) -> Self::Output {
            let (rc, estimates) = model_constants_and_estimates(&s.plant, &RigorOptions::default());
            // A search that reached its budget gives valid but loose bounds: gains are designed on the estimates.
            let unconverged = estimates.is_some().then(|| {
                format!(
                    "; the rigorous search reached its budget at lambda_m >= {}, lambda_M <= {}, k_C <= {}, so the \
                     scales use the sampled estimates",
                    fmt_sig(rc.lambda_m.value),
                    fmt_sig(rc.lambda_big_m.value),
                    fmt_sig(rc.k_c.value)
                )
            });
            let rc = estimates.unwrap_or(rc);
            let how = format!(
                "lambda_m {}, lambda_M {}, k_C {} (interval branch-and-bound where it converges, else \
                 sampled){}",
                rc.lambda_m.label.name(),
                rc.lambda_big_m.label.name(),
                rc.k_c.label.name(),
                unconverged.unwrap_or_default()
            );
            tune_arm(self.0, s, rc, how)
        }
        fn planar2(self, s: &ArmSetup<2, Planar2>) -> Self::Output {
            tune_arm(self.0, s, planar2_constants(&s.plant), "closed form".into())
        }
    }
    setup.visit(Visit(opts))
}

fn invalid(key: &str, reason: String) -> AnalysisError {
    AnalysisError::Invalid {
        key: key.into(),
        reason,
    }
}

fn tune_arm<const N: usize, D: Dynamics<N>>(
    opts: &TuneOptions,
    s: &ArmSetup<N, D>,
    rc: RobotConstants,
    constants: String,
) -> Result<TuneReport, AnalysisError> {
    let tc = trajectory_constants(s.reference.exact(), 0.0, s.cfg.t_end, 5e-6);
    let inp = Inputs {
        robot: &rc,
        trajectory: &tc,
        k1_override: None,
        velocity_limit: None,
        error_range: std::f64::consts::PI,
        delta_g_bar: None,
    };
    let alpha = opts.alpha.unwrap_or(2.0);
    if !(alpha > 0.0 && alpha.is_finite()) {
        return Err(invalid("alpha", format!("must be positive, got {alpha}")));
    }
    let knobs = Knobs {
        alpha,
        ..Knobs::default()
    };
    let g = GainBounds::from_gains(&s.controller.gains);
    let s_min = min_scale(&inp, &g, &knobs, Variant::GravityTracking);
    let s_for_target_r1 = match opts.target_r1 {
        Some(t) if !(t > 0.0 && t.is_finite()) => {
            return Err(invalid("target_r1", format!("must be positive, got {t}")))
        }
        Some(t) => Some(scale_for_r1(&inp, &g, &knobs, Variant::GravityTracking, t)),
        None => None,
    };
    let pairs = match (&opts.poles, opts.bandwidth) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "poles",
                "give either poles or a bandwidth, not both".into(),
            ))
        }
        (Some(p), None) if p.len() != N => {
            return Err(invalid(
                "poles",
                format!("expected {N} pairs (one per joint), got {}", p.len()),
            ))
        }
        (Some(p), None) => Some(p.clone()),
        (None, Some(w)) if !(w > 0.0 && w.is_finite()) => {
            return Err(invalid("bandwidth", format!("must be positive, got {w}")))
        }
        (None, Some(w)) => Some(vec![PolePair::Real(-w, -w); N]),
        (None, None) => None,
    };
    let placement = match pairs {
        None => None,
        Some(pairs) => {
            let q0 = match &opts.at {
                Some(v) if v.len() != N || v.iter().any(|x| !x.is_finite()) => {
                    return Err(invalid(
                        "at",
                        format!("expected {N} finite joint angles, got {v:?}"),
                    ))
                }
                Some(v) => armctl_dynamics::VecN::<N>::from_column_slice(v),
                None => s.x0.q,
            };
            let mq = s.plant.mass_matrix(&mut s.plant.workspace(), &q0);
            let m = DMatrix::from_iterator(N, N, mq.iter().copied());
            let (kp, kd) = place_poles(&m, &pairs)?;
            let acl = closed_loop_matrix(&m, &kp, &kd)?;
            let achieved = eigenvalues(&acl);
            let p = lyapunov_equation(&acl, &DMatrix::identity(2 * N, 2 * N))?;
            Some(Placement {
                linearised_at: q0.iter().copied().collect(),
                kp: rows(&kp),
                kd: rows(&kd),
                achieved_poles: achieved.iter().map(|z| [z.re, z.im]).collect(),
                characteristic_polynomial: characteristic_polynomial(&acl),
                requested_polynomial: requested_polynomial(&pairs),
                lyapunov_p: rows(&p),
            })
        }
    };
    Ok(TuneReport {
        s_min,
        robot_constants: constants,
        alpha,
        target_r1: opts.target_r1,
        s_for_target_r1,
        placement,
    })
}
