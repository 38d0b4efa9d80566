//! Cartesian circles for general arms: the tool frame's origin follows `p_d(t) = c + R (u sin phi + w cos phi)`,
//! `phi = 2 pi f t + phi0`, in the plane spanned by the orthonormalised axes `u`, `w`.
//!
//! The joint path is solved once, at build time, on a grid (default 1 ms): the position by damped least squares
//! from the previous node's solution (so the branch stays continuous), `q_d'` and `q_d''` by the Jacobian's
//! pseudo-inverse and its derivative (`armctl_dynamics::algorithms::ik`), and the loop reads the nodes through
//! quintic Hermite interpolation ([`Tabulated`]). A node that does not converge, or a singular pose, is an error
//! naming the time and the target.

use super::{RefSample, Tabulated};
use crate::ControlError;
use armctl_dynamics::algorithms::ik::{solve_positions, solve_rates_frames, IkFailure, IkOptions};
use armctl_dynamics::model::{Data, Model};
use armctl_dynamics::VecN;
use nalgebra::Vector3;
use std::f64::consts::TAU;

/// A circle in space.
#[derive(Debug, Clone, PartialEq)]
pub struct CircleSpec {
    /// Centre (m, world frame).
    pub center: [f64; 3],
    /// Radius (m).
    pub radius: f64,
    /// Turns per second.
    pub frequency_hz: f64,
    /// Phase at t = 0 (rad).
    pub phase: f64,
    /// The plane's axes `u` (the `sin` direction) and `w` (the `cos` direction); orthonormalised.
    pub axes: [[f64; 3]; 2],
}

impl CircleSpec {
    /// Checks the circle: a positive finite radius, finite centre, frequency and phase, and two non-zero,
    /// non-parallel plane axes.
    ///
    /// # Errors
    /// [`ControlError::Parameter`] named after the field (`radius`, `center`, `frequency_hz`, `phase`, `axes`).
    pub fn check(&self) -> Result<(), ControlError> {
        let bad = |name: &str, reason: String| {
            Err(ControlError::Parameter {
                name: name.into(),
                reason,
            })
        };
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return bad("radius", format!("must be positive, got {}", self.radius));
        }
        if !self.center.iter().all(|c| c.is_finite()) {
            return bad("center", format!("must be finite, got {:?}", self.center));
        }
        if !self.frequency_hz.is_finite() {
            return bad(
                "frequency_hz",
                format!("must be finite, got {}", self.frequency_hz),
            );
        }
        if !self.phase.is_finite() {
            return bad("phase", format!("must be finite, got {}", self.phase));
        }
        self.frame().map(|_| ())
    }

    fn frame(&self) -> Result<(Vector3<f64>, Vector3<f64>), ControlError> {
        let u = Vector3::from(self.axes[0]);
        let w = Vector3::from(self.axes[1]);
        let un = u.norm();
        let w_perp = w - u * (u.dot(&w) / (un * un));
        if !(un > 1e-12 && w_perp.norm() > 1e-9 * w.norm().max(1e-300)) {
            return Err(ControlError::Parameter {
                name: "axes".into(),
                reason: "the two axes must be non-zero and not parallel".into(),
            });
        }
        Ok((u / un, w_perp.normalize()))
    }

    /// Position, velocity and acceleration of the path at `t`.
    pub fn sample(
        &self,
        t: f64,
        u: &Vector3<f64>,
        w: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let om = TAU * self.frequency_hz;
        let (s, c) = (om * t + self.phase).sin_cos();
        let r = self.radius;
        (
            Vector3::from(self.center) + (u * s + w * c) * r,
            (u * c - w * s) * (r * om),
            -(u * s + w * c) * (r * om * om),
        )
    }
}

/// Solves the joint path of `frame` along the circle on `[0, t_end]` every `dt` (at most), starting the position
/// solver from `seed`.
///
/// # Errors
/// [`ControlError::Parameter`] for invalid circle parameters, [`ControlError::Ik`] naming the first time and target
/// where the solver fails.
pub fn circle_ik_table<const N: usize>(
    model: &Model,
    frame: &str,
    spec: &CircleSpec,
    t_end: f64,
    dt: f64,
    seed: &VecN<N>,
) -> Result<Tabulated<N>, ControlError> {
    circles_ik_table(model, &[(frame, spec.clone())], t_end, dt, seed)
}

/// Solves the joint path that moves every frame of `tasks` along its own circle at once (the hands of a dual-arm
/// robot, say) on `[0, t_end]` every `dt` (at most), starting the position solver from `seed`: one stacked
/// inverse-kinematics problem per node (`armctl_dynamics::algorithms::ik::solve_positions`).
///
/// # Errors
/// [`ControlError::Parameter`] for invalid circle parameters or no task, [`ControlError::Ik`] naming the first
/// time and target (the first frame's, or the frame the solver fails on) where the solver fails.
pub fn circles_ik_table<const N: usize>(
    model: &Model,
    tasks: &[(&str, CircleSpec)],
    t_end: f64,
    dt: f64,
    seed: &VecN<N>,
) -> Result<Tabulated<N>, ControlError> {
    if tasks.is_empty() {
        return Err(ControlError::Parameter {
            name: "frame".into(),
            reason: "no frame to move along a circle".into(),
        });
    }
    let mut planes = Vec::with_capacity(tasks.len());
    for (_, spec) in tasks {
        spec.check()?;
        planes.push(spec.frame()?);
    }
    if model.nv() != N {
        return Err(ControlError::Parameter {
            name: "model".into(),
            reason: format!("the model has {} joints, expected {N}", model.nv()),
        });
    }
    let opts = IkOptions::default();
    let mut data = Data::new(model);
    let intervals = (t_end / dt).ceil().max(1.0);
    if !(intervals <= super::table::MAX_NODES as f64) {
        return Err(ControlError::Parameter {
            name: "node_dt".into(),
            reason: format!(
                "{intervals:.3e} inverse-kinematics nodes over {t_end} s; at most {}",
                super::table::MAX_NODES
            ),
        });
    }
    let intervals = intervals as usize;
    let h = t_end / intervals as f64;
    let mut q: Vec<f64> = seed.iter().copied().collect();
    let mut nodes = Vec::with_capacity(intervals + 1);
    let mut targets = Vec::with_capacity(tasks.len());
    let mut motions = Vec::with_capacity(tasks.len());
    for k in 0..=intervals {
        let t = k as f64 * h;
        targets.clear();
        motions.clear();
        for ((frame, spec), (u, w)) in tasks.iter().zip(&planes) {
            let (p, dp, ddp) = spec.sample(t, u, w);
            targets.push((*frame, p));
            motions.push((*frame, dp, ddp));
        }
        let p = targets[0].1;
        let fail = |reason: String| ControlError::Ik {
            t,
            target: [p[0], p[1], p[2]],
            reason,
        };
        let dynamics = |e: armctl_dynamics::DynamicsError| fail(e.to_string());
        match solve_positions(model, &mut data, &targets, &mut q, &opts).map_err(dynamics)? {
            Ok(()) => {}
            Err(IkFailure::NoConvergence(r)) => {
                return Err(fail(format!("no convergence (residual {r:.3e} m)")))
            }
            Err(IkFailure::Singular(s)) => {
                return Err(fail(format!("singular Jacobian (sigma {s:.3e})")))
            }
            Err(IkFailure::Unreachable(r)) => {
                return Err(fail(format!("unreachable (residual {r:.3e})")))
            }
        }
        let (v, a) =
            match solve_rates_frames(model, &mut data, &motions, &q, &opts).map_err(dynamics)? {
                Ok(x) => x,
                Err(IkFailure::Singular(s)) => {
                    return Err(fail(format!(
                        "singular pose: smallest singular value {s:.3e} m/rad"
                    )))
                }
                Err(IkFailure::Unreachable(r)) => {
                    return Err(fail(format!(
                        "the path's velocity leaves the reachable directions (residual {r:.3e})"
                    )))
                }
                Err(IkFailure::NoConvergence(r)) => {
                    return Err(fail(format!("no convergence ({r:.3e})")))
                }
            };
        nodes.push(RefSample {
            q: VecN::<N>::from_column_slice(&q),
            v: VecN::<N>::from_column_slice(&v),
            a: VecN::<N>::from_column_slice(&a),
        });
        // Predict the next node by Taylor expansion, so that the position solver's minimum-norm correction is
        // O(h^3) and the nodes stay consistent with their rates (this matters for redundant arms, whose null-space
        // motion is otherwise set by the solver).
        for j in 0..N {
            q[j] += h * v[j] + 0.5 * h * h * a[j];
        }
    }
    let circles: Vec<String> = tasks
        .iter()
        .map(|(frame, spec)| {
            format!(
                "Cartesian circle of `{frame}`: centre ({}, {}, {}) m, radius {} m, {} turns/s",
                spec.center[0], spec.center[1], spec.center[2], spec.radius, spec.frequency_hz
            )
        })
        .collect();
    let description = format!("{} (numerical IK every {h:.3e} s)", circles.join("; "));
    Tabulated::from_nodes(description, 0.0, h, &nodes)
}
