//! Forward kinematics: `parent_from_body` and `world_from_body` of every body at `q`, and frame poses.
//!
//! Reads `Model`; writes `data.parent_from_body`, `data.world_from_body`.

use super::{check_len, on_bodies};
use crate::model::spatial::Transform;
use crate::model::{parent_from_body_sc, sin_cos_all, Data, Model};
use crate::DynamicsError;

/// Updates the body transforms for `q` (nv).
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
///
/// A model with mimic joints places each body at `q_b = G q + o`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DynamicsError> {
    check_len("q", q.len(), model.nv())?;
    on_bodies(model, data, q, [], |data, q, []| {
        kinematics_bodies(model, data, q)
    });
    Ok(())
}

/// Forward kinematics of the bodies (`q`: nbodies, unchecked).
fn kinematics_bodies(model: &Model, data: &mut Data, q: &[f64]) {
    sin_cos_all(&q[..model.nbodies()], &mut data.sin_cos);
    for (i, j) in model.joints.iter().enumerate() {
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        data.parent_from_body[i] = x;
        data.world_from_body[i] = match j.parent {
            Some(p) => data.world_from_body[p].then(&x),
            None => x,
        };
    }
}

/// World pose of the frame `name` after [`forward_kinematics`]; `None` when there is no such frame.
pub fn frame_pose(model: &Model, data: &Data, name: &str) -> Option<Transform> {
    let f = model.frame(name)?;
    Some(match f.body {
        Some(b) => data.world_from_body[b].then(&f.offset),
        None => f.offset,
    })
}

/// World-frame classical acceleration of the origin of frame `name` for joint accelerations `a` and no gravity:
/// with `a = 0` this is the velocity-product term `Jdot v` of `xdd = J a + Jdot v` (linear part).
///
/// Forward pass: body spatial velocities `(w, v)` and accelerations `(alpha, a')`; the point at `r` in the body has
/// classical acceleration `a' + alpha x r + w x (v + w x r)`. Writes `data.parent_from_body`, `data.world_from_body`,
/// `data.vel`, `data.acc`.
///
/// # Errors
/// [`DynamicsError::Dimension`] for wrong lengths, [`DynamicsError::UnknownFrame`] for an unknown frame.
pub fn frame_classical_acceleration(
    model: &Model,
    data: &mut Data,
    name: &str,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<nalgebra::Vector3<f64>, DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    check_len("a", a.len(), n)?;
    let frame = model.frame_or_err(name)?;
    on_bodies(model, data, q, [v, a], |data, q, [v, a]| {
        kinematics_bodies(model, data, q);
        classical_rates(model, data, v, a)
    });
    let Some(b) = frame.body else {
        return Ok(nalgebra::Vector3::zeros());
    };
    let r = frame.offset.pos;
    let (w, vl) = data.vel[b];
    let (alpha, ap) = data.acc[b];
    let acc_body = ap + alpha.cross(&r) + w.cross(&(vl + w.cross(&r)));
    Ok(data.world_from_body[b].rot * acc_body)
}

/// The forward pass of [`frame_classical_acceleration`] on the bodies (`v`, `a`: nbodies, unchecked), after
/// [`kinematics_bodies`]: `data.vel`, `data.acc`.
fn classical_rates(model: &Model, data: &mut Data, v: &[f64], a: &[f64]) {
    let zero = nalgebra::Vector3::zeros();
    for i in 0..model.nbodies() {
        let j = &model.joints[i];
        let x = data.parent_from_body[i];
        let (pv, pa) = match j.parent {
            Some(p) => (data.vel[p], data.acc[p]),
            None => ((zero, zero), (zero, zero)),
        };
        let (sw, sv) = crate::model::motion_subspace(j);
        let (w0, v0) = x.motion_to_child(&pv.0, &pv.1);
        let (w, vl) = (w0 + sw * v[i], v0 + sv * v[i]);
        let (aw0, av0) = x.motion_to_child(&pa.0, &pa.1);
        let (cw, cv) = (sw * v[i], sv * v[i]);
        data.vel[i] = (w, vl);
        data.acc[i] = (
            aw0 + sw * a[i] + w.cross(&cw),
            av0 + sv * a[i] + w.cross(&cv) + vl.cross(&cw),
        );
    }
}
