//! A counting global allocator proves that the algorithms allocate nothing after `Data::new`.

use armctl_dynamics::algorithms::aba::{aba, forward_dynamics_cholesky};
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::{frame_jacobian, frame_jacobian_at};
use armctl_dynamics::algorithms::kinematics::forward_kinematics;
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::{urdf, Data};
use nalgebra::Vector3;

#[global_allocator]
static GLOBAL: armctl_testkit::CountingAllocator = armctl_testkit::CountingAllocator;

#[test]
fn algorithms_do_not_allocate_after_data_new() {
    let path = format!(
        "{}/../../assets/urdf/panda.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    let model = urdf::parse(
        &std::fs::read_to_string(path).unwrap(),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    let mut data = Data::new(&model);
    let q = [0.1, -0.4, 0.3, -2.0, 0.2, 1.5, 0.7];
    let v = [0.5, -0.2, 0.1, 0.3, -0.4, 0.2, 0.1];
    let before = armctl_testkit::allocations();
    for _ in 0..10 {
        rnea(&model, &mut data, &q, &v, &v).unwrap();
        gravity(&model, &mut data, &q).unwrap();
        nonlinear_effects(&model, &mut data, &q, &v).unwrap();
        crba(&model, &mut data, &q).unwrap();
        aba(&model, &mut data, &q, &v, &v).unwrap();
        forward_dynamics_cholesky(&model, &mut data, &q, &v, &v).unwrap();
        coriolis_matrix(&model, &mut data, &q, &v).unwrap();
        mass_matrix_dot(&model, &mut data, &q, &v).unwrap();
        forward_kinematics(&model, &mut data, &q).unwrap();
        frame_jacobian(&model, &mut data, "panda_hand_tcp").unwrap();
        frame_jacobian_at(&model, &mut data, &q, "panda_hand_tcp").unwrap();
    }
    let after = armctl_testkit::allocations();
    assert_eq!(after - before, 0, "{} allocations", after - before);
}
