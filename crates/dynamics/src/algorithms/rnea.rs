//! Recursive Newton-Euler algorithm: inverse dynamics `tau = M(q) a + C(q, v) v + G(q)`, O(n).
//!
//! Forward pass (base to tip): body velocities and accelerations in body coordinates, gravity entering as the
//! base acceleration `-g`. Backward pass (tip to base): body forces, projected onto the joint axes into `data.tau`.
//! Reads `Model`; writes `data.parent_from_body`, `data.vel`, `data.acc`, `data.force`, `data.tau`.
//! Cross-checked against the closed-form 2-link arm and Pinocchio's reference vectors.

use super::check_len;
use crate::model::{joint_transform, motion_subspace, Data, Model};
use crate::DynamicsError;
use nalgebra::Vector3;

/// `tau = M(q) a + C(q, v) v + G(q)` for `q`, `v`, `a` (nv each); the result is `data.tau`.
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
    let base_acc = (Vector3::zeros(), -model.gravity);
    for i in 0..n {
        let j = &model.joints[i];
        let x = j.origin.then(&joint_transform(j, q[i]));
        data.parent_from_body[i] = x;
        let (pv, pa) = match j.parent {
            Some(p) => (data.vel[p], data.acc[p]),
            None => ((Vector3::zeros(), Vector3::zeros()), base_acc),
        };
        let (sw, sv) = motion_subspace(j);
        let (w0, v0) = x.motion_to_child(&pv.0, &pv.1);
        let (w, vl) = (w0 + sw * v[i], v0 + sv * v[i]);
        let (aw0, av0) = x.motion_to_child(&pa.0, &pa.1);
        // a_i = X a_p + S qdd + v_i x (S qd)
        let (cw, cv) = (sw * v[i], sv * v[i]);
        let aw = aw0 + sw * a[i] + w.cross(&cw);
        let av = av0 + sv * a[i] + w.cross(&cv) + vl.cross(&cw);
        data.vel[i] = (w, vl);
        data.acc[i] = (aw, av);
        let inertia = &model.inertias[i];
        let (hn, hf) = inertia.apply(&w, &vl);
        let (fn_, ff) = inertia.apply(&aw, &av);
        // f_i = I a_i + v_i x* (I v_i)
        data.force[i] = (fn_ + w.cross(&hn) + vl.cross(&hf), ff + w.cross(&hf));
    }
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (sw, sv) = motion_subspace(j);
        let (fnn, ff) = data.force[i];
        data.tau[i] = sw.dot(&fnn) + sv.dot(&ff);
        if let Some(p) = j.parent {
            let (pn, pf) = data.parent_from_body[i].force_to_parent(&fnn, &ff);
            data.force[p].0 += pn;
            data.force[p].1 += pf;
        }
    }
    Ok(&data.tau)
}

/// `rnea(q, v, 0)`, or `rnea(q, 0, 0)` without `v`, with the zero vectors taken from `data.scratch` (moved out for
/// the call and put back, so nothing allocates whatever nv is).
fn rnea_zero_acceleration<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: Option<&[f64]>,
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    let mut scratch = std::mem::take(&mut data.scratch);
    let zeros = &mut scratch[..n];
    zeros.fill(0.0);
    let result = rnea(model, data, q, v.unwrap_or(zeros), zeros).map(|_| ());
    data.scratch = scratch;
    result?;
    Ok(&data.tau)
}

/// Generalized gravity `G(q) = rnea(q, 0, 0)` into `data.tau`.
///
/// # Errors
/// As [`rnea`].
pub fn gravity<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    rnea_zero_acceleration(model, data, q, None)
}

/// Nonlinear effects `C(q, v) v + G(q) = rnea(q, v, 0)` into `data.tau`.
///
/// # Errors
/// As [`rnea`].
pub fn nonlinear_effects<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    rnea_zero_acceleration(model, data, q, Some(v))
}
