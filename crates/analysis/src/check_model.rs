//! Numerical checks of the model properties the certificate relies on (docs/theory.md A1, A2 and §1), each with the
//! worst residual over seeded random states:
//! * `M(q)` symmetric positive definite;
//! * `Mdot - 2C` skew-symmetric (`Mdot` by central differences of `M` along `v`);
//! * `C(q, x) y = C(q, y) x`;
//! * `G = dU/dq` (central differences of the potential energy);
//! * passivity: with zero torque and no friction the energy is constant along a simulated motion (RK4, its step
//!   halved while the drift is above the tolerance, so that the integrator's own error is not taken for the model's).

use armctl_dynamics::sampling::SplitMix64;
use armctl_dynamics::{Dynamics, MatN, VecN};
use serde::Serialize;

/// The horizon of the passivity check (s).
pub const PASSIVITY_HORIZON: f64 = 2.0;
/// The first RK4 step of the passivity check (s).
pub const PASSIVITY_STEP: f64 = 1e-4;
/// The smallest RK4 step it halves to (s): 1/8 of the first, 160,000 steps.
pub const PASSIVITY_MIN_STEP: f64 = 1.25e-5;
/// The largest energy drift it passes, relative to the initial energy (or kinetic energy, if larger).
pub const PASSIVITY_TOL: f64 = 1e-8;

/// One property, its worst residual and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PropertyCheck {
    /// Name of the property.
    pub property: String,
    /// Worst residual found (relative unless the name says otherwise).
    pub worst_residual: f64,
    /// Tolerance the residual is held to.
    pub tolerance: f64,
    /// `worst_residual <= tolerance`.
    pub pass: bool,
    /// Extra detail (e.g. the smallest eigenvalue seen).
    pub detail: String,
}

/// Seeded random joint vectors in [-scale, scale)^N.
fn random_vec<const N: usize>(rng: &mut SplitMix64, scale: f64) -> VecN<N> {
    VecN::from_fn(|_, _| rng.symmetric(scale))
}

/// Runs every check on `samples` random states (q in [-pi, pi]^N, v in [-3, 3]^N) from `seed`.
pub fn check_model<const N: usize, D: Dynamics<N>>(
    model: &D,
    samples: usize,
    seed: u64,
) -> Vec<PropertyCheck> {
    let mut rng = SplitMix64::new(seed);
    let mut ws = model.workspace();
    let (mut asym, mut min_eig, mut skew, mut sym_c, mut grad) =
        (0.0f64, f64::INFINITY, 0.0f64, 0.0f64, 0.0f64);
    const H: f64 = 1e-6;
    for _ in 0..samples {
        let q = random_vec::<N>(&mut rng, std::f64::consts::PI);
        let v = random_vec::<N>(&mut rng, 3.0);
        let w = random_vec::<N>(&mut rng, 3.0);
        let m = model.mass_matrix(&mut ws, &q);
        let scale = m.norm().max(1e-300);
        asym = asym.max((m - m.transpose()).norm() / scale);
        let d = nalgebra::DMatrix::from_iterator(N, N, m.iter().copied());
        min_eig = min_eig.min(d.symmetric_eigenvalues().min());
        let mdot: MatN<N> = (model.mass_matrix(&mut ws, &(q + v * H))
            - model.mass_matrix(&mut ws, &(q - v * H)))
            / (2.0 * H);
        let c = model.coriolis_matrix(&mut ws, &q, &v);
        let n = mdot - c * 2.0;
        // Relative to `|Mdot| + |C| + |M| |v|`: the last term is the size a wrong `C` or `Mdot` shows at, and it
        // keeps the central differences' rounding (about eps |M| / H, 2e-10 |M|) far below the tolerance when
        // `M` hardly varies (a heavy first link, a feather-light second one).
        let skew_scale = mdot.norm() + c.norm() + scale * v.norm();
        skew = skew.max((n + n.transpose()).norm() / skew_scale.max(f64::MIN_POSITIVE));
        let cxy = model.coriolis_matrix(&mut ws, &q, &v) * w;
        let cyx = model.coriolis_matrix(&mut ws, &q, &w) * v;
        let c_scale = cxy.norm() + cyx.norm() + scale * v.norm() * w.norm();
        sym_c = sym_c.max((cxy - cyx).norm() / c_scale.max(f64::MIN_POSITIVE));
        let g = model.gravity(&mut ws, &q);
        let mut fd = VecN::<N>::zeros();
        for j in 0..N {
            let mut dq = VecN::<N>::zeros();
            dq[j] = H;
            fd[j] = (model.potential_energy(&mut ws, &(q + dq))
                - model.potential_energy(&mut ws, &(q - dq)))
                / (2.0 * H);
        }
        // Relative to `|G| + 1e-3 |U|`: central differences of `U` round to about eps |U| / H (2e-10 |U|), which
        // an offset of the potential (a base high above the origin, heavy links) can make larger than 1e-6 |G|.
        let u = model.potential_energy(&mut ws, &q).abs();
        grad = grad.max((fd - g).norm() / (g.norm() + 1e-3 * u).max(f64::MIN_POSITIVE));
    }
    // Passivity: RK4 for 2 s from a random state, zero torque (friction excluded by using the frictionless
    // equations M a = -C v - G), at 0.1 ms and, while the drift is above the tolerance, at half the step, down to
    // PASSIVITY_MIN_STEP: RK4's own energy error falls 16-fold per halving, a model that is not passive does not
    // (a robot with light links moving fast, e.g. anymal-kinova's, needs 0.05 ms).
    let q0 = random_vec::<N>(&mut rng, 1.0);
    let v0 = random_vec::<N>(&mut rng, 2.0);
    let energy = |ws: &mut D::Workspace, q: &VecN<N>, v: &VecN<N>| {
        model.kinetic_energy(ws, q, v) + model.potential_energy(ws, q)
    };
    let accel = |ws: &mut D::Workspace, q: &VecN<N>, v: &VecN<N>| {
        let m = model.mass_matrix(ws, q);
        let rhs = -model.nonlinear_effects(ws, q, v);
        m.cholesky()
            .map(|ch| ch.solve(&rhs))
            .unwrap_or_else(|| VecN::from_element(f64::NAN))
    };
    let e0 = energy(&mut ws, &q0, &v0);
    let escale = e0
        .abs()
        .max(model.kinetic_energy(&mut ws, &q0, &v0))
        .max(1e-12);
    let mut drift_at = |h: f64| {
        let (mut q, mut v) = (q0, v0);
        let mut drift = 0.0f64;
        for _ in 0..(PASSIVITY_HORIZON / h).round() as usize {
            let k1v = accel(&mut ws, &q, &v);
            let k1q = v;
            let k2v = accel(&mut ws, &(q + k1q * (h / 2.0)), &(v + k1v * (h / 2.0)));
            let k2q = v + k1v * (h / 2.0);
            let k3v = accel(&mut ws, &(q + k2q * (h / 2.0)), &(v + k2v * (h / 2.0)));
            let k3q = v + k2v * (h / 2.0);
            let k4v = accel(&mut ws, &(q + k3q * h), &(v + k3v * h));
            let k4q = v + k3v * h;
            q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
            v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
            // NaN-safe: a non-finite energy is an infinite drift.
            let d = (energy(&mut ws, &q, &v) - e0).abs();
            drift = if d.is_nan() {
                f64::INFINITY
            } else {
                drift.max(d)
            };
        }
        drift / escale
    };
    let mut h = PASSIVITY_STEP;
    let mut drift = drift_at(h);
    while drift > PASSIVITY_TOL && h / 2.0 >= PASSIVITY_MIN_STEP {
        h /= 2.0;
        drift = drift_at(h);
    }
    let check = |property: &str, worst: f64, tol: f64, detail: String| PropertyCheck {
        property: property.into(),
        worst_residual: worst,
        tolerance: tol,
        pass: worst <= tol,
        detail,
    };
    vec![
        check("M(q) symmetric", asym, 1e-12, String::new()),
        PropertyCheck {
            property: "M(q) positive definite (smallest eigenvalue seen)".into(),
            worst_residual: min_eig,
            tolerance: 0.0,
            pass: min_eig > 0.0,
            detail: format!("min eigenvalue {min_eig:.6e}"),
        },
        check(
            "Mdot - 2C skew-symmetric (Mdot by central differences)",
            skew,
            1e-6,
            format!("{samples} states"),
        ),
        check(
            "C(q,x)y = C(q,y)x",
            sym_c,
            1e-12,
            format!("{samples} states"),
        ),
        check("G = dU/dq (central differences)", grad, 1e-6, String::new()),
        check(
            "passivity: energy constant with zero torque (RK4, 2 s)",
            drift,
            PASSIVITY_TOL,
            format!("initial energy {e0:.6} J, RK4 step {:.3} ms", h * 1e3),
        ),
    ]
}
