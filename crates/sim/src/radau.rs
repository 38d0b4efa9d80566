//! A stiff integrator of order 5: the three-stage Radau IIA collocation method with step-size control, after
//! Hairer and Wanner (*Solving Ordinary Differential Equations II*, section IV.8), for closed loops whose fast mode
//! (about `Kd / M`) holds an explicit method's step at its stability limit. It is L-stable, so its step follows
//! the accuracy the tolerances ask for, whatever the gains.
//!
//! One step from `(t, y)` with step `h` solves the stage equations for `Z_i = Y_i - y`,
//!
//! `Z_i = h sum_j a_ij f(t + c_j h, y + Z_j)`, `c = ((4 - sqrt 6) / 10, (4 + sqrt 6) / 10, 1)`,
//!
//! and takes `y_new = y + Z_3` (order 5 at the step's end, order 3 at the stages). The simplified Newton iteration
//! works on `W = T^-1 Z`, where `T^-1 A^-1 T = [[gamma, 0, 0], [0, alpha, -beta], [0, beta, alpha]]`
//! ([`GAMMA`], [`ALPHA`], [`BETA`]: the eigenvalues of `A^-1`), so that each iteration solves one real system with
//! `gamma / h - J` and one complex system with `(alpha + i beta) / h - J` instead of one of three times the size.
//! The Jacobian `J` comes from forward differences and is kept while Newton's method converges fast; the factors
//! are kept while the step size does not change by more than 20 % upward.
//!
//! The local error is estimated as `(gamma / h - J)^-1 (f(t, y) + sum_i e_i Z_i / h)` ([`E`]; evaluated once more
//! at `y + err` after a rejection, which damps the estimate's stiff components), an estimate of order 3, and the
//! next step follows Gustafsson's predictive controller. The dense output of a step is its collocation polynomial
//! (degree 3 through `y` and the three stage values), written exactly in the Dormand-Prince interpolant's basis.
//! The right-hand side is evaluated at the accepted step's end before the step is reported, so its last
//! evaluation is the end point's (as Dormand-Prince's is); that value starts the next step.

// The constants are written to 17 significant digits from a 40-digit computation: the nearest double either way.
#![allow(clippy::excessive_precision)]

use crate::implicit::{ComplexLu, Jacobian, NewtonRate, NewtonStep, RealLu, Trial};
use crate::ode::{initial_step, DenseStep, OdeError, OdeState, OdeStats, OdeSystem};

/// The real eigenvalue of the Radau IIA matrix's inverse `A^-1`: `3 + 3^(2/3) - 3^(1/3)`.
pub const GAMMA: f64 = 3.637_834_252_744_495_7;
/// The real part of the complex eigenvalues of `A^-1`: `3 + (3^(1/3) - 3^(2/3)) / 2`.
pub const ALPHA: f64 = 2.681_082_873_627_752_1;
/// The imaginary part of the complex eigenvalues of `A^-1`: `(3^(5/6) + 3^(7/6)) / 2`.
pub const BETA: f64 = 3.050_430_199_247_410_6;
/// The nodes `c_i`.
pub const C: [f64; 3] = [0.155_051_025_721_682_19, 0.644_948_974_278_317_81, 1.0];
/// The error estimate's weights: `-(13 + 7 sqrt 6) / 3`, `(-13 + 7 sqrt 6) / 3`, `-1 / 3`.
pub const E: [f64; 3] = [-10.048_809_399_827_416, 1.382_142_733_160_748_9, -1.0 / 3.0];
/// `T` (rows): its columns are a real eigenvector of `A^-1` and the real and imaginary parts of the eigenvector of
/// `alpha - i beta`, scaled to a last component of 1 (computed to 40 digits; `tests::transform_blocks_a_inverse`).
const T: [[f64; 3]; 3] = [
    [
        0.094_438_762_488_975_241,
        -0.141_255_295_020_954_21,
        -0.030_029_194_105_147_424,
    ],
    [
        0.250_213_122_965_333_31,
        0.204_129_352_293_799_93,
        0.382_942_112_757_261_94,
    ],
    [1.0, 1.0, 0.0],
];
/// `T^-1` (rows).
const TI: [[f64; 3]; 3] = [
    [
        4.178_718_591_551_904_7,
        0.327_682_820_761_062_39,
        0.523_376_445_499_449_55,
    ],
    [
        -4.178_718_591_551_904_7,
        -0.327_682_820_761_062_39,
        0.476_623_554_500_550_45,
    ],
    [
        -0.502_872_634_945_786_88,
        2.571_926_949_855_605_4,
        -0.596_039_204_828_224_92,
    ],
];
/// Newton iterations per attempt before the Jacobian is refreshed or the step is cut.
const NEWTON_MAXITER: usize = 6;
/// Step-size change limits per step.
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;

/// Tolerances and limits of [`Radau`].
pub type RadauOptions = crate::ImplicitOptions;

/// The Radau IIA integrator (see the module documentation).
#[derive(Debug, Clone)]
pub struct Radau {
    pub(crate) opts: RadauOptions,
    jac: Jacobian,
    /// The factors of `I - (h / gamma) J` and `I - h / (alpha + i beta) J`.
    real: RealLu,
    complex: ComplexLu,
    /// The step size the next call starts with (the last one proposed).
    h_next: Option<f64>,
    /// Counters since creation.
    pub stats: OdeStats,
    budget: crate::ode::StepBudget,
    /// Jacobian evaluations since creation.
    pub jacobians: usize,
    /// Factorisations (a real and a complex one each) since creation.
    pub factorisations: usize,
    /// Set when an [`Radau::integrate`] call stopped early under [`RadauOptions::give_up`]: the time reached (s)
    /// and the mean of the judged trial steps (s); the state returned is the one at that time.
    pub gave_up_at: Option<(f64, f64)>,
}

/// The weights `L_k(s)` of the stage values `Z_1, Z_2, Z_3` in the collocation polynomial
/// `u(s) = sum_k L_k(s) Z_k` of a step (`u(0) = 0`, `u(c_k) = Z_k`), at `s` in units of the step.
fn collocation_weights(s: f64) -> [f64; 3] {
    let nodes = [0.0, C[0], C[1], C[2]];
    let mut w = [1.0; 3];
    for (k, wk) in w.iter_mut().enumerate() {
        let xk = nodes[k + 1];
        for (m, &xm) in nodes.iter().enumerate() {
            if m != k + 1 {
                *wk *= (s - xm) / (xk - xm);
            }
        }
    }
    w
}

/// `sum_j m[i][j] v_j` for each row `i`.
fn combine<S: OdeState>(m: &[[f64; 3]; 3], v: &[S; 3]) -> [S; 3] {
    m.map(|row| {
        v[0].scale(row[0])
            .add_scaled(row[1], &v[1])
            .add_scaled(row[2], &v[2])
    })
}

/// The range of `h_prev / h` over which a step's dense output is [`quartic`] (outside it, and on the first step of
/// a call, the collocation polynomial).
const QUARTIC_RATIO: (f64, f64) = (0.2, 5.0);

/// The dense output of a step `[t, t + h]` from `y` (slope `f`) to `y_new` (slope `f_new`) after a step of size
/// `h_prev` from `y_prev`: the quartic `p(th) = y + h f th + a th^2 + b th^3 + c th^4` through the three points
/// with the two slopes (Hermite-Birkhoff interpolation). Its error is `O(h^5)`, from end points of order 5, where
/// the collocation polynomial's is `O(h^4)`, from stages of order 3 (on the thesis circle at the default tolerances,
/// 3.8e-7 rad against 1.1e-6). With `rho = h_prev / h`, `R1 = y_new - y - h f`, `R2 = h (f_new - f)` and
/// `R3 = y_prev - y + rho h f`, the conditions `p(1) = y_new`, `p'(1) = h f_new`, `p(-rho) = y_prev` give
/// `a = rho (3 rho + 4) / (rho + 1)^2 R1 - rho / (rho + 1) R2 + R3 / (rho^2 (rho + 1)^2)`,
/// `b = -2 (rho^2 - 2) / (rho + 1)^2 R1 + (rho - 1) / (rho + 1) R2 - 2 R3 / (rho^2 (rho + 1)^2)`,
/// `c = -(2 rho + 3) / (rho + 1)^2 R1 + R2 / (rho + 1) + R3 / (rho^2 (rho + 1)^2)`.
fn quartic<S: OdeState>(
    t: f64,
    h: f64,
    (y_prev, h_prev): (&S, f64),
    (y, f): (&S, &S),
    (y_new, f_new): (&S, &S),
) -> DenseStep<S> {
    let rho = h_prev / h;
    let (r1p, r3p) = (
        (rho + 1.0) * (rho + 1.0),
        rho * rho * (rho + 1.0) * (rho + 1.0),
    );
    let hf = f.scale(h);
    let r1 = y_new.add_scaled(-1.0, y).add_scaled(-1.0, &hf);
    let r2 = f_new.add_scaled(-1.0, f).scale(h);
    let r3 = y_prev.add_scaled(-1.0, y).add_scaled(rho, &hf);
    let a = r1
        .scale(rho * (3.0 * rho + 4.0) / r1p)
        .add_scaled(-rho / (rho + 1.0), &r2)
        .add_scaled(1.0 / r3p, &r3);
    let b = r1
        .scale(-2.0 * (rho * rho - 2.0) / r1p)
        .add_scaled((rho - 1.0) / (rho + 1.0), &r2)
        .add_scaled(-2.0 / r3p, &r3);
    let c = r1
        .scale(-(2.0 * rho + 3.0) / r1p)
        .add_scaled(1.0 / (rho + 1.0), &r2)
        .add_scaled(1.0 / r3p, &r3);
    DenseStep::from_polynomial(t, h, |th| {
        // Horner in th: y + th (h f + th (a + th (b + th c))).
        let inner = b.add_scaled(th, &c);
        let inner = a.add_scaled(th, &inner);
        let inner = hf.add_scaled(th, &inner);
        y.add_scaled(th, &inner)
    })
}

/// `x^(1/4)` as two square roots: a tenth of `powf`'s instructions (0.36 M of 10.54 M per thesis run went to
/// `pow`), correctly rounded square roots in place of `pow`'s last-bit rounding.
#[inline]
fn fourth_root(x: f64) -> f64 {
    x.sqrt().sqrt()
}

/// Gustafsson's step-size factor before the safety factor, from this step's and the last accepted step's errors
/// and sizes (the estimate is of order 3).
fn predict_factor(h: f64, last: Option<(f64, f64)>, err: f64) -> f64 {
    let multiplier = match last {
        Some((h_old, err_old)) if err > 0.0 => h / h_old * fourth_root(err_old / err),
        _ => 1.0,
    };
    multiplier.min(1.0) / fourth_root(err)
}

impl Radau {
    /// A new integrator; the first step size is chosen automatically.
    pub fn new(opts: RadauOptions) -> Self {
        Self {
            opts,
            jac: Jacobian::default(),
            real: RealLu::default(),
            complex: ComplexLu::default(),
            h_next: None,
            stats: OdeStats::default(),
            budget: crate::ode::StepBudget::default(),
            jacobians: 0,
            factorisations: 0,
            gave_up_at: None,
        }
    }

    /// The options in use.
    pub fn options(&self) -> &RadauOptions {
        &self.opts
    }

    fn jacobian<S: OdeState, F: OdeSystem<S>>(&mut self, sys: &mut F, t: f64, y: &S, f0: &S) {
        self.stats.rhs_evals += self.jac.fill(sys, t, y, f0);
        self.jacobians += 1;
    }

    /// Factors both matrices for step `h`; `false` when one is singular.
    fn factor(&mut self, h: f64) -> bool {
        self.factorisations += 1;
        let d = ALPHA * ALPHA + BETA * BETA;
        self.real.factor(&self.jac, h / GAMMA)
            && self
                .complex
                .factor(&self.jac, (h * ALPHA / d, -h * BETA / d))
    }

    /// The simplified Newton iteration for the stages of a step `(t, y, h)` from the guess `z`: the stages, the
    /// iterations and the last contraction rate, or `None` when it diverges, stalls or meets a non-finite value.
    fn newton<S: OdeState, F: OdeSystem<S>>(
        &mut self,
        sys: &mut F,
        (t, y, h): (f64, &S, f64),
        mut z: [S; 3],
        tol: f64,
    ) -> Option<([S; 3], usize, f64)> {
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let d = ALPHA * ALPHA + BETA * BETA;
        // (alpha + i beta)^-1 h: the complex system's right-hand side is scaled by it, the real one's by h / gamma.
        let (cr, ci) = (h * ALPHA / d, -h * BETA / d);
        let mut w = combine(&TI, &z);
        let mut verdict = NewtonRate::new(NEWTON_MAXITER, tol);
        for it in 0..NEWTON_MAXITER {
            let f = [0, 1, 2].map(|i| sys.derivative(t + C[i] * h, &y.add_scaled(1.0, &z[i])));
            self.stats.rhs_evals += 3;
            if !f.iter().all(|fi| fi.is_finite()) {
                return None;
            }
            let g = combine(&TI, &f);
            // (T^-1 F)_k - (Lambda W)_k / h.
            let r1 = g[0].add_scaled(-GAMMA / h, &w[0]);
            let r2 = g[1]
                .add_scaled(-ALPHA / h, &w[1])
                .add_scaled(BETA / h, &w[2]);
            let r3 = g[2]
                .add_scaled(-BETA / h, &w[1])
                .add_scaled(-ALPHA / h, &w[2]);
            let dw1 = self.real.solve(&r1.scale(h / GAMMA));
            let (dw2, dw3) = self.complex.solve(
                &r2.scale(cr).add_scaled(-ci, &r3),
                &r2.scale(ci).add_scaled(cr, &r3),
            );
            let dw = [dw1, dw2, dw3];
            let norm = (dw
                .iter()
                .map(|x| S::error_norm(x, y, y, rtol, atol).powi(2))
                .sum::<f64>()
                / 3.0)
                .sqrt();
            let step = verdict.judge(it, norm);
            if step == NewtonStep::Diverges {
                return None;
            }
            for k in 0..3 {
                w[k] = w[k].add_scaled(1.0, &dw[k]);
            }
            z = combine(&T, &w);
            if let NewtonStep::Converged(rate) = step {
                return Some((z, it + 1, rate));
            }
        }
        None
    }

    /// Integrates from `(t0, y0)` to `t1 > t0`, calling `on_step` after every accepted step (the right-hand side's
    /// last evaluation then is the step's end point), and returns `y(t1)`. A call after another one of the same
    /// run starts with the step size and the Jacobian the last one ended with (the Jacobian then counts as stale).
    ///
    /// # Errors
    /// [`OdeError`] when the step size underflows or the step limit is hit; any error of `on_step` stops the
    /// integration and is returned.
    pub fn integrate<S, F, E>(
        &mut self,
        sys: &mut F,
        t0: f64,
        y0: S,
        t1: f64,
        mut on_step: impl FnMut(&DenseStep<S>) -> Result<(), E>,
    ) -> Result<S, E>
    where
        S: OdeState,
        F: OdeSystem<S>,
        E: From<OdeError>,
    {
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let n = y0.dim();
        let mut t = t0;
        let mut y = y0;
        let mut f0 = sys.derivative(t, &y);
        self.stats.rhs_evals += 1;
        let mut h = match self.h_next {
            Some(h) => h,
            None => initial_step(
                sys,
                t,
                &y,
                &f0,
                t1 - t0,
                (rtol, atol, self.opts.h_max),
                3,
                &mut self.stats,
            ),
        };
        let mut jac_current = false;
        if self.jac.ensure(n) || self.jacobians == 0 {
            self.jacobian(sys, t, &y, &f0);
            jac_current = true;
        }
        let newton_tol = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        let mut lu_for = f64::NAN;
        // The last accepted step of this call: its size and stages (the Newton guess extrapolates them) and its
        // error (the step-size controller's memory).
        let mut last: Option<(f64, [S; 3], f64)> = None;
        let mut rejected = false;
        // The start and size of the step before the current one, for the dense output.
        let mut prev: Option<(S, f64)> = None;
        let end = self.opts.run_end.map_or(t1, |e| e.max(t1));
        let accepted_before = self.stats.accepted;
        let mut trial = Trial::new(self.opts.give_up, t0);
        while t < t1 {
            self.budget.attempt(t, end, self.opts.max_steps)?;
            // Land exactly on t1 (stretch the last step by up to 1 %).
            let remaining = t1 - t;
            h = h.min(self.opts.h_max);
            if h >= remaining * 0.99 {
                h = remaining;
            }
            let t_new = if h == remaining { t1 } else { t + h };
            if h != lu_for {
                if !self.factor(h) {
                    self.stats.rejected += 1;
                    h *= 0.5;
                    lu_for = f64::NAN;
                    if h < self.opts.h_min {
                        return Err(OdeError::StepSizeUnderflow { t, h }.into());
                    }
                    continue;
                }
                lu_for = h;
            }
            // The Newton guess: the last step's collocation polynomial continued over this one.
            let guess = match &last {
                Some((h_old, z_old, _)) => {
                    let base = z_old[2];
                    [0, 1, 2].map(|i| {
                        let w = collocation_weights(1.0 + C[i] * h / h_old);
                        z_old[0]
                            .scale(w[0])
                            .add_scaled(w[1], &z_old[1])
                            .add_scaled(w[2], &z_old[2])
                            .add_scaled(-1.0, &base)
                    })
                }
                None => [y.scale(0.0); 3],
            };
            let Some((z, iters, rate)) = self.newton(sys, (t, &y, h), guess, newton_tol) else {
                if !jac_current {
                    self.jacobian(sys, t, &y, &f0);
                    jac_current = true;
                } else {
                    self.stats.rejected += 1;
                    h *= 0.5;
                    if h < self.opts.h_min {
                        return Err(OdeError::StepSizeUnderflow { t, h }.into());
                    }
                }
                lu_for = f64::NAN;
                continue;
            };
            let y_new = y.add_scaled(1.0, &z[2]);
            let ze = z[0]
                .scale(E[0] / h)
                .add_scaled(E[1] / h, &z[1])
                .add_scaled(E[2] / h, &z[2]);
            let mut err = self.real.solve(&f0.add_scaled(1.0, &ze).scale(h / GAMMA));
            let mut err_norm = S::error_norm(&err, &y, &y_new, rtol, atol);
            if rejected && err_norm > 1.0 {
                let fe = sys.derivative(t, &y.add_scaled(1.0, &err));
                self.stats.rhs_evals += 1;
                err = self.real.solve(&fe.add_scaled(1.0, &ze).scale(h / GAMMA));
                err_norm = S::error_norm(&err, &y, &y_new, rtol, atol);
            }
            let safety =
                0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + iters) as f64;
            let memory = last.as_ref().map(|(h_old, _, e_old)| (*h_old, *e_old));
            if !(err_norm <= 1.0) {
                self.stats.rejected += 1;
                rejected = true;
                let factor = if err_norm.is_finite() {
                    predict_factor(h, memory, err_norm)
                } else {
                    0.0
                };
                h *= (safety * factor).max(MIN_FACTOR);
                if h < self.opts.h_min {
                    return Err(OdeError::StepSizeUnderflow { t, h }.into());
                }
                continue;
            }
            // Accept.
            self.stats.accepted += 1;
            rejected = false;
            let recompute_jac = iters > 2 && rate > 1e-3;
            let mut factor = (safety * predict_factor(h, memory, err_norm)).min(MAX_FACTOR);
            if !recompute_jac && (1.0..1.2).contains(&factor) {
                factor = 1.0;
            }
            let f_start = f0;
            f0 = sys.derivative(t_new, &y_new);
            self.stats.rhs_evals += 1;
            let step_h = t_new - t;
            let dense = match prev {
                Some((y_prev, h_prev))
                    if (QUARTIC_RATIO.0..=QUARTIC_RATIO.1).contains(&(h_prev / step_h)) =>
                {
                    quartic(t, step_h, (&y_prev, h_prev), (&y, &f_start), (&y_new, &f0))
                }
                _ => {
                    let (y_step, z_step) = (y, z);
                    DenseStep::from_polynomial(t, step_h, |s| {
                        let w = collocation_weights(s);
                        y_step
                            .add_scaled(w[0], &z_step[0])
                            .add_scaled(w[1], &z_step[1])
                            .add_scaled(w[2], &z_step[2])
                    })
                }
            };
            on_step(&dense)?;
            prev = Some((y, step_h));
            if recompute_jac {
                self.jacobian(sys, t_new, &y_new, &f0);
                jac_current = true;
                lu_for = f64::NAN;
            } else {
                jac_current = false;
            }
            last = Some((h, z, err_norm.max(1e-2)));
            t = t_new;
            y = y_new;
            h *= factor;
            self.h_next = Some(h);
            let done = self.stats.accepted - accepted_before;
            if let Some(mean) = trial.as_mut().and_then(|tr| tr.judge(done, t, t1)) {
                self.gave_up_at = Some((t, mean));
                return Ok(y);
            }
        }
        Ok(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Radau IIA matrix `A` (exact entries in sqrt 6).
    fn radau_a() -> [[f64; 3]; 3] {
        let s6 = 6f64.sqrt();
        [
            [
                (88.0 - 7.0 * s6) / 360.0,
                (296.0 - 169.0 * s6) / 1800.0,
                (-2.0 + 3.0 * s6) / 225.0,
            ],
            [
                (296.0 + 169.0 * s6) / 1800.0,
                (88.0 + 7.0 * s6) / 360.0,
                (-2.0 - 3.0 * s6) / 225.0,
            ],
            [(16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0],
        ]
    }

    fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    }

    /// Rounding of the 17-digit constants, amplified by the products below.
    const CONSTANT_TOL: f64 = 1e-14;

    /// `T^-1 T = 1` and `A T = T Lambda^-1`, i.e. `T^-1 A^-1 T = Lambda`; the nodes are `A`'s row sums, `E` and the
    /// eigenvalues their closed forms.
    #[test]
    fn transform_blocks_a_inverse() {
        let id = mul(&TI, &T);
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (id[i][j] - if i == j { 1.0 } else { 0.0 }).abs() < CONSTANT_TOL,
                    "{id:?}"
                );
            }
        }
        let a = radau_a();
        // A T Lambda = T, with Lambda = [[g, 0, 0], [0, al, -be], [0, be, al]].
        let lambda = [[GAMMA, 0.0, 0.0], [0.0, ALPHA, -BETA], [0.0, BETA, ALPHA]];
        let atl = mul(&mul(&a, &T), &lambda);
        for i in 0..3 {
            for j in 0..3 {
                assert!((atl[i][j] - T[i][j]).abs() < CONSTANT_TOL, "{atl:?}");
            }
            assert!((a[i].iter().sum::<f64>() - C[i]).abs() < CONSTANT_TOL);
        }
        let s6 = 6f64.sqrt();
        assert!((E[0] + (13.0 + 7.0 * s6) / 3.0).abs() < CONSTANT_TOL);
        assert!((E[1] - (-13.0 + 7.0 * s6) / 3.0).abs() < CONSTANT_TOL);
        let (c3, c9) = (3f64.cbrt(), 9f64.cbrt());
        assert!((GAMMA - (3.0 + c9 - c3)).abs() < CONSTANT_TOL);
        assert!((ALPHA - (3.0 + 0.5 * (c3 - c9))).abs() < CONSTANT_TOL);
        assert!((BETA - 0.5 * (3f64.powf(5.0 / 6.0) + 3f64.powf(7.0 / 6.0))).abs() < CONSTANT_TOL);
    }

    use crate::test_state::Arr;
    type S2 = Arr<2>;

    /// A stiff linear oscillator with a slow forced mode: `x' = v`, `v' = -k (x - cos t) - d (v + sin t) - cos t`,
    /// whose solution from `(1, 0)` is `(cos t, -sin t)`; with `d = 2000`, `k = 1e4` its fast mode is about
    /// `-2000` 1/s and its slow one `-5` 1/s.
    struct Stiff;
    const K: f64 = 1e4;
    const D: f64 = 2000.0;

    impl OdeSystem<S2> for Stiff {
        fn derivative(&mut self, t: f64, y: &S2) -> S2 {
            let (x, v) = (y.0[0], y.0[1]);
            Arr([v, -K * (x - t.cos()) - D * (v + t.sin()) - t.cos()])
        }
    }

    /// Error of the dense output against the exact solution over `[0, 2]`, and the counters.
    fn run_stiff(rtol: f64) -> (f64, OdeStats) {
        let mut r = Radau::new(RadauOptions {
            rtol,
            atol: rtol * 1e-2,
            ..RadauOptions::default()
        });
        let mut worst = 0.0f64;
        let y = r
            .integrate::<_, _, OdeError>(&mut Stiff, 0.0, Arr([1.0, 0.0]), 2.0, |step| {
                for k in 0..=10 {
                    let s = step.t + step.h * k as f64 / 10.0;
                    let y = step.eval(s);
                    worst = worst
                        .max((y.0[0] - s.cos()).abs())
                        .max((y.0[1] + s.sin()).abs());
                }
                Ok(())
            })
            .unwrap();
        worst = worst.max((y.0[0] - 2f64.cos()).abs());
        (worst, r.stats)
    }

    /// On the stiff problem the steps follow accuracy, not the fast mode: an explicit method's stability limit is
    /// about 3.3 / 2000 s, so 2 s would take at least 1200 steps; the error follows the tolerance.
    #[test]
    fn stiff_loop_takes_long_accurate_steps() {
        let (err5, s5) = run_stiff(1e-5);
        let (err8, s8) = run_stiff(1e-8);
        assert!(err5 < 1e-5, "{err5:e}");
        assert!(err8 < 1e-8, "{err8:e}");
        assert!(s5.accepted < 60, "{s5:?}");
        assert!(s8.accepted < 300 && s8.accepted > s5.accepted, "{s8:?}");
    }

    /// A non-stiff nonlinear problem with a known solution, `y' = -y^2`, `y(0) = 1`: `y = 1 / (1 + t)` (as the
    /// second component; the first carries `t`). Halving the tolerance by 2^8 shrinks the error by 2^5 or more:
    /// the order-5 solution under the order-3 error control.
    #[test]
    fn error_shrinks_with_the_tolerance() {
        struct Riccati;
        impl OdeSystem<S2> for Riccati {
            fn derivative(&mut self, _t: f64, y: &S2) -> S2 {
                Arr([1.0, -y.0[1] * y.0[1]])
            }
        }
        let err = |rtol: f64| {
            let mut r = Radau::new(RadauOptions {
                rtol,
                atol: rtol,
                ..RadauOptions::default()
            });
            let y = r
                .integrate::<_, _, OdeError>(&mut Riccati, 0.0, Arr([0.0, 1.0]), 3.0, |_| Ok(()))
                .unwrap();
            ((y.0[1] - 0.25).abs(), (y.0[0] - 3.0).abs())
        };
        let (coarse, t_coarse) = err(1e-4);
        let (fine, t_fine) = err(1e-4 / 256.0);
        assert!(t_coarse < 1e-12 && t_fine < 1e-12);
        assert!(fine < coarse / 32.0, "{coarse:e} -> {fine:e}");
        assert!(coarse < 1e-4, "{coarse:e}");
    }
}
