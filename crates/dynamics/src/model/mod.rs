//! General kinematic trees with a fixed base: an immutable [`Model`] (validated once, `Send + Sync`) and a
//! preallocated [`Data`] workspace, in the style of Pinocchio.
//!
//! Body `i` is the link moved by joint `i`; fixed joints are merged into their moving parent (inertias combined
//! exactly). Joints are numbered depth-first over the tree, the children of a link in the order of their joint
//! names (urdfdom's and so Pinocchio's order), so that `parents[i] < i`. A mimic joint (`q_m = multiplier q_s +
//! offset`) is a body without a coordinate: `nbodies()` counts bodies, `nv()` independent coordinates, and the
//! algorithms run on the bodies and project through the mimic map when there is one.
//!
//! Algorithms: forward kinematics, RNEA, CRBA, ABA, Cholesky forward dynamics, the Christoffel Coriolis matrix,
//! `Mdot` and frame Jacobians (`crate::algorithms`).

pub mod dh;
pub mod factored;
pub mod spatial;
pub mod urdf;

use nalgebra::{Matrix3, Vector3};
use spatial::{Inertia, Transform};

/// Largest length an imported model may hold (m): every `<origin xyz>` component, centre-of-mass position and DH
/// `a`, `d` and centre of mass, in absolute value. Real manipulators stay below 100 m; with this bound and
/// [`MAX_MASS`] and [`MAX_INERTIA`], products like `m c c^T` stay below 1e20 and the algorithms cannot overflow
/// at states of ordinary size.
pub const MAX_LENGTH: f64 = 1e4;
/// Largest mass of one link an imported model may hold (kg).
pub const MAX_MASS: f64 = 1e9;
/// Largest component of a rotational inertia an imported model may hold (kg m^2), in absolute value.
pub const MAX_INERTIA: f64 = 1e12;
/// Largest multiplier and offset of a mimic coupling, in absolute value, after composing a chain of mimic joints
/// (`q_m = multiplier q_s + offset`, offset in rad or m).
pub const MAX_MIMIC: f64 = 1e6;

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
    /// URDF `<mimic>`: this joint follows another, `q = multiplier q_source + offset`, and has no coordinate of its
    /// own (`None` for an independent joint, and for every joint of a model imported with mimic joints treated as
    /// independent).
    pub mimic: Option<Mimic>,
}

/// A mimic coupling `q = multiplier q_source + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index (in [`Model::joints`]) of the joint followed.
    pub source: usize,
    /// `multiplier`.
    pub multiplier: f64,
    /// `offset` (rad or m).
    pub offset: f64,
}

/// Where a body's joint position comes from: `q_body = multiplier q[coordinate] + offset` (an independent joint:
/// multiplier 1, offset 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coordinate {
    /// Index into the model's coordinates (`0 .. nv`).
    pub index: usize,
    /// Factor on the coordinate.
    pub multiplier: f64,
    /// Offset added.
    pub offset: f64,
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
    /// Number of fixed joints between the body's own link and this frame (0 for the body's link).
    pub fixed_depth: usize,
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
    /// What the importer accepted but found questionable (physically inconsistent inertias, ignored `<mimic>` tags),
    /// one sentence each naming the link or joint; empty for a clean file.
    pub warnings: Vec<String>,
    /// Structural facts derived from `joints` (see [`Topology`]); kept current by [`Model::refresh`].
    topology: Topology,
}

/// Structural facts of a model's joints, derived once from them and read by the algorithms.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Topology {
    /// One past the last body of each body's subtree (depth-first numbering makes subtrees contiguous).
    pub subtree_end: Vec<usize>,
    /// Structure of each joint's transform (axis along a coordinate direction, kind of origin rotation), found by
    /// [`factored::classify`]: CRBA applies the transforms as elementary steps, and RNEA, gravity and ABA take the
    /// motion subspace of a joint about a coordinate axis as one entry.
    pub structure: Vec<factored::JointStructure>,
    /// `true` when every joint's parent is the joint before it (a serial chain): CRBA then writes every entry.
    pub chain: bool,
    /// Each body's coordinate (mimic chains resolved to the independent joint at their end).
    pub coordinates: Vec<Coordinate>,
    /// The body of each independent coordinate (`nv` entries, in coordinate order).
    pub free_bodies: Vec<usize>,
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
        // Independent joints get the coordinates 0, 1, ... in body order; a mimic joint resolves through its
        // source (chains and all) to one of them. Importers refuse cycles of mimic joints.
        let mut free_bodies = Vec::new();
        let mut index_of = vec![usize::MAX; n];
        for (b, j) in joints.iter().enumerate() {
            if j.mimic.is_none() {
                index_of[b] = free_bodies.len();
                free_bodies.push(b);
            }
        }
        let coordinates = (0..n)
            .map(|b| {
                let (mut body, mut mult, mut off) = (b, 1.0, 0.0);
                for _ in 0..=n {
                    match joints[body].mimic {
                        None => break,
                        Some(m) => {
                            // q_body = m q_source + o, composed with the outer map: mult (m q + o) + off.
                            off += mult * m.offset;
                            mult *= m.multiplier;
                            body = m.source;
                        }
                    }
                }
                Coordinate {
                    index: index_of[body].min(free_bodies.len().saturating_sub(1)),
                    multiplier: mult,
                    offset: off,
                }
            })
            .collect();
        Self {
            subtree_end,
            structure: joints.iter().map(factored::classify).collect(),
            chain: joints
                .iter()
                .enumerate()
                .all(|(i, j)| j.parent == i.checked_sub(1)),
            coordinates,
            free_bodies,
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
            warnings: Vec::new(),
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

    /// Number of degrees of freedom: the independent joints (mimic joints follow others and add none).
    pub fn nv(&self) -> usize {
        self.topology.free_bodies.len()
    }

    /// Number of moving bodies (one per moving joint, mimic joints included).
    pub fn nbodies(&self) -> usize {
        self.joints.len()
    }

    /// Whether some joint mimics another (the algorithms then work on the bodies and project onto the `nv`
    /// independent coordinates).
    pub fn has_mimic(&self) -> bool {
        self.nv() != self.nbodies()
    }

    /// The independent joints, in coordinate order (one per entry of `q`).
    pub fn coordinate_joints(&self) -> impl Iterator<Item = &Joint> {
        self.topology.free_bodies.iter().map(|&b| &self.joints[b])
    }

    /// Body positions from coordinates: `q_body = multiplier q[index] + offset` (`q`: nv, `out`: nbodies).
    pub fn expand_positions(&self, q: &[f64], out: &mut [f64]) {
        for (o, c) in out.iter_mut().zip(&self.topology.coordinates) {
            *o = c.multiplier * q[c.index] + c.offset;
        }
    }

    /// Body rates from coordinate rates (velocities or accelerations): `v_body = multiplier v[index]`.
    pub fn expand_rates(&self, v: &[f64], out: &mut [f64]) {
        for (o, c) in out.iter_mut().zip(&self.topology.coordinates) {
            *o = c.multiplier * v[c.index];
        }
    }

    /// Generalized forces on the coordinates from forces on the bodies: `tau[k] = sum_b multiplier_b tau_b` over
    /// the bodies of coordinate `k` (`G^T tau` with the mimic map `G`).
    pub fn project_forces(&self, tau: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (t, c) in tau.iter().zip(&self.topology.coordinates) {
            out[c.index] += c.multiplier * t;
        }
    }

    /// `G^T A G` of a row-major body matrix `a` (nbodies x nbodies) into `out` (nv x nv).
    pub fn project_matrix(&self, a: &[f64], out: &mut [f64]) {
        let (nb, nv) = (self.nbodies(), self.nv());
        out[..nv * nv].fill(0.0);
        let c = &self.topology.coordinates;
        for r in 0..nb {
            for s in 0..nb {
                out[c[r].index * nv + c[s].index] +=
                    c[r].multiplier * c[s].multiplier * a[r * nb + s];
            }
        }
    }

    /// `J G` of a row-major `rows x nbodies` matrix into `out` (`rows x nv`).
    pub fn project_columns(&self, a: &[f64], rows: usize, out: &mut [f64]) {
        let (nb, nv) = (self.nbodies(), self.nv());
        out[..rows * nv].fill(0.0);
        for (b, c) in self.topology.coordinates.iter().enumerate() {
            for r in 0..rows {
                out[r * nv + c.index] += c.multiplier * a[r * nb + b];
            }
        }
    }

    /// The coordinates (indices into `q`) that move no inertia: `M_kk(q) = 0` for every `q` (a zero row and
    /// column), so that forward dynamics is undefined. A joint moves no inertia when the bodies below its own carry
    /// no mass and no inertia and its own body has none along the joint's motion: no mass for a prismatic joint,
    /// no moment about the axis (`a . I_o a = 0`, `I_o` about the body origin, which is on the axis) for a
    /// revolute one, e.g. a point mass on the axis. A coordinate shared by mimic joints moves inertia when one of
    /// its joints does.
    pub fn massless_coordinates(&self) -> Vec<usize> {
        let n = self.nbodies();
        let mut below = vec![0.0; n];
        for b in (0..n).rev() {
            if let Some(p) = self.joints[b].parent {
                let own = &self.inertias[b];
                below[p] += below[b] + own.m + own.i.trace();
            }
        }
        let mut moves = vec![false; self.nv()];
        for (b, c) in self.topology.coordinates.iter().enumerate() {
            let (j, own) = (&self.joints[b], &self.inertias[b]);
            let along = match j.kind {
                JointType::Revolute => j.axis.dot(&(own.i * j.axis)),
                JointType::Prismatic => own.m,
            };
            if (below[b] > 0.0 || along > 0.0) && c.multiplier != 0.0 {
                moves[c.index] = true;
            }
        }
        (0..self.nv()).filter(|&k| !moves[k]).collect()
    }

    /// The default tool frame: the last frame on the deepest body (the most moving joints between it and the base;
    /// the last such body in joint order on a tie), and among that body's frames the one reached through the most
    /// fixed joints (the last on a tie): `tool0` on a UR arm, a hand on a humanoid's arm. `None` without bodies.
    pub fn default_tip(&self) -> Option<&str> {
        let mut depth = vec![0usize; self.nbodies()];
        for (i, j) in self.joints.iter().enumerate() {
            depth[i] = j.parent.map_or(1, |p| depth[p] + 1);
        }
        let body = (0..self.nbodies()).rev().max_by_key(|&b| (depth[b], b))?;
        self.frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.body == Some(body))
            .max_by_key(|(k, f)| (f.fixed_depth, *k))
            .map(|(_, f)| f.name.as_str())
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
    /// Joint torques, one per body (= nv without mimic joints), written by RNEA.
    pub tau: Vec<f64>,
    /// Composite inertias (CRBA: body frames; Coriolis matrix: world frame; gravity: mass and first moment only).
    pub composite: Vec<Inertia>,
    /// Composite inertia rates `dI/dt` in the world frame (Coriolis matrix).
    pub composite_rate: Vec<Inertia>,
    /// Joint motion subspaces `S_i` in world coordinates (Coriolis matrix).
    pub subspace: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Joint-space inertia of the bodies, row-major nbodies x nbodies (CRBA; its Cholesky factor after
    /// `forward_dynamics_cholesky`).
    pub mass: Vec<f64>,
    /// Articulated inertias (ABA).
    pub articulated: Vec<spatial::Articulated>,
    /// Articulated bias forces `(n, f)` (ABA).
    pub bias: Vec<spatial::Pair>,
    /// Coriolis matrix of the bodies, row-major nbodies x nbodies (`coriolis_matrix`).
    pub coriolis: Vec<f64>,
    /// `dM/dt` of the bodies, row-major nbodies x nbodies (`mass_matrix_dot`).
    pub mass_dot: Vec<f64>,
    /// Frame Jacobian over the bodies, row-major 6 x nbodies (`frame_jacobian`).
    pub jacobian: Vec<f64>,
    /// Scratch space (6 nbodies) for algorithms that need temporary joint-space vectors.
    pub scratch: Vec<f64>,
    /// Per joint `(U = IA S, D = S^T U, u = tau - S^T pA)` (ABA), `U` as `(n, f)`.
    pub u: Vec<(spatial::Pair, f64, f64)>,
    /// `(sin q_i, cos q_i)` of every body's joint position at the last `q`, computed two at a time
    /// ([`crate::trig::sin_cos2`]) before the forward pass of RNEA, gravity, ABA, CRBA, kinematics and the Coriolis
    /// matrix; [`crate::algorithms::jacobian::frame_jacobian_at`] fills the entries of the frame's support only.
    pub sin_cos: Vec<(f64, f64)>,
    /// Coordinate-space buffers of a model with mimic joints (empty otherwise).
    pub mimic: MimicWork,
}

/// Buffers for a model with mimic joints: the algorithms run on the bodies (every array of [`Data`] above holds
/// `nbodies` entries, `data.mass` is `nbodies x nbodies`) and the public functions expand their arguments here and
/// project their results here. All empty for a model without mimic joints.
#[derive(Debug, Clone, Default)]
pub struct MimicWork {
    /// Body positions `q_b = G q + o` (nbodies).
    pub q: Vec<f64>,
    /// Body velocities `G v` (nbodies).
    pub v: Vec<f64>,
    /// Body accelerations or torques (nbodies).
    pub a: Vec<f64>,
    /// Coordinate-space vector result (nv): `G^T tau_b`, or the forward-dynamics acceleration.
    pub tau: Vec<f64>,
    /// Coordinate-space matrix result (nv x nv, row-major): `G^T A G`, or the Cholesky factor of `G^T M G`.
    pub mat: Vec<f64>,
    /// Coordinate-space Jacobian (6 x nv, row-major): `J G`.
    pub jacobian: Vec<f64>,
}

impl Data {
    /// A workspace sized for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.nbodies();
        let zero = (Vector3::zeros(), Vector3::zeros());
        let mimic = if model.has_mimic() {
            let nv = model.nv();
            MimicWork {
                q: vec![0.0; n],
                v: vec![0.0; n],
                a: vec![0.0; n],
                tau: vec![0.0; nv],
                mat: vec![0.0; nv * nv],
                jacobian: vec![0.0; 6 * nv],
            }
        } else {
            MimicWork::default()
        };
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
            articulated: vec![spatial::Articulated::zero(); n],
            bias: vec![(Vector3::zeros(), Vector3::zeros()); n],
            u: vec![((Vector3::zeros(), Vector3::zeros()), 0.0, 0.0); n],
            sin_cos: vec![(0.0, 1.0); n],
            mimic,
        }
    }
}

/// `(sin q_i, cos q_i)` of every entry of `q` into `out` (same length), two entries at a time
/// ([`crate::trig::sin_cos2`]: the same values as one at a time, in fewer instructions).
pub(crate) fn sin_cos_all(q: &[f64], out: &mut [(f64, f64)]) {
    let mut pairs = q.chunks_exact(2);
    let mut outs = out.chunks_exact_mut(2);
    for (x, o) in (&mut pairs).zip(&mut outs) {
        let [a, b] = crate::trig::sin_cos2([x[0], x[1]]);
        o[0] = a;
        o[1] = b;
    }
    if let ([x], [o]) = (pairs.remainder(), outs.into_remainder()) {
        *o = crate::trig::sin_cos(*x);
    }
}

/// The transform from the parent body to body `i` at joint position `q`: the fixed `origin` followed by the joint's
/// own motion (rotation by `q` about the axis, or translation by `q` along it).
///
/// Axes along a coordinate direction (the usual URDF `0 0 1`, `1 0 0`, `0 -1 0`, ...) take a short path that mixes
/// two columns of the origin's rotation; other axes use Rodrigues' formula. Both are exact up to rounding.
#[inline(always)]
pub(crate) fn parent_from_body(j: &Joint, q: f64) -> Transform {
    parent_from_body_sc(j, q, || crate::trig::sin_cos(q))
}

/// [`parent_from_body`] with `(sin q, cos q)` from `sin_cos` (called only for a revolute joint about a coordinate
/// axis, the one path that uses it), e.g. a value of [`Data::sin_cos`] filled by [`sin_cos_all`].
#[inline(always)]
pub(crate) fn parent_from_body_sc(
    j: &Joint,
    q: f64,
    sin_cos: impl FnOnce() -> (f64, f64),
) -> Transform {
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
                    let (s, c) = sin_cos();
                    let s = s * sign;
                    // Constant column indices: with indices known only at run time the columns were written to
                    // memory at variable offsets and read back whole, a store-forwarding stall on every joint.
                    let rot = match (u, w) {
                        (0, 1) => mix_columns::<0, 1>(&o.rot, c, s),
                        (1, 2) => mix_columns::<1, 2>(&o.rot, c, s),
                        _ => mix_columns::<2, 0>(&o.rot, c, s),
                    };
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

/// `r` with columns `U` and `W` turned into each other: `col_U c + col_W s` and `col_W c - col_U s`.
#[inline(always)]
fn mix_columns<const U: usize, const W: usize>(r: &Matrix3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let mut rot = *r;
    for k in 0..3 {
        let (a, b) = (r[(k, U)], r[(k, W)]);
        rot[(k, U)] = a * c + b * s;
        rot[(k, W)] = b * c - a * s;
    }
    rot
}

/// Motion subspace `S` of the joint in the body frame: `(axis, 0)` or `(0, axis)`.
#[inline]
pub(crate) fn motion_subspace(j: &Joint) -> (Vector3<f64>, Vector3<f64>) {
    match j.kind {
        JointType::Revolute => (j.axis, Vector3::zeros()),
        JointType::Prismatic => (Vector3::zeros(), j.axis),
    }
}

/// `S x` for the joint of body `i`: its motion subspace times the rate `x`. For a revolute joint about a coordinate
/// axis (`S = (sign e_k, 0)`, [`factored::MotionKind::RevoluteAxis`]) one entry, built as a whole vector: an entry
/// written at an index known only at run time and read back with its neighbours stalls on store forwarding.
#[inline(always)]
pub(crate) fn subspace_times(model: &Model, i: usize, x: f64) -> spatial::Pair {
    match model.topology.structure[i].motion {
        factored::MotionKind::RevoluteAxis { k, sign } => {
            (along_axis(k, sign * x), Vector3::zeros())
        }
        _ => {
            let (sw, sv) = motion_subspace(&model.joints[i]);
            (sw * x, sv * x)
        }
    }
}

/// The body velocity `v_i = (w, u) = X v_p + S qd` from the parent's velocity in body coordinates `(w0, u0)`,
/// and the velocity product `c_i = v_i x (S qd)` of RNEA and ABA (for a joint about a coordinate axis, from two
/// entries of each vector).
#[inline(always)]
pub(crate) fn joint_velocity(
    model: &Model,
    i: usize,
    w0: &Vector3<f64>,
    u0: &Vector3<f64>,
    qd: f64,
) -> (spatial::Pair, spatial::Pair) {
    match model.topology.structure[i].motion {
        factored::MotionKind::RevoluteAxis { k, sign } => {
            let qd = sign * qd;
            let w = w0 + along_axis(k, qd);
            ((w, *u0), (cross_axis(k, &w, qd), cross_axis(k, u0, qd)))
        }
        _ => {
            let (sw, sv) = motion_subspace(&model.joints[i]);
            let (cw, cv) = (sw * qd, sv * qd);
            let (w, u) = (w0 + cw, u0 + cv);
            ((w, u), (w.cross(&cw), w.cross(&cv) + u.cross(&cw)))
        }
    }
}

/// `s e_k`.
#[inline(always)]
fn along_axis(k: usize, s: f64) -> Vector3<f64> {
    match k {
        0 => Vector3::new(s, 0.0, 0.0),
        1 => Vector3::new(0.0, s, 0.0),
        _ => Vector3::new(0.0, 0.0, s),
    }
}

/// `x x (s e_k)`: with `e_x`, `(0, s x_z, -s x_y)`; `e_y`, `(-s x_z, 0, s x_x)`; `e_z`, `(s x_y, -s x_x, 0)`.
#[inline(always)]
fn cross_axis(k: usize, x: &Vector3<f64>, s: f64) -> Vector3<f64> {
    match k {
        0 => Vector3::new(0.0, s * x.z, -s * x.y),
        1 => Vector3::new(-s * x.z, 0.0, s * x.x),
        _ => Vector3::new(s * x.y, -s * x.x, 0.0),
    }
}

/// `S^T f` for the joint of body `i` (a coordinate axis: one entry, read without indexing by a run-time `k`).
#[inline(always)]
pub(crate) fn project_at(model: &Model, i: usize, n: &Vector3<f64>, f: &Vector3<f64>) -> f64 {
    match model.topology.structure[i].motion {
        factored::MotionKind::RevoluteAxis { k, sign } => {
            sign * match k {
                0 => n.x,
                1 => n.y,
                _ => n.z,
            }
        }
        _ => project(&model.joints[i], n, f),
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
