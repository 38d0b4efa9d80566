//! armctl-dynamics: the equations of motion of serial robot arms.
//!
//! The plant is `M(q) q'' + C(q, q') q' + G(q) + F(q') = tau` with `q` the joint positions (n), `M` the joint-space
//! inertia (n x n, symmetric positive definite), `C` the Christoffel-consistent Coriolis matrix (so that
//! `Mdot - 2C` is skew-symmetric), `G` the generalized gravity and `F` joint friction.
//!
//! Every model implements [`Dynamics`]: an immutable model (`Send + Sync`, shared across threads) plus a
//! per-thread [`Dynamics::Workspace`] created once and reused, so that hot loops never allocate.
//! The closed-form thesis arm is [`planar2::Planar2`].
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod algorithms;
pub mod model;
pub mod perturb;
pub mod planar2;
pub mod sampling;
pub mod trig;
pub mod urdf_arm;

use nalgebra::{SMatrix, SVector};

/// The linear-algebra crate armctl's types come from, re-exported so that a user needs no version of their own.
pub use nalgebra;
pub use nalgebra::{DMatrix, DVector, Vector3};

/// Standard gravity `g0` as armctl uses it (m/s^2): 9.81, the thesis' value.
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Gravity for a robot whose base z axis points up: `(0, 0, -g0)` m/s^2, the default of URDF and DH robots.
pub const GRAVITY_Z_UP: Vector3<f64> = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY);

/// Joint-space vector of `N` entries.
pub type VecN<const N: usize> = SVector<f64, N>;
/// Joint-space `N x N` matrix.
pub type MatN<const N: usize> = SMatrix<f64, N, N>;

/// A stick figure of an arm: points (world frame) and the parent of each (`None`: the base).
pub type StickFigure = (Vec<[f64; 3]>, Vec<Option<usize>>);

/// The largest input file armctl reads (robot files, scenarios, sweep files, states files): 64 MiB.
pub const MAX_INPUT_BYTES: u64 = 64 << 20;

/// Reads the text file `path`, refusing what is not a regular file (a device such as `/dev/zero`, a folder, a
/// pipe) and files larger than [`MAX_INPUT_BYTES`], so that no input can make armctl read without end.
///
/// # Errors
/// The I/O error, or an `InvalidInput` error saying why the file is refused.
pub fn read_text(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::Read;
    let meta = std::fs::metadata(path)?;
    let refuse = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, why);
    if !meta.is_file() {
        return Err(refuse("not a regular file".into()));
    }
    let too_big = || {
        refuse(format!(
            "larger than the {} MiB armctl reads",
            MAX_INPUT_BYTES >> 20
        ))
    };
    if meta.len() > MAX_INPUT_BYTES {
        return Err(too_big());
    }
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(MAX_INPUT_BYTES + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > MAX_INPUT_BYTES {
        return Err(too_big());
    }
    Ok(text)
}

/// `x` as the shortest text that reads back exactly, in scientific notation when it is very large or very small
/// (`1e200`, `1e-300`, not 200 digits): for numbers quoted in error messages.
pub fn value_text(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && x != 0.0 && !(1e-5..1e15).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Errors of model construction and kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// A physical parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {}: {reason}", value_text(*.value))]
    InvalidParameter {
        /// Parameter name as it appears in scenario files.
        name: String,
        /// The offending value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
    /// A joint-space vector has the wrong length.
    #[error("`{name}` has {got} entries, the model has {expected} degrees of freedom")]
    Dimension {
        /// Which argument.
        name: String,
        /// The model's nv.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// No frame (link) of that name.
    #[error("no frame `{name}` in the model (frames: {known})")]
    UnknownFrame {
        /// The requested name.
        name: String,
        /// The frames the model has.
        known: String,
    },
    /// A DH table is invalid.
    #[error("DH table: {reason}")]
    Dh {
        /// What is wrong, naming the link and key.
        reason: String,
    },
    /// A URDF file is invalid or unsupported.
    #[error("URDF: {reason}")]
    Urdf {
        /// What is wrong, naming the element.
        reason: String,
    },
    /// A Cartesian point is outside the reachable workspace.
    #[error("point ({y:.6}, {z:.6}) m is out of reach: its distance {distance:.6} m from the base is outside [{min:.6}, {max:.6}] m")]
    Unreachable {
        /// First coordinate of the point in the arm's plane.
        y: f64,
        /// Second coordinate of the point in the arm's plane.
        z: f64,
        /// Distance of the point from the shoulder.
        distance: f64,
        /// Smallest reachable distance `|l1 - l2|`.
        min: f64,
        /// Largest reachable distance `l1 + l2`.
        max: f64,
    },
}

pub use model::JointType;

/// The model's own joint friction, per joint: `F_j(v) = viscous_j v_j + coulomb_j sgn_eps(v_j)` (see
/// [`viscous_coulomb`]). From the 2-link arm's `viscous`, `coulomb` and `coulomb_smoothing`, or URDF
/// `<dynamics damping friction>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFriction<const N: usize> {
    /// Viscous coefficients (N m s/rad).
    pub viscous: VecN<N>,
    /// Coulomb levels (N m).
    pub coulomb: VecN<N>,
    /// Smoothing velocity `eps` of the sign (rad/s); 0 selects the exact sign.
    pub smoothing: f64,
}

impl<const N: usize> JointFriction<N> {
    /// No friction.
    pub fn none() -> Self {
        Self {
            viscous: VecN::zeros(),
            coulomb: VecN::zeros(),
            smoothing: 0.0,
        }
    }

    /// The torque `F(v)` (N).
    #[inline]
    pub fn torque(&self, v: &VecN<N>) -> VecN<N> {
        VecN::from_fn(|j, _| {
            viscous_coulomb(self.viscous[j], self.coulomb[j], self.smoothing, v[j])
        })
    }
}

/// `sgn(v)` smoothed as `tanh(v / eps)` for `eps > 0`; the exact sign (0 at `v = 0`) for `eps = 0`.
#[inline]
pub fn smooth_sign(v: f64, eps: f64) -> f64 {
    if eps > 0.0 {
        (v / eps).tanh()
    } else if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// One joint's viscous + Coulomb friction `b v + Fc sgn_eps(v)` (the law every model and effect uses).
#[inline]
pub fn viscous_coulomb(b: f64, fc: f64, eps: f64, v: f64) -> f64 {
    if fc == 0.0 {
        b * v
    } else {
        b * v + fc * smooth_sign(v, eps)
    }
}

/// Equations of motion of an `N`-joint arm.
///
/// All quantities are in SI units, in the joint order of the model. Implementations must provide the
/// Christoffel-consistent Coriolis matrix: `Mdot(q, v) = C(q, v) + C(q, v)^T` and `C(q, x) y = C(q, y) x`.
pub trait Dynamics<const N: usize>: Send + Sync {
    /// Per-thread scratch space used by the algorithms (`()` for closed-form models).
    type Workspace: Send;

    /// A fresh workspace for this model (allocates; call once per thread).
    fn workspace(&self) -> Self::Workspace;

    /// A short name of the model (for reports).
    fn name(&self) -> &str;

    /// Joint kinds, in joint order.
    fn joint_kinds(&self) -> [JointType; N];

    /// Joint-space inertia `M(q)` (N x N, symmetric positive definite).
    fn mass_matrix(&self, ws: &mut Self::Workspace, q: &VecN<N>) -> MatN<N>;

    /// Christoffel-consistent Coriolis matrix `C(q, v)`: `C_kj = sum_i c_ijk(q) v_i` with
    /// `c_ijk = (d_i m_kj + d_j m_ki - d_k m_ij) / 2`.
    fn coriolis_matrix(&self, ws: &mut Self::Workspace, q: &VecN<N>, v: &VecN<N>) -> MatN<N>;

    /// Generalized gravity `G(q) = dU/dq` (N).
    fn gravity(&self, ws: &mut Self::Workspace, q: &VecN<N>) -> VecN<N>;

    /// The model's joint friction coefficients (see [`JointFriction`]).
    fn joint_friction(&self) -> JointFriction<N>;

    /// Joint friction torque `F(v)` (N), opposing the motion; zero for a frictionless model.
    fn friction(&self, v: &VecN<N>) -> VecN<N> {
        self.joint_friction().torque(v)
    }

    /// A stick figure of the arm at `q`, for drawing: points in the world frame and each point's parent index
    /// (`None`: the base). Default: the base and the tip.
    fn stick_figure(&self, ws: &mut Self::Workspace, q: &VecN<N>) -> StickFigure {
        let t = self.tip_position(ws, q);
        (vec![[0.0; 3], [t[0], t[1], t[2]]], vec![None, Some(0)])
    }

    /// The general tree model behind this one and its tool frame, for analyses that work on the tree itself
    /// (interval enclosures, frame Jacobians); `None` for closed-form models.
    fn tree(&self) -> Option<(&model::Model, &str)> {
        None
    }

    /// Joint names, in joint order (default `joint 1`, `joint 2`, ...).
    fn joint_names(&self) -> Vec<String> {
        (1..=N).map(|j| format!("joint {j}")).collect()
    }

    /// Potential energy `U(q)` with `dU/dq = G(q)` (J).
    fn potential_energy(&self, ws: &mut Self::Workspace, q: &VecN<N>) -> f64;

    /// World position of the tool point (end effector) (m).
    fn tip_position(&self, ws: &mut Self::Workspace, q: &VecN<N>) -> Vector3<f64>;

    /// Nonlinear effects `C(q, v) v + G(q)` (N).
    fn nonlinear_effects(&self, ws: &mut Self::Workspace, q: &VecN<N>, v: &VecN<N>) -> VecN<N> {
        self.coriolis_matrix(ws, q, v) * v + self.gravity(ws, q)
    }

    /// Inverse dynamics `tau = M(q) a + C(q, v) v + G(q) + F(v)` (N).
    fn inverse_dynamics(
        &self,
        ws: &mut Self::Workspace,
        q: &VecN<N>,
        v: &VecN<N>,
        a: &VecN<N>,
    ) -> VecN<N> {
        self.mass_matrix(ws, q) * a + self.nonlinear_effects(ws, q, v) + self.friction(v)
    }

    /// Forward dynamics `a = M(q)^-1 (tau - C(q, v) v - G(q) - F(v))` (N).
    ///
    /// Returns a vector of NaN if `M(q)` is not positive definite (only possible for an invalid model);
    /// the simulator reports non-finite states as errors.
    fn forward_dynamics(
        &self,
        ws: &mut Self::Workspace,
        q: &VecN<N>,
        v: &VecN<N>,
        tau: &VecN<N>,
    ) -> VecN<N> {
        let m = self.mass_matrix(ws, q);
        let rhs = tau - self.nonlinear_effects(ws, q, v) - self.friction(v);
        match m.cholesky() {
            Some(ch) => ch.solve(&rhs),
            None => VecN::<N>::from_element(f64::NAN),
        }
    }

    /// Kinetic energy `v^T M(q) v / 2` (J).
    fn kinetic_energy(&self, ws: &mut Self::Workspace, q: &VecN<N>, v: &VecN<N>) -> f64 {
        0.5 * v.dot(&(self.mass_matrix(ws, q) * v))
    }
}
