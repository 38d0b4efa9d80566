//! Scenario runs end to end: the default run against a tight solution, the thesis metrics and settling times,
//! feedforward convergence, sampled control, URDF and DH arms against the closed form, and errors naming keys.

use armctl_control::ControlLaw;
use armctl_scenario::Scenario;
use armctl_sim::Trajectory;

/// Required agreement of the default run with the tight solution (rad).
const DEFAULT_ACCURACY: f64 = 1e-6;

fn max_dev(a: &Trajectory, b: &Trajectory) -> f64 {
    assert_eq!(a.t, b.t);
    a.q.iter()
        .zip(&b.q)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// `sc` run with the reference evaluated exactly at every stage and Dormand-Prince at rtol 1e-10, atol 1e-12.
fn tight_run(sc: &Scenario) -> armctl_scenario::RunOutput {
    let mut exact = sc.clone();
    exact.simulation.integrator = "dopri5".into();
    exact.simulation.reference_table = false;
    exact.simulation.rtol = 1e-10;
    exact.simulation.atol = 1e-12;
    exact.build().unwrap().run().unwrap()
}

#[test]
fn default_thesis_run_matches_a_tight_exact_solution_to_1e_6_rad() {
    let sc = Scenario::thesis();
    let default = sc.build().unwrap().run().unwrap();
    let reference = tight_run(&sc);
    let dev = max_dev(&default.trajectory, &reference.trajectory);
    assert!(
        dev < DEFAULT_ACCURACY,
        "default run deviates by {dev:e} rad"
    );
}

#[test]
fn every_controller_default_run_matches_the_tight_solution() {
    for law in ControlLaw::ALL {
        let mut sc = Scenario::thesis();
        sc.controller.law = law;
        let default = sc.build().unwrap().run().unwrap();
        let reference = tight_run(&sc);
        let dev = max_dev(&default.trajectory, &reference.trajectory);
        assert!(dev < DEFAULT_ACCURACY, "{law}: {dev:e} rad");
    }
}

/// The implicit integrators on the thesis circle at 1x and 4x the thesis gains: Radau IIA (`integrator = "radau"`)
/// at the default tolerances and the NDF method (`"bdf"`) at 3e-7 / 3e-9, each within 1e-6 rad of the tight
/// solution at every recorded sample (dense output included), with the torque peaks found on its interpolant, and
/// at 4x, where the explicit method's step is held at its stability limit, on a ninth (Radau) or a quarter (NDF) of
/// Dormand-Prince's evaluations at its default tolerances or fewer.
#[test]
fn implicit_methods_match_the_tight_solution_with_far_fewer_evaluations_on_stiff_gains() {
    for (integrator, tolerances, fewer) in [("radau", None, 9), ("bdf", Some((3e-7, 3e-9)), 4)] {
        for scale in [1.0, 4.0] {
            let mut sc = Scenario::thesis();
            sc.controller.scale_gains(scale);
            sc.simulation.integrator = "dopri5".into();
            let dopri = sc.build().unwrap().run().unwrap();
            let reference = tight_run(&sc);
            sc.simulation.integrator = integrator.into();
            if let Some((rtol, atol)) = tolerances {
                sc.simulation.rtol = rtol;
                sc.simulation.atol = atol;
            }
            let out = sc.build().unwrap().run().unwrap();
            let dev = max_dev(&out.trajectory, &reference.trajectory);
            assert!(
                dev < DEFAULT_ACCURACY,
                "{integrator} at gains x{scale}: {dev:e} rad"
            );
            for (a, b) in out
                .trajectory
                .tau_peak
                .iter()
                .zip(&reference.trajectory.tau_peak)
            {
                assert!(
                    (a - b).abs() < 1e-3 * b.abs().max(1.0),
                    "{integrator}: peak {a} vs {b}"
                );
            }
            let (ni, nd) = (out.stats.ode.rhs_evals, dopri.stats.ode.rhs_evals);
            if scale == 4.0 {
                assert!(
                    fewer * ni < nd,
                    "{integrator} at gains x4: {ni} evaluations against Dormand-Prince's {nd}"
                );
            }
        }
    }
}

/// `integrator = "auto"` (the default): on the thesis gains and at 4x them Dormand-Prince's steps sit near the
/// stability limit, its stiffness test fires early and Radau finishes the run within 1e-6 rad of the tight solution
/// on fewer than half the evaluations (a third at 1x); on a tenth of the gains accuracy sets the explicit steps and
/// the run is Dormand-Prince's to the last bit.
#[test]
fn auto_leaves_dormand_prince_where_the_loop_is_stiff() {
    let run = |sc: &Scenario, integrator: &str| {
        let mut sc = sc.clone();
        sc.simulation.integrator = integrator.into();
        sc.build().unwrap().run().unwrap()
    };
    for (scale, fewer) in [(1.0, 3), (4.0, 2)] {
        let mut stiff = Scenario::thesis();
        stiff.controller.scale_gains(scale);
        let (auto, dopri) = (run(&stiff, "auto"), run(&stiff, "dopri5"));
        let choice = auto.stats.auto.expect("auto reports its choice");
        let switch = choice.to_radau.expect("the loop is stiff");
        assert!(
            switch.t < 0.1 && choice.back.is_none(),
            "x{scale}: {choice:?}"
        );
        assert_eq!(choice.final_method(), "radau");
        // Near the stability limit: h rho between AUTO_H_RHO and about Dormand-Prince's 3.3.
        assert!(
            (1.5..4.0).contains(&(switch.h * switch.rho)),
            "x{scale}: {switch:?}"
        );
        let dev = max_dev(&auto.trajectory, &tight_run(&stiff).trajectory);
        assert!(dev < DEFAULT_ACCURACY, "auto at x{scale}: {dev:e} rad");
        let (na, nd) = (auto.stats.ode.rhs_evals, dopri.stats.ode.rhs_evals);
        assert!(
            fewer * na < nd,
            "x{scale}: auto {na} evaluations, Dormand-Prince {nd}"
        );
    }

    let mut mild = Scenario::thesis();
    mild.controller.scale_gains(0.1);
    let (auto, dopri) = (run(&mild, "auto"), run(&mild, "dopri5"));
    let choice = auto.stats.auto.unwrap();
    assert_eq!((choice.to_radau, choice.final_method()), (None, "dopri5"));
    assert_eq!(auto.trajectory.q, dopri.trajectory.q);
    assert_eq!(auto.stats.ode, dopri.stats.ode);
}

#[test]
fn thesis_metrics_show_a_band_not_convergence() {
    let out = Scenario::thesis().build().unwrap().run().unwrap();
    let m = &out.metrics;
    // docs/theory.md §10.3 / §12: the periodic orbit has max |e| = 0.02164 rad, max |e'| = 0.25964 rad/s.
    assert!(
        (m.steady.max_error_norm_rad - 0.02164).abs() < 2e-4,
        "{}",
        m.steady.max_error_norm_rad
    );
    assert!(
        (m.steady.max_velocity_error_norm_rad_s - 0.25964).abs() < 2e-3,
        "{}",
        m.steady.max_velocity_error_norm_rad_s
    );
    // The thesis reports 0.65 s for the error "tending to zero"; it is the 0.05 rad settling time.
    let t05 = m.settling_time_s["0.05"].unwrap();
    assert!((0.62..0.68).contains(&t05), "settling 0.05: {t05}");
    // It never gets below 0.01 rad: a band, not zero.
    assert_eq!(m.settling_time_s["0.01"], None);
    assert_eq!(m.settling_time_s["0.0001"], None);
    // V(0) of docs/theory.md §10.3, initial state A.
    assert!(
        (out.trajectory.lyapunov[0] - 541.7).abs() < 0.1,
        "{}",
        out.trajectory.lyapunov[0]
    );
    assert_eq!(out.trajectory.len(), 5001);
}

#[test]
fn settling_times_do_not_move_with_the_horizon() {
    // The band (0.02164 rad) touches 0.02 rad every half period: a last crossing just before every horizon, so
    // 0.02 must be "never" at every horizon, while 0.05 settles once and for all at 0.648 s.
    let mut settle_05 = Vec::new();
    for t_end in [3.0, 5.0, 5.3, 7.25, 10.0] {
        let mut sc = Scenario::thesis();
        sc.simulation.t_end = t_end;
        let m = sc.build().unwrap().run().unwrap().metrics;
        assert_eq!(m.settling_hold_s, 0.5, "one reference period");
        assert_eq!(m.settling_time_s["0.02"], None, "t_end {t_end}");
        // The last crossing is within a period of the end (or the error is above 0.02 rad at the end).
        if let Some(last) = m.last_crossing_s["0.02"] {
            assert!(t_end - last < 0.5, "t_end {t_end}: last crossing {last}");
        }
        settle_05.push(m.settling_time_s["0.05"].expect("0.05 rad settles"));
    }
    for t in &settle_05 {
        assert!((t - settle_05[0]).abs() < 1e-9, "{settle_05:?}");
    }
    assert!((0.62..0.68).contains(&settle_05[0]));
}

#[test]
fn feedforward_controllers_converge_to_about_1e_5_rad() {
    for law in [
        ControlLaw::PdFeedforward,
        ControlLaw::PdComputedFeedforward,
        ControlLaw::ComputedTorque,
    ] {
        let mut sc = Scenario::thesis();
        sc.controller.law = law;
        let m = sc.build().unwrap().run().unwrap().metrics;
        assert!(
            m.steady.rms_error_norm_rad < 2e-5,
            "{law}: {}",
            m.steady.rms_error_norm_rad
        );
        assert!(
            m.final_error_norm_rad < 1e-6,
            "{law}: {}",
            m.final_error_norm_rad
        );
        assert!(m.settling_time_s["0.0001"].is_some(), "{law}");
    }
}

#[test]
fn sampled_control_converges_to_continuous_control_as_the_rate_grows() {
    let sc = Scenario::thesis();
    let continuous = sc.build().unwrap().run().unwrap();
    let at = |hz: f64| {
        let mut s = sc.clone();
        s.simulation.control_rate_hz = Some(hz);
        s.build().unwrap().run().unwrap()
    };
    let (slow, fast) = (at(2_000.0), at(20_000.0));
    assert_eq!(fast.stats.control_updates, 100_000);
    let d_slow = max_dev(&slow.trajectory, &continuous.trajectory);
    let d_fast = max_dev(&fast.trajectory, &continuous.trajectory);
    // Zero-order hold is first order in the period: ten times the rate, about a tenth of the deviation.
    assert!(
        d_fast < d_slow / 5.0 && d_slow < 0.05,
        "2 kHz {d_slow:e}, 20 kHz {d_fast:e}"
    );
    // The held torque is constant between samples: at 250 Hz, four 1 ms records share one torque.
    let mut s250 = sc.clone();
    s250.simulation.control_rate_hz = Some(250.0);
    s250.controller.kp = armctl_scenario::GainSpec::Diagonal(vec![20.0, 15.0]);
    s250.controller.kd = armctl_scenario::GainSpec::Diagonal(vec![2.0, 1.5]);
    let held = s250.build().unwrap().run().unwrap().trajectory;
    for i in 0..4 {
        assert_eq!(
            held.tau_at(i),
            held.tau_at(0),
            "torque changed inside a 4 ms hold"
        );
    }
    assert_ne!(held.tau_at(4), held.tau_at(0));
    // RK4 and DOPRI5 agree under sampling.
    let mut rk = sc.clone();
    rk.simulation.control_rate_hz = Some(2_000.0);
    rk.simulation.integrator = "rk4".into();
    rk.simulation.dt = 1e-4;
    let rk = rk.build().unwrap().run().unwrap();
    let d = max_dev(&rk.trajectory, &slow.trajectory);
    assert!(d < 1e-6, "rk4 vs dopri5 under ZOH: {d:e}");
}

#[test]
fn at_850_hz_the_orbit_is_stable_but_the_start_from_the_straight_arm_is_not() {
    // `armctl check-model` computes it (docs/theory.md 14): down to 840 Hz the tracking orbit's Floquet multipliers
    // are inside the unit circle, so a run started on the reference keeps the continuous band; the start from the
    // straight arm at rest has a fast mode |lambda| ~ 3500 1/s (Kd / M at q2 = 0) that a hold of a millisecond or
    // more cannot damp (it needs about |lambda| / 2 = 1.77 kHz), and at 850 Hz its transient is thrown onto another
    // attractor at every tolerance. (At 1 kHz where it lands depends on rounding, so no test asserts either.)
    let at = |hz: f64, on_reference: bool, rtol: f64| {
        let mut s = Scenario::thesis();
        s.simulation.control_rate_hz = Some(hz);
        s.simulation.rtol = rtol;
        s.simulation.atol = rtol * 1e-2;
        if on_reference {
            s.initial = armctl_scenario::InitialSection {
                q: None,
                v: None,
                on_reference: true,
            };
        }
        s.build()
            .unwrap()
            .run()
            .unwrap()
            .metrics
            .steady
            .max_error_norm_rad
    };
    for rtol in [1e-5, 1e-7] {
        for hz in [850.0, 1_000.0] {
            let band = at(hz, true, rtol);
            assert!((band - 0.0216).abs() < 2e-3, "{hz} Hz, rtol {rtol}: {band}");
        }
        let off = at(850.0, false, rtol);
        assert!(off > 1.0, "rtol {rtol}: {off}");
    }
    assert!((at(2_000.0, false, 1e-5) - 0.02164).abs() < 1e-3);
}

#[test]
fn urdf_thesis_arm_runs_exactly_like_the_closed_form() {
    // The same joint-space scenario on the closed-form model and on the URDF model through the general engine.
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut urdf =
        Scenario::from_file(std::path::Path::new(&format!("{dir}/planar2-urdf.toml"))).unwrap();
    urdf.simulation.rtol = 1e-10;
    urdf.simulation.atol = 1e-12;
    let mut closed = urdf.clone();
    closed.robot = armctl_scenario::RobotSection::default();
    let a = urdf.build().unwrap().run().unwrap();
    let b = closed.build().unwrap().run().unwrap();
    let dev = max_dev(&a.trajectory, &b.trajectory);
    assert!(dev < 1e-8, "URDF vs closed form: {dev:e} rad");
    assert_eq!(a.info.robot, "planar2");
    // And from the DH table.
    let mut dh =
        Scenario::from_file(std::path::Path::new(&format!("{dir}/planar2-dh.toml"))).unwrap();
    dh.simulation.rtol = 1e-10;
    dh.simulation.atol = 1e-12;
    let c = dh.build().unwrap().run().unwrap();
    let dev = max_dev(&c.trajectory, &b.trajectory);
    assert!(dev < 1e-8, "DH vs closed form: {dev:e} rad");
}

#[test]
fn bundled_urdf_scenarios_run() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    for (file, dof) in [
        ("ur5-quintic", 6),
        ("panda-sinusoid", 7),
        ("planar2-urdf", 2),
        ("double-pendulum-setpoint", 2),
        ("panda-circle", 7),
        ("planar2-urdf-circle", 2),
        ("planar2-dh", 2),
        ("ur5-gripper-mimic", 7),
        ("panda-fingers-mimic", 8),
        ("dual-panda-sinusoid", 14),
        ("dual-panda-circles", 14),
    ] {
        let sc = Scenario::from_file(std::path::Path::new(&format!("{dir}/{file}.toml"))).unwrap();
        let setup = sc.build().unwrap();
        assert_eq!(setup.dof(), dof, "{file}");
        let out = setup.run().unwrap();
        assert!(
            out.metrics.steady.max_error_norm_rad < 0.05,
            "{file}: {}",
            out.metrics.steady.max_error_norm_rad
        );
    }
}

/// The gripper's mimic finger: coupled, the arm has 7 coordinates; independent, it has 8, and the scenario's
/// 7-entry keys are refused naming the key.
#[test]
fn mimic_gripper_is_one_coordinate_and_independent_mode_has_its_own() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let path = format!("{dir}/ur5-gripper-mimic.toml");
    let mut sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    assert_eq!(sc.build().unwrap().dof(), 7);
    sc.robot.mimic = Some("independent".into());
    let e = sc.build().err().expect("7 gains for 8 joints").to_string();
    assert!(e.contains("8"), "{e}");
    sc.robot.mimic = Some("sideways".into());
    let e = sc.build().err().expect("unknown mode").to_string();
    assert!(e.contains("robot.mimic") && e.contains("coupled"), "{e}");
}

/// The NDF method needs 225-509 steps on the chains of 1 to 20 joints below.
const MAX_STIFF_CHAIN_STEPS: usize = 2000;

/// A serial chain of `n` revolute joints about alternating axes, 0.5 kg and 0.1 m per link.
fn chain_urdf(n: usize) -> String {
    let mut s = String::from("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for k in 1..=n {
        let axis = if k % 2 == 0 { "0 1 0" } else { "0 0 1" };
        s += &format!(
            "<link name=\"l{k}\"><inertial><origin xyz=\"0 0 0.05\"/><mass value=\"0.5\"/>\
             <inertia ixx=\"0.002\" iyy=\"0.002\" izz=\"0.0005\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\n\
             <joint name=\"j{k:02}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{k}\"/>\
             <origin xyz=\"0 0 {}\"/><axis xyz=\"{axis}\"/><limit effort=\"1000\" lower=\"-3\" upper=\"3\" \
             velocity=\"10\"/></joint>\n",
            k - 1,
            if k == 1 { 0.0 } else { 0.1 }
        );
    }
    s + "</robot>\n"
}

/// Every joint count from 1 to `MAX_JOINTS` has its compiled path: a chain of that many joints builds, simulates
/// a set point under PD + gravity compensation and settles; one joint more is refused with the reason and what
/// runs instead.
#[test]
fn every_joint_count_up_to_max_joints_simulates_and_one_more_is_refused() {
    let dir = std::env::temp_dir().join(format!("armctl-chains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let list = |n: usize, x: f64| {
        let v: Vec<String> = (0..n).map(|_| format!("{x}")).collect();
        v.join(", ")
    };
    for n in 1..=armctl_scenario::MAX_JOINTS + 1 {
        let urdf = dir.join(format!("chain{n}.urdf"));
        std::fs::write(&urdf, chain_urdf(n)).unwrap();
        let text = format!(
            "name = \"chain{n}\"\n[robot]\nurdf = \"{}\"\n[reference]\ntype = \"set-point\"\nq = [{}]\n\
             [controller]\ntype = \"pd-gravity\"\nkp = [{}]\nkd = [{}]\n[simulation]\nt_end = 4.0\n",
            urdf.display(),
            list(n, 0.2),
            list(n, 400.0),
            list(n, 150.0)
        );
        let sc = Scenario::from_toml(&text, "chain").unwrap();
        if n > armctl_scenario::MAX_JOINTS {
            let e = sc
                .build()
                .err()
                .expect("beyond the compiled sizes")
                .to_string();
            assert!(
                e.contains(&format!("{n} independent joints"))
                    && e.contains(&format!("1 to {}", armctl_scenario::MAX_JOINTS))
                    && e.contains("armctl dynamics"),
                "{e}"
            );
            continue;
        }
        let setup = sc.build().unwrap();
        assert_eq!(setup.dof(), n);
        let out = setup.run().unwrap();
        // Every chain is stiff (its tip link is light against the gains): `auto` must keep Radau. (Handed back to
        // Dormand-Prince by a trial judged on an implicit method's start, 13 joints once took 676,440 steps.)
        let auto = out.stats.auto.expect("auto is the default");
        assert!(
            auto.to_radau.is_some()
                && auto.back.is_none()
                && out.stats.ode.accepted < MAX_STIFF_CHAIN_STEPS,
            "{n} joints: {auto:?}, {} steps",
            out.stats.ode.accepted
        );
        let last = out.trajectory.len() - 1;
        for j in 0..n {
            let e = (out.trajectory.q_at(last)[j] - 0.2).abs();
            assert!(e < 1e-3, "{n} joints: joint {j} ends {e:e} rad off");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn urdf_scenario_errors_name_the_key() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut sc =
        Scenario::from_file(std::path::Path::new(&format!("{dir}/ur5-quintic.toml"))).unwrap();
    sc.robot.m1 = Some(3.0);
    assert!(sc.build().err().unwrap().to_string().contains("robot.m1"));
    sc.robot.m1 = None;
    sc.robot.tip = Some("nosuch".into());
    assert!(sc
        .build()
        .err()
        .unwrap()
        .to_string()
        .contains("no frame `nosuch`"));
    sc.robot.tip = None;
    sc.robot.urdf = Some("missing.urdf".into());
    let e = sc.build().err().unwrap().to_string();
    assert!(
        e.contains("robot.urdf") && e.contains("missing.urdf"),
        "{e}"
    );
    sc.robot.urdf = Some("../assets/urdf/ur5.urdf".into());
    sc.controller.kp = armctl_scenario::GainSpec::Diagonal(vec![1.0, 2.0]);
    assert!(sc
        .build()
        .err()
        .unwrap()
        .to_string()
        .contains("expected 6 entries"));
}

#[test]
fn numerical_ik_circle_on_the_urdf_arm_reproduces_the_thesis_run() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut ik = Scenario::from_file(std::path::Path::new(&format!(
        "{dir}/planar2-urdf-circle.toml"
    )))
    .unwrap();
    ik.simulation.rtol = 1e-10;
    ik.simulation.atol = 1e-12;
    let mut thesis = Scenario::thesis();
    thesis.simulation.rtol = 1e-10;
    thesis.simulation.atol = 1e-12;
    let a = ik.build().unwrap().run().unwrap();
    let b = thesis.build().unwrap().run().unwrap();
    let dev = max_dev(&a.trajectory, &b.trajectory);
    assert!(dev < 1e-7, "IK circle vs analytic IK: {dev:e} rad");
    assert!((a.metrics.steady.max_error_norm_rad - 0.02164).abs() < 2e-4);
    // An unreachable circle names the time and the target.
    let mut far = ik.clone();
    far.reference = armctl_scenario::ReferenceSection::CartesianCircle {
        center: [0.4, 0.0, 0.2],
        radius: 0.075,
        frequency_hz: 2.0,
        phase: 0.0,
        axes: None,
        frame: None,
        node_dt: None,
        seed: Some(vec![0.5, 1.5]),
        also: vec![],
    };
    let e = far.build().err().unwrap().to_string();
    assert!(
        e.contains("inverse kinematics fails at t = ") && e.contains("for the target ("),
        "{e}"
    );
}

/// Both hands of the dual Panda on their own circles: in closed loop the right hand (not the run's tip) ends
/// where its circle is at `t_end`; a frame the robot lacks, or one already on a circle, is refused naming the key.
#[test]
fn dual_panda_hands_track_two_circles_and_bad_frames_are_named() {
    use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let path = format!("{dir}/dual-panda-circles.toml");
    let sc = Scenario::from_file(std::path::Path::new(&path)).unwrap();
    let out = sc.build().unwrap().run().unwrap();
    let urdf = format!(
        "{}/../../assets/urdf/dual_panda.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    let model = armctl_dynamics::model::urdf::parse(
        &std::fs::read_to_string(urdf).unwrap(),
        armctl_dynamics::GRAVITY_Z_UP,
    )
    .unwrap();
    let mut data = armctl_dynamics::model::Data::new(&model);
    let last = out.trajectory.len() - 1;
    forward_kinematics(&model, &mut data, out.trajectory.q_at(last)).unwrap();
    let p = frame_pose(&model, &data, "right_panda_hand_tcp")
        .unwrap()
        .pos;
    let armctl_scenario::ReferenceSection::CartesianCircle { also, .. } = &sc.reference else {
        panic!("a cartesian-circle scenario");
    };
    let c = &also[0];
    let phi = std::f64::consts::TAU * c.frequency_hz * out.trajectory.t[last] + c.phase;
    let u = nalgebra::Vector3::from(c.axes.unwrap()[0]);
    let w = nalgebra::Vector3::from(c.axes.unwrap()[1]);
    let want = nalgebra::Vector3::from(c.center) + (u * phi.sin() + w * phi.cos()) * c.radius;
    assert!(
        (p - want).norm() < DUAL_HAND_TOL,
        "right hand {:e} m off",
        (p - want).norm()
    );
    assert!(out.metrics.steady.max_cartesian_error_m < DUAL_HAND_TOL);
    for (frame, says) in [
        ("nosuch", "no frame `nosuch`"),
        ("left_panda_hand_tcp", "already follows"),
    ] {
        let mut bad = sc.clone();
        if let armctl_scenario::ReferenceSection::CartesianCircle { also, .. } = &mut bad.reference
        {
            also[0].frame = frame.into();
        }
        let e = bad.build().err().expect("refused").to_string();
        assert!(
            e.contains("reference.also[0].frame") && e.contains(says),
            "{e}"
        );
    }
    // A bad parameter of the second circle names that circle's key, not the first one's.
    type Edit = fn(&mut armctl_scenario::FrameCircle);
    let edits: [(&str, Edit); 4] = [
        ("reference.also[0].radius", |c| c.radius = -0.1),
        ("reference.also[0].center", |c| c.center[1] = f64::NAN),
        ("reference.also[0].phase", |c| c.phase = f64::INFINITY),
        ("reference.also[0].axes", |c| {
            c.axes = Some([[1.0, 0.0, 0.0]; 2])
        }),
    ];
    for (key, edit) in edits {
        let mut bad = sc.clone();
        if let armctl_scenario::ReferenceSection::CartesianCircle { also, .. } = &mut bad.reference
        {
            edit(&mut also[0]);
        }
        let e = bad.build().err().expect("refused").to_string();
        assert!(e.contains(key), "{key}: {e}");
    }
}

/// How far the dual Panda's hands may be from their circles in closed-loop tracking (1.4e-5 m measured).
const DUAL_HAND_TOL: f64 = 1e-4;

/// How close a stuck joint stays to where it stuck (rad), and a joint that broke away to its rest point.
const STICK_TOL: f64 = 1e-6;

/// Exact-sign Coulomb friction: by default a joint in the sticking band stays at rest while the torque that holds it
/// is within its level (continuous and sampled control, the robot's friction and the effect's), and a joint that
/// breaks away comes to rest where the torque equals the level. With the band off (`simulation.stick_velocity = 0`)
/// a joint that comes to rest makes the integrator fail (the sign flips at every step); the error then names the
/// joints, the band's key and the smoothing key, and with a smoothing velocity the same run holds the joint still.
#[test]
fn exact_sign_coulomb_friction_sticks_in_the_band_and_fails_without_it() {
    let text = |extra: &str, q0: f64, t_end: f64| {
        format!(
            "name = \"stick\"\n[robot]\nmodel = \"planar2\"\ncoulomb = [5.0, 0.0]\n{extra}\n\
             [reference]\ntype = \"set-point\"\nq = [0.3, 0.5]\n\
             [controller]\ntype = \"pd-gravity\"\nkp = [800.0, 600.0]\nkd = [140.0, 120.0]\n\
             [initial]\nq = [{q0}, 0.5]\n[simulation]\nt_end = {t_end}\n"
        )
    };
    let run = |text: &str| {
        Scenario::from_toml(text, "stick")
            .unwrap()
            .build()
            .unwrap()
            .run()
    };
    let final_q1 = |out: &armctl_scenario::RunOutput| {
        let last = out.trajectory.len() - 1;
        (out.trajectory.q[last * 2], out.trajectory.v[last * 2])
    };
    // Kp e = 1.6 N m is below the level of 5 N m: the joint sticks where it starts.
    let held = run(&text("", 0.302, 0.5)).unwrap();
    assert!(
        (final_q1(&held).0 - 0.302).abs() < STICK_TOL,
        "{:?}",
        final_q1(&held)
    );
    assert!(
        held.stats.ode.accepted < 1000,
        "{} steps",
        held.stats.ode.accepted
    );
    // The run says so (summary, metrics.json, report), and says when sticking is off.
    assert!(
        held.info
            .effects
            .iter()
            .any(|e| e.contains("0.001 rad/s stick")),
        "{:?}",
        held.info.effects
    );
    let sampled = run(&(text("", 0.302, 0.5) + "control_rate_hz = 1000.0\n")).unwrap();
    assert!((final_q1(&sampled).0 - 0.302).abs() < STICK_TOL);
    let as_effect = text("", 0.302, 0.5).replace("coulomb = [5.0, 0.0]\n", "")
        + "[effects]\nfriction = { coulomb = [5.0, 0.0] }\n";
    assert!((final_q1(&run(&as_effect).unwrap()).0 - 0.302).abs() < STICK_TOL);
    // From 0.02 rad off, Kp e = 16 N m breaks it away; it stops where Kp e equals the level: e = 5 / 800 rad.
    let broke = run(&text("", 0.32, 3.0)).unwrap();
    let (q1, v1) = final_q1(&broke);
    assert!(
        (q1 - (0.3 + 5.0 / 800.0)).abs() < STICK_TOL && v1.abs() < STICK_TOL,
        "q1 = {q1}, v1 = {v1}"
    );

    let off = "[simulation]\nstick_velocity = 0.0\n";
    let no_band = |t: String| t.replace("[simulation]\n", off);
    let e = run(&no_band(text("", 0.302, 0.5))).unwrap_err().to_string();
    assert!(
        e.contains("joint 1")
            && !e.contains("joint 2")
            && e.contains("robot.coulomb_smoothing")
            && e.contains("simulation.stick_velocity"),
        "{e}"
    );
    // Stopped at once: under `auto` the chatter makes Dormand-Prince's steps look stiff, and Radau's Newton
    // iteration fails on the flipping sign until its step underflows. Under sampled control (Dormand-Prince
    // throughout, called once per sample) by the pace check (the chatter's steps are about 3e-8 s): its budget and
    // pace are the run's (a budget per call would allow 10 million steps in every sample).
    assert!(
        e.contains("more than ten times the") || e.contains("fell below the minimum"),
        "{e}"
    );
    let e = run(&(no_band(text("", 0.302, 0.5)) + "control_rate_hz = 1000.0\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("robot.coulomb_smoothing") && e.contains("more than ten times the"),
        "{e}"
    );
    // The same joint with the friction as an effect instead: the error names the effect's key.
    let e = run(&no_band(as_effect)).unwrap_err().to_string();
    assert!(
        e.contains("joint 1") && e.contains("effects.friction.smoothing"),
        "{e}"
    );
    let sc = Scenario::from_toml(&no_band(text("", 0.302, 0.1)), "stick").unwrap();
    let info = sc.build().unwrap().info();
    assert!(
        info.effects.iter().any(|e| e.contains("without sticking")),
        "{:?}",
        info.effects
    );
    let smooth = run(&no_band(text("coulomb_smoothing = 1e-3", 0.302, 0.5))).unwrap();
    // The smoothed sign holds the joint about where it starts.
    assert!((final_q1(&smooth).0 - 0.302).abs() < 1e-3);
    let bad = Scenario::from_toml(
        &text("", 0.302, 0.5).replace("t_end", "stick_velocity = -1.0\nt_end"),
        "stick",
    )
    .unwrap()
    .build()
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(bad.contains("simulation.stick_velocity"), "{bad}");
}
