//! Composite rigid body algorithm: the joint-space inertia `M(q)`, O(n^2).
//!
//! Forward pass: the parent-to-body transforms. Backward pass: composite inertias
//! `Ic_i = I_i + sum_children X_c^T Ic_c X_c` in body frames; `M_ii = S_i . F` with `F = Ic_i S_i`, then `F` is
//! carried towards the base (`F <- X^* F`, one force transform per step) and `M_ij = M_ji = S_j . F` for every
//! ancestor `j`. Rows of joints on different branches stay zero.
//! Reads `Model`; writes `data.parent_from_body`, `data.composite`, `data.mass` (row-major, full symmetric).
//! Cross-checked against RNEA with unit accelerations and Pinocchio's reference vectors.

use super::check_len;
use crate::model::{motion_subspace, parent_from_body, project, Data, Model};
use crate::DynamicsError;

/// `M(q)` (nv x nv, row-major) into `data.mass`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    let mut chain = true;
    for (i, j) in model.joints.iter().enumerate() {
        data.parent_from_body[i] = parent_from_body(j, q[i]);
        data.composite[i] = model.inertias[i];
        chain &= j.parent == i.checked_sub(1);
    }
    if !chain {
        data.mass.fill(0.0);
    }
    for i in (0..n).rev() {
        let ic = data.composite[i];
        let (sw, sv) = motion_subspace(&model.joints[i]);
        let (mut fnn, mut ff) = ic.apply(&sw, &sv);
        data.mass[i * n + i] = project(&model.joints[i], &fnn, &ff);
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            let (pn, pf) = data.parent_from_body[k].force_to_parent(&fnn, &ff);
            fnn = pn;
            ff = pf;
            let m = project(&model.joints[p], &fnn, &ff);
            data.mass[i * n + p] = m;
            data.mass[p * n + i] = m;
            k = p;
        }
        if let Some(p) = model.joints[i].parent {
            let moved = ic.to_parent(&data.parent_from_body[i]);
            data.composite[p] = data.composite[p].add(&moved);
        }
    }
    Ok(&data.mass)
}
