//! The certificate against simulation: a seeded property test over random gains and initial states, the (4.2)
//! identity against the chain rule, pole placement, the Lyapunov equation and the model checks.

use armctl_analysis::certificate::{Knobs, Status};
use armctl_analysis::certify::{certify_scenario, CertifyOptions};
use armctl_analysis::check_model::check_model;
use armctl_analysis::evidence::lyapunov_rate;
use armctl_analysis::tune::{
    characteristic_polynomial, closed_loop_matrix, eigenvalues, lyapunov_equation, place_poles,
    requested_polynomial, PolePair,
};
use armctl_control::lyapunov::thesis_v;
use armctl_control::{Gains, Reference};
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::Dynamics;
use armctl_scenario::{GainSpec, InitialSection, Scenario};
use nalgebra::{DMatrix, Vector2};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

const POLE_TOL: f64 = 1e-9;

#[test]
fn whenever_certified_the_simulation_respects_every_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (mut certified, mut rejected) = (0, 0);
    for case in 0..24 {
        let mut sc = Scenario::thesis();
        // Gains from 0.02x to 5x the thesis's, with independent per-joint ratios.
        let s: f64 = 10f64.powf(rng.random_range(-1.7..0.7));
        let kp = vec![
            800.0 * s * rng.random_range(0.6..1.4),
            600.0 * s * rng.random_range(0.6..1.4),
        ];
        let kd = vec![
            140.0 * s * rng.random_range(0.6..1.4),
            120.0 * s * rng.random_range(0.6..1.4),
        ];
        sc.controller.kp = GainSpec::Diagonal(kp.clone());
        sc.controller.kd = GainSpec::Diagonal(kd.clone());
        sc.initial = InitialSection {
            q: Some(vec![
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            ]),
            v: Some(vec![
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
            ]),
            on_reference: false,
        };
        sc.simulation.t_end = 3.0;
        let opts = CertifyOptions {
            simulate: true,
            ..CertifyOptions::default()
        };
        let r = certify_scenario(&sc, &opts).unwrap();
        let all_hold = r.conditions.iter().all(|c| c.holds());
        match r.status {
            Status::Certified | Status::CertifiedNumerical => {
                assert!(all_hold, "case {case}: certified with a failing condition");
                let ev = r.simulation.as_ref().unwrap();
                assert_eq!(
                    ev.violations_4_4, 0,
                    "case {case} (kp {kp:?}, kd {kd:?}): (4.4) violated"
                );
                assert_eq!(ev.violations_transient, 0, "case {case}: |e| > E0");
                assert_eq!(ev.violations_envelope_e, 0, "case {case}: |e| envelope");
                assert_eq!(ev.violations_envelope_de, 0, "case {case}: |e'| envelope");
                assert_eq!(ev.violations_sandwich, 0, "case {case}: V outside (4.1)");
                certified += 1;
            }
            Status::NotCertified => {
                assert!(
                    !all_hold,
                    "case {case}: not certified although every condition holds"
                );
                assert!(r.certificate.is_none());
                rejected += 1;
            }
            Status::NotApplicable | Status::ContradictedBySimulation => {
                panic!(
                    "case {case}: unexpected {}: {:?}",
                    r.status.name(),
                    r.reasons
                )
            }
        }
    }
    assert!(
        certified >= 5 && rejected >= 3,
        "{certified} certified, {rejected} rejected: widen the sample"
    );
}

#[test]
fn equation_4_2_matches_the_chain_rule_along_a_run() {
    let sc = Scenario::thesis();
    let mut tight = sc.clone();
    tight.simulation.rtol = 1e-11;
    tight.simulation.atol = 1e-13;
    tight.simulation.reference_table = false;
    tight.simulation.record_dt = 1e-4;
    tight.simulation.t_end = 1.0;
    let out = tight.build().unwrap().run().unwrap();
    let traj = &out.trajectory;
    let arm = Planar2::thesis();
    let reference = armctl_control::reference::PlanarCircle::new(
        arm.clone(),
        armctl_control::reference::CircleParams {
            center: [0.2, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            branch: armctl_dynamics::planar2::ElbowBranch::ElbowDown,
        },
    )
    .unwrap();
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let mut ws = arm.workspace();
    let v_at = |i: usize, ws: &mut <Planar2 as Dynamics<2>>::Workspace| {
        let q = Vector2::from_column_slice(traj.q_at(i));
        let v = Vector2::from_column_slice(traj.v_at(i));
        let r = reference.sample(traj.t[i]);
        thesis_v(
            &gains.kp,
            &arm.mass_matrix(ws, &q),
            &(q - r.q),
            &(v - r.v),
            2.0,
        )
    };
    let mut worst = 0.0f64;
    for i in (50..traj.len() - 1).step_by(37) {
        let q = Vector2::from_column_slice(traj.q_at(i));
        let v = Vector2::from_column_slice(traj.v_at(i));
        let r = reference.sample(traj.t[i]);
        let formula = lyapunov_rate(&arm, &mut ws, &gains, 2.0, &q, &v, &r.q, &r.v, &r.a, false);
        let h = traj.t[i + 1] - traj.t[i];
        let fd = (v_at(i + 1, &mut ws) - v_at(i - 1, &mut ws)) / (2.0 * h);
        worst = worst.max((formula - fd).abs() / (1.0 + formula.abs()));
    }
    // Central differences at 0.1 ms on a smooth trajectory: O(h^2) relative error.
    assert!(worst < 1e-4, "(4.2) vs chain rule: {worst:e}");
}

#[test]
fn pole_placement_achieves_the_requested_poles() {
    let arm = Planar2::thesis();
    for q2 in [0.0, 1.0, 2.5] {
        let m2 = arm.mass(&Vector2::new(0.0, q2));
        let m = DMatrix::from_iterator(2, 2, m2.iter().copied());
        for pairs in [
            vec![PolePair::Real(-20.0, -30.0), PolePair::Complex(-25.0, 5.0)],
            vec![PolePair::Real(-50.0, -50.0), PolePair::Real(-50.0, -50.0)],
            vec![PolePair::Complex(-3.0, 40.0), PolePair::Real(-1.0, -400.0)],
        ] {
            let (kp, kd) = place_poles(&m, &pairs).unwrap();
            assert!((&kp - kp.transpose()).amax() < 1e-9 * kp.amax());
            assert!(kp.clone().cholesky().is_some() && kd.clone().cholesky().is_some());
            let acl = closed_loop_matrix(&m, &kp, &kd).unwrap();
            // The characteristic polynomial is the requested one (well conditioned even for repeated poles).
            let (got, want) = (
                characteristic_polynomial(&acl),
                requested_polynomial(&pairs),
            );
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() < POLE_TOL * w.abs().max(1.0),
                    "coefficient {g} != {w}"
                );
            }
            // Distinct poles: the eigenvalues themselves.
            let mut want: Vec<_> = pairs.iter().flat_map(|p| p.poles()).collect();
            want.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
            let distinct = want.windows(2).all(|w| (w[0] - w[1]).norm() > 1e-3);
            if distinct {
                for (g, w) in eigenvalues(&acl).iter().zip(&want) {
                    assert!(
                        (g - w).norm() < POLE_TOL * w.norm().max(1.0),
                        "pole {g} != {w}"
                    );
                }
            }
        }
    }
    let m = DMatrix::identity(2, 2);
    assert!(place_poles(&m, &[PolePair::Real(1.0, -2.0), PolePair::Real(-1.0, -2.0)]).is_err());
    assert!(place_poles(&m, &[PolePair::Real(-1.0, -2.0)]).is_err());
}

#[test]
fn lyapunov_equation_is_solved() {
    let m = DMatrix::from_row_slice(2, 2, &[0.9, 0.2, 0.2, 0.1]);
    let (kp, kd) = place_poles(
        &m,
        &[PolePair::Real(-2.0, -3.0), PolePair::Complex(-1.0, 4.0)],
    )
    .unwrap();
    let a = closed_loop_matrix(&m, &kp, &kd).unwrap();
    let q = DMatrix::identity(4, 4);
    let p = lyapunov_equation(&a, &q).unwrap();
    let residual = a.transpose() * &p + &p * &a + &q;
    assert!(residual.amax() < 1e-9, "residual {}", residual.amax());
    assert!(
        p.clone().cholesky().is_some(),
        "P must be SPD for a Hurwitz A"
    );
}

#[test]
fn thesis_model_passes_every_property_check() {
    for c in check_model(&Planar2::thesis(), 500, 7) {
        assert!(
            c.pass,
            "{}: {} > {}",
            c.property, c.worst_residual, c.tolerance
        );
    }
}

/// The checks are relative: a 2-link arm with a first link of 1e6 kg or a second one of 1e-12 kg is as exact as the
/// thesis arm and passes (the central differences of `M` once failed both, at 2.8e-3 and 2.0 against 1e-6), while a
/// Coriolis matrix off by 1 % fails.
#[test]
fn property_checks_hold_at_any_mass_scale_and_catch_a_wrong_coriolis_matrix() {
    use armctl_dynamics::planar2::Planar2Params;
    for (m1, m2) in [(1e6, 5.0), (9.5, 1e-12), (1e-9, 1e-9), (1e6, 1e6)] {
        let arm = Planar2::new(Planar2Params {
            m1,
            m2,
            ..Planar2Params::default()
        })
        .unwrap();
        for c in check_model(&arm, 300, 11) {
            assert!(
                c.pass,
                "m1 = {m1}, m2 = {m2}: {}: {} > {}",
                c.property, c.worst_residual, c.tolerance
            );
        }
    }
    let wrong = ScaledCoriolis(Planar2::thesis(), 1.01);
    let skew = &check_model(&wrong, 300, 11)[2];
    assert!(skew.property.contains("skew") && !skew.pass, "{skew:?}");
}

/// The thesis arm with its Coriolis matrix scaled by a factor: a model that breaks the skew-symmetry property.
struct ScaledCoriolis(Planar2, f64);

impl Dynamics<2> for ScaledCoriolis {
    type Workspace = <Planar2 as Dynamics<2>>::Workspace;
    fn workspace(&self) -> Self::Workspace {
        self.0.workspace()
    }
    fn name(&self) -> &str {
        "scaled Coriolis"
    }
    fn joint_kinds(&self) -> [armctl_dynamics::JointType; 2] {
        self.0.joint_kinds()
    }
    fn mass_matrix(&self, ws: &mut Self::Workspace, q: &Vector2<f64>) -> nalgebra::Matrix2<f64> {
        self.0.mass_matrix(ws, q)
    }
    fn coriolis_matrix(
        &self,
        ws: &mut Self::Workspace,
        q: &Vector2<f64>,
        v: &Vector2<f64>,
    ) -> nalgebra::Matrix2<f64> {
        self.0.coriolis_matrix(ws, q, v) * self.1
    }
    fn gravity(&self, ws: &mut Self::Workspace, q: &Vector2<f64>) -> Vector2<f64> {
        self.0.gravity(ws, q)
    }
    fn joint_friction(&self) -> armctl_dynamics::JointFriction<2> {
        self.0.joint_friction()
    }
    fn potential_energy(&self, ws: &mut Self::Workspace, q: &Vector2<f64>) -> f64 {
        self.0.potential_energy(ws, q)
    }
    fn tip_position(&self, ws: &mut Self::Workspace, q: &Vector2<f64>) -> nalgebra::Vector3<f64> {
        self.0.tip_position(ws, q)
    }
}

#[test]
fn uncovered_controllers_and_broken_assumptions_are_not_applicable() {
    let mut sc = Scenario::thesis();
    sc.controller.law = armctl_control::ControlLaw::ComputedTorque;
    let r = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
    assert_eq!(r.status, Status::NotApplicable);
    assert!(
        r.reasons[0].contains("does not cover `computed-torque`"),
        "{:?}",
        r.reasons
    );
    let mut sc = Scenario::thesis();
    sc.robot.viscous = Some(vec![0.1, 0.1]);
    let r = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
    assert_eq!(r.status, Status::NotApplicable);
    assert!(r.reasons[0].starts_with("A3 fails"), "{:?}", r.reasons);
    let mut sc = Scenario::thesis();
    sc.simulation.control_rate_hz = Some(2000.0);
    let r = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
    assert_eq!(r.status, Status::NotApplicable);
}

#[test]
fn set_points_use_takegaki_arimoto() {
    let mut sc = Scenario::thesis();
    sc.reference = armctl_scenario::ReferenceSection::SetPoint { q: vec![0.5, 1.0] };
    sc.controller.law = armctl_control::ControlLaw::PdGravity;
    let r = certify_scenario(
        &sc,
        &CertifyOptions {
            simulate: true,
            knobs: Knobs::default(),
            ..CertifyOptions::default()
        },
    )
    .unwrap();
    assert_eq!(r.status, Status::Certified);
    assert!(r.result.contains("Takegaki-Arimoto"));
    let ev = r.simulation.unwrap();
    assert!(ev.observed_rate.unwrap() > 0.0);
}

/// The interval branch-and-bound constants of the thesis arm as URDF bracket the closed form's EXACT values from the
/// safe side and lie within the search tolerance of them; the URDF scenario's certificate labels them RIGOROUS.
#[test]
fn rigorous_urdf_constants_bracket_the_closed_form() {
    use armctl_analysis::constants::{model_constants, planar2_constants, Label};
    use armctl_analysis::rigorous::RigorOptions;
    // The search stops within 2 % of its samples; the Gamma-bound on k_C is itself looser than the exact k_C.
    const SEARCH_TOL: f64 = 0.021;
    const GAMMA_BOUND_RATIO: f64 = 1.25;
    let path = format!(
        "{}/../../scenarios/planar2-urdf.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let setup = sc.build().unwrap();
    let armctl_scenario::Setup::Urdf2(s) = &setup else {
        panic!("planar2-urdf builds a 2-joint URDF arm");
    };
    let rigorous = model_constants(&s.plant, &RigorOptions::default());
    let exact = planar2_constants(&Planar2::thesis());
    for (name, r, e) in [
        ("lambda_M", &rigorous.lambda_big_m, &exact.lambda_big_m),
        ("k_g", &rigorous.k_g, &exact.k_g),
        ("G-bar", &rigorous.g_bar, &exact.g_bar),
    ] {
        assert_eq!(r.label, Label::Rigorous, "{name}: {}", r.method);
        assert!(
            r.value >= e.value && r.value <= e.value * (1.0 + SEARCH_TOL),
            "{name}: {} vs {}",
            r.value,
            e.value
        );
    }
    let (r, e) = (&rigorous.lambda_m, &exact.lambda_m);
    assert_eq!(r.label, Label::Rigorous);
    assert!(
        r.value <= e.value && r.value >= e.value * (1.0 - SEARCH_TOL),
        "lambda_m {} vs {}",
        r.value,
        e.value
    );
    let (r, e) = (&rigorous.k_c, &exact.k_c);
    assert_eq!(r.label, Label::Rigorous);
    assert!(
        r.value >= e.value && r.value <= e.value * GAMMA_BOUND_RATIO,
        "k_C {} vs {}",
        r.value,
        e.value
    );

    let report = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
    let json = serde_json::to_value(&report).unwrap();
    for key in ["lambda_m", "lambda_M", "k_C"] {
        assert_eq!(json["constants"][key]["label"], "RIGOROUS", "{key}");
    }
}

/// The Panda's six searched angles: no box budget within reach proves `lambda_min > 0` box by box, but the
/// rotational-inertia floor does over every configuration, so the inertia constants are RIGOROUS (looser than the
/// samples) and the sampled ESTIMATEs come along for the certificate's fallback; gravity stays RIGOROUS.
#[test]
fn seven_joint_arm_gets_the_rotational_floor() {
    use armctl_analysis::constants::{model_constants_and_estimates, Label};
    use armctl_analysis::rigorous::{lambda_min_floor, RigorOptions};
    let path = format!(
        "{}/../../scenarios/panda-circle.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let setup = sc.build().unwrap();
    let armctl_scenario::Setup::Urdf7(s) = &setup else {
        panic!("panda-circle builds a 7-joint URDF arm");
    };
    let opts = RigorOptions {
        max_boxes: 200,
        ..RigorOptions::default()
    };
    let (rc, estimates) = model_constants_and_estimates(&s.plant, &opts);
    let floor = lambda_min_floor(s.plant.model()).unwrap();
    assert_eq!(rc.lambda_m.label, Label::Rigorous);
    assert_eq!(rc.lambda_m.value, floor);
    assert!(
        rc.lambda_m.method.contains("rotational-inertia floor"),
        "{}",
        rc.lambda_m.method
    );
    let est = estimates.expect("the search reached its budget: estimates kept");
    assert_eq!(est.lambda_m.label, Label::Estimate);
    assert!(floor < est.lambda_m.value && rc.lambda_big_m.value > est.lambda_big_m.value);
    assert_eq!(est.k_g, rc.k_g);
    assert_eq!(rc.k_g.label, Label::Rigorous);
    assert!(
        rc.k_g.method.contains("budget reached"),
        "{}",
        rc.k_g.method
    );
}

/// Without a floor (the Panda's prismatic fingers) and without a positive bound from the search, the inertia
/// constants fall back to labelled ESTIMATEs that say what the rigorous search reached.
#[test]
fn arm_without_a_floor_falls_back_to_labelled_estimates() {
    use armctl_analysis::constants::{model_constants_and_estimates, Label};
    use armctl_analysis::rigorous::RigorOptions;
    let path = format!(
        "{}/../../scenarios/panda-fingers-mimic.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let setup = sc.build().unwrap();
    let armctl_scenario::Setup::Urdf8(s) = &setup else {
        panic!("panda-fingers-mimic builds an 8-coordinate URDF arm");
    };
    let opts = RigorOptions {
        max_boxes: 200,
        ..RigorOptions::default()
    };
    let (rc, estimates) = model_constants_and_estimates(&s.plant, &opts);
    assert_eq!(rc.lambda_m.label, Label::Estimate);
    assert!(estimates.is_none());
    assert!(
        rc.lambda_m.method.contains("rigorous search"),
        "{}",
        rc.lambda_m.method
    );
}

/// Gains that the UR5's RIGOROUS constants (a search that reached its budget) certify only vacuously pass with
/// the sampled estimates: the status is CERTIFIED (numerical constants) and a reason says what the rigorous bounds
/// gave.
#[test]
fn unconverged_rigorous_constants_fall_back_to_the_estimates() {
    let path = format!(
        "{}/../../scenarios/ur5-quintic.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let armctl_scenario::ControllerSection { kp, kd, .. } = &mut sc.controller;
    *kp = armctl_scenario::GainSpec::Diagonal(vec![100.0; 6]);
    *kd = armctl_scenario::GainSpec::Diagonal(vec![400.0; 6]);
    let opts = CertifyOptions {
        optimize: true,
        ..CertifyOptions::default()
    };
    let json = serde_json::to_value(certify_scenario(&sc, &opts).unwrap()).unwrap();
    assert_eq!(json["status"], "CERTIFIED (numerical constants)", "{json}");
    let reasons = json["reasons"].to_string();
    assert!(
        reasons.contains("with the RIGOROUS lambda_m >= 0.0018616") && reasons.contains("vacuous"),
        "{reasons}"
    );
    assert_eq!(json["constants"]["lambda_m"]["label"], "ESTIMATE");
}

/// The sampled n-DOF tightenings (tight K1, tube localisation) on the thesis circle through URDF + IK agree with the
/// closed form's gridded and inflated ones within a few per cent, and say that they are estimates.
#[test]
fn sampled_tightenings_of_urdf_arms_match_the_closed_form() {
    // Sampling without inflation lands below the closed form, whose tube constants also take the whole q2 range of
    // the tube (a box around the ball): up to 10 % smaller radii, never larger beyond the sampling noise.
    const BELOW: f64 = 0.10;
    const ABOVE: f64 = 0.01;
    let path = format!(
        "{}/../../scenarios/planar2-urdf-circle.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let urdf = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let closed = Scenario::thesis();
    let report = |sc: &Scenario| {
        serde_json::to_value(certify_scenario(sc, &CertifyOptions::default()).unwrap()).unwrap()
    };
    let (ju, jc) = (report(&urdf), report(&closed));
    // The manipulability of the URDF arm's position Jacobian is the closed form's |det J| on the same path.
    const DET_TOL: f64 = 1e-6;
    let (du, dc) = (
        ju["min_det_j"].as_f64().unwrap(),
        jc["min_det_j"].as_f64().unwrap(),
    );
    assert!(
        (du - dc).abs() <= DET_TOL * dc,
        "min |det J|: URDF {du} vs closed form {dc}"
    );
    let u = ju["tightenings"].as_array().unwrap().clone();
    let c = jc["tightenings"].as_array().unwrap().clone();
    for prefix in [
        "tight K1",
        "tube localisation (",
        "tube localisation with level sets",
    ] {
        let find = |rows: &[serde_json::Value]| {
            rows.iter()
                .find(|r| r["method"].as_str().unwrap().starts_with(prefix))
                .unwrap_or_else(|| panic!("no `{prefix}` row"))
                .clone()
        };
        let (ru, rc) = (find(&u), find(&c));
        assert!(
            ru["method"].as_str().unwrap().contains("ESTIMATE"),
            "{}",
            ru["method"]
        );
        let (a, b) = (ru["r1"].as_f64().unwrap(), rc["r1"].as_f64().unwrap());
        assert!(
            a >= (1.0 - BELOW) * b && a <= (1.0 + ABOVE) * b,
            "{prefix}: URDF r1 {a} vs closed form {b}"
        );
    }
}

/// A thesis scenario with `effects` (TOML of the `[effects]` table), `control_rate_hz` and the planar
/// friction coefficients set.
fn thesis_with(
    effects: &str,
    rate: Option<f64>,
    viscous: Option<[f64; 2]>,
    coulomb: Option<[f64; 2]>,
) -> Scenario {
    let mut sc = Scenario::thesis();
    sc.effects = toml::from_str(effects).unwrap_or_else(|e| panic!("{effects}: {e}"));
    sc.simulation.control_rate_hz = rate;
    sc.robot.viscous = viscous.map(|v| v.to_vec());
    sc.robot.coulomb = coulomb.map(|v| v.to_vec());
    sc
}

#[test]
fn every_effect_outside_the_theorem_is_not_applicable_and_names_its_key() {
    // (effects table, control rate, robot.viscous, robot.coulomb, the key that must be named)
    type Case<'a> = (
        &'a str,
        Option<f64>,
        Option<[f64; 2]>,
        Option<[f64; 2]>,
        &'a str,
    );
    let cases: &[Case] = &[
        ("", Some(2000.0), None, None, "simulation.control_rate_hz"),
        (
            "saturation = { torque_limit = [20.0, 6.0] }",
            None,
            None,
            None,
            "effects.saturation.torque_limit",
        ),
        (
            "saturation = { torque_limit = [200.0, 60.0], rate_limit = 1e5 }",
            Some(2000.0),
            None,
            None,
            "effects.saturation.rate_limit",
        ),
        (
            "sensors = { counts_per_rev = 4096 }",
            Some(2000.0),
            None,
            None,
            "effects.sensors.counts_per_rev",
        ),
        (
            "sensors = { q_noise_std = 1e-4 }",
            Some(2000.0),
            None,
            None,
            "effects.sensors.q_noise_std",
        ),
        (
            "sensors = { v_noise_std = 1e-3 }",
            Some(2000.0),
            None,
            None,
            "effects.sensors.v_noise_std",
        ),
        (
            "sensors = { delay_samples = 1 }",
            Some(2000.0),
            None,
            None,
            "effects.sensors.delay_samples",
        ),
        (
            "sensors = { velocity = \"dirty-derivative\", derivative_cutoff_hz = 200.0 }",
            None,
            None,
            None,
            "effects.sensors.velocity",
        ),
        (
            "gravity_rate_hz = 200.0",
            Some(2000.0),
            None,
            None,
            "effects.gravity_rate_hz",
        ),
        (
            "friction = { viscous = 0.1 }",
            None,
            None,
            None,
            "effects.friction.viscous",
        ),
        (
            "friction = { coulomb = 0.2 }",
            None,
            None,
            None,
            "effects.friction.coulomb",
        ),
        (
            "friction = { coulomb = 0.2, stiction = 0.4 }",
            None,
            None,
            None,
            "effects.friction.stiction",
        ),
        (
            "elasticity = { stiffness = 1e5, motor_inertia = 0.01 }",
            None,
            None,
            None,
            "effects.elasticity",
        ),
        (
            "model_error = { mass = [0.1, 0.0] }",
            None,
            None,
            None,
            "effects.model_error",
        ),
        ("", None, Some([0.1, 0.1]), None, "robot.viscous"),
        ("", None, None, Some([0.2, 0.1]), "robot.coulomb"),
    ];
    for (effects, rate, viscous, coulomb, key) in cases {
        let sc = thesis_with(effects, *rate, *viscous, *coulomb);
        let r = certify_scenario(&sc, &CertifyOptions::default())
            .unwrap_or_else(|e| panic!("{key}: {e}"));
        assert_eq!(r.status, Status::NotApplicable, "{key}: {:?}", r.reasons);
        assert!(
            r.reasons.iter().any(|x| x.contains(&format!("`{key}`"))),
            "{key} not named in {:?}",
            r.reasons
        );
        let a3 = r.applicability.iter().find(|a| a.name == "A3").unwrap();
        assert!(!a3.holds && a3.detail.contains(key), "{key}: {a3:?}");
    }
}

#[test]
fn set_point_results_admit_viscous_damping_but_not_coulomb_friction() {
    let set_point = |viscous, coulomb| {
        let mut sc = thesis_with("", None, viscous, coulomb);
        sc.reference = armctl_scenario::ReferenceSection::SetPoint { q: vec![1.0, 0.5] };
        sc.controller.law = armctl_control::ControlLaw::PdGravity;
        certify_scenario(&sc, &CertifyOptions::default()).unwrap()
    };
    let viscous = set_point(Some([0.3, 0.1]), None);
    assert_eq!(viscous.status, Status::Certified, "{:?}", viscous.reasons);
    let a3 = viscous
        .applicability
        .iter()
        .find(|a| a.name == "A3")
        .unwrap();
    assert!(a3.holds && a3.detail.contains("robot.viscous"), "{a3:?}");
    // The exponential estimates of the saturated V do not cover friction: only LaSalle is claimed.
    assert!(viscous.set_point.as_ref().unwrap().rates.is_empty());
    let frictionless = set_point(None, None);
    assert!(!frictionless.set_point.as_ref().unwrap().rates.is_empty());
    let coulomb = set_point(None, Some([0.2, 0.1]));
    assert_eq!(coulomb.status, Status::NotApplicable);
    assert!(coulomb
        .reasons
        .iter()
        .any(|x| x.contains("`robot.coulomb`")));
    // Tracking admits no friction at all.
    let tracking = thesis_with("", None, Some([0.3, 0.1]), None);
    let r = certify_scenario(&tracking, &CertifyOptions::default()).unwrap();
    assert_eq!(r.status, Status::NotApplicable);
}

#[test]
fn the_bundled_double_pendulum_set_point_is_certified_despite_its_urdf_damping() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/double-pendulum-setpoint.toml");
    let sc = Scenario::from_file(&path).unwrap();
    let r = certify_scenario(&sc, &CertifyOptions::default()).unwrap();
    assert!(
        matches!(r.status, Status::Certified | Status::CertifiedNumerical),
        "{:?}",
        r.reasons
    );
    let a3 = r.applicability.iter().find(|a| a.name == "A3").unwrap();
    assert!(a3.detail.contains("<dynamics damping>"), "{a3:?}");
}

/// The passivity check halves its RK4 step while the drift is above the tolerance, so that the integrator's error is
/// not taken for the model's (anymal-kinova of example-robot-data drifts 1.8e-8 at 0.1 ms and 1.2e-9 at 0.05 ms), but
/// a model that is not passive still fails at the smallest step: its drift does not fall with the step.
#[test]
fn the_passivity_check_refines_its_step_but_still_fails_a_model_that_is_not_passive() {
    let passivity = |checks: Vec<armctl_analysis::check_model::PropertyCheck>| {
        checks
            .into_iter()
            .find(|c| c.property.starts_with("passivity"))
            .unwrap()
    };
    let good = passivity(check_model(&Planar2::thesis(), 50, 11));
    assert!(
        good.pass && good.detail.ends_with("RK4 step 0.100 ms"),
        "{good:?}"
    );
    let wrong = passivity(check_model(
        &ScaledCoriolis(Planar2::thesis(), 1.01),
        50,
        11,
    ));
    assert!(
        !wrong.pass && wrong.detail.ends_with("RK4 step 0.013 ms") && wrong.worst_residual > 1e-4,
        "{wrong:?}"
    );
}
