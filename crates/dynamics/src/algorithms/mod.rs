//! Algorithms on a [`crate::model::Model`], one file each, writing into a [`crate::model::Data`].

pub mod aba;
pub mod coriolis;
pub mod crba;
pub mod ik;
pub mod jacobian;
pub mod kinematics;
pub mod rnea;
mod world;

use crate::model::{Data, MimicWork, Model};
use crate::DynamicsError;

/// Checks that a joint-space vector has the model's length.
pub(crate) fn check_len(name: &str, got: usize, expected: usize) -> Result<(), DynamicsError> {
    if got == expected {
        Ok(())
    } else {
        Err(DynamicsError::Dimension {
            name: name.to_string(),
            expected,
            got,
        })
    }
}

/// Runs `bodies(data, q_b, [v_b, a_b])`, an algorithm on the bodies, for the coordinate-space `q` and `rates` (nv
/// each, checked by the caller): the inputs themselves for a model without mimic joints, else `q_b = G q + o` and
/// `G v`, `G a` (nbodies each), expanded into `data.mimic` (taken out for the call, put back after it). Projecting
/// the result back (`G^T tau_b`, `G^T A G`) is the caller's, as results differ in kind. Allocates nothing.
pub(crate) fn on_bodies<const K: usize>(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    rates: [&[f64]; K],
    bodies: impl FnOnce(&mut Data, &[f64], [&[f64]; K]),
) {
    const { assert!(K <= 2, "at most two rates: v and a") };
    if !model.has_mimic() {
        return bodies(data, q, rates);
    }
    let mut w = std::mem::take(&mut data.mimic);
    model.expand_positions(q, &mut w.q);
    let MimicWork { q: wq, v, a, .. } = &mut w;
    let mut buffers = [v, a];
    for (rate, out) in rates.iter().zip(buffers.iter_mut()) {
        model.expand_rates(rate, out);
    }
    let expanded: [&[f64]; K] = std::array::from_fn(|k| &buffers[k][..]);
    bodies(data, wq, expanded);
    data.mimic = w;
}

/// The bodies' torques `data.tau` as the result: themselves, or for a model with mimic joints `G^T tau_b` in
/// `data.mimic.tau` (nv). Allocates nothing.
pub(crate) fn projected_forces<'d>(model: &Model, data: &'d mut Data) -> &'d [f64] {
    if !model.has_mimic() {
        return &data.tau;
    }
    model.project_forces(&data.tau, &mut data.mimic.tau);
    &data.mimic.tau
}

/// The bodies' matrix `pick(data)` (nbodies x nbodies, row-major) as the result: itself, or for a model with mimic
/// joints `G^T A_b G` in `data.mimic.mat` (nv x nv). Allocates nothing (the output buffer is taken out for the
/// projection and put back).
pub(crate) fn projected_matrix<'d>(
    model: &Model,
    data: &'d mut Data,
    pick: fn(&Data) -> &[f64],
) -> &'d [f64] {
    if !model.has_mimic() {
        return pick(data);
    }
    let mut out = std::mem::take(&mut data.mimic.mat);
    model.project_matrix(pick(data), &mut out);
    data.mimic.mat = out;
    &data.mimic.mat
}
