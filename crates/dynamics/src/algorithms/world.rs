//! The world-frame forward pass of the Coriolis matrix.
//!
//! Every quantity here is expressed in world (base) coordinates about the world origin: body poses, joint motion
//! subspaces `S_i` (Plücker coordinates: `(axis, p x axis)` for a revolute joint through `p`, `(0, axis)` for a
//! prismatic one) and body inertias. In these coordinates `M = sum_k J_k^T I_k J_k` with `J_k` the columns `S_j` of
//! the joints that carry body `k`, and dot products `S_j . F` need no transform along the chain.
//! With a velocity, it also gives the body twists `V_i = V_p + S_i v_i`, `dS_i/dt = V_i x S_i`, the momenta
//! `I_i V_i` and the inertia rates `dI_i/dt` that the Coriolis matrix needs.

use crate::model::spatial::Inertia;
use crate::model::{parent_from_body_sc, sin_cos_all, Data, JointType, Model};
use nalgebra::Vector3;

/// Poses (`data.parent_from_body`, `data.world_from_body`), world motion subspaces (`data.subspace`) and world
/// inertias (`data.composite`, to be accumulated by the caller) at `q`.
pub(crate) fn world_inertias(model: &Model, data: &mut Data, q: &[f64]) {
    sin_cos_all(&q[..model.nbodies()], &mut data.sin_cos);
    for (i, j) in model.joints.iter().enumerate() {
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        let w = match j.parent {
            Some(p) => data.world_from_body[p].then(&x),
            None => x,
        };
        let axis = w.rot * j.axis;
        data.subspace[i] = match j.kind {
            JointType::Revolute => (axis, w.pos.cross(&axis)),
            JointType::Prismatic => (Vector3::zeros(), axis),
        };
        data.composite[i] = model.inertias[i].to_parent(&w);
        data.parent_from_body[i] = x;
        data.world_from_body[i] = w;
    }
}

/// [`world_inertias`] and, for the joint velocities `v`, the world twists (`data.vel`), `dS_i/dt = V_i x S_i`
/// (`data.acc`), the momenta `I_i V_i` (`data.force`) and the inertia rates `dI_i/dt` (`data.composite_rate`).
///
/// For a world inertia `(m, h, I)` about the origin moving with `V = (w, u)`: `dh/dt = w x h + m u` and
/// `dI/dt = [w x, I] + 2 (u . h) 1 - h u^T - u h^T`, an inertia with zero mass rate.
pub(crate) fn world_velocities(model: &Model, data: &mut Data, q: &[f64], v: &[f64]) {
    world_inertias(model, data, q);
    for (i, j) in model.joints.iter().enumerate() {
        let (sw, sv) = data.subspace[i];
        let (pw, pu) = match j.parent {
            Some(p) => data.vel[p],
            None => (Vector3::zeros(), Vector3::zeros()),
        };
        let (w, u) = (pw + sw * v[i], pu + sv * v[i]);
        data.vel[i] = (w, u);
        data.acc[i] = (w.cross(&sw), w.cross(&sv) + u.cross(&sw));
        let inertia = &data.composite[i];
        data.force[i] = inertia.apply(&w, &u);
        let (h, rot) = (inertia.h, inertia.i);
        let wi = w.cross_matrix() * rot;
        let uh = h * u.transpose();
        data.composite_rate[i] = Inertia {
            m: 0.0,
            h: w.cross(&h) + u * inertia.m,
            i: wi + wi.transpose() - uh - uh.transpose()
                + nalgebra::Matrix3::identity() * (2.0 * u.dot(&h)),
        };
    }
}

/// The pairing `S . F = s_w . n + s_v . f` of a motion and a force vector.
#[inline]
pub(crate) fn pair(s: &(Vector3<f64>, Vector3<f64>), f: &(Vector3<f64>, Vector3<f64>)) -> f64 {
    s.0.dot(&f.0) + s.1.dot(&f.1)
}
