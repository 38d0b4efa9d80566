//! Property test of docs/theory.md §15: on cases the theorem covers, no simulated run ever breaks a stated bound.
//!
//! 200 seeded random cases: a random 2-link arm (lengths, centres of mass, masses, inertias), a random circle
//! inside its workspace (centre, radius, frequency, phase, branch) and random gains around a scale that makes the
//! conditions likely to hold. Every certified case is simulated from the scenario's start and from the orbit (by
//! `certify --simulate`) and from two random starts inside the certified initial set `V0 <= eta1 E*^2`; the status
//! must never be CONTRADICTED BY SIMULATION and no check may be violated.

use armctl_analysis::certificate::{initial_bounds, Status};
use armctl_analysis::certify::{certify_scenario, CertifyOptions};
use armctl_analysis::evidence::{check_run, Stated, Verdict};
use armctl_control::lyapunov::thesis_v;
use armctl_dynamics::planar2::ElbowBranch;
use armctl_dynamics::Dynamics;
use armctl_scenario::{GainSpec, InitialSection, ReferenceSection, Scenario};
use nalgebra::Vector2;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// Number of random cases.
const CASES: usize = 200;
/// Random starts inside the certified set per certified case.
const STARTS: usize = 2;

/// A random arm, circle and gains, or `None` when the draw has no reachable circle.
fn random_case(rng: &mut ChaCha8Rng) -> Option<Scenario> {
    let mut sc = Scenario::thesis();
    let l1: f64 = rng.random_range(0.15..0.5);
    let l2: f64 = rng.random_range(0.1..0.4);
    sc.robot.l1 = Some(l1);
    sc.robot.l2 = Some(l2);
    sc.robot.lc1 = Some(l1 * rng.random_range(0.2..0.9));
    sc.robot.lc2 = Some(l2 * rng.random_range(0.2..0.9));
    sc.robot.m1 = Some(rng.random_range(1.0..10.0));
    sc.robot.m2 = Some(rng.random_range(0.5..6.0));
    sc.robot.i1 = Some(rng.random_range(1e-3..1e-2));
    sc.robot.i2 = Some(rng.random_range(1e-3..1e-2));
    // A circle inside the annulus |l1 - l2| < r < l1 + l2 with 15 % margins (away from singularities).
    let (r_in, r_out) = ((l1 - l2).abs() + 0.15 * (l1 + l2), 0.85 * (l1 + l2));
    if r_out <= r_in {
        return None;
    }
    let d = rng.random_range(r_in..r_out);
    let radius = 0.8 * (d - r_in).min(r_out - d) * rng.random_range(0.2..1.0);
    if radius <= 1e-3 {
        return None;
    }
    let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let branch = if rng.random_bool(0.5) {
        ElbowBranch::ElbowDown
    } else {
        ElbowBranch::ElbowUp
    };
    sc.reference = ReferenceSection::Circle {
        center: [d * angle.cos(), d * angle.sin()],
        radius,
        frequency_hz: rng.random_range(0.3..2.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
        phase: rng.random_range(0.0..std::f64::consts::TAU),
        branch,
    };
    let s: f64 = 10f64.powf(rng.random_range(-0.5..0.8));
    let kp = vec![
        800.0 * s * rng.random_range(0.6..1.4),
        600.0 * s * rng.random_range(0.6..1.4),
    ];
    let kd = vec![
        140.0 * s * rng.random_range(0.6..1.4),
        120.0 * s * rng.random_range(0.6..1.4),
    ];
    sc.controller.kp = GainSpec::Diagonal(kp);
    sc.controller.kd = GainSpec::Diagonal(kd);
    sc.initial = InitialSection {
        q: Some(vec![
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        ]),
        v: Some(vec![
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        ]),
        on_reference: false,
    };
    sc.simulation.t_end = 3.0;
    Some(sc)
}

/// The outcome of one case: `(certified, random starts checked)`.
fn run_case(case: usize) -> (bool, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0000 + case as u64);
    let Some(sc) = random_case(&mut rng) else {
        return (false, 0);
    };
    let opts = CertifyOptions {
        simulate: true,
        ..CertifyOptions::default()
    };
    let r = match certify_scenario(&sc, &opts) {
        Ok(r) => r,
        // A draw the scenario rejects (e.g. a circle the checks find too close to a singularity) is no case.
        Err(_) => return (false, 0),
    };
    assert_ne!(
        r.status,
        Status::ContradictedBySimulation,
        "case {case}: {:?}\n{sc:#?}",
        r.reasons
    );
    if !matches!(r.status, Status::Certified | Status::CertifiedNumerical) {
        return (false, 0);
    }
    let ev = r.simulation.as_ref().expect("simulated");
    assert!(
        ev.checks.iter().all(|c| c.verdict != Verdict::Violated),
        "case {case}"
    );
    // Random starts inside the certified set V0 <= eta1 E*^2.
    let b = r.certificate.as_ref().expect("bounds of a certified case");
    let setup = sc.build().unwrap();
    let s = match &setup {
        armctl_scenario::Setup::Planar2(s) => s,
        _ => unreachable!("a planar2 scenario"),
    };
    let reference = s.reference.exact();
    let mut ws = s.plant.workspace();
    let mut checked = 0;
    let mut attempts = 0;
    while checked < STARTS && attempts < 200 {
        attempts += 1;
        let rd = reference.sample(0.0);
        let e = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
            * b.e_star
            * rng.random_range(0.0..1.0);
        let de = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
            * rng.random_range(0.0..20.0);
        let q0 = rd.q + e;
        let m = s.plant.mass_matrix(&mut ws, &q0);
        let v0 = thesis_v(&s.controller.gains.kp, &m, &e, &de, r.knobs.alpha);
        if v0 > b.eta1 * b.e_star * b.e_star {
            continue;
        }
        let mut start = sc.clone();
        start.initial = InitialSection {
            q: Some(q0.iter().copied().collect()),
            v: Some((rd.v + de).iter().copied().collect()),
            on_reference: false,
        };
        start.simulation.integrator = "dopri5".into();
        start.simulation.rtol = 1e-10;
        start.simulation.atol = 1e-12;
        start.simulation.reference_table = false;
        start.simulation.lyapunov_alpha = r.knobs.alpha;
        let run = start.build().unwrap().run().unwrap();
        let ib = initial_bounds(b, &r.knobs, v0);
        let stated = Stated {
            bounds: Some(b),
            initial: Some(&ib),
            tightenings: &r.tightenings,
            ..Stated::default()
        };
        let (ev, _) = check_run(
            &s.plant,
            &s.controller.gains,
            reference,
            &r.knobs,
            &stated,
            &run.trajectory,
            None,
            s.cfg.t_end * (1.0 - s.steady_fraction),
            false,
        );
        if let Some(c) = ev.violations().next() {
            panic!(
                "case {case}, start q0 = {q0:?}, v0 = {:?} (V0 = {v0}): {} violated: {} > {} at {:?}",
                rd.v + de,
                c.bound,
                c.simulated,
                c.stated,
                c.t
            );
        }
        checked += 1;
    }
    (true, checked)
}

#[test]
fn no_certified_case_is_ever_contradicted_by_simulation() {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get().min(4));
    let results: Vec<(bool, usize)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                scope.spawn(move || {
                    (w..CASES)
                        .step_by(threads)
                        .map(run_case)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a case panicked"))
            .collect()
    });
    let certified = results.iter().filter(|r| r.0).count();
    let starts: usize = results.iter().map(|r| r.1).sum();
    // Enough certified cases for the property to mean something.
    assert!(
        certified >= CASES / 4,
        "only {certified} of {CASES} cases certified: widen the gains"
    );
    assert!(
        starts >= certified,
        "{starts} random starts for {certified} cases"
    );
}
