//! Denavit-Hartenberg import from TOML, standard or modified (Craig) convention.
//!
//! ```toml
//! name = "planar2-dh"
//! convention = "standard"          # or "modified"
//! [[link]]
//! type = "revolute"                # or "prismatic"
//! a = 0.25                         # m      (modified: a_{i-1})
//! alpha = 0.0                      # rad    (modified: alpha_{i-1})
//! d = 0.0                          # m      (joint variable added for prismatic)
//! theta = 0.0                      # rad    (offset; joint variable added for revolute)
//! mass = 9.5                       # kg
//! com = [-0.05, 0.0, 0.0]          # m, in link frame i
//! inertia = [4.3e-3, 4.3e-3, 4.3e-3, 0.0, 0.0, 0.0]   # ixx iyy izz ixy ixz iyz about the COM, frame i axes
//! # optional: lower, upper, effort, velocity, damping, friction
//! ```
//!
//! Standard: `T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, joint `i` moves about `z_(i-1)`, link frame `i` at the
//! link's far end. Modified: `T_i = Rx(alpha_(i-1)) Tx(a_(i-1)) Rz(theta_i) Tz(d_i)`, joint `i` about `z_i`. Frames
//! `link1`..`linkn` are the DH frames; `tool` is the last frame.

use super::spatial::{axis_angle, Inertia, Transform};
use super::{Frame, Joint, JointType, Model, MAX_INERTIA, MAX_LENGTH, MAX_MASS};
use crate::DynamicsError;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

/// The DH convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Convention {
    /// `Rz(theta) Tz(d) Tx(a) Rx(alpha)`.
    Standard,
    /// `Rx(alpha) Tx(a) Rz(theta) Tz(d)` (Craig).
    Modified,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// `revolute` or `prismatic`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Link length `a` (m).
    #[serde(default)]
    pub a: f64,
    /// Link twist `alpha` (rad).
    #[serde(default)]
    pub alpha: f64,
    /// Link offset `d` (m).
    #[serde(default)]
    pub d: f64,
    /// Joint angle offset `theta` (rad).
    #[serde(default)]
    pub theta: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in link frame `i` (m).
    pub com: [f64; 3],
    /// `ixx, iyy, izz, ixy, ixz, iyz` about the centre of mass (kg m^2).
    pub inertia: [f64; 6],
    /// Lower position limit.
    pub lower: Option<f64>,
    /// Upper position limit.
    pub upper: Option<f64>,
    /// Effort limit.
    pub effort: Option<f64>,
    /// Velocity limit.
    pub velocity: Option<f64>,
    /// Viscous friction.
    #[serde(default)]
    pub damping: f64,
    /// Coulomb friction.
    #[serde(default)]
    pub friction: f64,
}

/// A DH table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhTable {
    /// Robot name.
    #[serde(default = "default_name")]
    pub name: String,
    /// Convention.
    pub convention: Convention,
    /// The links, base to tip.
    pub link: Vec<DhLink>,
}

fn default_name() -> String {
    "dh-robot".into()
}

fn rz(t: f64) -> Transform {
    Transform {
        rot: axis_angle(&Vector3::z(), t),
        pos: Vector3::zeros(),
    }
}

fn rx(t: f64) -> Transform {
    Transform {
        rot: axis_angle(&Vector3::x(), t),
        pos: Vector3::zeros(),
    }
}

fn tz(d: f64) -> Transform {
    Transform {
        rot: Matrix3::identity(),
        pos: Vector3::new(0.0, 0.0, d),
    }
}

fn tx(a: f64) -> Transform {
    Transform {
        rot: Matrix3::identity(),
        pos: Vector3::new(a, 0.0, 0.0),
    }
}

/// Parses a DH table (TOML text) into a [`Model`].
///
/// # Errors
/// [`DynamicsError::Dh`] naming the link and key.
pub fn parse(text: &str, gravity: Vector3<f64>) -> Result<Model, DynamicsError> {
    let table: DhTable = toml::from_str(text).map_err(|e| DynamicsError::Dh {
        reason: e.to_string(),
    })?;
    from_table(&table, gravity)
}

/// Builds a [`Model`] from a DH table.
///
/// # Errors
/// [`DynamicsError::Dh`] for an unknown joint type, a negative mass, non-finite values, magnitudes beyond
/// [`MAX_LENGTH`], [`MAX_MASS`] and [`MAX_INERTIA`] or an inertia that no rigid body has.
pub fn from_table(table: &DhTable, gravity: Vector3<f64>) -> Result<Model, DynamicsError> {
    let bad = |i: usize, reason: String| DynamicsError::Dh {
        reason: format!("link {}: {reason}", i + 1),
    };
    if table.link.is_empty() {
        return Err(DynamicsError::Dh {
            reason: "the table has no [[link]]".into(),
        });
    }
    let mut model = Model::empty(table.name.clone(), gravity);
    // Fixed part carried from the previous link (standard convention).
    let mut carry = Transform::identity();
    for (i, l) in table.link.iter().enumerate() {
        let kind = match l.kind.as_str() {
            "revolute" => JointType::Revolute,
            "prismatic" => JointType::Prismatic,
            other => {
                return Err(bad(
                    i,
                    format!("unknown type `{other}` (revolute or prismatic)"),
                ))
            }
        };
        let numbers = [l.a, l.alpha, l.d, l.theta, l.mass]
            .into_iter()
            .chain(l.com)
            .chain(l.inertia);
        if numbers.clone().any(|x| !x.is_finite()) {
            return Err(bad(i, "every number must be finite".into()));
        }
        if l.mass < 0.0 {
            return Err(bad(i, format!("negative mass {}", l.mass)));
        }
        if let Some((key, x)) = [("a", l.a), ("d", l.d)]
            .into_iter()
            .chain(l.com.map(|x| ("com", x)))
            .find(|(_, x)| x.abs() > MAX_LENGTH)
        {
            return Err(bad(
                i,
                format!("`{key}` = {x:e} m is beyond the largest accepted length {MAX_LENGTH:e} m"),
            ));
        }
        if l.mass > MAX_MASS {
            return Err(bad(
                i,
                format!(
                    "mass {:e} kg is beyond the largest accepted {MAX_MASS:e} kg",
                    l.mass
                ),
            ));
        }
        if let Some(x) = l.inertia.iter().find(|x| x.abs() > MAX_INERTIA) {
            return Err(bad(
                i,
                format!("inertia component {x:e} kg m^2 is beyond the largest accepted {MAX_INERTIA:e} kg m^2"),
            ));
        }
        let [ixx, iyy, izz, ixy, ixz, iyz] = l.inertia;
        let i_com = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let p = {
            let e = i_com.symmetric_eigenvalues();
            let mut p = [e[0], e[1], e[2]];
            p.sort_by(f64::total_cmp);
            p
        };
        if p[0] < -1e-12 * p[2].abs().max(1e-30) || p[0] + p[1] < p[2] * (1.0 - 1e-9) {
            return Err(bad(
                i,
                "the inertia is not positive semi-definite or violates the triangle inequality"
                    .into(),
            ));
        }
        let inertia_in_link = Inertia::from_com(l.mass, &Vector3::from(l.com), &i_com);
        // origin: parent body frame -> joint frame; link: body frame -> DH link frame i.
        let (origin, link_offset) = match table.convention {
            Convention::Standard => (
                carry
                    .then(&rz(l.theta))
                    .then(&tz(if kind == JointType::Revolute {
                        0.0
                    } else {
                        l.d
                    })),
                {
                    let fixed = if kind == JointType::Revolute {
                        tz(l.d)
                    } else {
                        Transform::identity()
                    };
                    fixed.then(&tx(l.a)).then(&rx(l.alpha))
                },
            ),
            Convention::Modified => (
                rx(l.alpha).then(&tx(l.a)).then(&rz(l.theta)).then(&tz(l.d)),
                Transform::identity(),
            ),
        };
        let parent = i.checked_sub(1);
        let origin = match table.convention {
            Convention::Standard => origin,
            // Modified: the parent body frame is the previous DH frame itself.
            Convention::Modified => carry.then(&origin),
        };
        model.joints.push(Joint {
            name: format!("joint{}", i + 1),
            kind,
            continuous: false,
            axis: Vector3::z(),
            parent,
            origin,
            limits: match (l.lower, l.upper) {
                (Some(a), Some(b)) if a < b => Some((a, b)),
                _ => None,
            },
            effort: l.effort,
            velocity: l.velocity,
            damping: l.damping,
            friction: l.friction,
            mimic: None,
        });
        model.inertias.push(inertia_in_link.to_parent(&link_offset));
        model.frames.push(Frame {
            name: format!("link{}", i + 1),
            body: Some(i),
            offset: link_offset,
            fixed_depth: 0,
        });
        carry = match table.convention {
            Convention::Standard => link_offset,
            Convention::Modified => Transform::identity(),
        };
    }
    let last = model.frames.last().cloned().expect("at least one link");
    model.frames.push(Frame {
        name: "tool".into(),
        fixed_depth: 1,
        ..last
    });
    model.refresh();
    Ok(model)
}
