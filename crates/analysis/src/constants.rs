//! Robot and trajectory constants of docs/theory.md §1 and §8, each labelled with how it was obtained.
//!
//! For the closed-form 2-link arm every robot constant is EXACT or RIGOROUS:
//! * `M` is affine in `cos q2` in [-1, 1]; `lambda_min` is concave and `lambda_max` convex in `M`, so both extremes
//!   sit at `cos q2 = +-1` (EXACT).
//! * `C(q, x) y = p2 sin q2 B(x) y` with `B(x) = [[-x2, -(x1 + x2)], [x1, 0]]`, so
//!   `k_C = p2 max_{|x| = 1} sigma_max(B(x))` (the sup over `q` is at `|sin q2| = 1`). `sigma_max(B(x))` is
//!   evaluated in closed form on an angle grid of `x` and inflated by `1 / (1 - h/2)` (its Lipschitz bound in the
//!   angle), which makes it RIGOROUS.
//! * `dG/dq` is affine in `(sin q1, sin(q1 + q2))` and `G` in `(cos q1, cos(q1 + q2))`, each ranging over the box
//!   [-1, 1]^2 independently; norms are convex, so `k_g` and `G-bar` are their maxima at the four vertices (EXACT).
//!
//! Trajectory constants (§8.4) of closed-form references (set points, sinusoids, quintics, the analytic-IK circle)
//! are RIGOROUS upper bounds from an interval branch-and-bound over time (`crate::reference_bounds`). Other
//! references are sampled densely over the horizon (or one period) and inflated:
//! `v_d <= max |q_d'| + a_d dt / 2`, `a_d <= max |q_d''| + j_d dt / 2`, with `j_d` the largest finite-difference jerk
//! with a 25 % margin. Because `j_d` is sampled, those `v_d` and `a_d` are ESTIMATEs.

use armctl_control::Reference;
use armctl_dynamics::planar2::Planar2;
use nalgebra::{Matrix2, Vector2};
use serde::Serialize;

/// How a constant was obtained (docs/theory.md §6 step 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Label {
    /// The exact value.
    #[serde(rename = "EXACT")]
    Exact,
    /// A bound valid by construction.
    #[serde(rename = "RIGOROUS")]
    Rigorous,
    /// Sampled, without a rigorous inflation.
    #[serde(rename = "ESTIMATE")]
    Estimate,
}

impl Label {
    /// Upper-case name, as reported.
    pub fn name(self) -> &'static str {
        match self {
            Label::Exact => "EXACT",
            Label::Rigorous => "RIGOROUS",
            Label::Estimate => "ESTIMATE",
        }
    }
}

/// A value with its label and the method that produced it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Labeled {
    /// The value.
    pub value: f64,
    /// How trustworthy it is.
    pub label: Label,
    /// How it was computed.
    pub method: String,
}

impl Labeled {
    /// A labelled value.
    pub fn new(value: f64, label: Label, method: impl Into<String>) -> Self {
        Self {
            value,
            label,
            method: method.into(),
        }
    }

    /// A value derived from others: it takes the worst of their labels.
    pub fn derived(value: f64, from: &[&Labeled], method: impl Into<String>) -> Self {
        let label = from.iter().map(|l| l.label).max().unwrap_or(Label::Exact);
        Self::new(value, label, method)
    }
}

/// Robot constants (docs/theory.md §1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotConstants {
    /// `inf_q lambda_min(M(q))`.
    pub lambda_m: Labeled,
    /// `sup_q lambda_max(M(q))`.
    pub lambda_big_m: Labeled,
    /// Smallest `k` with `|C(q, x) y| <= k |x| |y|`.
    pub k_c: Labeled,
    /// `sup_q |dG/dq|` (N m/rad).
    pub k_g: Labeled,
    /// `sup_q |G(q)|` (N m).
    pub g_bar: Labeled,
    /// `sup_q |dM/dq2|` as used for Lipschitz inflations (planar2: `p2 (1 + sqrt 2)`).
    pub l_m: f64,
}

fn sym2_eigen(m: &Matrix2<f64>) -> (f64, f64) {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean - r, mean + r)
}

/// Spectral norm of a 2 x 2 matrix in closed form.
pub fn norm2(m: &Matrix2<f64>) -> f64 {
    let (_, hi) = sym2_eigen(&(m.transpose() * m));
    hi.max(0.0).sqrt()
}

/// `max_{|x|=1} sigma_max(B(x))` for the 2-link Coriolis pattern, rigorously bounded from above on `samples`
/// angles in [0, pi) (the function has period pi and is 1-Lipschitz relative to itself in the angle).
pub fn planar2_kappa(samples: usize) -> (f64, f64) {
    let h = std::f64::consts::PI / samples as f64;
    let mut best = 0.0f64;
    for k in 0..samples {
        let (s, c) = (k as f64 * h).sin_cos();
        let b = Matrix2::new(-s, -(c + s), c, 0.0);
        best = best.max(norm2(&b));
    }
    // sigma(phi) <= sigma(phi_k) + sigma_max |phi - phi_k| with |phi - phi_k| <= h / 2.
    (best, best / (1.0 - h / 2.0))
}

/// The robot constants of the closed-form 2-link arm.
pub fn planar2_constants(arm: &Planar2) -> RobotConstants {
    let (m_plus, m_minus) = (arm.mass_from_cos(1.0), arm.mass_from_cos(-1.0));
    let (lo_p, hi_p) = sym2_eigen(&m_plus);
    let (lo_m, hi_m) = sym2_eigen(&m_minus);
    let (_, p2, _) = arm.inertia_parameters();
    let samples = 200_000;
    let (kappa_grid, kappa_bound) = planar2_kappa(samples);
    let (g1, g2) = arm.gravity_parameters();
    let mut k_g = 0.0f64;
    let mut g_bar = 0.0f64;
    for s1 in [-1.0, 1.0] {
        for s12 in [-1.0, 1.0] {
            // dG/dq = -[[g1 s1 + g2 s12, g2 s12], [g2 s12, g2 s12]]
            let dg = Matrix2::new(g1 * s1 + g2 * s12, g2 * s12, g2 * s12, g2 * s12);
            k_g = k_g.max(norm2(&dg));
            let g = Vector2::new(g1 * s1 + g2 * s12, g2 * s12);
            g_bar = g_bar.max(g.norm());
        }
    }
    RobotConstants {
        lambda_m: Labeled::new(
            lo_p.min(lo_m),
            Label::Exact,
            "vertices cos q2 = +-1 (M affine in cos q2, lambda_min concave)",
        ),
        lambda_big_m: Labeled::new(
            hi_p.max(hi_m),
            Label::Exact,
            "vertices cos q2 = +-1 (M affine in cos q2, lambda_max convex)",
        ),
        k_c: Labeled::new(
            p2 * kappa_bound,
            Label::Rigorous,
            format!(
                "p2 max_x sigma(B(x)) on a {samples}-angle grid ({:.7}) with Lipschitz inflation, at |sin q2| = 1",
                kappa_grid
            ),
        ),
        k_g: Labeled::new(
            k_g,
            Label::Exact,
            "vertices of (sin q1, sin(q1 + q2)) in [-1, 1]^2 (dG/dq affine, norm convex)",
        ),
        g_bar: Labeled::new(
            g_bar,
            Label::Exact,
            "vertices of (cos q1, cos(q1 + q2)) in [-1, 1]^2 (G affine, norm convex)",
        ),
        l_m: p2 * (1.0 + std::f64::consts::SQRT_2),
    }
}

/// Trajectory constants (docs/theory.md §8.4).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryConstants {
    /// `sup |q_d'|` (rad/s).
    pub v_d: Labeled,
    /// `sup |q_d''|` (rad/s^2).
    pub a_d: Labeled,
    /// Bound on `|q_d'''|` used for the inflation (rad/s^3).
    pub j_d: f64,
    /// Raw sampled maxima `(max |q_d'|, max |q_d''|)`.
    pub sampled: (f64, f64),
    /// Sampling interval (s).
    pub dt: f64,
    /// `[t0, t1]` actually sampled (one period for periodic references).
    pub window: [f64; 2],
}

/// Samples `reference` on `[t0, t1]` (one period when shorter and the reference is periodic) every `dt`.
pub fn trajectory_constants<const N: usize>(
    reference: &dyn Reference<N>,
    t0: f64,
    t1: f64,
    dt: f64,
) -> TrajectoryConstants {
    let t1 = match reference.period() {
        Some(p) if p < t1 - t0 => t0 + p,
        _ => t1,
    };
    let count = ((t1 - t0) / dt).ceil().max(1.0) as usize;
    let h = (t1 - t0) / count as f64;
    let (mut vmax, mut amax, mut jmax) = (0.0f64, 0.0f64, 0.0f64);
    let mut prev: Option<armctl_dynamics::VecN<N>> = None;
    for k in 0..=count {
        let s = reference.sample(t0 + k as f64 * h);
        vmax = vmax.max(s.v.norm());
        amax = amax.max(s.a.norm());
        if let Some(p) = prev {
            jmax = jmax.max((s.a - p).norm() / h);
        }
        prev = Some(s.a);
    }
    if reference.is_set_point() {
        return TrajectoryConstants {
            v_d: Labeled::new(0.0, Label::Exact, "set point"),
            a_d: Labeled::new(0.0, Label::Exact, "set point"),
            j_d: 0.0,
            sampled: (0.0, 0.0),
            dt: h,
            window: [t0, t1],
        };
    }
    if let Some(tc) = rigorous_trajectory_constants(reference, t0, t1, (vmax, amax), h) {
        return tc;
    }
    let j_d = 1.25 * jmax;
    let a_d = amax + j_d * h / 2.0;
    let v_d = vmax + a_d * h / 2.0;
    let method = format!(
        "{} samples every {h:.3e} s on [{t0}, {t1}] s, inflated by the next derivative's bound times dt/2 (jerk sampled, +25 %)",
        count + 1
    );
    TrajectoryConstants {
        v_d: Labeled::new(v_d, Label::Estimate, method.clone()),
        a_d: Labeled::new(a_d, Label::Estimate, method),
        j_d,
        sampled: (vmax, amax),
        dt: h,
        window: [t0, t1],
    }
}

/// The trajectory constants of a closed-form reference by interval branch-and-bound over `[t0, t1]`
/// (`crate::reference_bounds`), all RIGOROUS; `None` when the reference has no closed form or the search fails.
fn rigorous_trajectory_constants<const N: usize>(
    reference: &dyn Reference<N>,
    t0: f64,
    t1: f64,
    sampled: (f64, f64),
    dt: f64,
) -> Option<TrajectoryConstants> {
    use crate::reference_bounds::{sup_norm, Derivative};
    let analytic = reference.analytic()?;
    let v = sup_norm(&analytic, Derivative::Velocity, t0, t1)?;
    let a = sup_norm(&analytic, Derivative::Acceleration, t0, t1)?;
    let j = sup_norm(&analytic, Derivative::Jerk, t0, t1)?;
    let method = |what: &str, b: &crate::reference_bounds::SupBound| {
        format!(
            "interval Taylor branch-and-bound of sup |{what}| on [{t0}, {t1}] s ({} boxes; largest value at a \
             point {:.7})",
            b.boxes, b.best
        )
    };
    Some(TrajectoryConstants {
        v_d: Labeled::new(v.upper, Label::Rigorous, method("q_d'", &v)),
        a_d: Labeled::new(a.upper, Label::Rigorous, method("q_d''", &a)),
        j_d: j.upper,
        sampled,
        dt,
        window: [t0, t1],
    })
}

/// Smallest `|det J| = l1 l2 |sin q2|` of the 2-link arm along a reference over `[t0, t1]` (m^2).
pub fn planar2_min_det_j(
    arm: &Planar2,
    reference: &dyn Reference<2>,
    t0: f64,
    t1: f64,
    dt: f64,
) -> f64 {
    let count = ((t1 - t0) / dt).ceil().max(1.0) as usize;
    let (l1, l2) = (arm.params().l1, arm.params().l2);
    (0..=count)
        .map(|k| {
            let q = reference.sample(t0 + (t1 - t0) * k as f64 / count as f64).q;
            l1 * l2 * q[1].sin().abs()
        })
        .fold(f64::INFINITY, f64::min)
}

/// `K1_tight = sup_{t, q} |M(q) q_d''(t) + C(q, q_d'(t)) q_d'(t)|` (docs/theory.md §7.4) for the 2-link arm, on a
/// `(t, q2)` grid (`M` and `C` depend on `q2` only) with Lipschitz inflation in both variables.
///
/// Returns the value; it is an ESTIMATE when the trajectory constants are.
pub fn planar2_k1_tight(
    arm: &Planar2,
    reference: &dyn Reference<2>,
    rc: &RobotConstants,
    tc: &TrajectoryConstants,
    time_samples: usize,
    angle_samples: usize,
) -> f64 {
    let [t0, t1] = tc.window;
    let ht = (t1 - t0) / time_samples as f64;
    let hq = std::f64::consts::TAU / angle_samples as f64;
    let mut best = 0.0f64;
    let trig: Vec<(f64, f64)> = (0..angle_samples)
        .map(|k| (k as f64 * hq).sin_cos())
        .collect();
    for i in 0..=time_samples {
        let s = reference.sample(t0 + i as f64 * ht);
        for &(s2, c2) in &trig {
            let f = arm.mass_from_cos(c2) * s.a + arm.coriolis_from_sin(s2, &s.v) * s.v;
            best = best.max(f.norm());
        }
    }
    let (_, p2, _) = arm.inertia_parameters();
    let (_, kappa) = planar2_kappa(20_000);
    let l_q = rc.l_m * tc.a_d.value + p2 * kappa * tc.v_d.value.powi(2);
    let l_t = rc.lambda_big_m.value * tc.j_d + 2.0 * rc.k_c.value * tc.v_d.value * tc.a_d.value;
    best + l_q * hq / 2.0 + l_t * ht / 2.0
}

/// `Delta G-bar = sup_{q, t} |G(q) - G(q_d(t))|` for the 2-link arm (docs/theory.md §9.3): for each sampled `t` the
/// sup over `q` is exact (`G` is affine in `(cos q1, cos(q1 + q2))` on a box, the norm convex: the vertices),
/// and the sampling in `t` is inflated by `k_g v_d dt / 2` (the rate of change of `G(q_d(t))`).
pub fn planar2_delta_g_bar(
    arm: &Planar2,
    reference: &dyn Reference<2>,
    tc: &TrajectoryConstants,
) -> Labeled {
    let (g1, g2) = arm.gravity_parameters();
    let [t0, t1] = tc.window;
    let count = ((t1 - t0) / tc.dt).ceil().max(1.0) as usize;
    let mut best = 0.0f64;
    for k in 0..=count {
        let gd = arm.gravity_vector(&reference.sample(t0 + (t1 - t0) * k as f64 / count as f64).q);
        for c1 in [-1.0, 1.0] {
            for c12 in [-1.0, 1.0] {
                let g = Vector2::new(g1 * c1 + g2 * c12, g2 * c12);
                best = best.max((g - gd).norm());
            }
        }
    }
    let rc = planar2_constants(arm);
    let value = best + rc.k_g.value * tc.v_d.value * tc.dt / 2.0;
    Labeled::derived(
        value,
        &[&tc.v_d, &rc.k_g],
        "vertices of (cos q1, cos(q1 + q2)) at each sampled t, inflated by k_g v_d dt / 2",
    )
}

/// Robot constants and `K1` over the tube `{q_d(t) + e : |e| <= e_max}` of the 2-link arm (docs/theory.md §7.3).
///
/// `|e| <= E` bounds `|e2| <= E`, so `q2` stays in `[min q_d2 - E, max q_d2 + E]`: `lambda_m`, `lambda_M` are
/// exact over that interval (vertices of the `cos q2` range), `k_C` scales with the largest `|sin q2|` there, and
/// `K1` is the sup over `(t, q2)` with `|q2 - q_d2(t)| <= E` on a grid with Lipschitz inflation.
pub fn planar2_tube_constants(
    arm: &Planar2,
    reference: &dyn Reference<2>,
    rc: &RobotConstants,
    tc: &TrajectoryConstants,
    e_max: f64,
    time_samples: usize,
    angle_samples: usize,
) -> (RobotConstants, f64) {
    let [t0, t1] = tc.window;
    let ht = (t1 - t0) / time_samples as f64;
    let samples: Vec<_> = (0..=time_samples)
        .map(|i| reference.sample(t0 + i as f64 * ht))
        .collect();
    let (lo, hi) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(s.q[1]), b.max(s.q[1]))
        });
    let (lo, hi) = (lo - e_max, hi + e_max);
    // Extremes of cos and |sin| over [lo, hi]: endpoints and interior multiples of pi/2 (at most five of them
    // below a full turn; a wider interval, or one too large to step through, holds every value).
    let (mut c_range, mut s_max) = ((-1.0, 1.0), 1.0);
    if hi - lo < std::f64::consts::TAU {
        c_range = (lo.cos().min(hi.cos()), lo.cos().max(hi.cos()));
        s_max = lo.sin().abs().max(hi.sin().abs());
        let mut k = (lo / std::f64::consts::FRAC_PI_2).ceil();
        while k * std::f64::consts::FRAC_PI_2 <= hi {
            let x = k * std::f64::consts::FRAC_PI_2;
            c_range = (c_range.0.min(x.cos()), c_range.1.max(x.cos()));
            s_max = s_max.max(x.sin().abs());
            k += 1.0;
        }
    }
    let (a_lo, a_hi) = sym2_eigen(&arm.mass_from_cos(c_range.0));
    let (b_lo, b_hi) = sym2_eigen(&arm.mass_from_cos(c_range.1));
    let (_, p2, _) = arm.inertia_parameters();
    let (_, kappa) = planar2_kappa(20_000);
    let mut tube = rc.clone();
    let method = format!("tube |e| <= {e_max:.4}: q2 in [{lo:.4}, {hi:.4}]");
    tube.lambda_m = Labeled::new(
        a_lo.min(b_lo),
        rc.lambda_m.label,
        format!("{method}, vertices of cos q2"),
    );
    tube.lambda_big_m = Labeled::new(
        a_hi.max(b_hi),
        rc.lambda_big_m.label,
        format!("{method}, vertices of cos q2"),
    );
    tube.k_c = Labeled::new(
        p2 * kappa * s_max,
        rc.k_c.label,
        format!("{method}, max |sin q2| = {s_max:.6}"),
    );
    let hq = 2.0 * e_max / angle_samples.max(1) as f64;
    let mut best = 0.0f64;
    for s in &samples {
        for j in 0..=angle_samples {
            let q2 = s.q[1] - e_max + j as f64 * hq;
            let (s2, c2) = q2.sin_cos();
            let f = arm.mass_from_cos(c2) * s.a + arm.coriolis_from_sin(s2, &s.v) * s.v;
            best = best.max(f.norm());
        }
    }
    let l_q = rc.l_m * tc.a_d.value + p2 * kappa * tc.v_d.value.powi(2);
    // In t the tube moves with q_d2, so the shifted grid adds the drift of q_d2 (|q_d2'| <= v_d) to the q-rate.
    let l_t = rc.lambda_big_m.value * tc.j_d
        + 2.0 * rc.k_c.value * tc.v_d.value * tc.a_d.value
        + l_q * tc.v_d.value;
    (tube, best + l_q * hq / 2.0 + l_t * ht / 2.0)
}

/// Robot constants of any model by sampling (ESTIMATE: no inflation), for arms without a closed form.
///
/// `samples` seeded random configurations with `q1 = 0` for the inertia and Coriolis bounds (`M` and `C` do not
/// depend on the first joint of a fixed base), all joints random for gravity. `k_C(q)` is bounded per sample by
/// `sqrt(sum_k |Gamma_k(q)|^2)` with `(Gamma_k)_ij = c_ijk` (rigorous per `q`, sampled over `q`); `k_g` uses central
/// differences of `G`.
pub fn sampled_constants<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    model: &D,
    samples: usize,
    seed: u64,
) -> RobotConstants {
    use armctl_dynamics::VecN;
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(seed);
    let mut next = move || rng.symmetric(std::f64::consts::PI);
    let mut ws = model.workspace();
    let (mut lm, mut lbig, mut kc, mut kg, mut gbar) =
        (f64::INFINITY, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    const H: f64 = 1e-6;
    for _ in 0..samples {
        let mut q = VecN::<N>::from_fn(|_, _| next());
        let full = q;
        q[0] = 0.0;
        let m = model.mass_matrix(&mut ws, &q);
        let e = nalgebra::DMatrix::from_iterator(N, N, m.iter().copied()).symmetric_eigenvalues();
        lm = lm.min(e.min());
        lbig = lbig.max(e.max());
        kc = kc.max(gamma_bound(model, &mut ws, &q));
        let g = model.gravity(&mut ws, &full);
        gbar = gbar.max(g.norm());
        let mut dg = nalgebra::DMatrix::<f64>::zeros(N, N);
        for j in 0..N {
            let mut d = VecN::<N>::zeros();
            d[j] = H;
            let col = (model.gravity(&mut ws, &(full + d)) - model.gravity(&mut ws, &(full - d)))
                / (2.0 * H);
            for i in 0..N {
                dg[(i, j)] = col[i];
            }
        }
        let sv = dg.singular_values();
        kg = kg.max(sv.max());
    }
    let method = format!("sampled at {samples} seeded random configurations, no inflation");
    RobotConstants {
        lambda_m: Labeled::new(lm, Label::Estimate, method.clone()),
        lambda_big_m: Labeled::new(lbig, Label::Estimate, method.clone()),
        k_c: Labeled::new(
            kc,
            Label::Estimate,
            format!("Gamma-bound per configuration, {method}"),
        ),
        k_g: Labeled::new(
            kg,
            Label::Estimate,
            format!("central differences of G, {method}"),
        ),
        g_bar: Labeled::new(gbar, Label::Estimate, method),
        l_m: 2.0 * kc,
    }
}

/// Robot constants of a URDF/DH arm: RIGOROUS by interval branch-and-bound ([`crate::rigorous`]) where the search
/// gives a usable bound, else the sampled ESTIMATEs of [`sampled_constants`], with the reason in the method.
///
/// `lambda_m`, `lambda_M` and `k_C` come from one search over the joints not attached to the base; they are used
/// together when the rigorous `lambda_m` is positive (a non-positive lower bound proves nothing; the floor of
/// [`crate::rigorous::lambda_min_floor`] makes it positive on every all-revolute arm whose bodies have rotational
/// inertia), else all three are the estimates and the method names the rigorous bounds reached. `k_g` and `G-bar`
/// come from a search over every joint; their bounds are valid whatever the budget, so they are RIGOROUS whenever
/// the search runs. Each method states the boxes evaluated and the gap to the best value sampled at box centres.
pub fn model_constants<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    arm: &D,
    rigor: &crate::rigorous::RigorOptions,
) -> RobotConstants {
    model_constants_and_estimates(arm, rigor).0
}

/// [`model_constants`], and the same with the sampled ESTIMATEs of `lambda_m`, `lambda_M` and `k_C` when the
/// rigorous ones replaced them without the search converging (the budget reached: valid bounds, possibly far from
/// the true extremes; the certificate then also tries the estimates, docs/theory.md §8.1).
pub fn model_constants_and_estimates<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    arm: &D,
    rigor: &crate::rigorous::RigorOptions,
) -> (RobotConstants, Option<RobotConstants>) {
    use crate::rigorous::{gravity_bounds, inertia_bounds, Bound};
    let sampled = sampled_constants(arm, 2000, 1);
    let Some((model, _)) = arm.tree() else {
        return (sampled, None);
    };
    let mut unconverged = false;
    // A RIGOROUS constant from bound `b`, its method `prefix` followed by how the search went.
    let rigorous = |b: &Bound, boxes: usize, converged: bool, what: &str, prefix: &str| {
        Labeled::new(
            b.bound,
            Label::Rigorous,
            format!(
                "{prefix}interval branch-and-bound over {what}: {boxes} boxes, {}; within {:.1} % of the best value at a box centre ({})",
                if converged { "converged" } else { "budget reached" },
                100.0 * b.gap(),
                fmt_sig(b.sample),
            ),
        )
    };
    let mut rc = sampled.clone();
    match inertia_bounds::<N>(model, rigor) {
        Ok(ib) if ib.lambda_m.bound > 0.0 => {
            let what = format!(
                "{} joint angles (base joints omitted: M does not depend on them)",
                ib.dims
            );
            let (boxes, converged) = (ib.boxes, ib.converged);
            rc.lambda_m = rigorous(&ib.lambda_m, boxes, converged, &what, "");
            if ib.floor == Some(ib.lambda_m.bound) {
                rc.lambda_m.method = format!(
                    "the rotational-inertia floor 1 / lambda_max((1 + P) D^-1 (1 + P)^T) over every configuration \
                     (docs/theory.md 8.1), above every box of the {}",
                    rc.lambda_m.method
                );
            }
            unconverged = !converged;
            rc.lambda_big_m = rigorous(&ib.lambda_big_m, boxes, converged, &what, "");
            if ib.ceiling == Some(ib.lambda_big_m.bound) {
                rc.lambda_big_m.method = format!(
                    "the ceiling lambda_max(sum_b m_b d_b d_b^T + lambda_max(I_c,b) e_b e_b^T) over every \
                     configuration (docs/theory.md 8.1), below every box of the {}",
                    rc.lambda_big_m.method
                );
            }
            rc.k_c = rigorous(
                &ib.k_c,
                boxes,
                converged,
                &what,
                "Gamma-bound sqrt(sum_k |Gamma_k|^2), ",
            );
            rc.l_m = 2.0 * ib.k_c.bound;
        }
        Ok(ib) => {
            let note = format!(
                "; the rigorous search ({} boxes over {} angles) reached only lambda_m >= {}, lambda_M <= {}, k_C <= {}",
                ib.boxes,
                ib.dims,
                fmt_sig(ib.lambda_m.bound),
                fmt_sig(ib.lambda_big_m.bound),
                fmt_sig(ib.k_c.bound)
            );
            for c in [&mut rc.lambda_m, &mut rc.lambda_big_m, &mut rc.k_c] {
                c.method.push_str(&note);
            }
        }
        Err(e) => {
            for c in [&mut rc.lambda_m, &mut rc.lambda_big_m, &mut rc.k_c] {
                c.method.push_str(&format!("; no rigorous bound: {e}"));
            }
        }
    }
    match gravity_bounds::<N>(model, rigor) {
        Ok(gb) => {
            let what = format!("all {N} joint angles");
            let (boxes, converged) = (gb.boxes, gb.converged);
            rc.k_g = rigorous(
                &gb.k_g,
                boxes,
                converged,
                &what,
                "|dG/dq|_2 from interval derivatives, ",
            );
            rc.g_bar = rigorous(&gb.g_bar, boxes, converged, &what, "");
        }
        Err(e) => {
            for c in [&mut rc.k_g, &mut rc.g_bar] {
                c.method.push_str(&format!("; no rigorous bound: {e}"));
            }
        }
    }
    // The inertia constants sampled, the gravity ones as found.
    let estimates = unconverged.then(|| RobotConstants {
        lambda_m: sampled.lambda_m,
        lambda_big_m: sampled.lambda_big_m,
        k_c: sampled.k_c,
        l_m: sampled.l_m,
        ..rc.clone()
    });
    (rc, estimates)
}

/// Five significant digits, for method strings.
pub(crate) fn fmt_sig(x: f64) -> String {
    armctl_sim::format::sig(x, 5)
}

/// The Gamma-bound `sqrt(sum_k |Gamma_k(q)|_2^2)` on `k_C` at one configuration, `(Gamma_k)_ij = c_ijk`.
fn gamma_bound<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    model: &D,
    ws: &mut D::Workspace,
    q: &armctl_dynamics::VecN<N>,
) -> f64 {
    use armctl_dynamics::VecN;
    // Gamma_k[i][j] = c_ijk = C(q, e_i)[k][j], symmetrised in i, j.
    let cs: Vec<_> = (0..N)
        .map(|i| {
            let mut ei = VecN::<N>::zeros();
            ei[i] = 1.0;
            model.coriolis_matrix(ws, q, &ei)
        })
        .collect();
    let mut sum = 0.0;
    for k in 0..N {
        let gk = nalgebra::DMatrix::from_fn(N, N, |i, j| 0.5 * (cs[i][(k, j)] + cs[j][(k, i)]));
        let norm = gk
            .symmetric_eigenvalues()
            .iter()
            .fold(0.0f64, |a, x| a.max(x.abs()));
        sum += norm * norm;
    }
    sum.sqrt()
}

/// How a sampled constant samples: `time + 1` instants of the trajectory window, `points` configurations (or
/// offsets) per instant, drawn from `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampling {
    /// Time intervals of the window (`time + 1` instants).
    pub time: usize,
    /// Configurations or offsets per instant.
    pub points: usize,
    /// Seed of the draws.
    pub seed: u64,
}

/// `K1_tight = sup_{t, q} |M(q) q_d''(t) + C(q, q_d'(t)) q_d'(t)|` (docs/theory.md §7.4) of any model, sampled: the
/// reference at `sampling.time + 1` instants of the trajectory window times `sampling.points` seeded configurations with
/// the base joint at 0 (`M` and `C` do not depend on it). No Lipschitz inflation (that needs a bound on the
/// derivative of `C` in `q`), so it is an ESTIMATE; returns the value and its method.
pub fn sampled_k1_tight<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    model: &D,
    reference: &dyn Reference<N>,
    tc: &TrajectoryConstants,
    sampling: Sampling,
) -> (f64, String) {
    use armctl_dynamics::VecN;
    let (time_samples, q_samples) = (sampling.time, sampling.points);
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(sampling.seed);
    let qs: Vec<VecN<N>> = (0..q_samples)
        .map(|_| {
            let mut q = VecN::<N>::from_fn(|_, _| rng.symmetric(std::f64::consts::PI));
            q[0] = 0.0;
            q
        })
        .collect();
    let mut ws = model.workspace();
    let [t0, t1] = tc.window;
    let ht = (t1 - t0) / time_samples.max(1) as f64;
    let mut best = 0.0f64;
    for i in 0..=time_samples {
        let s = reference.sample(t0 + i as f64 * ht);
        for q in &qs {
            let f =
                model.mass_matrix(&mut ws, q) * s.a + model.coriolis_matrix(&mut ws, q, &s.v) * s.v;
            best = best.max(f.norm());
        }
    }
    (
        best,
        format!(
            "sampled at {} instants x {q_samples} seeded configurations, no inflation (ESTIMATE)",
            time_samples + 1
        ),
    )
}

/// Robot constants and `K1` over the tube `{q_d(t) + e : |e| <= E}` (docs/theory.md §7.3) of any model, sampled: the
/// reference at `sampling.time + 1` instants times `sampling.points` seeded offsets `e` in the ball (directions uniform,
/// radii `E u^(1/N)`, plus `e = 0`). `lambda_m`, `lambda_M` and `k_C` (the Gamma-bound per configuration) are
/// ESTIMATEs; `k_g`, `G-bar` stay the global ones of `rc`.
pub fn sampled_tube_constants<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    model: &D,
    reference: &dyn Reference<N>,
    rc: &RobotConstants,
    tc: &TrajectoryConstants,
    e_max: f64,
    sampling: Sampling,
) -> (RobotConstants, f64) {
    use armctl_dynamics::VecN;
    let (time_samples, ball_samples) = (sampling.time, sampling.points);
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(sampling.seed);
    let mut offsets = vec![VecN::<N>::zeros()];
    for _ in 0..ball_samples {
        // A Gaussian direction by Box-Muller, scaled to a radius with the ball's volume distribution.
        let dir = VecN::<N>::from_fn(|_, _| {
            let (u1, u2) = (rng.next_f64().max(f64::MIN_POSITIVE), rng.next_f64());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        });
        let r = e_max * rng.next_f64().powf(1.0 / N as f64);
        offsets.push(dir * (r / dir.norm().max(f64::MIN_POSITIVE)));
    }
    let mut ws = model.workspace();
    let [t0, t1] = tc.window;
    let ht = (t1 - t0) / time_samples.max(1) as f64;
    let (mut lm, mut lbig, mut kc, mut k1) = (f64::INFINITY, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..=time_samples {
        let s = reference.sample(t0 + i as f64 * ht);
        for e in &offsets {
            let q = s.q + e;
            let m = model.mass_matrix(&mut ws, &q);
            let ev =
                nalgebra::DMatrix::from_iterator(N, N, m.iter().copied()).symmetric_eigenvalues();
            lm = lm.min(ev.min());
            lbig = lbig.max(ev.max());
            kc = kc.max(gamma_bound(model, &mut ws, &q));
            k1 = k1.max((m * s.a + model.coriolis_matrix(&mut ws, &q, &s.v) * s.v).norm());
        }
    }
    let method = format!(
        "tube |e| <= {e_max:.4}, sampled at {} instants x {} offsets, no inflation",
        time_samples + 1,
        offsets.len()
    );
    let mut tube = rc.clone();
    tube.lambda_m = Labeled::new(lm, Label::Estimate, method.clone());
    tube.lambda_big_m = Labeled::new(lbig, Label::Estimate, method.clone());
    tube.k_c = Labeled::new(
        kc,
        Label::Estimate,
        format!("Gamma-bound per configuration, {method}"),
    );
    (tube, k1)
}

/// The smallest manipulability `w(q) = prod_k sigma_k(J_p(q))` of the tip's position Jacobian `J_p` (3 x n, world
/// axes) over the reference on `[t0, t1]`, sampled every `dt` at least: the product of the `min(3, n)` largest
/// singular values, which is `sqrt(det(J_p J_p^T))` for `n >= 3` (Yoshikawa's measure), `|det J|` for a square task
/// Jacobian and, for a planar arm whose task plane holds the path, the closed form's `|det J|` (docs/theory.md §8.4
/// asks for it along a Cartesian path: it is where the inverse kinematics behind `q_d'`, `q_d''` is ill-conditioned).
///
/// Returns `None` when the tip frame is unknown.
pub fn min_manipulability<const N: usize, D: armctl_dynamics::Dynamics<N>>(
    arm: &D,
    reference: &dyn Reference<N>,
    t0: f64,
    t1: f64,
    dt: f64,
) -> Option<f64> {
    use armctl_dynamics::algorithms::{jacobian::frame_jacobian, kinematics::forward_kinematics};
    let (model, tip) = arm.tree()?;
    let mut data = armctl_dynamics::model::Data::new(model);
    let count = ((t1 - t0) / dt).ceil().max(1.0) as usize;
    let rank = N.min(3);
    let mut best = f64::INFINITY;
    for k in 0..=count {
        let q = reference.sample(t0 + (t1 - t0) * k as f64 / count as f64).q;
        forward_kinematics(model, &mut data, q.as_slice()).ok()?;
        let j = frame_jacobian(model, &mut data, tip).ok()?;
        let jp = nalgebra::DMatrix::from_row_slice(3, N, &j[..3 * N]);
        let mut sv: Vec<f64> = jp.singular_values().iter().copied().collect();
        sv.sort_by(|a, b| b.total_cmp(a));
        best = best.min(sv.iter().take(rank).product());
    }
    Some(best)
}
