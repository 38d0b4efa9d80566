//! Explicit ODE integrators for `y' = f(t, y)`: fixed-step classic Runge-Kutta 4 and adaptive Dormand-Prince
//! 5(4) with Hairer's step-size control and the 4th-order continuous extension (dense output).
//!
//! The integrators are generic over [`OdeState`] (a small fixed-size vector type), never allocate, and report every
//! accepted Dormand-Prince step as a [`DenseStep`] that can be evaluated anywhere inside the step.

/// A state vector the integrators can combine (plain numbers: `Send` and `Sync`, so that a run can record on a
/// second thread, [`crate::helper`]).
pub trait OdeState: Copy + Send + Sync {
    /// `self + h k`.
    fn add_scaled(&self, h: f64, k: &Self) -> Self;
    /// `s self`.
    fn scale(&self, s: f64) -> Self;
    /// Hairer's error norm `sqrt(mean_i (err_i / (atol + rtol max(|y0_i|, |y1_i|)))^2)`.
    fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64;
    /// Whether every component is finite.
    fn is_finite(&self) -> bool;
    /// Largest absolute component.
    fn max_abs(&self) -> f64;
    /// Number of components (the implicit integrator's Jacobian is `dim x dim`).
    fn dim(&self) -> usize;
    /// Component `i < dim`.
    fn get(&self, i: usize) -> f64;
    /// Sets component `i < dim`.
    fn set(&mut self, i: usize, x: f64);
}

/// The right-hand side `f(t, y)`; `&mut self` so that it can own scratch space.
pub trait OdeSystem<S> {
    /// `y' = f(t, y)`.
    fn derivative(&mut self, t: f64, y: &S) -> S;
}

/// Errors of the adaptive integrator.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OdeError {
    /// The step size fell below the smallest allowed step.
    #[error("step size {h:.3e} s fell below the minimum at t = {t:.9} s (the solution is too stiff or not finite)")]
    StepSizeUnderflow {
        /// Time reached.
        t: f64,
        /// The rejected step size.
        h: f64,
    },
    /// Too many steps: the integrator's budget over all its calls (one run) is spent.
    #[error("more than {max_steps} steps needed before t = {t:.9} s")]
    TooManySteps {
        /// Time reached.
        t: f64,
        /// The limit.
        max_steps: usize,
    },
    /// The steps stay so short that the run cannot end within the budget: at the pace of the last
    /// [`STALL_WINDOW`] steps, what is left of the run (or of the call, without a `run_end` option) needs more
    /// than [`STALL_FACTOR`] times the steps left.
    #[error(
        "the last {window} steps before t = {t:.9} s advanced {advanced:.3e} s: at that pace the remaining \
         {remaining:.6} s need about {projected:.1e} steps, more than ten times the {left} left of the run's limit \
         of {max_steps}"
    )]
    Stalled {
        /// Time reached.
        t: f64,
        /// Steps in the window judged ([`STALL_WINDOW`]).
        window: usize,
        /// Time the window advanced (s).
        advanced: f64,
        /// Time left in the run (s).
        remaining: f64,
        /// Steps that time needs at the window's pace.
        projected: f64,
        /// Steps left of the limit.
        left: usize,
        /// The limit.
        max_steps: usize,
    },
}

/// Steps in one progress window of the pace check ([`OdeError::Stalled`]).
pub const STALL_WINDOW: usize = 100_000;
/// How far beyond the steps left a projection must reach before the pace check stops a run early. A run that
/// would need ten times its remaining budget at its recent pace is stuck (a discontinuous right-hand side
/// chattering at a switching surface, steps near the floor); stopping it after one window instead of after the
/// whole budget turns minutes into a fraction of a second when the steps collapse to the floor. A smooth stiff loop
/// does not come close: the explicit step is held at the fast mode's stability limit, about `3.3 / rho`, so even
/// `rho = 1e6` 1/s takes a 5 s run in about 1.5e6 steps.
/// ([`OdeError::Stalled`]'s message says "ten times".)
pub const STALL_FACTOR: f64 = 10.0;

/// The step budget of one integrator over every call it makes (one run: a sampled loop calls once per sample, so a
/// per-call limit would multiply by the number of samples), with the early stop of [`OdeError::Stalled`].
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StepBudget {
    /// Steps attempted since creation.
    attempts: usize,
    /// Attempts at the end of the current window (a comparison per step, not a division).
    window_end: usize,
    /// Time at the start of the current window.
    window_t: f64,
}

impl StepBudget {
    /// Counts one attempted step at `t` of a run that ends at `t1`.
    ///
    /// # Errors
    /// [`OdeError::TooManySteps`] once more than `max_steps` were attempted; [`OdeError::Stalled`] at the end of a
    /// window whose pace leaves the run short of its end by more than [`STALL_FACTOR`] times the steps left.
    #[inline]
    pub(crate) fn attempt(&mut self, t: f64, t1: f64, max_steps: usize) -> Result<(), OdeError> {
        if self.attempts == self.window_end {
            self.window(t, t1, max_steps)?;
        }
        self.attempts += 1;
        if self.attempts > max_steps {
            return Err(OdeError::TooManySteps { t, max_steps });
        }
        Ok(())
    }

    /// The pace check at the end of a window (once every [`STALL_WINDOW`] steps), and the start of the next.
    #[cold]
    #[inline(never)]
    fn window(&mut self, t: f64, t1: f64, max_steps: usize) -> Result<(), OdeError> {
        self.window_end += STALL_WINDOW;
        if self.attempts > 0 {
            let advanced = t - self.window_t;
            let remaining = t1 - t;
            let left = max_steps.saturating_sub(self.attempts);
            let projected = if advanced > 0.0 {
                remaining / advanced * STALL_WINDOW as f64
            } else {
                f64::INFINITY
            };
            if projected > STALL_FACTOR * left as f64 {
                return Err(OdeError::Stalled {
                    t,
                    window: STALL_WINDOW,
                    advanced,
                    remaining,
                    projected,
                    left,
                    max_steps,
                });
            }
        }
        self.window_t = t;
        Ok(())
    }
}

/// `x^p` for `x > 0` to about 1e-4 relative, without libm: used only to choose step sizes, where the accuracy of
/// the factor does not matter (acceptance is decided by the exact error norm).
#[inline]
fn approx_powf(x: f64, p: f64) -> f64 {
    if !(x > 0.0 && x.is_finite()) {
        return if x == 0.0 { 0.0 } else { f64::INFINITY };
    }
    // log2 x = e + log2(m), m in [1, 2).
    let bits = x.to_bits();
    let e = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    // log2(m) on [1, 2): atanh series in u = (m - 1) / (m + 1), |u| <= 1/3.
    let u = (m - 1.0) / (m + 1.0);
    let u2 = u * u;
    let ln_m = 2.0 * u * (1.0 + u2 * (1.0 / 3.0 + u2 * (1.0 / 5.0 + u2 * (1.0 / 7.0 + u2 / 9.0))));
    let y = p * (e as f64 + ln_m * std::f64::consts::LOG2_E);
    // 2^y = 2^k 2^f, f in [0, 1).
    let trunc = y as i64 as f64;
    let k = if trunc > y { trunc - 1.0 } else { trunc };
    let f = (y - k) * std::f64::consts::LN_2;
    let exp_f = 1.0
        + f * (1.0
            + f * (0.5 + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (1.0 / 120.0 + f / 720.0)))));
    let k = k.clamp(-1000.0, 1000.0) as i64;
    exp_f * f64::from_bits(((k + 1023) as u64) << 52)
}

/// One classic Runge-Kutta 4 step of size `h` from `(t, y)`.
#[inline]
pub fn rk4_step<S: OdeState, F: OdeSystem<S>>(sys: &mut F, t: f64, y: &S, h: f64) -> S {
    let k1 = sys.derivative(t, y);
    let k2 = sys.derivative(t + 0.5 * h, &y.add_scaled(0.5 * h, &k1));
    let k3 = sys.derivative(t + 0.5 * h, &y.add_scaled(0.5 * h, &k2));
    let k4 = sys.derivative(t + h, &y.add_scaled(h, &k3));
    y.add_scaled(h / 6.0, &k1)
        .add_scaled(h / 3.0, &k2)
        .add_scaled(h / 3.0, &k3)
        .add_scaled(h / 6.0, &k4)
}

/// Tolerances and limits of the adaptive integrators: [`Dopri5`] ([`Dopri5Options`]) and the implicit
/// [`crate::bdf::Bdf`] and [`crate::radau::Radau`] ([`crate::ImplicitOptions`]). Each method's own field is
/// marked; the other methods leave it unused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveOptions {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step (s); `f64::INFINITY` for none.
    pub h_max: f64,
    /// Smallest step (s) before [`OdeError::StepSizeUnderflow`].
    pub h_min: f64,
    /// Largest number of attempted steps over every `integrate` call of one integrator (one run).
    pub max_steps: usize,
    /// The end of the whole run (s), for the pace check of [`OdeError::Stalled`]; `None`: the end of each call
    /// (a loop that calls once per control sample should give its horizon).
    pub run_end: Option<f64>,
    /// Dormand-Prince only. `Some(limit)`: stop early when the loop is stiff (see [`Dopri5::stiff_at`]), a step
    /// counting as held at the stability limit when `h rho > limit` (Hairer's [`STIFF_H_RHO`], or lower to leave
    /// sooner).
    pub stiffness_exit: Option<f64>,
    /// The implicit methods only. `Some((n, h))`: stop early when the last `n - n / 2` of the first `n` accepted
    /// steps of an `integrate` call average less than `h` s (the integrator's `gave_up_at` says where); the caller
    /// then has a better method for the loop. The first half is left out: the method starts from a short step (the
    /// NDF method at order 1) and needs some steps to reach its pace.
    pub give_up: Option<(usize, f64)>,
}

/// The options of [`Dopri5`].
pub type Dopri5Options = AdaptiveOptions;

impl Default for AdaptiveOptions {
    /// The engine's tolerances ([`crate::closed_loop::DEFAULT_RTOL`], [`crate::closed_loop::DEFAULT_ATOL`]), no
    /// largest step, a smallest step of 1e-12 s and at most 10 million steps.
    fn default() -> Self {
        Self {
            rtol: crate::closed_loop::DEFAULT_RTOL,
            atol: crate::closed_loop::DEFAULT_ATOL,
            h_max: f64::INFINITY,
            h_min: 1e-12,
            max_steps: 10_000_000,
            run_end: None,
            stiffness_exit: None,
            give_up: None,
        }
    }
}

/// Hairer's stiffness test: an accepted step is at the stability limit when `h rho > STIFF_H_RHO`, with the fast mode
/// estimated from the last two stages, `rho = |k7 - k6| / |y1 - y6|` (both evaluated at the step's end time).
pub const STIFF_H_RHO: f64 = 3.25;
/// ... and the loop counts as stiff after this many such steps with no run of [`STIFF_CALM`] steps below the
/// limit between them.
pub const STIFF_STEPS: usize = 15;
/// See [`STIFF_STEPS`].
pub const STIFF_CALM: usize = 6;

/// Where Dormand-Prince found the loop stiff and stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffExit {
    /// The time reached (s): the end of the last accepted step.
    pub t: f64,
    /// The fast mode estimated on that step (1/s).
    pub rho: f64,
    /// The step size there (s), held at the stability limit `STIFF_H_RHO / rho`.
    pub h: f64,
}

/// An accepted Dormand-Prince step `[t, t + h]` with its continuous extension.
#[derive(Debug, Clone, Copy)]
pub struct DenseStep<S> {
    /// Start of the step.
    pub t: f64,
    /// Step size.
    pub h: f64,
    rcont: [S; 5],
}

impl<S: OdeState> DenseStep<S> {
    /// A step `[t, t + h]` whose interpolant at `th = (s - t) / h` is
    /// `r1 + th (r2 + (1 - th) (r3 + th (r4 + (1 - th) r5)))` (any polynomial of degree 4 has this form).
    pub(crate) fn from_parts(t: f64, h: f64, rcont: [S; 5]) -> Self {
        Self { t, h, rcont }
    }

    /// The step `[t, t + h]` whose interpolant is the polynomial `p(th)` (`th = (s - t) / h`) of degree at most 4,
    /// written exactly in the basis of [`Self::eval`] from its values at `th = 0, 1/4, 1/2, 3/4, 1`.
    pub(crate) fn from_polynomial(t: f64, h: f64, p: impl Fn(f64) -> S) -> Self {
        let (p0, p1) = (p(0.0), p(1.0));
        let r1 = p0;
        let r2 = p1.add_scaled(-1.0, &p0);
        // w(th) = (p(th) - r1 - th r2) / (th (1 - th)) = r3 + th r4 + th (1 - th) r5.
        let w = |th: f64| {
            p(th)
                .add_scaled(-1.0, &r1)
                .add_scaled(-th, &r2)
                .scale(1.0 / (th * (1.0 - th)))
        };
        let (w1, w2, w3) = (w(0.25), w(0.5), w(0.75));
        let r4 = w3.add_scaled(-1.0, &w1).scale(2.0);
        let r5 = w2.scale(16.0).add_scaled(-8.0, &w1).add_scaled(-8.0, &w3);
        let r3 = w2.add_scaled(-0.5, &r4).add_scaled(-0.25, &r5);
        Self::from_parts(t, h, [r1, r2, r3, r4, r5])
    }

    /// The interpolant's coefficient states `r1 ... r5` (see [`Self::from_parts`]).
    pub(crate) fn coefficients(&self) -> &[S; 5] {
        &self.rcont
    }

    /// End of the step.
    pub fn t_end(&self) -> f64 {
        self.t + self.h
    }

    /// The 4th-order interpolant at time `t` in `[self.t, self.t + self.h]`.
    #[inline]
    pub fn eval(&self, t: f64) -> S {
        let th = (t - self.t) / self.h;
        let th1 = 1.0 - th;
        let [r1, r2, r3, r4, r5] = &self.rcont;
        let a = r4.add_scaled(th1, r5);
        let b = r3.add_scaled(th, &a);
        let c = r2.add_scaled(th1, &b);
        r1.add_scaled(th, &c)
    }
}

/// Counters of an integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OdeStats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Evaluations of the right-hand side.
    pub rhs_evals: usize,
}

impl std::ops::Add for OdeStats {
    type Output = Self;
    /// The counters of two integrations together.
    fn add(self, o: Self) -> Self {
        Self {
            accepted: self.accepted + o.accepted,
            rejected: self.rejected + o.rejected,
            rhs_evals: self.rhs_evals + o.rhs_evals,
        }
    }
}

/// The first step size (Hairer's heuristic): a step whose explicit Euler error estimate is about 1 % of the
/// tolerance, for a method whose local error grows like `h^error_order`; at most `span` and `h_max`. One extra
/// evaluation of `sys`, counted in `stats`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn initial_step<S: OdeState, F: OdeSystem<S>>(
    sys: &mut F,
    t: f64,
    y: &S,
    f0: &S,
    span: f64,
    (rtol, atol, h_max): (f64, f64, f64),
    error_order: u32,
    stats: &mut OdeStats,
) -> f64 {
    let d0 = S::error_norm(y, y, y, rtol, atol);
    let d1 = S::error_norm(f0, y, y, rtol, atol);
    let h0 = if d0 < 1e-10 || d1 < 1e-10 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let h0 = h0.min(span).min(h_max);
    let y1 = y.add_scaled(h0, f0);
    let f1 = sys.derivative(t + h0, &y1);
    stats.rhs_evals += 1;
    let d2 = S::error_norm(&f1.add_scaled(-1.0, f0), y, y, rtol, atol) / h0;
    let dm = d1.max(d2);
    let h1 = if dm <= 1e-15 || !dm.is_finite() {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / dm).powf(1.0 / error_order as f64)
    };
    (100.0 * h0).min(h1).min(h_max).min(span)
}

/// The continuous extension of an accepted Dormand-Prince step from `(t, y)` to `(t_new, y_new)` of size `h`, with
/// the stages `k1, k3, k4, k5, k6, k7` (Hairer's `rcont`).
#[inline]
fn dense_step<S: OdeState>(
    (t, t_new, h): (f64, f64, f64),
    (y, y_new): (&S, &S),
    [k1, k3, k4, k5, k6, k7]: [&S; 6],
) -> DenseStep<S> {
    let r2 = y_new.add_scaled(-1.0, y);
    let r3 = k1.scale(h).add_scaled(-1.0, &r2);
    let r4 = r2.add_scaled(-h, k7).add_scaled(-1.0, &r3);
    let r5 = k1
        .scale(h * D1)
        .add_scaled(h * D3, k3)
        .add_scaled(h * D4, k4)
        .add_scaled(h * D5, k5)
        .add_scaled(h * D6, k6)
        .add_scaled(h * D7, k7);
    DenseStep {
        t,
        h: t_new - t,
        rcont: [*y, r2, r3, r4, r5],
    }
}

/// Adaptive Dormand-Prince 5(4) integrator (Hairer, Norsett and Wanner, `DOPRI5`).
#[derive(Debug, Clone)]
pub struct Dopri5 {
    opts: Dopri5Options,
    h: Option<f64>,
    facold: f64,
    /// Steps at the stability limit, and steps below it since the last one ([`STIFF_STEPS`]).
    stiff_count: (usize, usize),
    /// Counters since creation.
    pub stats: OdeStats,
    budget: StepBudget,
    /// Set when [`Dopri5Options::stiffness_exit`] is on and an [`Dopri5::integrate`] call returned early because
    /// the loop is stiff ([`STIFF_STEPS`]): where, and the state returned is the one at `t`.
    pub stiff_at: Option<StiffExit>,
}

// Butcher tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Error coefficients (5th minus 4th order weights).
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output.
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;
// Step-size control (Hairer's defaults).
const SAFE: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 10.0;
const BETA: f64 = 0.04;

impl Dopri5 {
    /// A new integrator; the first step size is chosen automatically.
    pub fn new(opts: Dopri5Options) -> Self {
        Self {
            opts,
            h: None,
            facold: 1e-4,
            stiff_count: (0, 0),
            stats: OdeStats::default(),
            budget: StepBudget::default(),
            stiff_at: None,
        }
    }

    /// The options in use.
    pub fn options(&self) -> &Dopri5Options {
        &self.opts
    }

    /// Integrates from `(t0, y0)` to `t1 > t0`, calling `on_step` after every accepted step, and returns `y(t1)`.
    ///
    /// The derivative is evaluated afresh at `t0` (call this once per segment of a piecewise-defined right-hand
    /// side, e.g. between zero-order-hold samples); the step size carries over between calls.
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
        let mut t = t0;
        let mut y = y0;
        let mut k1 = sys.derivative(t, &y);
        self.stats.rhs_evals += 1;
        let span = t1 - t0;
        let mut h = match self.h {
            Some(h) => h.min(self.opts.h_max),
            None => {
                let limits = (rtol, atol, self.opts.h_max);
                initial_step(sys, t, &y, &k1, span, limits, 5, &mut self.stats)
            }
        };
        let mut last_rejected = false;
        let end = self.opts.run_end.map_or(t1, |e| e.max(t1));
        while t < t1 {
            self.budget.attempt(t, end, self.opts.max_steps)?;
            // Land exactly on t1 (stretch the last step by up to 1 % to avoid a sliver).
            let remaining = t1 - t;
            let h_full = h;
            let last = h >= remaining * 0.99;
            if last {
                h = remaining;
            }
            let k2 = sys.derivative(t + C2 * h, &y.add_scaled(h * A21, &k1));
            let k3 = sys.derivative(
                t + C3 * h,
                &y.add_scaled(h * A31, &k1).add_scaled(h * A32, &k2),
            );
            let k4 = sys.derivative(
                t + C4 * h,
                &y.add_scaled(h * A41, &k1)
                    .add_scaled(h * A42, &k2)
                    .add_scaled(h * A43, &k3),
            );
            let k5 = sys.derivative(
                t + C5 * h,
                &y.add_scaled(h * A51, &k1)
                    .add_scaled(h * A52, &k2)
                    .add_scaled(h * A53, &k3)
                    .add_scaled(h * A54, &k4),
            );
            let t_new = if last { t1 } else { t + h };
            let y6 = y
                .add_scaled(h * A61, &k1)
                .add_scaled(h * A62, &k2)
                .add_scaled(h * A63, &k3)
                .add_scaled(h * A64, &k4)
                .add_scaled(h * A65, &k5);
            let k6 = sys.derivative(t_new, &y6);
            let y_new = y
                .add_scaled(h * A71, &k1)
                .add_scaled(h * A73, &k3)
                .add_scaled(h * A74, &k4)
                .add_scaled(h * A75, &k5)
                .add_scaled(h * A76, &k6);
            let k7 = sys.derivative(t_new, &y_new);
            self.stats.rhs_evals += 6;
            let err_vec = k1
                .scale(h * E1)
                .add_scaled(h * E3, &k3)
                .add_scaled(h * E4, &k4)
                .add_scaled(h * E5, &k5)
                .add_scaled(h * E6, &k6)
                .add_scaled(h * E7, &k7);
            let mut err = S::error_norm(&err_vec, &y, &y_new, rtol, atol);
            if !err.is_finite() || !y_new.is_finite() {
                err = f64::INFINITY;
            }
            let fac11 = approx_powf(err, 0.2 - BETA * 0.75);
            if err <= 1.0 {
                // Accept.
                let step = dense_step((t, t_new, h), (&y, &y_new), [&k1, &k3, &k4, &k5, &k6, &k7]);
                self.stats.accepted += 1;
                on_step(&step)?;
                let stiff = self
                    .opts
                    .stiffness_exit
                    .and_then(|limit| self.stiffness_test(limit, h, (&k6, &k7), (&y6, &y_new)));
                let fac = (fac11 / approx_powf(self.facold, BETA) / SAFE)
                    .clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
                let mut h_new = (h / fac).min(self.opts.h_max);
                if last_rejected {
                    h_new = h_new.min(h);
                }
                self.facold = err.max(1e-4);
                last_rejected = false;
                t = t_new;
                y = y_new;
                k1 = k7;
                // A step cut short to land on t1 says little about the next segment's step.
                self.h = Some(if last {
                    h_new.max(h_full).min(self.opts.h_max)
                } else {
                    h_new
                });
                h = h_new;
                if let Some(rho) = stiff {
                    self.stiff_at = Some(StiffExit { t, rho, h: step.h });
                    return Ok(y);
                }
            } else {
                self.stats.rejected += 1;
                let shrink = if err.is_finite() {
                    (fac11 / SAFE).min(1.0 / FAC_MIN)
                } else {
                    10.0
                };
                h /= shrink;
                last_rejected = true;
                if h < self.opts.h_min {
                    return Err(OdeError::StepSizeUnderflow { t, h }.into());
                }
            }
        }
        Ok(y)
    }

    /// Hairer's test on an accepted step of size `h` whose last two stages `k6`, `k7` were evaluated at `y6`,
    /// `y7`: the fast mode `rho` when this step makes the loop count as stiff ([`STIFF_STEPS`] steps with
    /// `h rho > limit`), else `None`.
    fn stiffness_test<S: OdeState>(
        &mut self,
        limit: f64,
        h: f64,
        (k6, k7): (&S, &S),
        (y6, y7): (&S, &S),
    ) -> Option<f64> {
        let norm2 = |a: &S, b: &S| {
            (0..a.dim())
                .map(|i| (a.get(i) - b.get(i)).powi(2))
                .sum::<f64>()
        };
        let den = norm2(y7, y6);
        if den <= 0.0 {
            return None;
        }
        let rho = (norm2(k7, k6) / den).sqrt();
        let (at_limit, calm) = &mut self.stiff_count;
        if h * rho > limit {
            *calm = 0;
            *at_limit += 1;
            if *at_limit >= STIFF_STEPS {
                *at_limit = 0;
                return Some(rho);
            }
        } else {
            *calm += 1;
            if *calm >= STIFF_CALM {
                *at_limit = 0;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scalar state for the tests.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct S1(f64);

    impl OdeState for S1 {
        fn add_scaled(&self, h: f64, k: &Self) -> Self {
            S1(self.0 + h * k.0)
        }
        fn scale(&self, s: f64) -> Self {
            S1(self.0 * s)
        }
        fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64 {
            (err.0 / (atol + rtol * y0.0.abs().max(y1.0.abs()))).abs()
        }
        fn is_finite(&self) -> bool {
            self.0.is_finite()
        }
        fn max_abs(&self) -> f64 {
            self.0.abs()
        }
        fn dim(&self) -> usize {
            1
        }
        fn get(&self, _: usize) -> f64 {
            self.0
        }
        fn set(&mut self, _: usize, x: f64) {
            self.0 = x;
        }
    }

    /// `y' = -y`.
    struct Decay;
    impl OdeSystem<S1> for Decay {
        fn derivative(&mut self, _: f64, y: &S1) -> S1 {
            S1(-y.0)
        }
    }

    #[test]
    fn a_run_whose_pace_cannot_reach_its_end_stalls_after_one_window() {
        const MAX: usize = 10_000_000;
        // Steps of 1e-12 s from t = 1 on a run that ends at t = 5: 4e12 steps to go, so the second window stops.
        let mut b = StepBudget::default();
        let mut t = 1.0;
        let mut n = 0;
        let e = loop {
            if let Err(e) = b.attempt(t, 5.0, MAX) {
                break e;
            }
            t += 1e-12;
            n += 1;
        };
        let OdeError::Stalled {
            window, projected, ..
        } = e
        else {
            panic!("{e}");
        };
        assert_eq!((n, window), (STALL_WINDOW, STALL_WINDOW));
        assert!((projected / 4e12 - 1.0).abs() < 1e-3, "{projected:e}");
        // The same pace with 1e-6 s to go is 1e6 steps, inside the budget: no stop.
        let mut b = StepBudget::default();
        let mut t = 1.0;
        for _ in 0..3 * STALL_WINDOW {
            b.attempt(t, t + 1e-6, MAX).unwrap();
            t += 1e-12;
        }
    }

    #[test]
    fn the_step_budget_spans_every_call_of_an_integrator() {
        // 100 calls of 0.01 s at h_max = 1e-4 s: 100 steps each, 10,000 in all, against a budget of 1000.
        let mut dp = Dopri5::new(Dopri5Options {
            h_max: 1e-4,
            max_steps: 1000,
            ..Dopri5Options::default()
        });
        let mut y = S1(1.0);
        let mut failed = None;
        for k in 0..100 {
            let (t0, t1) = (k as f64 * 0.01, (k + 1) as f64 * 0.01);
            match dp.integrate::<_, _, OdeError>(&mut Decay, t0, y, t1, |_| Ok(())) {
                Ok(next) => y = next,
                Err(e) => {
                    failed = Some((k, e));
                    break;
                }
            }
        }
        let (k, e) = failed.expect("the budget is for all calls together");
        assert!(
            matches!(
                e,
                OdeError::TooManySteps {
                    max_steps: 1000,
                    ..
                }
            ),
            "{e}"
        );
        assert!((9..=10).contains(&k), "failed in call {k}");
    }

    #[test]
    fn many_windows_of_steady_progress_never_stall() {
        // 1e6 steps over 10 s: ten windows, each a tenth of the run.
        let mut dp = Dopri5::new(Dopri5Options {
            h_max: 1e-5,
            ..Dopri5Options::default()
        });
        let y = dp
            .integrate::<_, _, OdeError>(&mut Decay, 0.0, S1(1.0), 10.0, |_| Ok(()))
            .unwrap();
        assert!(dp.stats.accepted >= 10 * STALL_WINDOW);
        assert!((y.0 - (-10.0f64).exp()).abs() < 1e-9);
    }

    #[test]
    fn approx_powf_is_accurate_to_1e_minus_4() {
        const TOL: f64 = 1e-4;
        for &x in &[1e-12, 3.7e-5, 0.01, 0.5, 1.0, 1.9, 7.0, 1e3, 1e9] {
            for &p in &[0.2, 0.17, 0.04, -0.2] {
                let (a, b) = (approx_powf(x, p), x.powf(p));
                assert!((a - b).abs() <= TOL * b, "{x}^{p}: {a} vs {b}");
            }
        }
    }
}
