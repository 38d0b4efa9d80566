//! Each control law's torque at one hand-computed state of the thesis arm (values from an independent
//! plain-Python evaluation of the formulas), and gain validation.

use armctl_control::{ControlLaw, Controller, Gains, RefSample};
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::Dynamics;
use nalgebra::Vector2;

const TOL: f64 = 1e-10;

#[test]
fn every_law_matches_its_hand_computed_torque() {
    let arm = Planar2::thesis();
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let q = Vector2::new(0.1, 0.5);
    let v = Vector2::new(0.2, -0.3);
    let r = RefSample {
        q: Vector2::new(0.2, 0.4),
        v: Vector2::new(0.1, 0.1),
        a: Vector2::new(1.0, -1.0),
    };
    let expected = [
        (ControlLaw::Pd, [66.0, -12.0]),
        (
            ControlLaw::PdGravity,
            [88.37758090041305, -18.338197681719592],
        ),
        (
            ControlLaw::PdGravityTracking,
            [102.37758090041305, -6.338197681719592],
        ),
        (
            ControlLaw::PdDesiredGravity,
            [101.91645757623952, -6.338197681719593],
        ),
        (
            ControlLaw::PdFeedforward,
            [103.2313138275141, -6.182942744003662],
        ),
        (
            ControlLaw::PdComputedFeedforward,
            [102.77239880389291, -6.176330525670048],
        ),
        (
            ControlLaw::ComputedTorque,
            [107.26990863251939, 21.57621383521525],
        ),
    ];
    for (law, tau) in expected {
        let c = Controller { law, gains };
        let got = c.torque(&arm, &mut arm.workspace(), &q, &v, &r);
        for j in 0..2 {
            assert!(
                (got[j] - tau[j]).abs() < TOL * (1.0 + tau[j].abs()),
                "{law}: joint {} torque {} != {}",
                j + 1,
                got[j],
                tau[j]
            );
        }
    }
}

#[test]
fn law_names_round_trip_and_unknown_names_list_the_choices() {
    for law in ControlLaw::ALL {
        assert_eq!(law.name().parse::<ControlLaw>().unwrap(), law);
    }
    let msg = "pid".parse::<ControlLaw>().unwrap_err();
    assert!(msg.contains("unknown controller `pid`"), "{msg}");
    assert!(msg.contains("pd-gravity-tracking"), "{msg}");
}

#[test]
fn non_positive_or_asymmetric_gains_are_rejected_by_name() {
    let err = Gains::diagonal(&Vector2::new(800.0, 0.0), &Vector2::new(140.0, 120.0)).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("`Kp`") && msg.contains("joint 2"), "{msg}");
    let err = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(-1.0, 120.0)).unwrap_err();
    assert!(err.to_string().contains("`Kd`"), "{err}");
    let asym = nalgebra::Matrix2::new(800.0, 10.0, 0.0, 600.0);
    let err = Gains::new(asym, asym.transpose() + asym).unwrap_err();
    assert!(err.to_string().contains("not symmetric"), "{err}");
    let indefinite = nalgebra::Matrix2::new(1.0, 2.0, 2.0, 1.0);
    let err = Gains::new(nalgebra::Matrix2::identity(), indefinite).unwrap_err();
    assert!(err.to_string().contains("positive definite"), "{err}");
}
