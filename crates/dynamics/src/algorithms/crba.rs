//! Composite rigid body algorithm: the joint-space inertia `M(q)`, O(n^2).
//!
//! Backward pass over the bodies, tip to base. At body `i` its composite inertia `Ic_i` is complete; the column
//! force `F_i = Ic_i S_i` (body frame) gives `M_ii = S_i . F_i`. The forces of every column of the subtree of `i`
//! (contiguous in the depth-first numbering) are then in frame `i`; they move to the parent frame together
//! (`F_c <- X_i^* F_c`, independent columns, so the transforms overlap in the pipeline), and
//! `M_pc = M_cp = S_p . F_c` for the parent `p`. Finally `Ic_p += X_i^T Ic_i X_i`. Entries of joints on different
//! branches stay zero.
//! Reads `Model`; writes `data.parent_from_body`, `data.composite`, `data.force` (the column forces) and
//! `data.mass` (row-major, full symmetric).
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
        let j = &model.joints[i];
        let (sw, sv) = motion_subspace(j);
        let f = ic.apply(&sw, &sv);
        data.mass[i * n + i] = project(j, &f.0, &f.1);
        data.force[i] = f;
        if let Some(p) = j.parent {
            let x = data.parent_from_body[i];
            let jp = &model.joints[p];
            let end = data.subtree_end[i];
            for (c, fc) in data.force[i..end].iter_mut().enumerate() {
                *fc = x.force_to_parent(&fc.0, &fc.1);
                let m = project(jp, &fc.0, &fc.1);
                let c = i + c;
                data.mass[p * n + c] = m;
                data.mass[c * n + p] = m;
            }
            let moved = ic.to_parent(&x);
            data.composite[p] = data.composite[p].add(&moved);
        }
    }
    Ok(&data.mass)
}
