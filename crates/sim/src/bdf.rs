//! A stiff integrator: variable-order numerical differentiation formulas (NDF, orders 1 to [`MAX_ORDER`]) with a
//! quasi-constant step size, in the backward-difference form of Shampine and Reichelt (the MATLAB ODE suite's
//! `ode15s` family), for closed loops whose fast mode (about `Kd / M`) holds an explicit method's step at its
//! stability limit.
//!
//! One step of order `k` from `t_n` with step `h` solves for `y = y_(n+1)`
//!
//! `sum_(j=1..k) gamma_j nabla^j y - kappa_k gamma_k (y - y_pred) = h f(t_(n+1), y)`, `gamma_j = sum_(i<=j) 1/i`,
//!
//! by a simplified Newton iteration on the correction `d = y - y_pred` (predictor `y_pred = sum_(j=0..k) D_j`,
//! the backward differences `D_j` of the past solution on the current step size) with the matrix
//! `I - h / alpha_k J`, `alpha_k = (1 - kappa_k) gamma_k`, where the Jacobian `J` of the right-hand side is formed
//! by forward differences and reused across steps until Newton's method stalls. The local error is estimated as
//! `(kappa_k gamma_k + 1 / (k + 1)) d`; the order moves by at most one after `k + 1` steps of one size, to the
//! order whose estimated error allows the largest next step. A change of step size re-interpolates the
//! differences on the new grid (`D <- (R U)^T D`).
//!
//! Every accepted step is reported as a [`DenseStep`]: the interpolating polynomial of degree `k <= 4` through the
//! step's past points, written exactly in the Dormand-Prince interpolant's basis (so the recorder, the torque
//! peaks and the saturation timer treat both integrators alike). Nothing allocates after the first call: the
//! Jacobian and its factorisation live in buffers kept between calls.

use crate::implicit::{Jacobian, NewtonRate, NewtonStep, RealLu, Trial};
use crate::ode::{initial_step, DenseStep, OdeError, OdeState, OdeStats, OdeSystem};

/// The highest order used (degree of the interpolant; at most 4 so that it is exact in the dense-output basis).
pub const MAX_ORDER: usize = 4;
/// Newton iterations per attempt before the Jacobian is refreshed or the step is cut.
const NEWTON_MAXITER: usize = 4;
/// Step-size change limits per step.
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
/// The NDF coefficients `kappa_k` (Shampine and Reichelt; order 0 unused).
const KAPPA: [f64; MAX_ORDER + 2] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];

/// `gamma_k = sum_(i <= k) 1 / i`.
fn gamma(k: usize) -> f64 {
    (1..=k).map(|i| 1.0 / i as f64).sum()
}

/// `alpha_k = (1 - kappa_k) gamma_k`.
fn alpha(k: usize) -> f64 {
    (1.0 - KAPPA[k]) * gamma(k)
}

/// The error constant `kappa_k gamma_k + 1 / (k + 1)`.
fn error_const(k: usize) -> f64 {
    KAPPA[k] * gamma(k) + 1.0 / (k as f64 + 1.0)
}

/// Tolerances and limits of [`Bdf`].
pub type BdfOptions = crate::ImplicitOptions;

/// The variable-order NDF integrator (see the module documentation).
#[derive(Debug, Clone)]
pub struct Bdf {
    pub(crate) opts: BdfOptions,
    /// The Jacobian `J`.
    jac: Jacobian,
    /// The LU factors of `I - c J`.
    lu: RealLu,
    /// Counters since creation.
    pub stats: OdeStats,
    budget: crate::ode::StepBudget,
    /// Jacobian evaluations since creation.
    pub jacobians: usize,
    /// Factorisations since creation.
    pub factorisations: usize,
    /// Set when an [`Bdf::integrate`] call stopped early under [`BdfOptions::give_up`]: the time reached (s) and
    /// the mean of the judged trial steps (s); the state returned is the one at that time.
    pub gave_up_at: Option<(f64, f64)>,
}

/// The step-size history of a run: the backward differences `D` on the current step `h` at order `k`, and how many
/// steps of this size and order have been taken.
struct Grid<S> {
    d: [S; MAX_ORDER + 3],
    k: usize,
    h: f64,
    n_equal: usize,
}

impl<S: OdeState> Grid<S> {
    /// A step `factor` times the current one, the differences re-interpolated on it.
    fn scale(&mut self, factor: f64) {
        rescale(&mut self.d, self.k, factor);
        self.h *= factor;
        self.n_equal = 0;
    }

    /// After a rejected attempt at `t`: [`Self::scale`], and an error once the step falls below `h_min`.
    fn retry(&mut self, factor: f64, h_min: f64, t: f64) -> Result<(), OdeError> {
        self.scale(factor);
        if self.h < h_min {
            return Err(OdeError::StepSizeUnderflow { t, h: self.h });
        }
        Ok(())
    }
}

/// `(R U)` for a step-size change by `factor` at order `k` (only the leading `(k + 1) x (k + 1)` block is used).
fn rescale_matrix(k: usize, factor: f64) -> [[f64; MAX_ORDER + 1]; MAX_ORDER + 1] {
    // R(f)[i][j] = prod_(m=1..i) (m - 1 - f j) / m for i >= 1, R[0][j] = 1; U = R(1).
    let r = |f: f64| {
        let mut m = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        for j in 0..=k {
            m[0][j] = 1.0;
            for i in 1..=k {
                m[i][j] = m[i - 1][j] * ((i as f64 - 1.0 - f * j as f64) / i as f64);
            }
        }
        m
    };
    let (rf, u) = (r(factor), r(1.0));
    let mut ru = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for (i, row) in ru.iter_mut().enumerate().take(k + 1) {
        for (j, x) in row.iter_mut().enumerate().take(k + 1) {
            *x = (0..=k).map(|m| rf[i][m] * u[m][j]).sum();
        }
    }
    ru
}

/// Re-expresses the differences `d[0..=k]` on a step size `factor` times the current one.
fn rescale<S: OdeState>(d: &mut [S; MAX_ORDER + 3], k: usize, factor: f64) {
    if factor == 1.0 {
        return;
    }
    let ru = rescale_matrix(k, factor);
    let old = *d;
    for (i, di) in d.iter_mut().enumerate().take(k + 1).skip(1) {
        // D_i <- sum_j RU[j][i] D_j (RU[j][0] = delta_j0, so D_0 stays).
        let mut acc = old[0].scale(ru[0][i]);
        for (j, dj) in old.iter().enumerate().take(k + 1).skip(1) {
            acc = acc.add_scaled(ru[j][i], dj);
        }
        *di = acc;
    }
}

impl Bdf {
    /// A new integrator; the first step size is chosen automatically.
    pub fn new(opts: BdfOptions) -> Self {
        Self {
            opts,
            jac: Jacobian::default(),
            lu: RealLu::default(),
            stats: OdeStats::default(),
            budget: crate::ode::StepBudget::default(),
            jacobians: 0,
            factorisations: 0,
            gave_up_at: None,
        }
    }

    /// The options in use.
    pub fn options(&self) -> &BdfOptions {
        &self.opts
    }

    /// `J = df/dy` at `(t, y)` by forward differences (`f0 = f(t, y)`), `n` evaluations.
    fn jacobian<S: OdeState, F: OdeSystem<S>>(&mut self, sys: &mut F, t: f64, y: &S, f0: &S) {
        self.stats.rhs_evals += self.jac.fill(sys, t, y, f0);
        self.jacobians += 1;
    }

    /// The simplified Newton iteration for the correction `d = y - y_pred` at `t_new` with the factored
    /// `I - c J`: `(y, d, iterations)`, or `None` when it diverges or does not converge in [`NEWTON_MAXITER`]
    /// iterations (the contraction rate predicts the remaining error, Shampine and Reichelt's test).
    fn newton<S: OdeState, F: OdeSystem<S>>(
        &mut self,
        sys: &mut F,
        t_new: f64,
        y_pred: &S,
        psi: &S,
        c: f64,
        newton_tol: f64,
    ) -> Option<(S, S, usize)> {
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let mut y = *y_pred;
        let mut corr = y_pred.scale(0.0);
        let mut verdict = NewtonRate::new(NEWTON_MAXITER, newton_tol);
        for it in 0..NEWTON_MAXITER {
            let fy = sys.derivative(t_new, &y);
            self.stats.rhs_evals += 1;
            if !fy.is_finite() {
                return None;
            }
            let b = fy.scale(c).add_scaled(-1.0, psi).add_scaled(-1.0, &corr);
            let dy = self.lu.solve(&b);
            let step = verdict.judge(it, S::error_norm(&dy, y_pred, y_pred, rtol, atol));
            if step == NewtonStep::Diverges {
                return None;
            }
            y = y.add_scaled(1.0, &dy);
            corr = corr.add_scaled(1.0, &dy);
            if let NewtonStep::Converged(_) = step {
                return Some((y, corr, it + 1));
            }
        }
        None
    }

    /// Integrates from `(t0, y0)` to `t1 > t0`, calling `on_step` after every accepted step, and returns `y(t1)`.
    /// Each call starts at order 1 from the derivative at `t0` (the method is meant for one long segment:
    /// continuous control); the step size carries over from the first step's automatic choice only.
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
        self.jac.ensure(n);
        let newton_tol = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        let mut t = t0;
        let f0 = sys.derivative(t, &y0);
        self.stats.rhs_evals += 1;
        let span = t1 - t0;
        let h = initial_step(
            sys,
            t,
            &y0,
            &f0,
            span,
            (rtol, atol, self.opts.h_max),
            2,
            &mut self.stats,
        );
        self.jacobian(sys, t, &y0, &f0);
        let mut jac_current = true;
        let mut g = Grid {
            d: [y0.scale(0.0); MAX_ORDER + 3],
            k: 1,
            h,
            n_equal: 0,
        };
        g.d[0] = y0;
        g.d[1] = f0.scale(h);
        let mut lu_for = f64::NAN;
        let accepted_before = self.stats.accepted;
        let mut trial = Trial::new(self.opts.give_up, t0);
        let end = self.opts.run_end.map_or(t1, |e| e.max(t1));
        while t < t1 {
            self.budget.attempt(t, end, self.opts.max_steps)?;
            // Land exactly on t1 (stretch the last step by up to 1 %).
            let remaining = t1 - t;
            let mut h_try = g.h.min(self.opts.h_max);
            if h_try >= remaining * 0.99 {
                h_try = remaining;
            }
            if h_try != g.h {
                rescale(&mut g.d, g.k, h_try / g.h);
                g.h = h_try;
                g.n_equal = 0;
            }
            let last = g.h == remaining;
            let t_new = if last { t1 } else { t + g.h };
            let c = g.h / alpha(g.k);
            if c != lu_for {
                self.factorisations += 1;
                if !self.lu.factor(&self.jac, c) {
                    // `I - c J` is singular (`c` meets the inverse of an eigenvalue of J): another step size.
                    self.stats.rejected += 1;
                    g.retry(0.5, self.opts.h_min, t)?;
                    continue;
                }
                lu_for = c;
            }
            let (y_pred, psi) = predict(&g.d, g.k);
            let solved = self.newton(sys, t_new, &y_pred, &psi, c, newton_tol);
            let Some((y, corr, iters)) = solved.filter(|(y, ..)| y.is_finite()) else {
                if !jac_current {
                    let fp = sys.derivative(t_new, &y_pred);
                    self.stats.rhs_evals += 1;
                    self.jacobian(sys, t_new, &y_pred, &fp);
                    jac_current = true;
                    lu_for = f64::NAN;
                } else {
                    self.stats.rejected += 1;
                    g.retry(0.5, self.opts.h_min, t)?;
                }
                continue;
            };
            let safety =
                0.9 * (2 * NEWTON_MAXITER + 1) as f64 / (2 * NEWTON_MAXITER + iters) as f64;
            let k = g.k;
            let err_norm = S::error_norm(&corr.scale(error_const(k)), &y, &y, rtol, atol);
            if err_norm > 1.0 {
                self.stats.rejected += 1;
                let factor = (safety * err_norm.powf(-1.0 / (k as f64 + 1.0))).max(MIN_FACTOR);
                g.retry(factor, self.opts.h_min, t)?;
                continue;
            }
            // Accept: update the differences.
            self.stats.accepted += 1;
            g.n_equal += 1;
            let d = &mut g.d;
            d[k + 2] = corr.add_scaled(-1.0, &d[k + 1]);
            d[k + 1] = corr;
            for i in (0..=k).rev() {
                d[i] = d[i].add_scaled(1.0, &d[i + 1]);
            }
            jac_current = false;
            on_step(&dense(&g.d, k, t, t_new))?;
            t = t_new;
            let done = self.stats.accepted - accepted_before;
            if let Some(mean) = trial.as_mut().and_then(|tr| tr.judge(done, t, t1)) {
                self.gave_up_at = Some((t, mean));
                return Ok(g.d[0]);
            }
            if g.n_equal < k + 1 {
                continue;
            }
            // Order and step for what follows.
            let (best, order) = next_order(&g.d, k, err_norm, &y, (rtol, atol));
            g.k = order;
            let factor = (safety * best).min(MAX_FACTOR);
            g.scale(factor.min(self.opts.h_max / g.h));
        }
        Ok(g.d[0])
    }
}

/// The predictor `y_pred = sum_(j=0..k) D_j` and the history term `psi = sum_(j=1..k) gamma_j D_j / alpha_k`.
fn predict<S: OdeState>(d: &[S; MAX_ORDER + 3], k: usize) -> (S, S) {
    let mut y_pred = d[0];
    for dj in d.iter().take(k + 1).skip(1) {
        y_pred = y_pred.add_scaled(1.0, dj);
    }
    let mut psi = d[1].scale(gamma(1) / alpha(k));
    for (j, dj) in d.iter().enumerate().take(k + 1).skip(2) {
        psi = psi.add_scaled(gamma(j) / alpha(k), dj);
    }
    (y_pred, psi)
}

/// The order for the next steps (`k - 1`, `k` or `k + 1`, within `1..=MAX_ORDER`) and its step factor before the
/// safety factor: the one whose estimated error (`err_norm` at `k`; from `D_k` and `D_(k+2)` at the neighbours)
/// allows the largest step.
fn next_order<S: OdeState>(
    d: &[S; MAX_ORDER + 3],
    k: usize,
    err_norm: f64,
    y: &S,
    (rtol, atol): (f64, f64),
) -> (f64, usize) {
    let norm = |x: &S| S::error_norm(x, y, y, rtol, atol);
    let e_down = if k > 1 {
        norm(&d[k].scale(error_const(k - 1)))
    } else {
        f64::INFINITY
    };
    let e_up = if k < MAX_ORDER {
        norm(&d[k + 2].scale(error_const(k + 1)))
    } else {
        f64::INFINITY
    };
    let f_of = |e: f64, p: usize| {
        if e == 0.0 {
            MAX_FACTOR
        } else {
            e.powf(-1.0 / (p as f64 + 1.0))
        }
    };
    let down = k.saturating_sub(1).max(1);
    [
        (f_of(e_down, down), down),
        (f_of(err_norm, k), k),
        (f_of(e_up, k + 1), (k + 1).min(MAX_ORDER)),
    ]
    .into_iter()
    .fold((f64::NEG_INFINITY, k), |a, b| if b.0 > a.0 { b } else { a })
}

/// The step `[t_old, t_new]`'s interpolant `y(s) = D_0 + sum_(j=1..k) D_j prod_(m<j) (s - t_new + m h) / ((m + 1) h)`
/// (degree `k <= 4`), written exactly in the Dormand-Prince dense-output basis ([`DenseStep::from_polynomial`]).
fn dense<S: OdeState>(d: &[S; MAX_ORDER + 3], k: usize, t_old: f64, t_new: f64) -> DenseStep<S> {
    let h = t_new - t_old;
    let at = |th: f64| {
        // s - t_new = (th - 1) h, so each factor is (th - 1 + m) / (m + 1).
        let mut y = d[0];
        let mut p = 1.0;
        for (j, dj) in d.iter().enumerate().take(k + 1).skip(1) {
            let m = (j - 1) as f64;
            p *= (th - 1.0 + m) / (m + 1.0);
            y = y.add_scaled(p, dj);
        }
        y
    };
    DenseStep::from_polynomial(t_old, h, at)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::test_state::Arr;
    type S2 = Arr<2>;

    /// A stiff linear system with a slow forced mode: `y1' = -1000 (y1 - cos t) - sin t` (solution `cos t` once
    /// the fast transient dies), `y2' = -y2` (`e^-t`).
    struct Stiff;
    impl OdeSystem<S2> for Stiff {
        fn derivative(&mut self, t: f64, y: &S2) -> S2 {
            Arr([-1000.0 * (y.0[0] - t.cos()) - t.sin(), -y.0[1]])
        }
    }

    #[test]
    fn stiff_solution_is_accurate_with_few_steps() {
        const TOL: f64 = 1e-5;
        let mut bdf = Bdf::new(BdfOptions {
            rtol: 1e-7,
            atol: 1e-9,
            ..Default::default()
        });
        let mut worst = 0.0f64;
        let y = bdf
            .integrate::<_, _, OdeError>(&mut Stiff, 0.0, Arr([1.0, 1.0]), 10.0, |step| {
                // The interpolant at the step's midpoint and end, against the exact solution.
                for s in [0.5, 1.0] {
                    let t = step.t + s * step.h;
                    let y = step.eval(t);
                    worst = worst
                        .max((y.0[0] - t.cos()).abs())
                        .max((y.0[1] - (-t).exp()).abs());
                }
                Ok(())
            })
            .unwrap();
        assert!((y.0[0] - 10f64.cos()).abs() < TOL, "{y:?}");
        assert!((y.0[1] - (-10f64).exp()).abs() < TOL, "{y:?}");
        assert!(worst < TOL, "worst interpolated error {worst:e}");
        // An explicit method needs at least 10 / (3.3 / 1000) = 3000 steps here.
        assert!(bdf.stats.accepted < 1000, "{:?}", bdf.stats);
    }

    /// `y' = -y` in both components: not stiff.
    struct Mild;
    impl OdeSystem<S2> for Mild {
        fn derivative(&mut self, _t: f64, y: &S2) -> S2 {
            y.scale(-1.0)
        }
    }

    /// Dormand-Prince's stiffness test fires on the stiff system, with the fast mode (1000 1/s) and the step held
    /// at the stability limit, and returns the state where it stopped; on the mild one it never fires.
    #[test]
    fn dormand_prince_detects_the_stiff_system_only() {
        use crate::ode::{Dopri5, Dopri5Options, STIFF_H_RHO};
        const RHO_TOL: f64 = 0.1;
        const TOL: f64 = 1e-4;
        let opts = Dopri5Options {
            stiffness_exit: Some(STIFF_H_RHO),
            ..Default::default()
        };
        let mut dp = Dopri5::new(opts);
        let y = dp
            .integrate::<_, _, OdeError>(&mut Stiff, 0.0, Arr([1.0, 1.0]), 10.0, |_| Ok(()))
            .unwrap();
        let exit = dp.stiff_at.expect("the stiff system is detected");
        assert!(exit.t < 2.0, "{exit:?}");
        assert!((exit.rho / 1000.0 - 1.0).abs() < RHO_TOL, "{exit:?}");
        assert!(
            (STIFF_H_RHO..4.0).contains(&(exit.h * exit.rho)),
            "{exit:?}"
        );
        assert!(
            (y.0[0] - exit.t.cos()).abs() < TOL && (y.0[1] - (-exit.t).exp()).abs() < TOL,
            "{y:?}"
        );
        let mut dp = Dopri5::new(opts);
        let y = dp
            .integrate::<_, _, OdeError>(&mut Mild, 0.0, Arr([1.0, 1.0]), 10.0, |_| Ok(()))
            .unwrap();
        assert_eq!(dp.stiff_at, None);
        assert!((y.0[0] - (-10f64).exp()).abs() < TOL, "{y:?}");
    }

    /// With `give_up`, the method stops after the trial steps when the second half of them averages less than the
    /// given step, at the time the steps reached and with the state there; with a small enough floor it runs to
    /// the end.
    #[test]
    fn give_up_stops_after_short_trial_steps_only() {
        const TRIAL: usize = 20;
        const TOL: f64 = 1e-5;
        let run = |floor: f64| {
            let mut bdf = Bdf::new(BdfOptions {
                rtol: 1e-7,
                atol: 1e-9,
                give_up: Some((TRIAL, floor)),
                ..Default::default()
            });
            let mut steps = 0usize;
            let (mut t_half, mut t_last) = (0.0, 0.0);
            let y = bdf
                .integrate::<_, _, OdeError>(&mut Stiff, 0.0, Arr([1.0, 1.0]), 10.0, |step| {
                    steps += 1;
                    t_last = step.t_end();
                    if steps == TRIAL / 2 {
                        t_half = t_last;
                    }
                    Ok(())
                })
                .unwrap();
            (bdf.gave_up_at, y, steps, t_half, t_last)
        };
        let (gave_up, y, steps, t_half, t_last) = run(1e3);
        let (t, mean) = gave_up.expect("20 steps average less than 1000 s");
        assert_eq!((steps, t), (TRIAL, t_last));
        // The judged steps are the second half of the trial (the first ones ramp up from order 1).
        let judged = (t - t_half) / (TRIAL / 2) as f64;
        assert!(
            t_half > 0.0 && (mean - judged).abs() < 1e-15,
            "{mean} vs {judged}"
        );
        assert!((y.0[0] - t.cos()).abs() < TOL, "{y:?} at {t}");
        let (gave_up, y, _, _, t_last) = run(1e-9);
        assert_eq!((gave_up, t_last), (None, 10.0));
        assert!((y.0[0] - 10f64.cos()).abs() < TOL, "{y:?}");
    }

    #[test]
    fn a_step_size_change_keeps_the_interpolating_polynomial() {
        // Differences of a cubic on step 1, rescaled to step 0.5, must be those of the same cubic on step 0.5.
        let p = |s: f64| Arr([1.0 + 2.0 * s - 0.5 * s * s + 0.25 * s * s * s, 0.0]);
        let diffs = |h: f64| {
            let pts: Vec<S2> = (0..4).map(|i| p(-(i as f64) * h)).collect();
            let mut d = [Arr([0.0; 2]); MAX_ORDER + 3];
            let mut cur = pts.clone();
            for (j, dj) in d.iter_mut().enumerate().take(4) {
                *dj = cur[0];
                cur = (0..cur.len().saturating_sub(1))
                    .map(|i| cur[i].add_scaled(-1.0, &cur[i + 1]))
                    .collect();
                let _ = j;
            }
            d
        };
        let mut d = diffs(1.0);
        rescale(&mut d, 3, 0.5);
        let want = diffs(0.5);
        for j in 0..4 {
            assert!(
                (d[j].0[0] - want[j].0[0]).abs() < 1e-12,
                "D{j}: {:?} vs {:?}",
                d[j],
                want[j]
            );
        }
    }
}
