//! Numerical inverse kinematics of the positions of one or more frames: damped least squares with joint limits,
//! and the joint velocity and acceleration of a Cartesian motion through the pseudo-inverse.
//!
//! Position: `dq = J^T (J J^T + lambda^2 I)^-1 (x_d - x(q))`, clamped to the joint limits, until `|x_d - x| <= tol`.
//! Velocity: `q' = J^+ x_d'`; acceleration: `q'' = J^+ (x_d'' - Jdot q')` with `J^+` the rank-revealing
//! (SVD) pseudo-inverse of the 3k x nv position Jacobian (minimum-norm for redundant arms; planar arms have rank 2).
//! With k frames (the `_frames` functions: two hands of a dual-arm robot), `x`, `x_d` and `J` stack the frames'
//! positions and position Jacobians, so one solve moves every joint for every target at once.
//! Reads `Model`; uses `data` as workspace.

use super::jacobian::frame_jacobian;
use super::kinematics::{forward_kinematics, frame_classical_acceleration, frame_pose};
use crate::model::{Data, Model};
use crate::DynamicsError;
use nalgebra::{DMatrix, DVector, Vector3};

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Position tolerance (m).
    pub tolerance: f64,
    /// Largest number of iterations.
    pub max_iterations: usize,
    /// Damping `lambda` (m).
    pub damping: f64,
    /// Singular values below `rank_tol * sigma_max` count as zero in the pseudo-inverse.
    pub rank_tol: f64,
    /// Smallest accepted non-zero singular value of the position Jacobian (m/rad); below it the pose is singular.
    pub min_singular_value: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-12,
            max_iterations: 200,
            damping: 1e-3,
            rank_tol: 1e-9,
            min_singular_value: 1e-4,
        }
    }
}

/// Joint velocities and accelerations `(q', q'')`, nv each.
pub type JointRates = (Vec<f64>, Vec<f64>);

/// The solver's failures.
#[derive(Debug, Clone, PartialEq)]
pub enum IkFailure {
    /// No convergence: the residual left (m).
    NoConvergence(f64),
    /// The Jacobian is (nearly) singular: its smallest kept singular value.
    Singular(f64),
    /// The target velocity is not reachable at this pose: the residual of `J q' = x'`.
    Unreachable(f64),
}

/// The stacked `3k x nv` position Jacobian of `frames` at the kinematics in `data`.
fn position_jacobian(
    model: &Model,
    data: &mut Data,
    frames: &[&str],
) -> Result<DMatrix<f64>, DynamicsError> {
    let n = model.nv();
    let mut out = DMatrix::zeros(3 * frames.len(), n);
    for (f, frame) in frames.iter().enumerate() {
        let j = frame_jacobian(model, data, frame)?;
        for r in 0..3 {
            for c in 0..n {
                out[(3 * f + r, c)] = j[r * n + c];
            }
        }
    }
    Ok(out)
}

/// Solves `x(q) = target` for the origin of `frame`, starting from `q` (updated in place).
///
/// # Errors
/// [`DynamicsError`] for an unknown frame or wrong lengths; `Ok(Err(failure))` when the solver fails.
pub fn solve_position(
    model: &Model,
    data: &mut Data,
    frame: &str,
    target: &Vector3<f64>,
    q: &mut [f64],
    opts: &IkOptions,
) -> Result<Result<(), IkFailure>, DynamicsError> {
    solve_positions(model, data, &[(frame, *target)], q, opts)
}

/// Solves `x_f(q) = target_f` for the origins of all frames `f` of `targets` together, starting from `q` (updated
/// in place); the residual is the norm of the stacked errors.
///
/// # Errors
/// [`DynamicsError`] for an unknown frame, no frame, or wrong lengths; `Ok(Err(failure))` when the solver fails.
pub fn solve_positions(
    model: &Model,
    data: &mut Data,
    targets: &[(&str, Vector3<f64>)],
    q: &mut [f64],
    opts: &IkOptions,
) -> Result<Result<(), IkFailure>, DynamicsError> {
    let frames = frame_list(model, targets.iter().map(|t| t.0))?;
    let rows = 3 * frames.len();
    let mut residual = f64::INFINITY;
    for _ in 0..opts.max_iterations {
        forward_kinematics(model, data, q)?;
        let mut e = DVector::zeros(rows);
        for (f, (frame, target)) in targets.iter().enumerate() {
            let x = frame_pose(model, data, frame).map_or(Vector3::zeros(), |p| p.pos);
            e.fixed_rows_mut::<3>(3 * f).copy_from(&(target - x));
        }
        residual = e.norm();
        if residual <= opts.tolerance {
            return Ok(Ok(()));
        }
        let j = position_jacobian(model, data, &frames)?;
        let jjt =
            &j * j.transpose() + DMatrix::identity(rows, rows) * (opts.damping * opts.damping);
        let Some(y) = jjt.lu().solve(&e) else {
            return Ok(Err(IkFailure::Singular(0.0)));
        };
        let dq = j.transpose() * y;
        for (k, joint) in model.coordinate_joints().enumerate() {
            q[k] += dq[k];
            if let Some((lo, hi)) = joint.limits {
                q[k] = q[k].clamp(lo, hi);
            }
        }
    }
    Ok(Err(IkFailure::NoConvergence(residual)))
}

/// The frame names, each checked to exist; at least one.
fn frame_list<'a>(
    model: &Model,
    names: impl Iterator<Item = &'a str>,
) -> Result<Vec<&'a str>, DynamicsError> {
    let frames: Vec<&str> = names.collect();
    for f in &frames {
        model.frame_or_err(f)?;
    }
    if frames.is_empty() {
        return Err(DynamicsError::InvalidParameter {
            name: "frames".into(),
            value: 0.0,
            reason: "inverse kinematics needs at least one frame".into(),
        });
    }
    Ok(frames)
}

/// `(q', q'')` realising the Cartesian velocity `xd` and acceleration `xdd` of `frame` at `q`.
///
/// # Errors
/// [`DynamicsError`] for an unknown frame or wrong lengths; `Ok(Err(failure))` at a singular pose or an unreachable
/// velocity.
pub fn solve_rates(
    model: &Model,
    data: &mut Data,
    frame: &str,
    q: &[f64],
    xd: &Vector3<f64>,
    xdd: &Vector3<f64>,
    opts: &IkOptions,
) -> Result<Result<JointRates, IkFailure>, DynamicsError> {
    solve_rates_frames(model, data, &[(frame, *xd, *xdd)], q, opts)
}

/// `(q', q'')` realising the Cartesian velocities and accelerations `(frame, xd, xdd)` of all frames of `motions`
/// together at `q` (the stacked system `J q' = x_d'`, `J q'' = x_d'' - Jdot q'`).
///
/// # Errors
/// [`DynamicsError`] for an unknown frame, no frame, or wrong lengths; `Ok(Err(failure))` at a singular pose or
/// an unreachable velocity.
pub fn solve_rates_frames(
    model: &Model,
    data: &mut Data,
    motions: &[(&str, Vector3<f64>, Vector3<f64>)],
    q: &[f64],
    opts: &IkOptions,
) -> Result<Result<JointRates, IkFailure>, DynamicsError> {
    let n = model.nv();
    let frames = frame_list(model, motions.iter().map(|m| m.0))?;
    let rows = 3 * frames.len();
    forward_kinematics(model, data, q)?;
    let j = position_jacobian(model, data, &frames)?;
    let svd = j.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let kept = svd
        .singular_values
        .iter()
        .copied()
        .filter(|&s| s > opts.rank_tol * smax)
        .fold(f64::INFINITY, f64::min);
    if !(kept >= opts.min_singular_value) {
        return Ok(Err(IkFailure::Singular(if kept.is_finite() {
            kept
        } else {
            0.0
        })));
    }
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&s| s > opts.rank_tol * smax)
        .count();
    let full_rank = rank == rows;
    // Full row rank: J^+ = J^T (J J^T)^-1 through a 3k x 3k factorisation (accurate); otherwise the SVD
    // pseudo-inverse.
    let pinv = if full_rank {
        let jjt = &j * j.transpose();
        let inv = jjt.try_inverse().ok_or(DynamicsError::InvalidParameter {
            name: "Jacobian".into(),
            value: f64::NAN,
            reason: "J J^T is singular".into(),
        })?;
        j.transpose() * inv
    } else {
        svd.pseudo_inverse(opts.rank_tol * smax)
            .map_err(|_| DynamicsError::InvalidParameter {
                name: "Jacobian".into(),
                value: f64::NAN,
                reason: "the singular value decomposition failed".into(),
            })?
    };
    let xd = DVector::from_iterator(rows, motions.iter().flat_map(|m| m.1.iter().copied()));
    let v = &pinv * &xd;
    let vel_residual = (&j * &v - &xd).norm();
    if vel_residual > 1e-7 * (1.0 + xd.norm()) {
        return Ok(Err(IkFailure::Unreachable(vel_residual)));
    }
    let zeros = vec![0.0; n];
    let mut rhs = DVector::zeros(rows);
    for (f, (frame, _, xdd)) in motions.iter().enumerate() {
        let bias = frame_classical_acceleration(model, data, frame, q, v.as_slice(), &zeros)?;
        rhs.fixed_rows_mut::<3>(3 * f).copy_from(&(xdd - bias));
    }
    let a = &pinv * rhs;
    Ok(Ok((v.as_slice().to_vec(), a.as_slice().to_vec())))
}
