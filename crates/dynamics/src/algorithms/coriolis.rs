//! The Christoffel-consistent Coriolis matrix `C(q, v)` and `Mdot = C + C^T`, by the bilinear form of RNEA.
//!
//! `h(v) = rnea(q, v, 0) - rnea(q, 0, 0) = C(q, v) v` is a quadratic form in `v` whose symmetric bilinear form is
//! `Gamma(x, y) = C(q, x) y` with the Christoffel symbols `c_ijk` (symmetric in `i, j`). Column `j` of `C(q, v)` is
//! `Gamma(v, e_j)`, computed by one bilinear RNEA pass on the transforms of `q` (computed once): `nv` passes without
//! gravity or joint accelerations, O(n^2). This is the `C` that makes `Mdot - 2C` skew-symmetric.
//! Reads `Model`; writes `data.coriolis` (row-major nv x nv), `data.mass_dot`, and, through RNEA, the RNEA fields.

use super::check_len;
use crate::model::{Data, Model};
use crate::DynamicsError;

/// One pass of the symmetric bilinear form of RNEA's velocity terms, `Gamma(x, y)` with `Gamma(v, v) = C(q, v) v`,
/// on the transforms already in `data.parent_from_body`: velocities `V_x`, `V_y` propagate linearly, the
/// velocity-product acceleration is `(V_x x S y_i + V_y x S x_i) / 2` and the bias force
/// `(V_x x* I V_y + V_y x* I V_x) / 2`; no gravity, no joint acceleration. The result goes to `out` (nv).
fn bilinear_pass(model: &Model, data: &mut Data, x: &[f64], y: &[f64], out: &mut [f64]) {
    let n = model.nv();
    let zero = nalgebra::Vector3::zeros();
    for i in 0..n {
        let j = &model.joints[i];
        let xf = data.parent_from_body[i];
        let (sw, sv) = crate::model::motion_subspace(j);
        let (pvx, pvy, pa) = match j.parent {
            Some(p) => (data.vel[p], data.force[p], data.acc[p]),
            None => ((zero, zero), (zero, zero), (zero, zero)),
        };
        // data.vel holds V_x, data.force (temporarily) V_y, data.acc the bilinear acceleration.
        let (wx0, vx0) = xf.motion_to_child(&pvx.0, &pvx.1);
        let (wy0, vy0) = xf.motion_to_child(&pvy.0, &pvy.1);
        let (wx, vx) = (wx0 + sw * x[i], vx0 + sv * x[i]);
        let (wy, vy) = (wy0 + sw * y[i], vy0 + sv * y[i]);
        let (aw0, av0) = xf.motion_to_child(&pa.0, &pa.1);
        let (cwy, cvy) = (sw * y[i], sv * y[i]);
        let (cwx, cvx) = (sw * x[i], sv * x[i]);
        let aw = aw0 + (wx.cross(&cwy) + wy.cross(&cwx)) * 0.5;
        let av = av0 + (wx.cross(&cvy) + vx.cross(&cwy) + wy.cross(&cvx) + vy.cross(&cwx)) * 0.5;
        data.vel[i] = (wx, vx);
        data.force[i] = (wy, vy);
        data.acc[i] = (aw, av);
    }
    // Forces, tip to base: f_i = I a_i + (V_x x* I V_y + V_y x* I V_x) / 2, accumulated into the parents.
    for i in 0..n {
        let inertia = &model.inertias[i];
        let (wx, vx) = data.vel[i];
        let (wy, vy) = data.force[i];
        let (aw, av) = data.acc[i];
        let (hnx, hfx) = inertia.apply(&wx, &vx);
        let (hny, hfy) = inertia.apply(&wy, &vy);
        let (fa_n, fa_f) = inertia.apply(&aw, &av);
        let bn = (wx.cross(&hny) + vx.cross(&hfy) + wy.cross(&hnx) + vy.cross(&hfx)) * 0.5;
        let bf = (wx.cross(&hfy) + wy.cross(&hfx)) * 0.5;
        // Reuse data.acc for the force (the accelerations are no longer needed below this body's children,
        // which were all visited first in the forward order).
        data.acc[i] = (fa_n + bn, fa_f + bf);
    }
    for i in (0..n).rev() {
        let j = &model.joints[i];
        let (sw, sv) = crate::model::motion_subspace(j);
        let (fnn, ff) = data.acc[i];
        out[i] = sw.dot(&fnn) + sv.dot(&ff);
        if let Some(p) = j.parent {
            let (pn, pf) = data.parent_from_body[i].force_to_parent(&fnn, &ff);
            data.acc[p].0 += pn;
            data.acc[p].1 += pf;
        }
    }
}

fn columns(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    v: &[f64],
    s: &mut [f64],
) -> Result<(), DynamicsError> {
    let n = model.nv();
    super::kinematics::forward_kinematics(model, data, q)?;
    let (e, rest) = s.split_at_mut(n);
    let col = &mut rest[..n];
    e.fill(0.0);
    for j in 0..n {
        e[j] = 1.0;
        bilinear_pass(model, data, v, e, col);
        e[j] = 0.0;
        for k in 0..n {
            data.coriolis[k * n + j] = col[k];
        }
    }
    Ok(())
}

/// `C(q, v)` (nv x nv, row-major) into `data.coriolis`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when a vector has the wrong length.
pub fn coriolis_matrix<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    // The scratch buffer is moved out for the duration (no allocation) and put back.
    let mut scratch = std::mem::take(&mut data.scratch);
    let result = columns(model, data, q, v, &mut scratch);
    data.scratch = scratch;
    result?;
    Ok(&data.coriolis)
}

/// `Mdot(q, v) = C(q, v) + C(q, v)^T` (nv x nv, row-major) into `data.mass_dot` (and `C` into `data.coriolis`).
///
/// # Errors
/// As [`coriolis_matrix`].
pub fn mass_matrix_dot<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    coriolis_matrix(model, data, q, v)?;
    let n = model.nv();
    for r in 0..n {
        for c in 0..n {
            data.mass_dot[r * n + c] = data.coriolis[r * n + c] + data.coriolis[c * n + r];
        }
    }
    Ok(&data.mass_dot)
}
