//! Composite rigid body algorithm: the joint-space inertia `M(q)`, O(n^2).
//!
//! Backward pass over the bodies, tip to base. At body `i` its composite inertia `Ic_i` is complete; the column
//! force `F_i = Ic_i S_i` (body frame) gives `M_ii = S_i . F_i`. The forces of every column of the subtree of `i`
//! (contiguous in the depth-first numbering) are then in frame `i`; they move to the parent frame together
//! (`F_c <- X_i^* F_c`), and `M_pc = M_cp = S_p . F_c` for the parent `p`. Finally `Ic_p += X_i^T Ic_i X_i`.
//! Entries of joints on different branches stay zero.
//!
//! The transforms are applied as elementary steps (the joint's turn, the origin's rotation, the translation;
//! [`crate::model::factored`]), which for joints about coordinate axes and origins turned about one coordinate axis
//! costs about half the multiplications of full 3 x 3 products; for such joints `F_i` is a column of `Ic_i` and
//! `S_p . F_c` one coordinate. The column forces are stored by component in `data.scratch` (six rows of nv), so
//! that moving a subtree's columns is one straight-line loop over contiguous memory.
//! Reads `Model` and its [`Topology`](crate::model::Topology) (`structure`, `subtree_end`, `chain`);
//! writes `data.composite`, `data.scratch` (the column forces) and `data.mass`
//! (row-major, full symmetric).
//! Cross-checked against RNEA with unit accelerations and Pinocchio's reference vectors.

use super::{check_len, on_bodies, projected_matrix};
use crate::model::factored::{Factored, MotionKind};
use crate::model::spatial::Inertia;
use crate::model::{sin_cos_all, Data, Model};
use crate::DynamicsError;
use nalgebra::Vector3;

/// `F = Ic S` as `(n, f)`.
#[inline(always)]
fn column_force(kind: MotionKind, axis: &Vector3<f64>, ic: &Inertia) -> [f64; 6] {
    let (n, f) = match kind {
        // (I e_k, -h x e_k) with h x e_x = (0, h_z, -h_y), h x e_y = (-h_z, 0, h_x), h x e_z = (h_y, -h_x, 0).
        MotionKind::RevoluteAxis { k: 0, sign } => (
            ic.i.column(0) * sign,
            Vector3::new(0.0, -ic.h.z, ic.h.y) * sign,
        ),
        MotionKind::RevoluteAxis { k: 1, sign } => (
            ic.i.column(1) * sign,
            Vector3::new(ic.h.z, 0.0, -ic.h.x) * sign,
        ),
        MotionKind::RevoluteAxis { k: _, sign } => (
            ic.i.column(2) * sign,
            Vector3::new(-ic.h.y, ic.h.x, 0.0) * sign,
        ),
        MotionKind::Revolute => ic.apply(axis, &Vector3::zeros()),
        MotionKind::Prismatic => ic.apply(&Vector3::zeros(), axis),
    };
    [n.x, n.y, n.z, f.x, f.y, f.z]
}

/// `M(q)` (nv x nv, row-major) into `data.mass`; for a model with mimic joints, `G^T M_b(G q + o) G` into
/// `data.mimic.mat` (`data.mass` then holds the bodies' `M_b`).
///
/// # Errors
/// [`DynamicsError::Dimension`] when `q` has the wrong length.
pub fn crba<'d>(model: &Model, data: &'d mut Data, q: &[f64]) -> Result<&'d [f64], DynamicsError> {
    check_len("q", q.len(), model.nv())?;
    on_bodies(model, data, q, [], |data, q, []| {
        crba_bodies(model, data, q)
    });
    Ok(projected_matrix(model, data, |d| &d.mass))
}

/// CRBA on the bodies (`q`: nbodies, unchecked) into `data.mass` (nbodies x nbodies).
fn crba_bodies(model: &Model, data: &mut Data, q: &[f64]) {
    let n = model.nbodies();
    if !model.topology().chain {
        data.mass.fill(0.0);
    }
    sin_cos_all(&q[..n], &mut data.sin_cos);
    let (cols, mass) = (&mut data.scratch[..6 * n], &mut data.mass[..n * n]);
    // The composite of the body that comes next (the parent of the body just done, when that is the one before
    // it) and its column force, kept in registers: read back from memory right after being written, in other
    // pieces than the stores wrote, they stall on store forwarding.
    let mut next: Option<(Inertia, [f64; 6])> = None;
    for i in (0..n).rev() {
        // A leaf (its subtree is itself) has its own inertia as composite; any other body's composite was started
        // by its last child, the one reached first.
        let end = model.topology().subtree_end[i];
        let j = &model.joints[i];
        let st = model.topology().structure[i];
        let (ic, f) = match next.take() {
            Some(carried) => carried,
            None => {
                let ic = if end == i + 1 {
                    model.inertias[i]
                } else {
                    data.composite[i]
                };
                (ic, column_force(st.motion, &j.axis, &ic))
            }
        };
        for (r, fr) in f.iter().enumerate() {
            cols[r * n + i] = *fr;
        }
        // About a coordinate axis, S^T Ic S is a diagonal entry of Ic (the sign squared), read where it is.
        mass[i * n + i] = match st.motion {
            MotionKind::RevoluteAxis { k, .. } => ic.i[(k, k)],
            _ => project(st.motion, &j.axis, |r| f[r]),
        };
        if let Some(p) = j.parent {
            let x = Factored::with_sin_cos(j, &st, q[i], data.sin_cos[i]);
            {
                let (c0, rest) = cols.split_at_mut(n);
                let (c1, rest) = rest.split_at_mut(n);
                let (c2, rest) = rest.split_at_mut(n);
                let (c3, rest) = rest.split_at_mut(n);
                let (c4, c5) = rest.split_at_mut(n);
                x.move_columns([
                    &mut c0[i..end],
                    &mut c1[i..end],
                    &mut c2[i..end],
                    &mut c3[i..end],
                    &mut c4[i..end],
                    &mut c5[i..end],
                ]);
            }
            let (jp, sp) = (&model.joints[p], model.topology().structure[p].motion);
            for c in i..end {
                let m = project(sp, &jp.axis, |r| cols[r * n + c]);
                mass[p * n + c] = m;
                mass[c * n + p] = m;
            }
            let moved = x.inertia_to_parent(&ic);
            // The last child's subtree ends where its parent's does.
            let base = if end == model.topology().subtree_end[p] {
                &model.inertias[p]
            } else {
                &data.composite[p]
            };
            let composite = base.add(&moved);
            data.composite[p] = composite;
            if p + 1 == i {
                next = Some((composite, column_force(sp, &jp.axis, &composite)));
            }
        }
    }
}

/// `S^T F` for a joint of motion `kind` about `axis`, with `F` given by component (`0..3` moment, `3..6` force).
#[inline(always)]
fn project(kind: MotionKind, axis: &Vector3<f64>, f: impl Fn(usize) -> f64) -> f64 {
    match kind {
        MotionKind::RevoluteAxis { k, sign } => sign * f(k),
        MotionKind::Revolute => axis.x * f(0) + axis.y * f(1) + axis.z * f(2),
        MotionKind::Prismatic => axis.x * f(3) + axis.y * f(4) + axis.z * f(5),
    }
}
