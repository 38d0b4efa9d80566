//! Numerical IK of a Cartesian circle on the redundant Panda: the tool point lies on the circle, and the tabulated
//! joint rates reproduce the circle's velocity through the Jacobian; on two Pandas, both hands on their own circles
//! at once.

use armctl_control::reference::{circle_ik_table, circles_ik_table, CircleSpec};
use armctl_control::Reference;
use armctl_dynamics::algorithms::jacobian::frame_jacobian;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::model::{urdf, Data};
use armctl_dynamics::VecN;
use nalgebra::Vector3;

const POS_TOL: f64 = 1e-9;
const VEL_TOL: f64 = 1e-7;
/// A joint the solve never moves stays at its seed up to the table's interpolation rounding.
const STILL_TOL: f64 = 1e-14;

/// `assets/urdf/<name>.urdf`, gravity along -z.
fn bundled_model(name: &str) -> armctl_dynamics::model::Model {
    let path = format!(
        "{}/../../assets/urdf/{name}.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    urdf::parse(
        &std::fs::read_to_string(path).unwrap(),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap()
}

#[test]
fn panda_tool_point_follows_the_circle() {
    let model = bundled_model("panda");
    let spec = CircleSpec {
        center: [0.45, 0.0, 0.45],
        radius: 0.1,
        frequency_hz: 0.5,
        phase: 0.0,
        axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    };
    let seed = VecN::<7>::from_column_slice(&[0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8]);
    let table = circle_ik_table(&model, "panda_hand_tcp", &spec, 2.0, 1e-3, &seed).unwrap();
    let mut data = Data::new(&model);
    let (u, w) = (Vector3::x(), Vector3::y());
    for k in 0..=200 {
        let t = k as f64 * 0.01; // on the nodes
        let s = table.sample(t);
        forward_kinematics(&model, &mut data, s.q.as_slice()).unwrap();
        let p = frame_pose(&model, &data, "panda_hand_tcp").unwrap().pos;
        let (want, dwant, _) = spec.sample(t, &u, &w);
        assert!(
            (p - want).norm() < POS_TOL,
            "t = {t}: position off by {:e}",
            (p - want).norm()
        );
        let j = frame_jacobian(&model, &mut data, "panda_hand_tcp").unwrap();
        let v: Vector3<f64> = Vector3::from_fn(|r, _| (0..7).map(|c| j[r * 7 + c] * s.v[c]).sum());
        assert!(
            (v - dwant).norm() < VEL_TOL,
            "t = {t}: velocity off by {:e}",
            (v - dwant).norm()
        );
    }
    // Out of reach: a clear error with the time and the target.
    let far = CircleSpec {
        center: [1.5, 0.0, 0.45],
        ..spec
    };
    let e = circle_ik_table(&model, "panda_hand_tcp", &far, 1.0, 1e-3, &seed)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("inverse kinematics fails at t = 0.000000 s"),
        "{e}"
    );
}

/// Two hands, two circles, one stacked solve per node: each tool point lies on its own circle with its own
/// velocity, and a solve for the left hand alone leaves the right arm where the seed put it.
#[test]
fn dual_panda_hands_follow_their_own_circles() {
    let model = bundled_model("dual_panda");
    let left = CircleSpec {
        center: [0.4634815, 0.65279331, 0.4],
        radius: 0.1,
        frequency_hz: 0.5,
        phase: 0.0,
        axes: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    };
    let right = CircleSpec {
        center: [0.4634815, -0.65279331, 0.4],
        axes: [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        ..left.clone()
    };
    let arm = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8];
    let seed = VecN::<14>::from_iterator(arm.iter().chain(&arm).copied());
    let tasks = [
        ("left_panda_hand_tcp", left.clone()),
        ("right_panda_hand_tcp", right.clone()),
    ];
    let table = circles_ik_table(&model, &tasks, 2.0, 1e-3, &seed).unwrap();
    let mut data = Data::new(&model);
    let mut moved = [0.0f64; 2];
    for k in 0..=200 {
        let t = k as f64 * 0.01;
        let s = table.sample(t);
        forward_kinematics(&model, &mut data, s.q.as_slice()).unwrap();
        for (h, (frame, spec)) in tasks.iter().enumerate() {
            let u = Vector3::from(spec.axes[0]);
            let w = Vector3::from(spec.axes[1]);
            let (want, dwant, _) = spec.sample(t, &u, &w);
            let p = frame_pose(&model, &data, frame).unwrap().pos;
            assert!(
                (p - want).norm() < POS_TOL,
                "{frame} at t = {t}: {:e} m",
                (p - want).norm()
            );
            let j = frame_jacobian(&model, &mut data, frame).unwrap();
            let v: Vector3<f64> =
                Vector3::from_fn(|r, _| (0..14).map(|c| j[r * 14 + c] * s.v[c]).sum());
            assert!(
                (v - dwant).norm() < VEL_TOL,
                "{frame} at t = {t}: {:e} m/s",
                (v - dwant).norm()
            );
            // Each arm moves (the hands are far from their seeds' positions half a turn in).
            let arm_q = &s.q.as_slice()[7 * h..7 * h + 7];
            moved[h] = moved[h].max(
                (0..7)
                    .map(|i| (arm_q[i] - arm[i]).abs())
                    .fold(0.0, f64::max),
            );
        }
    }
    assert!(moved[0] > 0.05 && moved[1] > 0.05, "{moved:?}");
    // The left hand alone: the right arm's columns of the stacked Jacobian are zero, so it stays at the seed.
    let only_left = circles_ik_table(&model, &tasks[..1], 2.0, 1e-3, &seed).unwrap();
    for k in 0..=20 {
        let s = only_left.sample(k as f64 * 0.1);
        for (i, seed_i) in arm.iter().enumerate() {
            assert!(
                (s.q[7 + i] - seed_i).abs() < STILL_TOL,
                "right joint {i} moved"
            );
        }
    }
}
