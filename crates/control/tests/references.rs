//! References: exact derivatives against finite differences, the circle's inverse kinematics, and the
//! reachability / singularity checks.

use armctl_control::reference::{CircleParams, JointSinusoid, PlanarCircle, Quintic};
use armctl_control::{ControlError, Reference};
use armctl_dynamics::planar2::{ElbowBranch, Planar2, Planar2Params};
use nalgebra::Vector2;

const FD_STEP: f64 = 1e-5;
const FD_TOL: f64 = 1e-5;
const TOL: f64 = 1e-12;

fn thesis_circle(branch: ElbowBranch) -> PlanarCircle {
    PlanarCircle::new(
        Planar2::thesis(),
        CircleParams {
            center: [0.2, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            branch,
        },
    )
    .unwrap()
}

fn check_derivatives<R: Reference<2>>(r: &R, times: &[f64], scale: f64) {
    for &t in times {
        let s = r.sample(t);
        let (sp, sm) = (r.sample(t + FD_STEP), r.sample(t - FD_STEP));
        let dq = (sp.q - sm.q) / (2.0 * FD_STEP);
        let dv = (sp.v - sm.v) / (2.0 * FD_STEP);
        assert!(
            (dq - s.v).norm() < FD_TOL * scale,
            "q_d' at t = {t}: {dq} vs {}",
            s.v
        );
        assert!(
            (dv - s.a).norm() < FD_TOL * scale * 10.0,
            "q_d'' at t = {t}: {dv} vs {}",
            s.a
        );
    }
}

#[test]
fn circle_tip_follows_the_thesis_circle_exactly() {
    let arm = Planar2::thesis();
    for branch in [ElbowBranch::ElbowDown, ElbowBranch::ElbowUp] {
        let c = thesis_circle(branch);
        for k in 0..=1000 {
            let t = k as f64 * 1e-3;
            let s = c.sample(t);
            let tip = arm.forward_kinematics(&s.q).1;
            let want = Vector2::new(
                0.2 + 0.075 * (4.0 * std::f64::consts::PI * t).sin(),
                0.2 + 0.075 * (4.0 * std::f64::consts::PI * t).cos(),
            );
            assert!((tip - want).norm() < TOL, "t = {t}: {tip} vs {want}");
            // Tip velocity J q_d' equals the circle's velocity.
            let (_, dp, _) = c.cartesian(t);
            assert!((arm.jacobian(&s.q) * s.v - dp).norm() < 1e-10);
        }
    }
}

#[test]
fn circle_elbow_down_range_matches_theory_section_10() {
    let c = thesis_circle(ElbowBranch::ElbowDown);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=20000 {
        let q2 = c.sample(k as f64 * 0.5 / 20000.0).q[1];
        lo = lo.min(q2);
        hi = hi.max(q2);
    }
    assert!(
        (lo - 1.0479).abs() < 1e-4 && (hi - 2.1667).abs() < 1e-4,
        "[{lo}, {hi}]"
    );
}

#[test]
fn circle_derivatives_match_finite_differences() {
    let times: Vec<f64> = (0..50).map(|k| 0.013 + k as f64 * 0.01).collect();
    check_derivatives(&thesis_circle(ElbowBranch::ElbowDown), &times, 100.0);
    check_derivatives(&thesis_circle(ElbowBranch::ElbowUp), &times, 100.0);
}

#[test]
fn circle_around_the_base_keeps_q1_continuous() {
    // Equal links reach the base: a circle enclosing it makes q1 wind by -2 pi each turn.
    let arm = Planar2::new(Planar2Params {
        l1: 0.2,
        l2: 0.2,
        ..Planar2Params::default()
    })
    .unwrap();
    let c = PlanarCircle::new(
        arm,
        CircleParams {
            center: [0.05, 0.0],
            radius: 0.2,
            frequency_hz: 1.0,
            phase: 0.3,
            branch: ElbowBranch::ElbowDown,
        },
    )
    .unwrap();
    c.validate(0.0, 2.0).unwrap();
    let mut prev = c.sample(0.0).q[0];
    for k in 1..=2000 {
        let q1 = c.sample(k as f64 * 1e-3).q[0];
        assert!((q1 - prev).abs() < 0.05, "jump at t = {}", k as f64 * 1e-3);
        prev = q1;
    }
    let wound = c.sample(1.0).q[0] - c.sample(0.0).q[0];
    assert!(
        (wound + std::f64::consts::TAU).abs() < 1e-9,
        "wound {wound}"
    );
}

#[test]
fn out_of_reach_circle_is_an_error_naming_time_and_point() {
    let c = PlanarCircle::new(
        Planar2::thesis(),
        CircleParams {
            center: [0.3, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            branch: ElbowBranch::ElbowDown,
        },
    )
    .unwrap();
    let err = c.validate(0.0, 5.0).unwrap_err();
    match &err {
        ControlError::Unreachable { t, .. } => assert!(*t >= 0.0 && *t < 0.5),
        other => panic!("expected Unreachable, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("out of reach at t = ") && msg.contains("point ("),
        "{msg}"
    );
}

#[test]
fn circle_through_a_singularity_is_an_error() {
    // Touches the outer boundary l1 + l2 = 0.41 m tangentially: reachable but singular (q2 = 0).
    let c = PlanarCircle::new(
        Planar2::thesis(),
        CircleParams {
            center: [0.31, 0.0],
            radius: 0.1,
            frequency_hz: 1.0,
            phase: 0.0,
            branch: ElbowBranch::ElbowDown,
        },
    )
    .unwrap();
    let err = c.validate(0.0, 1.0).unwrap_err();
    assert!(
        matches!(err, ControlError::Singular { t, .. } if (t - 0.25).abs() < 0.01),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("singularity at t = 0.2") && msg.contains("|sin q2|"),
        "{msg}"
    );
}

#[test]
fn sinusoid_and_quintic_derivatives_are_exact() {
    let s = JointSinusoid::new(
        Vector2::new(0.1, -0.2),
        Vector2::new(0.5, 0.3),
        Vector2::new(1.0, 0.5),
        Vector2::new(0.2, 0.0),
    )
    .unwrap();
    let times: Vec<f64> = (0..30).map(|k| 0.017 + k as f64 * 0.07).collect();
    check_derivatives(&s, &times, 10.0);
    let qn = Quintic::new(Vector2::new(0.0, 0.0), Vector2::new(1.0, -0.5), 0.5, 1.5).unwrap();
    let inside: Vec<f64> = (0..30).map(|k| 0.51 + k as f64 * 0.049).collect();
    check_derivatives(&qn, &inside, 10.0);
    let end = qn.sample(2.0);
    assert!(
        (end.q - Vector2::new(1.0, -0.5)).norm() < TOL && end.v.norm() < TOL && end.a.norm() < TOL
    );
    let start = qn.sample(0.0);
    assert!(start.q.norm() < TOL && start.v.norm() < TOL);
    assert!(Quintic::new(Vector2::zeros(), Vector2::zeros(), 0.0, 0.0).is_err());
}

#[test]
fn tabulated_circle_matches_the_exact_reference() {
    use armctl_control::reference::Tabulated;
    // Interpolation error bounds at 1 ms spacing; measured maxima: 4e-15 rad, 7e-12 rad/s, 5e-8 rad/s^2.
    const Q_TOL: f64 = 1e-13;
    const V_TOL: f64 = 1e-10;
    const A_TOL: f64 = 1e-6;
    for branch in [ElbowBranch::ElbowDown, ElbowBranch::ElbowUp] {
        let exact = thesis_circle(branch);
        let table = Tabulated::new(Box::new(thesis_circle(branch)), 0.0, 5.0, 1e-3).unwrap();
        let (mut eq, mut ev, mut ea) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..20011 {
            let t = k as f64 * 2.4991e-4;
            let (a, b) = (exact.sample(t), table.sample(t));
            eq = eq.max((a.q - b.q).amax());
            ev = ev.max((a.v - b.v).amax());
            ea = ea.max((a.a - b.a).amax());
        }
        assert!(
            eq < Q_TOL && ev < V_TOL && ea < A_TOL,
            "{branch:?}: {eq:e} {ev:e} {ea:e}"
        );
    }
}

#[test]
fn tabulated_winding_circle_carries_the_per_turn_drift() {
    use armctl_control::reference::Tabulated;
    let arm = Planar2::new(Planar2Params {
        l1: 0.2,
        l2: 0.2,
        ..Planar2Params::default()
    })
    .unwrap();
    let params = CircleParams {
        center: [0.05, 0.0],
        radius: 0.2,
        frequency_hz: 1.0,
        phase: 0.3,
        branch: ElbowBranch::ElbowDown,
    };
    let exact = PlanarCircle::new(arm.clone(), params.clone()).unwrap();
    let table = Tabulated::new(
        Box::new(PlanarCircle::new(arm, params).unwrap()),
        0.0,
        3.0,
        1e-3,
    )
    .unwrap();
    for k in 0..3000 {
        let t = k as f64 * 1.0003e-3;
        let (a, b) = (exact.sample(t), table.sample(t));
        assert!((a.q - b.q).amax() < 1e-9, "t = {t}: {} vs {}", a.q, b.q);
    }
}
