//! The Christoffel-consistent Coriolis matrix `C(q, v)` and `Mdot = C + C^T`, O(n^2), in world coordinates.
//!
//! With world-frame Jacobians `J_k` of the bodies, `M = sum_k J_k^T I_k J_k`, and
//! `C = sum_k J_k^T (I_k dJ_k/dt + B_k J_k)` with `B_k = (dI_k/dt + K(I_k V_k)) / 2`, where `dI/dt = V x* I - I V x`
//! and `K(F)` is the skew map `x -> x x* F`. Then `C + C^T = Mdot` (the `K` parts cancel) and
//! `C v = sum_k J_k^T (I_k Jdot_k v + V_k x* I_k V_k)` (the velocity-product forces), and `C(q, x) y` is symmetric
//! in `x, y`: the Christoffel symbols. Summing over the subtree of the deeper joint `i` of a pair gives, with the
//! composites `Ic_i`, `dIc_i/dt` and momentum `Fc_i = sum I_k V_k`,
//! `C_ji = S_j . (Ic_i dS_i + Bc_i S_i)` and `C_ij = dS_j . (Ic_i S_i) + S_j . (Bc_i^T S_i)` for `j = i` and every
//! ancestor `j` of `i` (`Bc_i S = (dIc_i/dt S + S x* Fc_i) / 2`, `Bc_i^T S = (dIc_i/dt S - S x* Fc_i) / 2`).
//! Reads `Model`; writes `data.coriolis` (row-major nv x nv), `data.mass_dot`, and the world-frame fields of the
//! forward pass (`data.vel`, `data.acc`, `data.force`, `data.composite`, `data.composite_rate`, `data.subspace`).
//! Cross-checked against Pinocchio's reference vectors, `C v = nle - G`, `Mdot = C + C^T` by finite differences of
//! CRBA, and the symmetry `C(q, x) y = C(q, y) x`.

use super::world::{pair, world_velocities};
use super::{check_len, on_bodies, projected_matrix};
use crate::model::{Data, Model};
use crate::DynamicsError;

/// `C(q, v)` (nv x nv, row-major) into `data.coriolis`; for a model with mimic joints, `G^T C_b(G q + o, G v) G`
/// into `data.mimic.mat` (the mimic map is constant, so this is the Christoffel-consistent `C` of `G^T M_b G`).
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
    on_bodies(model, data, q, [v], |data, q, [v]| {
        coriolis_bodies(model, data, q, v)
    });
    Ok(projected_matrix(model, data, |d| &d.coriolis))
}

/// The Coriolis matrix of the bodies (`q`, `v`: nbodies, unchecked) into `data.coriolis`.
fn coriolis_bodies(model: &Model, data: &mut Data, q: &[f64], v: &[f64]) {
    let n = model.nbodies();
    world_velocities(model, data, q, v);
    data.coriolis.fill(0.0);
    for i in (0..n).rev() {
        let (s, ds) = (data.subspace[i], data.acc[i]);
        let (ic, rate, fc) = (data.composite[i], data.composite_rate[i], data.force[i]);
        let f2 = ic.apply(&s.0, &s.1);
        let ids = ic.apply(&ds.0, &ds.1);
        let rate_s = rate.apply(&s.0, &s.1);
        // S x* Fc = (s_w x n + s_v x f, s_w x f).
        let k = (s.0.cross(&fc.0) + s.1.cross(&fc.1), s.0.cross(&fc.1));
        let f1 = (
            ids.0 + (rate_s.0 + k.0) * 0.5,
            ids.1 + (rate_s.1 + k.1) * 0.5,
        );
        let f3 = ((rate_s.0 - k.0) * 0.5, (rate_s.1 - k.1) * 0.5);
        data.coriolis[i * n + i] = pair(&s, &f1);
        let mut j = i;
        while let Some(p) = model.joints[j].parent {
            j = p;
            data.coriolis[j * n + i] = pair(&data.subspace[j], &f1);
            data.coriolis[i * n + j] = pair(&data.acc[j], &f2) + pair(&data.subspace[j], &f3);
        }
        if let Some(p) = model.joints[i].parent {
            data.composite[p] = data.composite[p].add(&ic);
            data.composite_rate[p] = data.composite_rate[p].add(&rate);
            data.force[p].0 += fc.0;
            data.force[p].1 += fc.1;
        }
    }
}

/// `Mdot(q, v) = C(q, v) + C(q, v)^T` (nv x nv, row-major) into `data.mass_dot` (and `C` into `data.coriolis`);
/// for a model with mimic joints, `G^T Mdot_b G` into `data.mimic.mat`.
///
/// # Errors
/// As [`coriolis_matrix`].
pub fn mass_matrix_dot<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d [f64], DynamicsError> {
    let n = model.nv();
    check_len("q", q.len(), n)?;
    check_len("v", v.len(), n)?;
    on_bodies(model, data, q, [v], |data, q, [v]| {
        coriolis_bodies(model, data, q, v)
    });
    let nb = model.nbodies();
    for r in 0..nb {
        for c in 0..nb {
            data.mass_dot[r * nb + c] = data.coriolis[r * nb + c] + data.coriolis[c * nb + r];
        }
    }
    Ok(projected_matrix(model, data, |d| &d.mass_dot))
}
