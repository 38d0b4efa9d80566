//! Composite rigid body algorithm: the joint-space inertia `M(q)`, O(n^2).
//!
//! Backward pass: composite inertias `Ic_i = I_i + sum_children X^T Ic_c X`; then `M_ii = S_i^T Ic_i S_i` and, walking
//! the force `F = Ic_i S_i` to the base, `M_ij = M_ji = S_j^T F` for every ancestor `j`.
//! Reads `Model`; writes `data.parent_from_body`, `data.composite`, `data.mass` (row-major, full symmetric).
//! Cross-checked against RNEA with unit accelerations and Pinocchio's reference vectors.

use super::check_len;
use crate::model::{joint_transform, motion_subspace, Data, Model};
use crate::DynamicsError;

/// `M(q)` (nv x nv, row-major) into `data.mass`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    for i in 0..n {
        let j = &model.joints[i];
        data.parent_from_body[i] = j.origin.then(&joint_transform(j, q[i]));
        data.composite[i] = model.inertias[i];
    }
    for i in (0..n).rev() {
        if let Some(p) = model.joints[i].parent {
            let moved = data.composite[i].to_parent(&data.parent_from_body[i]);
            data.composite[p] = data.composite[p].add(&moved);
        }
    }
    for i in 0..n {
        let (sw, sv) = motion_subspace(&model.joints[i]);
        let (mut fnn, mut ff) = data.composite[i].apply(&sw, &sv);
        data.mass[i * n + i] = sw.dot(&fnn) + sv.dot(&ff);
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            let (pn, pf) = data.parent_from_body[k].force_to_parent(&fnn, &ff);
            fnn = pn;
            ff = pf;
            let (pw, pv) = motion_subspace(&model.joints[p]);
            let m = pw.dot(&fnn) + pv.dot(&ff);
            data.mass[i * n + p] = m;
            data.mass[p * n + i] = m;
            k = p;
        }
    }
    Ok(&data.mass)
}
