//! Articulated-body algorithm: forward dynamics `a = M(q)^-1 (tau - C(q, v) v - G(q))`, O(n); and the same by a
//! Cholesky factorisation of the CRBA inertia, O(n^3), as an independent check.
//!
//! Pass 1 (base to tip): velocities, velocity-product accelerations `c_i = v_i x S_i qd_i`, bias forces
//! `p_i = v_i x* I_i v_i`. Pass 2 (tip to base): articulated inertias `IA_i` and bias forces `pA_i`, projected
//! through each joint and added to the parent. Pass 3 (base to tip): accelerations, gravity as base acceleration.
//! Reads `Model`; writes `data.parent_from_body`, `data.vel`, `data.acc`, `data.tau` (the result), and the 6 x 6
//! workspaces `data.articulated`, `data.bias`, `data.u`.
//! Cross-checked against RNEA (round trip) and Pinocchio's `aba` vectors.

use super::check_len;
use super::crba::crba;
use super::rnea::nonlinear_effects;
use crate::model::spatial::Transform;
use crate::model::{motion_subspace, parent_from_body_sc, sin_cos_all, Data, Model};
use crate::DynamicsError;
use nalgebra::{Matrix6, Vector3, Vector6};

/// The 6 x 6 motion transform parent -> child, `[[E, 0], [-E [r]x, E]]` with `E = rot^T`, `r = pos`.
fn motion_matrix(x: &Transform) -> Matrix6<f64> {
    let e = x.rot.transpose();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&e);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&e);
    m.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(-e * x.pos.cross_matrix()));
    m
}

fn six(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a[0], a[1], a[2], b[0], b[1], b[2])
}

/// Forward dynamics by the articulated-body algorithm; the result (nv) is `data.tau`'s storage reused as output.
/// A model with mimic joints (a closed kinematic coupling that the recursion does not handle) is solved by
/// [`forward_dynamics_cholesky`] on `G^T M G` instead, the result then in `data.mimic.tau`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when a vector has the wrong length; [`DynamicsError::InvalidParameter`] naming the
/// joint when an articulated inertia along a joint axis is not positive (M singular); with mimic joints, as
/// [`forward_dynamics_cholesky`].
pub fn aba<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    check_len("tau", tau.len(), n)?;
    if model.has_mimic() {
        return forward_dynamics_cholesky(model, data, q, v, tau);
    }
    sin_cos_all(q, &mut data.sin_cos);
    for i in 0..n {
        let j = &model.joints[i];
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        data.parent_from_body[i] = x;
        let pv = j
            .parent
            .map_or((Vector3::zeros(), Vector3::zeros()), |p| data.vel[p]);
        let (sw, sv) = motion_subspace(j);
        let (w0, v0) = x.motion_to_child(&pv.0, &pv.1);
        let (w, vl) = (w0 + sw * v[i], v0 + sv * v[i]);
        data.vel[i] = (w, vl);
        let (cw, cv) = (sw * v[i], sv * v[i]);
        data.acc[i] = (w.cross(&cw), w.cross(&cv) + vl.cross(&cw)); // c_i
        let inertia = &model.inertias[i];
        let (hn, hf) = inertia.apply(&w, &vl);
        data.bias[i] = six(&(w.cross(&hn) + vl.cross(&hf)), &w.cross(&hf));
        let mut ia = Matrix6::zeros();
        ia.fixed_view_mut::<3, 3>(0, 0).copy_from(&inertia.i);
        let hx = inertia.h.cross_matrix();
        ia.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        ia.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-hx));
        ia.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(nalgebra::Matrix3::identity() * inertia.m));
        data.articulated[i] = ia;
    }
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (sw, sv) = motion_subspace(j);
        let s = six(&sw, &sv);
        let u = data.articulated[i] * s;
        let d = s.dot(&u);
        if !(d > 0.0) {
            return Err(DynamicsError::InvalidParameter {
                name: format!("articulated inertia of joint `{}`", j.name),
                value: d,
                reason: "is not positive: the joint moves no mass or inertia, M(q) is singular and forward dynamics is undefined".into(),
            });
        }
        let ui = tau[i] - s.dot(&data.bias[i]);
        data.u[i] = (u, d, ui);
        if let Some(p) = j.parent {
            let ia = data.articulated[i] - u * u.transpose() / d;
            let c = six(&data.acc[i].0, &data.acc[i].1);
            let pa = data.bias[i] + ia * c + u * (ui / d);
            let xm = motion_matrix(&data.parent_from_body[i]);
            data.articulated[p] += xm.transpose() * ia * xm;
            data.bias[p] += xm.transpose() * pa;
        }
    }
    let base = six(&Vector3::zeros(), &(-model.gravity));
    for i in 0..n {
        let j = &model.joints[i];
        let xm = motion_matrix(&data.parent_from_body[i]);
        let ap = match j.parent {
            Some(p) => six(&data.acc[p].0, &data.acc[p].1),
            None => base,
        };
        let c = six(&data.acc[i].0, &data.acc[i].1);
        let a_pre = xm * ap + c;
        let (u, d, ui) = data.u[i];
        let qdd = (ui - u.dot(&a_pre)) / d;
        let (sw, sv) = motion_subspace(j);
        let a = a_pre + six(&sw, &sv) * qdd;
        data.acc[i] = (
            Vector3::new(a[0], a[1], a[2]),
            Vector3::new(a[3], a[4], a[5]),
        );
        data.tau[i] = qdd;
    }
    Ok(&data.tau)
}

/// Forward dynamics by Cholesky: `M(q)` from CRBA, `nle` from RNEA, then `M a = tau - nle` solved in place in
/// `data.mass` (overwritten by its factor). The result is `data.tau`; for a model with mimic joints, the reduced
/// `G^T M G` and `G^T nle` are factored and solved in `data.mimic.mat` and `data.mimic.tau`.
///
/// # Errors
/// [`DynamicsError::Dimension`] for wrong lengths; [`DynamicsError::InvalidParameter`] if `M(q)` is not positive
/// definite (an invalid model).
pub fn forward_dynamics_cholesky<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("tau", tau.len(), n)?;
    nonlinear_effects(model, data, q, v)?;
    let rhs = if model.has_mimic() {
        &mut data.mimic.tau
    } else {
        &mut data.tau
    };
    for k in 0..n {
        rhs[k] = tau[k] - rhs[k];
    }
    // crba writes composite, scratch and mass (and with mimic joints mimic.q and mimic.mat) only; the right-hand
    // side survives.
    crba(model, data, q)?;
    let (m, b) = if model.has_mimic() {
        (&mut data.mimic.mat, &mut data.mimic.tau)
    } else {
        (&mut data.mass, &mut data.tau)
    };
    cholesky_solve(&mut m[..n * n], &mut b[..n], n)?;
    Ok(b)
}

/// Solves `M x = b` for a symmetric positive definite row-major `m` (n x n, overwritten by its lower Cholesky
/// factor) and `b` (n, overwritten by `x`).
///
/// # Errors
/// [`DynamicsError::InvalidParameter`] when a pivot is not positive (or NaN).
fn cholesky_solve(m: &mut [f64], b: &mut [f64], n: usize) -> Result<(), DynamicsError> {
    for c in 0..n {
        let mut d = m[c * n + c];
        for k in 0..c {
            d -= m[c * n + k] * m[c * n + k];
        }
        if !(d > 0.0) {
            return Err(DynamicsError::InvalidParameter {
                name: "M(q)".into(),
                value: d,
                reason: "the joint-space inertia is not positive definite".into(),
            });
        }
        let d = d.sqrt();
        m[c * n + c] = d;
        for r in c + 1..n {
            let mut s = m[r * n + c];
            for k in 0..c {
                s -= m[r * n + k] * m[c * n + k];
            }
            m[r * n + c] = s / d;
        }
    }
    for r in 0..n {
        let mut s = b[r];
        for k in 0..r {
            s -= m[r * n + k] * b[k];
        }
        b[r] = s / m[r * n + r];
    }
    for r in (0..n).rev() {
        let mut s = b[r];
        for k in r + 1..n {
            s -= m[k * n + r] * b[k];
        }
        b[r] = s / m[r * n + r];
    }
    Ok(())
}
