//! Perturbed copies of a model: the controller's estimate of the plant when its parameters are not known exactly.
//!
//! Per body `i` (link `i + 1`), with empty lists meaning no error:
//! * mass `m' = m (1 + mass_rel[i]) + mass_abs[i]`, the rotational inertia about the centre of mass scaled with it
//!   (same radius of gyration) and further by `1 + inertia_rel[i]`;
//! * centre of mass `c' = c (1 + com_rel[i])` (in the body frame, i.e. from the joint);
//! * length: the origins of the joints carried by body `i`, and the frames on it, scaled by `1 + length_rel[i]`;
//! * a point payload of `payload_kg` at the tool frame (after the length change).

use crate::model::spatial::Inertia;
use crate::model::Model;
use crate::planar2::Planar2Params;
use crate::DynamicsError;
use nalgebra::Matrix3;

/// Parameter errors of a model (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Perturbation {
    /// Relative mass error per body (0.2 = +20 %).
    pub mass_rel: Vec<f64>,
    /// Absolute mass error per body (kg).
    pub mass_abs: Vec<f64>,
    /// Relative error of each body's centre-of-mass position.
    pub com_rel: Vec<f64>,
    /// Relative error of each body's rotational inertia (on top of the mass scaling).
    pub inertia_rel: Vec<f64>,
    /// Relative error of each link's length.
    pub length_rel: Vec<f64>,
    /// Point payload at the tool frame (kg, >= 0).
    pub payload_kg: f64,
}

impl Perturbation {
    /// No error at all.
    pub fn is_none(&self) -> bool {
        let zero = |v: &[f64]| v.iter().all(|&x| x == 0.0);
        zero(&self.mass_rel)
            && zero(&self.mass_abs)
            && zero(&self.com_rel)
            && zero(&self.inertia_rel)
            && zero(&self.length_rel)
            && self.payload_kg == 0.0
    }

    fn check(&self, n: usize) -> Result<(), DynamicsError> {
        for (name, v) in [
            ("model_error.mass", &self.mass_rel),
            ("model_error.mass_kg", &self.mass_abs),
            ("model_error.com", &self.com_rel),
            ("model_error.inertia", &self.inertia_rel),
            ("model_error.length", &self.length_rel),
        ] {
            if !v.is_empty() && v.len() != n {
                return Err(DynamicsError::Dimension {
                    name: name.into(),
                    expected: n,
                    got: v.len(),
                });
            }
            if let Some(&x) = v.iter().find(|x| !x.is_finite()) {
                return Err(DynamicsError::InvalidParameter {
                    name: name.into(),
                    value: x,
                    reason: "must be finite".into(),
                });
            }
        }
        if !(self.payload_kg >= 0.0 && self.payload_kg.is_finite()) {
            return Err(DynamicsError::InvalidParameter {
                name: "model_error.payload_kg".into(),
                value: self.payload_kg,
                reason: "must be a finite mass >= 0".into(),
            });
        }
        Ok(())
    }
}

fn at(v: &[f64], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

fn scaled_mass(p: &Perturbation, i: usize, m: f64) -> Result<f64, DynamicsError> {
    let m2 = m * (1.0 + at(&p.mass_rel, i)) + at(&p.mass_abs, i);
    if !(m2 > 0.0) {
        return Err(DynamicsError::InvalidParameter {
            name: format!("model_error.mass (link {})", i + 1),
            value: m2,
            reason: "the perturbed mass must stay positive".into(),
        });
    }
    Ok(m2)
}

/// The model with the parameter errors of `p` applied; `tip` names the frame that carries the payload.
///
/// # Errors
/// [`DynamicsError::Dimension`] when a list does not have one entry per moving joint,
/// [`DynamicsError::InvalidParameter`] for a non-finite value or a mass that would become non-positive,
/// [`DynamicsError::UnknownFrame`] for an unknown tip when there is a payload.
pub fn perturb_model(model: &Model, p: &Perturbation, tip: &str) -> Result<Model, DynamicsError> {
    let n = model.nbodies();
    p.check(n)?;
    let mut out = model.clone();
    for i in 0..n {
        let inertia = model.inertias[i];
        if inertia.m <= 0.0 {
            continue;
        }
        let c = inertia.h / inertia.m;
        let i_com =
            inertia.i - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * inertia.m;
        let m2 = scaled_mass(p, i, inertia.m)?;
        let c2 = c * (1.0 + at(&p.com_rel, i));
        let i2 = i_com * (m2 / inertia.m) * (1.0 + at(&p.inertia_rel, i));
        out.inertias[i] = Inertia::from_com(m2, &c2, &i2);
        let s = 1.0 + at(&p.length_rel, i);
        for j in out.joints.iter_mut().filter(|j| j.parent == Some(i)) {
            j.origin.pos *= s;
        }
        for f in out.frames.iter_mut().filter(|f| f.body == Some(i)) {
            f.offset.pos *= s;
        }
    }
    if p.payload_kg > 0.0 {
        let frame = out.frame_or_err(tip)?.clone();
        let point = Inertia::from_com(p.payload_kg, &frame.offset.pos, &Matrix3::zeros());
        match frame.body {
            Some(b) => out.inertias[b] = out.inertias[b].add(&point),
            None => {
                return Err(DynamicsError::InvalidParameter {
                    name: "model_error.payload_kg".into(),
                    value: p.payload_kg,
                    reason: format!("the tool frame `{tip}` is fixed to the base"),
                })
            }
        }
    }
    out.refresh();
    Ok(out)
}

impl Planar2Params {
    /// The parameters with the errors of `p` (links 1 and 2; the payload at the tip, at distance `l2` from joint 2).
    ///
    /// # Errors
    /// As [`perturb_model`].
    pub fn perturbed(&self, p: &Perturbation) -> Result<Planar2Params, DynamicsError> {
        p.check(2)?;
        let mut o = self.clone();
        o.m1 = scaled_mass(p, 0, self.m1)?;
        o.m2 = scaled_mass(p, 1, self.m2)?;
        o.i1 = self.i1 * (o.m1 / self.m1) * (1.0 + at(&p.inertia_rel, 0));
        o.i2 = self.i2 * (o.m2 / self.m2) * (1.0 + at(&p.inertia_rel, 1));
        o.lc1 = self.lc1 * (1.0 + at(&p.com_rel, 0));
        o.lc2 = self.lc2 * (1.0 + at(&p.com_rel, 1));
        o.l1 = self.l1 * (1.0 + at(&p.length_rel, 0));
        o.l2 = self.l2 * (1.0 + at(&p.length_rel, 1));
        if p.payload_kg > 0.0 {
            let mp = p.payload_kg;
            let m = o.m2 + mp;
            let lc = (o.m2 * o.lc2 + mp * o.l2) / m;
            o.i2 += o.m2 * (lc - o.lc2).powi(2) + mp * (o.l2 - lc).powi(2);
            o.m2 = m;
            o.lc2 = lc;
        }
        Ok(o)
    }
}
