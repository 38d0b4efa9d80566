//! Closed-loop behaviour: accuracy of the default run against a tight reference solution, the thesis metrics,
//! energy conservation, set-point convergence with a non-increasing V1, sampled control, divergence detection.

use armctl_control::lyapunov::set_point_v1;
use armctl_control::reference::{JointSetPoint, JointSinusoid};
use armctl_control::{ControlLaw, Controller, Gains, RefSample, Reference};
use armctl_dynamics::planar2::{Planar2, Planar2Params};
use armctl_dynamics::Dynamics;
use armctl_sim::{
    simulate, ArmState, ClosedLoop, ControlTiming, Integrator, Metrics, SimConfig, SimError,
    Trajectory,
};
use nalgebra::Vector2;

fn tight() -> Integrator {
    Integrator::Dopri5 {
        rtol: 1e-10,
        atol: 1e-12,
        h_max: f64::INFINITY,
    }
}

/// The loop with the plant as the controller's model.
fn exact_loop<'a>(
    arm: &'a Planar2,
    law: ControlLaw,
    gains: Gains<2>,
    reference: &'a (dyn Reference<2> + 'static),
) -> ClosedLoop<'a, 2, Planar2> {
    ClosedLoop::exact(arm, Controller { law, gains }, reference)
}

/// A joint-space sinusoid the thesis arm tracks (both joints moving, at 4 and 5 rad/s).
fn joint_sinusoid() -> JointSinusoid<2> {
    JointSinusoid::new(
        Vector2::new(0.3, 0.8),
        Vector2::new(0.4, 0.3),
        Vector2::new(4.0, 5.0),
        Vector2::new(0.0, 0.4),
    )
    .unwrap()
}

/// Its start, off the reference, at rest.
fn sinusoid_start() -> ArmState<2> {
    ArmState {
        q: Vector2::new(0.1, 0.2),
        v: Vector2::zeros(),
    }
}

/// The thesis gains (Table 5.1).
fn thesis_gains() -> Gains<2> {
    Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap()
}

#[test]
fn passive_arm_conserves_energy() {
    // The plant alone with zero torque (no controller: every law needs positive gains).
    use armctl_sim::ode::{rk4_step, Dopri5, Dopri5Options, OdeError, OdeSystem};
    struct Passive(Planar2);
    impl OdeSystem<ArmState<2>> for Passive {
        fn derivative(&mut self, _t: f64, x: &ArmState<2>) -> ArmState<2> {
            ArmState {
                q: x.v,
                v: self.0.acceleration(&x.q, &x.v, &Vector2::zeros()),
            }
        }
    }
    let arm = Planar2::thesis();
    let energy = |x: &ArmState<2>| {
        let mut ws = arm.workspace();
        arm.kinetic_energy(&mut ws, &x.q, &x.v) + arm.potential_energy(&mut ws, &x.q)
    };
    let x0 = ArmState {
        q: Vector2::new(0.3, 1.0),
        v: Vector2::new(2.0, -3.0),
    };
    let e0 = energy(&x0);
    let mut sys = Passive(arm.clone());
    let mut ode = Dopri5::new(Dopri5Options {
        rtol: 1e-11,
        atol: 1e-12,
        ..Dopri5Options::default()
    });
    let mut worst = 0.0f64;
    let x1 = ode
        .integrate(&mut sys, 0.0, x0, 10.0, |s| {
            worst = worst.max((energy(&s.eval(s.t_end())) - e0).abs());
            Ok::<(), OdeError>(())
        })
        .unwrap();
    assert!(
        worst < 1e-8 * e0.abs().max(1.0),
        "DOPRI5 energy drift {worst:e}"
    );
    assert!((energy(&x1) - e0).abs() < 1e-8 * e0.abs().max(1.0));
    // RK4 at 0.1 ms: bounded drift.
    let mut x = x0;
    let mut drift = 0.0f64;
    for k in 0..100_000 {
        x = rk4_step(&mut sys, k as f64 * 1e-4, &x, 1e-4);
        drift = drift.max((energy(&x) - e0).abs());
    }
    assert!(
        drift < 1e-7 * e0.abs().max(1.0),
        "RK4 energy drift {drift:e}"
    );
}

#[test]
fn set_point_pd_gravity_converges_with_v1_non_increasing() {
    let arm = Planar2::thesis();
    let target = Vector2::new(0.8, 0.6);
    let reference = JointSetPoint { target };
    let gains = Gains::diagonal(&Vector2::new(100.0, 80.0), &Vector2::new(12.0, 8.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::PdGravity, gains, &reference);
    let x0 = ArmState {
        q: Vector2::new(-0.5, 1.5),
        v: Vector2::new(1.0, -1.0),
    };
    let cfg = SimConfig {
        t_end: 10.0,
        integrator: tight(),
        ..SimConfig::default()
    };
    let mut traj = Trajectory::default();
    simulate(&sys, x0, &cfg, &mut traj).unwrap();
    let mut ws = arm.workspace();
    let mut prev = f64::INFINITY;
    for i in 0..traj.len() {
        let q = Vector2::from_column_slice(traj.q_at(i));
        let v = Vector2::from_column_slice(traj.v_at(i));
        let v1 = set_point_v1(&gains.kp, &arm.mass_matrix(&mut ws, &q), &(q - target), &v);
        assert!(
            v1 <= prev + 1e-9 * prev.max(1.0),
            "V1 increased at t = {}: {v1} > {prev}",
            traj.t[i]
        );
        prev = v1;
    }
    let m = Metrics::compute(&traj, 0.2, 0.1).unwrap();
    assert!(m.final_error_norm_rad < 1e-6, "{}", m.final_error_norm_rad);
}

#[test]
fn plain_pd_leaves_the_gravity_offset_at_a_set_point() {
    let arm = Planar2::thesis();
    let target = Vector2::new(0.3, 0.4);
    let reference = JointSetPoint { target };
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::Pd, gains, &reference);
    let cfg = SimConfig {
        t_end: 20.0,
        ..SimConfig::default()
    };
    let mut traj = Trajectory::default();
    simulate(
        &sys,
        ArmState {
            q: target,
            v: Vector2::zeros(),
        },
        &cfg,
        &mut traj,
    )
    .unwrap();
    // Equilibrium: Kp e = -G(q*+e); check the final residual of that equation.
    let last = traj.len() - 1;
    let q = Vector2::from_column_slice(traj.q_at(last));
    let residual = gains.kp * (q - target) + arm.gravity_vector(&q);
    assert!(residual.norm() < 1e-6, "residual {residual}");
    assert!(
        (q - target).norm() > 0.01,
        "PD alone should sag under gravity"
    );
}

/// A reference whose sample goes non-finite after t = 0.5 s.
struct Broken;
impl Reference<2> for Broken {
    fn sample(&self, t: f64) -> RefSample<2> {
        let bad = if t > 0.5 { f64::NAN } else { 0.0 };
        RefSample {
            q: Vector2::repeat(bad),
            v: Vector2::zeros(),
            a: Vector2::zeros(),
        }
    }
    fn describe(&self) -> String {
        "broken".into()
    }
}

#[test]
fn non_finite_states_stop_the_run_with_time_and_state() {
    let arm = Planar2::thesis();
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::PdGravityTracking, gains, &Broken);
    let mut traj = Trajectory::default();
    for integrator in [Integrator::DEFAULT, Integrator::Rk4 { dt: 1e-4 }] {
        let cfg = SimConfig {
            integrator,
            ..SimConfig::default()
        };
        let err = simulate(
            &sys,
            ArmState {
                q: Vector2::zeros(),
                v: Vector2::zeros(),
            },
            &cfg,
            &mut traj,
        )
        .unwrap_err();
        match &err {
            SimError::Diverged { t, state, .. } => {
                assert!(*t > 0.49 && *t < 0.52, "t = {t}");
                assert_eq!(state.len(), 4);
            }
            SimError::Ode(_) => {}
            other => panic!("unexpected {other:?}"),
        }
        assert!(err.to_string().contains("t = 0.5"), "{err}");
    }
}

#[test]
fn unstable_loop_is_reported_as_a_blow_up() {
    // Nearly no feedback: the arm falls from near the vertical and swings past a low blow-up limit.
    let arm = Planar2::new(Planar2Params::default()).unwrap();
    let reference = JointSetPoint {
        target: Vector2::new(1.5, 0.0),
    };
    let gains = Gains::diagonal(&Vector2::new(1e-3, 1e-3), &Vector2::new(1e-4, 1e-4)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::Pd, gains, &reference);
    let cfg = SimConfig {
        blowup_limit: 3.0,
        ..SimConfig::default()
    };
    let mut traj = Trajectory::default();
    let err = simulate(
        &sys,
        ArmState {
            q: Vector2::new(1.5, 0.0),
            v: Vector2::zeros(),
        },
        &cfg,
        &mut traj,
    )
    .unwrap_err();
    assert!(matches!(err, SimError::Diverged { .. }), "{err:?}");
    assert!(err.to_string().contains("blow-up limit"), "{err}");
}

#[test]
fn invalid_settings_name_their_key() {
    let arm = Planar2::thesis();
    let reference = JointSetPoint {
        target: Vector2::zeros(),
    };
    let gains = Gains::diagonal(&Vector2::new(1.0, 1.0), &Vector2::new(1.0, 1.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::Pd, gains, &reference);
    let x0 = ArmState {
        q: Vector2::zeros(),
        v: Vector2::zeros(),
    };
    let mut traj = Trajectory::default();
    let cases = [
        (
            SimConfig {
                t_end: -1.0,
                ..SimConfig::default()
            },
            "simulation.t_end",
        ),
        (
            SimConfig {
                record_dt: 0.0,
                ..SimConfig::default()
            },
            "simulation.record_dt",
        ),
        (
            SimConfig {
                integrator: Integrator::Rk4 { dt: 0.0 },
                ..SimConfig::default()
            },
            "simulation.dt",
        ),
        (
            SimConfig {
                timing: ControlTiming::Sampled { period: -1.0 },
                ..SimConfig::default()
            },
            "simulation.control_rate_hz",
        ),
        (
            SimConfig {
                integrator: Integrator::Dopri5 {
                    rtol: 0.0,
                    atol: 1e-9,
                    h_max: 1.0,
                },
                ..SimConfig::default()
            },
            "simulation.rtol",
        ),
    ];
    for (cfg, key) in cases {
        let err = simulate(&sys, x0, &cfg, &mut traj).unwrap_err();
        assert!(err.to_string().contains(key), "{key}: {err}");
    }
}

#[test]
fn a_watched_run_reports_progress_and_stops_on_request_or_deadline() {
    use armctl_sim::effects::{simulate_with_effects_recorded, Effects};
    use armctl_sim::watch::{StopReason, Watch};
    use armctl_sim::RunOptions;
    let arm = Planar2::thesis();
    let reference = JointSetPoint {
        target: Vector2::new(0.5, 0.5),
    };
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::PdGravity, gains, &reference);
    let x0 = ArmState {
        q: Vector2::zeros(),
        v: Vector2::zeros(),
    };
    let cfg = SimConfig {
        t_end: 2.0,
        ..SimConfig::default()
    };
    // Sequentially and with recording on the helper thread (the recorder looks at the watch).
    for parallel_recording in [false, true] {
        fn options(w: &Watch, parallel_recording: bool) -> RunOptions<'_> {
            RunOptions {
                watch: Some(w),
                parallel_recording,
            }
        }
        let watched = |w| options(w, parallel_recording);
        let fx = Effects::default();
        let mut out = Trajectory::default();
        // Unstopped: the run ends normally and the watch saw it reach t_end.
        let w = Watch::default();
        simulate_with_effects_recorded(&sys, &fx, x0, &cfg, &mut out, None, watched(&w)).unwrap();
        assert_eq!(w.reached(), cfg.t_end);
        // A stop asked for before the start ends the run at its first look.
        let w = Watch::default();
        w.stop();
        let err = simulate_with_effects_recorded(&sys, &fx, x0, &cfg, &mut out, None, watched(&w))
            .unwrap_err();
        assert!(
            matches!(err, SimError::Stopped { t, reason: StopReason::Requested } if t < 0.01),
            "{err}"
        );
        // A deadline already past ends it within CLOCK_EVERY steps, with the samples until then recorded.
        let w = Watch::new(Some(std::time::Instant::now()));
        let err = simulate_with_effects_recorded(&sys, &fx, x0, &cfg, &mut out, None, watched(&w))
            .unwrap_err();
        let text = err.to_string();
        let SimError::Stopped { t, reason } = err else {
            panic!("{err}")
        };
        assert_eq!(reason, StopReason::Deadline);
        assert!(t > 0.0 && t < cfg.t_end, "stopped at {t}");
        assert!(!out.is_empty() && out.t.last().copied().unwrap() <= t + 1e-12);
        assert!(text.contains("time budget"), "{text}");
    }
}

/// A run given the reference on its record grid (a sweep's later runs) records exactly what a cold run records,
/// on the plain loop and on the loop with effects; the recorder does read the grid (a grid of another reference on
/// the same times shows up in `q_ref` and `V`), so does the controller at sample instants on the grid, and a grid on
/// other times is not used.
#[test]
fn a_reference_grid_gives_the_cold_run_bit_for_bit() {
    use armctl_sim::effects::{simulate_with_effects_recorded, Effects, Saturation};
    use armctl_sim::ReferenceGrid;
    let arm = Planar2::thesis();
    let sinusoid = |offset: f64| {
        JointSinusoid::new(
            Vector2::new(0.3 + offset, 0.8),
            Vector2::new(0.2, 0.1),
            Vector2::new(1.5, 2.0),
            Vector2::new(0.0, 0.4),
        )
        .unwrap()
    };
    let reference = sinusoid(0.0);
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let sys = exact_loop(&arm, ControlLaw::PdGravity, gains, &reference);
    let x0 = ArmState {
        q: Vector2::new(0.1, 0.2),
        v: Vector2::zeros(),
    };
    let continuous = SimConfig {
        t_end: 1.0,
        ..SimConfig::default()
    };
    let sampled = SimConfig {
        timing: ControlTiming::Sampled { period: 1e-3 },
        ..continuous
    };
    let saturated = Effects {
        saturation: Some(Saturation {
            torque_limit: Vector2::new(40.0, 15.0),
            rate_limit: None,
        }),
        ..Effects::default()
    };
    let none = Effects::default();
    for (cfg, fx, steers) in [(&continuous, &none, false), (&sampled, &saturated, true)] {
        let run = |grid: Option<&ReferenceGrid<2>>| {
            let mut out = Trajectory::default();
            simulate_with_effects_recorded(&sys, fx, x0, cfg, &mut out, grid, Default::default())
                .unwrap();
            out
        };
        let cold = run(None);
        let grid = ReferenceGrid::from_run(&reference, &cold);
        assert_eq!(grid.len(), cold.len());
        assert_eq!(run(Some(&grid)), cold);
        // The recorder reads the grid: one of a shifted reference on the same times is what it records.
        let other = ReferenceGrid::from_run(&sinusoid(0.25), &cold);
        let read = run(Some(&other));
        assert!((read.q_ref[0] - cold.q_ref[0] - 0.25).abs() < 1e-15);
        assert_ne!(read.lyapunov, cold.lyapunov);
        // Under sampled control at the record rate the controller reads it too (the state then moves); under
        // continuous control only the records do.
        assert_eq!(read.q != cold.q, steers);
        // A grid on other record times is never used.
        let mut later = cold.clone();
        later.t.iter_mut().for_each(|t| *t *= 1.0 + 1e-12);
        let shifted = ReferenceGrid::from_run(&sinusoid(0.25), &later);
        assert!(shifted.get(1, cold.t[1]).is_none());
        assert_eq!(run(Some(&shifted)).q_ref[2..], cold.q_ref[2..]);
    }
}

/// Recording on the helper thread while the integrator goes on gives the sequential run to the bit: every
/// adaptive integrator (`auto` switching to Radau, Dormand-Prince, the NDF method, whose end torque the recorder
/// computes itself), with and without a torque limit (its crossings bisected on the recorder's side), and the same
/// error, at the same time and state, for a run that diverges.
#[test]
fn parallel_recording_gives_the_sequential_run_bit_for_bit() {
    use armctl_sim::effects::{simulate_with_effects_recorded, Effects, Saturation};
    use armctl_sim::{RunOptions, SimStats};
    let arm = Planar2::thesis();
    let reference = joint_sinusoid();
    let sys = exact_loop(
        &arm,
        ControlLaw::PdGravityTracking,
        thesis_gains(),
        &reference,
    );
    let x0 = sinusoid_start();
    let saturated = Effects {
        saturation: Some(Saturation {
            torque_limit: Vector2::new(60.0, 25.0),
            rate_limit: None,
        }),
        ..Effects::default()
    };
    let none = Effects::default();
    let run = |cfg: &SimConfig, fx: &Effects<2>, parallel_recording: bool| {
        let mut out = Trajectory::default();
        let options = RunOptions {
            watch: None,
            parallel_recording,
        };
        let result = simulate_with_effects_recorded(&sys, fx, x0, cfg, &mut out, None, options);
        (result, out)
    };
    // The helper may be busy with another test's run (the run then records sequentially): retry until it was not.
    let parallel = |cfg: &SimConfig, fx: &Effects<2>| {
        for _ in 0..500 {
            let (result, out) = run(cfg, fx, true);
            if result
                .as_ref()
                .map_or(true, |s: &SimStats| s.parallel_recording)
            {
                return (result, out);
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("the helper thread never became free");
    };
    let integrators = [
        Integrator::DEFAULT,
        Integrator::Dopri5 {
            rtol: 1e-6,
            atol: 1e-8,
            h_max: f64::INFINITY,
        },
        Integrator::Bdf {
            rtol: 1e-6,
            atol: 1e-8,
            h_max: f64::INFINITY,
        },
    ];
    let mut switched = false;
    for integrator in integrators {
        let cfg = SimConfig {
            t_end: 1.5,
            integrator,
            ..SimConfig::default()
        };
        for fx in [&none, &saturated] {
            let (seq, seq_out) = run(&cfg, fx, false);
            let (par, par_out) = parallel(&cfg, fx);
            let (seq, par) = (seq.unwrap(), par.unwrap());
            assert!(!seq.parallel_recording && par.parallel_recording);
            assert_eq!(
                SimStats {
                    parallel_recording: false,
                    ..par
                },
                seq
            );
            assert_eq!(par_out, seq_out, "{integrator:?}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&par_out.q), bits(&seq_out.q));
            assert_eq!(bits(&par_out.tau), bits(&seq_out.tau));
            assert_eq!(bits(&par_out.time_saturated), bits(&seq_out.time_saturated));
            if std::ptr::eq(fx, &saturated) {
                assert!(seq_out.time_saturated.iter().any(|&s| s > 0.0));
            }
            switched |= seq.auto.is_some_and(|a| a.to_radau.is_some());
        }
    }
    assert!(switched, "auto switched to Radau in one of the runs");
    // A run that leaves the blow-up limit fails with the same error either way.
    let cfg = SimConfig {
        t_end: 1.5,
        blowup_limit: 1.2,
        ..SimConfig::default()
    };
    let (seq, seq_out) = run(&cfg, &none, false);
    let (par, par_out) = parallel(&cfg, &none);
    let err = seq.unwrap_err();
    assert!(matches!(err, SimError::Diverged { .. }), "{err}");
    assert_eq!(par.unwrap_err(), err);
    assert_eq!(par_out, seq_out);
}

/// Runs asking for the helper thread from several threads at once: one at a time gets it, the others record on
/// their own thread, and every run is the sequential run to the bit.
#[test]
fn concurrent_runs_share_the_helper_and_each_gives_the_sequential_run() {
    use armctl_sim::effects::{simulate_with_effects_recorded, Effects};
    use armctl_sim::RunOptions;
    let arm = Planar2::thesis();
    let reference = joint_sinusoid();
    let sys = exact_loop(
        &arm,
        ControlLaw::PdGravityTracking,
        thesis_gains(),
        &reference,
    );
    let cfg = SimConfig {
        t_end: 0.5,
        ..SimConfig::default()
    };
    let x0 = sinusoid_start();
    let run = |parallel_recording: bool| {
        let mut out = Trajectory::default();
        let options = RunOptions {
            watch: None,
            parallel_recording,
        };
        let stats = simulate_with_effects_recorded(
            &sys,
            &Effects::default(),
            x0,
            &cfg,
            &mut out,
            None,
            options,
        )
        .unwrap();
        (stats.parallel_recording, out)
    };
    let (_, sequential) = run(false);
    let parallel_runs = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                for _ in 0..25 {
                    let (parallel, out) = run(true);
                    assert_eq!(out, sequential);
                    if parallel {
                        parallel_runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                }
            });
        }
    });
    let n = parallel_runs.into_inner();
    assert!(n > 0, "no run got the helper thread");
}
