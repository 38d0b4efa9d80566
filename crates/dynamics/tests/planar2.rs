//! Identities of the closed-form 2-link arm: inertia, Christoffel Coriolis, gravity, kinematics.

use armctl_dynamics::planar2::{ElbowBranch, Planar2, Planar2Params};
use armctl_dynamics::Dynamics;
use nalgebra::{Matrix2, Vector2};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

const TOL: f64 = 1e-12;
const FD_TOL: f64 = 1e-6;
const FD_STEP: f64 = 1e-6;

fn random_state(rng: &mut ChaCha8Rng) -> (Vector2<f64>, Vector2<f64>) {
    let q = Vector2::new(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
    let v = Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
    (q, v)
}

#[test]
fn thesis_lumped_parameters_match_equations_5_2_11_to_5_2_13() {
    let arm = Planar2::thesis();
    let (p1, p2, p3) = arm.inertia_parameters();
    assert!((p1 - 0.8009).abs() < 1e-4, "p1 = {p1}");
    assert!((2.0 * p2 - 0.35).abs() < TOL, "2 p2 = {}", 2.0 * p2);
    assert!((p3 - 0.1041).abs() < 1e-4, "p3 = {p3}");
    let (g1, g2) = arm.gravity_parameters();
    assert!((g1 - 9.8 * 3.15).abs() < 1e-9);
    assert!((g2 - 9.8 * 0.7).abs() < 1e-9);
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_over_q2_grid() {
    let arm = Planar2::thesis();
    for k in 0..=720 {
        let q2 = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / 720.0;
        let m = arm.mass(&Vector2::new(0.3, q2));
        assert!((m[(0, 1)] - m[(1, 0)]).abs() < TOL);
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 0.034, "lambda_min = {} at q2 = {q2}", eig.min());
        let inv = arm.inverse_mass(&Vector2::new(0.3, q2));
        assert!((m * inv - Matrix2::identity()).norm() < TOL);
    }
}

#[test]
fn mass_dot_minus_two_coriolis_is_skew_symmetric() {
    let arm = Planar2::thesis();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200 {
        let (q, v) = random_state(&mut rng);
        let n = arm.mass_dot(&q, &v) - 2.0 * arm.coriolis(&q, &v);
        assert!((n + n.transpose()).norm() < TOL);
        // Mdot = C + C^T (the matrix identity the certificate needs).
        let c = arm.coriolis(&q, &v);
        assert!((arm.mass_dot(&q, &v) - c - c.transpose()).norm() < TOL);
        // Mdot against a finite difference of M along v.
        let fd = (arm.mass(&(q + v * FD_STEP)) - arm.mass(&(q - v * FD_STEP))) / (2.0 * FD_STEP);
        assert!((fd - arm.mass_dot(&q, &v)).norm() < FD_TOL);
    }
}

#[test]
fn coriolis_is_symmetric_in_its_two_vector_arguments() {
    let arm = Planar2::thesis();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let (q, x) = random_state(&mut rng);
        let (_, y) = random_state(&mut rng);
        let lhs = arm.coriolis(&q, &x) * y;
        let rhs = arm.coriolis(&q, &y) * x;
        assert!((lhs - rhs).norm() < TOL * (1.0 + lhs.norm()));
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential() {
    let arm = Planar2::thesis();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..100 {
        let (q, _) = random_state(&mut rng);
        let g = arm.gravity_vector(&q);
        for j in 0..2 {
            let mut dq = Vector2::zeros();
            dq[j] = FD_STEP;
            let fd = (arm.potential_energy(&mut arm.workspace(), &(q + dq))
                - arm.potential_energy(&mut arm.workspace(), &(q - dq)))
                / (2.0 * FD_STEP);
            assert!((fd - g[j]).abs() < FD_TOL, "joint {j}: {fd} vs {}", g[j]);
        }
    }
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics_with_friction() {
    let params = Planar2Params {
        viscous: [0.3, 0.2],
        coulomb: [0.5, 0.4],
        coulomb_smoothing: 0.01,
        ..Planar2Params::default()
    };
    let arm = Planar2::new(params).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..100 {
        let (q, v) = random_state(&mut rng);
        let a = Vector2::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0));
        let tau = arm.inverse_dynamics(&mut arm.workspace(), &q, &v, &a);
        let back = arm.acceleration(&q, &v, &tau);
        assert!((back - a).norm() < 1e-9 * (1.0 + a.norm()));
        // The generic Cholesky path agrees with the closed-form inverse.
        let m = arm.mass(&q);
        let rhs =
            tau - arm.nonlinear_effects(&mut arm.workspace(), &q, &v) - arm.friction_torque(&v);
        let chol = m.cholesky().unwrap().solve(&rhs);
        assert!((chol - back).norm() < 1e-9 * (1.0 + a.norm()));
    }
}

#[test]
fn jacobian_and_its_derivative_match_finite_differences() {
    let arm = Planar2::thesis();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..100 {
        let (q, v) = random_state(&mut rng);
        let j = arm.jacobian(&q);
        for k in 0..2 {
            let mut dq = Vector2::zeros();
            dq[k] = FD_STEP;
            let fd = (arm.forward_kinematics(&(q + dq)).1 - arm.forward_kinematics(&(q - dq)).1)
                / (2.0 * FD_STEP);
            assert!((fd - j.column(k)).norm() < FD_TOL);
        }
        let jdot_fd =
            (arm.jacobian(&(q + v * FD_STEP)) - arm.jacobian(&(q - v * FD_STEP))) / (2.0 * FD_STEP);
        assert!((jdot_fd * v - arm.jacobian_dot_times_v(&q, &v)).norm() < 1e-5);
    }
}

#[test]
fn inverse_kinematics_round_trips_on_both_branches() {
    let arm = Planar2::thesis();
    for k in 0..400 {
        let phase = k as f64 * std::f64::consts::TAU / 400.0;
        let p = Vector2::new(0.2 + 0.075 * phase.sin(), 0.2 + 0.075 * phase.cos());
        for branch in [ElbowBranch::ElbowDown, ElbowBranch::ElbowUp] {
            let q = arm.inverse_kinematics(&p, branch).unwrap();
            assert_eq!(q[1] > 0.0, branch == ElbowBranch::ElbowDown);
            let tip = arm.forward_kinematics(&q).1;
            assert!(
                (tip - p).norm() < TOL,
                "FK(IK(p)) off by {}",
                (tip - p).norm()
            );
        }
    }
}

#[test]
fn unreachable_point_is_an_error_naming_the_point() {
    let arm = Planar2::thesis();
    let err = arm
        .inverse_kinematics(&Vector2::new(0.5, 0.1), ElbowBranch::ElbowDown)
        .unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("(0.500000, 0.100000)"), "{msg}");
    assert!(msg.contains("out of reach"), "{msg}");
}

#[test]
fn invalid_parameters_are_rejected_by_name() {
    let bad = Planar2Params {
        m2: -1.0,
        ..Planar2Params::default()
    };
    let msg = Planar2::new(bad).unwrap_err().to_string();
    assert!(msg.contains("`m2`"), "{msg}");
    let singular = Planar2Params {
        i1: 0.0,
        i2: 0.0,
        lc1: 0.0,
        ..Planar2Params::default()
    };
    assert!(Planar2::new(singular).is_err());
}
