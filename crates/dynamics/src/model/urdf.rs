//! URDF import (`roxmltree`).
//!
//! Read: `<link><inertial>` (origin xyz/rpy, mass, inertia), `<joint>` of type revolute, continuous, prismatic and
//! fixed with `<origin>`, `<axis>` (default x), `<limit>` (effort, velocity, lower, upper), `<dynamics>` (damping,
//! friction). Rejected with an error: `floating` and `planar` joints, `<mimic>`, several roots, a link with two
//! parents, unknown joint types, negative mass, non-finite numbers.
//! Ignored (documented limitation): `<visual>`, `<collision>`, `<material>`, `<transmission>`, `<gazebo>`,
//! `<calibration>`, `<safety_controller>`.

use super::spatial::{rpy, Inertia, Transform};
use super::{Frame, Joint, JointType, Model};
use crate::DynamicsError;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

fn err(reason: impl Into<String>) -> DynamicsError {
    DynamicsError::Urdf {
        reason: reason.into(),
    }
}

fn numbers(text: &str, what: &str, n: usize) -> Result<Vec<f64>, DynamicsError> {
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| err(format!("{what}: `{s}` is not a number")))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        return Err(err(format!(
            "{what}: expected {n} finite numbers, got `{text}`"
        )));
    }
    Ok(v)
}

fn origin(node: Option<roxmltree::Node>, what: &str) -> Result<Transform, DynamicsError> {
    let Some(o) = node else {
        return Ok(Transform::identity());
    };
    let xyz = o
        .attribute("xyz")
        .map(|t| numbers(t, &format!("{what} origin xyz"), 3))
        .transpose()?;
    let r = o
        .attribute("rpy")
        .map(|t| numbers(t, &format!("{what} origin rpy"), 3))
        .transpose()?;
    Ok(Transform {
        rot: r.map_or(Matrix3::identity(), |r| rpy(r[0], r[1], r[2])),
        pos: xyz.map_or(Vector3::zeros(), |p| Vector3::new(p[0], p[1], p[2])),
    })
}

fn child<'a>(n: roxmltree::Node<'a, 'a>, tag: &str) -> Option<roxmltree::Node<'a, 'a>> {
    n.children().find(|c| c.has_tag_name(tag))
}

fn attr_f64(n: roxmltree::Node, key: &str, what: &str) -> Result<Option<f64>, DynamicsError> {
    n.attribute(key)
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(format!("{what} `{key}`: `{t}` is not a finite number")))
        })
        .transpose()
}

struct RawJoint {
    name: String,
    kind: Option<JointType>,
    continuous: bool,
    parent: String,
    child: String,
    origin: Transform,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
    effort: Option<f64>,
    velocity: Option<f64>,
    damping: f64,
    friction: f64,
}

/// Parses URDF text into a [`Model`] with the given gravity.
///
/// # Errors
/// [`DynamicsError::Urdf`] naming the element and the reason.
pub fn parse(text: &str, gravity: Vector3<f64>) -> Result<Model, DynamicsError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("malformed XML: {e}")))?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(err(format!(
            "the root element is <{}>, not <robot>: not a URDF file",
            robot.tag_name().name()
        )));
    }
    let mut links: Vec<(String, Inertia)> = Vec::new();
    for l in robot.children().filter(|c| c.has_tag_name("link")) {
        let name = l
            .attribute("name")
            .ok_or_else(|| err("a <link> has no name"))?
            .to_string();
        let inertia = match child(l, "inertial") {
            None => Inertia::zero(),
            Some(inl) => {
                let what = format!("link `{name}` inertial");
                let o = origin(child(inl, "origin"), &what)?;
                let m = child(inl, "mass")
                    .map(|m| attr_f64(m, "value", &what))
                    .transpose()?
                    .flatten()
                    .unwrap_or(0.0);
                if m < 0.0 {
                    return Err(err(format!("{what}: negative mass {m}")));
                }
                let i = match child(inl, "inertia") {
                    None => Matrix3::zeros(),
                    Some(t) => {
                        let g = |k: &str| attr_f64(t, k, &what).map(|v| v.unwrap_or(0.0));
                        let (ixx, ixy, ixz, iyy, iyz, izz) = (
                            g("ixx")?,
                            g("ixy")?,
                            g("ixz")?,
                            g("iyy")?,
                            g("iyz")?,
                            g("izz")?,
                        );
                        Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
                    }
                };
                check_inertia(&i, &what)?;
                Inertia::from_com(m, &o.pos, &(o.rot * i * o.rot.transpose()))
            }
        };
        links.push((name, inertia));
    }
    let index: HashMap<&str, usize> = links
        .iter()
        .enumerate()
        .map(|(k, (n, _))| (n.as_str(), k))
        .collect();
    let mut joints: Vec<RawJoint> = Vec::new();
    for j in robot.children().filter(|c| c.has_tag_name("joint")) {
        let name = j
            .attribute("name")
            .ok_or_else(|| err("a <joint> has no name"))?
            .to_string();
        let ty = j.attribute("type").unwrap_or("");
        let (kind, continuous) = match ty {
            "revolute" => (Some(JointType::Revolute), false),
            "continuous" => (Some(JointType::Revolute), true),
            "prismatic" => (Some(JointType::Prismatic), false),
            "fixed" => (None, false),
            "floating" | "planar" => {
                return Err(err(format!(
                    "joint `{name}`: `{ty}` joints are not supported (fixed-base serial arms only)"
                )))
            }
            other => return Err(err(format!("joint `{name}`: unknown joint type `{other}`"))),
        };
        if child(j, "mimic").is_some() {
            return Err(err(format!(
                "joint `{name}`: <mimic> joints are not supported"
            )));
        }
        let link = |tag: &str| -> Result<String, DynamicsError> {
            let l = child(j, tag)
                .and_then(|n| n.attribute("link"))
                .ok_or_else(|| err(format!("joint `{name}` has no <{tag} link=...>")))?;
            if !index.contains_key(l) {
                return Err(err(format!(
                    "joint `{name}`: {tag} link `{l}` is not defined"
                )));
            }
            Ok(l.to_string())
        };
        let what = format!("joint `{name}`");
        let axis = match child(j, "axis").and_then(|a| a.attribute("xyz")) {
            Some(t) => {
                let a = numbers(t, &format!("{what} axis"), 3)?;
                let v = Vector3::new(a[0], a[1], a[2]);
                if v.norm() < 1e-12 {
                    return Err(err(format!("{what}: zero axis")));
                }
                v.normalize()
            }
            None => Vector3::x(),
        };
        let lim = child(j, "limit");
        let lower = lim
            .map(|l| attr_f64(l, "lower", &what))
            .transpose()?
            .flatten();
        let upper = lim
            .map(|l| attr_f64(l, "upper", &what))
            .transpose()?
            .flatten();
        let dynamics = child(j, "dynamics");
        joints.push(RawJoint {
            parent: link("parent")?,
            child: link("child")?,
            origin: origin(child(j, "origin"), &what)?,
            axis,
            limits: match (lower, upper) {
                (Some(a), Some(b)) if a < b && !continuous => Some((a, b)),
                _ => None,
            },
            effort: lim
                .map(|l| attr_f64(l, "effort", &what))
                .transpose()?
                .flatten(),
            velocity: lim
                .map(|l| attr_f64(l, "velocity", &what))
                .transpose()?
                .flatten(),
            damping: dynamics
                .map(|d| attr_f64(d, "damping", &what))
                .transpose()?
                .flatten()
                .unwrap_or(0.0),
            friction: dynamics
                .map(|d| attr_f64(d, "friction", &what))
                .transpose()?
                .flatten()
                .unwrap_or(0.0),
            name,
            kind,
            continuous,
        });
    }
    // Tree structure: one root, one parent per link.
    let mut parent_of: HashMap<&str, &str> = HashMap::new();
    for j in &joints {
        if let Some(prev) = parent_of.insert(j.child.as_str(), j.name.as_str()) {
            return Err(err(format!(
                "link `{}` has two parent joints (`{prev}` and `{}`): loops are not supported",
                j.child, j.name
            )));
        }
    }
    let roots: Vec<&str> = links
        .iter()
        .map(|(n, _)| n.as_str())
        .filter(|n| !parent_of.contains_key(n))
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => return Err(err("no root link: the joints form a loop")),
        many => return Err(err(format!("several root links: {}", many.join(", ")))),
    };
    let mut model = Model::empty(
        robot.attribute("name").unwrap_or("robot").to_string(),
        gravity,
    );
    let mut walker = Walker {
        links: &links,
        index: &index,
        joints: &joints,
        model: &mut model,
    };
    walker.visit(root, None, Transform::identity(), 0)?;
    if model.joints.is_empty() {
        return Err(err("the robot has no moving joint"));
    }
    // Every moving joint must carry mass somewhere below it, or M is singular.
    let n = model.nv();
    let mut subtree_mass: Vec<f64> = model.inertias.iter().map(|i| i.m + i.i.trace()).collect();
    for b in (0..n).rev() {
        if let Some(p) = model.joints[b].parent {
            subtree_mass[p] += subtree_mass[b];
        }
    }
    if let Some(b) = (0..n).find(|&b| subtree_mass[b] <= 0.0) {
        return Err(err(format!(
            "joint `{}` moves no mass or inertia (its links are massless): the inertia matrix would be singular",
            model.joints[b].name
        )));
    }
    model.refresh();
    Ok(model)
}

/// Depth-first walk of the link tree, building the model.
struct Walker<'a> {
    links: &'a [(String, Inertia)],
    index: &'a HashMap<&'a str, usize>,
    joints: &'a [RawJoint],
    model: &'a mut Model,
}

impl Walker<'_> {
    /// Visits `link`, which belongs to `body` at pose `offset` in that body's frame.
    fn visit(
        &mut self,
        link: &str,
        body: Option<usize>,
        offset: Transform,
        depth: usize,
    ) -> Result<(), DynamicsError> {
        if depth > 10_000 {
            return Err(err("the tree is too deep (a loop?)"));
        }
        self.model.frames.push(Frame {
            name: link.to_string(),
            body,
            offset,
        });
        let inertia = self.links[self.index[link]].1;
        if let Some(b) = body {
            self.model.inertias[b] = self.model.inertias[b].add(&inertia.to_parent(&offset));
        }
        let joints = self.joints;
        for j in joints.iter().filter(|j| j.parent == link) {
            let at = offset.then(&j.origin);
            match j.kind {
                None => self.visit(&j.child, body, at, depth + 1)?,
                Some(kind) => {
                    self.model.joints.push(Joint {
                        name: j.name.clone(),
                        kind,
                        continuous: j.continuous,
                        axis: j.axis,
                        parent: body,
                        origin: at,
                        limits: j.limits,
                        effort: j.effort,
                        velocity: j.velocity,
                        damping: j.damping,
                        friction: j.friction,
                    });
                    self.model.inertias.push(Inertia::zero());
                    let b = self.model.joints.len() - 1;
                    self.visit(&j.child, Some(b), Transform::identity(), depth + 1)?;
                }
            }
        }
        Ok(())
    }
}

/// A rotational inertia about the centre of mass must be positive semi-definite and satisfy the triangle
/// inequality on its principal moments (`I1 + I2 >= I3` for every ordering), or no rigid body has it.
fn check_inertia(i: &Matrix3<f64>, what: &str) -> Result<(), DynamicsError> {
    let eig = i.symmetric_eigenvalues();
    let mut p = [eig[0], eig[1], eig[2]];
    p.sort_by(f64::total_cmp);
    let tol = 1e-12 * p[2].abs().max(1e-30);
    if p[0] < -tol {
        return Err(err(format!(
            "{what}: the inertia tensor is not positive semi-definite (principal moments {:.6e}, {:.6e}, {:.6e})",
            p[0], p[1], p[2]
        )));
    }
    if p[0] + p[1] < p[2] - 1e-9 * p[2].abs().max(1e-30) {
        return Err(err(format!(
            "{what}: the principal moments {:.6e}, {:.6e}, {:.6e} violate the triangle inequality I1 + I2 >= I3",
            p[0], p[1], p[2]
        )));
    }
    Ok(())
}
