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
//! product of the per-sample Jacobians, each by central differences) are the orbit's Floquet multipliers. A set
//! point is treated as a period of one sample. The orbit is stable when every multiplier lies inside the unit
//! circle.
//!
//! These are computed values of a linearisation, reported without a status: a stable orbit does not make every
//! start converge, which is why the frozen fast mode at the initial state is reported beside it.

use armctl_control::{Controller, Reference};
use armctl_dynamics::{Dynamics, VecN};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Largest step of the Runge-Kutta flow inside one sample (s).
pub const FLOW_STEP: f64 = 1e-4;

/// Relative step of the central differences.
pub const FD_REL: f64 = 1e-6;

/// Newton iterations for the periodic orbit.
const NEWTON_MAX: usize = 20;

/// Periods the sampled loop may take to settle onto its orbit before Newton's method takes over.
const SETTLE_MAX_PERIODS: usize = 400;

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
    /// Largest modulus (`inf` when the loop diverges before an orbit is found).
    pub largest: f64,
    /// Every multiplier as `[re, im]`, largest modulus first.
    pub values: Vec<[f64; 2]>,
    /// Stable: every multiplier inside the unit circle, and the multipliers computed reliably (see
    /// [`Multipliers::reliable`]).
    pub stable: bool,
    /// The largest norm of a partial product `J_k ... J_1` of the per-sample Jacobians over the period: how much the
    /// loop amplifies a perturbation within one period (1 for a frozen system).
    pub transient_growth: f64,
    /// Whether the multipliers are trustworthy: the a-priori error of the product of finite-difference Jacobians,
    /// `samples_per_period * FD_ERROR * transient_growth`, is at most [`MAX_PRODUCT_ERROR`]. Near the smallest
    /// stable rate the loop can amplify perturbations by 1e9 and more within a period (the fast mode's per-sample
    /// factor exceeds 1 along part of the orbit); its monodromy is then not computable in double precision, and
    /// the orbit's stability is reported as unknown, never as a verdict.
    pub reliable: bool,
    /// Whether the sampled loop, simulated from the continuous orbit for up to 400 periods, ends near a periodic
    /// orbit: its state repeats after a period to [`NEAR_ORBIT`] (relative). Evidence of an attracting orbit from
    /// simulation, not a proof.
    pub settles: bool,
    /// Newton's residual on the orbit (`|Phi_P(x) - x|`), or why no orbit was found.
    pub note: String,
}

/// How close to repeating itself after a period (relative to the state's size) the simulated sampled loop must end
/// to count as settling near an orbit (see [`Multipliers::settles`]).
pub const NEAR_ORBIT: f64 = 1e-5;

/// An upper estimate of the relative error of one finite-difference Jacobian of the sample map (central
/// differences with step [`FD_REL`] in double precision: rounding `eps / FD_REL` and truncation `FD_REL^2`).
pub const FD_ERROR: f64 = 1e-9;

/// The largest a-priori error of the monodromy (relative to the unit circle) at which its multipliers are reported.
pub const MAX_PRODUCT_ERROR: f64 = 1e-2;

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
    /// x_(k-d)`: the next state and, when `jacobian`, `A = dPhi/dx` and `BK = dPhi/du dlaw/dx` (central
    /// differences).
    fn sample(
        &self,
        ws: &mut Ws<D::Workspace>,
        t: f64,
        dt: f64,
        x: &DVector<f64>,
        xm: &DVector<f64>,
        jacobian: bool,
    ) -> (DVector<f64>, Option<SampleLinearisation>) {
        let n2 = 2 * N;
        let u = self.law(ws, t, xm);
        let next = self.flow(ws, x, &u, dt);
        if !jacobian {
            return (next, None);
        }
        let mut a = DMatrix::zeros(n2, n2);
        let mut b = DMatrix::zeros(n2, N);
        let mut k = DMatrix::zeros(N, n2);
        for c in 0..n2 {
            let h = FD_REL * x[c].abs().max(1.0);
            let (mut xp, mut xn) = (x.clone(), x.clone());
            xp[c] += h;
            xn[c] -= h;
            let col = (self.flow(ws, &xp, &u, dt) - self.flow(ws, &xn, &u, dt)) / (2.0 * h);
            a.set_column(c, &col);
            let hm = FD_REL * xm[c].abs().max(1.0);
            let (mut mp, mut mn) = (xm.clone(), xm.clone());
            mp[c] += hm;
            mn[c] -= hm;
            let kc = (self.law(ws, t, &mp) - self.law(ws, t, &mn)) / (2.0 * hm);
            for r in 0..N {
                k[(r, c)] = kc[r];
            }
        }
        for c in 0..N {
            let h = FD_REL * u[c].abs().max(1.0);
            let (mut up, mut un) = (u, u);
            up[c] += h;
            un[c] -= h;
            let col = (self.flow(ws, x, &up, dt) - self.flow(ws, x, &un, dt)) / (2.0 * h);
            b.set_column(c, &col);
        }
        (next, Some((a, b * k)))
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
    ) -> Option<(Vec<DVector<f64>>, bool, f64)> {
        let m = xs.len();
        // The delay line of sample 0: the guessed states of the samples before it.
        let mut line: std::collections::VecDeque<DVector<f64>> = (0..=d)
            .map(|i| xs[(m * (d / m + 1) - i) % m].clone())
            .collect();
        let mut start = xs[0].clone();
        let mut last = Vec::new();
        let mut last_change = f64::INFINITY;
        for _ in 0..SETTLE_MAX_PERIODS {
            let mut states = Vec::with_capacity(m);
            for k in 0..m {
                let x = line.front().expect("at least one state").clone();
                states.push(x.clone());
                let xm = line.back().expect("at least one state").clone();
                let (next, _) = self.sample(ws, k as f64 * dt, dt, &x, &xm, false);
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
        let dt = period / m as f64;
        let mut ws = self.ws();
        let n2 = 2 * N;
        let failed = |note: String| Multipliers {
            rate_hz: 1.0 / dt,
            samples_per_period: m,
            largest: f64::INFINITY,
            values: Vec::new(),
            stable: false,
            transient_growth: f64::NAN,
            reliable: false,
            settles: false,
            note,
        };
        // The continuous orbit at the sample times (several periods from the reference; a set point: its target).
        let r0 = self.reference.sample(0.0);
        let mut x = join(&r0.q, &r0.v);
        let settle = if m == 1 {
            0.0
        } else {
            SETTLE_PERIODS as f64 * period
        };
        if settle > 0.0 {
            x = self.flow_continuous(&mut ws, 0.0, &x, settle);
        }
        let mut xs = Vec::with_capacity(m);
        for k in 0..m {
            xs.push(x.clone());
            if m > 1 {
                x = self.flow_continuous(&mut ws, settle + k as f64 * dt, &x, dt);
            }
        }
        if xs.iter().any(|x| !x.iter().all(|c| c.is_finite())) {
            return failed("the continuous loop diverges from the reference".into());
        }
        let delayed = |k: usize| (k + m * (d / m + 1) - d) % m;
        // Residuals and per-sample linearisations of a candidate; `None` when a sample map leaves the state space.
        type Lin = Vec<SampleLinearisation>;
        let evaluate = |ws: &mut Ws<D::Workspace>,
                        xs: &[DVector<f64>],
                        jac: bool|
         -> Option<(Lin, Vec<DVector<f64>>, f64, f64)> {
            let mut lin = Vec::with_capacity(if jac { m } else { 0 });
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
        };
        let scale = 1.0 + xs.iter().map(|x| x.amax()).fold(0.0, f64::max);
        // First the sampled loop itself, started on the continuous orbit: when it settles (the state repeats after
        // a period to 1e-10), its last period is the orbit; Newton then only polishes it.
        let continuous = xs.clone();
        // `near`: the loop ends within NEAR_ORBIT of repeating itself after a period. Where the loop amplifies
        // rounding by 1e10 and more within a period, the state cannot repeat to 1e-10 even on an attracting orbit;
        // staying this close to periodic is the evidence simulation can give.
        let (settled, near) = match self.settle(&mut ws, &xs, dt, d) {
            Some((states, settled, change)) => {
                xs = states;
                (settled, change <= NEAR_ORBIT)
            }
            None => (false, false),
        };
        // Newton from where the sampled loop ended (on or near its orbit), else from the continuous orbit.
        let first = evaluate(&mut ws, &xs, true).or_else(|| {
            xs = continuous;
            evaluate(&mut ws, &xs, true)
        });
        let Some((mut lin, mut rs, mut residual, mut merit)) = first else {
            return failed(
                "the sample map leaves the state space near the continuous orbit".into(),
            );
        };
        for _ in 0..NEWTON_MAX {
            if residual <= 1e-11 * scale {
                break;
            }
            let Some(steps) = newton_step(&lin, &rs, m, d, n2) else {
                return failed("the Newton system of the orbit is singular".into());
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
                if let Some((_, _, _, f)) = evaluate(&mut ws, &trial, false) {
                    if f < merit {
                        xs = trial;
                        accepted = true;
                        break;
                    }
                }
                lambda *= 0.5;
            }
            if !accepted {
                break;
            }
            match evaluate(&mut ws, &xs, true) {
                Some((l, r, w, f)) => (lin, rs, residual, merit) = (l, r, w, f),
                None => break,
            }
        }
        if residual > 1e-9 * scale {
            return failed(format!(
                "no sampled orbit found near the continuous one (Newton residual {residual:.1e}); counted as unstable"
            ));
        }
        // Monodromy on the state augmented by the delay line (x_k, x_(k-1), .., x_(k-d)).
        let dim = n2 * (d + 1);
        let mut mono = DMatrix::identity(dim, dim);
        let mut growth: f64 = 1.0;
        for (a, bk) in &lin {
            let mut j = DMatrix::zeros(dim, dim);
            j.view_mut((0, 0), (n2, n2)).copy_from(a);
            let mut top = j.view_mut((0, d * n2), (n2, n2));
            top += bk;
            for i in 1..=d {
                j.view_mut((i * n2, (i - 1) * n2), (n2, n2))
                    .copy_from(&DMatrix::identity(n2, n2));
            }
            mono = j * mono;
            growth = growth.max(mono.norm());
        }
        if !mono.iter().all(|c| c.is_finite()) {
            return failed("the monodromy matrix overflows".into());
        }
        let values = eig_sorted(&mono);
        let largest = values.first().map_or(0.0, |z| z[0].hypot(z[1]));
        let error = m as f64 * FD_ERROR * growth;
        let reliable = error <= MAX_PRODUCT_ERROR;
        let behaviour = if settled {
            "the sampled loop started on the continuous orbit settles onto it"
        } else if near {
            "the sampled loop started on the continuous orbit stays within 1e-5 of repeating itself after a period \
             (not to 1e-10: rounding is amplified within each period)"
        } else {
            "the sampled loop started on the continuous orbit does not stay near a periodic orbit"
        };
        if !reliable {
            return Multipliers {
                rate_hz: 1.0 / dt,
                samples_per_period: m,
                largest,
                values,
                stable: false,
                transient_growth: growth,
                reliable,
                settles: near,
                note: format!(
                    "the loop amplifies perturbations by {growth:.1e} within a period, so its multipliers are not \
                     computable from finite-difference Jacobians in double precision (a-priori error {error:.1e}); \
                     {behaviour} (evidence from simulation, not a verdict)"
                ),
            };
        }
        Multipliers {
            rate_hz: 1.0 / dt,
            samples_per_period: m,
            largest,
            values,
            stable: largest < 1.0,
            transient_growth: growth,
            reliable,
            settles: near,
            note: if settled {
                format!(
                    "the sampled loop started on the continuous orbit settles onto it; Newton residual {residual:.1e}"
                )
            } else {
                format!(
                    "orbit by multiple-shooting Newton from where the sampled loop ended near it, residual \
                     {residual:.1e}"
                )
            },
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
        let orbit = self.orbit(p, m, 0);
        // The smallest stable rate: bisection over the samples per period (a set point: over the rate itself).
        let (mut smallest, mut unstable) = (None, None);
        match period {
            Some(p) => {
                let mut hi = m;
                let mut hi_orbit = orbit.clone();
                while !hi_orbit.stable
                    && (hi as f64) / p < MAX_RATE_HZ
                    && hi < MAX_SAMPLES_PER_PERIOD
                {
                    hi = (hi * 2).min(MAX_SAMPLES_PER_PERIOD);
                    hi_orbit = self.orbit(p, hi, 0);
                }
                if hi_orbit.stable {
                    let lo = 1usize;
                    let lo_orbit = self.orbit(p, lo, 0);
                    if lo_orbit.stable {
                        smallest = Some(lo_orbit);
                    } else {
                        let (st, un) =
                            self.bisect_samples(p, (lo, lo_orbit), (hi, hi_orbit), |o| o.stable);
                        smallest = Some(st);
                        unstable = Some(un);
                    }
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
        let frozen_stable = |hz: f64| discrete_frozen(&a, &b, &k, hz).stable;
        let smallest_frozen = if frozen_stable(MAX_RATE_HZ) {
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
        };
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
