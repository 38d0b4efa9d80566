//! The Christoffel-consistent Coriolis matrix `C(q, v)` and `Mdot = C + C^T`, by polarisation of RNEA.
//!
//! `h(v) = rnea(q, v, 0) - rnea(q, 0, 0) = C(q, v) v` is a quadratic form in `v` whose symmetric bilinear form is
//! `C(q, x) y` with the Christoffel symbols `c_ijk` (symmetric in `i, j`). Polarisation recovers it exactly:
//! `C(q, v) w = (h(v + w) - h(v) - h(w)) / 2`. Column `j` uses `w = s e_j` with `s = max(|v|, 1)` for balanced
//! scaling. Costs `2 nv + 2` RNEA passes, O(n^2). This is the `C` that makes `Mdot - 2C` skew-symmetric.
//! Reads `Model`; writes `data.coriolis` (row-major nv x nv), `data.mass_dot`, and, through RNEA, the RNEA fields.

use super::check_len;
use super::rnea::rnea;
use crate::model::{Data, Model};
use crate::DynamicsError;

fn polarise(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    v: &[f64],
    s: &mut [f64],
) -> Result<(), DynamicsError> {
    let n = model.nv();
    let (zeros, rest) = s.split_at_mut(n);
    let (g, rest) = rest.split_at_mut(n);
    let (hv, rest) = rest.split_at_mut(n);
    let (hw, rest) = rest.split_at_mut(n);
    let (w, rest) = rest.split_at_mut(n);
    let vw = &mut rest[..n];
    zeros.fill(0.0);
    g.copy_from_slice(rnea(model, data, q, zeros, zeros)?);
    let t = rnea(model, data, q, v, zeros)?;
    for k in 0..n {
        hv[k] = t[k] - g[k];
    }
    let scale = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1.0);
    for j in 0..n {
        w.fill(0.0);
        w[j] = scale;
        let t = rnea(model, data, q, w, zeros)?;
        for k in 0..n {
            hw[k] = t[k] - g[k];
        }
        for k in 0..n {
            vw[k] = v[k] + w[k];
        }
        let t = rnea(model, data, q, vw, zeros)?;
        vw.copy_from_slice(t);
        for k in 0..n {
            data.coriolis[k * n + j] = (vw[k] - g[k] - hv[k] - hw[k]) / (2.0 * scale);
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
    let result = polarise(model, data, q, v, &mut scratch);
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
