//! Recursive Newton-Euler algorithm: inverse dynamics `tau = M(q) a + C(q, v) v + G(q)`, O(n).
//!
//! Forward pass (base to tip): body velocities and accelerations in body coordinates, gravity entering as the
//! base acceleration `-g`. Backward pass (tip to base): body forces, projected onto the joint axes into `data.tau`.
//! Reads `Model`; writes `data.parent_from_body`, `data.vel`, `data.acc`, `data.force`, `data.tau`.
//! Cross-checked against the closed-form 2-link arm and Pinocchio's reference vectors.

use super::{check_len, on_bodies, projected_forces};
use crate::model::{
    joint_velocity, parent_from_body_sc, project_at, sin_cos_all, subspace_times, Data, Model,
};
use crate::DynamicsError;
use nalgebra::Vector3;

/// `tau = M(q) a + C(q, v) v + G(q)` for `q`, `v`, `a` (nv each); the result is `data.tau` (or, for a model with
/// mimic joints, `G^T tau_b` of the bodies' torques at `q_b = G q + o`, `G v`, `G a`, in `data.mimic.tau`).
///
/// # Errors
/// [`DynamicsError::Dimension`] when a vector has the wrong length.
pub fn rnea<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    check_len("a", a.len(), n)?;
    on_bodies(model, data, q, [v, a], |data, q, [v, a]| {
        rnea_bodies(model, data, q, v, a)
    });
    Ok(projected_forces(model, data))
}

/// RNEA on the bodies (`q`, `v`, `a`: nbodies each, unchecked) into `data.tau`.
pub(crate) fn rnea_bodies(model: &Model, data: &mut Data, q: &[f64], v: &[f64], a: &[f64]) {
    let n = model.nbodies();
    let base_acc = (Vector3::zeros(), -model.gravity);
    sin_cos_all(&q[..n], &mut data.sin_cos);
    // The previous body's motion, kept in registers: in a chain the parent is the body just done, and reading its
    // motion back from `data` right after writing it stalls on store forwarding.
    let zero = (Vector3::zeros(), Vector3::zeros());
    let mut last = (zero, zero);
    for i in 0..n {
        let j = &model.joints[i];
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        data.parent_from_body[i] = x;
        let (pv, pa) = match j.parent {
            Some(p) if p + 1 == i => last,
            Some(p) => (data.vel[p], data.acc[p]),
            None => (zero, base_acc),
        };
        let (w0, v0) = x.motion_to_child(&pv.0, &pv.1);
        let (aw0, av0) = x.motion_to_child(&pa.0, &pa.1);
        // v_i = X v_p + S qd, a_i = X a_p + S qdd + v_i x (S qd).
        let ((w, vl), c) = joint_velocity(model, i, &w0, &v0, v[i]);
        let sa = subspace_times(model, i, a[i]);
        let (aw, av) = (aw0 + sa.0 + c.0, av0 + sa.1 + c.1);
        data.vel[i] = (w, vl);
        data.acc[i] = (aw, av);
        last = ((w, vl), (aw, av));
        let inertia = &model.inertias[i];
        let (hn, hf) = inertia.apply(&w, &vl);
        let (fn_, ff) = inertia.apply(&aw, &av);
        // f_i = I a_i + v_i x* (I v_i)
        data.force[i] = (fn_ + w.cross(&hn) + vl.cross(&hf), ff + w.cross(&hf));
    }
    // The force the body just done sends to the next one when that is its parent (the first child of every body
    // comes right after it), kept in registers for the same reason; other children add theirs in `data`.
    let mut sent = zero;
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (fnn, ff) = data.force[i];
        let (fnn, ff) = (fnn + sent.0, ff + sent.1);
        data.force[i] = (fnn, ff);
        sent = zero;
        data.tau[i] = project_at(model, i, &fnn, &ff);
        if let Some(p) = j.parent {
            let moved = data.parent_from_body[i].force_to_parent(&fnn, &ff);
            if p + 1 == i {
                sent = moved;
            } else {
                data.force[p].0 += moved.0;
                data.force[p].1 += moved.1;
            }
        }
    }
}

/// Generalized gravity `G(q) = rnea(q, 0, 0)` into `data.tau`, by a pass that carries only what gravity needs.
///
/// With `v = a = 0` every body's spatial acceleration is the pure linear `gamma_i = R_i^T (-g)` (gravity expressed
/// in body `i`), so the force the subtree of body `i` transmits through its joint is `(H_i x gamma_i, m_i gamma_i)`
/// with the subtree's mass `m_i` and first moment `H_i` about the body origin: forward pass `gamma_i`, backward
/// pass `m_i, H_i` (`H_p += R_i H_i + p_i m_i`) and `G_i = S_i^T (H_i x gamma_i, m_i gamma_i)`.
/// Writes `data.parent_from_body`, `data.acc` (`gamma_i` as the linear part) and `data.composite` (`m_i`, `H_i`).
///
/// For a model with mimic joints, the result is `G^T G_b(G q + o)` in `data.mimic.tau`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn gravity<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    check_len("q", q.len(), model.nv())?;
    on_bodies(model, data, q, [], |data, q, []| {
        gravity_bodies(model, data, q)
    });
    Ok(projected_forces(model, data))
}

/// The gravity pass on the bodies (`q`: nbodies, unchecked) into `data.tau`.
fn gravity_bodies(model: &Model, data: &mut Data, q: &[f64]) {
    let n = model.nbodies();
    sin_cos_all(&q[..n], &mut data.sin_cos);
    // As in `rnea_bodies`: what goes from a body to the next one in its chain stays in registers.
    let mut last = Vector3::zeros();
    for i in 0..n {
        let j = &model.joints[i];
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        let up = match j.parent {
            Some(p) if p + 1 == i => last,
            Some(p) => data.acc[p].1,
            None => -model.gravity,
        };
        last = x.rot.tr_mul(&up);
        data.acc[i].1 = last;
        data.parent_from_body[i] = x;
        data.composite[i].m = model.inertias[i].m;
        data.composite[i].h = model.inertias[i].h;
    }
    let mut sent = (0.0, Vector3::zeros());
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (m, h) = (data.composite[i].m + sent.0, data.composite[i].h + sent.1);
        (data.composite[i].m, data.composite[i].h) = (m, h);
        sent = (0.0, Vector3::zeros());
        let up = data.acc[i].1;
        data.tau[i] = project_at(model, i, &h.cross(&up), &(up * m));
        if let Some(p) = j.parent {
            let x = &data.parent_from_body[i];
            let moved = (m, x.rot * h + x.pos * m);
            if p + 1 == i {
                sent = moved;
            } else {
                data.composite[p].m += moved.0;
                data.composite[p].h += moved.1;
            }
        }
    }
}

/// Nonlinear effects `C(q, v) v + G(q) = rnea(q, v, 0)` into `data.tau` (mimic joints: `data.mimic.tau`), with the
/// zero acceleration taken from `data.scratch` (moved out for the call and put back, so nothing allocates whatever
/// nv is).
///
/// # Errors
/// As [`rnea`].
pub fn nonlinear_effects<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    let mut scratch = std::mem::take(&mut data.scratch);
    let zeros = &mut scratch[..n];
    zeros.fill(0.0);
    let result = rnea(model, data, q, v, zeros).map(|_| ());
    data.scratch = scratch;
    result?;
    Ok(if model.has_mimic() {
        &data.mimic.tau
    } else {
        &data.tau
    })
}
