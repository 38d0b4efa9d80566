//! A Cartesian circle for the planar 2-link arm, mapped to joint space by the analytic inverse kinematics.
//!
//! Path: `p_d(t) = c + R (sin phi, cos phi)`, `phi = 2 pi f t + phi0` (the thesis uses `c = (0.2, 0.2)`,
//! `R = 0.075`, `f = 2`: `y_d = 0.2 + 0.075 sin 4 pi t`, `z_d = 0.2 + 0.075 cos 4 pi t`).
//! Joint space: `q_d = IK(p_d)`, `q_d' = J^-1 p_d'`, `q_d'' = J^-1 (p_d'' - J' q_d')`.
//!
//! `q_d1` is kept continuous in time (no jump at +-pi): the polar angle of `p_d` is measured from the centre's
//! direction when the circle leaves the base outside, and wound with `phi` when the circle encloses the base.

use super::joint::fmt_vec;
use super::{RefSample, Reference};
use crate::ControlError;
use armctl_dynamics::planar2::{ElbowBranch, Planar2};
use armctl_dynamics::DynamicsError;
use nalgebra::Vector2;
use serde::Deserialize;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Smallest `|sin q2|` (that is `|det J| / (l1 l2)`) accepted along a Cartesian path.
pub const DEFAULT_MIN_SIN_Q2: f64 = 1e-3;

/// Parameters of the circle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleParams {
    /// Centre `(y, z)` (m).
    pub center: [f64; 2],
    /// Radius (m), positive.
    pub radius: f64,
    /// Turns per second (Hz); the sign sets the direction.
    pub frequency_hz: f64,
    /// Phase `phi0` at `t = 0` (rad).
    #[serde(default)]
    pub phase: f64,
    /// Inverse-kinematics branch.
    #[serde(default)]
    pub branch: ElbowBranch,
}

/// The circle reference, bound to an arm's geometry.
#[derive(Debug, Clone)]
pub struct PlanarCircle {
    arm: Planar2,
    params: CircleParams,
    min_sin_q2: f64,
}

impl PlanarCircle {
    /// Binds the circle to `arm` (whose link lengths the inverse kinematics uses).
    ///
    /// # Errors
    /// [`ControlError::Parameter`] for a non-positive radius, non-finite values, or a circle through the base.
    pub fn new(arm: Planar2, params: CircleParams) -> Result<Self, ControlError> {
        let finite = params.center.iter().all(|x| x.is_finite())
            && params.radius.is_finite()
            && params.frequency_hz.is_finite()
            && params.phase.is_finite();
        if !finite {
            return Err(ControlError::Parameter {
                key: "reference".into(),
                reason: "center, radius, frequency_hz and phase must be finite".into(),
            });
        }
        if params.radius <= 0.0 {
            return Err(ControlError::Parameter {
                key: "reference.radius".into(),
                reason: format!("must be positive, got {}", params.radius),
            });
        }
        let d = Vector2::from(params.center).norm();
        if (d - params.radius).abs() <= 1e-12 * params.radius {
            return Err(ControlError::Parameter {
                key: "reference.center".into(),
                reason: "the circle passes through the shoulder joint (a singular point)".into(),
            });
        }
        Ok(Self {
            arm,
            params,
            min_sin_q2: DEFAULT_MIN_SIN_Q2,
        })
    }

    /// Changes the singularity threshold on `|sin q2|` used by [`Reference::validate`].
    pub fn with_min_sin_q2(mut self, min_sin_q2: f64) -> Self {
        self.min_sin_q2 = min_sin_q2;
        self
    }

    /// The circle's parameters.
    pub fn params(&self) -> &CircleParams {
        &self.params
    }

    fn phase_at(&self, t: f64) -> f64 {
        TAU * self.params.frequency_hz * t + self.params.phase
    }

    /// Desired tip position, velocity and acceleration at `t`.
    pub fn cartesian(&self, t: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let w = TAU * self.params.frequency_hz;
        let r = self.params.radius;
        let (s, c) = self.phase_at(t).sin_cos();
        let p = Vector2::from(self.params.center) + Vector2::new(r * s, r * c);
        let dp = Vector2::new(r * w * c, -r * w * s);
        let ddp = Vector2::new(-r * w * w * s, -r * w * w * c);
        (p, dp, ddp)
    }

    /// Polar angle of the point at phase `phi`, continuous in `phi`.
    fn continuous_polar_angle(&self, phi: f64, p: &Vector2<f64>) -> f64 {
        let c = Vector2::from(self.params.center);
        let d = c.norm();
        if d > self.params.radius {
            // Base outside the circle: p . c_hat > 0, so the angle from c_hat stays in (-pi/2, pi/2).
            let theta_c = c[1].atan2(c[0]);
            let ch = c / d;
            let cross = ch[0] * p[1] - ch[1] * p[0];
            theta_c + cross.atan2(ch.dot(p))
        } else {
            // Base inside: p . u > 0 with u = (sin phi, cos phi), whose angle is pi/2 - phi.
            let u = Vector2::new(phi.sin(), phi.cos());
            let cross = u[0] * p[1] - u[1] * p[0];
            FRAC_PI_2 - phi + cross.atan2(u.dot(p))
        }
    }

    fn joint_position(&self, t: f64, p: &Vector2<f64>) -> Result<Vector2<f64>, DynamicsError> {
        let q = self.arm.inverse_kinematics(p, self.params.branch)?;
        let l1 = self.arm.params().l1;
        let l2 = self.arm.params().l2;
        let psi = self.continuous_polar_angle(self.phase_at(t), p);
        let q1 = psi - (l2 * q[1].sin()).atan2(l1 + l2 * q[1].cos());
        Ok(Vector2::new(q1, q[1]))
    }
}

impl Reference<2> for PlanarCircle {
    fn sample(&self, t: f64) -> RefSample<2> {
        let (p, dp, ddp) = self.cartesian(t);
        let q = match self.joint_position(t, &p) {
            Ok(q) => q,
            // Only reachable if `validate` was skipped; NaN is caught by the simulator's state check.
            Err(_) => Vector2::repeat(f64::NAN),
        };
        let jinv = self
            .arm
            .jacobian(&q)
            .try_inverse()
            .unwrap_or_else(|| nalgebra::Matrix2::repeat(f64::NAN));
        let v = jinv * dp;
        let a = jinv * (ddp - self.arm.jacobian_dot_times_v(&q, &v));
        RefSample { q, v, a }
    }

    fn describe(&self) -> String {
        format!(
            "Cartesian circle: centre {} m, radius {} m, {} turns/s, phase {} rad, {:?}",
            fmt_vec(&self.params.center),
            self.params.radius,
            self.params.frequency_hz,
            self.params.phase,
            self.params.branch
        )
    }

    fn validate(&self, t0: f64, t1: f64) -> Result<(), ControlError> {
        // Dense sampling (4000 samples a turn, at least 4000 in all) of reach and |sin q2|.
        let turns = (self.params.frequency_hz.abs() * (t1 - t0)).max(1.0);
        let count = (4000.0 * turns).ceil() as usize;
        for k in 0..=count {
            let t = t0 + (t1 - t0) * k as f64 / count as f64;
            let (p, _, _) = self.cartesian(t);
            let q = self
                .arm
                .inverse_kinematics(&p, self.params.branch)
                .map_err(|source| ControlError::Unreachable { t, source })?;
            let sin_q2 = q[1].sin().abs();
            if sin_q2 < self.min_sin_q2 {
                let (l1, l2) = (self.arm.params().l1, self.arm.params().l2);
                return Err(ControlError::Singular {
                    t,
                    y: p[0],
                    z: p[1],
                    det_j: l1 * l2 * sin_q2,
                    sin_q2,
                    limit: self.min_sin_q2,
                });
            }
        }
        Ok(())
    }

    fn period(&self) -> Option<f64> {
        (self.params.frequency_hz != 0.0).then(|| 1.0 / self.params.frequency_hz.abs())
    }
}
