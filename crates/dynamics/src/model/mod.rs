//! General kinematic trees with a fixed base: an immutable [`Model`] (validated once, `Send + Sync`) and a
//! preallocated [`Data`] workspace, in the style of Pinocchio.
//!
//! Body `i` is the link moved by joint `i`; fixed joints are merged into their moving parent (inertias combined
//! exactly). Joints are numbered depth-first over the tree, children in the order the file lists them, so that
//! `parents[i] < i`.
//!
//! Algorithms: forward kinematics, RNEA, CRBA, ABA, Cholesky forward dynamics, the Christoffel Coriolis matrix,
//! `Mdot` and frame Jacobians (`crate::algorithms`).

pub mod dh;
pub mod factored;
pub mod spatial;
pub mod urdf;

use nalgebra::Vector3;
use spatial::{Inertia, Transform};

/// Joint types that move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    /// Rotation about `axis` (URDF `revolute` and `continuous`).
    Revolute,
    /// Translation along `axis`.
    Prismatic,
}

/// A moving joint and the body it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointType,
    /// `true` for URDF `continuous` joints.
    pub continuous: bool,
    /// Unit axis in the joint frame (= the child body frame).
    pub axis: Vector3<f64>,
    /// Parent joint (body), `None` for the base.
    pub parent: Option<usize>,
    /// Transform from the parent body frame to this joint's frame at `q = 0`.
    pub origin: Transform,
    /// Position limits `(lower, upper)` when given with `lower < upper`.
    pub limits: Option<(f64, f64)>,
    /// Effort limit (N m or N), when given.
    pub effort: Option<f64>,
    /// Velocity limit, when given.
    pub velocity: Option<f64>,
    /// URDF `<dynamics damping>` (viscous friction).
    pub damping: f64,
    /// URDF `<dynamics friction>` (Coulomb friction).
    pub friction: f64,
}

/// A named frame attached to a body (every URDF link is one).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Link name.
    pub name: String,
    /// The body it moves with, `None` for the base.
    pub body: Option<usize>,
    /// Pose of the frame in the body frame.
    pub offset: Transform,
}

/// An immutable multibody model.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Robot name.
    pub name: String,
    /// Moving joints, depth-first.
    pub joints: Vec<Joint>,
    /// Inertia of each body in its own frame (fixed children merged).
    pub inertias: Vec<Inertia>,
    /// Named frames.
    pub frames: Vec<Frame>,
    /// Gravity in the world (base) frame (m/s^2).
    pub gravity: Vector3<f64>,
    /// Structural facts derived from `joints` (see [`Topology`]); kept current by [`Model::refresh`].
    topology: Topology,
}

/// Structural facts of a model's joints, derived once from them and read by the algorithms.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Topology {
    /// One past the last body of each body's subtree (depth-first numbering makes subtrees contiguous).
    pub subtree_end: Vec<usize>,
    /// Structure of each joint's transform (axis along a coordinate direction, kind of origin rotation), found by
    /// [`factored::classify`] and used by CRBA.
    pub structure: Vec<factored::JointStructure>,
    /// `true` when every joint's parent is the joint before it (a serial chain): CRBA then writes every entry.
    pub chain: bool,
}

impl Topology {
    fn of(joints: &[Joint]) -> Self {
        let n = joints.len();
        let mut subtree_end: Vec<usize> = (1..=n).collect();
        for i in (0..n).rev() {
            if let Some(p) = joints[i].parent {
                subtree_end[p] = subtree_end[p].max(subtree_end[i]);
            }
        }
        Self {
            subtree_end,
            structure: joints.iter().map(factored::classify).collect(),
            chain: joints
                .iter()
                .enumerate()
                .all(|(i, j)| j.parent == i.checked_sub(1)),
        }
    }
}

impl Model {
    /// A model with no body yet (the importers add joints, inertias and frames, then [`Model::refresh`]).
    pub(crate) fn empty(name: String, gravity: Vector3<f64>) -> Self {
        Self {
            name,
            joints: Vec::new(),
            inertias: Vec::new(),
            frames: Vec::new(),
            gravity,
            topology: Topology::default(),
        }
    }

    /// Recomputes the [`Topology`] from `joints`: call it after editing the joints (their parents, axes or origin
    /// rotations).
    pub fn refresh(&mut self) {
        self.topology = Topology::of(&self.joints);
    }

    /// The structural facts of the joints.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        self.joints.len()
    }

    /// The frame called `name`.
    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.frames.iter().find(|f| f.name == name)
    }

    /// The frame called `name`, or an error listing the frames there are.
    ///
    /// # Errors
    /// [`crate::DynamicsError::UnknownFrame`].
    pub fn frame_or_err(&self, name: &str) -> Result<&Frame, crate::DynamicsError> {
        self.frame(name)
            .ok_or_else(|| crate::DynamicsError::UnknownFrame {
                name: name.to_string(),
                known: self
                    .frames
                    .iter()
                    .map(|f| f.name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Total mass of the moving bodies (kg).
    pub fn mass(&self) -> f64 {
        self.inertias.iter().map(|i| i.m).sum()
    }
}

/// Workspace of the algorithms; `Data::new` allocates, the algorithms never do.
#[derive(Debug, Clone)]
pub struct Data {
    /// Parent-to-body transform of each body at the last `q` (written by every algorithm but CRBA).
    pub parent_from_body: Vec<Transform>,
    /// World pose of each body (written by [`crate::algorithms::kinematics::forward_kinematics`]).
    pub world_from_body: Vec<Transform>,
    /// Spatial velocity `(w, v)` of each body in its frame (RNEA).
    pub vel: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Spatial acceleration of each body in its frame (RNEA; gravity entered as base acceleration).
    pub acc: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Spatial force on each body in its frame (RNEA).
    pub force: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Joint torques (nv), written by RNEA.
    pub tau: Vec<f64>,
    /// Composite inertias (CRBA: body frames; Coriolis matrix: world frame; gravity: mass and first moment only).
    pub composite: Vec<Inertia>,
    /// Composite inertia rates `dI/dt` in the world frame (Coriolis matrix).
    pub composite_rate: Vec<Inertia>,
    /// Joint motion subspaces `S_i` in world coordinates (Coriolis matrix).
    pub subspace: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Joint-space inertia, row-major nv x nv (CRBA; its Cholesky factor after `forward_dynamics_cholesky`).
    pub mass: Vec<f64>,
    /// Articulated inertias (ABA).
    pub articulated: Vec<nalgebra::Matrix6<f64>>,
    /// Articulated bias forces (ABA).
    pub bias: Vec<nalgebra::Vector6<f64>>,
    /// Coriolis matrix, row-major nv x nv (`coriolis_matrix`).
    pub coriolis: Vec<f64>,
    /// `dM/dt`, row-major nv x nv (`mass_matrix_dot`).
    pub mass_dot: Vec<f64>,
    /// Frame Jacobian, row-major 6 x nv (`frame_jacobian`).
    pub jacobian: Vec<f64>,
    /// Scratch space (6 nv) for algorithms that need temporary joint-space vectors.
    pub scratch: Vec<f64>,
    /// Per joint `(U = IA S, D = S^T U, u = tau - S^T pA)` (ABA).
    pub u: Vec<(nalgebra::Vector6<f64>, f64, f64)>,
}

impl Data {
    /// A workspace sized for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.nv();
        let zero = (Vector3::zeros(), Vector3::zeros());
        Self {
            parent_from_body: vec![Transform::identity(); n],
            world_from_body: vec![Transform::identity(); n],
            vel: vec![zero; n],
            acc: vec![zero; n],
            force: vec![zero; n],
            tau: vec![0.0; n],
            composite: vec![Inertia::zero(); n],
            composite_rate: vec![Inertia::zero(); n],
            subspace: vec![zero; n],
            mass: vec![0.0; n * n],
            coriolis: vec![0.0; n * n],
            mass_dot: vec![0.0; n * n],
            jacobian: vec![0.0; 6 * n],
            scratch: vec![0.0; 6 * n],
            articulated: vec![nalgebra::Matrix6::zeros(); n],
            bias: vec![nalgebra::Vector6::zeros(); n],
            u: vec![(nalgebra::Vector6::zeros(), 0.0, 0.0); n],
        }
    }
}

/// The transform from the parent body to body `i` at joint position `q`: the fixed `origin` followed by the joint's
/// own motion (rotation by `q` about the axis, or translation by `q` along it).
///
/// Axes along a coordinate direction (the usual URDF `0 0 1`, `1 0 0`, `0 -1 0`, ...) take a short path that mixes
/// two columns of the origin's rotation; other axes use Rodrigues' formula. Both are exact up to rounding.
#[inline(always)]
pub(crate) fn parent_from_body(j: &Joint, q: f64) -> Transform {
    let o = &j.origin;
    match j.kind {
        JointType::Prismatic => Transform {
            rot: o.rot,
            pos: o.pos + o.rot * (j.axis * q),
        },
        JointType::Revolute => {
            let a = &j.axis;
            // (first, second) columns rotated into each other, in the order of a right-handed turn.
            let plane = if a.x == 0.0 && a.y == 0.0 {
                Some((0, 1, a.z))
            } else if a.y == 0.0 && a.z == 0.0 {
                Some((1, 2, a.x))
            } else if a.x == 0.0 && a.z == 0.0 {
                Some((2, 0, a.y))
            } else {
                None
            };
            match plane {
                Some((u, w, sign)) if sign.abs() == 1.0 => {
                    let (s, c) = crate::trig::sin_cos(q);
                    let s = s * sign;
                    let (cu, cw) = (o.rot.column(u).into_owned(), o.rot.column(w).into_owned());
                    let mut rot = o.rot;
                    rot.set_column(u, &(cu * c + cw * s));
                    rot.set_column(w, &(cw * c - cu * s));
                    Transform { rot, pos: o.pos }
                }
                _ => Transform {
                    rot: o.rot * spatial::axis_angle(a, q),
                    pos: o.pos,
                },
            }
        }
    }
}

/// Motion subspace `S` of the joint in the body frame: `(axis, 0)` or `(0, axis)`.
#[inline]
pub(crate) fn motion_subspace(j: &Joint) -> (Vector3<f64>, Vector3<f64>) {
    match j.kind {
        JointType::Revolute => (j.axis, Vector3::zeros()),
        JointType::Prismatic => (Vector3::zeros(), j.axis),
    }
}

/// `S^T f`: the component of the force `(n, f)` (body frame) along the joint's motion subspace.
#[inline(always)]
pub(crate) fn project(j: &Joint, n: &Vector3<f64>, f: &Vector3<f64>) -> f64 {
    match j.kind {
        JointType::Revolute => j.axis.dot(n),
        JointType::Prismatic => j.axis.dot(f),
    }
}
