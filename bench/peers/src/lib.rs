//! Shared set-up of the peer benchmarks: the robots, their tip frames and the seeded random states, identical to the
//! states of `scripts/peers/pinocchio_timing.cpp` (same generator, same order), so that every engine is timed on
//! the same inputs.
#![warn(missing_docs)]

use armctl_dynamics::model::{urdf, Model};
use nalgebra::Vector3;

/// The robots of the comparison (files `assets/urdf/NAME.urdf`) and the frame their Jacobian benchmark uses.
pub const ROBOTS: [(&str, &str); 4] = [
    ("planar2", "tip"),
    ("ur5", "tool0"),
    ("panda", "panda_hand_tcp"),
    ("dual_panda", "right_panda_hand_tcp"),
];

/// Number of states each benchmark cycles through.
pub const STATES: usize = 64;

/// Path of the bundled URDF `name`.
pub fn urdf_path(name: &str) -> String {
    format!(
        "{}/../../assets/urdf/{name}.urdf",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// armctl's model of the bundled robot `name`, gravity `(0, 0, -9.81)`.
///
/// # Panics
/// When the bundled file is missing or invalid (a broken checkout).
pub fn model(name: &str) -> Model {
    let text = std::fs::read_to_string(urdf_path(name)).expect("bundled URDF");
    urdf::parse(&text, Vector3::new(0.0, 0.0, -9.81)).expect("bundled URDF parses")
}

/// `STATES` seeded states `[q, v, a]` of `n` joints ([`armctl_dynamics::sampling::benchmark_states`] from seed 7,
/// the sequence the Pinocchio timing program draws too).
pub fn states(n: usize) -> Vec<[Vec<f64>; 3]> {
    armctl_dynamics::sampling::benchmark_states(n, STATES, 7)
}
