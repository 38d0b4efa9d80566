//! The planar 2-link elbow arm in closed form (the thesis arm, Table 5.1).
//!
//! Geometry: the arm moves in the world y-z plane, gravity acts along -z. `q1` is measured from the horizontal
//! y axis, `q2` is the elbow angle relative to link 1. With `c1 = cos q1`, `c12 = cos(q1 + q2)` and so on:
//!
//! * tip: `y = l1 c1 + l2 c12`, `z = l1 s1 + l2 s12`;
//! * inertia: `M = [[p1 + 2 p2 c2, p3 + p2 c2], [p3 + p2 c2, p3]]` with
//!   `p1 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2`, `p2 = m2 l1 lc2`, `p3 = m2 lc2^2 + I2`;
//! * Coriolis (Christoffel): `C = p2 s2 [[-v2, -(v1 + v2)], [v1, 0]]`;
//! * gravity: `G = g [(m1 lc1 + m2 l1) c1 + m2 lc2 c12, m2 lc2 c12]`.
//!
//! This is both the fast path for the thesis scenario and the test oracle for the general engine.

use crate::{Dynamics, DynamicsError, JointType, MatN, VecN};
use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Longest plausible link length or centre-of-mass distance (m): beyond it a value is a unit mistake or a typo
/// (and products such as `m l^2` lose every digit).
pub const MAX_LENGTH_M: f64 = 1e3;
/// Heaviest plausible link (kg).
pub const MAX_MASS_KG: f64 = 1e6;
/// Largest plausible rotational inertia about a centre of mass (kg m^2).
pub const MAX_INERTIA: f64 = 1e6;
/// Largest plausible gravitational acceleration (m/s^2), about 100 times the Earth's.
pub const MAX_GRAVITY: f64 = 1e3;

/// Physical parameters of the planar 2-link arm (SI units). Defaults: the thesis's Table 5.1.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Planar2Params {
    /// Length of link 1 (m).
    pub l1: f64,
    /// Length of link 2 (m).
    pub l2: f64,
    /// Distance from joint 1 to the centre of mass of link 1 (m).
    pub lc1: f64,
    /// Distance from joint 2 to the centre of mass of link 2 (m).
    pub lc2: f64,
    /// Mass of link 1 (kg).
    pub m1: f64,
    /// Mass of link 2 (kg).
    pub m2: f64,
    /// Moment of inertia of link 1 about its centre of mass, normal to the plane (kg m^2).
    pub i1: f64,
    /// Moment of inertia of link 2 about its centre of mass, normal to the plane (kg m^2).
    pub i2: f64,
    /// Gravitational acceleration, acting along -z (m/s^2).
    pub g: f64,
    /// Viscous friction coefficients per joint (N m s/rad).
    pub viscous: [f64; 2],
    /// Coulomb friction levels per joint (N m).
    pub coulomb: [f64; 2],
    /// Velocity scale of the smooth Coulomb model `Fc tanh(v / eps)` (rad/s); 0 selects the exact `Fc sign(v)`.
    pub coulomb_smoothing: f64,
}

impl Default for Planar2Params {
    fn default() -> Self {
        Self {
            l1: 0.25,
            l2: 0.16,
            lc1: 0.2,
            lc2: 0.14,
            m1: 9.5,
            m2: 5.0,
            i1: 4.3e-3,
            i2: 6.1e-3,
            g: 9.8,
            viscous: [0.0; 2],
            coulomb: [0.0; 2],
            coulomb_smoothing: 0.0,
        }
    }
}

/// Which of the two inverse-kinematics solutions to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ElbowBranch {
    /// `q2 > 0` (the thesis's branch).
    #[default]
    ElbowDown,
    /// `q2 < 0`.
    ElbowUp,
}

/// Sines and cosines of a configuration: `q1`, `q2` and `q1 + q2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig {
    /// `sin q1`.
    pub s1: f64,
    /// `cos q1`.
    pub c1: f64,
    /// `sin q2`.
    pub s2: f64,
    /// `cos q2`.
    pub c2: f64,
    /// `sin(q1 + q2)`.
    pub s12: f64,
    /// `cos(q1 + q2)`.
    pub c12: f64,
}

impl Trig {
    /// One two-lane `sin_cos2` call; `q1 + q2` by the addition formulas.
    #[inline(always)]
    pub fn new(q: &Vector2<f64>) -> Self {
        let [(s1, c1), (s2, c2)] = crate::trig::sin_cos2([q[0], q[1]]);
        Self {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 + c1 * s2,
            c12: c1 * c2 - s1 * s2,
        }
    }
}

/// Workspace of [`Planar2`]: the trigonometry of the last configuration seen, so that the controller's and the
/// plant's evaluations at the same `q` share it. Keyed by the exact value of `q`, so it never goes stale.
#[derive(Debug, Clone, Copy)]
pub struct Planar2Workspace {
    key: [f64; 2],
    trig: Trig,
}

impl Default for Planar2Workspace {
    fn default() -> Self {
        Self {
            key: [f64::NAN; 2],
            trig: Trig::new(&Vector2::zeros()),
        }
    }
}

impl Planar2Workspace {
    /// The trigonometry of `q`, computed only when `q` differs from the last call's.
    ///
    /// Inlined, and a new value is returned as computed rather than read back from the workspace: stored field by
    /// field and read straight back in wider pieces, it stalled on store forwarding (`bench sim` of the thesis run,
    /// dev profile: 3.14 -> 2.97 ms).
    #[inline(always)]
    pub fn trig(&mut self, q: &Vector2<f64>) -> Trig {
        if self.key[0] != q[0] || self.key[1] != q[1] {
            let t = Trig::new(q);
            self.key = [q[0], q[1]];
            self.trig = t;
            return t;
        }
        self.trig
    }
}

/// The closed-form planar 2-link arm, validated once at construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Planar2 {
    params: Planar2Params,
    p1: f64,
    p2: f64,
    p3: f64,
    g1: f64,
    g2: f64,
}

fn check(name: &str, value: f64, ok: bool, reason: &str) -> Result<(), DynamicsError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(DynamicsError::InvalidParameter {
            name: name.to_string(),
            value,
            reason: reason.to_string(),
        })
    }
}

impl Planar2 {
    /// Builds the model from physical parameters.
    ///
    /// # Errors
    /// [`DynamicsError::InvalidParameter`] when a length or mass is not positive, an inertia or friction
    /// coefficient is negative, a value is not finite or beyond its plausible range ([`MAX_LENGTH_M`],
    /// [`MAX_MASS_KG`], [`MAX_INERTIA`], [`MAX_GRAVITY`]), or `M(q)` would be singular for some `q`.
    pub fn new(params: Planar2Params) -> Result<Self, DynamicsError> {
        let p = &params;
        let (len, mass, inertia) = (
            format!("must be positive and at most {MAX_LENGTH_M} m"),
            format!("must be positive and at most {MAX_MASS_KG} kg"),
            format!("must be in [0, {MAX_INERTIA}] kg m^2"),
        );
        let lc = format!("must be in [0, {MAX_LENGTH_M}] m");
        check("l1", p.l1, p.l1 > 0.0 && p.l1 <= MAX_LENGTH_M, &len)?;
        check("l2", p.l2, p.l2 > 0.0 && p.l2 <= MAX_LENGTH_M, &len)?;
        check("lc1", p.lc1, p.lc1 >= 0.0 && p.lc1 <= MAX_LENGTH_M, &lc)?;
        check("lc2", p.lc2, p.lc2 >= 0.0 && p.lc2 <= MAX_LENGTH_M, &lc)?;
        check("m1", p.m1, p.m1 > 0.0 && p.m1 <= MAX_MASS_KG, &mass)?;
        check("m2", p.m2, p.m2 > 0.0 && p.m2 <= MAX_MASS_KG, &mass)?;
        check("i1", p.i1, p.i1 >= 0.0 && p.i1 <= MAX_INERTIA, &inertia)?;
        check("i2", p.i2, p.i2 >= 0.0 && p.i2 <= MAX_INERTIA, &inertia)?;
        check(
            "g",
            p.g,
            p.g.abs() <= MAX_GRAVITY,
            &format!("must be at most {MAX_GRAVITY} m/s^2 in magnitude (Earth: 9.81)"),
        )?;
        for j in 0..2 {
            check(
                &format!("viscous[{j}]"),
                p.viscous[j],
                p.viscous[j] >= 0.0,
                "must be non-negative",
            )?;
            check(
                &format!("coulomb[{j}]"),
                p.coulomb[j],
                p.coulomb[j] >= 0.0,
                "must be non-negative",
            )?;
        }
        check(
            "coulomb_smoothing",
            p.coulomb_smoothing,
            p.coulomb_smoothing >= 0.0,
            "must be non-negative",
        )?;
        let p1 = p.m1 * p.lc1 * p.lc1 + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2) + p.i1 + p.i2;
        let p2 = p.m2 * p.l1 * p.lc2;
        let p3 = p.m2 * p.lc2 * p.lc2 + p.i2;
        // det M = p3 (p1 - p3) - p2^2 cos^2 q2, smallest at |cos q2| = 1.
        let det_min = p3 * (p1 - p3) - p2 * p2;
        if !(p3 > 0.0 && det_min > 1e-12 * p1 * p1) {
            return Err(DynamicsError::InvalidParameter {
                name: "i2".into(),
                value: p.i2,
                reason: format!(
                    "the inertia matrix is singular at cos q2 = +-1 (det = {det_min:.3e}); give the links rotational inertia or offset centres of mass"
                ),
            });
        }
        Ok(Self {
            g1: p.g * (p.m1 * p.lc1 + p.m2 * p.l1),
            g2: p.g * p.m2 * p.lc2,
            p1,
            p2,
            p3,
            params,
        })
    }

    /// The thesis arm (Table 5.1) without friction.
    pub fn thesis() -> Self {
        Self::new(Planar2Params::default()).expect("Table 5.1 parameters are valid")
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &Planar2Params {
        &self.params
    }

    /// Lumped inertia parameters `(p1, p2, p3)` of the module docs (kg m^2).
    pub fn inertia_parameters(&self) -> (f64, f64, f64) {
        (self.p1, self.p2, self.p3)
    }

    /// Lumped gravity parameters `(g (m1 lc1 + m2 l1), g m2 lc2)` (N m).
    pub fn gravity_parameters(&self) -> (f64, f64) {
        (self.g1, self.g2)
    }

    /// `M(q)` (2 x 2); depends on `q2` only.
    #[inline]
    pub fn mass(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        self.mass_from_cos(q[1].cos())
    }

    /// `M` from `cos q2`.
    #[inline]
    pub fn mass_from_cos(&self, c2: f64) -> Matrix2<f64> {
        let m12 = self.p3 + self.p2 * c2;
        Matrix2::new(self.p1 + 2.0 * self.p2 * c2, m12, m12, self.p3)
    }

    /// `M(q)^-1` in closed form (2 x 2).
    #[inline]
    pub fn inverse_mass(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        let c2 = q[1].cos();
        let m11 = self.p1 + 2.0 * self.p2 * c2;
        let m12 = self.p3 + self.p2 * c2;
        let inv_det = 1.0 / (m11 * self.p3 - m12 * m12);
        Matrix2::new(
            self.p3 * inv_det,
            -m12 * inv_det,
            -m12 * inv_det,
            m11 * inv_det,
        )
    }

    /// `C(q, v)` (2 x 2), Christoffel-consistent.
    #[inline]
    pub fn coriolis(&self, q: &Vector2<f64>, v: &Vector2<f64>) -> Matrix2<f64> {
        self.coriolis_from_sin(q[1].sin(), v)
    }

    /// `C` from `sin q2` and `v`.
    #[inline]
    pub fn coriolis_from_sin(&self, s2: f64, v: &Vector2<f64>) -> Matrix2<f64> {
        let h = self.p2 * s2;
        Matrix2::new(-h * v[1], -h * (v[0] + v[1]), h * v[0], 0.0)
    }

    /// `dM/dt` along `v` (2 x 2).
    pub fn mass_dot(&self, q: &Vector2<f64>, v: &Vector2<f64>) -> Matrix2<f64> {
        let d = -self.p2 * q[1].sin() * v[1];
        Matrix2::new(2.0 * d, d, d, 0.0)
    }

    /// `G(q)` (2).
    #[inline]
    pub fn gravity_vector(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.gravity_from(&Trig::new(q))
    }

    /// `G` from the configuration's trigonometry.
    #[inline]
    pub fn gravity_from(&self, tr: &Trig) -> Vector2<f64> {
        let g2 = self.g2 * tr.c12;
        Vector2::new(self.g1 * tr.c1 + g2, g2)
    }

    /// Friction torque `viscous * v + coulomb * sgn(v)` per joint (2).
    #[inline]
    pub fn friction_torque(&self, v: &Vector2<f64>) -> Vector2<f64> {
        let p = &self.params;
        Vector2::from_fn(|j, _| {
            crate::viscous_coulomb(p.viscous[j], p.coulomb[j], p.coulomb_smoothing, v[j])
        })
    }

    /// Forward dynamics `M^-1 (tau - C v - G - F)` with the closed-form inverse (2).
    #[inline]
    pub fn acceleration(
        &self,
        q: &Vector2<f64>,
        v: &Vector2<f64>,
        tau: &Vector2<f64>,
    ) -> Vector2<f64> {
        self.acceleration_from(&Trig::new(q), v, tau)
    }

    /// Forward dynamics from the configuration's trigonometry.
    #[inline]
    pub fn acceleration_from(
        &self,
        tr: &Trig,
        v: &Vector2<f64>,
        tau: &Vector2<f64>,
    ) -> Vector2<f64> {
        let c2 = tr.c2;
        let h = self.p2 * tr.s2;
        // C v = h [-(2 v1 v2 + v2^2), v1^2]
        let cv0 = -h * (2.0 * v[0] * v[1] + v[1] * v[1]);
        let cv1 = h * v[0] * v[0];
        let g2 = self.g2 * tr.c12;
        let g1 = self.g1 * tr.c1 + g2;
        let f = self.friction_torque(v);
        let r0 = tau[0] - cv0 - g1 - f[0];
        let r1 = tau[1] - cv1 - g2 - f[1];
        let m11 = self.p1 + 2.0 * self.p2 * c2;
        let m12 = self.p3 + self.p2 * c2;
        let inv_det = 1.0 / (m11 * self.p3 - m12 * m12);
        Vector2::new(
            (self.p3 * r0 - m12 * r1) * inv_det,
            (m11 * r1 - m12 * r0) * inv_det,
        )
    }

    /// Elbow and tip positions `(y, z)` in the arm's plane (m).
    pub fn forward_kinematics(&self, q: &Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        self.forward_kinematics_from(&Trig::new(q))
    }

    /// Elbow and tip positions from the configuration's trigonometry.
    #[inline]
    pub fn forward_kinematics_from(&self, tr: &Trig) -> (Vector2<f64>, Vector2<f64>) {
        let elbow = Vector2::new(self.params.l1 * tr.c1, self.params.l1 * tr.s1);
        let tip = elbow + Vector2::new(self.params.l2 * tr.c12, self.params.l2 * tr.s12);
        (elbow, tip)
    }

    /// Tip Jacobian `d(y, z)/dq` (2 x 2).
    pub fn jacobian(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        let (l1, l2) = (self.params.l1, self.params.l2);
        let (s1, c1) = crate::trig::sin_cos(q[0]);
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        Matrix2::new(-l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12)
    }

    /// `dJ/dt v`, the velocity-product term of the tip acceleration (2).
    pub fn jacobian_dot_times_v(&self, q: &Vector2<f64>, v: &Vector2<f64>) -> Vector2<f64> {
        let (l1, l2) = (self.params.l1, self.params.l2);
        let (s1, c1) = crate::trig::sin_cos(q[0]);
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let w12 = v[0] + v[1];
        Vector2::new(
            -l1 * c1 * v[0] * v[0] - l2 * c12 * w12 * w12,
            -l1 * s1 * v[0] * v[0] - l2 * s12 * w12 * w12,
        )
    }

    /// Analytic inverse kinematics of the tip: the joint angles that put the tip at `(y, z)`.
    ///
    /// `cos q2 = (r^2 - l1^2 - l2^2) / (2 l1 l2)`, `q2 = +-acos(.)` by `branch`,
    /// `q1 = atan2(z, y) - atan2(l2 sin q2, l1 + l2 cos q2)`.
    ///
    /// # Errors
    /// [`DynamicsError::Unreachable`] when `r = |(y, z)|` is outside `[|l1 - l2|, l1 + l2]`.
    pub fn inverse_kinematics(
        &self,
        point: &Vector2<f64>,
        branch: ElbowBranch,
    ) -> Result<Vector2<f64>, DynamicsError> {
        let (l1, l2) = (self.params.l1, self.params.l2);
        let r = point.norm();
        let (min, max) = ((l1 - l2).abs(), l1 + l2);
        if !(r >= min && r <= max) {
            return Err(DynamicsError::Unreachable {
                y: point[0],
                z: point[1],
                distance: r,
                min,
                max,
            });
        }
        let c2 = ((r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let mut q2 = c2.acos();
        if branch == ElbowBranch::ElbowUp {
            q2 = -q2;
        }
        let q1 = point[1].atan2(point[0]) - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
        Ok(Vector2::new(q1, q2))
    }
}

impl Dynamics<2> for Planar2 {
    type Workspace = Planar2Workspace;

    fn workspace(&self) -> Self::Workspace {
        Planar2Workspace::default()
    }

    fn name(&self) -> &str {
        "planar2"
    }

    fn joint_kinds(&self) -> [JointType; 2] {
        [JointType::Revolute; 2]
    }

    #[inline]
    fn mass_matrix(&self, ws: &mut Planar2Workspace, q: &VecN<2>) -> MatN<2> {
        self.mass_from_cos(ws.trig(q).c2)
    }

    #[inline]
    fn coriolis_matrix(&self, ws: &mut Planar2Workspace, q: &VecN<2>, v: &VecN<2>) -> MatN<2> {
        self.coriolis_from_sin(ws.trig(q).s2, v)
    }

    #[inline]
    fn gravity(&self, ws: &mut Planar2Workspace, q: &VecN<2>) -> VecN<2> {
        self.gravity_from(&ws.trig(q))
    }

    #[inline]
    fn joint_friction(&self) -> crate::JointFriction<2> {
        crate::JointFriction {
            viscous: self.params.viscous.into(),
            coulomb: self.params.coulomb.into(),
            smoothing: self.params.coulomb_smoothing,
        }
    }

    fn friction(&self, v: &VecN<2>) -> VecN<2> {
        self.friction_torque(v)
    }

    /// The base, the elbow and the tip in the arm's (y, z) plane (x = 0).
    fn stick_figure(&self, ws: &mut Planar2Workspace, q: &VecN<2>) -> crate::StickFigure {
        let (e, t) = self.forward_kinematics_from(&ws.trig(q));
        (
            vec![[0.0; 3], [0.0, e[0], e[1]], [0.0, t[0], t[1]]],
            vec![None, Some(0), Some(1)],
        )
    }

    fn potential_energy(&self, ws: &mut Planar2Workspace, q: &VecN<2>) -> f64 {
        // U = g1 sin q1 + g2 sin(q1 + q2), so dU/dq = G.
        let tr = ws.trig(q);
        self.g1 * tr.s1 + self.g2 * tr.s12
    }

    #[inline]
    fn tip_position(&self, ws: &mut Planar2Workspace, q: &VecN<2>) -> Vector3<f64> {
        let (_, tip) = self.forward_kinematics_from(&ws.trig(q));
        Vector3::new(0.0, tip[0], tip[1])
    }

    #[inline]
    fn nonlinear_effects(&self, ws: &mut Planar2Workspace, q: &VecN<2>, v: &VecN<2>) -> VecN<2> {
        let tr = ws.trig(q);
        self.coriolis_from_sin(tr.s2, v) * v + self.gravity_from(&tr)
    }

    #[inline]
    fn forward_dynamics(
        &self,
        ws: &mut Planar2Workspace,
        q: &VecN<2>,
        v: &VecN<2>,
        tau: &VecN<2>,
    ) -> VecN<2> {
        self.acceleration_from(&ws.trig(q), v, tau)
    }
}
