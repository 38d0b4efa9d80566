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
//! largest modulus, which decides stability, comes from power iteration over the factors (free of the rounding of
//! forming the product), with an error estimate, and is a verdict only where the factors' own errors, amplified by
//! the loop's transient growth within a period, cannot move it; the smallest stable rate from continuation towards
//! slower rates. A set point is treated as a period of one sample.
//! The orbit is stable when the largest modulus is below 1.
//!
//! These are computed values of a linearisation, reported without a status: a stable orbit does not make every
//! start converge, which is why the frozen fast mode at the initial state is reported beside it.

use armctl_control::{Controller, Reference};
use armctl_dynamics::{Dynamics, VecN};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

// The flow of one sample and its Jacobians (`flow`), the orbit and its multipliers (`orbit`); the search over
// rates and delays is here.
mod flow;
mod orbit;

use flow::{join, split};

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
    /// Whether `largest` is trustworthy: the a-priori bound on what the factors' errors can do to the product,
    /// `samples_per_period * JACOBIAN_ERROR * transient_growth`, is at most [`MAX_PRODUCT_ERROR`]; the power
    /// iteration converged (per-period spread at most [`POWER_SPREAD`]); and its error is at most
    /// [`MODULUS_AGREEMENT`] in the logarithm, the larger of the truncation error estimated from Jacobians with a
    /// doubled difference step and the change when every Jacobian entry is perturbed by up to [`JACOBIAN_ERROR`]
    /// (relative; [`SENSITIVITY_TRIALS`] seeded draws). Stable then also needs `ln largest + error < 0`. The power
    /// iteration never forms the product, so rounding does not limit it; the factors' errors do, once the loop
    /// amplifies perturbations by 1e7 and more within a period (the fast mode's per-sample factor passes -1 along
    /// part of the orbit). An unreliable modulus is never a verdict.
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

/// How many perturbed copies of the per-sample Jacobians (see [`JACOBIAN_ERROR`]) the largest modulus is
/// recomputed on to measure its sensitivity to the Jacobians' own error.
pub const SENSITIVITY_TRIALS: u64 = 2;

/// The largest a-priori error of the explicitly formed monodromy (relative to the unit circle) at which all its
/// multipliers are listed.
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

/// Relative step of the Richardson-extrapolated central differences of the stage Jacobians.
pub const TANGENT_STEP: f64 = 1e-3;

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

#[cfg(test)]
mod tests {
    use super::orbit::{dominant_modulus, monodromy};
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
