//! URDF import (`roxmltree`).
//!
//! Read: `<link><inertial>` (origin xyz/rpy, mass, inertia), `<joint>` of type revolute, continuous, prismatic and
//! fixed with `<origin>`, `<axis>` (default x, normalised; ignored on fixed joints, as URDF says), `<limit>`
//! (effort, velocity, lower, upper), `<dynamics>` (damping, friction) and `<mimic>` (`q = multiplier q_joint +
//! offset`, coupled by default, see [`MimicMode`]).
//!
//! Order: depth-first from the root link, the child joints of each link visited in the order of their **names**
//! (byte order), which is the order urdfdom, and so Pinocchio, gives; fixed joints merge their child link into the
//! moving body above (inertias combined exactly, the link kept as a frame).
//!
//! Refused, with an error naming the element: malformed XML, a root element other than `<robot>`, an unexpanded
//! xacro file, no `<link>`, duplicate link or joint names, `floating` and `planar` joints, unknown joint types, a
//! joint whose parent and child are one link, a link with two parents, several roots, links the tree from the root
//! does not reach, non-finite numbers, a zero axis on a moving joint, negative effort, velocity,
//! damping or friction, negative mass, a mimic joint that follows an unknown or fixed joint or a cycle of mimic
//! joints, and magnitudes beyond [`MAX_LENGTH`], [`MAX_MASS`], [`MAX_INERTIA`] and [`MAX_MIMIC`] (composed along
//! chains of mimic joints). A coordinate that moves neither mass nor inertia (M singular) is loaded with a warning: inverse
//! dynamics is defined, ABA and simulation refuse it.
//! A `<limit>` with `lower > upper` (Bullet's way of saying "no limit") is read as no position limits, with a
//! warning. Blank lines before the XML declaration are read as urdfdom reads them.
//! Physically inconsistent inertias (not positive semi-definite, or principal moments breaking the triangle
//! inequality, both with tolerances relative to the tensor's size) are accepted with a warning in
//! [`Model::warnings`], or refused with [`UrdfOptions::strict_inertia`].
//! Ignored (documented limitation): `<visual>`, `<collision>`, `<material>`, `<transmission>`, `<gazebo>`,
//! `<calibration>`, `<safety_controller>`.

use super::spatial::{rpy, Inertia, Transform};
use super::{Frame, Joint, JointType, Mimic, Model, MAX_INERTIA, MAX_LENGTH, MAX_MASS, MAX_MIMIC};
use crate::DynamicsError;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;

/// How `<mimic>` joints enter the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MimicMode {
    /// As the URDF says: the mimic joint follows its source, has no coordinate of its own, and the dynamics are
    /// those of the constrained system (Pinocchio's `buildModelFromUrdf(path, mimic=True)`).
    #[default]
    Coupled,
    /// The `<mimic>` tags are ignored and every mimic joint is an ordinary joint (Pinocchio's default model).
    Independent,
}

impl MimicMode {
    /// Parses `coupled` or `independent`.
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] naming the accepted values.
    pub fn parse(text: &str) -> Result<Self, DynamicsError> {
        match text {
            "coupled" => Ok(Self::Coupled),
            "independent" => Ok(Self::Independent),
            other => Err(DynamicsError::InvalidParameter {
                name: "mimic".into(),
                value: f64::NAN,
                reason: format!("`{other}` is not a mimic mode (use `coupled` or `independent`)"),
            }),
        }
    }

    /// `coupled` or `independent`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Coupled => "coupled",
            Self::Independent => "independent",
        }
    }
}

/// Import options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UrdfOptions {
    /// Refuse a physically inconsistent inertia instead of warning about it.
    pub strict_inertia: bool,
    /// How mimic joints enter the model.
    pub mimic: MimicMode,
}

/// Relative tolerance on a negative principal moment (of the largest moment's size).
const PSD_TOL: f64 = 1e-9;
/// Relative tolerance on the triangle inequality `I1 + I2 >= I3` (of the largest moment's size).
const TRIANGLE_TOL: f64 = 1e-9;

fn err(reason: impl Into<String>) -> DynamicsError {
    DynamicsError::Urdf {
        reason: reason.into(),
    }
}

fn numbers(text: &str, what: &str, n: usize) -> Result<Vec<f64>, DynamicsError> {
    let words: Vec<&str> = text.split_whitespace().take(n + 1).collect();
    if words.len() != n {
        return Err(err(format!(
            "{what}: expected {n} finite numbers, got `{}`",
            shorten(text)
        )));
    }
    words
        .iter()
        .map(|s| {
            s.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(format!("{what}: `{}` is not a finite number", shorten(s))))
        })
        .collect()
}

/// At most 60 characters of `text`, for error messages.
fn shorten(text: &str) -> String {
    let mut s: String = text.chars().take(60).collect();
    if s.len() < text.len() {
        s.push_str("...");
    }
    s
}

fn origin(node: Option<roxmltree::Node>, what: &str) -> Result<Transform, DynamicsError> {
    let Some(o) = node else {
        return Ok(Transform::identity());
    };
    let xyz = o
        .attribute("xyz")
        .map(|t| numbers(t, &format!("{what} origin xyz"), 3))
        .transpose()?;
    if let Some(x) = xyz.iter().flatten().find(|x| x.abs() > MAX_LENGTH) {
        return Err(err(format!(
            "{what} origin xyz: {x:e} m is beyond the largest accepted length {MAX_LENGTH:e} m"
        )));
    }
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
                .ok_or_else(|| {
                    err(format!(
                        "{what} `{key}`: `{}` is not a finite number",
                        shorten(t)
                    ))
                })
        })
        .transpose()
}

/// `attr_f64` of an optional element, refusing a negative value.
fn non_negative(
    n: Option<roxmltree::Node>,
    tag: &str,
    key: &str,
    what: &str,
) -> Result<Option<f64>, DynamicsError> {
    let Some(n) = n else { return Ok(None) };
    let v = attr_f64(n, key, what)?;
    if let Some(x) = v.filter(|x| *x < 0.0) {
        return Err(err(format!(
            "{what} <{tag} {key}=\"{x}\">: must not be negative"
        )));
    }
    Ok(v)
}

struct RawJoint {
    name: String,
    kind: Option<JointType>,
    continuous: bool,
    parent: usize,
    child: usize,
    origin: Transform,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
    effort: Option<f64>,
    velocity: Option<f64>,
    damping: f64,
    friction: f64,
    /// `(source joint name, multiplier, offset)`.
    mimic: Option<(String, f64, f64)>,
}

/// Parses URDF text into a [`Model`] with the given gravity and the default [`UrdfOptions`].
///
/// ```
/// use armctl_dynamics::model::{urdf, Data};
/// let text = r#"<robot name="pendulum">
///   <link name="base"/>
///   <link name="arm"><inertial><origin xyz="0 0 -0.5"/><mass value="2"/>
///     <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
///   <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>
///     <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
/// </robot>"#;
/// let model = urdf::parse(text, nalgebra::Vector3::new(0.0, 0.0, -9.81))?;
/// let mut data = Data::new(&model);
/// // Hanging straight down there is no gravity torque; turned by 90 degrees it is m g l.
/// let g = armctl_dynamics::algorithms::rnea::gravity(&model, &mut data, &[std::f64::consts::FRAC_PI_2])?;
/// assert!((g[0].abs() - 2.0 * 9.81 * 0.5).abs() < 1e-12);
/// # Ok::<(), armctl_dynamics::DynamicsError>(())
/// ```
///
/// # Errors
/// [`DynamicsError::Urdf`] naming the element and the reason (see the module documentation for what is refused).
pub fn parse(text: &str, gravity: Vector3<f64>) -> Result<Model, DynamicsError> {
    parse_with(text, gravity, &UrdfOptions::default())
}

/// Reads and parses the URDF file `path` into a [`Model`] with the given gravity and options (see [`parse_with`]).
///
/// ```
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/urdf/ur5.urdf");
/// let model = armctl_dynamics::model::urdf::parse_file(
///     std::path::Path::new(path),
///     armctl_dynamics::GRAVITY_Z_UP,
///     &Default::default(),
/// )?;
/// assert_eq!(model.nv(), 6);
/// # Ok::<(), armctl_dynamics::DynamicsError>(())
/// ```
///
/// # Errors
/// [`DynamicsError::Urdf`] naming the file: when it cannot be read (see [`crate::read_text`]), or for what
/// [`parse_with`] refuses.
pub fn parse_file(
    path: &std::path::Path,
    gravity: Vector3<f64>,
    opts: &UrdfOptions,
) -> Result<Model, DynamicsError> {
    let text = crate::read_text(path).map_err(|e| err(format!("`{}`: {e}", path.display())))?;
    parse_with(&text, gravity, opts).map_err(|e| match e {
        DynamicsError::Urdf { reason } => err(format!("`{}`: {reason}", path.display())),
        other => other,
    })
}

/// Parses URDF text into a [`Model`] with the given gravity and options.
///
/// # Errors
/// [`DynamicsError::Urdf`] naming the element and the reason (see the module documentation for what is refused).
pub fn parse_with(
    text: &str,
    gravity: Vector3<f64>,
    opts: &UrdfOptions,
) -> Result<Model, DynamicsError> {
    // Blank lines before the XML declaration are an error for an XML parser but common in robot files (and read
    // by urdfdom): they are parsed as spaces after the declaration instead, so that positions keep their lines.
    let lead = text.len() - text.trim_start().len();
    let moved;
    let text = if lead > 0 && text[lead..].starts_with("<?xml") {
        let end = lead + text[lead..].find("?>").map_or(0, |k| k + 2);
        moved = format!("{}{}{}", &text[lead..end], &text[..lead], &text[end..]);
        moved.as_str()
    } else {
        text
    };
    let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("malformed XML: {e}")))?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(err(format!(
            "the root element is <{}>, not <robot>: not a URDF file",
            robot.tag_name().name()
        )));
    }
    refuse_xacro(&doc)?;
    let mut warnings = Vec::new();
    let (names, inertias, problems) = read_links(robot, opts)?;
    let index: HashMap<&str, usize> = names
        .iter()
        .enumerate()
        .map(|(k, n)| (n.as_str(), k))
        .collect();
    let joints = read_joints(robot, &index, &mut warnings)?;
    let order = tree_order(&names, &joints)?;
    let mut model = Model::empty(
        robot.attribute("name").unwrap_or("robot").to_string(),
        gravity,
    );
    // Depth-first walk (explicit stack: a file can nest links deeper than the call stack allows).
    let mut body_of: Vec<Option<usize>> = vec![None; names.len()];
    let mut offset_of: Vec<Transform> = vec![Transform::identity(); names.len()];
    let mut body_of_joint: HashMap<&str, usize> = HashMap::new();
    for &(link, via, fixed_depth) in &order {
        let (body, offset) = match via {
            None => (None, Transform::identity()),
            Some(k) => {
                let j = &joints[k];
                let parent_body = body_of[j.parent];
                let at = offset_of[j.parent].then(&j.origin);
                match j.kind {
                    None => (parent_body, at),
                    Some(kind) => {
                        model.joints.push(Joint {
                            name: j.name.clone(),
                            kind,
                            continuous: j.continuous,
                            axis: j.axis,
                            parent: parent_body,
                            origin: at,
                            limits: j.limits,
                            effort: j.effort,
                            velocity: j.velocity,
                            damping: j.damping,
                            friction: j.friction,
                            mimic: None,
                        });
                        model.inertias.push(Inertia::zero());
                        let b = model.joints.len() - 1;
                        body_of_joint.insert(j.name.as_str(), b);
                        (Some(b), Transform::identity())
                    }
                }
            }
        };
        body_of[link] = body;
        offset_of[link] = offset;
        model.frames.push(Frame {
            name: names[link].clone(),
            body,
            offset,
            fixed_depth,
        });
        if let Some(b) = body {
            model.inertias[b] = model.inertias[b].add(&inertias[link].to_parent(&offset));
        }
    }
    for (link, problem) in problems {
        let base = if body_of[link].is_none() {
            " (welded to the base: it does not enter the fixed-base dynamics)"
        } else {
            ""
        };
        warnings.push(format!("link `{}`: {problem}{base}", names[link]));
    }
    if opts.mimic == MimicMode::Coupled {
        couple_mimics(&mut model, &joints, &body_of_joint)?;
    }
    model.refresh();
    bound_mimics(&model)?;
    warn_massless(&model, &mut warnings);
    model.warnings = warnings;
    Ok(model)
}

/// Refuses a file that still holds xacro macros (`<xacro:...>` elements or `${...}` / `$(...)` substitutions).
fn refuse_xacro(doc: &roxmltree::Document) -> Result<(), DynamicsError> {
    for n in doc.descendants() {
        let xacro_tag = n.is_element()
            && (n
                .tag_name()
                .namespace()
                .is_some_and(|ns| ns.contains("xacro"))
                || n.tag_name().name().starts_with("xacro"));
        let substitution = n
            .attributes()
            .any(|a| a.value().contains("${") || a.value().contains("$("));
        if xacro_tag || substitution {
            return Err(err(format!(
                "this is a xacro file, not plain URDF (line {}: {}); expand it first, e.g. `xacro robot.urdf.xacro > robot.urdf`",
                doc.text_pos_at(n.range().start).row,
                if xacro_tag {
                    format!("<{}>", n.tag_name().name())
                } else {
                    "a `${...}` or `$(...)` substitution".to_string()
                }
            )));
        }
    }
    Ok(())
}

/// Link names, inertias (in the link frame) and the inertia problems found (link index, description).
type Links = (Vec<String>, Vec<Inertia>, Vec<(usize, String)>);

fn read_links(robot: roxmltree::Node, opts: &UrdfOptions) -> Result<Links, DynamicsError> {
    let (mut names, mut inertias, mut problems) = (Vec::new(), Vec::new(), Vec::new());
    let mut seen: HashMap<String, ()> = HashMap::new();
    for l in robot.children().filter(|c| c.has_tag_name("link")) {
        let name = l
            .attribute("name")
            .ok_or_else(|| err("a <link> has no name"))?
            .to_string();
        if seen.insert(name.clone(), ()).is_some() {
            return Err(err(format!("two links are named `{name}`")));
        }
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
                if m > MAX_MASS {
                    return Err(err(format!(
                        "{what}: mass {m:e} kg is beyond the largest accepted mass {MAX_MASS:e} kg"
                    )));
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
                        let i = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
                        if i.amax() > MAX_INERTIA {
                            return Err(err(format!(
                                "{what}: inertia component {:e} kg m^2 is beyond the largest accepted {MAX_INERTIA:e} kg m^2",
                                i.amax()
                            )));
                        }
                        i
                    }
                };
                if let Some(problem) = inertia_problem(&i) {
                    if opts.strict_inertia {
                        return Err(err(format!(
                            "{what}: {problem} (refused by strict inertia checking)"
                        )));
                    }
                    problems.push((names.len(), problem));
                }
                Inertia::from_com(m, &o.pos, &(o.rot * i * o.rot.transpose()))
            }
        };
        names.push(name);
        inertias.push(inertia);
    }
    if names.is_empty() {
        return Err(err(
            "the robot has no <link> (an empty <robot>, or a xacro file whose macros were not expanded)",
        ));
    }
    Ok((names, inertias, problems))
}

fn read_joints(
    robot: roxmltree::Node,
    index: &HashMap<&str, usize>,
    warnings: &mut Vec<String>,
) -> Result<Vec<RawJoint>, DynamicsError> {
    let mut joints: Vec<RawJoint> = Vec::new();
    let mut seen: HashMap<String, ()> = HashMap::new();
    for j in robot.children().filter(|c| c.has_tag_name("joint")) {
        let name = j
            .attribute("name")
            .ok_or_else(|| err("a <joint> has no name"))?
            .to_string();
        if seen.insert(name.clone(), ()).is_some() {
            return Err(err(format!("two joints are named `{name}`")));
        }
        let what = format!("joint `{name}`");
        let ty = j.attribute("type").unwrap_or("");
        let (kind, continuous) = match ty {
            "revolute" => (Some(JointType::Revolute), false),
            "continuous" => (Some(JointType::Revolute), true),
            "prismatic" => (Some(JointType::Prismatic), false),
            "fixed" => (None, false),
            "floating" | "planar" => {
                return Err(err(format!(
                    "{what}: `{ty}` joints are not supported (fixed-base trees of revolute, continuous, prismatic and fixed joints only)"
                )))
            }
            other => {
                return Err(err(format!(
                    "{what}: unknown joint type `{}` (revolute, continuous, prismatic or fixed)",
                    shorten(other)
                )))
            }
        };
        let link = |tag: &str| -> Result<usize, DynamicsError> {
            let l = child(j, tag)
                .and_then(|n| n.attribute("link"))
                .ok_or_else(|| err(format!("{what} has no <{tag} link=...>")))?;
            index.get(l).copied().ok_or_else(|| {
                err(format!(
                    "{what}: {tag} link `{}` is not defined",
                    shorten(l)
                ))
            })
        };
        let (parent, child_link) = (link("parent")?, link("child")?);
        if parent == child_link {
            return Err(err(format!(
                "{what}: its parent and child are the same link `{}`",
                shorten(
                    child(j, "parent")
                        .and_then(|n| n.attribute("link"))
                        .unwrap_or("")
                )
            )));
        }
        // URDF ignores the axis of a fixed joint.
        let axis = match (kind, child(j, "axis").and_then(|a| a.attribute("xyz"))) {
            (None, _) => Vector3::x(),
            (Some(_), None) => Vector3::x(),
            (Some(_), Some(t)) => {
                let a = numbers(t, &format!("{what} axis"), 3)?;
                let v = Vector3::new(a[0], a[1], a[2]);
                let scale = v.amax();
                if scale == 0.0 {
                    return Err(err(format!("{what}: zero axis `{}`", shorten(t))));
                }
                // Scaling by the largest component first keeps tiny and huge axes exact.
                (v / scale).normalize()
            }
        };
        let lim = child(j, "limit").filter(|_| kind.is_some());
        let lower = lim
            .map(|l| attr_f64(l, "lower", &what))
            .transpose()?
            .flatten();
        let upper = lim
            .map(|l| attr_f64(l, "upper", &what))
            .transpose()?
            .flatten();
        if let (Some(a), Some(b)) = (lower, upper) {
            if a > b && !continuous {
                // Bullet's idiom for an unlimited joint; urdfdom keeps the numbers without a word.
                warnings.push(format!(
                    "{what}: <limit lower=\"{a}\" upper=\"{b}\">: lower is above upper, so the joint is read as \
                     having no position limits"
                ));
            }
        }
        let dynamics = child(j, "dynamics").filter(|_| kind.is_some());
        let mimic = match child(j, "mimic") {
            None => None,
            Some(_) if kind.is_none() => {
                warnings.push(format!(
                    "{what}: <mimic> on a fixed joint is ignored (a fixed joint has no position to follow)"
                ));
                None
            }
            Some(m) => {
                let source = m
                    .attribute("joint")
                    .ok_or_else(|| err(format!("{what}: <mimic> has no joint=...")))?;
                let mw = format!("{what} <mimic>");
                Some((
                    source.to_string(),
                    attr_f64(m, "multiplier", &mw)?.unwrap_or(1.0),
                    attr_f64(m, "offset", &mw)?.unwrap_or(0.0),
                ))
            }
        };
        joints.push(RawJoint {
            parent,
            child: child_link,
            origin: origin(child(j, "origin"), &what)?,
            axis,
            limits: match (lower, upper) {
                (Some(a), Some(b)) if a < b && !continuous => Some((a, b)),
                _ => None,
            },
            effort: non_negative(lim, "limit", "effort", &what)?,
            velocity: non_negative(lim, "limit", "velocity", &what)?,
            damping: non_negative(dynamics, "dynamics", "damping", &what)?.unwrap_or(0.0),
            friction: non_negative(dynamics, "dynamics", "friction", &what)?.unwrap_or(0.0),
            mimic,
            name,
            kind,
            continuous,
        });
    }
    Ok(joints)
}

/// The depth-first visiting order `(link, joint that reaches it, fixed joints since the last moving one)` from the
/// single root, children in joint-name order.
type Order = Vec<(usize, Option<usize>, usize)>;

fn tree_order(names: &[String], joints: &[RawJoint]) -> Result<Order, DynamicsError> {
    let mut parent_joint: Vec<Option<usize>> = vec![None; names.len()];
    for (k, j) in joints.iter().enumerate() {
        if let Some(prev) = parent_joint[j.child].replace(k) {
            return Err(err(format!(
                "link `{}` has two parent joints (`{}` and `{}`): closed loops are not supported",
                names[j.child], joints[prev].name, j.name
            )));
        }
    }
    let roots: Vec<usize> = (0..names.len())
        .filter(|&l| parent_joint[l].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(err(
                "no root link: every link has a parent joint, so the joints form a closed loop",
            ))
        }
        many => {
            let list: Vec<&str> = many.iter().take(10).map(|&l| names[l].as_str()).collect();
            return Err(err(format!(
                "{} root links (links with no parent joint): {}{}; a URDF tree has exactly one",
                many.len(),
                list.join(", "),
                if many.len() > 10 { ", ..." } else { "" }
            )));
        }
    };
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); names.len()];
    for (k, j) in joints.iter().enumerate() {
        children[j.parent].push(k);
    }
    for c in &mut children {
        c.sort_by(|&a, &b| joints[a].name.cmp(&joints[b].name));
    }
    let mut order = Vec::with_capacity(names.len());
    let mut stack = vec![(root, None::<usize>, 0usize)];
    while let Some((link, via, depth)) = stack.pop() {
        order.push((link, via, depth));
        for &k in children[link].iter().rev() {
            let d = if joints[k].kind.is_none() {
                depth + 1
            } else {
                0
            };
            stack.push((joints[k].child, Some(k), d));
        }
    }
    if order.len() != names.len() {
        let mut reached = vec![false; names.len()];
        for &(l, _, _) in &order {
            reached[l] = true;
        }
        let lost: Vec<&str> = (0..names.len())
            .filter(|&l| !reached[l])
            .take(10)
            .map(|l| names[l].as_str())
            .collect();
        return Err(err(format!(
            "links not reachable from the root `{}` (their joints form a closed loop): {}",
            names[root],
            lost.join(", ")
        )));
    }
    Ok(order)
}

/// Resolves each moving `<mimic>` to the body of its source; refuses unknown or fixed sources and cycles.
fn couple_mimics(
    model: &mut Model,
    joints: &[RawJoint],
    body_of_joint: &HashMap<&str, usize>,
) -> Result<(), DynamicsError> {
    let hint = "(load with mimic = \"independent\" / --mimic independent to treat mimic joints as ordinary joints)";
    for j in joints.iter().filter(|j| j.kind.is_some()) {
        let Some((source, multiplier, offset)) = &j.mimic else {
            continue;
        };
        let body = body_of_joint[j.name.as_str()];
        let Some(&src) = body_of_joint.get(source.as_str()) else {
            let why = if joints.iter().any(|k| &k.name == source) {
                "a fixed joint"
            } else {
                "not a joint of this robot"
            };
            return Err(err(format!(
                "joint `{}` mimics `{}`, which is {why} {hint}",
                j.name,
                shorten(source)
            )));
        };
        model.joints[body].mimic = Some(Mimic {
            source: src,
            multiplier: *multiplier,
            offset: *offset,
        });
    }
    for start in 0..model.joints.len() {
        let mut b = start;
        for _ in 0..=model.joints.len() {
            match model.joints[b].mimic {
                None => break,
                Some(m) if m.source == start => {
                    return Err(err(format!(
                        "joint `{}` is in a cycle of mimic joints (each follows the next): no joint of the cycle has a position of its own {hint}",
                        model.joints[start].name
                    )))
                }
                Some(m) => b = m.source,
            }
        }
    }
    Ok(())
}

/// Refuses a mimic joint whose coupling, composed along its chain of mimic joints, has a multiplier or offset beyond
/// [`MAX_MIMIC`] (a chain of large gear ratios would otherwise overflow).
fn bound_mimics(model: &Model) -> Result<(), DynamicsError> {
    for (j, c) in model.joints.iter().zip(&model.topology().coordinates) {
        // Written so that a NaN (inf times a zero multiplier further up the chain) is refused too.
        let within = |x: f64| x.abs() <= MAX_MIMIC;
        if j.mimic.is_some() && !(within(c.multiplier) && within(c.offset)) {
            return Err(err(format!(
                "joint `{}`: its mimic coupling, composed along its chain of mimic joints, is q = {:e} q_source + {:e}, \
                 beyond the largest accepted multiplier and offset {MAX_MIMIC:e}",
                j.name, c.multiplier, c.offset
            )));
        }
    }
    Ok(())
}

/// A coordinate that moves no mass or inertia makes M singular: the inverse dynamics (M, C, G, RNEA, Jacobians) are
/// still defined, forward dynamics and simulation are not. Warned about here; [`Model::massless_coordinates`] lets
/// the simulator refuse it and ABA reports it.
fn warn_massless(model: &Model, warnings: &mut Vec<String>) {
    for k in model.massless_coordinates() {
        let j = model
            .coordinate_joints()
            .nth(k)
            .map_or("", |j| j.name.as_str());
        warnings.push(format!(
            "joint `{j}` moves no mass or inertia (the links below it are massless, or its own link's mass lies on its \
             axis): the inertia matrix is singular, \
             so forward dynamics (ABA) and simulation of this model are refused; M, C, G, RNEA and Jacobians are fine"
        ));
    }
}

/// What is physically wrong with a rotational inertia about the centre of mass, if anything: it must be positive
/// semi-definite and its principal moments must satisfy the triangle inequality (`I1 + I2 >= I3` for every
/// ordering), or no rigid body has it. Tolerances are relative to the largest moment.
fn inertia_problem(i: &Matrix3<f64>) -> Option<String> {
    let eig = i.symmetric_eigenvalues();
    let mut p = [eig[0], eig[1], eig[2]];
    p.sort_by(f64::total_cmp);
    let scale = p[0].abs().max(p[2].abs());
    if p[0] < -PSD_TOL * scale {
        return Some(format!(
            "the inertia tensor is not positive semi-definite (principal moments {:.6e}, {:.6e}, {:.6e})",
            p[0], p[1], p[2]
        ));
    }
    if p[0] + p[1] < p[2] - TRIANGLE_TOL * scale {
        return Some(format!(
            "the principal moments {:.6e}, {:.6e}, {:.6e} violate the triangle inequality I1 + I2 >= I3",
            p[0], p[1], p[2]
        ));
    }
    None
}
