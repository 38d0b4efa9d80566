//! Forward kinematics: `parent_from_body` and `world_from_body` of every body at `q`, and frame poses.
//!
//! Reads `Model`; writes `data.parent_from_body`, `data.world_from_body`.

use super::check_len;
use crate::model::spatial::Transform;
use crate::model::{joint_transform, Data, Model};
use crate::DynamicsError;

/// Updates the body transforms for `q` (nv).
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DynamicsError> {
    check_len("q", q.len(), model.nv())?;
    for (i, j) in model.joints.iter().enumerate() {
        let x = j.origin.then(&joint_transform(j, q[i]));
        data.parent_from_body[i] = x;
        data.world_from_body[i] = match j.parent {
            Some(p) => data.world_from_body[p].then(&x),
            None => x,
        };
    }
    Ok(())
}

/// World pose of the frame `name` after [`forward_kinematics`]; `None` when there is no such frame.
pub fn frame_pose(model: &Model, data: &Data, name: &str) -> Option<Transform> {
    let f = model.frame(name)?;
    Some(match f.body {
        Some(b) => data.world_from_body[b].then(&f.offset),
        None => f.offset,
    })
}
