//! `certify` for a whole scenario: applicability (A1-A5), the result that fits the controller and reference,
//! constants, certificate, initial-state bounds, tightenings, and (optionally) simulation evidence.

use crate::certificate::{
    certify_desired_gravity, certify_tracking, desired_gravity_set_point, initial_bounds,
    level_set, optimize_knobs, takegaki_arimoto, velocity_rebound, Certificate, GainBounds,
    InitialBounds, Inputs, Knobs, SetPointResult, Status, Tightening, Variant,
};
use crate::constants::{
    planar2_constants, planar2_delta_g_bar, planar2_k1_tight, planar2_min_det_j,
    trajectory_constants, Label, Labeled, RobotConstants, TrajectoryConstants,
};
use crate::evidence::{check_run, Evidence, Series, SetPointFunction, Stated};
use armctl_control::lyapunov::thesis_v;
use armctl_control::ControlLaw;
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::{Dynamics, JointType};
use armctl_scenario::{ArmSetup, ArmVisitor, Scenario};
use armctl_sim::Trajectory;
use serde::Serialize;

/// Options of `armctl certify`.
#[derive(Debug, Clone, PartialEq)]
pub struct CertifyOptions {
    /// Knobs (default docs/theory.md §12's).
    pub knobs: Knobs,
    /// Search the knobs on a grid for the smallest `r1*`.
    pub optimize: bool,
    /// Run the scenario and compare.
    pub simulate: bool,
    /// Velocity limit for the VACUOUS test (rad/s).
    pub velocity_limit: Option<f64>,
    /// Sampling interval of the trajectory constants (s).
    pub trajectory_dt: f64,
    /// Branch-and-bound budget of the rigorous robot constants of URDF/DH arms.
    pub rigor: crate::rigorous::RigorOptions,
}

impl Default for CertifyOptions {
    fn default() -> Self {
        Self {
            knobs: Knobs::default(),
            optimize: false,
            simulate: false,
            velocity_limit: None,
            trajectory_dt: 5e-6,
            rigor: crate::rigorous::RigorOptions::default(),
        }
    }
}

/// One applicability check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Assumption {
    /// `A1` .. `A5`.
    pub name: String,
    /// What it requires.
    pub requirement: String,
    /// Whether it holds.
    pub holds: bool,
    /// Why not, or how it was checked.
    pub detail: String,
}

/// The constants as reported (`constants` in certificate.json).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(non_snake_case)]
pub struct ConstantsReport {
    /// `lambda_m`.
    pub lambda_m: Labeled,
    /// `lambda_M`.
    pub lambda_M: Labeled,
    /// `k_C`.
    pub k_C: Labeled,
    /// `k_g`.
    pub k_g: Labeled,
    /// `G-bar`.
    pub G_bar: Labeled,
    /// `v_d`.
    pub v_d: Labeled,
    /// `a_d`.
    pub a_d: Labeled,
    /// `K1`.
    pub K1: Labeled,
    /// `K2`.
    pub K2: Labeled,
    /// `K4`.
    pub K4: Labeled,
    /// `K5`.
    pub K5: Labeled,
    /// `K6`.
    pub K6: Labeled,
    /// `Delta G-bar` (desired-gravity tracking only).
    pub Delta_G_bar: Option<Labeled>,
}

/// Everything `armctl certify` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CertifyReport {
    /// Scenario name.
    pub scenario: String,
    /// Control law.
    pub controller: String,
    /// Which result of docs/theory.md applies.
    pub result: String,
    /// The verdict.
    pub status: Status,
    /// Proved but useless (see `vacuous_reasons`).
    pub vacuous: bool,
    /// Why vacuous.
    pub vacuous_reasons: Vec<String>,
    /// What exactly is certified, in words.
    pub statements: Vec<String>,
    /// Reasons for NOT APPLICABLE / NOT CERTIFIED.
    pub reasons: Vec<String>,
    /// A1-A5.
    pub applicability: Vec<Assumption>,
    /// Knobs used.
    pub knobs: Knobs,
    /// Gain bounds used.
    pub gains: Option<GainBounds>,
    /// Constants with labels.
    pub constants: Option<ConstantsReport>,
    /// The certificate numbers (tracking results that pass).
    pub certificate: Option<crate::certificate::Bounds>,
    /// Conditions with margins.
    pub conditions: Vec<crate::certificate::Condition>,
    /// Smallest uniform gain scale that passes every condition.
    pub min_scale: Option<f64>,
    /// The binding conditions: those that fail first when both gains are scaled below `min_scale`.
    pub binding: Vec<String>,
    /// Bounds for the scenario's initial state.
    pub initial: Option<InitialBounds>,
    /// Tightened bounds, each with its method.
    pub tightenings: Vec<Tightening>,
    /// Set-point results (§9.1, §9.2), when the reference is a set point.
    pub set_point: Option<SetPointResult>,
    /// Along a Cartesian path: the smallest `|det J|` (closed-form arm), or the smallest manipulability
    /// `prod sigma_k(J_p)` of the tip's position Jacobian (URDF/DH arms; equal to `|det J|` for a square task).
    pub min_det_j: Option<f64>,
    /// Simulation evidence (not a proof).
    pub simulation: Option<Evidence>,
    /// The full tracking certificate (for the JSON and figures).
    #[serde(skip)]
    pub full: Option<Certificate>,
    /// Per-sample series of the simulation (figures).
    #[serde(skip)]
    pub series: Option<Series>,
}

fn constants_report(
    rc: &RobotConstants,
    tc: &TrajectoryConstants,
    c: &Certificate,
) -> ConstantsReport {
    ConstantsReport {
        lambda_m: rc.lambda_m.clone(),
        lambda_M: rc.lambda_big_m.clone(),
        k_C: rc.k_c.clone(),
        k_g: rc.k_g.clone(),
        G_bar: rc.g_bar.clone(),
        v_d: tc.v_d.clone(),
        a_d: tc.a_d.clone(),
        K1: c.derived.k1.clone(),
        K2: c.derived.k2.clone(),
        K4: c.derived.k4.clone(),
        K5: c.derived.k5.clone(),
        K6: c.derived.k6.clone(),
        Delta_G_bar: c.derived.delta_g_bar.clone(),
    }
}

/// Certifies the scenario `sc` (already validated by building it).
///
/// ```
/// use armctl_analysis::certify::{certify_scenario, CertifyOptions};
/// let r = certify_scenario(&armctl_scenario::Scenario::thesis(), &CertifyOptions::default())?;
/// assert_eq!(r.status.name(), "CERTIFIED");
/// assert!((r.certificate.unwrap().e_star - 1.5427).abs() < 1e-3);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// Any error of building the scenario or of the evidence simulation.
pub fn certify_scenario(
    sc: &Scenario,
    opts: &CertifyOptions,
) -> Result<CertifyReport, armctl_scenario::ScenarioError> {
    sc.build()?.visit(CertifyVisit { sc, opts })
}

/// [`certify_scenario`] on the concrete setup: the closed-form arm with its EXACT constants and planar
/// tightenings, any other arm with the interval branch-and-bound and sampled tightenings.
struct CertifyVisit<'a> {
    sc: &'a Scenario,
    opts: &'a CertifyOptions,
}

impl ArmVisitor for CertifyVisit<'_> {
    type Output = Result<CertifyReport, armctl_scenario::ScenarioError>;

    fn arm<const N: usize, D: Dynamics<N>>(self, s: &ArmSetup<N, D>) -> Self::Output {
        let (sc, opts) = (self.sc, self.opts);
        let tc = trajectory_constants(s.reference.exact(), 0.0, s.cfg.t_end, opts.trajectory_dt);
        let (rc, estimates) =
            crate::constants::model_constants_and_estimates(&s.plant, &opts.rigor);
        let cartesian = matches!(
            sc.reference,
            armctl_scenario::ReferenceSection::Circle { .. }
                | armctl_scenario::ReferenceSection::CartesianCircle { .. }
        );
        let (plant, reference) = (&s.plant, s.reference.exact());
        let (rc_tube, tc_tube, tc_k1) = (rc.clone(), tc.clone(), tc.clone());
        let extras = Extras {
            delta_g_bar: None,
            min_det_j: cartesian
                .then(|| {
                    crate::constants::min_manipulability(plant, reference, 0.0, s.cfg.t_end, 1e-4)
                })
                .flatten(),
            k1_tight: Some(Box::new(move || {
                crate::constants::sampled_k1_tight(
                    plant,
                    reference,
                    &tc_k1,
                    crate::constants::Sampling {
                        time: 400,
                        points: 400,
                        seed: 7,
                    },
                )
            })),
            tube: Some(Box::new(move |e| {
                crate::constants::sampled_tube_constants(
                    plant,
                    reference,
                    &rc_tube,
                    &tc_tube,
                    e,
                    crate::constants::Sampling {
                        time: 100,
                        points: 20,
                        seed: 11,
                    },
                )
            })),
            rc,
            estimates,
            closed_form: false,
        };
        certify_arm(sc, s, tc, extras, opts)
    }

    fn planar2(self, s: &ArmSetup<2, Planar2>) -> Self::Output {
        let (sc, opts) = (self.sc, self.opts);
        let reference = s.reference.exact();
        let tc = trajectory_constants(reference, 0.0, s.cfg.t_end, opts.trajectory_dt);
        let rc = planar2_constants(&s.plant);
        let circle = matches!(
            sc.reference,
            armctl_scenario::ReferenceSection::Circle { .. }
        );
        let (rc_tube, tc_tube) = (rc.clone(), tc.clone());
        let (rc_k1, tc_k1) = (rc.clone(), tc.clone());
        let arm = &s.plant;
        let extras = Extras {
            delta_g_bar: Some(planar2_delta_g_bar(arm, reference, &tc)),
            k1_tight: Some(Box::new(move || {
                (
                    planar2_k1_tight(arm, reference, &rc_k1, &tc_k1, 4000, 2000),
                    "sup over a (t, q2) grid with Lipschitz inflation".to_string(),
                )
            })),
            min_det_j: circle.then(|| planar2_min_det_j(arm, reference, 0.0, s.cfg.t_end, 1e-4)),
            tube: Some(Box::new(move |e| {
                crate::constants::planar2_tube_constants(
                    arm, reference, &rc_tube, &tc_tube, e, 8000, 400,
                )
            })),
            rc,
            estimates: None,
            closed_form: true,
        };
        certify_arm(sc, s, tc, extras, opts)
    }
}

/// Robot constants and `K1` over the tube `|e| <= E`, as a function of `E`.
type TubeConstants<'a> = Box<dyn Fn(f64) -> (RobotConstants, f64) + 'a>;

/// `K1_tight` and how it was computed, evaluated only when the certificate uses it (the tracking variant).
type K1Tight<'a> = Box<dyn Fn() -> (f64, String) + 'a>;

/// What the closed-form arm adds to a certificate (exact constants and the planar tightenings).
struct Extras<'a> {
    rc: RobotConstants,
    /// The sampled ESTIMATEs the certificate falls back to when `rc`'s RIGOROUS bounds (a search that reached its
    /// budget) do not certify the gains.
    estimates: Option<RobotConstants>,
    delta_g_bar: Option<Labeled>,
    k1_tight: Option<K1Tight<'a>>,
    min_det_j: Option<f64>,
    tube: Option<TubeConstants<'a>>,
    closed_form: bool,
}

/// Every scenario key that takes the loop outside the theorem's plant or law (A3, docs/theory.md §13), with why; and
/// the notes of what a result admits (viscous damping at set points, docs/theory.md 9.1 and 9.2).
fn a3_breaches<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    admits_viscous: bool,
) -> (Vec<(String, String)>, Vec<String>) {
    let (mut out, mut admitted) = effect_breaches(sc, admits_viscous);
    robot_friction_breaches(sc, s, admits_viscous, &mut out, &mut admitted);
    let fx = &sc.effects;
    if fx.elasticity.is_some() {
        out.push((
            "effects.elasticity".into(),
            "makes the joints elastic (a fourth-order plant, not the rigid arm of the theorem)"
                .into(),
        ));
    }
    if fx.model_error.is_some() || s.model.is_some() {
        out.push((
            "effects.model_error".into(),
            "gives the controller a model other than the plant, so the exact G is not cancelled"
                .into(),
        ));
    }
    (out, admitted)
}

/// Whether a per-joint value is set and not zero on some joint.
fn nonzero(p: &Option<armctl_scenario::PerJoint>) -> bool {
    match p {
        Some(armctl_scenario::PerJoint::All(x)) => *x != 0.0,
        Some(armctl_scenario::PerJoint::Each(v)) => v.iter().any(|x| *x != 0.0),
        None => false,
    }
}

/// The sampled-control, saturation, sensor, two-rate gravity and `[effects.friction]` keys that leave the
/// theorem, as `(key, why)`, and the admitted ones (viscous friction where `admits_viscous`).
fn effect_breaches(sc: &Scenario, admits_viscous: bool) -> (Vec<(String, String)>, Vec<String>) {
    let mut out: Vec<(String, String)> = Vec::new();
    let mut admitted = Vec::new();
    let mut push = |key: &str, why: &str| out.push((key.to_string(), why.to_string()));
    if sc.simulation.control_rate_hz.is_some() {
        push(
            "simulation.control_rate_hz",
            "samples the law and holds its torque (zero-order hold); the theorem needs continuous control",
        );
    }
    let fx = &sc.effects;
    if let Some(sat) = &fx.saturation {
        push(
            if sat.torque_limit.is_some() {
                "effects.saturation.torque_limit"
            } else {
                "effects.saturation"
            },
            "clips the applied torque, so tau is no longer the law",
        );
        if sat.rate_limit.is_some() {
            push(
                "effects.saturation.rate_limit",
                "limits the torque's rate, so tau is no longer the law",
            );
        }
    }
    if let Some(se) = &fx.sensors {
        if se.counts_per_rev.is_some() {
            push(
                "effects.sensors.counts_per_rev",
                "quantises the measured positions; the theorem needs exact measurements",
            );
        }
        if nonzero(&se.q_noise_std) {
            push(
                "effects.sensors.q_noise_std",
                "adds noise to the measured positions; the theorem needs exact measurements",
            );
        }
        if nonzero(&se.v_noise_std) {
            push(
                "effects.sensors.v_noise_std",
                "adds noise to the measured velocities; the theorem needs exact measurements",
            );
        }
        if se.delay_samples > 0 {
            push(
                "effects.sensors.delay_samples",
                "delays the measurements; the theorem needs them current",
            );
        }
        if se.velocity.as_deref() == Some("dirty-derivative") {
            push(
                "effects.sensors.velocity",
                "replaces q' by a filtered derivative of q (a dynamic extension of the loop)",
            );
        }
    }
    if fx.gravity_rate_hz.is_some() {
        push(
            "effects.gravity_rate_hz",
            "holds G between slow samples, so G(q) is not cancelled",
        );
    }
    let mut viscous_note = |what: String| admitted.push(what);
    if let Some(f) = &fx.friction {
        if nonzero(&f.viscous) {
            if admits_viscous {
                viscous_note(
                    "`effects.friction.viscous`: viscous damping only adds dissipation (docs/theory.md 9.1)".into(),
                );
            } else {
                push(
                    "effects.friction.viscous",
                    "adds plant friction the law does not cancel (tracking results admit none)",
                );
            }
        }
        if nonzero(&f.coulomb) {
            push(
                "effects.friction.coulomb",
                "adds Coulomb friction, which no result here admits",
            );
        }
        if nonzero(&f.stiction) {
            push(
                "effects.friction.stiction",
                "adds a stiction band, which no result here admits",
            );
        }
    }
    (out, admitted)
}

/// The robot file's own friction (`<dynamics damping/friction>` of a URDF, `robot.viscous/coulomb` of the planar
/// arm), named with the joints that have it: viscous damping is admitted where `admits_viscous`, else a breach.
fn robot_friction_breaches<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    admits_viscous: bool,
    out: &mut Vec<(String, String)>,
    admitted: &mut Vec<String>,
) {
    let mut viscous_note = |what: String| admitted.push(what);
    let jf = s.plant.joint_friction();
    let names = s.plant.joint_names();
    let planar = sc.robot.urdf.is_none() && sc.robot.dh.is_none();
    let robot_file = if sc.robot.urdf.is_some() {
        "robot.urdf"
    } else {
        "robot.dh"
    };
    let joints_with = |c: &armctl_dynamics::VecN<N>| -> Vec<String> {
        (0..N)
            .filter(|&j| c[j] != 0.0)
            .map(|j| format!("{} = {}", names[j], c[j]))
            .collect()
    };
    for (coeffs, planar_key, element, viscous) in [
        (&jf.viscous, "robot.viscous", "<dynamics damping>", true),
        (&jf.coulomb, "robot.coulomb", "<dynamics friction>", false),
    ] {
        let with = joints_with(coeffs);
        if with.is_empty() {
            continue;
        }
        let key = if planar {
            planar_key.to_string()
        } else {
            format!("{robot_file} {element} ({})", with.join(", "))
        };
        if viscous && admits_viscous {
            viscous_note(format!(
                "{key}: viscous damping only adds dissipation (docs/theory.md 9.1)"
            ));
        } else if viscous {
            out.push((
                key,
                "is plant friction the law does not cancel (tracking results admit none)".into(),
            ));
        } else {
            out.push((
                key,
                "is Coulomb friction, which no result here admits".into(),
            ));
        }
    }
}

fn certify_arm<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    tc: TrajectoryConstants,
    extras: Extras<'_>,
    opts: &CertifyOptions,
) -> Result<CertifyReport, armctl_scenario::ScenarioError> {
    let law = s.controller.law;
    let set_point = s.reference.exact().is_set_point();
    let app = applicability(sc, s, &tc, extras.closed_form);
    let g = GainBounds::from_gains(&s.controller.gains);
    let mut report = CertifyReport {
        scenario: sc.name.clone(),
        controller: law.name().into(),
        result: String::new(),
        status: Status::NotApplicable,
        vacuous: false,
        vacuous_reasons: Vec::new(),
        statements: Vec::new(),
        reasons: app.reasons(),
        applicability: app.assumptions.clone(),
        knobs: opts.knobs,
        gains: Some(g),
        constants: None,
        certificate: None,
        conditions: Vec::new(),
        min_scale: None,
        binding: Vec::new(),
        initial: None,
        tightenings: Vec::new(),
        set_point: None,
        min_det_j: extras.min_det_j,
        simulation: None,
        full: None,
        series: None,
    };
    let variant = match (law, set_point) {
        (ControlLaw::PdGravityTracking, false) => Some(Variant::GravityTracking),
        (ControlLaw::PdDesiredGravity, false) => Some(Variant::DesiredGravityTracking),
        (ControlLaw::PdGravityTracking | ControlLaw::PdGravity, true) => {
            report.result = "Takegaki-Arimoto set point (docs/theory.md 9.1)".into();
            None
        }
        (ControlLaw::PdDesiredGravity, true) => {
            report.result = "PD with desired gravity, set point (docs/theory.md 9.2)".into();
            None
        }
        (ControlLaw::PdGravity, false) => {
            report.result = "none".into();
            report.reasons.push(
                "pd-gravity damps q', not e': docs/theory.md covers it for set points only (9.1); use pd-gravity-tracking"
                    .into(),
            );
            report.applicability.clear();
            return Ok(report);
        }
        (other, _) => {
            report.result = "none".into();
            report.reasons.push(format!(
                "docs/theory.md does not cover `{other}`: it certifies pd-gravity-tracking and pd-desired-gravity (tracking) \
                 and pd-gravity / pd-desired-gravity at set points"
            ));
            return Ok(report);
        }
    };
    if !report.reasons.is_empty() {
        return Ok(report);
    }
    match variant {
        None => certify_set_point(
            sc,
            s,
            &extras.rc,
            &g,
            !app.admitted.is_empty(),
            opts,
            report,
        ),
        Some(v) => certify_tracking_variant(sc, s, &tc, &extras, &g, v, opts, report),
    }
}

/// The assumptions A1-A5 of a scenario, with the keys that break A3 and what the results admit.
struct Applicability {
    assumptions: Vec<Assumption>,
    breaches: Vec<(String, String)>,
    admitted: Vec<String>,
}

impl Applicability {
    /// One reason per failed assumption, and per key for A3, so that each names what breaks the theorem.
    fn reasons(&self) -> Vec<String> {
        let mut out = Vec::new();
        for a in self.assumptions.iter().filter(|a| !a.holds) {
            if a.name == "A3" {
                for (key, why) in &self.breaches {
                    out.push(format!("A3 fails: `{key}` {why} (docs/theory.md 13)"));
                }
            } else {
                out.push(format!(
                    "{} fails: {} ({})",
                    a.name, a.requirement, a.detail
                ));
            }
        }
        out
    }
}

/// A1-A5 (docs/theory.md §1 and §13); the set-point results admit viscous damping (docs/theory.md 9.1, 9.2).
fn applicability<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    tc: &TrajectoryConstants,
    closed_form: bool,
) -> Applicability {
    let law = s.controller.law;
    let arm = &s.plant;
    let revolute = arm.joint_kinds().iter().all(|k| *k == JointType::Revolute);
    let admits_viscous = s.reference.exact().is_set_point()
        && matches!(
            law,
            ControlLaw::PdGravity | ControlLaw::PdGravityTracking | ControlLaw::PdDesiredGravity
        );
    let (breaches, admitted) = a3_breaches(sc, s, admits_viscous);
    let a3_detail = if breaches.is_empty() {
        let mut d = "exact model, continuous control, ideal actuators and sensors".to_string();
        for a in &admitted {
            d.push_str("; ");
            d.push_str(a);
        }
        d
    } else {
        breaches
            .iter()
            .map(|(key, why)| format!("`{key}`: {why}"))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let assumptions = vec![
        Assumption {
            name: "A1".into(),
            requirement: "revolute joints only".into(),
            holds: revolute,
            detail: {
                let names = arm.joint_names();
                let other: Vec<String> = arm
                    .joint_kinds()
                    .iter()
                    .zip(&names)
                    .filter(|(k, _)| **k != JointType::Revolute)
                    .map(|(_, n)| format!("`{n}`"))
                    .collect();
                if other.is_empty() {
                    format!("{}: {N} revolute joints", arm.name())
                } else {
                    format!("{}: {N} joints, prismatic: {}", arm.name(), other.join(", "))
                }
            },
        },
        Assumption {
            name: "A2".into(),
            requirement: "C from Christoffel symbols (Mdot = C + C^T, C(q,x)y = C(q,y)x)".into(),
            holds: true,
            detail: if closed_form {
                "closed-form Christoffel C of the 2-link arm; checked by `armctl check-model`".into()
            } else {
                "Christoffel C by the world-frame composite-inertia pass; checked by `armctl check-model`".into()
            },
        },
        Assumption {
            name: "A3".into(),
            requirement: "the theorem's plant and law: exact G cancelled, no friction (set points: viscous damping \
                          only), no saturation, exact measurements, continuous control, rigid joints"
                .into(),
            holds: breaches.is_empty(),
            detail: a3_detail,
        },
        Assumption {
            name: "A4".into(),
            requirement: "q_d of class C^2 with finite v_d, a_d (no singularity crossed)".into(),
            holds: tc.v_d.value.is_finite() && tc.a_d.value.is_finite(),
            detail: format!(
                "v_d = {:.6}, a_d = {:.6} on [{}, {}] s",
                tc.v_d.value, tc.a_d.value, tc.window[0], tc.window[1]
            ),
        },
        Assumption {
            name: "A5".into(),
            requirement: "Kp, Kd symmetric positive definite; e the unwrapped difference q - q_d"
                .into(),
            holds: true,
            detail: "gains validated when the scenario was built; armctl never wraps e".into(),
        },
    ];
    Applicability {
        assumptions,
        breaches,
        admitted,
    }
}

/// The set-point results (docs/theory.md 9.1, 9.2); `viscous`: the plant has admitted viscous damping, so only the
/// LaSalle result is claimed.
fn certify_set_point<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    rc: &RobotConstants,
    g: &GainBounds,
    viscous: bool,
    opts: &CertifyOptions,
    mut report: CertifyReport,
) -> Result<CertifyReport, armctl_scenario::ScenarioError> {
    let desired = s.controller.law == ControlLaw::PdDesiredGravity;
    let mut sp = if desired {
        desired_gravity_set_point(rc, g)
    } else {
        takegaki_arimoto(rc, g, &opts.knobs, &[0.1, 1.0, std::f64::consts::PI])
    };
    if viscous && !sp.rates.is_empty() {
        // The exponential estimates of the saturated V do not cover a friction term (docs/theory.md 9.1).
        sp.rates.clear();
        sp.statement.push_str(
            "; with the plant's viscous damping the LaSalle result holds (V1' <= -q'Kd q'), the exponential \
             estimates are not claimed",
        );
    }
    report.status = sp.status;
    report.statements.push(sp.statement.clone());
    report.conditions = sp.conditions.clone();
    report.min_scale = sp.min_scale;
    if sp.min_scale.is_some_and(|s| s > 0.0) {
        report.binding = sp.conditions.iter().map(|c| c.name.clone()).collect();
    }
    for c in sp.conditions.iter().filter(|c| !c.holds()) {
        report.reasons.push(format!(
            "{} fails: {} (margin {:.6})",
            c.name, c.requirement, c.margin
        ));
    }
    if opts.simulate {
        let stated = Stated {
            set_point_rates: &sp.rates,
            set_point: Some(if desired {
                SetPointFunction::DesiredGravity
            } else {
                SetPointFunction::TakegakiArimoto
            }),
            ..Stated::default()
        };
        let certified = matches!(sp.status, Status::Certified | Status::CertifiedNumerical);
        simulate_evidence(sc, s, &opts.knobs, &stated, false, certified, &mut report)?;
    }
    report.set_point = Some(sp);
    Ok(report)
}

/// The conditions `cert` fails, each with its margin.
fn failed_conditions(cert: &Certificate) -> Vec<String> {
    cert.conditions
        .iter()
        .filter(|c| !c.holds())
        .map(|c| format!("{} (margin {:.6})", c.name, c.margin))
        .collect()
}

/// The tracking certificate of `variant` (docs/theory.md 6, 9.3): conditions, bounds, the statements for the
/// scenario's initial state, the tightenings of §7, and the simulation checks when asked.
#[allow(clippy::too_many_arguments)]
fn certify_tracking_variant<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    tc: &TrajectoryConstants,
    extras: &Extras<'_>,
    g: &GainBounds,
    variant: Variant,
    opts: &CertifyOptions,
    mut report: CertifyReport,
) -> Result<CertifyReport, armctl_scenario::ScenarioError> {
    report.result = match variant {
        Variant::GravityTracking => {
            "PD + gravity compensation tracking, Theorem 4.1 corrected (docs/theory.md 6)".into()
        }
        Variant::DesiredGravityTracking => {
            "PD + desired gravity compensation tracking (docs/theory.md 9.3)".into()
        }
    };
    let inputs = |robot| {
        let mut inp = Inputs {
            robot,
            trajectory: tc,
            k1_override: None,
            velocity_limit: opts.velocity_limit,
            error_range: std::f64::consts::PI,
            delta_g_bar: None,
        };
        if variant == Variant::DesiredGravityTracking {
            inp.delta_g_bar = extras.delta_g_bar.clone();
        }
        inp
    };
    let certificate = |inp: &Inputs| {
        if opts.optimize {
            optimize_knobs(inp, g, variant)
                .unwrap_or_else(|| certify_tracking(inp, g, &opts.knobs, variant))
        } else if let Some(dg) = inp.delta_g_bar.clone() {
            certify_desired_gravity(inp, g, &opts.knobs, dg)
        } else {
            certify_tracking(inp, g, &opts.knobs, variant)
        }
    };
    let (mut rc, mut inp) = (&extras.rc, inputs(&extras.rc));
    let mut cert = certificate(&inp);
    let mut fallback = None;
    let useless = cert.status == Status::NotCertified || cert.vacuous;
    if let (true, Some(est)) = (useless, extras.estimates.as_ref()) {
        // The RIGOROUS bounds of a search that reached its budget may be far from the true extremes: with the
        // sampled estimates the gains may still pass (non-vacuously), as numerical constants.
        let inp_e = inputs(est);
        let cert_e = certificate(&inp_e);
        let outcome = |c: &Certificate| match &c.bounds {
            Some(b) if c.vacuous => format!("the certificate is vacuous (r1* = {:.4} rad)", b.r1),
            Some(_) => "the gains pass".to_string(),
            None => format!(
                "{} fails (smallest uniform scale that passes: {})",
                failed_conditions(c).join(", "),
                c.min_scale.map_or("none".into(), |s| format!("{s:.5}"))
            ),
        };
        if cert_e.status == Status::CertifiedNumerical && !cert_e.vacuous {
            fallback = Some(format!(
                "with the RIGOROUS lambda_m >= {}, lambda_M <= {}, k_C <= {} (a search that reached its budget) {}; \
                 the certificate below uses the sampled estimates",
                crate::constants::fmt_sig(rc.lambda_m.value),
                crate::constants::fmt_sig(rc.lambda_big_m.value),
                crate::constants::fmt_sig(rc.k_c.value),
                outcome(&cert)
            ));
            (rc, inp, cert) = (est, inp_e, cert_e);
        } else {
            fallback = Some(format!(
                "with the sampled estimates instead of the RIGOROUS bounds (a search that reached its budget) {}",
                outcome(&cert_e)
            ));
        }
    }
    let k = cert.knobs;
    report.knobs = k;
    report.status = cert.status;
    report.vacuous = cert.vacuous;
    report.vacuous_reasons = cert.vacuous_reasons.clone();
    report.conditions = cert.conditions.clone();
    report.min_scale = cert.min_scale;
    report.binding = cert.binding.clone();
    report.constants = Some(constants_report(rc, tc, &cert));
    report.certificate = cert.bounds.clone();
    for c in cert.conditions.iter().filter(|c| !c.holds()) {
        report.reasons.push(format!(
            "{} fails: {} (margin {:.6}); smallest uniform scale of these gains that passes: {}",
            c.name,
            c.requirement,
            c.margin,
            cert.min_scale.map_or("none".into(), |s| format!("{s:.5}"))
        ));
    }
    report.reasons.extend(fallback);
    if cert.status == Status::CertifiedNumerical {
        let estimates: Vec<&str> = [
            ("lambda_m", &rc.lambda_m),
            ("lambda_M", &rc.lambda_big_m),
            ("k_C", &rc.k_c),
            ("v_d", &tc.v_d),
            ("a_d", &tc.a_d),
        ]
        .iter()
        .filter(|(_, l)| l.label == Label::Estimate)
        .map(|(n, _)| *n)
        .collect();
        report.reasons.push(format!(
            "numerical constants: {} are sampled estimates",
            estimates.join(", ")
        ));
    }
    let dg = variant == Variant::DesiredGravityTracking;
    match &cert.bounds {
        Some(b) => {
            let ib = initial_state_bounds(s, b, &k);
            report.statements = statements(b, &ib);
            report.tightenings = tightenings(&inp, extras, g, &cert, variant);
            report.initial = Some(ib.clone());
            if opts.simulate {
                let tightenings = report.tightenings.clone();
                let stated = Stated {
                    bounds: Some(b),
                    initial: Some(&ib),
                    tightenings: &tightenings,
                    ..Stated::default()
                };
                let certified =
                    matches!(cert.status, Status::Certified | Status::CertifiedNumerical);
                simulate_evidence(sc, s, &k, &stated, dg, certified, &mut report)?;
            }
        }
        None if opts.simulate => {
            simulate_evidence(sc, s, &k, &Stated::default(), dg, false, &mut report)?;
        }
        None => {}
    }
    report.full = Some(cert);
    Ok(report)
}

/// The bounds of the scenario's initial state (its `V0` exactly).
fn initial_state_bounds<const N: usize, D: Dynamics<N>>(
    s: &ArmSetup<N, D>,
    b: &crate::certificate::Bounds,
    k: &Knobs,
) -> InitialBounds {
    let (x0, r0) = (s.x0, s.reference.exact().sample(0.0));
    let mut ws = s.plant.workspace();
    let v0 = thesis_v(
        &s.controller.gains.kp,
        &s.plant.mass_matrix(&mut ws, &x0.q),
        &(x0.q - r0.q),
        &(x0.v - r0.v),
        k.alpha,
    );
    initial_bounds(b, k, v0)
}

/// What is certified, in words (docs/theory.md 11.2).
fn statements(b: &crate::certificate::Bounds, ib: &InitialBounds) -> Vec<String> {
    vec![
        format!(
            "ultimate bound: limsup |e| <= r1* = {:.6} rad, limsup |e'| <= r2* = {:.6} rad/s",
            b.r1, b.r2
        ),
        format!(
            "exponential convergence to it at rate >= {:.6} 1/s for initial states with V0 <= eta1 E*^2 = {:.6}; \
             from this scenario's initial state (V0 = {:.6}) at rate >= {:.6} 1/s",
            b.rate,
            b.eta1 * b.e_star * b.e_star,
            ib.v0,
            ib.rate0
        ),
        format!("transient bound: |e(t)| <= E0 = {:.6} rad for all t >= 0", ib.e0),
    ]
}

/// The tightenings of docs/theory.md §7: level set, velocity re-bound, tight `K1` and tube localisation (the last
/// two for the gravity-tracking variant).
fn tightenings(
    inp: &Inputs,
    extras: &Extras<'_>,
    g: &GainBounds,
    cert: &Certificate,
    variant: Variant,
) -> Vec<Tightening> {
    let Some(b) = &cert.bounds else {
        return Vec::new();
    };
    let (k, tc) = (cert.knobs, inp.trajectory);
    let mut out = Vec::new();
    let ls = level_set(b, &cert.derived, &k);
    let r1_best = b.r1.min(ls.r1.unwrap_or(f64::INFINITY));
    out.push(ls);
    if let Some(vr) = velocity_rebound(inp.robot, g, &cert.derived, r1_best) {
        out.push(vr);
    }
    if variant != Variant::GravityTracking {
        return out;
    }
    if let Some(k1_tight) = &extras.k1_tight {
        let (k1, how) = k1_tight();
        let mut tight = inp.clone();
        tight.k1_override = Some(if extras.closed_form {
            Labeled::derived(k1, &[&tc.v_d, &tc.a_d], how.clone())
        } else {
            Labeled::new(k1, Label::Estimate, how.clone())
        });
        if let Some(bt) = certify_tracking(&tight, g, &k, variant).bounds {
            out.push(Tightening {
                method: format!("tight K1 = {k1:.4}, {how} (docs/theory.md 7.4)"),
                r1: Some(bt.r1),
                r2: Some(bt.r2),
                rate: Some(bt.rate),
            });
        }
    }
    if let Some(tube) = &extras.tube {
        for with_ls in [false, true] {
            if let Some((t, _, _)) =
                crate::certificate::tube_localisation(inp, g, &k, r1_best, with_ls, tube)
            {
                out.push(t);
            }
        }
    }
    out
}

fn tight_run(
    sc: &Scenario,
    on_reference: bool,
) -> Result<Trajectory, armctl_scenario::ScenarioError> {
    let mut t = sc.clone();
    t.simulation.integrator = "dopri5".into();
    t.simulation.rtol = 1e-10;
    t.simulation.atol = 1e-12;
    t.simulation.reference_table = false;
    if on_reference {
        t.initial = armctl_scenario::InitialSection {
            q: None,
            v: None,
            on_reference: true,
        };
    }
    let out = t.build()?.run()?;
    Ok(out.trajectory)
}

/// Simulates the scenario (and, for tracking, a second run from the reference itself), checks every stated bound,
/// and turns a certified status into CONTRADICTED BY SIMULATION when one is broken.
#[allow(clippy::too_many_arguments)]
fn simulate_evidence<const N: usize, D: Dynamics<N>>(
    sc: &Scenario,
    s: &ArmSetup<N, D>,
    k: &Knobs,
    stated: &Stated,
    desired_gravity: bool,
    certified: bool,
    report: &mut CertifyReport,
) -> Result<(), armctl_scenario::ScenarioError> {
    let mut scv = sc.clone();
    scv.simulation.lyapunov_alpha = k.alpha;
    let main = tight_run(&scv, false)?;
    let reference = s.reference.exact();
    let other = if reference.is_set_point() {
        None
    } else {
        Some(tight_run(&scv, true)?)
    };
    let steady_from = s.cfg.t_end * (1.0 - s.steady_fraction);
    let (ev, series) = check_run(
        &s.plant,
        &s.controller.gains,
        reference,
        k,
        stated,
        &main,
        other.as_ref(),
        steady_from,
        desired_gravity,
    );
    if certified {
        let broken: Vec<String> = ev
            .violations()
            .map(|c| {
                format!(
                    "CONTRADICTED BY SIMULATION: {} is broken{}: simulated {:.6e} against the bound {:.6e} ({})",
                    c.bound,
                    c.t.map_or(String::new(), |t| format!(" at t = {t:.6} s")),
                    c.simulated,
                    c.stated,
                    c.how
                )
            })
            .collect();
        if !broken.is_empty() {
            report.status = Status::ContradictedBySimulation;
            report.reasons.extend(broken);
        }
    }
    report.simulation = Some(ev);
    report.series = Some(series);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use armctl_scenario::Setup;

    #[test]
    fn a_broken_stated_bound_turns_the_status_into_contradicted_by_simulation() {
        let sc = Scenario::thesis();
        let mut report = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
        assert_eq!(report.status, Status::Certified);
        let setup = sc.build().unwrap();
        let Setup::Planar2(s) = &setup else {
            unreachable!()
        };
        // A doctored certificate whose ultimate bound is far below the simulated band.
        let mut b = report.certificate.clone().unwrap();
        b.r1 = 1e-6;
        let stated = Stated {
            bounds: Some(&b),
            ..Stated::default()
        };
        let knobs = report.knobs;
        simulate_evidence(&sc, s, &knobs, &stated, false, true, &mut report).unwrap();
        assert_eq!(report.status, Status::ContradictedBySimulation);
        let reason = report
            .reasons
            .iter()
            .find(|r| r.starts_with("CONTRADICTED BY SIMULATION"))
            .unwrap();
        assert!(
            reason.contains("r1*") && reason.contains("1.000000e-6"),
            "{reason}"
        );
        assert_eq!(
            serde_json::to_value(report.status).unwrap(),
            "CONTRADICTED BY SIMULATION"
        );
    }
}
