//! A URDF (or any [`Model`]) arm behind the [`Dynamics`] trait, with the joint count `N` fixed at compile time.
//!
//! The workspace is the model's [`Data`]; every call runs the corresponding algorithm (CRBA for `M`, RNEA for `G`
//! and `C v + G`, the world-frame O(n^2) Coriolis pass for `C`, nle + CRBA + Cholesky for forward dynamics, ABA as its fallback). Friction is URDF `<dynamics>`: viscous
//! `damping * v` plus Coulomb `friction * tanh(v / eps)` (`eps = coulomb_smoothing`; 0 selects `sign(v)`).

use crate::algorithms::aba::{aba, forward_dynamics_cholesky};
use crate::algorithms::coriolis::coriolis_matrix;
use crate::algorithms::crba::crba;
use crate::algorithms::kinematics::{forward_kinematics, frame_pose};
use crate::algorithms::rnea::{gravity, nonlinear_effects};
use crate::model::{Data, JointType, Model};
use crate::{Dynamics, DynamicsError, MatN, VecN};
use nalgebra::Vector3;

/// A general arm with `N` joints.
#[derive(Debug, Clone)]
pub struct UrdfArm<const N: usize> {
    model: Model,
    tip: String,
    coulomb_smoothing: f64,
    /// `(coordinate, multiplier, damping, friction)` of every body with friction.
    friction_terms: Vec<(usize, f64, f64, f64)>,
}

const LEN: &str = "lengths are fixed by N, checked at construction";

impl<const N: usize> UrdfArm<N> {
    /// Wraps `model` with its default tip ([`Model::default_tip`]) and the exact Coulomb sign; then
    /// [`Self::with_tip`] and [`Self::with_coulomb_smoothing`] change them.
    ///
    /// ```
    /// use armctl_dynamics::{model::urdf, urdf_arm::UrdfArm, Dynamics, VecN};
    /// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/urdf/ur5.urdf");
    /// let model = urdf::parse_file(path.as_ref(), armctl_dynamics::GRAVITY_Z_UP, &Default::default())?;
    /// let arm = UrdfArm::<6>::from_model(model)?.with_tip("tool0")?.with_coulomb_smoothing(1e-3)?;
    /// let mut ws = arm.workspace();
    /// let m = arm.mass_matrix(&mut ws, &VecN::<6>::zeros());
    /// assert!((m - m.transpose()).norm() < 1e-12 && m[(0, 0)] > 0.0);
    /// assert!(arm.clone().with_tip("no_such_frame").is_err());
    /// assert!(arm.with_coulomb_smoothing(-1.0).is_err());
    /// # Ok::<(), armctl_dynamics::DynamicsError>(())
    /// ```
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn from_model(model: Model) -> Result<Self, DynamicsError> {
        Self::new(model, None, 0.0)
    }

    /// The same arm with the tool frame `tip`.
    ///
    /// # Errors
    /// [`DynamicsError::UnknownFrame`] when the model has no frame `tip`.
    pub fn with_tip(mut self, tip: &str) -> Result<Self, DynamicsError> {
        self.model.frame_or_err(tip)?;
        self.tip = tip.to_string();
        Ok(self)
    }

    /// The same arm with Coulomb friction smoothed as `tanh(v / eps)` (rad/s; 0: the exact sign).
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] for a negative or non-finite `eps`.
    pub fn with_coulomb_smoothing(mut self, eps: f64) -> Result<Self, DynamicsError> {
        if !(eps >= 0.0 && eps.is_finite()) {
            return Err(DynamicsError::InvalidParameter {
                name: "coulomb_smoothing".into(),
                value: eps,
                reason: "must be a finite number >= 0".into(),
            });
        }
        self.coulomb_smoothing = eps;
        Ok(self)
    }

    /// Wraps `model`; `tip` names the tool frame (default: [`Model::default_tip`], the last frame on the deepest
    /// body).
    ///
    /// # Errors
    /// [`DynamicsError::Dimension`] when the model does not have `N` independent coordinates;
    /// [`DynamicsError::UnknownFrame`] for an unknown tip; [`DynamicsError::Urdf`] naming the joint when a
    /// coordinate moves no mass or inertia (M singular: the arm cannot be simulated).
    pub fn new(
        model: Model,
        tip: Option<&str>,
        coulomb_smoothing: f64,
    ) -> Result<Self, DynamicsError> {
        if model.nv() != N {
            return Err(DynamicsError::Dimension {
                name: "robot joints".into(),
                expected: N,
                got: model.nv(),
            });
        }
        if let Some(&k) = model.massless_coordinates().first() {
            let name = model
                .coordinate_joints()
                .nth(k)
                .map_or("", |j| j.name.as_str());
            return Err(DynamicsError::Urdf {
                reason: format!(
                    "joint `{name}` moves no mass or inertia (the links below it are massless, or its own link's mass \
                     lies on its axis): M(q) is singular, \
                     so the robot cannot be simulated; give its links mass or make the joint fixed"
                ),
            });
        }
        let tip = match tip {
            Some(t) => {
                model.frame_or_err(t)?;
                t.to_string()
            }
            None => model.default_tip().unwrap_or_default().to_string(),
        };
        let friction_terms = model
            .joints
            .iter()
            .zip(&model.topology().coordinates)
            .filter(|(j, _)| j.damping != 0.0 || j.friction != 0.0)
            .map(|(j, c)| (c.index, c.multiplier, j.damping, j.friction))
            .collect();
        Ok(Self {
            model,
            tip,
            coulomb_smoothing,
            friction_terms,
        })
    }

    /// The wrapped model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Parents of the [`UrdfArm::skeleton`] points: the base (index 0) has none, joint `i` (index `i + 1`) hangs from
    /// its parent joint or the base, the tip (last index) from its body's joint.
    pub fn skeleton_parents(&self) -> Vec<Option<usize>> {
        let mut p = vec![None];
        for j in &self.model.joints {
            p.push(Some(j.parent.map_or(0, |k| k + 1)));
        }
        let tip_body = self.model.frame(&self.tip).and_then(|f| f.body);
        p.push(Some(tip_body.map_or(0, |b| b + 1)));
        p
    }

    /// World positions of the base, of every joint origin (in model order, mimic joints included) and of the tip at
    /// `q`: a stick figure of the arm, `nbodies + 2` points.
    pub fn skeleton(&self, ws: &mut Data, q: &VecN<N>) -> Vec<[f64; 3]> {
        forward_kinematics(&self.model, ws, q.as_slice()).expect(LEN);
        let mut pts = vec![[0.0; 3]];
        for x in &ws.world_from_body {
            pts.push([x.pos[0], x.pos[1], x.pos[2]]);
        }
        let tip = frame_pose(&self.model, ws, &self.tip).map_or(Vector3::zeros(), |p| p.pos);
        pts.push([tip[0], tip[1], tip[2]]);
        pts
    }

    /// The tool frame's name.
    pub fn tip(&self) -> &str {
        &self.tip
    }
}

fn square<const N: usize>(row_major: &[f64]) -> MatN<N> {
    MatN::<N>::from_row_slice(&row_major[..N * N])
}

impl<const N: usize> Dynamics<N> for UrdfArm<N> {
    type Workspace = Data;

    fn workspace(&self) -> Data {
        Data::new(&self.model)
    }

    fn name(&self) -> &str {
        &self.model.name
    }

    fn joint_kinds(&self) -> [JointType; N] {
        let b = &self.model.topology().free_bodies;
        std::array::from_fn(|i| self.model.joints[b[i]].kind)
    }

    fn mass_matrix(&self, ws: &mut Data, q: &VecN<N>) -> MatN<N> {
        square::<N>(crba(&self.model, ws, q.as_slice()).expect(LEN))
    }

    fn coriolis_matrix(&self, ws: &mut Data, q: &VecN<N>, v: &VecN<N>) -> MatN<N> {
        square::<N>(coriolis_matrix(&self.model, ws, q.as_slice(), v.as_slice()).expect(LEN))
    }

    fn gravity(&self, ws: &mut Data, q: &VecN<N>) -> VecN<N> {
        VecN::<N>::from_column_slice(gravity(&self.model, ws, q.as_slice()).expect(LEN))
    }

    fn nonlinear_effects(&self, ws: &mut Data, q: &VecN<N>, v: &VecN<N>) -> VecN<N> {
        VecN::<N>::from_column_slice(
            nonlinear_effects(&self.model, ws, q.as_slice(), v.as_slice()).expect(LEN),
        )
    }

    /// Per coordinate: viscous `sum_b multiplier_b^2 damping_b`, Coulomb `sum_b |multiplier_b| friction_b` over its
    /// bodies (exact for one body per coordinate, and for Coulomb friction with `sign`).
    fn joint_friction(&self) -> crate::JointFriction<N> {
        let (mut viscous, mut coulomb) = (VecN::<N>::zeros(), VecN::<N>::zeros());
        for &(k, m, d, f) in &self.friction_terms {
            viscous[k] += m * m * d;
            coulomb[k] += m.abs() * f;
        }
        crate::JointFriction {
            viscous,
            coulomb,
            smoothing: self.coulomb_smoothing,
        }
    }

    #[inline]
    fn friction(&self, v: &VecN<N>) -> VecN<N> {
        let mut out = VecN::<N>::zeros();
        for &(k, m, d, f) in &self.friction_terms {
            out[k] += m * crate::viscous_coulomb(d, f, self.coulomb_smoothing, m * v[k]);
        }
        out
    }

    fn joint_names(&self) -> Vec<String> {
        self.model
            .coordinate_joints()
            .map(|j| j.name.clone())
            .collect()
    }

    fn tree(&self) -> Option<(&Model, &str)> {
        Some((&self.model, &self.tip))
    }

    /// The base, every joint origin (model order) and the tip.
    fn stick_figure(&self, ws: &mut Data, q: &VecN<N>) -> crate::StickFigure {
        (self.skeleton(ws, q), self.skeleton_parents())
    }

    fn potential_energy(&self, ws: &mut Data, q: &VecN<N>) -> f64 {
        forward_kinematics(&self.model, ws, q.as_slice()).expect(LEN);
        let mut first_moment = Vector3::zeros();
        for (i, inertia) in self.model.inertias.iter().enumerate() {
            let x = &ws.world_from_body[i];
            first_moment += x.pos * inertia.m + x.rot * inertia.h;
        }
        -self.model.gravity.dot(&first_moment)
    }

    fn tip_position(&self, ws: &mut Data, q: &VecN<N>) -> Vector3<f64> {
        forward_kinematics(&self.model, ws, q.as_slice()).expect(LEN);
        frame_pose(&self.model, ws, &self.tip).map_or(Vector3::zeros(), |p| p.pos)
    }

    fn forward_dynamics(&self, ws: &mut Data, q: &VecN<N>, v: &VecN<N>, tau: &VecN<N>) -> VecN<N> {
        let net = tau - self.friction(v);
        let (q, v, net) = (q.as_slice(), v.as_slice(), net.as_slice());
        // nle, CRBA and a Cholesky solve: 17-21 % faster than ABA on planar2, the UR5 and the Panda (criterion
        // groups `fd_cholesky` and `aba`). ABA takes over if M is not numerically positive definite, which a
        // validated model never gives, so that this never panics.
        match forward_dynamics_cholesky(&self.model, ws, q, v, net) {
            Ok(a) => VecN::<N>::from_column_slice(a),
            Err(_) => VecN::<N>::from_column_slice(aba(&self.model, ws, q, v, net).expect(LEN)),
        }
    }
}
