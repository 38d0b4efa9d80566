//! A Cartesian circle for the planar 2-link arm, mapped to joint space by the analytic inverse kinematics.
//!
//! Path: `p_d(t) = c + R (sin phi, cos phi)`, `phi = 2 pi f t + phi0` (the thesis uses `c = (0.2, 0.2)`,
//! `R = 0.075`, `f = 2`: `y_d = 0.2 + 0.075 sin 4 pi t`, `z_d = 0.2 + 0.075 cos 4 pi t`).
//! Joint space: `q_d = IK(p_d)`, `q_d' = J^-1 p_d'`, `q_d'' = J^-1 (p_d'' - J' q_d')`.
//!
//! `q_d1` is kept continuous in time (no jump at +-pi): the polar angle of `p_d` is measured from the centre's
//! direction when the circle leaves the base outside, and wound with `phi` when the circle encloses the base.

use super::joint::fmt_vec;
use super::{Analytic, RefSample, Reference};
use crate::ControlError;
use armctl_dynamics::planar2::{ElbowBranch, Planar2};
use nalgebra::Vector2;
use serde::Deserialize;
use std::f64::consts::{FRAC_PI_2, TAU};

/// The most extreme-distance candidates [`PlanarCircle`]'s check visits (two per turn).
const MAX_CANDIDATES: f64 = 1e8;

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
    base_inside: bool,
    center_angle: f64,
    center_dir: Vector2<f64>,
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
                name: "parameters".into(),
                reason: "center, radius, frequency_hz and phase must be finite".into(),
            });
        }
        if params.radius <= 0.0 {
            return Err(ControlError::Parameter {
                name: "radius".into(),
                reason: format!("must be positive, got {}", params.radius),
            });
        }
        let d = Vector2::from(params.center).norm();
        if (d - params.radius).abs() <= 1e-12 * params.radius {
            return Err(ControlError::Parameter {
                name: "center".into(),
                reason: "the circle passes through the shoulder joint (a singular point)".into(),
            });
        }
        let c = Vector2::from(params.center);
        // A phase of many turns adds nothing but rounding (and stalls the phase's growth in time): keep it as the
        // angle it stands for, in (-pi, pi].
        let mut params = params;
        if params.phase.abs() > TAU {
            let (s, c) = params.phase.sin_cos();
            params.phase = s.atan2(c);
        }
        Ok(Self {
            arm,
            base_inside: d < params.radius,
            center_angle: c[1].atan2(c[0]),
            center_dir: if d > 0.0 {
                c / d
            } else {
                Vector2::new(1.0, 0.0)
            },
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
        let (s, c) = self.phase_at(t).sin_cos();
        Self::cartesian_from(&self.params, w, (s, c))
    }

    #[inline]
    fn cartesian_from(
        params: &CircleParams,
        w: f64,
        (s, c): (f64, f64),
    ) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let r = params.radius;
        let p = Vector2::from(params.center) + Vector2::new(r * s, r * c);
        let dp = Vector2::new(r * w * c, -r * w * s);
        let ddp = Vector2::new(-r * w * w * s, -r * w * w * c);
        (p, dp, ddp)
    }

    /// `q1 = psi(p) - beta`, continuous in time, with one `atan2`.
    ///
    /// `psi` is the polar angle of `p`, measured from a moving axis `a` with `p . a > 0`, so that the angle from
    /// the axis lies in (-pi/2, pi/2): the centre's direction when the base is outside the circle, the circle's
    /// own direction `u = (sin phi, cos phi)` (angle `pi/2 - phi`) when it is inside. `beta`, the angle of
    /// `(kb, sb) = (l1 + l2 cos q2, l2 sin q2)`, lies in (0, pi) (elbow down) or (-pi, 0) (elbow up), so the
    /// difference of the two angles is known to within one branch cut, which is undone explicitly.
    fn joint1_angle(
        &self,
        phi: f64,
        (sp, cp): (f64, f64),
        p: &Vector2<f64>,
        kb: f64,
        sb: f64,
    ) -> f64 {
        let (base, ax) = if self.base_inside {
            (FRAC_PI_2 - phi, Vector2::new(sp, cp))
        } else {
            (self.center_angle, self.center_dir)
        };
        // a = (p . ax, ax x p): p in the axis frame; then rotate by -beta: a * conj(b).
        let (ax_dot, ax_cross) = (ax.dot(p), ax[0] * p[1] - ax[1] * p[0]);
        let x = ax_dot * kb + ax_cross * sb;
        let y = ax_cross * kb - ax_dot * sb;
        let mut d = y.atan2(x);
        if self.params.branch == ElbowBranch::ElbowDown {
            if d > FRAC_PI_2 {
                d -= TAU;
            }
        } else if d < -FRAC_PI_2 {
            d += TAU;
        }
        base + d
    }
}

impl Reference<2> for PlanarCircle {
    /// Closed form with one `sin_cos` and three `atan2`: `cos q2` from the law of cosines, `sin q2` by the branch,
    /// `(cos q1, sin q1)` by rotating `p / r` back by the elbow angle, the Jacobian from `p` and the elbow point.
    #[inline]
    fn sample(&self, t: f64) -> RefSample<2> {
        let phi = self.phase_at(t);
        let sc = armctl_dynamics::trig::sin_cos(phi);
        let (p, dp, ddp) = Self::cartesian_from(&self.params, TAU * self.params.frequency_hz, sc);
        let (l1, l2) = (self.arm.params().l1, self.arm.params().l2);
        let r2 = p.norm_squared();
        let r = r2.sqrt();
        let c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        // Outside the workspace the square root is NaN, which the simulator reports; `validate` prevents it.
        let mut s2 = (1.0 - c2 * c2).sqrt();
        if self.params.branch == ElbowBranch::ElbowUp {
            s2 = -s2;
        }
        let q2 = s2.atan2(c2);
        // Elbow offset angle beta: (cos, sin) = (l1 + l2 c2, l2 s2) / r.
        let (kb, sb) = (l1 + l2 * c2, l2 * s2);
        let q1 = self.joint1_angle(phi, sc, &p, kb, sb);
        let (cb, snb) = (kb / r, sb / r);
        let (y, z) = (p[0] / r, p[1] / r);
        let c1 = y * cb + z * snb;
        let s1 = z * cb - y * snb;
        let c12 = (p[0] - l1 * c1) / l2;
        let s12 = (p[1] - l1 * s1) / l2;
        // J = [[-z, -l2 s12], [y, l2 c12]], det J = l1 l2 sin q2.
        let det = l1 * l2 * s2;
        let (j11, j12, j21, j22) = (-p[1], -l2 * s12, p[0], l2 * c12);
        let solve = |b: Vector2<f64>| {
            Vector2::new(
                (j22 * b[0] - j12 * b[1]) / det,
                (j11 * b[1] - j21 * b[0]) / det,
            )
        };
        let v = solve(dp);
        let w12 = v[0] + v[1];
        let jdot_v = Vector2::new(
            -l1 * c1 * v[0] * v[0] - l2 * c12 * w12 * w12,
            -l1 * s1 * v[0] * v[0] - l2 * s12 * w12 * w12,
        );
        let a = solve(ddp - jdot_v);
        RefSample {
            q: Vector2::new(q1, q2),
            v,
            a,
        }
    }

    fn describe(&self) -> String {
        format!(
            "Cartesian circle: centre {} m, radius {} m, {} turns/s, phase {} rad, {}",
            fmt_vec(&self.params.center),
            self.params.radius,
            self.params.frequency_hz,
            self.params.phase,
            match self.params.branch {
                ElbowBranch::ElbowDown => "elbow-down",
                ElbowBranch::ElbowUp => "elbow-up",
            }
        )
    }

    /// Exact check: `|p_d(t)|^2 = d^2 + R^2 + 2 R d cos(phi - phi_c)` takes its extremes at the arc's ends or at
    /// `phi = phi_c + k pi`, so the candidates decide whether the arc stays where `|sin q2| >= min_sin_q2`.
    /// On failure the first bad time is located by dense sampling.
    fn validate(&self, t0: f64, t1: f64) -> Result<(), ControlError> {
        let (l1, l2) = (self.arm.params().l1, self.arm.params().l2);
        let ok = |p: &Vector2<f64>| {
            let c2 = (p.norm_squared() - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
            c2.abs() <= 1.0 && (1.0 - c2 * c2).max(0.0).sqrt() >= self.min_sin_q2
        };
        let w = TAU * self.params.frequency_hz;
        let c = Vector2::from(self.params.center);
        let phi_c = c[0].atan2(c[1]);
        let mut bad_times: Vec<f64> = Vec::new();
        for t in [t0, t1] {
            if !ok(&self.cartesian(t).0) {
                bad_times.push(t);
            }
        }
        if w != 0.0 {
            let (pa, pb) = (self.phase_at(t0), self.phase_at(t1));
            let (lo, hi) = (pa.min(pb), pa.max(pb));
            // The candidates phi_c + k pi in [lo, hi]: a whole number of them, counted once (at most
            // MAX_CANDIDATES, two per turn), so the loop ends whatever the values.
            let pi = std::f64::consts::PI;
            let k0 = ((lo - phi_c) / pi).ceil();
            let k1 = ((hi - phi_c) / pi).floor();
            if !(k0.is_finite() && k1.is_finite()) || k1 - k0 > MAX_CANDIDATES {
                return Err(ControlError::Parameter {
                    name: "frequency_hz".into(),
                    reason: format!(
                        "{:.3e} turns over [{t0}, {t1}] s are more than this check covers ({})",
                        (hi - lo) / TAU,
                        MAX_CANDIDATES / 2.0
                    ),
                });
            }
            let mut k = k0;
            while k <= k1 {
                let phi = phi_c + k * pi;
                let t = (phi - self.params.phase) / w;
                if !ok(&self.cartesian(t).0) {
                    bad_times.push(t);
                }
                k += 1.0;
            }
        }
        let Some(&first_candidate) = bad_times.iter().min_by(|a, b| a.total_cmp(b)) else {
            return Ok(());
        };
        // Locate the first bad sample before the candidate (4000 a turn, at most a million), falling back on the
        // exact candidate.
        let span = (first_candidate - t0).max(0.0);
        let turns = (self.params.frequency_hz.abs() * span).max(1.0);
        let count = (4000.0 * turns).min(1e6).ceil() as usize;
        let t_bad = (0..=count)
            .map(|k| t0 + span * k as f64 / count as f64)
            .find(|&t| !ok(&self.cartesian(t).0))
            .unwrap_or(first_candidate);
        let (p, _, _) = self.cartesian(t_bad);
        let q = self
            .arm
            .inverse_kinematics(&p, self.params.branch)
            .map_err(|source| ControlError::Unreachable { t: t_bad, source })?;
        let sin_q2 = q[1].sin().abs();
        Err(ControlError::Singular {
            t: t_bad,
            y: p[0],
            z: p[1],
            det_j: l1 * l2 * sin_q2,
            sin_q2,
            limit: self.min_sin_q2,
        })
    }

    fn period(&self) -> Option<f64> {
        (self.params.frequency_hz != 0.0).then(|| 1.0 / self.params.frequency_hz.abs())
    }

    fn analytic(&self) -> Option<Analytic<2>> {
        Some(Analytic::PlanarCircle {
            l1: self.arm.params().l1,
            l2: self.arm.params().l2,
            center: self.params.center,
            radius: self.params.radius,
            frequency_hz: self.params.frequency_hz,
            phase: self.params.phase,
            elbow_up: self.params.branch == ElbowBranch::ElbowUp,
        })
    }
}
