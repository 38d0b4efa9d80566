//! Articulated-body algorithm: forward dynamics `a = M(q)^-1 (tau - C(q, v) v - G(q))`, O(n); and the same by a
//! Cholesky factorisation of the CRBA inertia, O(n^3), as an independent check.
//!
//! Pass 1 (base to tip): velocities, velocity-product accelerations `c_i = v_i x S_i qd_i`, bias forces
//! `p_i = v_i x* I_i v_i`. Pass 2 (tip to base): articulated inertias `IA_i` and bias forces `pA_i`, projected
//! through each joint and added to the parent. Pass 3 (base to tip): accelerations, gravity as base acceleration.
//! Reads `Model`; writes `data.parent_from_body`, `data.vel`, `data.acc`, `data.tau` (the result), and the
//! workspaces `data.articulated` (6 x 6 inertias as 3 x 3 blocks, [`Articulated`]), `data.bias`, `data.u`. A joint
//! about a coordinate axis takes `U` as a column of blocks and `D` as a diagonal entry, with no products by `S`.
//! Cross-checked against RNEA (round trip) and Pinocchio's `aba` vectors.

use super::check_len;
use super::crba::crba;
use super::rnea::nonlinear_effects;
use crate::model::factored::MotionKind;
use crate::model::spatial::{Articulated, Pair};
use crate::model::{
    joint_velocity, motion_subspace, parent_from_body_sc, project_at, sin_cos_all, subspace_times,
    Data, Model,
};
use crate::DynamicsError;
use nalgebra::Vector3;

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
    let zero = (Vector3::zeros(), Vector3::zeros());
    // As in RNEA, what goes from one body to the next one in its chain stays in registers (read back from `data`
    // right after being written, it stalls on store forwarding).
    let mut last = zero;
    for i in 0..n {
        let j = &model.joints[i];
        let x = parent_from_body_sc(j, q[i], || data.sin_cos[i]);
        data.parent_from_body[i] = x;
        let pv = match j.parent {
            Some(p) if p + 1 == i => last,
            Some(p) => data.vel[p],
            None => zero,
        };
        let (w0, v0) = x.motion_to_child(&pv.0, &pv.1);
        // v_i = X v_p + S qd, c_i = v_i x (S qd).
        let ((w, vl), c) = joint_velocity(model, i, &w0, &v0, v[i]);
        data.vel[i] = (w, vl);
        last = (w, vl);
        data.acc[i] = c;
        let inertia = &model.inertias[i];
        let (hn, hf) = inertia.apply(&w, &vl);
        data.bias[i] = (w.cross(&hn) + vl.cross(&hf), w.cross(&hf));
        data.articulated[i] = Articulated::of(inertia);
    }
    // Tip to base: U = IA S, D = S^T U, u = tau - S^T pA; the parent gets X^T (IA - U U^T / D) X and
    // X^T (pA + Ia c + U u / D).
    let mut sent: Option<(Articulated, Pair)> = None;
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (ia, pa) = match sent.take() {
            Some((ia, pa)) => (
                data.articulated[i].add(&ia),
                (data.bias[i].0 + pa.0, data.bias[i].1 + pa.1),
            ),
            None => (data.articulated[i], data.bias[i]),
        };
        (data.articulated[i], data.bias[i]) = (ia, pa);
        let ui = tau[i] - project_at(model, i, &pa.0, &pa.1);
        let (u, d) = match model.topology().structure[i].motion {
            // S = sign (e_k, 0): U = sign (a e_k, b^T e_k), D = a_kk.
            MotionKind::RevoluteAxis { k, sign } => {
                let un = ia.a.column(k) * sign;
                let uf = ia.b.row(k).transpose() * sign;
                ((un, uf), ia.a[(k, k)])
            }
            _ => {
                let (sw, sv) = motion_subspace(j);
                let u = ia.apply(&sw, &sv);
                (u, sw.dot(&u.0) + sv.dot(&u.1))
            }
        };
        if !(d > 0.0) {
            return Err(DynamicsError::InvalidParameter {
                name: format!("articulated inertia of joint `{}`", j.name),
                value: d,
                reason: "is not positive: the joint moves no mass or inertia, M(q) is singular and forward dynamics is undefined".into(),
            });
        }
        data.u[i] = (u, d, ui);
        if let Some(p) = j.parent {
            let reduced = ia.minus_outer(&u.0, &u.1, d);
            let c = data.acc[i];
            let (rn, rf) = reduced.apply(&c.0, &c.1);
            let s = ui / d;
            let (fn_, ff) = (pa.0 + rn + u.0 * s, pa.1 + rf + u.1 * s);
            let x = &data.parent_from_body[i];
            let moved = (reduced.to_parent(x), x.force_to_parent(&fn_, &ff));
            if p + 1 == i {
                sent = Some(moved);
            } else {
                data.articulated[p] = data.articulated[p].add(&moved.0);
                data.bias[p].0 += moved.1 .0;
                data.bias[p].1 += moved.1 .1;
            }
        }
    }
    // Base to tip: a' = X a_p + c, qdd = (u - U . a') / D, a = a' + S qdd.
    let base = (Vector3::zeros(), -model.gravity);
    let mut last = base;
    for i in 0..n {
        let j = &model.joints[i];
        let ap = match j.parent {
            Some(p) if p + 1 == i => last,
            Some(p) => data.acc[p],
            None => base,
        };
        let (aw0, av0) = data.parent_from_body[i].motion_to_child(&ap.0, &ap.1);
        let c = data.acc[i];
        let (aw, av) = (aw0 + c.0, av0 + c.1);
        let ((un, uf), d, ui) = data.u[i];
        let qdd = (ui - un.dot(&aw) - uf.dot(&av)) / d;
        let sa = subspace_times(model, i, qdd);
        let a = (aw + sa.0, av + sa.1);
        data.acc[i] = a;
        last = a;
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
