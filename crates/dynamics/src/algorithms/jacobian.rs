//! Frame Jacobian with world-aligned axes at the frame origin (Pinocchio's `LOCAL_WORLD_ALIGNED`), 6 x nv:
//! rows 0-2 the linear velocity of the frame origin, rows 3-5 the angular velocity, both in world axes.
//!
//! For an ancestor joint `i` of the frame's body with world axis `a` and origin `p_i`: revolute columns are
//! `(a x (p - p_i), a)`, prismatic columns `(a, 0)`; other columns are zero.
//! [`frame_jacobian`] reads `Model` and `data.world_from_body` (call [`super::kinematics::forward_kinematics`]
//! first); [`frame_jacobian_at`] takes `q` and computes the poses of the frame's support itself. Both write
//! `data.jacobian` (row-major 6 x nv).

use super::{check_len, on_bodies};
use crate::model::{parent_from_body_sc, Data, JointType, Model};
use crate::DynamicsError;

/// The Jacobian of the frame `name` into `data.jacobian` (6 x nv); for a model with mimic joints, `J_b G` (the
/// bodies' Jacobian times the mimic map) into `data.mimic.jacobian`.
///
/// # Errors
/// [`DynamicsError::UnknownFrame`] when there is no such frame.
pub fn frame_jacobian<'d>(
    model: &Model,
    data: &'d mut Data,
    name: &str,
) -> Result<&'d [f64], DynamicsError> {
    let frame = model.frame_or_err(name)?;
    jacobian_bodies(model, data, frame);
    if !model.has_mimic() {
        return Ok(&data.jacobian);
    }
    model.project_columns(&data.jacobian, 6, &mut data.mimic.jacobian);
    Ok(&data.mimic.jacobian)
}

/// The Jacobian of the frame `name` at `q` (nv) in one call: forward kinematics of the frame's support only (the
/// bodies between it and the base, as Pinocchio's `computeFrameJacobian` does), then [`frame_jacobian`]. Afterwards
/// `data.world_from_body` and `data.parent_from_body` hold `q`'s poses for the support bodies only.
///
/// # Errors
/// [`DynamicsError::Dimension`] for a `q` of the wrong length; [`DynamicsError::UnknownFrame`] for an unknown frame.
pub fn frame_jacobian_at<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    name: &str,
) -> Result<&'d [f64], DynamicsError> {
    check_len("q", q.len(), model.nv())?;
    let frame = model.frame_or_err(name)?;
    if let Some(body) = frame.body {
        on_bodies(model, data, q, [], |data, q, []| {
            support_kinematics(model, data, q, body)
        });
    }
    jacobian_bodies(model, data, frame);
    if !model.has_mimic() {
        return Ok(&data.jacobian);
    }
    model.project_columns(&data.jacobian, 6, &mut data.mimic.jacobian);
    Ok(&data.mimic.jacobian)
}

/// Poses of the ancestors of `body` (itself included) at body positions `q`: body `i` is an ancestor exactly when
/// `i <= body < subtree_end[i]` (bodies are numbered depth-first, parents first).
fn support_kinematics(model: &Model, data: &mut Data, q: &[f64], body: usize) {
    let end = &model.topology().subtree_end;
    // Sines and cosines of the support's joints two at a time (`sin_cos2`: fewer instructions than one by one).
    let mut pending = None;
    for i in (0..=body).filter(|&i| body < end[i]) {
        match pending.take() {
            None => pending = Some(i),
            Some(a) => {
                [data.sin_cos[a], data.sin_cos[i]] = crate::trig::sin_cos2([q[a], q[i]]);
            }
        }
    }
    if let Some(a) = pending {
        data.sin_cos[a] = crate::trig::sin_cos(q[a]);
    }
    for i in 0..=body {
        if body >= end[i] {
            continue;
        }
        let j = &model.joints[i];
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        data.parent_from_body[i] = x;
        data.world_from_body[i] = match j.parent {
            Some(p) => data.world_from_body[p].then(&x),
            None => x,
        };
    }
}

/// The bodies' Jacobian (6 x nbodies) of `frame` into `data.jacobian`.
fn jacobian_bodies(model: &Model, data: &mut Data, frame: &crate::model::Frame) {
    let n = model.nbodies();
    data.jacobian.fill(0.0);
    let Some(body) = frame.body else {
        return;
    };
    let p = data.world_from_body[body].then(&frame.offset).pos;
    let mut k = Some(body);
    while let Some(i) = k {
        let j = &model.joints[i];
        let x = &data.world_from_body[i];
        let a = x.rot * j.axis;
        let (lin, ang) = match j.kind {
            JointType::Revolute => (a.cross(&(p - x.pos)), a),
            JointType::Prismatic => (a, nalgebra::Vector3::zeros()),
        };
        for r in 0..3 {
            data.jacobian[r * n + i] = lin[r];
            data.jacobian[(r + 3) * n + i] = ang[r];
        }
        k = j.parent;
    }
}
