//! Sampled-data stability (docs/theory.md §14) against identities and against simulation.

use armctl_analysis::sampled::{SampledLoop, JACOBIAN_ERROR, MAX_PRODUCT_ERROR};
use armctl_scenario::{InitialSection, ReferenceSection, Scenario, Setup};

/// Agreement of the orbit's multipliers (finite differences of a Runge-Kutta flow) with the exact zero-order-hold
/// discretisation (matrix exponential) at an equilibrium.
const ZOH_TOL: f64 = 1e-6;

fn analyse(sc: &Scenario, hz: f64, max_delay: usize) -> armctl_analysis::sampled::SampledReport {
    let setup = sc.build().unwrap();
    let Setup::Planar2(s) = &setup else {
        unreachable!("a planar2 scenario")
    };
    SampledLoop {
        plant: &s.plant,
        model: &s.plant,
        controller: s.controller,
        reference: &*s.reference,
        x0: (s.x0.q, s.x0.v),
    }
    .analyse(hz, max_delay)
    .unwrap()
}

#[test]
fn at_an_equilibrium_the_orbit_multipliers_are_the_exact_zoh_discretisation() {
    // A set point started at rest on its target: the orbit is the equilibrium, the frozen system is the same
    // linearisation, discretised exactly (matrix exponential) instead of by finite differences of the flow.
    let mut sc = Scenario::thesis();
    sc.reference = ReferenceSection::SetPoint { q: vec![0.4, 1.2] };
    sc.initial = InitialSection {
        q: Some(vec![0.4, 1.2]),
        v: Some(vec![0.0, 0.0]),
        on_reference: false,
    };
    for hz in [500.0, 2000.0] {
        let r = analyse(&sc, hz, 0);
        let (a, b) = (&r.orbit.values, &r.frozen.at_rate.values);
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            let d = (x[0] - y[0]).hypot(x[1] - y[1]);
            assert!(
                d < ZOH_TOL * (1.0 + y[0].hypot(y[1])),
                "{hz} Hz: {a:?} vs {b:?}"
            );
        }
        assert_eq!(r.orbit.stable, r.frozen.at_rate.stable);
    }
}

#[test]
fn the_frozen_fast_mode_needs_half_its_rate() {
    // From the straight arm at rest the fastest mode is real (about Kd / M = 3500 1/s); a zero-order hold damps it
    // only when |lambda| T < 2 (roughly), i.e. from |lambda| / 2.
    let r = analyse(&Scenario::thesis(), 1000.0, 0);
    let f = &r.frozen;
    assert!(
        f.fastest_eigenvalue[1].abs() < 1e-6 * f.fastest_modulus,
        "{f:?}"
    );
    assert!((3000.0..4000.0).contains(&f.fastest_modulus), "{f:?}");
    let smallest = f.smallest_stable_rate_hz.unwrap();
    assert!(
        (smallest - f.fastest_modulus / 2.0).abs() < 0.01 * smallest,
        "{smallest} vs |lambda| / 2 = {}",
        f.fastest_modulus / 2.0
    );
    assert!(!f.at_rate.stable, "1 kHz is too slow for it");
}

#[test]
fn the_thesis_orbit_at_1_khz_is_stable_and_matches_the_continuous_loop() {
    let r = analyse(&Scenario::thesis(), 1000.0, 2);
    assert!(r.orbit.stable, "{:?}", r.orbit);
    // At 1 kHz the slow multipliers are those of the continuous loop: the distance between solutions decays at
    // about 5 1/s, exp(-5 * 0.5) = 0.08 per period.
    assert!((0.07..0.09).contains(&r.orbit.largest), "{:?}", r.orbit);
    // The power iteration (the largest modulus) agrees with the eigenvalues of the explicitly formed monodromy where
    // that one is accurate.
    let first = r
        .orbit
        .values
        .first()
        .expect("the product is accurate at 1 kHz");
    assert!(
        (first[0].hypot(first[1]) - r.orbit.largest).abs() < 1e-9,
        "{:?}",
        r.orbit
    );
    assert!(
        r.orbit.reliable && r.orbit.transient_growth < 100.0,
        "{:?}",
        r.orbit
    );
    let smallest = r.smallest_stable.as_ref().unwrap();
    let unstable = r.fastest_unstable.as_ref().unwrap();
    assert!(smallest.stable && !unstable.stable);
    assert!(smallest.rate_hz < 1000.0 && unstable.rate_hz < smallest.rate_hz);
    // Continuation from 1 kHz downwards follows the orbit to about 840 Hz, with the same largest multiplier; just
    // below, the loop amplifies perturbations by more than 2e7 within a period, so Jacobian errors of 1e-12 could
    // move the product by more than 1e-2: no verdict (UNKNOWN), whatever the power iteration gives. Both ends have
    // their multipliers; the stable end's list matches its largest modulus.
    assert!((820.0..860.0).contains(&smallest.rate_hz), "{smallest:?}");
    assert!(smallest.reliable && smallest.settles, "{smallest:?}");
    assert!(
        (smallest.largest / r.orbit.largest - 1.0).abs() < 1e-4,
        "{smallest:?}"
    );
    let first = smallest.values.first().expect("listed at the stable end");
    assert!((first[0].hypot(first[1]) - smallest.largest).abs() < 1e-9);
    assert!(
        !unstable.reliable
            && unstable.values.is_empty()
            && unstable.samples_per_period as f64 * JACOBIAN_ERROR * unstable.transient_growth
                > MAX_PRODUCT_ERROR,
        "{unstable:?}"
    );
    // One sample of delay at 1 kHz already loses the orbit.
    assert_eq!(
        r.largest_stable_delay_samples,
        Some(0),
        "{:?}",
        r.delay_multipliers
    );
}

#[test]
fn the_computed_verdicts_agree_with_simulation() {
    // Stable orbit: a run started on the reference keeps the continuous band; an orbit found unstable (or not
    // found) below the smallest stable rate: the run from the reference does not.
    let band = |hz: f64| {
        let mut sc = Scenario::thesis();
        sc.simulation.control_rate_hz = Some(hz);
        sc.simulation.t_end = 6.0;
        sc.initial = InitialSection {
            q: None,
            v: None,
            on_reference: true,
        };
        sc.build()
            .unwrap()
            .run()
            .map_or(f64::INFINITY, |o| o.metrics.steady.max_error_norm_rad)
    };
    let r = analyse(&Scenario::thesis(), 1000.0, 0);
    // 10 Hz above the smallest stable rate the run from the reference reaches the orbit. (At the smallest rate
    // itself the orbit attracts the loop started on it, but the start from the reference lands elsewhere: see
    // docs/theory.md 14.)
    let smallest = r.smallest_stable.unwrap().rate_hz;
    assert!(
        (band(smallest + 10.0) - 0.02164).abs() < 2e-3,
        "{smallest} Hz"
    );
    assert!((band(1000.0) - 0.02164).abs() < 2e-3);
    let low = analyse(&Scenario::thesis(), 600.0, 0);
    assert!(!low.orbit.stable);
    assert!(band(600.0) > 0.1);
    // Delay: at 2 kHz one sample keeps the orbit, two lose it (the effects test sees the same in simulation).
    let d = analyse(&Scenario::thesis(), 2000.0, 4);
    assert_eq!(
        d.largest_stable_delay_samples,
        Some(1),
        "{:?}",
        d.delay_multipliers
    );
}
