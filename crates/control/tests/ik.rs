//! Numerical IK of a Cartesian circle on the redundant Panda: the tool point lies on the circle, and the tabulated
//! joint rates reproduce the circle's velocity through the Jacobian.

use armctl_control::reference::{circle_ik_table, CircleSpec};
use armctl_control::Reference;
use armctl_dynamics::algorithms::jacobian::frame_jacobian;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::model::{urdf, Data};
use armctl_dynamics::VecN;
use nalgebra::Vector3;

const POS_TOL: f64 = 1e-9;
const VEL_TOL: f64 = 1e-7;

#[test]
fn panda_tool_point_follows_the_circle() {
    let path = format!(
        "{}/../../assets/urdf/panda.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    let model = urdf::parse(
        &std::fs::read_to_string(path).unwrap(),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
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
