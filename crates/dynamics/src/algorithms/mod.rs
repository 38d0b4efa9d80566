//! Algorithms on a [`crate::model::Model`], one file each, writing into a [`crate::model::Data`].

pub mod aba;
pub mod coriolis;
pub mod crba;
pub mod ik;
pub mod jacobian;
pub mod kinematics;
pub mod rnea;
mod world;

use crate::DynamicsError;

/// Checks that a joint-space vector has the model's length.
pub(crate) fn check_len(name: &str, got: usize, expected: usize) -> Result<(), DynamicsError> {
    if got == expected {
        Ok(())
    } else {
        Err(DynamicsError::Dimension {
            name: name.to_string(),
            expected,
            got,
        })
    }
}
