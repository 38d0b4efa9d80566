//! Each real-world effect, on the thesis scenario: what it changes, that it is reproducible, and its errors.

use armctl_scenario::{EffectsSection, RunOutput, Scenario};
use armctl_sim::Trajectory;

/// Agreement of two runs that must be the same computation (rad).
const SAME: f64 = 1e-12;

fn with_effects(rate_hz: Option<f64>, effects: &str) -> Scenario {
    let mut sc = Scenario::thesis();
    sc.simulation.control_rate_hz = rate_hz;
    sc.effects = toml::from_str::<EffectsSection>(effects).expect("effects parse");
    sc
}

fn run(sc: &Scenario) -> RunOutput {
    sc.build().expect("builds").run().expect("runs")
}

fn max_dev(a: &Trajectory, b: &Trajectory) -> f64 {
    assert_eq!(a.t.len(), b.t.len());
    a.q.iter()
        .zip(&b.q)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn band(r: &RunOutput) -> f64 {
    r.metrics.steady.max_error_norm_rad
}

#[test]
fn the_effect_loop_with_inactive_effects_is_the_plain_loop() {
    // An infinite torque limit routes the run through the extended-state loop without changing anything.
    let plain = run(&with_effects(None, ""));
    let fx = run(&with_effects(None, "[saturation]\ntorque_limit = inf\n"));
    assert!(max_dev(&plain.trajectory, &fx.trajectory) < SAME);
    assert_eq!(plain.stats.ode.accepted, fx.stats.ode.accepted);
    let plain_s = run(&with_effects(Some(2000.0), ""));
    let fx_s = run(&with_effects(
        Some(2000.0),
        "[saturation]\ntorque_limit = inf\n[sensors]\ndelay_samples = 0\n",
    ));
    assert!(max_dev(&plain_s.trajectory, &fx_s.trajectory) < SAME);
}

#[test]
fn saturation_clips_the_torque_and_counts_the_time_at_the_limit() {
    let free = run(&with_effects(None, ""));
    let peak = free.metrics.max_abs_torque_nm[0];
    let limit = 0.5 * peak;
    let sat = run(&with_effects(
        None,
        &format!("[saturation]\ntorque_limit = [{limit}, 1000]\n"),
    ));
    assert!(sat.metrics.max_abs_torque_nm[0] <= limit * (1.0 + 1e-12));
    assert!(
        sat.metrics.time_saturated_s[0] > 0.0,
        "{:?}",
        sat.metrics.time_saturated_s
    );
    assert_eq!(sat.metrics.time_saturated_s[1], 0.0);
    assert_eq!(free.metrics.time_saturated_s, vec![0.0, 0.0]);
    // The transient is slower when the torque is clipped.
    let t = |r: &RunOutput| r.metrics.settling_time_s["0.05"].unwrap();
    assert!(t(&sat) > t(&free), "{} vs {}", t(&sat), t(&free));
}

#[test]
fn the_rate_limit_bounds_the_change_between_samples() {
    let rate = 2000.0; // N m/s
    let hz = 1000.0;
    let r = run(&with_effects(
        Some(hz),
        &format!("[saturation]\ntorque_limit = 1000\nrate_limit = {rate}\n"),
    ));
    let tr = &r.trajectory;
    // Recorded every 1 ms = every sample: consecutive torques differ by at most rate * T.
    for i in 1..tr.len() - 1 {
        for j in 0..2 {
            let d = (tr.tau_at(i)[j] - tr.tau_at(i - 1)[j]).abs();
            assert!(d <= rate / hz * (1.0 + 1e-9), "sample {i} joint {j}: {d}");
        }
    }
    let free = run(&with_effects(Some(hz), ""));
    assert!(max_dev(&free.trajectory, &r.trajectory) > 1e-3);
}

#[test]
fn noise_is_seeded_reproducible_and_widens_the_band() {
    let text = "seed = 11\n[sensors]\nq_noise_std = 2e-3\nv_noise_std = 0.05\n";
    let a = run(&with_effects(Some(2000.0), text));
    let b = run(&with_effects(Some(2000.0), text));
    assert_eq!(a.trajectory.q, b.trajectory.q, "same seed, same run");
    let c = run(&with_effects(
        Some(2000.0),
        &text.replace("seed = 11", "seed = 12"),
    ));
    assert!(max_dev(&a.trajectory, &c.trajectory) > 1e-6);
    let clean = run(&with_effects(Some(2000.0), ""));
    assert!(
        band(&a) > band(&clean) + 1e-4,
        "{} vs {}",
        band(&a),
        band(&clean)
    );
}

#[test]
fn coarse_encoders_change_the_band() {
    let clean = run(&with_effects(Some(2000.0), ""));
    let coarse = run(&with_effects(
        Some(2000.0),
        "[sensors]\ncounts_per_rev = 256\n",
    ));
    // A count is 0.0245 rad, as large as the band itself.
    assert!(max_dev(&clean.trajectory, &coarse.trajectory) > 1e-3);
    let fine = run(&with_effects(
        Some(2000.0),
        "[sensors]\ncounts_per_rev = 1e9\n",
    ));
    assert!(max_dev(&clean.trajectory, &fine.trajectory) < 1e-6);
}

#[test]
fn delay_changes_tracking_and_a_millisecond_destabilises_the_thesis_gains() {
    let clean = run(&with_effects(Some(10000.0), ""));
    let late = run(&with_effects(
        Some(10000.0),
        "[sensors]\ndelay_samples = 2\n",
    ));
    assert!(max_dev(&clean.trajectory, &late.trajectory) > 1e-5);
    // 2 samples at 2 kHz = 1 ms of delay against a fast mode of Kd / M ~ 1900 1/s: the loop diverges.
    let err = with_effects(Some(2000.0), "[sensors]\ndelay_samples = 2\n")
        .build()
        .unwrap()
        .run()
        .unwrap_err();
    assert!(
        matches!(err, armctl_sim::SimError::Diverged { .. }),
        "{err}"
    );
}

#[test]
fn dirty_derivative_tends_to_the_measured_velocity_as_the_cutoff_grows() {
    let clean = run(&with_effects(None, ""));
    let wide = run(&with_effects(
        None,
        "[sensors]\nvelocity = \"dirty-derivative\"\nderivative_cutoff_hz = 5000\n",
    ));
    let narrow = run(&with_effects(
        None,
        "[sensors]\nvelocity = \"dirty-derivative\"\nderivative_cutoff_hz = 20\n",
    ));
    let (dw, dn) = (
        max_dev(&clean.trajectory, &wide.trajectory),
        max_dev(&clean.trajectory, &narrow.trajectory),
    );
    assert!(dw < 2e-3 && dn > 5.0 * dw, "wide {dw}, narrow {dn}");
    // Sampled fast, the discrete filter (exact for a held input) approaches the continuous one.
    let text = "[sensors]\nvelocity = \"dirty-derivative\"\nderivative_cutoff_hz = 500\n";
    let continuous = run(&with_effects(None, text));
    let sampled = run(&with_effects(Some(50000.0), text));
    let d_cs = max_dev(&continuous.trajectory, &sampled.trajectory);
    let d_cc = max_dev(&continuous.trajectory, &clean.trajectory);
    assert!(
        d_cs < 0.2 * d_cc,
        "sampled vs continuous filter {d_cs}, filter vs none {d_cc}"
    );
}

#[test]
fn two_rate_control_holds_the_gravity_term() {
    let single = run(&with_effects(Some(2000.0), ""));
    let same = run(&with_effects(Some(2000.0), "gravity_rate_hz = 2000\n"));
    assert!(max_dev(&single.trajectory, &same.trajectory) < SAME);
    let two = run(&with_effects(Some(2000.0), "gravity_rate_hz = 50\n"));
    let d = max_dev(&single.trajectory, &two.trajectory);
    assert!(d > 1e-5 && d < 0.2, "{d}");
}

#[test]
fn model_error_shifts_the_band_and_an_exact_model_changes_nothing() {
    let exact = run(&with_effects(None, ""));
    let zero = run(&with_effects(None, "[model_error]\nmass = 0.0\n"));
    assert!(max_dev(&exact.trajectory, &zero.trajectory) < SAME);
    let heavy = run(&with_effects(
        None,
        "[model_error]\nmass = [0.2, -0.2]\nlength = 0.1\n",
    ));
    assert!(max_dev(&exact.trajectory, &heavy.trajectory) > 1e-3);
    let payload = run(&with_effects(None, "[model_error]\npayload_kg = 1.0\n"));
    assert!(max_dev(&exact.trajectory, &payload.trajectory) > 1e-3);
}

#[test]
fn coulomb_friction_and_stiction_resist_the_motion() {
    let clean = run(&with_effects(None, ""));
    let f = run(&with_effects(
        None,
        "[friction]\nviscous = 0.5\ncoulomb = 2.0\nstiction = 3.0\nsmoothing = 1e-3\n",
    ));
    assert!(max_dev(&clean.trajectory, &f.trajectory) > 1e-4);
}

#[test]
fn the_stribeck_curve_starts_at_the_breakaway_level() {
    use armctl_sim::effects::Friction;
    use nalgebra::Vector2;
    let f = Friction::<2> {
        viscous: Vector2::new(0.5, 0.0),
        coulomb: Vector2::new(2.0, 1.0),
        stiction: Vector2::new(3.0, 1.0),
        stribeck_velocity: 0.01,
        smoothing: 0.0,
    };
    const TOL: f64 = 1e-12;
    let at = |v: f64| f.torque(&Vector2::new(v, -v));
    assert!((at(1e-12)[0] - 3.0).abs() < 1e-9);
    assert!((at(1e-12)[1] + 1.0).abs() < TOL);
    assert!((at(1.0)[0] - (2.0 + 0.5)).abs() < 1e-9);
    assert!((at(0.01)[0] - (0.005 + 2.0 + (-1.0f64).exp())).abs() < TOL);
    assert_eq!(at(0.0), Vector2::zeros());
}

#[test]
fn stiff_joints_approach_the_rigid_arm_and_soft_ones_do_not() {
    let rigid = run(&with_effects(None, ""));
    let stiff = run(&with_effects(
        None,
        "[elasticity]\nstiffness = 1e5\nmotor_inertia = 0.01\nfeedback = \"motor\"\n",
    ));
    let d_stiff = max_dev(&rigid.trajectory, &stiff.trajectory);
    assert!(d_stiff < 5e-3, "{d_stiff}");
    let soft = run(&with_effects(
        None,
        "[elasticity]\nstiffness = 2000\nmotor_inertia = 0.01\nfeedback = \"motor\"\n",
    ));
    let d_soft = max_dev(&rigid.trajectory, &soft.trajectory);
    assert!(d_soft > 2.0 * d_stiff, "{d_soft} vs {d_stiff}");
}

#[test]
fn effects_that_need_samples_refuse_continuous_control_by_key() {
    for (text, key) in [
        ("[sensors]\nq_noise_std = 1e-3\n", "effects.sensors"),
        (
            "[sensors]\ncounts_per_rev = 4096\n",
            "effects.sensors.counts_per_rev",
        ),
        (
            "[sensors]\ndelay_samples = 1\n",
            "effects.sensors.delay_samples",
        ),
        (
            "[saturation]\ntorque_limit = 10\nrate_limit = 100\n",
            "effects.saturation.rate_limit",
        ),
        ("gravity_rate_hz = 100\n", "effects.gravity_rate_hz"),
    ] {
        let err = with_effects(None, text).build().err().expect("must fail");
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
    for (text, key) in [
        ("gravity_rate_hz = 300\n", "effects.gravity_rate_hz"),
        (
            "[saturation]\ntorque_limit = [1, -1]\n",
            "effects.saturation.torque_limit",
        ),
        (
            "[sensors]\nvelocity = \"magic\"\n",
            "effects.sensors.velocity",
        ),
        ("[model_error]\nmass = -2\n", "effects.model_error"),
        (
            "[model_error]\nmass = [0.1, 0.1, 0.1]\n",
            "effects.model_error.mass",
        ),
        (
            "[elasticity]\nstiffness = 0\nmotor_inertia = 1\n",
            "effects.elasticity.stiffness",
        ),
        (
            "[friction]\ncoulomb = 2\nstiction = 1\n",
            "effects.friction.stiction",
        ),
    ] {
        let err = with_effects(Some(1000.0), text)
            .build()
            .err()
            .expect("must fail");
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
    let mut pd = with_effects(Some(1000.0), "gravity_rate_hz = 100\n");
    pd.controller.law = armctl_control::ControlLaw::Pd;
    assert!(pd
        .build()
        .err()
        .unwrap()
        .to_string()
        .contains("no gravity term"));
    let unknown = toml::from_str::<EffectsSection>("[sensors]\nnoise = 1\n");
    assert!(unknown.unwrap_err().to_string().contains("noise"));
}

#[test]
fn peaks_and_time_saturated_cover_every_held_sample_not_only_the_record_grid() {
    // At 2 kHz with a 1 ms record grid, every other held torque is never recorded. Recording at the control period
    // records them all: the peak and the time at the limit must be the same either way.
    let fx = "[saturation]\ntorque_limit = [150.0, 40.0]\n";
    let coarse = run(&with_effects(Some(2000.0), fx));
    let mut fine_sc = with_effects(Some(2000.0), fx);
    fine_sc.simulation.record_dt = 5e-4;
    let fine = run(&fine_sc);
    for j in 0..2 {
        let recorded_fine = (0..fine.trajectory.len())
            .map(|i| fine.trajectory.tau_at(i)[j].abs())
            .fold(0.0, f64::max);
        assert_eq!(
            coarse.metrics.max_abs_torque_nm[j], recorded_fine,
            "joint {j}"
        );
        assert_eq!(
            fine.metrics.max_abs_torque_nm[j], recorded_fine,
            "joint {j}"
        );
    }
    // Held samples count for their whole hold: a multiple of 0.5 ms, equal on both grids.
    for j in 0..2 {
        let t = coarse.metrics.time_saturated_s[j];
        assert_eq!(t, fine.metrics.time_saturated_s[j]);
        let holds = t / 5e-4;
        assert!((holds - holds.round()).abs() < 1e-6, "joint {j}: {t} s");
    }
    assert!(coarse.metrics.time_saturated_s[0] > 0.0);
    // Without saturation the peak at 2 kHz still sees the unrecorded samples.
    let free = run(&with_effects(Some(2000.0), ""));
    let mut free_fine = with_effects(Some(2000.0), "");
    free_fine.simulation.record_dt = 5e-4;
    let free_fine = run(&free_fine);
    assert_eq!(
        free.metrics.max_abs_torque_nm,
        free_fine.metrics.max_abs_torque_nm
    );
}

#[test]
fn continuous_saturation_time_is_located_between_steps_not_quantised_to_the_record_grid() {
    // Continuous control: the time at the limit comes from the accepted steps with the crossings located on the
    // dense output; a 10 us record grid counts it nearly exactly and must agree far below the 1 ms grid step.
    let fx = "[saturation]\ntorque_limit = [150.0, 40.0]\n";
    let coarse = run(&with_effects(None, fx));
    let mut fine_sc = with_effects(None, fx);
    fine_sc.simulation.record_dt = 1e-5;
    let fine = run(&fine_sc);
    for (j, limit) in [150.0, 40.0].iter().enumerate() {
        let traj = &fine.trajectory;
        let counted: f64 = (0..traj.len() - 1)
            .filter(|&i| traj.tau_at(i)[j].abs() >= limit * (1.0 - 1e-12))
            .map(|i| traj.t[i + 1] - traj.t[i])
            .sum();
        let t = coarse.metrics.time_saturated_s[j];
        assert!(
            (t - counted).abs() < 5e-5,
            "joint {j}: {t} vs {counted} counted on 10 us"
        );
    }
    assert!(coarse.metrics.time_saturated_s[0] > 0.0);
}
