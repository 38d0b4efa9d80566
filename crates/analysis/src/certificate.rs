//! The certificate of docs/theory.md §6 (PD + gravity compensation tracking, Theorem 4.1 corrected), the
//! desired-gravity tracking variant (§9.3), the set-point results (§9.1, §9.2), and the tightenings of §7.1
//! (level set), §7.2 (velocity re-bound) and §7.4 (tight `K1`).
//!
//! Notation as in docs/theory.md: `x = |e|`, `y = |e'|`, knobs `(alpha, theta, mu, c)`, gains through
//! `k_p,min/max = lambda_min/max(Kp)` and likewise for `Kd`.

use crate::constants::{Label, Labeled, RobotConstants, TrajectoryConstants};
use serde::Serialize;

/// The proof parameters (docs/theory.md §1): `alpha > 0`, `theta` in (0, 1), `mu > 0`, `c > 1/alpha`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Knobs {
    /// Lyapunov parameter.
    pub alpha: f64,
    /// Square-completion weight.
    pub theta: f64,
    /// Young weight.
    pub mu: f64,
    /// Cross-term weight in the quadratic bounds of V.
    pub c: f64,
}

impl Default for Knobs {
    /// docs/theory.md §12: `alpha = 2`, `theta = 1/2`, `mu = 1`, `c = 1`.
    fn default() -> Self {
        Self {
            alpha: 2.0,
            theta: 0.5,
            mu: 1.0,
            c: 1.0,
        }
    }
}

impl Knobs {
    /// The knobs given, each one left out taking its [`Knobs::default`] value: the one place the command line and
    /// the Python package read them.
    ///
    /// # Errors
    /// The message naming the ranges when `alpha <= 0`, `theta` is outside `(0, 1)`, `mu <= 0` or `c <= 0` (NaN
    /// included).
    pub fn checked(
        alpha: Option<f64>,
        theta: Option<f64>,
        mu: Option<f64>,
        c: Option<f64>,
    ) -> Result<Self, String> {
        let d = Self::default();
        let knobs = Self {
            alpha: alpha.unwrap_or(d.alpha),
            theta: theta.unwrap_or(d.theta),
            mu: mu.unwrap_or(d.mu),
            c: c.unwrap_or(d.c),
        };
        let valid = knobs.alpha > 0.0
            && knobs.theta > 0.0
            && knobs.theta < 1.0
            && knobs.mu > 0.0
            && knobs.c > 0.0;
        if !valid {
            return Err(format!(
                "knobs out of range: need alpha > 0, 0 < theta < 1, mu > 0, c > 0 (got {knobs:?})"
            ));
        }
        Ok(knobs)
    }
}

/// Extreme eigenvalues of the gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GainBounds {
    /// `lambda_min(Kp)`.
    pub kp_min: f64,
    /// `lambda_max(Kp)`.
    pub kp_max: f64,
    /// `lambda_min(Kd)`.
    pub kd_min: f64,
    /// `lambda_max(Kd)`.
    pub kd_max: f64,
}

impl GainBounds {
    /// From symmetric gain matrices (N x N each).
    pub fn from_gains<const N: usize>(gains: &armctl_control::Gains<N>) -> Self {
        let eig = |m: &armctl_dynamics::MatN<N>| {
            let d = nalgebra::DMatrix::from_iterator(N, N, m.iter().copied());
            let e = d.symmetric_eigenvalues();
            (e.min(), e.max())
        };
        let (kp_min, kp_max) = eig(&gains.kp);
        let (kd_min, kd_max) = eig(&gains.kd);
        Self {
            kp_min,
            kp_max,
            kd_min,
            kd_max,
        }
    }

    /// Both gains multiplied by `s`.
    pub fn scaled(&self, s: f64) -> Self {
        Self {
            kp_min: self.kp_min * s,
            kp_max: self.kp_max * s,
            kd_min: self.kd_min * s,
            kd_max: self.kd_max * s,
        }
    }
}

/// Which result is being certified.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Variant {
    /// `tau = G(q) - Kp e - Kd e'` tracking (docs/theory.md §6).
    GravityTracking,
    /// `tau = G(q_d) - Kp e - Kd e'` tracking (docs/theory.md §9.3).
    DesiredGravityTracking,
}

/// The overall verdict (docs/theory.md §11.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Status {
    /// Conditions pass and every input is EXACT or RIGOROUS.
    #[serde(rename = "CERTIFIED")]
    Certified,
    /// Conditions pass, at least one input is an ESTIMATE.
    #[serde(rename = "CERTIFIED (numerical constants)")]
    CertifiedNumerical,
    /// A condition fails.
    #[serde(rename = "NOT CERTIFIED")]
    NotCertified,
    /// An assumption A1-A5 fails, or the theory does not cover the controller.
    #[serde(rename = "NOT APPLICABLE")]
    NotApplicable,
    /// The conditions pass, but a simulated run breaks a stated bound (docs/theory.md §15): on a case the theorem
    /// covers, a bug.
    #[serde(rename = "CONTRADICTED BY SIMULATION")]
    ContradictedBySimulation,
}

impl Status {
    /// As reported.
    pub fn name(self) -> &'static str {
        match self {
            Status::Certified => "CERTIFIED",
            Status::CertifiedNumerical => "CERTIFIED (numerical constants)",
            Status::NotCertified => "NOT CERTIFIED",
            Status::NotApplicable => "NOT APPLICABLE",
            Status::ContradictedBySimulation => "CONTRADICTED BY SIMULATION",
        }
    }
}

/// One gain condition with its margin (positive = satisfied).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Condition {
    /// `C0a`, `C0b`, `C1`, `C2` (or `kp_min > k_g` for the desired-gravity set point).
    pub name: String,
    /// What it requires.
    pub requirement: String,
    /// Its margin; the condition holds when it is positive.
    pub margin: f64,
}

impl Condition {
    /// Whether it holds.
    pub fn holds(&self) -> bool {
        self.margin > 0.0
    }
}

/// The derived constants of docs/theory.md §4.4 (JSON `constants` adds these to the robot/trajectory ones).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DerivedConstants {
    /// `K1` used (default `lambda_M a_d + k_C v_d^2`, or the tight one).
    pub k1: Labeled,
    /// `K2 = k_C v_d`.
    pub k2: Labeled,
    /// `K4 = max(lambda_M / alpha, k_C)`.
    pub k4: Labeled,
    /// `K5 = K2 + K4`.
    pub k5: Labeled,
    /// `K6 = k_d,max + 2 k_C v_d`.
    pub k6: Labeled,
    /// `sup |G(q) - G(q_d)|` for the desired-gravity variant (`<= 2 G-bar`).
    pub delta_g_bar: Option<Labeled>,
}

/// The certificate numbers (docs/theory.md §6 step 5). Present whenever every condition holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bounds {
    /// `a1` of (C1).
    pub a1: f64,
    /// `a2` of (C2).
    pub a2: f64,
    /// `eta1`..`eta4` of (4.1).
    pub eta1: f64,
    /// See `eta1`.
    pub eta2: f64,
    /// See `eta1`.
    pub eta3: f64,
    /// See `eta1`.
    pub eta4: f64,
    /// `eta5(E*)`.
    pub eta5: f64,
    /// `eta6 = (1 - theta) a2`.
    pub eta6: f64,
    /// `epsilon` of (4.4).
    pub epsilon: f64,
    /// `delta* = delta(E*)` (s).
    pub delta: f64,
    /// `E*`, the fixed point of `E = r1(E)`.
    #[serde(rename = "E_star")]
    pub e_star: f64,
    /// `r1* = E*` (rad): `limsup |e| <= r1*`.
    pub r1: f64,
    /// `r2*` (rad/s): `limsup |e'| <= r2*`.
    pub r2: f64,
    /// Certified rate `1 / (2 delta*)` (1/s).
    pub rate: f64,
    /// `A = eta3 / ((1 - theta) a1)`.
    #[serde(rename = "A")]
    pub big_a: f64,
    /// `B = eta4 / eta6`.
    #[serde(rename = "B")]
    pub big_b: f64,
}

impl Bounds {
    /// `delta(E) = max(A (alpha + E), B)`.
    pub fn delta_at(&self, alpha: f64, e: f64) -> f64 {
        (self.big_a * (alpha + e)).max(self.big_b)
    }

    /// `r1(E) = sqrt(delta(E) epsilon / eta1)`.
    pub fn r1_at(&self, alpha: f64, e: f64) -> f64 {
        (self.delta_at(alpha, e) * self.epsilon / self.eta1).sqrt()
    }

    /// `r2(E) = sqrt(delta(E) epsilon / eta2)`.
    pub fn r2_at(&self, alpha: f64, e: f64) -> f64 {
        (self.delta_at(alpha, e) * self.epsilon / self.eta2).sqrt()
    }
}

/// Bounds for one initial state (docs/theory.md §5 items 1-2, §6 step 6).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InitialBounds {
    /// `V(t0, e0, e0')`.
    pub v0: f64,
    /// `E0 = max(E*, sqrt(V0 / eta1))`: `|e(t)| <= E0` for all t.
    pub e0: f64,
    /// `delta(E0)` (s).
    pub delta0: f64,
    /// Rate `1 / (2 delta0)` (1/s).
    pub rate0: f64,
    /// `gamma1 = sqrt(max(0, V0 - delta0 eps) / eta1)`.
    pub gamma1: f64,
    /// `gamma2 = sqrt(max(0, V0 - delta0 eps) / eta2)`.
    pub gamma2: f64,
    /// `r1(E0)`.
    pub r1_e0: f64,
    /// `r2(E0)`.
    pub r2_e0: f64,
}

impl InitialBounds {
    /// Envelope `|e(t)| <= r1(E0) + gamma1 exp(-(t - t0) / (2 delta0))`.
    pub fn e_envelope(&self, t: f64) -> f64 {
        self.r1_e0 + self.gamma1 * (-t / (2.0 * self.delta0)).exp()
    }

    /// Envelope `|e'(t)| <= r2(E0) + gamma2 exp(-(t - t0) / (2 delta0))`.
    pub fn de_envelope(&self, t: f64) -> f64 {
        self.r2_e0 + self.gamma2 * (-t / (2.0 * self.delta0)).exp()
    }
}

/// A tightened bound (docs/theory.md §7) with its method.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tightening {
    /// Which tightening.
    pub method: String,
    /// Ultimate bound on `|e|`, if it gives one (rad).
    pub r1: Option<f64>,
    /// Ultimate bound on `|e'|`, if it gives one (rad/s).
    pub r2: Option<f64>,
    /// Certified rate, if it gives one (1/s).
    pub rate: Option<f64>,
}

/// Everything `armctl certify` reports for a tracking certificate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Certificate {
    /// Which result.
    pub variant: Variant,
    /// The verdict.
    pub status: Status,
    /// The bound passes but says nothing useful (`r1* >= pi` or `r2*` beyond the velocity limit).
    pub vacuous: bool,
    /// Why it is vacuous.
    pub vacuous_reasons: Vec<String>,
    /// Knobs used.
    pub knobs: Knobs,
    /// Gain eigenvalue bounds used.
    pub gains: GainBounds,
    /// Derived constants.
    pub derived: DerivedConstants,
    /// Every condition with its margin.
    pub conditions: Vec<Condition>,
    /// The certificate numbers (when every condition holds).
    pub bounds: Option<Bounds>,
    /// Smallest uniform gain scale `s` (both gains times `s`) that satisfies every condition, if any exists.
    pub min_scale: Option<f64>,
    /// The binding conditions: those that fail just below `min_scale` (the gains' limiting requirement).
    pub binding: Vec<String>,
}

/// Inputs shared by the tracking certificates.
#[derive(Debug, Clone)]
pub struct Inputs<'a> {
    /// Robot constants.
    pub robot: &'a RobotConstants,
    /// Trajectory constants.
    pub trajectory: &'a TrajectoryConstants,
    /// Replace `K1 = lambda_M a_d + k_C v_d^2` by this (e.g. the tight value of §7.4).
    pub k1_override: Option<Labeled>,
    /// Velocity limit for the VACUOUS test on `r2*` (rad/s), if any.
    pub velocity_limit: Option<f64>,
    /// Joint range for the VACUOUS test on `r1*` (rad); default pi.
    pub error_range: f64,
    /// `sup_{q, t} |G(q) - G(q_d(t))|` for the desired-gravity variant; `None`: the bound `2 G-bar`.
    pub delta_g_bar: Option<Labeled>,
}

fn derived(inp: &Inputs, g: &GainBounds, k: &Knobs, variant: Variant) -> DerivedConstants {
    let (rc, tc) = (inp.robot, inp.trajectory);
    let (lm, kc, vd, ad) = (&rc.lambda_big_m, &rc.k_c, &tc.v_d, &tc.a_d);
    let k1 = inp.k1_override.clone().unwrap_or_else(|| {
        Labeled::derived(
            lm.value * ad.value + kc.value * vd.value * vd.value,
            &[lm, kc, vd, ad],
            "lambda_M a_d + k_C v_d^2",
        )
    });
    let k2 = Labeled::derived(kc.value * vd.value, &[kc, vd], "k_C v_d");
    let k4 = Labeled::derived(
        (lm.value / k.alpha).max(kc.value),
        &[lm, kc],
        "max(lambda_M / alpha, k_C)",
    );
    let k5 = Labeled::derived(k2.value + k4.value, &[&k2, &k4], "K2 + K4");
    let k6 = Labeled::derived(g.kd_max + 2.0 * k2.value, &[&k2], "k_d,max + 2 k_C v_d");
    let delta_g_bar = (variant == Variant::DesiredGravityTracking).then(|| {
        inp.delta_g_bar.clone().unwrap_or_else(|| {
            Labeled::derived(
                2.0 * rc.g_bar.value,
                &[&rc.g_bar],
                "2 G-bar (bound on sup |G(q) - G(q_d)|)",
            )
        })
    });
    DerivedConstants {
        k1,
        k2,
        k4,
        k5,
        k6,
        delta_g_bar,
    }
}

fn conditions(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    d: &DerivedConstants,
    variant: Variant,
) -> (Vec<Condition>, f64, f64) {
    let rc = inp.robot;
    let kg = if variant == Variant::DesiredGravityTracking {
        rc.k_g.value
    } else {
        0.0
    };
    let a1 = g.kp_min - kg - k.mu * d.k6.value / 2.0;
    let a2 = g.kd_min - d.k5.value - d.k6.value / (2.0 * k.mu * k.alpha);
    let c0a = g.kp_min - k.c * rc.lambda_big_m.value / k.alpha;
    let c0b = k.c * k.alpha - 1.0;
    let c1_req = if kg > 0.0 {
        "a1 = k_p,min - k_g - mu K6 / 2 > 0"
    } else {
        "a1 = k_p,min - mu K6 / 2 > 0"
    };
    let conds = vec![
        Condition {
            name: "C0a".into(),
            requirement: "k_p,min > c lambda_M / alpha (V positive definite)".into(),
            margin: c0a,
        },
        Condition {
            name: "C0b".into(),
            requirement: "c alpha > 1".into(),
            margin: c0b,
        },
        Condition {
            name: "C1".into(),
            requirement: c1_req.into(),
            margin: a1,
        },
        Condition {
            name: "C2".into(),
            requirement: "a2 = k_d,min - K5 - K6 / (2 mu alpha) > 0".into(),
            margin: a2,
        },
    ];
    (conds, a1, a2)
}

/// The bounds of §6 step 5 from `a1`, `a2` (assumed positive) and the knobs.
fn bounds(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    d: &DerivedConstants,
    a1: f64,
    a2: f64,
) -> Bounds {
    let rc = inp.robot;
    let (lm_small, lm_big) = (rc.lambda_m.value, rc.lambda_big_m.value);
    let eta1 = 0.5 * (g.kp_min - k.c * lm_big / k.alpha);
    let eta2 = 0.5 * (1.0 - 1.0 / (k.c * k.alpha)) * lm_small;
    let eta3 = 0.5 * (g.kp_max + k.c * lm_big / k.alpha);
    let eta4 = 0.5 * (1.0 + 1.0 / (k.c * k.alpha)) * lm_big;
    let k1 = d.k1.value;
    let k1_y = k1 + d.delta_g_bar.as_ref().map_or(0.0, |l| l.value);
    let epsilon = (k1 * k1 / (k.alpha * a1) + k1_y * k1_y / a2) / (4.0 * k.theta);
    let eta6 = (1.0 - k.theta) * a2;
    let big_a = eta3 / ((1.0 - k.theta) * a1);
    let big_b = eta4 / eta6;
    let ka = big_a * epsilon / eta1;
    let kb = big_b * epsilon / eta1;
    let e_star = (0.5 * (ka + (ka * ka + 4.0 * k.alpha * ka).sqrt())).max(kb.sqrt());
    let delta = (big_a * (k.alpha + e_star)).max(big_b);
    Bounds {
        a1,
        a2,
        eta1,
        eta2,
        eta3,
        eta4,
        eta5: (1.0 - k.theta) * a1 / (k.alpha + e_star),
        eta6,
        epsilon,
        delta,
        e_star,
        r1: e_star,
        r2: (delta * epsilon / eta2).sqrt(),
        rate: 1.0 / (2.0 * delta),
        big_a,
        big_b,
    }
}

/// Whether every condition holds at gain scale `s`.
fn passes_at(inp: &Inputs, g: &GainBounds, k: &Knobs, variant: Variant, s: f64) -> bool {
    let gs = g.scaled(s);
    let d = derived(inp, &gs, k, variant);
    conditions(inp, &gs, k, &d, variant)
        .0
        .iter()
        .all(Condition::holds)
}

/// Smallest uniform scale `s` of both gains for which (C0)-(C2) hold (bisection on the monotone conditions), or
/// `None` when no scale up to 1e6 passes (e.g. `c alpha <= 1`, or `k_d,min <= k_d,max / (2 mu alpha)`).
pub fn min_scale(inp: &Inputs, g: &GainBounds, k: &Knobs, variant: Variant) -> Option<f64> {
    let mut hi = 1e6;
    if !passes_at(inp, g, k, variant, hi) {
        return None;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if passes_at(inp, g, k, variant, mid) {
            hi = mid;
        } else {
            lo = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    Some(hi)
}

/// The binding conditions at the smallest scale `s_min` (see [`min_scale`]): the names of those that fail when both
/// gains are scaled to `s_min (1 - 1e-6)`, i.e. the requirement that limits how small the gains may be.
pub fn binding_conditions(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    variant: Variant,
    s_min: f64,
) -> Vec<String> {
    let gs = g.scaled(s_min * (1.0 - 1e-6));
    let d = derived(inp, &gs, k, variant);
    conditions(inp, &gs, k, &d, variant)
        .0
        .into_iter()
        .filter(|c| !c.holds())
        .map(|c| c.name)
        .collect()
}

/// The tracking certificate (docs/theory.md §6 or §9.3) for gains `g` and knobs `k`.
pub fn certify_tracking(inp: &Inputs, g: &GainBounds, k: &Knobs, variant: Variant) -> Certificate {
    let d = derived(inp, g, k, variant);
    let (conds, a1, a2) = conditions(inp, g, k, &d, variant);
    let s_min = min_scale(inp, g, k, variant);
    let ok = conds.iter().all(Condition::holds) && k.theta > 0.0 && k.theta < 1.0 && k.mu > 0.0;
    let bounds = ok.then(|| bounds(inp, g, k, &d, a1, a2));
    let worst = [
        &inp.robot.lambda_m,
        &inp.robot.lambda_big_m,
        &inp.robot.k_c,
        &d.k1,
        &d.k2,
        &inp.trajectory.v_d,
        &inp.trajectory.a_d,
    ]
    .iter()
    .map(|l| l.label)
    .chain(
        (variant == Variant::DesiredGravityTracking)
            .then_some([inp.robot.k_g.label, inp.robot.g_bar.label])
            .into_iter()
            .flatten(),
    )
    .max()
    .unwrap_or(Label::Exact);
    let status = if !ok {
        Status::NotCertified
    } else if worst == Label::Estimate {
        Status::CertifiedNumerical
    } else {
        Status::Certified
    };
    let mut vacuous_reasons = Vec::new();
    if let Some(b) = &bounds {
        if b.r1 >= inp.error_range {
            vacuous_reasons.push(format!(
                "r1* = {:.4} rad >= {:.4} rad (the error range)",
                b.r1, inp.error_range
            ));
        }
        if let Some(vmax) = inp.velocity_limit {
            if b.r2 >= vmax {
                vacuous_reasons.push(format!(
                    "r2* = {:.4} rad/s >= the velocity limit {vmax} rad/s",
                    b.r2
                ));
            }
        }
    }
    Certificate {
        variant,
        status,
        vacuous: !vacuous_reasons.is_empty(),
        vacuous_reasons,
        knobs: *k,
        gains: *g,
        derived: d,
        conditions: conds,
        bounds,
        min_scale: s_min,
        binding: s_min.map_or_else(Vec::new, |s| binding_conditions(inp, g, k, variant, s)),
    }
}

/// The desired-gravity tracking certificate (docs/theory.md §9.3) with `delta_g_bar = sup |G(q) - G(q_d)|`.
pub fn certify_desired_gravity(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    delta_g_bar: Labeled,
) -> Certificate {
    let mut inp = inp.clone();
    inp.delta_g_bar = Some(delta_g_bar);
    certify_tracking(&inp, g, k, Variant::DesiredGravityTracking)
}

/// Bounds for an initial state with `V0 = V(t0, e0, e0')` (docs/theory.md §5).
pub fn initial_bounds(b: &Bounds, k: &Knobs, v0: f64) -> InitialBounds {
    let e0 = b.e_star.max((v0 / b.eta1).sqrt());
    let delta0 = b.delta_at(k.alpha, e0);
    let excess = (v0 - delta0 * b.epsilon).max(0.0);
    InitialBounds {
        v0,
        e0,
        delta0,
        rate0: 1.0 / (2.0 * delta0),
        gamma1: (excess / b.eta1).sqrt(),
        gamma2: (excess / b.eta2).sqrt(),
        r1_e0: b.r1_at(k.alpha, e0),
        r2_e0: b.r2_at(k.alpha, e0),
    }
}

/// Level-set ultimate bound (docs/theory.md §7.1).
///
/// `S = {Phi <= 0}` with `Phi = beta(x) (a1 x^2 - K1 x) + (a2 y^2 - K1y y)` (`K1y = K1 + Delta G-bar` for the
/// desired-gravity variant) lies in `[0, x_max] x [0, y_max]`; `limsup V <= eta3 x_max^2 + eta4 y_max^2`.
pub fn level_set(b: &Bounds, d: &DerivedConstants, k: &Knobs) -> Tightening {
    let k1 = d.k1.value;
    let k1y = k1 + d.delta_g_bar.as_ref().map_or(0.0, |l| l.value);
    let c0 = k1y * k1y / (4.0 * b.a2);
    let bb = k1 + c0;
    let x_max = (bb + (bb * bb + 4.0 * b.a1 * k.alpha * c0).sqrt()) / (2.0 * b.a1);
    let y_max = (k1y + (k1y * k1y + b.a2 * k1 * k1 / (k.alpha * b.a1)).sqrt()) / (2.0 * b.a2);
    let c_star = b.eta3 * x_max * x_max + b.eta4 * y_max * y_max;
    Tightening {
        method: "level set of (4.3) (docs/theory.md 7.1)".into(),
        r1: Some((c_star / b.eta1).sqrt()),
        r2: Some((c_star / b.eta2).sqrt()),
        rate: None,
    }
}

/// Velocity re-bound (docs/theory.md §7.2) from an ultimate bound `r1` on `|e|`; needs `k_d,min > K2`.
pub fn velocity_rebound(
    rc: &RobotConstants,
    g: &GainBounds,
    d: &DerivedConstants,
    r1: f64,
) -> Option<Tightening> {
    let denom = g.kd_min - d.k2.value;
    (denom > 0.0).then(|| Tightening {
        method: format!("velocity re-bound from limsup |e| <= {r1:.4} (docs/theory.md 7.2)"),
        r1: None,
        r2: Some(
            (rc.lambda_big_m.value / rc.lambda_m.value).sqrt() * (d.k1.value + g.kp_max * r1)
                / denom,
        ),
        rate: None,
    })
}

/// The knob grid searched by `--optimize`: the admissible `(alpha, theta, mu, c)` with the smallest `r1*`.
/// Every admissible knob set gives a valid certificate, so the minimum over a finite grid is valid too.
pub fn optimize_knobs(inp: &Inputs, g: &GainBounds, variant: Variant) -> Option<Certificate> {
    let mut best: Option<Certificate> = None;
    let alphas: Vec<f64> = (0..=120)
        .map(|i| 1.01 * (1.0 + 0.02 * i as f64).powi(2))
        .collect();
    for &alpha in &alphas {
        for &mu in &[0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0] {
            for &theta in &[0.3, 0.4, 0.5, 0.6, 0.7] {
                for &c in &[1.0, 1.5, 2.0, 3.0] {
                    let k = Knobs {
                        alpha,
                        theta,
                        mu,
                        c,
                    };
                    if c * alpha <= 1.0 {
                        continue;
                    }
                    let cert = certify_tracking(inp, g, &k, variant);
                    if let Some(b) = &cert.bounds {
                        if best
                            .as_ref()
                            .and_then(|x| x.bounds.as_ref())
                            .is_none_or(|bb| b.r1 < bb.r1)
                        {
                            best = Some(cert);
                        }
                    }
                }
            }
        }
    }
    best
}

/// Set-point result for `pd-gravity` (Takegaki-Arimoto, docs/theory.md §9.1): global asymptotic stability for any SPD
/// gains (LaSalle), and exponential stability on `{|e| <= E}` at rate `1 / (2 delta(E))` for each `E` given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetPointResult {
    /// Which law.
    pub law: String,
    /// The verdict.
    pub status: Status,
    /// The statement.
    pub statement: String,
    /// Conditions (for desired gravity: `k_p,min > k_g`).
    pub conditions: Vec<Condition>,
    /// `(E, rate)` pairs (1/s) of the exponential estimate, when available.
    pub rates: Vec<(f64, f64)>,
    /// Smallest uniform scale of the gains that satisfies the conditions.
    pub min_scale: Option<f64>,
}

/// Takegaki-Arimoto with the saturated V (docs/theory.md §9.1): `a1 = k_p,min - mu k_d,max / 2`,
/// `a2 = k_d,min - max(lambda_M / alpha, k_C) - k_d,max / (2 mu alpha)`, `delta(E) = max(eta3 (alpha + E) / a1, eta4 / a2)`.
pub fn takegaki_arimoto(
    rc: &RobotConstants,
    g: &GainBounds,
    k: &Knobs,
    sets: &[f64],
) -> SetPointResult {
    let a1 = g.kp_min - k.mu * g.kd_max / 2.0;
    let a2 = g.kd_min
        - (rc.lambda_big_m.value / k.alpha).max(rc.k_c.value)
        - g.kd_max / (2.0 * k.mu * k.alpha);
    let eta1 = 0.5 * (g.kp_min - k.c * rc.lambda_big_m.value / k.alpha);
    let eta3 = 0.5 * (g.kp_max + k.c * rc.lambda_big_m.value / k.alpha);
    let eta4 = 0.5 * (1.0 + 1.0 / (k.c * k.alpha)) * rc.lambda_big_m.value;
    let rates = if a1 > 0.0 && a2 > 0.0 && eta1 > 0.0 && k.c * k.alpha > 1.0 {
        sets.iter()
            .map(|&e| (e, 1.0 / (2.0 * (eta3 * (k.alpha + e) / a1).max(eta4 / a2))))
            .collect()
    } else {
        Vec::new()
    };
    let label_ok = [&rc.lambda_m, &rc.lambda_big_m, &rc.k_c]
        .iter()
        .all(|l| l.label != Label::Estimate);
    SetPointResult {
        law: "pd-gravity".into(),
        status: if label_ok || rates.is_empty() {
            Status::Certified
        } else {
            Status::CertifiedNumerical
        },
        statement: "global asymptotic stability of the set point for any SPD gains (V1 = e'Kp e/2 + q'M q'/2, \
                    V1' = -q'Kd q', LaSalle); exponential on {|e| <= E} at the rates listed"
            .into(),
        conditions: vec![
            Condition {
                name: "SPD".into(),
                requirement: "Kp, Kd symmetric positive definite".into(),
                margin: g.kp_min.min(g.kd_min),
            },
        ],
        rates,
        min_scale: Some(0.0),
    }
}

/// PD with desired gravity at a set point (docs/theory.md §9.2): unique equilibrium and global asymptotic stability
/// when `k_p,min > k_g`.
pub fn desired_gravity_set_point(rc: &RobotConstants, g: &GainBounds) -> SetPointResult {
    let margin = g.kp_min - rc.k_g.value;
    SetPointResult {
        law: "pd-desired-gravity".into(),
        status: if margin <= 0.0 {
            Status::NotCertified
        } else if rc.k_g.label == Label::Estimate {
            Status::CertifiedNumerical
        } else {
            Status::Certified
        },
        statement: "unique equilibrium e = 0 and global asymptotic stability (V2 with the potential energy, LaSalle) \
                    when k_p,min > k_g"
            .into(),
        conditions: vec![Condition {
            name: "kp>kg".into(),
            requirement: format!("k_p,min > k_g = {:.4}", rc.k_g.value),
            margin,
        }],
        rates: Vec::new(),
        min_scale: Some(rc.k_g.value / g.kp_min),
    }
}

/// Tube localisation (docs/theory.md §7.3): starting from the ultimate bound `e_start`, re-derive the certificate with
/// the robot constants and `K1` of the tube `{q_d + e : |e| <= E_k}` and iterate
/// `E_(k+1) = min(E_k, r1(E_k))` until it stops decreasing, with `r1 = E*` (docs/theory.md's iteration) or, with
/// `with_level_set`, the smaller of `E*` and the level-set bound of §7.1 (also a valid ultimate bound, so every
/// iterate stays valid).
/// `tube_constants(E)` returns the tube's robot constants and `K1`. Returns the final tightening (with the velocity
/// re-bound and the rate of the last certificate) and the tube constants used.
pub fn tube_localisation(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    e_start: f64,
    with_level_set: bool,
    mut tube_constants: impl FnMut(f64) -> (RobotConstants, f64),
) -> Option<(Tightening, RobotConstants, f64)> {
    let mut e = e_start;
    let mut last: Option<(Tightening, RobotConstants, f64)> = None;
    for _ in 0..60 {
        let (rc, k1) = tube_constants(e);
        let mut tin = inp.clone();
        tin.robot = &rc;
        tin.k1_override = Some(Labeled::derived(
            k1,
            &[&inp.trajectory.v_d, &inp.trajectory.a_d],
            format!("tube K1 over |e| <= {e:.4}"),
        ));
        let cert = certify_tracking(&tin, g, k, Variant::GravityTracking);
        let b = cert.bounds.as_ref()?;
        let r1 = if with_level_set {
            b.r1.min(level_set(b, &cert.derived, k).r1.unwrap_or(f64::INFINITY))
        } else {
            b.r1
        };
        let next = e.min(r1);
        let r2 = velocity_rebound(&rc, g, &cert.derived, next).and_then(|t| t.r2);
        last = Some((
            Tightening {
                method: format!(
                    "tube localisation{} (docs/theory.md 7.3): K1 = {k1:.4}, lambda_m = {:.5}, lambda_M = {:.5} ({} tube constants)",
                    if with_level_set { " with level sets" } else { "" },
                    rc.lambda_m.value,
                    rc.lambda_big_m.value,
                    [&rc.lambda_m, &rc.lambda_big_m, &rc.k_c]
                        .iter()
                        .map(|l| l.label)
                        .max()
                        .unwrap_or(crate::constants::Label::Exact)
                        .name()
                ),
                r1: Some(next),
                r2,
                rate: Some(b.rate),
            },
            rc.clone(),
            k1,
        ));
        if next >= e * (1.0 - 1e-4) {
            break;
        }
        e = next;
    }
    last
}
