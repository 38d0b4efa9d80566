//! Every reference value of docs/theory.md §12 (and the tables of §9-§11 that the issue names), within the
//! stated tolerances: 1e-4 relative for EXACT constants, 1e-3 for sampled ones and everything downstream,
//! 1e-2 for grid-dependent tightenings.

use armctl_analysis::certificate::{
    certify_tracking, desired_gravity_set_point, initial_bounds, level_set, min_scale,
    optimize_knobs, takegaki_arimoto, velocity_rebound, GainBounds, Inputs, Knobs, Status, Variant,
};
use armctl_analysis::constants::{
    planar2_constants, planar2_k1_tight, trajectory_constants, Label, Labeled, RobotConstants,
    TrajectoryConstants,
};
use armctl_control::reference::{CircleParams, PlanarCircle};
use armctl_control::Reference;
use armctl_dynamics::planar2::{ElbowBranch, Planar2};

const EXACT: f64 = 1e-4;
const SAMPLED: f64 = 1e-3;
const GRID: f64 = 1e-2;

fn close(name: &str, got: f64, want: f64, rel: f64) {
    assert!(
        (got - want).abs() <= rel * want.abs(),
        "{name}: got {got}, want {want} (relative tolerance {rel})"
    );
}

fn circle() -> PlanarCircle {
    PlanarCircle::new(
        Planar2::thesis(),
        CircleParams {
            center: [0.2, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            branch: ElbowBranch::ElbowDown,
        },
    )
    .unwrap()
}

fn setup() -> (RobotConstants, TrajectoryConstants) {
    let rc = planar2_constants(&Planar2::thesis());
    let tc = trajectory_constants(&circle() as &dyn Reference<2>, 0.0, 5.0, 2e-6);
    (rc, tc)
}

fn thesis_gains() -> GainBounds {
    GainBounds {
        kp_min: 600.0,
        kp_max: 800.0,
        kd_min: 120.0,
        kd_max: 140.0,
    }
}

fn inputs<'a>(rc: &'a RobotConstants, tc: &'a TrajectoryConstants) -> Inputs<'a> {
    Inputs {
        robot: rc,
        trajectory: tc,
        k1_override: None,
        velocity_limit: None,
        error_range: std::f64::consts::PI,
        delta_g_bar: None,
    }
}

#[test]
fn robot_and_trajectory_constants() {
    let (rc, tc) = setup();
    close("lambda_m", rc.lambda_m.value, 0.0343353, EXACT);
    close("lambda_M", rc.lambda_big_m.value, 1.22066, EXACT);
    close("k_C", rc.k_c.value, 0.287808, SAMPLED);
    assert!(
        rc.k_c.value >= 0.175 * 1.6444905,
        "k_C must bound the exact value from above"
    );
    assert_eq!(rc.k_c.label, Label::Rigorous);
    close("k_g", rc.k_g.value, 39.1858, EXACT);
    close("G-bar", rc.g_bar.value, 38.3486, EXACT);
    close("v_d", tc.v_d.value, 7.3382, SAMPLED);
    close("a_d", tc.a_d.value, 103.236, SAMPLED);
    close("v_d sampled", tc.sampled.0, 7.3379, SAMPLED);
    close("a_d sampled", tc.sampled.1, 103.231, SAMPLED);
    assert!(tc.v_d.value >= tc.sampled.0 && tc.a_d.value >= tc.sampled.1);
    assert_eq!(tc.v_d.label, Label::Rigorous);
    assert_eq!(tc.a_d.label, Label::Rigorous);
    // An upper bound of the supremum, within the search's relative tolerance of the best sample.
    assert!(tc.v_d.value <= tc.sampled.0 * (1.0 + 1e-5));
    assert!(tc.a_d.value <= tc.sampled.1 * (1.0 + 1e-5));
    assert_eq!(tc.window, [0.0, 0.5], "one period of the circle");
}

#[test]
fn thesis_certificate_section_10_2() {
    let (rc, tc) = setup();
    let cert = certify_tracking(
        &inputs(&rc, &tc),
        &thesis_gains(),
        &Knobs::default(),
        Variant::GravityTracking,
    );
    assert_eq!(
        cert.status,
        Status::Certified,
        "every input is EXACT or RIGOROUS: v_d, a_d by interval branch-and-bound over time (docs/theory.md 8.4)"
    );
    assert!(
        !cert.vacuous,
        "r1* = 1.54 < pi, and no velocity limit given"
    );
    let d = &cert.derived;
    close("K1", d.k1.value, 141.515, SAMPLED);
    close("K2", d.k2.value, 2.1120, SAMPLED);
    close("K4", d.k4.value, 0.6103, SAMPLED);
    close("K5", d.k5.value, 2.7223, SAMPLED);
    close("K6", d.k6.value, 144.224, SAMPLED);
    let b = cert.bounds.as_ref().unwrap();
    close("a1", b.a1, 527.888, SAMPLED);
    close("a2", b.a2, 81.222, SAMPLED);
    close("eta1", b.eta1, 299.695, SAMPLED);
    close("eta2", b.eta2, 0.0085838, SAMPLED);
    close("eta3", b.eta3, 400.305, SAMPLED);
    close("eta4", b.eta4, 0.915495, SAMPLED);
    close("eta6", b.eta6, 40.611, SAMPLED);
    close("eta5(E*)", b.eta5, 74.50, SAMPLED);
    close("epsilon", b.epsilon, 132.767, SAMPLED);
    close("E*", b.e_star, 1.54283, SAMPLED);
    close("delta*", b.delta, 5.3732, SAMPLED);
    close("rate", b.rate, 0.09305, SAMPLED);
    close("r1*", b.r1, 1.54283, SAMPLED);
    close("r2*", b.r2, 288.28, SAMPLED);
    // With a realistic velocity limit r2* is vacuous (docs/theory.md §11.2).
    let mut inp = inputs(&rc, &tc);
    inp.velocity_limit = Some(10.0);
    let cert = certify_tracking(
        &inp,
        &thesis_gains(),
        &Knobs::default(),
        Variant::GravityTracking,
    );
    assert!(cert.vacuous && cert.vacuous_reasons[0].contains("r2*"));
}

#[test]
fn initial_states_of_section_10_3() {
    let (rc, tc) = setup();
    let cert = certify_tracking(
        &inputs(&rc, &tc),
        &thesis_gains(),
        &Knobs::default(),
        Variant::GravityTracking,
    );
    let b = cert.bounds.unwrap();
    let a = initial_bounds(&b, &Knobs::default(), 541.7);
    close("E0 (A)", a.e0, 1.543, SAMPLED);
    close("rate (A)", a.rate0, 0.0931, SAMPLED);
    let d = initial_bounds(&b, &Knobs::default(), 2.8e5);
    close("E0 (D)", d.e0, 30.57, GRID);
    close("rate (D)", d.rate0, 0.0101, GRID);
}

#[test]
fn dependence_on_alpha_section_10_2_table() {
    let (rc, tc) = setup();
    for (alpha, a2, eps, delta, rate, r1, r2) in [
        (1.05, 48.05, 226.5, 4.345, 0.1151, 1.813, 1097.0),
        (1.5, 69.00, 157.8, 4.649, 0.1075, 1.565, 358.0),
        (2.0, 81.22, 132.8, 5.373, 0.0931, 1.543, 288.0),
        (5.0, 103.18, 100.8, 10.42, 0.0480, 1.872, 277.0),
        (10.0, 110.39, 92.6, 18.81, 0.0266, 2.410, 336.0),
    ] {
        let k = Knobs {
            alpha,
            ..Knobs::default()
        };
        let b = certify_tracking(
            &inputs(&rc, &tc),
            &thesis_gains(),
            &k,
            Variant::GravityTracking,
        )
        .bounds
        .unwrap();
        let tol = 2e-3; // the table is printed to 3-4 digits
        close(&format!("a2 at alpha {alpha}"), b.a2, a2, tol);
        close(&format!("epsilon at alpha {alpha}"), b.epsilon, eps, tol);
        close(&format!("delta at alpha {alpha}"), b.delta, delta, tol);
        close(&format!("rate at alpha {alpha}"), b.rate, rate, tol);
        close(&format!("r1 at alpha {alpha}"), b.r1, r1, tol);
        close(&format!("r2 at alpha {alpha}"), b.r2, r2, tol);
    }
}

#[test]
fn smallest_certified_scale_section_11_1() {
    let (rc, tc) = setup();
    let inp = inputs(&rc, &tc);
    let s = min_scale(
        &inp,
        &thesis_gains(),
        &Knobs::default(),
        Variant::GravityTracking,
    )
    .unwrap();
    close("s_min(alpha = 2)", s, 0.04445, SAMPLED);
    for (alpha, want) in [(1.5, 0.05910), (5.0, 0.02662)] {
        let k = Knobs {
            alpha,
            ..Knobs::default()
        };
        let s = min_scale(&inp, &thesis_gains(), &k, Variant::GravityTracking).unwrap();
        close(&format!("s_min(alpha = {alpha})"), s, want, SAMPLED);
    }
    // Below s_min the status is NOT CERTIFIED, with the failing condition named.
    let cert = certify_tracking(
        &inp,
        &thesis_gains().scaled(0.04),
        &Knobs::default(),
        Variant::GravityTracking,
    );
    assert_eq!(cert.status, Status::NotCertified);
    assert!(cert.conditions.iter().any(|c| !c.holds()));
    assert!(cert.bounds.is_none());
}

/// `r1*` minimised over alpha alone (theta = 1/2, mu = c = 1), as in the §11.1 table.
fn best_r1_over_alpha(inp: &Inputs, s: f64) -> (f64, f64) {
    let g = thesis_gains().scaled(s);
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..6000 {
        let alpha = 1.0005 * (60.0f64 / 1.0005).powf(i as f64 / 5999.0);
        let k = Knobs {
            alpha,
            ..Knobs::default()
        };
        if let Some(b) = certify_tracking(inp, &g, &k, Variant::GravityTracking).bounds {
            if b.r1 < best.0 {
                best = (b.r1, alpha);
            }
        }
    }
    best
}

#[test]
fn r1_column_of_section_11_1() {
    let (rc, tc) = setup();
    let inp = inputs(&rc, &tc);
    for (s, alpha, r1) in [
        (0.05, 28.0, 350.0),
        (0.1, 9.88, 70.4),
        (0.25, 4.04, 12.48),
        (0.5, 2.60, 4.10),
        (1.0, 1.85, 1.540),
        (2.0, 1.52, 0.644),
        (5.0, 1.31, 0.2275),
        (10.0, 1.25, 0.1087),
        (100.0, 1.18, 0.01042),
    ] {
        let (got, a) = best_r1_over_alpha(&inp, s);
        close(&format!("r1* at s = {s}"), got, r1, 2e-3);
        // r1* is flat in alpha near its minimum, so alpha* itself is only loosely determined.
        close(&format!("alpha* at s = {s}"), a, alpha, 0.1);
    }
}

#[test]
fn tightenings_of_section_7() {
    let (rc, tc) = setup();
    let inp = inputs(&rc, &tc);
    let k = Knobs::default();
    let cert = certify_tracking(&inp, &thesis_gains(), &k, Variant::GravityTracking);
    let b = cert.bounds.as_ref().unwrap();
    let ls = level_set(b, &cert.derived, &k);
    close("r1_ref", ls.r1.unwrap(), 0.829, SAMPLED);
    close("r2_ref", ls.r2.unwrap(), 155.0, SAMPLED);
    let vr = velocity_rebound(&rc, &thesis_gains(), &cert.derived, ls.r1.unwrap()).unwrap();
    close("velocity re-bound", vr.r2.unwrap(), 40.7, SAMPLED);
    // Tight K1 (§7.4) and the certificate with it.
    let arm = Planar2::thesis();
    let k1 = planar2_k1_tight(&arm, &circle(), &rc, &tc, 4000, 2000);
    close("K1_tight", k1, 79.06, GRID);
    let mut tight = inputs(&rc, &tc);
    tight.k1_override = Some(Labeled::new(k1, Label::Estimate, "tight"));
    let bt = certify_tracking(&tight, &thesis_gains(), &k, Variant::GravityTracking)
        .bounds
        .unwrap();
    close("r1 with K1_tight", bt.r1, 0.761, GRID);
    close("rate with K1_tight", bt.rate, 0.119, GRID);
    // Best knobs: never worse than docs/theory.md's alpha = 1.19, mu = 2 (r1 = 1.438).
    let best = optimize_knobs(&inp, &thesis_gains(), Variant::GravityTracking).unwrap();
    assert!(
        best.bounds.as_ref().unwrap().r1 <= 1.438 * (1.0 + SAMPLED),
        "{:?}",
        best.knobs
    );
}

#[test]
fn set_point_results_of_section_9() {
    let (rc, _) = setup();
    let ta = takegaki_arimoto(
        &rc,
        &thesis_gains(),
        &Knobs::default(),
        &[0.1, 1.0, std::f64::consts::PI],
    );
    assert_eq!(ta.status, Status::Certified);
    for ((_, got), want) in ta.rates.iter().zip([0.315, 0.221, 0.129]) {
        close("Takegaki-Arimoto rate", *got, want, SAMPLED * 3.0);
    }
    let dg = desired_gravity_set_point(&rc, &thesis_gains());
    assert_eq!(dg.status, Status::Certified);
    close(
        "desired gravity s_min",
        dg.min_scale.unwrap(),
        0.0653,
        SAMPLED,
    );
    let low = desired_gravity_set_point(&rc, &thesis_gains().scaled(0.05));
    assert_eq!(low.status, Status::NotCertified);
}

#[test]
fn desired_gravity_tracking_section_9_3() {
    let (rc, tc) = setup();
    let mut inp = inputs(&rc, &tc);
    let dg = armctl_analysis::constants::planar2_delta_g_bar(&Planar2::thesis(), &circle(), &tc);
    close("Delta G-bar", dg.value, 69.94, SAMPLED);
    inp.k1_override = None;
    let cert = armctl_analysis::certificate::certify_desired_gravity(
        &inp,
        &thesis_gains(),
        &Knobs::default(),
        dg,
    );
    let b = cert.bounds.unwrap();
    close("a1", b.a1, 488.70, SAMPLED);
    close("r1*", b.r1, 2.712, SAMPLED);
    close("r2*", b.r2, 506.7, SAMPLED);
    close("rate", b.rate, 0.0648, SAMPLED);
    let ls = level_set(&b, &cert.derived, &Knobs::default());
    close("r1_ref", ls.r1.unwrap(), 1.267, GRID);
}

#[test]
fn tube_localisation_section_7_3() {
    use armctl_analysis::certificate::tube_localisation;
    use armctl_analysis::constants::planar2_tube_constants;
    let (rc, tc) = setup();
    let inp = inputs(&rc, &tc);
    let k = Knobs::default();
    let cert = certify_tracking(&inp, &thesis_gains(), &k, Variant::GravityTracking);
    let start = level_set(cert.bounds.as_ref().unwrap(), &cert.derived, &k)
        .r1
        .unwrap();
    let arm = Planar2::thesis();
    let c = circle();
    let (t, trc, k1) = tube_localisation(&inp, &thesis_gains(), &k, start, false, |e| {
        planar2_tube_constants(&arm, &c, &rc, &tc, e, 8000, 400)
    })
    .unwrap();
    close("tube E", t.r1.unwrap(), 0.479, GRID);
    close("tube K1", k1, 52.5, GRID);
    close("tube lambda_m", trc.lambda_m.value, 0.0439, GRID);
    close("tube lambda_M", trc.lambda_big_m.value, 1.156, GRID);
    close("tube rate", t.rate.unwrap(), 0.133, GRID);
    close("tube e' bound", t.r2.unwrap(), 19.0, GRID * 3.0);
}

#[test]
fn tube_localisation_with_level_sets_is_tighter() {
    use armctl_analysis::certificate::tube_localisation;
    use armctl_analysis::constants::planar2_tube_constants;
    let (rc, tc) = setup();
    let inp = inputs(&rc, &tc);
    let k = Knobs::default();
    let cert = certify_tracking(&inp, &thesis_gains(), &k, Variant::GravityTracking);
    let start = level_set(cert.bounds.as_ref().unwrap(), &cert.derived, &k)
        .r1
        .unwrap();
    let (arm, c) = (Planar2::thesis(), circle());
    let run = |ls: bool| {
        tube_localisation(&inp, &thesis_gains(), &k, start, ls, |e| {
            planar2_tube_constants(&arm, &c, &rc, &tc, e, 4000, 200)
        })
        .unwrap()
        .0
        .r1
        .unwrap()
    };
    let (plain, tight) = (run(false), run(true));
    // Still far above the simulated band of 0.0216 rad: a bound, not an estimate.
    assert!(tight < plain && tight > 0.0216, "{tight} vs {plain}");
}

/// A tube wider than a full turn holds every `q2`: its constants are those of the whole circle, whatever its
/// width, and a huge width (as a bound from gains near overflow gives) is not stepped through a quarter turn at a
/// time (that took minutes for `kp = 1e300`).
#[test]
fn tube_constants_of_a_tube_wider_than_a_turn_are_the_global_ones() {
    use armctl_analysis::constants::planar2_tube_constants;
    let (rc, tc) = setup();
    let (arm, c) = (Planar2::thesis(), circle());
    let of = |e: f64| planar2_tube_constants(&arm, &c, &rc, &tc, e, 40, 4).0;
    let (turn, huge, endless) = (of(4.0), of(1e12), of(f64::INFINITY));
    for t in [&huge, &endless] {
        assert_eq!(t.lambda_m.value, turn.lambda_m.value);
        assert_eq!(t.lambda_big_m.value, turn.lambda_big_m.value);
        assert_eq!(t.k_c.value, turn.k_c.value);
    }
    // The whole circle: cos q2 takes -1 and 1, |sin q2| reaches 1.
    let p2 = arm.inertia_parameters().1;
    assert!(
        (turn.k_c.value - p2 * armctl_analysis::constants::planar2_kappa(20_000).1).abs() < 1e-12
    );
}
