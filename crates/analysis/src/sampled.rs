//! Stability of the sampled loop, computed (docs/theory.md §14): the Floquet multipliers of the tracking orbit
//! under a zero-order hold, the smallest control rate at which that orbit is stable, the frozen fast mode at the
//! initial state, and the largest stable measurement delay.
//!
//! The loop is `x_(k+1) = Phi_T(x_k, u_k)`, `u_k = law(t_k, x_(k-d))`: the plant integrated over one sample
//! period `T` with the torque held (classic Runge-Kutta with steps of at most [`FLOW_STEP`]; within a sample
//! the plant has no feedback, so this flow is not stiff), the law evaluated at the sample instants, `d` samples
//! of measurement delay. For a reference of period `P` and `m = P / T` samples per period, the period map is the
//! composition of `m` sample maps; its fixed point (found by Newton's method from a run that starts on the
//! reference) is the sampled tracking orbit, and the eigenvalues of its Jacobian (the monodromy matrix, the
//! product of the per-sample Jacobians, each the tangent-linear RK4 map) are the orbit's Floquet multipliers. The
//! largest modulus, which decides stability, comes from power iteration over the factors (the product itself
//! loses all accuracy where the loop amplifies perturbations by 1e13 within a period), with an error estimate; the
//! smallest stable rate from continuation towards slower rates. A set point is treated as a period of one sample.
//! The orbit is stable when the largest modulus is below 1.
//!
//! These are computed values of a linearisation, reported without a status: a stable orbit does not make every
//! start converge, which is why the frozen fast mode at the initial state is reported beside it.

use armctl_control::{Controller, Reference};
use armctl_dynamics::{Dynamics, VecN};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Largest step of the Runge-Kutta flow inside one sample (s).
pub const FLOW_STEP: f64 = 1e-4;

/// Relative step of the central differences of the frozen linearisation at the initial state.
pub const FD_REL: f64 = 1e-6;

/// Periods of the power iteration that gives the largest multiplier's modulus (the mean of the second half).
pub const POWER_PERIODS: usize = 300;

/// Largest deviation of one period's log-growth from the mean over the second half of the power iteration for the
/// modulus to count as converged.
pub const POWER_SPREAD: f64 = 1e-3;

/// Largest estimated error of the dominant modulus's logarithm (from the stage Jacobians against ones with a doubled
/// difference step) for the modulus to count as confirmed.
pub const MODULUS_AGREEMENT: f64 = 1e-2;

/// Newton's residual (relative to the state's size) below which a periodic orbit counts as found.
pub const ORBIT_RESIDUAL: f64 = 1e-8;

/// Newton iterations for the periodic orbit.
const NEWTON_MAX: usize = 20;

/// Periods the sampled loop may take to settle onto its orbit before Newton's method takes over.
const SETTLE_MAX_PERIODS: usize = 400;

/// The continuation towards slower rates steps by about `1 / CONTINUATION_STEPS` of the samples per period.
const CONTINUATION_STEPS: usize = 50;

/// Periods the sampled loop may take to settle when it starts from the orbit of a neighbouring rate.
const SETTLE_CONTINUED_PERIODS: usize = 60;

/// Periods simulated from the reference before Newton's method starts.
const SETTLE_PERIODS: usize = 2;

/// Highest control rate searched (Hz).
pub const MAX_RATE_HZ: f64 = 1e5;

/// Most samples per period searched (bounds the work of one orbit).
pub const MAX_SAMPLES_PER_PERIOD: usize = 200_000;

/// The multipliers of one orbit (or of one frozen system).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Multipliers {
    /// Control rate analysed (Hz).
    pub rate_hz: f64,
    /// Samples per reference period (1 for a set point or a frozen system).
    pub samples_per_period: usize,
    /// Largest modulus, by power iteration over the per-sample Jacobians (`inf` when no orbit is found).
    pub largest: f64,
    /// Every multiplier as `[re, im]`, largest modulus first, when the explicitly formed monodromy is accurate
    /// (its a-priori error `samples_per_period * JACOBIAN_ERROR * transient_growth` at most [`MAX_PRODUCT_ERROR`]);
    /// empty otherwise (then only `largest` is known).
    pub values: Vec<[f64; 2]>,
    /// Stable: the largest modulus is below 1 and reliable (see [`Multipliers::reliable`]).
    pub stable: bool,
    /// The largest norm of a partial product `J_k ... J_1` of the per-sample Jacobians over the period: how much the
    /// loop amplifies a perturbation within one period (1 for a frozen system).
    pub transient_growth: f64,
    /// Whether `largest` is trustworthy: the power iteration converged (per-period spread at most
    /// [`POWER_SPREAD`]) and its error, estimated from Jacobians with a doubled difference step, is at most
    /// [`MODULUS_AGREEMENT`] in the logarithm (stable then also needs `ln largest + error < 0`). Near the smallest
    /// stable rate the loop amplifies perturbations by 1e13 and more within a period (the fast mode's per-sample
    /// factor passes -1 along part of the orbit): the explicitly formed monodromy is then meaningless in double
    /// precision, the power iteration is not. An unreliable modulus is never a verdict.
    pub reliable: bool,
    /// Whether the sampled loop, simulated from the continuous orbit for up to 400 periods (from the orbit of the
    /// next faster rate for up to 60 periods, in the continuation), ends near a periodic orbit: its state repeats
    /// after a period to [`NEAR_ORBIT`] (relative). Evidence of an attracting orbit from simulation, not a proof.
    pub settles: bool,
    /// Newton's residual on the orbit (`|Phi_P(x) - x|`), or why no orbit was found.
    pub note: String,
}

impl Multipliers {
    /// No orbit at `rate_hz` with `samples_per_period`: unstable, unreliable, with `note` saying why.
    fn failed(rate_hz: f64, samples_per_period: usize, note: String) -> Self {
        Self {
            rate_hz,
            samples_per_period,
            largest: f64::INFINITY,
            values: Vec::new(),
            stable: false,
            transient_growth: f64::NAN,
            reliable: false,
            settles: false,
            note,
        }
    }
}

/// How close to repeating itself after a period (relative to the state's size) the simulated sampled loop must end
/// to count as settling near an orbit (see [`Multipliers::settles`]).
pub const NEAR_ORBIT: f64 = 1e-5;

/// An upper estimate of the relative error of one per-sample Jacobian (the tangent-linear RK4 flow with stage
/// Jacobians by Richardson-extrapolated central differences: truncation `TANGENT_STEP^4`, rounding
/// `eps / TANGENT_STEP`).
pub const JACOBIAN_ERROR: f64 = 1e-12;

/// The largest a-priori error of the explicitly formed monodromy (relative to the unit circle) at which all its
/// multipliers are listed.
pub const MAX_PRODUCT_ERROR: f64 = 1e-2;

/// The per-sample Jacobians on the state augmented by the delay line `(x_k, x_(k-1), .., x_(k-d))`.
fn augmented(lin: &[SampleLinearisation], n2: usize, d: usize) -> Vec<DMatrix<f64>> {
    let dim = n2 * (d + 1);
    lin.iter()
        .map(|(a, bk)| {
            let mut j = DMatrix::zeros(dim, dim);
            j.view_mut((0, 0), (n2, n2)).copy_from(a);
            let mut top = j.view_mut((0, d * n2), (n2, n2));
            top += bk;
            for i in 1..=d {
                j.view_mut((i * n2, (i - 1) * n2), (n2, n2))
                    .copy_from(&DMatrix::identity(n2, n2));
            }
            j
        })
        .collect()
}

/// The monodromy `J_m ... J_1` formed explicitly, and the transient growth: the largest norm of a partial product.
fn monodromy(factors: &[DMatrix<f64>]) -> (DMatrix<f64>, f64) {
    let dim = factors.first().map_or(0, |j| j.nrows());
    let mut mono = DMatrix::identity(dim, dim);
    let mut growth: f64 = 1.0;
    for j in factors {
        mono = j * mono;
        growth = growth.max(mono.norm());
    }
    (mono, growth)
}

/// The largest multiplier's modulus by power iteration over the factors, renormalised after every one (the product
/// is never formed, so a transient growth of 1e13 and more within a period costs no accuracy): the geometric mean
/// of the per-period growth over the second half of [`POWER_PERIODS`] periods, and the largest deviation of one
/// period's log-growth from that mean. `None` when the iteration overflows or vanishes.
fn dominant_modulus(factors: &[DMatrix<f64>]) -> Option<(f64, f64)> {
    let dim = factors.first()?.nrows();
    let mut v = DVector::from_fn(dim, |i, _| 1.0 + 0.1 * i as f64);
    v /= v.norm();
    let mut per_period = Vec::with_capacity(POWER_PERIODS);
    for _ in 0..POWER_PERIODS {
        let mut log_growth = 0.0;
        for j in factors {
            v = j * v;
            let nv = v.norm();
            if !(nv.is_finite() && nv > 0.0) {
                return None;
            }
            log_growth += nv.ln();
            v /= nv;
        }
        per_period.push(log_growth);
    }
    let tail = &per_period[POWER_PERIODS / 2..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread = tail.iter().map(|g| (g - mean).abs()).fold(0.0, f64::max);
    Some((mean.exp(), spread))
}

/// The frozen linearisation at the initial state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrozenMode {
    /// The continuous closed-loop eigenvalue of largest modulus, `[re, im]` (1/s).
    pub fastest_eigenvalue: [f64; 2],
    /// Its modulus (1/s).
    pub fastest_modulus: f64,
    /// The ZOH-discretised frozen loop at the scenario's rate.
    pub at_rate: Multipliers,
    /// Smallest rate at which the frozen loop is stable (Hz).
    pub smallest_stable_rate_hz: Option<f64>,
}

/// Everything `check-model` reports for a sampled controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampledReport {
    /// The scenario's control rate (Hz).
    pub rate_hz: f64,
    /// Reference period (s); `None` for a set point (an equilibrium: one sample per period).
    pub period_s: Option<f64>,
    /// The orbit at the scenario's rate (the nearest rate with a whole number of samples per period).
    pub orbit: Multipliers,
    /// The smallest rate at which the orbit is stable (Hz) and its multipliers there.
    pub smallest_stable: Option<Multipliers>,
    /// The next slower rate searched, where the orbit is unstable (or its multipliers are not computable).
    pub fastest_unstable: Option<Multipliers>,
    /// When the search stopped where the multipliers stop being computable: the smallest rate at which the sampled
    /// loop, simulated from the continuous orbit, still settles onto a periodic orbit, and the next slower rate
    /// searched, where it does not (evidence from simulation, not a proof).
    pub settling_range: Option<(Multipliers, Multipliers)>,
    /// Every orbit the continuation towards slower rates computed, in the order computed (see
    /// docs/theory.md §14).
    pub continuation: Vec<ContinuationStep>,
    /// The frozen fast mode at the initial state.
    pub frozen: FrozenMode,
    /// The largest measurement delay (whole samples at the scenario's rate) with a stable orbit.
    pub largest_stable_delay_samples: Option<usize>,
    /// The same in seconds.
    pub largest_stable_delay_s: Option<f64>,
    /// The orbit's largest multiplier for each delay tried.
    pub delay_multipliers: Vec<(usize, f64)>,
    /// What the analysis leaves out.
    pub notes: Vec<String>,
}

/// One orbit of the continuation: the rate, its largest multiplier and how it was judged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContinuationStep {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Largest modulus (`inf`: no orbit found).
    pub largest: f64,
    /// Transient growth within a period.
    pub transient_growth: f64,
    /// Whether the modulus is reliable.
    pub reliable: bool,
    /// Whether the orbit is stable.
    pub stable: bool,
}

impl ContinuationStep {
    fn of(m: &Multipliers) -> Self {
        Self {
            rate_hz: m.rate_hz,
            largest: m.largest,
            transient_growth: m.transient_growth,
            reliable: m.reliable,
            stable: m.stable,
        }
    }
}

/// Errors of the analysis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampledError {
    /// The reference has no period and is not a set point.
    #[error("the reference is neither periodic nor a set point: there is no orbit to analyse")]
    NoOrbit,
    /// The rate is not usable.
    #[error("control rate {0} Hz: must be positive and at most {MAX_RATE_HZ} Hz")]
    Rate(f64),
}

/// The loop as the analysis sees it.
pub struct SampledLoop<'a, const N: usize, D: Dynamics<N>> {
    /// The simulated arm.
    pub plant: &'a D,
    /// The controller's model of the arm.
    pub model: &'a D,
    /// Law and gains.
    pub controller: Controller<N>,
    /// The reference the law tracks.
    pub reference: &'a dyn Reference<N>,
    /// The initial state `(q0, v0)` (for the frozen mode).
    pub x0: (VecN<N>, VecN<N>),
}

/// `(A, BK)` of one sample: `dPhi/dx` and `dPhi/du dlaw/dx`.
type SampleLinearisation = (DMatrix<f64>, DMatrix<f64>);

struct Ws<W> {
    plant: W,
    model: W,
}

fn split<const N: usize>(x: &DVector<f64>) -> (VecN<N>, VecN<N>) {
    (
        VecN::<N>::from_fn(|j, _| x[j]),
        VecN::<N>::from_fn(|j, _| x[N + j]),
    )
}

fn join<const N: usize>(q: &VecN<N>, v: &VecN<N>) -> DVector<f64> {
    DVector::from_iterator(2 * N, q.iter().chain(v.iter()).copied())
}

/// Relative step of the Richardson-extrapolated central differences of the stage Jacobians.
pub const TANGENT_STEP: f64 = 1e-3;

/// `d f / d y_c` at `y` by Richardson extrapolation of central differences with steps `h` and `h / 2`:
/// `(4 D(h/2) - D(h)) / 3`, error of order `h^4`.
fn richardson<W>(
    ws: &mut W,
    y: &DVector<f64>,
    c: usize,
    h: f64,
    mut f: impl FnMut(&mut W, &DVector<f64>) -> DVector<f64>,
) -> DVector<f64> {
    let mut d = |ws: &mut W, h: f64| {
        let (mut yp, mut yn) = (y.clone(), y.clone());
        yp[c] += h;
        yn[c] -= h;
        (f(ws, &yp) - f(ws, &yn)) / (2.0 * h)
    };
    let coarse = d(ws, h);
    let fine = d(ws, h / 2.0);
    (fine * 4.0 - coarse) / 3.0
}

fn eig_sorted(m: &DMatrix<f64>) -> Vec<[f64; 2]> {
    let mut v: Vec<[f64; 2]> = m
        .complex_eigenvalues()
        .iter()
        .map(|z| [z.re, z.im])
        .collect();
    v.sort_by(|a, b| b[0].hypot(b[1]).total_cmp(&a[0].hypot(a[1])));
    v
}

impl<const N: usize, D: Dynamics<N>> SampledLoop<'_, N, D> {
    fn ws(&self) -> Ws<D::Workspace> {
        Ws {
            plant: self.plant.workspace(),
            model: self.model.workspace(),
        }
    }

    fn law(&self, ws: &mut Ws<D::Workspace>, t: f64, x: &DVector<f64>) -> VecN<N> {
        let (q, v) = split::<N>(x);
        let r = self.reference.sample(t);
        self.controller
            .torque(self.model, &mut ws.model, &q, &v, &r)
    }

    /// The plant from `x` over `[t, t + dt]` with the torque `u` held.
    fn flow(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        dt: f64,
    ) -> DVector<f64> {
        let steps = (dt / FLOW_STEP).ceil().max(2.0) as usize;
        let h = dt / steps as f64;
        let (mut q, mut v) = split::<N>(x);
        let mut f = |q: &VecN<N>, v: &VecN<N>| self.plant.forward_dynamics(&mut ws.plant, q, v, u);
        for _ in 0..steps {
            let a1 = f(&q, &v);
            let (q2, v2) = (q + v * (h / 2.0), v + a1 * (h / 2.0));
            let a2 = f(&q2, &v2);
            let (q3, v3) = (q + v2 * (h / 2.0), v + a2 * (h / 2.0));
            let a3 = f(&q3, &v3);
            let (q4, v4) = (q + v3 * h, v + a3 * h);
            let a4 = f(&q4, &v4);
            q += (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
        join(&q, &v)
    }

    /// One sample `x_(k+1) = Phi(x_k, law(t_k, x_(k-d)))` from `x = x_k` with the delayed measurement `xm =
    /// x_(k-d)`: the next state and, when `jacobian` gives a relative difference step, `A = dPhi/dx` (the
    /// tangent-linear RK4 flow, [`Self::flow_tangent`]) and `BK = dPhi/du dlaw/dx` (the law's Jacobian by
    /// Richardson-extrapolated central differences).
    fn sample(
        &self,
        ws: &mut Ws<D::Workspace>,
        t: f64,
        dt: f64,
        x: &DVector<f64>,
        xm: &DVector<f64>,
        jacobian: Option<f64>,
    ) -> (DVector<f64>, Option<SampleLinearisation>) {
        let n2 = 2 * N;
        let u = self.law(ws, t, xm);
        let next = self.flow(ws, x, &u, dt);
        let Some(step) = jacobian else {
            return (next, None);
        };
        let (a, b) = self.flow_tangent(ws, x, &u, dt, step);
        let law_at = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let tau = self.law(ws, t, y);
            DVector::from_column_slice(tau.as_slice())
        };
        let mut k = DMatrix::zeros(N, n2);
        for c in 0..n2 {
            let col = richardson(ws, xm, c, step * xm[c].abs().max(1.0), law_at);
            k.set_column(c, &col);
        }
        (next, Some((a, b * k)))
    }

    /// The plant's acceleration as a vector, and its Jacobians `(d acc / d (q, q'), d acc / d u)` at `x` with the
    /// torque `u` (Richardson-extrapolated central differences in the state, about 1e-13 relative; exact central
    /// differences in `u`, in which the acceleration is linear).
    fn acc_jacobians(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        step: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let acc = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let (q, v) = split::<N>(y);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, u);
            DVector::from_column_slice(a.as_slice())
        };
        let mut jx = DMatrix::zeros(N, 2 * N);
        for c in 0..2 * N {
            let col = richardson(ws, x, c, step * x[c].abs().max(1.0), acc);
            jx.set_column(c, &col);
        }
        let (q, v) = split::<N>(x);
        let mut ju = DMatrix::zeros(N, N);
        for c in 0..N {
            let h = u[c].abs().max(1.0);
            let (mut up, mut un) = (*u, *u);
            up[c] += h;
            un[c] -= h;
            let ap = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &up);
            let an = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &un);
            for r in 0..N {
                ju[(r, c)] = (ap[r] - an[r]) / (2.0 * h);
            }
        }
        (jx, ju)
    }

    /// [`Self::flow`] differentiated: `(dPhi/dx, dPhi/du)` of the same RK4 steps, by the chain rule through every
    /// stage (the tangent-linear scheme), with the stage Jacobians of [`Self::acc_jacobians`].
    fn flow_tangent(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        dt: f64,
        step: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let n2 = 2 * N;
        let steps = (dt / FLOW_STEP).ceil().max(2.0) as usize;
        let h = dt / steps as f64;
        let mut x = x.clone();
        let mut phi = DMatrix::<f64>::identity(n2, n2);
        let mut gam = DMatrix::<f64>::zeros(n2, N);
        // f(x) = [v; acc], J = [[0, I], [Jq, Jv]], Ju = [[0], [Ju]].
        let stage = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let (q, v) = split::<N>(y);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, u);
            let (jx, ju) = self.acc_jacobians(ws, y, u, step);
            let mut j = DMatrix::zeros(n2, n2);
            for i in 0..N {
                j[(i, N + i)] = 1.0;
            }
            j.view_mut((N, 0), (N, n2)).copy_from(&jx);
            let mut b = DMatrix::zeros(n2, N);
            b.view_mut((N, 0), (N, N)).copy_from(&ju);
            (join(&v, &a), j, b)
        };
        let eye = DMatrix::<f64>::identity(n2, n2);
        for _ in 0..steps {
            let (k1, j1, b1) = stage(ws, &x);
            let x2 = &x + &k1 * (h / 2.0);
            let (k2, j2, b2) = stage(ws, &x2);
            let x3 = &x + &k2 * (h / 2.0);
            let (k3, j3, b3) = stage(ws, &x3);
            let x4 = &x + &k3 * h;
            let (k4, j4, b4) = stage(ws, &x4);
            // Stage derivatives with respect to the step's start state (S) and to u (T).
            let s1 = &j1;
            let s2 = &j2 * (&eye + s1 * (h / 2.0));
            let s3 = &j3 * (&eye + &s2 * (h / 2.0));
            let s4 = &j4 * (&eye + &s3 * h);
            let t1 = b1;
            let t2 = &j2 * &t1 * (h / 2.0) + b2;
            let t3 = &j3 * &t2 * (h / 2.0) + b3;
            let t4 = &j4 * &t3 * h + b4;
            let step_x = &eye + (s1 + &s2 * 2.0 + &s3 * 2.0 + &s4) * (h / 6.0);
            let step_u = (&t1 + &t2 * 2.0 + &t3 * 2.0 + &t4) * (h / 6.0);
            gam = &step_x * &gam + step_u;
            phi = &step_x * &phi;
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        (phi, gam)
    }

    /// The loop under continuous control from `x` over `[t, t + dt]` (RK4 with steps of at most [`FLOW_STEP`], the
    /// law evaluated at every stage): the initial guess of the sampled orbit.
    fn flow_continuous(
        &self,
        ws: &mut Ws<D::Workspace>,
        t: f64,
        x: &DVector<f64>,
        dt: f64,
    ) -> DVector<f64> {
        let steps = (dt / FLOW_STEP).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        let mut x = x.clone();
        let f = |ws: &mut Ws<D::Workspace>, t: f64, x: &DVector<f64>| {
            let u = self.law(ws, t, x);
            let (q, v) = split::<N>(x);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &u);
            join(&v, &a)
        };
        for i in 0..steps {
            let ti = t + i as f64 * h;
            let k1 = f(ws, ti, &x);
            let k2 = f(ws, ti + h / 2.0, &(&x + &k1 * (h / 2.0)));
            let k3 = f(ws, ti + h / 2.0, &(&x + &k2 * (h / 2.0)));
            let k4 = f(ws, ti + h, &(&x + &k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        x
    }

    /// The sampled loop from the continuous orbit's states `xs` (one per sample, with their delay line), for up to
    /// [`SETTLE_MAX_PERIODS`] periods: the states of its last period, and whether they repeat after a period (to
    /// 1e-10: the loop settled onto a periodic orbit). A loop that does not settle but stays near an orbit (an
    /// unstable orbit surrounded by a small invariant circle, past a Neimark-Sacker bifurcation) still gives a far
    /// better start for Newton than the continuous orbit; `None` when the loop leaves the state space.
    fn settle(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        dt: f64,
        d: usize,
        periods: usize,
    ) -> Option<(Vec<DVector<f64>>, bool, f64)> {
        let m = xs.len();
        // The delay line of sample 0: the guessed states of the samples before it.
        let mut line: std::collections::VecDeque<DVector<f64>> = (0..=d)
            .map(|i| xs[(m * (d / m + 1) - i) % m].clone())
            .collect();
        let mut start = xs[0].clone();
        let mut last = Vec::new();
        let mut last_change = f64::INFINITY;
        for _ in 0..periods {
            let mut states = Vec::with_capacity(m);
            for k in 0..m {
                let x = line.front().expect("at least one state").clone();
                states.push(x.clone());
                let xm = line.back().expect("at least one state").clone();
                let (next, _) = self.sample(ws, k as f64 * dt, dt, &x, &xm, None);
                if !next.iter().all(|c| c.is_finite()) || next.amax() > 1e6 {
                    return None;
                }
                line.push_front(next);
                line.truncate(d + 1);
            }
            let end = line.front().expect("at least one state");
            let change = (end - &start).amax();
            start = end.clone();
            let relative = change / (1.0 + start.amax());
            if relative <= 1e-10 {
                return Some((states, true, relative));
            }
            last = states;
            last_change = relative;
        }
        Some((last, false, last_change))
    }

    /// The multipliers of the orbit with `m` samples per period `period` (a set point: `m = 1`, `period = T`) and
    /// a delay of `d` samples.
    ///
    /// The orbit is found by multiple shooting with one unknown state per sample: Newton's method on the cyclic
    /// residuals `r_k = Phi(x_k, law(t_k, x_(k-d))) - x_(k+1)`, each spanning one sample only, so that it converges
    /// on unstable orbits and on stable ones with large transient growth alike. The Newton system is banded once
    /// the samples are ordered `0, m-1, 1, m-2, ...` (cycle neighbours at most two places apart) and is solved by
    /// banded Gaussian elimination with partial pivoting (stable where condensing to one period is not). The
    /// initial guess is the loop under continuous control, run onto its orbit from the reference. The multipliers
    /// are the eigenvalues of the monodromy matrix, the product of the per-sample Jacobians on the orbit (on the
    /// state augmented by the delay line when `d > 0`).
    pub fn orbit(&self, period: f64, m: usize, d: usize) -> Multipliers {
        self.orbit_from(period, m, d, None).0
    }

    /// [`Self::orbit`], starting Newton's method from `guess` (the states of an orbit at another rate, resampled to
    /// `m` samples by linear interpolation in phase) when given: continuation in the rate. Also returns the orbit's
    /// states (empty when none was found).
    pub fn orbit_from(
        &self,
        period: f64,
        m: usize,
        d: usize,
        guess: Option<&[DVector<f64>]>,
    ) -> (Multipliers, Vec<DVector<f64>>) {
        let dt = period / m as f64;
        let mut ws = self.ws();
        let failed = |note: String| Multipliers::failed(1.0 / dt, m, note);
        let Some(mut xs) = self.continuous_orbit(&mut ws, period, m) else {
            return (
                failed("the continuous loop diverges from the reference".into()),
                Vec::new(),
            );
        };
        let scale = 1.0 + xs.iter().map(|x| x.amax()).fold(0.0, f64::max);
        // First the sampled loop itself, started on the continuous orbit: when it settles (the state repeats after
        // a period to 1e-10), its last period is the orbit; Newton then only polishes it.
        let continuous = xs.clone();
        // `near`: the loop ends within NEAR_ORBIT of repeating itself after a period. Where the loop amplifies
        // rounding by 1e10 and more within a period, the state cannot repeat to 1e-10 even on an attracting orbit;
        // staying this close to periodic is the evidence simulation can give.
        let resampled = guess
            .filter(|g| !g.is_empty())
            .map(|g| resample_orbit(g, m));
        // From a neighbouring rate's orbit the loop starts close: fewer periods to settle.
        let periods = if resampled.is_some() {
            SETTLE_CONTINUED_PERIODS
        } else {
            SETTLE_MAX_PERIODS
        };
        if let Some(r) = resampled {
            xs = r;
        }
        let settle_result = self.settle(&mut ws, &xs, dt, d, periods);
        let (settled, near) = match settle_result {
            Some((states, settled, change)) => {
                xs = states;
                (settled, change <= NEAR_ORBIT)
            }
            None => (false, false),
        };
        // Newton from where the sampled loop ended (on or near its orbit), else from the continuous orbit.
        let first = self
            .residuals(&mut ws, &xs, dt, d, Some(TANGENT_STEP))
            .or_else(|| {
                xs = continuous;
                self.residuals(&mut ws, &xs, dt, d, Some(TANGENT_STEP))
            });
        let Some(first) = first else {
            return (
                failed("the sample map leaves the state space near the continuous orbit".into()),
                Vec::new(),
            );
        };
        let (lin, residual) = match self.newton(&mut ws, &mut xs, first, dt, d, scale) {
            Ok(found) => found,
            Err(note) => return (failed(note), Vec::new()),
        };
        if residual > ORBIT_RESIDUAL * scale {
            return (
                failed(format!(
                    "no sampled orbit found near the {} (Newton residual {residual:.1e}); counted as unstable",
                    if guess.is_some() { "orbit at the next faster rate" } else { "continuous one" }
                )),
                Vec::new(),
            );
        }
        let mult = self.multipliers_on(&mut ws, &xs, &lin, (dt, m, d), residual, (settled, near));
        (mult, xs)
    }

    /// The continuous loop's orbit at the `m` sample times of a period `period` (settled for `SETTLE_PERIODS`
    /// periods from the reference; a set point, `m = 1`: its target); `None` when it diverges.
    fn continuous_orbit(
        &self,
        ws: &mut Ws<D::Workspace>,
        period: f64,
        m: usize,
    ) -> Option<Vec<DVector<f64>>> {
        let dt = period / m as f64;
        let r0 = self.reference.sample(0.0);
        let mut x = join(&r0.q, &r0.v);
        let settle = if m == 1 {
            0.0
        } else {
            SETTLE_PERIODS as f64 * period
        };
        if settle > 0.0 {
            x = self.flow_continuous(ws, 0.0, &x, settle);
        }
        let mut xs = Vec::with_capacity(m);
        for k in 0..m {
            xs.push(x.clone());
            if m > 1 {
                x = self.flow_continuous(ws, settle + k as f64 * dt, &x, dt);
            }
        }
        xs.iter()
            .all(|x| x.iter().all(|c| c.is_finite()))
            .then_some(xs)
    }

    /// The cyclic residuals `r_k = Phi(x_k, law(t_k, x_(k-d))) - x_(k+1)` of the candidate orbit `xs` with sample
    /// period `dt` and delay `d`, with the per-sample linearisations when `jac` (the tangent step) is given:
    /// `(linearisations, residuals, largest |r_k|, sum |r_k|^2)`; `None` when a sample map leaves the state space.
    fn residuals(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        dt: f64,
        d: usize,
        jac: Option<f64>,
    ) -> Option<Residuals> {
        let m = xs.len();
        let delayed = |k: usize| (k + m * (d / m + 1) - d) % m;
        let mut lin = Vec::with_capacity(if jac.is_some() { m } else { 0 });
        let mut rs = Vec::with_capacity(m);
        for k in 0..m {
            let (next, j) = self.sample(ws, k as f64 * dt, dt, &xs[k], &xs[delayed(k)], jac);
            if !next.iter().all(|c| c.is_finite()) || next.amax() > 1e8 {
                return None;
            }
            rs.push(next - &xs[(k + 1) % m]);
            lin.extend(j);
        }
        let worst = rs.iter().map(|r| r.amax()).fold(0.0, f64::max);
        let merit = rs.iter().map(|r| r.norm_squared()).sum::<f64>();
        Some((lin, rs, worst, merit))
    }

    /// Damped Newton on the orbit `xs` (updated in place) from its residuals `first`, until the largest residual
    /// is below 1e-11 `scale`, no step decreases the merit, or `NEWTON_MAX` steps; returns the linearisations on
    /// the final orbit and its largest residual, or why the Newton system could not be solved.
    fn newton(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &mut Vec<DVector<f64>>,
        first: Residuals,
        dt: f64,
        d: usize,
        scale: f64,
    ) -> Result<(Vec<SampleLinearisation>, f64), String> {
        let (m, n2) = (xs.len(), 2 * N);
        let (mut lin, mut rs, mut residual, mut merit) = first;
        for _ in 0..NEWTON_MAX {
            if residual <= 1e-11 * scale {
                break;
            }
            let Some(steps) = newton_step(&lin, &rs, m, d, n2) else {
                return Err("the Newton system of the orbit is singular".into());
            };
            // Damped: halve the step until the residual decreases.
            let mut lambda = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                let trial: Vec<DVector<f64>> = xs
                    .iter()
                    .zip(&steps)
                    .map(|(xk, dk)| xk + dk * lambda)
                    .collect();
                // Accept on the sum of squared residuals (the merit function Newton's direction decreases),
                // not on the largest one, which can rise on a step that brings the orbit closer.
                if let Some((_, _, _, f)) = self.residuals(ws, &trial, dt, d, None) {
                    if f < merit {
                        *xs = trial;
                        accepted = true;
                        break;
                    }
                }
                lambda *= 0.5;
            }
            if !accepted {
                break;
            }
            match self.residuals(ws, xs, dt, d, Some(TANGENT_STEP)) {
                Some((l, r, w, f)) => (lin, rs, residual, merit) = (l, r, w, f),
                None => break,
            }
        }
        Ok((lin, residual))
    }

    /// The multipliers of the found orbit `xs` with linearisations `lin` at `(dt, m, d)`: the largest modulus by
    /// power iteration with its error estimate from a doubled tangent step, all eigenvalues of the monodromy
    /// matrix where the product is computable, and the note on how the orbit was found (`(settled, near)`).
    fn multipliers_on(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        lin: &[SampleLinearisation],
        (dt, m, d): (f64, usize, usize),
        residual: f64,
        (settled, near): (bool, bool),
    ) -> Multipliers {
        let n2 = 2 * N;
        let failed = |note: String| Multipliers::failed(1.0 / dt, m, note);
        let factors = augmented(lin, n2, d);
        let (mono, growth) = monodromy(&factors);
        let Some((largest, spread)) = dominant_modulus(&factors) else {
            return failed("the linearised loop overflows".into());
        };
        // The same with stage Jacobians from a doubled difference step: their truncation error (order h^4, which
        // dominates rounding at these steps) is 16 times larger, so the difference is 15 times the error of the
        // modulus from the finer ones (Richardson's estimate).
        let coarse = self
            .residuals(ws, xs, dt, d, Some(2.0 * TANGENT_STEP))
            .and_then(|(l, ..)| dominant_modulus(&augmented(&l, n2, d)));
        let deviation = coarse.map_or(f64::INFINITY, |(c, _)| (c.ln() - largest.ln()).abs());
        let error = deviation / 15.0;
        let reliable = spread <= POWER_SPREAD && error <= MODULUS_AGREEMENT;
        let product_ok = mono.iter().all(|c| c.is_finite())
            && m as f64 * JACOBIAN_ERROR * growth <= MAX_PRODUCT_ERROR;
        let values = if product_ok {
            eig_sorted(&mono)
        } else {
            Vec::new()
        };
        let orbit_note = if settled {
            format!("the sampled loop settles onto the orbit; Newton residual {residual:.1e}")
        } else if near {
            format!(
                "the sampled loop stays within 1e-5 of repeating itself after a period (rounding is amplified \
                 {growth:.1e}-fold within each period); Newton residual {residual:.1e}"
            )
        } else {
            format!("orbit by multiple-shooting Newton, residual {residual:.1e}")
        };
        let modulus_note = format!(
            "largest multiplier by power iteration over {POWER_PERIODS} periods (per-period spread {spread:.1e}; \
             estimated error {error:.1e} in its logarithm, from Jacobians with a doubled step){}",
            if product_ok {
                ""
            } else {
                "; the other multipliers are not listed: the product of the per-sample Jacobians is not computable \
                 in double precision at this transient growth"
            }
        );
        let note = if reliable {
            format!("{orbit_note}; {modulus_note}")
        } else {
            format!("{orbit_note}; {modulus_note}: not converged or not confirmed, so no verdict")
        };
        Multipliers {
            rate_hz: 1.0 / dt,
            samples_per_period: m,
            largest,
            values,
            stable: reliable && largest.ln() + error < 0.0,
            transient_growth: growth,
            reliable,
            settles: near,
            note,
        }
    }

    /// The frozen linearisation at the initial state: continuous eigenvalues of `A + B K`, and the spectral radius
    /// of the ZOH-discretised loop at `rate_hz`.
    fn frozen_at(&self, rate_hz: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, Multipliers) {
        let n2 = 2 * N;
        let mut ws = self.ws();
        let x0 = join(&self.x0.0, &self.x0.1);
        let u0 = self.law(&mut ws, 0.0, &x0);
        let f = |ws: &mut Ws<D::Workspace>, x: &DVector<f64>, u: &VecN<N>| {
            let (q, v) = split::<N>(x);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, u);
            join(&v, &a)
        };
        let mut a = DMatrix::zeros(n2, n2);
        let mut k = DMatrix::zeros(N, n2);
        for c in 0..n2 {
            let h = FD_REL * x0[c].abs().max(1.0);
            let (mut xp, mut xn) = (x0.clone(), x0.clone());
            xp[c] += h;
            xn[c] -= h;
            a.set_column(
                c,
                &((f(&mut ws, &xp, &u0) - f(&mut ws, &xn, &u0)) / (2.0 * h)),
            );
            let kc = (self.law(&mut ws, 0.0, &xp) - self.law(&mut ws, 0.0, &xn)) / (2.0 * h);
            for r in 0..N {
                k[(r, c)] = kc[r];
            }
        }
        let mut b = DMatrix::zeros(n2, N);
        for c in 0..N {
            let h = FD_REL * u0[c].abs().max(1.0);
            let (mut up, mut un) = (u0, u0);
            up[c] += h;
            un[c] -= h;
            b.set_column(
                c,
                &((f(&mut ws, &x0, &up) - f(&mut ws, &x0, &un)) / (2.0 * h)),
            );
        }
        let at = discrete_frozen(&a, &b, &k, rate_hz);
        (a, b, k, at)
    }

    /// Bisection over the samples per period of the period `p`, from `lo` (whose orbit fails `holds`) and `hi`
    /// (whose orbit passes it) to adjacent counts: their orbits `(passing, failing)`.
    fn bisect_samples(
        &self,
        p: f64,
        (mut lo, mut lo_orbit): (usize, Multipliers),
        (mut hi, mut hi_orbit): (usize, Multipliers),
        holds: impl Fn(&Multipliers) -> bool,
    ) -> (Multipliers, Multipliers) {
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            let o = self.orbit(p, mid, 0);
            if holds(&o) {
                (hi, hi_orbit) = (mid, o);
            } else {
                (lo, lo_orbit) = (mid, o);
            }
        }
        (hi_orbit, lo_orbit)
    }

    /// From the stable orbit `(m, multipliers, states)` towards fewer samples per period: steps of about 2 % (at
    /// least one sample), each orbit found from the previous one, until one is not stable (or not found); then
    /// bisection between the two, again from the stable side. Returns the smallest stable orbit found and the next
    /// slower one, which is not (`None` when every rate down to one sample per period is stable).
    fn continue_down(
        &self,
        p: f64,
        (mut m_s, mut o_s, mut x_s): (usize, Multipliers, Vec<DVector<f64>>),
        trail: &mut Vec<ContinuationStep>,
    ) -> (Multipliers, Option<Multipliers>) {
        let mut failed = None;
        trail.push(ContinuationStep::of(&o_s));
        while m_s > 1 {
            let m_try = m_s - (m_s / CONTINUATION_STEPS).max(1);
            let (o, x) = self.orbit_from(p, m_try, 0, Some(&x_s));
            trail.push(ContinuationStep::of(&o));
            if o.stable {
                (m_s, o_s, x_s) = (m_try, o, x);
            } else {
                failed = Some((m_try, o));
                break;
            }
        }
        let Some((mut m_u, mut o_u)) = failed else {
            return (o_s, None);
        };
        while m_s - m_u > 1 {
            let mid = m_u + (m_s - m_u) / 2;
            let (o, x) = self.orbit_from(p, mid, 0, Some(&x_s));
            trail.push(ContinuationStep::of(&o));
            if o.stable {
                (m_s, o_s, x_s) = (mid, o, x);
            } else {
                (m_u, o_u) = (mid, o);
            }
        }
        (o_s, Some(o_u))
    }

    /// The whole report at the control rate `rate_hz`, with delays up to `max_delay` samples.
    ///
    /// # Errors
    /// [`SampledError`] for a reference without an orbit or an unusable rate.
    pub fn analyse(&self, rate_hz: f64, max_delay: usize) -> Result<SampledReport, SampledError> {
        if !(rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
            return Err(SampledError::Rate(rate_hz));
        }
        let mut notes = Vec::new();
        let period = if self.reference.is_set_point() {
            None
        } else {
            Some(self.reference.period().ok_or(SampledError::NoOrbit)?)
        };
        // (period, samples per period) for a rate: a set point is one sample per "period".
        let grid = |hz: f64| match period {
            Some(p) => {
                let m = (p * hz).round().clamp(1.0, MAX_SAMPLES_PER_PERIOD as f64) as usize;
                (p, m)
            }
            None => (1.0 / hz, 1),
        };
        let (p, m) = grid(rate_hz);
        if period.is_some() && ((p * rate_hz) - m as f64).abs() > 1e-9 * m as f64 {
            notes.push(format!(
                "{rate_hz} Hz is not a whole number of samples per period ({:.4}); the orbit is analysed at {} Hz \
                 ({m} samples per period)",
                p * rate_hz,
                m as f64 / p
            ));
        }
        let (orbit, orbit_states) = self.orbit_from(p, m, 0, None);
        // The smallest stable rate: from a stable rate downwards by continuation (each orbit found from the one at
        // the next faster rate), then bisection over the samples per period; a set point: bisection over the rate.
        let mut continuation = Vec::new();
        let (smallest, unstable) = self.smallest_stable(
            period,
            rate_hz,
            (m, &orbit, orbit_states),
            &mut continuation,
        );
        // Below the multipliers' reach: where the simulated loop still settles onto an orbit.
        let mut settling_range = None;
        if let (Some(p), Some(un)) = (period, unstable.as_ref()) {
            if !un.reliable && un.settles {
                let lo_orbit = self.orbit(p, 1, 0);
                if !lo_orbit.settles {
                    settling_range = Some(self.bisect_samples(
                        p,
                        (1, lo_orbit),
                        (un.samples_per_period, un.clone()),
                        |o| o.settles,
                    ));
                }
            }
        }
        // Frozen fast mode at the initial state.
        let (a, b, k, at_rate) = self.frozen_at(rate_hz);
        let cont = eig_sorted(&(&a + &b * &k));
        let fastest = cont.first().copied().unwrap_or([0.0, 0.0]);
        let smallest_frozen = smallest_frozen_rate(&a, &b, &k);
        // Delays: the largest d with a stable orbit (stop at the first unstable one).
        let mut delay_multipliers = Vec::new();
        let mut largest_delay = None;
        for d in 0..=max_delay {
            let o = if d == 0 {
                orbit.clone()
            } else {
                self.orbit(p, m, d)
            };
            delay_multipliers.push((d, o.largest));
            if !o.stable {
                break;
            }
            largest_delay = Some(d);
        }
        notes.push(
            "the analysis covers the plant, the law and the zero-order hold (and the delay where stated); \
             saturation, sensor effects, friction effects and elasticity of the scenario are left out"
                .into(),
        );
        Ok(SampledReport {
            rate_hz,
            period_s: period,
            orbit,
            smallest_stable: smallest,
            fastest_unstable: unstable,
            settling_range,
            continuation,
            frozen: FrozenMode {
                fastest_modulus: fastest[0].hypot(fastest[1]),
                fastest_eigenvalue: fastest,
                at_rate,
                smallest_stable_rate_hz: smallest_frozen,
            },
            largest_stable_delay_samples: largest_delay,
            largest_stable_delay_s: largest_delay.map(|d| d as f64 * p / m as f64),
            delay_multipliers,
            notes,
        })
    }

    /// The smallest stable rate and the fastest unstable one below it. A reference with period `period`: from the
    /// orbit at `rate_hz` (`(m samples, multipliers, states)`; doubled until stable) downwards by continuation
    /// (steps recorded in `continuation`), then bisection over the samples per period; a set point: bisection
    /// over the rate from `rate_hz`.
    #[allow(clippy::type_complexity)]
    fn smallest_stable(
        &self,
        period: Option<f64>,
        rate_hz: f64,
        (m, orbit, orbit_states): (usize, &Multipliers, Vec<DVector<f64>>),
        continuation: &mut Vec<ContinuationStep>,
    ) -> (Option<Multipliers>, Option<Multipliers>) {
        let (mut smallest, mut unstable) = (None, None);
        match period {
            Some(p) => {
                let (mut hi, mut hi_orbit, mut hi_states) = (m, orbit.clone(), orbit_states);
                while !hi_orbit.stable
                    && (hi as f64) / p < MAX_RATE_HZ
                    && hi < MAX_SAMPLES_PER_PERIOD
                {
                    hi = (hi * 2).min(MAX_SAMPLES_PER_PERIOD);
                    (hi_orbit, hi_states) = self.orbit_from(p, hi, 0, None);
                }
                if hi_orbit.stable {
                    let (st, un) = self.continue_down(p, (hi, hi_orbit, hi_states), continuation);
                    smallest = Some(st);
                    unstable = un;
                }
            }
            None => {
                let (mut lo, mut hi) = (1.0f64, rate_hz.max(1.0));
                let mut hi_orbit = orbit.clone();
                while !hi_orbit.stable && hi < MAX_RATE_HZ {
                    hi = (hi * 2.0).min(MAX_RATE_HZ);
                    hi_orbit = self.orbit(1.0 / hi, 1, 0);
                }
                if hi_orbit.stable {
                    let mut lo_orbit = self.orbit(1.0 / lo, 1, 0);
                    if lo_orbit.stable {
                        smallest = Some(lo_orbit);
                    } else {
                        while hi / lo > 1.0 + 1e-4 {
                            let mid = (lo * hi).sqrt();
                            let o = self.orbit(1.0 / mid, 1, 0);
                            if o.stable {
                                (hi, hi_orbit) = (mid, o);
                            } else {
                                (lo, lo_orbit) = (mid, o);
                            }
                        }
                        smallest = Some(hi_orbit);
                        unstable = Some(lo_orbit);
                    }
                }
            }
        }
        (smallest, unstable)
    }
}

/// The smallest rate (Hz, to a relative 1e-6 by bisection in [1, MAX_RATE_HZ]) at which the frozen loop
/// `x' = (A + B K) x` under a zero-order hold is stable; `None` when it is not stable even at `MAX_RATE_HZ`.
fn smallest_frozen_rate(a: &DMatrix<f64>, b: &DMatrix<f64>, k: &DMatrix<f64>) -> Option<f64> {
    let frozen_stable = |hz: f64| discrete_frozen(a, b, k, hz).stable;
    if frozen_stable(MAX_RATE_HZ) {
        let (mut lo, mut hi) = (1.0f64, MAX_RATE_HZ);
        if frozen_stable(lo) {
            Some(lo)
        } else {
            while hi / lo > 1.0 + 1e-6 {
                let mid = (lo * hi).sqrt();
                if frozen_stable(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            Some(hi)
        }
    } else {
        None
    }
}

/// The frozen loop `x' = A x + B u`, `u = K x` with a zero-order hold at `rate_hz`: `[Phi Gamma] =
/// exp([A B; 0 0] T)`, multipliers of `Phi + Gamma K`.
fn discrete_frozen(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: &DMatrix<f64>,
    rate_hz: f64,
) -> Multipliers {
    let (n2, n) = (a.nrows(), b.ncols());
    let t = 1.0 / rate_hz;
    let mut big = DMatrix::zeros(n2 + n, n2 + n);
    big.view_mut((0, 0), (n2, n2)).copy_from(&(a * t));
    big.view_mut((0, n2), (n2, n)).copy_from(&(b * t));
    let e = big.exp();
    let phi = e.view((0, 0), (n2, n2)).into_owned();
    let gamma = e.view((0, n2), (n2, n)).into_owned();
    let values = eig_sorted(&(phi + gamma * k));
    let largest = values.first().map_or(0.0, |z| z[0].hypot(z[1]));
    Multipliers {
        rate_hz,
        samples_per_period: 1,
        largest,
        values,
        stable: largest < 1.0,
        transient_growth: 1.0,
        reliable: true,
        settles: largest < 1.0,
        note: "frozen at the initial state (time and state fixed), exact zero-order hold".into(),
    }
}

/// Position of sample `k` in the banded order `0, m-1, 1, m-2, 2, ...` (cycle neighbours at most two apart).
fn banded_position(k: usize, m: usize) -> usize {
    if k < m.div_ceil(2) {
        2 * k
    } else {
        2 * (m - 1 - k) + 1
    }
}

/// The Newton step of the multiple-shooting system `A_k dx_k + BK_k dx_(k-d) - dx_(k+1) = -r_k` (indices cyclic),
/// solved by banded elimination with partial pivoting in the order of [`banded_position`].
/// Residuals of a candidate orbit: `(linearisations, residuals, largest |r_k|, sum |r_k|^2)`.
type Residuals = (Vec<SampleLinearisation>, Vec<DVector<f64>>, f64, f64);

/// The orbit `g` (states at equal phase steps) resampled to `m` states by linear interpolation in phase.
fn resample_orbit(g: &[DVector<f64>], m: usize) -> Vec<DVector<f64>> {
    let m0 = g.len();
    (0..m)
        .map(|k| {
            let phase = k as f64 * m0 as f64 / m as f64;
            let i = phase.floor() as usize % m0;
            let w = phase - phase.floor();
            &g[i] * (1.0 - w) + &g[(i + 1) % m0] * w
        })
        .collect()
}

fn newton_step(
    lin: &[SampleLinearisation],
    rs: &[DVector<f64>],
    m: usize,
    d: usize,
    n2: usize,
) -> Option<Vec<DVector<f64>>> {
    let delayed = |k: usize| (k + m * (d / m + 1) - d) % m;
    let size = m * n2;
    // Entries by (row, column, value), then the bandwidths they need.
    let mut entries: Vec<(usize, usize, f64)> = Vec::new();
    for k in 0..m {
        let row = banded_position(k, m) * n2;
        let (a, bk) = &lin[k];
        let blocks = [
            (banded_position(k, m), a, 1.0),
            (banded_position(delayed(k), m), bk, 1.0),
        ];
        for (col_block, mat, sign) in blocks {
            for i in 0..n2 {
                for j in 0..n2 {
                    entries.push((row + i, col_block * n2 + j, sign * mat[(i, j)]));
                }
            }
        }
        let next = banded_position((k + 1) % m, m) * n2;
        for i in 0..n2 {
            entries.push((row + i, next + i, -1.0));
        }
    }
    let (mut kl, mut ku) = (0usize, 0usize);
    for &(r, c, _) in &entries {
        if c < r {
            kl = kl.max(r - c);
        } else {
            ku = ku.max(c - r);
        }
    }
    let mut band = Band::new(size, kl, ku);
    for (r, c, v) in entries {
        band.add(r, c, v);
    }
    let mut rhs = vec![0.0; size];
    for k in 0..m {
        let row = banded_position(k, m) * n2;
        for i in 0..n2 {
            rhs[row + i] = -rs[k][i];
        }
    }
    let sol = band.solve(rhs)?;
    Some(
        (0..m)
            .map(|k| {
                let at = banded_position(k, m) * n2;
                DVector::from_column_slice(&sol[at..at + n2])
            })
            .collect(),
    )
}

/// A square banded matrix with room for the fill-in of partial pivoting (LAPACK's `gbtrf` layout idea): row
/// `i` keeps the columns `i - kl ..= i + ku + kl`.
struct Band {
    n: usize,
    kl: usize,
    width: usize,
    a: Vec<f64>,
}

impl Band {
    fn new(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        Self {
            n,
            kl,
            width,
            a: vec![0.0; n * width],
        }
    }

    fn at(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.a[i * self.width + (j + self.kl - i)]
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        *self.at(i, j) += v;
    }

    /// Gaussian elimination with partial pivoting and back substitution; `None` for a singular matrix.
    fn solve(mut self, mut b: Vec<f64>) -> Option<Vec<f64>> {
        let (n, kl) = (self.n, self.kl);
        let ku_fill = self.width - 1 - kl; // ku + kl: the upper extent after pivoting
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let last_col = (k + ku_fill).min(n - 1);
            let (mut p, mut best) = (k, 0.0f64);
            for i in k..=last_row {
                let v = self.at(i, k).abs();
                if v > best {
                    (p, best) = (i, v);
                }
            }
            if !(best > 0.0) || !best.is_finite() {
                return None;
            }
            if p != k {
                for j in k..=last_col {
                    let (x, y) = (*self.at(k, j), *self.at(p, j));
                    *self.at(k, j) = y;
                    *self.at(p, j) = x;
                }
                b.swap(k, p);
            }
            let pivot = *self.at(k, k);
            for i in k + 1..=last_row {
                let l = *self.at(i, k) / pivot;
                if l == 0.0 {
                    continue;
                }
                *self.at(i, k) = 0.0;
                for j in k + 1..=last_col {
                    let u = *self.at(k, j);
                    *self.at(i, j) -= l * u;
                }
                b[i] -= l * b[k];
            }
        }
        for k in (0..n).rev() {
            let last_col = (k + ku_fill).min(n - 1);
            let mut s = b[k];
            for j in k + 1..=last_col {
                s -= *self.at(k, j) * b[j];
            }
            b[k] = s / *self.at(k, k);
        }
        b.iter().all(|x| x.is_finite()).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armctl_control::reference::JointSetPoint;
    use armctl_control::{ControlLaw, Gains};
    use armctl_dynamics::planar2::Planar2;
    use nalgebra::Vector2;

    /// Tolerance of the tangent-linear flow against central differences of the flow itself (whose own error is
    /// about 1e-9).
    const TANGENT_TOL: f64 = 1e-7;

    #[test]
    fn the_tangent_linear_flow_is_the_derivative_of_the_flow() {
        let arm = Planar2::thesis();
        let reference = JointSetPoint {
            target: Vector2::new(0.4, 0.9),
        };
        let gains =
            Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
        let lp = SampledLoop {
            plant: &arm,
            model: &arm,
            controller: Controller {
                law: ControlLaw::PdGravityTracking,
                gains,
            },
            reference: &reference,
            x0: (Vector2::zeros(), Vector2::zeros()),
        };
        let mut ws = lp.ws();
        let x = DVector::from_vec(vec![0.3, 1.1, -2.0, 0.7]);
        let u = Vector2::new(25.0, -4.0);
        let dt = 1.3e-3;
        let (a, b) = lp.flow_tangent(&mut ws, &x, &u, dt, TANGENT_STEP);
        for c in 0..4 {
            let h = 1e-6;
            let (mut xp, mut xn) = (x.clone(), x.clone());
            xp[c] += h;
            xn[c] -= h;
            let col = (lp.flow(&mut ws, &xp, &u, dt) - lp.flow(&mut ws, &xn, &u, dt)) / (2.0 * h);
            assert!((col - a.column(c)).amax() < TANGENT_TOL, "column {c}");
        }
        for c in 0..2 {
            let (mut up, mut un) = (u, u);
            up[c] += 1.0;
            un[c] -= 1.0;
            let col = (lp.flow(&mut ws, &x, &up, dt) - lp.flow(&mut ws, &x, &un, dt)) / 2.0;
            assert!((col - b.column(c)).amax() < TANGENT_TOL, "input {c}");
        }
    }

    #[test]
    fn the_power_iteration_gives_the_spectral_radius_of_the_product() {
        // Factors that amplify a direction by 1e3 for a while and then shrink it back: the product's largest
        // eigenvalue is known exactly, 0.9 * 0.95 per factor pair.
        let rot = |t: f64| DMatrix::from_row_slice(2, 2, &[t.cos(), -t.sin(), t.sin(), t.cos()]);
        let stretch = |s: f64| DMatrix::from_row_slice(2, 2, &[s, 0.0, 0.0, 0.5]);
        let mut factors = Vec::new();
        for k in 0..40 {
            factors.push(
                rot(0.1 * k as f64)
                    * stretch(if k < 20 { 1.5 } else { 0.7 })
                    * rot(-0.1 * k as f64),
            );
        }
        let (mono, _) = monodromy(&factors);
        let radius = eig_sorted(&mono)[0];
        let (mu, spread) = dominant_modulus(&factors).unwrap();
        assert!(
            (mu - radius[0].hypot(radius[1])).abs() < 1e-12 * mu,
            "{mu} vs {radius:?}"
        );
        assert!(spread < 1e-9);
    }
}
