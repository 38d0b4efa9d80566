//! Composite rigid body algorithm: the joint-space inertia `M(q)`, O(n^2).
//!
//! Backward pass over the bodies, tip to base. At body `i` its composite inertia `Ic_i` is complete; the column
//! force `F_i = Ic_i S_i` (body frame) gives `M_ii = S_i . F_i`. The forces of every column of the subtree of `i`
//! (contiguous in the depth-first numbering) are then in frame `i`; they move to the parent frame together
//! (`F_c <- X_i^* F_c`, independent columns, so the transforms overlap in the pipeline), and
//! `M_pc = M_cp = S_p . F_c` for the parent `p`. Finally `Ic_p += X_i^T Ic_i X_i`. Entries of joints on different
//! branches stay zero.
//!
//! The transforms are applied as elementary steps (the joint's turn, the origin's rotation, the translation;
//! [`crate::model::factored`]), which for joints about coordinate axes and origins turned about one coordinate axis
//! costs about half the multiplications of full 3 x 3 products; for such joints `F_i` is a column of `Ic_i` and
//! `S_p . F_c` one coordinate.
//! Reads `Model` and `data.structure`; writes `data.composite`, `data.force` (the column forces) and `data.mass`
//! (row-major, full symmetric).
//! Cross-checked against RNEA with unit accelerations and Pinocchio's reference vectors.

use super::check_len;
use crate::model::factored::{Factored, MotionKind};
use crate::model::spatial::Inertia;
use crate::model::{Data, Model};
use crate::DynamicsError;
use nalgebra::Vector3;

/// `S^T f` for a joint of motion `kind` about `axis`.
#[inline(always)]
fn project(kind: MotionKind, axis: &Vector3<f64>, n: &Vector3<f64>, f: &Vector3<f64>) -> f64 {
    match kind {
        MotionKind::RevoluteAxis { k, sign } => sign * n[k],
        MotionKind::Revolute => axis.dot(n),
        MotionKind::Prismatic => axis.dot(f),
    }
}

/// `F = Ic S`.
#[inline(always)]
fn column_force(
    kind: MotionKind,
    axis: &Vector3<f64>,
    ic: &Inertia,
) -> (Vector3<f64>, Vector3<f64>) {
    match kind {
        MotionKind::RevoluteAxis { k, sign } => {
            // (I e_k + 0, -h x e_k) with (h x e_k)_u = h_w, (h x e_k)_w = -h_u for (k, u, w) cyclic.
            let (u, w) = ((k + 1) % 3, (k + 2) % 3);
            let mut f = Vector3::zeros();
            f[u] = -sign * ic.h[w];
            f[w] = sign * ic.h[u];
            (ic.i.column(k) * sign, f)
        }
        MotionKind::Revolute => ic.apply(axis, &Vector3::zeros()),
        MotionKind::Prismatic => ic.apply(&Vector3::zeros(), axis),
    }
}

/// `M(q)` (nv x nv, row-major) into `data.mass`.
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    data.composite.copy_from_slice(&model.inertias);
    if !data.chain {
        data.mass.fill(0.0);
    }
    for i in (0..n).rev() {
        let ic = data.composite[i];
        let j = &model.joints[i];
        let st = data.structure[i];
        let f = column_force(st.motion, &j.axis, &ic);
        data.mass[i * n + i] = project(st.motion, &j.axis, &f.0, &f.1);
        data.force[i] = f;
        if let Some(p) = j.parent {
            let x = Factored::new(j, &st, q[i]);
            let (jp, sp) = (&model.joints[p], data.structure[p].motion);
            let end = data.subtree_end[i];
            for (c, fc) in data.force[i..end].iter_mut().enumerate() {
                *fc = x.force_to_parent(&fc.0, &fc.1);
                let m = project(sp, &jp.axis, &fc.0, &fc.1);
                let c = i + c;
                data.mass[p * n + c] = m;
                data.mass[c * n + p] = m;
            }
            let moved = x.inertia_to_parent(&ic);
            data.composite[p] = data.composite[p].add(&moved);
        }
    }
    Ok(&data.mass)
}
