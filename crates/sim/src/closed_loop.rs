//! The closed loop `M(q) q'' + C(q, q') q' + G(q) + F(q') = tau(t, q, q')` and its simulation.
//!
//! The controller is either continuous (evaluated inside the right-hand side) or sampled at a fixed period with a
//! zero-order hold, in which case integration restarts at every sample instant. Samples are recorded on a fixed
//! grid `t_j = j * record_dt` (plus `t_end`), by dense output (Dormand-Prince) or by landing on the grid (RK4).
//! Every accepted step is checked: a non-finite state or one beyond the blow-up limit stops the run with
//! [`SimError::Diverged`].

use crate::bdf::Bdf;
use crate::ode::{rk4_step, AdaptiveOptions, DenseStep, Dopri5, OdeState, OdeStats, OdeSystem};
use crate::radau::Radau;
use crate::stick::Stick;
use crate::trajectory::{ReferenceGrid, Trajectory};
use crate::watch::Watch;
use crate::SimError;
use armctl_control::lyapunov::thesis_v;
use armctl_control::{Controller, RefSample, Reference};
use armctl_dynamics::{Dynamics, VecN};

/// Joint positions and velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState<const N: usize> {
    /// `q` (rad).
    pub q: VecN<N>,
    /// `q'` (rad/s).
    pub v: VecN<N>,
}

impl<const N: usize> ArmState<N> {
    /// The state as one list, `q` then `q'`.
    pub fn to_vec(&self) -> Vec<f64> {
        self.q.iter().chain(self.v.iter()).copied().collect()
    }
}

impl<const N: usize> OdeState for ArmState<N> {
    #[inline]
    fn add_scaled(&self, h: f64, k: &Self) -> Self {
        Self {
            q: self.q + k.q * h,
            v: self.v + k.v * h,
        }
    }

    #[inline]
    fn scale(&self, s: f64) -> Self {
        Self {
            q: self.q * s,
            v: self.v * s,
        }
    }

    #[inline]
    fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64 {
        let mut sum = 0.0;
        for j in 0..N {
            let sq = atol + rtol * y0.q[j].abs().max(y1.q[j].abs());
            let sv = atol + rtol * y0.v[j].abs().max(y1.v[j].abs());
            sum += (err.q[j] / sq).powi(2) + (err.v[j] / sv).powi(2);
        }
        (sum / (2 * N) as f64).sqrt()
    }

    #[inline]
    fn is_finite(&self) -> bool {
        self.q.iter().chain(self.v.iter()).all(|x| x.is_finite())
    }

    #[inline]
    fn max_abs(&self) -> f64 {
        self.q.amax().max(self.v.amax())
    }

    #[inline]
    fn dim(&self) -> usize {
        2 * N
    }

    /// `q` then `q'`.
    #[inline]
    fn get(&self, i: usize) -> f64 {
        if i < N {
            self.q[i]
        } else {
            self.v[i - N]
        }
    }

    #[inline]
    fn set(&mut self, i: usize, x: f64) {
        if i < N {
            self.q[i] = x;
        } else {
            self.v[i - N] = x;
        }
    }
}

/// The integration method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// Classic Runge-Kutta 4 with step at most `dt` (s); steps land on every record and sample instant.
    Rk4 {
        /// Largest step (s).
        dt: f64,
    },
    /// Adaptive Dormand-Prince 5(4) with dense output.
    Dopri5 {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Largest step (s).
        h_max: f64,
    },
    /// Variable-order implicit NDF (orders 1-4, [`crate::bdf`]) with dense output, for stiff closed loops under
    /// continuous control (under sampled control every sample restarts it at order 1).
    Bdf {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Largest step (s).
        h_max: f64,
    },
    /// Three-stage Radau IIA of order 5 ([`crate::radau`]), implicit and L-stable, with a quartic through the last
    /// step ends as dense output, for stiff closed loops under continuous control (under sampled control every
    /// sample restarts it).
    Radau {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Largest step (s).
        h_max: f64,
    },
    /// Dormand-Prince, switching to Radau IIA where the loop's fast mode holds the explicit steps near their
    /// stability limit rather than accuracy (Hairer's stiffness test, [`crate::ode::STIFF_STEPS`] steps with
    /// `h rho >` [`AUTO_H_RHO`]); back to Dormand-Prince for good when Radau's trial steps are not
    /// [`AUTO_STEP_GAIN`] times longer. What happened is reported in [`SimStats::auto`] ([`AutoChoice`]). Under
    /// sampled control: Dormand-Prince throughout.
    Auto {
        /// Relative tolerance (Dormand-Prince's; Radau runs at [`AUTO_RADAU_TOLERANCE`] times it).
        rtol: f64,
        /// Absolute tolerance (likewise).
        atol: f64,
        /// Largest step (s).
        h_max: f64,
    },
}

/// The default relative tolerance of the adaptive integrator, the same for the library, scenario files and the CLI.
pub const DEFAULT_RTOL: f64 = 1e-5;

/// The default absolute tolerance of the adaptive integrator (rad, rad/s).
pub const DEFAULT_ATOL: f64 = 1e-7;

impl Integrator {
    /// The default: [`Integrator::Auto`] at [`DEFAULT_RTOL`] and [`DEFAULT_ATOL`], no largest step (the scenario
    /// files' and the CLI's default too).
    pub const DEFAULT: Integrator = Integrator::Auto {
        rtol: DEFAULT_RTOL,
        atol: DEFAULT_ATOL,
        h_max: f64::INFINITY,
    };

    /// The method and its settings as text, e.g. `dopri5 (rtol 1e-5, atol 1e-7)`.
    pub fn describe(&self) -> String {
        let adaptive = |name: &str, rtol: f64, atol: f64, h_max: f64| {
            if h_max.is_finite() {
                format!("{name} (rtol {rtol:e}, atol {atol:e}, h_max {h_max:e} s)")
            } else {
                format!("{name} (rtol {rtol:e}, atol {atol:e})")
            }
        };
        match *self {
            Integrator::Rk4 { dt } => format!("rk4 (dt {dt:e} s)"),
            Integrator::Dopri5 { rtol, atol, h_max } => adaptive("dopri5", rtol, atol, h_max),
            Integrator::Bdf { rtol, atol, h_max } => adaptive("bdf", rtol, atol, h_max),
            Integrator::Radau { rtol, atol, h_max } => adaptive("radau", rtol, atol, h_max),
            Integrator::Auto { rtol, atol, h_max } => adaptive("auto", rtol, atol, h_max),
        }
    }
}

/// `auto` runs Radau at this many times the given tolerances, so that at the defaults (`1e-5`, `1e-7`) its error
/// stays well within `1e-6` rad of a tight solution (at `5e-6`/`5e-8`: `2.0e-7` rad on the thesis circle, `2.7e-7`
/// at 4x the thesis gains, `2.6e-7` on `planar2-urdf`; at the given tolerances `3.7e-7`, `6.5e-7`, `6.9e-7`).
pub const AUTO_RADAU_TOLERANCE: f64 = 0.5;

/// `auto` leaves Dormand-Prince when [`crate::ode::STIFF_STEPS`] of its steps have `h rho` above this, about half
/// of its stability limit on the negative real axis (3.3): steps held that close to the limit are shorter than
/// accuracy needs (on the thesis gains they average `h rho = 2.1`; on a tenth of the gains, where accuracy sets
/// them, `0.7`).
pub const AUTO_H_RHO: f64 = 1.5;

/// `auto` keeps Radau only if the second half of its first [`AUTO_TRIAL_STEPS`] steps (the first half ramps up from
/// a short step) averages at least this many times the explicit step it replaced (a Radau step costs about 2
/// Dormand-Prince steps on the thesis arm: 11 evaluations of the right-hand side with its Jacobians, against 6).
pub const AUTO_STEP_GAIN: f64 = 2.0;

/// See [`AUTO_STEP_GAIN`].
pub const AUTO_TRIAL_STEPS: usize = 100;

/// What [`Integrator::Auto`] did in a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AutoChoice {
    /// Dormand-Prince's stiffness test fired ([`crate::ode::STIFF_STEPS`] steps near its stability limit,
    /// [`AUTO_H_RHO`]) and the run went on with Radau: where.
    pub to_radau: Option<crate::ode::StiffExit>,
    /// The second half of Radau's first [`AUTO_TRIAL_STEPS`] steps averaged less than [`AUTO_STEP_GAIN`]
    /// times the explicit
    /// step, and the run went back to Dormand-Prince for good: the time (s) and the mean Radau step (s).
    pub back: Option<(f64, f64)>,
    /// Control is sampled: Dormand-Prince throughout (every sample would restart an implicit method at order 1).
    pub sampled: bool,
}

impl AutoChoice {
    /// The method that integrated most of the run's end: `"radau"` or `"dopri5"`.
    pub fn final_method(&self) -> &'static str {
        if self.to_radau.is_some() && self.back.is_none() {
            "radau"
        } else {
            "dopri5"
        }
    }

    /// One sentence for run summaries.
    pub fn describe(&self) -> String {
        let ms = |h: f64| format!("{:.3} ms", h * 1e3);
        if self.sampled {
            return "auto: dopri5 throughout (control is sampled; every sample would restart an implicit method)"
                .into();
        }
        let Some(st) = self.to_radau else {
            return "auto: dopri5 throughout (its steps never stayed near the stability limit)"
                .into();
        };
        let mut text = format!(
            "auto: dopri5, then radau from t = {:.4} s (stiff: fast mode {:.3e} 1/s held the explicit step near its \
             stability limit, {}, h rho {:.2})",
            st.t,
            st.rho,
            ms(st.h),
            st.h * st.rho
        );
        if let Some((t, mean)) = self.back {
            text.push_str(&format!(
                ", then dopri5 again from t = {t:.4} s (the radau trial steps averaged {}, less than {AUTO_STEP_GAIN} x {})",
                ms(mean),
                ms(st.h)
            ));
        }
        text
    }
}

/// When the controller acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlTiming {
    /// Evaluated continuously, inside the right-hand side.
    Continuous,
    /// Sampled every `period` seconds, torque held constant in between (zero-order hold).
    Sampled {
        /// Sample period (s).
        period: f64,
    },
}

/// Settings of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Horizon: the run covers `[0, t_end]` (s).
    pub t_end: f64,
    /// Recording interval (s).
    pub record_dt: f64,
    /// Integration method.
    pub integrator: Integrator,
    /// Continuous or sampled control.
    pub timing: ControlTiming,
    /// A state component beyond this magnitude (rad or rad/s) is a divergence.
    pub blowup_limit: f64,
    /// `alpha` of the recorded Lyapunov function.
    pub lyapunov_alpha: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            t_end: 5.0,
            record_dt: 1e-3,
            integrator: Integrator::DEFAULT,
            timing: ControlTiming::Continuous,
            blowup_limit: 1e6,
            lyapunov_alpha: armctl_control::lyapunov::DEFAULT_ALPHA,
        }
    }
}

impl SimConfig {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`SimError::InvalidConfig`] naming the key of the first invalid setting.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &str, reason: String| {
            Err(SimError::InvalidConfig {
                key: key.into(),
                reason,
            })
        };
        let pos = |x: f64| x > 0.0 && x.is_finite();
        if !pos(self.t_end) {
            return bad(
                "simulation.t_end",
                format!("must be positive, got {}", self.t_end),
            );
        }
        if !pos(self.record_dt) || self.record_dt > self.t_end {
            return bad(
                "simulation.record_dt",
                format!("must be positive and at most t_end, got {}", self.record_dt),
            );
        }
        if self.t_end / self.record_dt > 1e8 {
            return bad(
                "simulation.record_dt",
                "more than 1e8 samples would be recorded".into(),
            );
        }
        match self.integrator {
            Integrator::Rk4 { dt } => {
                if !pos(dt) {
                    return bad("simulation.dt", format!("must be positive, got {dt}"));
                }
                if self.t_end / dt > 1e9 {
                    return bad("simulation.dt", "more than 1e9 steps".into());
                }
            }
            Integrator::Dopri5 { rtol, atol, h_max }
            | Integrator::Bdf { rtol, atol, h_max }
            | Integrator::Radau { rtol, atol, h_max }
            | Integrator::Auto { rtol, atol, h_max } => {
                if !(rtol > 0.0 && rtol < 1.0) {
                    return bad("simulation.rtol", format!("must be in (0, 1), got {rtol}"));
                }
                if !(atol > 0.0 && atol.is_finite()) {
                    return bad("simulation.atol", format!("must be positive, got {atol}"));
                }
                if !(h_max > 0.0) {
                    return bad("simulation.h_max", format!("must be positive, got {h_max}"));
                }
            }
        }
        if let ControlTiming::Sampled { period } = self.timing {
            if !pos(period) || period > self.t_end {
                return bad(
                    "simulation.control_rate_hz",
                    format!("the sample period must be positive and at most t_end, got {period} s"),
                );
            }
        }
        if !(self.lyapunov_alpha > 0.0) {
            return bad("simulation.lyapunov_alpha", "must be positive".into());
        }
        if !(self.blowup_limit > 0.0) {
            return bad("simulation.blowup_limit", "must be positive".into());
        }
        Ok(())
    }

    /// Number of recorded samples: `t_j = j record_dt` for `t_j < t_end`, then `t_end`.
    pub fn record_count(&self) -> usize {
        (self.t_end / self.record_dt - 1e-9).ceil() as usize + 1
    }

    fn record_time(&self, j: usize) -> f64 {
        (j as f64 * self.record_dt).min(self.t_end)
    }
}

/// The three blocks of the loop: plant, controller (with its own model of the arm) and reference.
///
/// `R` is the reference type: a concrete type lets the compiler inline it; `dyn Reference<N>` works too.
pub struct ClosedLoop<
    'a,
    const N: usize,
    D: Dynamics<N>,
    R: Reference<N> + ?Sized = dyn Reference<N>,
> {
    /// The simulated arm.
    pub plant: &'a D,
    /// The controller's model of the arm (the plant itself for an exact model).
    pub model: &'a D,
    /// Control law and gains.
    pub controller: Controller<N>,
    /// The desired trajectory.
    pub reference: &'a R,
    /// The sticking band of exact-sign Coulomb friction ([`crate::stick`]).
    stick: Stick<N>,
}

impl<'a, const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized> ClosedLoop<'a, N, D, R> {
    /// The loop with an exact model: the controller's model is the plant itself.
    pub fn exact(plant: &'a D, controller: Controller<N>, reference: &'a R) -> Self {
        Self::with_model(plant, plant, controller, reference)
    }

    /// The loop with sticking band `v_b` (rad/s, `>= 0`; 0: the exact sign everywhere) for exact-sign Coulomb
    /// friction; the constructors set [`crate::stick::DEFAULT_STICK_VELOCITY`].
    pub fn with_stick_velocity(mut self, band: f64) -> Self {
        self.stick = Stick::of(self.plant, band);
        self
    }

    /// The sticking model of the loop.
    pub fn stick(&self) -> &Stick<N> {
        &self.stick
    }

    /// The loop whose controller uses `model` (model error: another arm than the plant `plant`).
    pub fn with_model(
        plant: &'a D,
        model: &'a D,
        controller: Controller<N>,
        reference: &'a R,
    ) -> Self {
        Self {
            plant,
            model,
            controller,
            reference,
            stick: Stick::of(plant, crate::stick::DEFAULT_STICK_VELOCITY),
        }
    }
}

/// Counters of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SimStats {
    /// Integrator counters.
    pub ode: OdeStats,
    /// What [`Integrator::Auto`] chose (`None` for the other settings).
    pub auto: Option<AutoChoice>,
    /// Recorded samples.
    pub samples: usize,
    /// Control updates (sample instants; 0 for continuous control).
    pub control_updates: usize,
    /// Whether the run recorded on the helper thread while it integrated ([`RunOptions::parallel_recording`]).
    pub parallel_recording: bool,
}

/// A closed loop as the integration engine sees it: a state type, its right-hand side for an applied torque,
/// the torque under continuous control, and the control update at a sample instant.
///
/// [`ClosedLoop`] itself is the plain loop (state `(q, q')`); [`crate::effects`] adds sensor, actuator and plant
/// effects with an extended state. The engine ([`run_loop`]) is shared.
pub(crate) trait LoopSystem<const N: usize>: Sync {
    /// The simulated arm.
    type Plant: Dynamics<N>;
    /// The desired trajectory.
    type Ref: Reference<N> + ?Sized;
    /// The integrated state.
    type X: OdeState + Send;
    /// Scratch space of one evaluator (the right-hand side, or the recorder, which may run on the helper thread).
    type Ws: Send;
    /// State carried between sample instants (filters, delay lines, noise generators).
    type Sampled;
    /// The simulated arm.
    fn plant(&self) -> &Self::Plant;
    /// The desired trajectory.
    fn reference(&self) -> &Self::Ref;
    /// The proportional gain (for the recorded Lyapunov function).
    fn kp(&self) -> &armctl_dynamics::MatN<N>;
    /// A fresh scratch space.
    fn workspace(&self) -> Self::Ws;
    /// The state at the sample instants' start.
    fn sampled_state(&self, x0: &Self::X) -> Self::Sampled;
    /// `x'` at `(t, x)`, with the held torque when control is sampled; also the torque applied there.
    fn derivative(
        &self,
        ws: &mut Self::Ws,
        t: f64,
        x: &Self::X,
        held: Option<&VecN<N>>,
    ) -> (Self::X, VecN<N>);
    /// The actuators' torque limits, if they saturate.
    fn torque_limit(&self) -> Option<VecN<N>> {
        None
    }
    /// The torque applied under continuous control.
    fn continuous_torque(&self, ws: &mut Self::Ws, t: f64, x: &Self::X) -> VecN<N>;
    /// The torque to hold from sample `k` at time `t`.
    fn control_update(
        &self,
        ws: &mut Self::Ws,
        st: &mut Self::Sampled,
        k: usize,
        t: f64,
        x: &Self::X,
    ) -> VecN<N>;
    /// The arm's link positions and velocities.
    fn arm(x: &Self::X) -> ArmState<N>;
    /// The reference at `t`, through the workspace's cache (the recorder then shares it with the torque).
    fn reference_sample(&self, ws: &mut Self::Ws, t: f64) -> RefSample<N>;
    /// Makes `r` the reference sample at `t` for the next evaluations at that time (as if
    /// [`Self::reference_sample`] had computed it): `r` must be the reference at `t`.
    fn prime_reference(&self, ws: &mut Self::Ws, t: f64, r: &RefSample<N>);
    /// The plant's workspace inside `ws` (shared with the controller's when the model is the plant, so that its
    /// caches hit).
    fn plant_workspace(ws: &mut Self::Ws) -> &mut <Self::Plant as Dynamics<N>>::Workspace;
}

/// Scratch space of the plain loop.
pub(crate) struct PlainWs<const N: usize, W> {
    plant_ws: W,
    model_ws: W,
    /// The controller's model is the plant itself: one workspace serves both (its caches then hit).
    shared_model: bool,
    /// The times of the last [`REF_CACHE`] reference samples (NaN: none yet).
    ref_times: [f64; REF_CACHE],
    /// Those samples.
    ref_samples: [RefSample<N>; REF_CACHE],
    /// The entry of `ref_times` and `ref_samples` the next new time replaces (the oldest).
    next_ref: usize,
}

/// Reference samples a loop workspace keeps: Radau evaluates its three stages at the same three times in every
/// Newton iteration, the last of them the step's end, where the end slope and the next Jacobian are evaluated too;
/// Dormand-Prince evaluates its stages 6 and 7 at one time.
const REF_CACHE: usize = 3;

impl<'a, const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized> ClosedLoop<'a, N, D, R> {
    #[inline]
    pub(crate) fn plain_workspace(&self) -> PlainWs<N, D::Workspace> {
        PlainWs {
            plant_ws: self.plant.workspace(),
            model_ws: self.model.workspace(),
            shared_model: std::ptr::eq(self.plant, self.model),
            ref_times: [f64::NAN; REF_CACHE],
            ref_samples: [self.reference.sample(0.0); REF_CACHE],
            next_ref: 0,
        }
    }

    /// The controller's torque for the measured `(q, v)` at time `t` (reference sampled, cached per time).
    #[inline]
    pub(crate) fn law_torque(
        &self,
        ws: &mut PlainWs<N, D::Workspace>,
        t: f64,
        q: &VecN<N>,
        v: &VecN<N>,
    ) -> VecN<N> {
        let r = self.cached_reference(ws, t);
        let mws = if ws.shared_model {
            &mut ws.plant_ws
        } else {
            &mut ws.model_ws
        };
        self.controller.torque(self.model, mws, q, v, &r)
    }

    /// The reference at `t`, from the workspace's last [`REF_CACHE`] samples when one is at `t` (the reference is
    /// a function of time alone, so the sample is the one `sample(t)` would return).
    #[inline]
    pub(crate) fn cached_reference(
        &self,
        ws: &mut PlainWs<N, D::Workspace>,
        t: f64,
    ) -> RefSample<N> {
        if let Some(k) = ws.ref_times.iter().position(|tk| *tk == t) {
            return ws.ref_samples[k];
        }
        let r = self.reference.sample(t);
        Self::prime_reference_of(ws, t, &r);
        r
    }

    /// Adds a sample to the cache: `r` is the reference at `t`; it replaces the oldest.
    #[inline]
    pub(crate) fn prime_reference_of(ws: &mut PlainWs<N, D::Workspace>, t: f64, r: &RefSample<N>) {
        let k = ws.next_ref;
        ws.ref_times[k] = t;
        ws.ref_samples[k] = *r;
        ws.next_ref = if k + 1 == REF_CACHE { 0 } else { k + 1 };
    }

    /// The plant's workspace inside the loop's.
    #[inline]
    pub(crate) fn plant_workspace_of(ws: &mut PlainWs<N, D::Workspace>) -> &mut D::Workspace {
        &mut ws.plant_ws
    }

    /// The controller's model and its workspace.
    #[inline]
    pub(crate) fn model_ws<'w>(
        &self,
        ws: &'w mut PlainWs<N, D::Workspace>,
    ) -> &'w mut D::Workspace {
        if ws.shared_model {
            &mut ws.plant_ws
        } else {
            &mut ws.model_ws
        }
    }
}

impl<const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized> LoopSystem<N>
    for ClosedLoop<'_, N, D, R>
{
    type Plant = D;
    type Ref = R;
    type X = ArmState<N>;
    type Ws = PlainWs<N, D::Workspace>;
    type Sampled = ();

    fn plant(&self) -> &D {
        self.plant
    }

    fn reference(&self) -> &R {
        self.reference
    }

    fn kp(&self) -> &armctl_dynamics::MatN<N> {
        &self.controller.gains.kp
    }

    fn workspace(&self) -> Self::Ws {
        self.plain_workspace()
    }

    fn sampled_state(&self, _x0: &Self::X) {}

    #[inline]
    fn derivative(
        &self,
        ws: &mut Self::Ws,
        t: f64,
        x: &ArmState<N>,
        held: Option<&VecN<N>>,
    ) -> (ArmState<N>, VecN<N>) {
        let tau = match held {
            Some(u) => *u,
            None => self.law_torque(ws, t, &x.q, &x.v),
        };
        let mut a = self
            .plant
            .forward_dynamics(&mut ws.plant_ws, &x.q, &x.v, &tau);
        if self.stick.can_stick(false) {
            let levels = self.stick.plant_levels;
            a = self
                .stick
                .correct(self.plant, &mut ws.plant_ws, &x.q, &x.v, a, &levels);
        }
        (ArmState { q: x.v, v: a }, tau)
    }

    #[inline]
    fn continuous_torque(&self, ws: &mut Self::Ws, t: f64, x: &ArmState<N>) -> VecN<N> {
        self.law_torque(ws, t, &x.q, &x.v)
    }

    fn control_update(
        &self,
        ws: &mut Self::Ws,
        _st: &mut (),
        _k: usize,
        t: f64,
        x: &ArmState<N>,
    ) -> VecN<N> {
        self.law_torque(ws, t, &x.q, &x.v)
    }

    #[inline]
    fn arm(x: &ArmState<N>) -> ArmState<N> {
        *x
    }

    #[inline]
    fn reference_sample(&self, ws: &mut Self::Ws, t: f64) -> RefSample<N> {
        self.cached_reference(ws, t)
    }

    #[inline]
    fn prime_reference(&self, ws: &mut Self::Ws, t: f64, r: &RefSample<N>) {
        Self::prime_reference_of(ws, t, r);
    }

    #[inline]
    fn plant_workspace(ws: &mut Self::Ws) -> &mut D::Workspace {
        &mut ws.plant_ws
    }
}

/// The adaptive integrator of a run.
enum Adaptive {
    Dopri5(Dopri5),
    Bdf(Bdf),
    Radau(Radau),
}

impl Adaptive {
    /// The integrator's counters since it was created.
    fn stats(&self) -> OdeStats {
        match self {
            Adaptive::Dopri5(o) => o.stats,
            Adaptive::Bdf(o) => o.stats,
            Adaptive::Radau(o) => o.stats,
        }
    }

    /// Whether the right-hand side's last evaluation before a step is reported is the step's end point.
    fn last_evaluation_is_the_end(&self) -> bool {
        matches!(self, Adaptive::Dopri5(_) | Adaptive::Radau(_))
    }
}

/// The right-hand side handed to the integrators.
struct Rhs<'s, L, W, const N: usize> {
    sys: &'s L,
    ws: W,
    held: Option<VecN<N>>,
    /// The torque of the last evaluation: for Dormand-Prince, the last stage of an accepted step is its end point
    /// (FSAL), so the step callback reads the step's end torque here at no cost.
    last_tau: &'s std::cell::Cell<VecN<N>>,
}

impl<const N: usize, L: LoopSystem<N>> OdeSystem<L::X> for Rhs<'_, L, L::Ws, N> {
    #[inline]
    fn derivative(&mut self, t: f64, x: &L::X) -> L::X {
        let (dx, tau) = self.sys.derivative(&mut self.ws, t, x, self.held.as_ref());
        self.last_tau.set(tau);
        dx
    }
}

/// Peak torque and time at the limit over every applied torque of a run.
struct TorqueStats<const N: usize> {
    peak: VecN<N>,
    saturated: VecN<N>,
    limit: Option<VecN<N>>,
}

impl<const N: usize> TorqueStats<N> {
    fn at_limit(&self, tau: &VecN<N>, j: usize) -> bool {
        self.limit
            .is_some_and(|l| tau[j].abs() >= l[j] * (1.0 - 1e-12))
    }

    /// A torque applied at one instant (peak only).
    #[inline]
    fn see(&mut self, tau: &VecN<N>) {
        for j in 0..N {
            self.peak[j] = self.peak[j].max(tau[j].abs());
        }
    }

    /// A torque held over `dt` (sampled control).
    fn held(&mut self, tau: &VecN<N>, dt: f64) {
        self.see(tau);
        for j in 0..N {
            if self.at_limit(tau, j) {
                self.saturated[j] += dt;
            }
        }
    }

    /// A continuous-control step `[ta, tb]` with end torques `tau_a`, `tau_b`; `torque_at(t)` evaluates the torque
    /// on the step's dense output, used to locate a limit crossing inside the step by bisection.
    fn step(
        &mut self,
        ta: f64,
        tb: f64,
        tau_a: &VecN<N>,
        tau_b: &VecN<N>,
        mut torque_at: impl FnMut(f64) -> VecN<N>,
    ) {
        self.see(tau_b);
        if self.limit.is_none() {
            return;
        }
        for j in 0..N {
            let (sa, sb) = (self.at_limit(tau_a, j), self.at_limit(tau_b, j));
            let inside = match (sa, sb) {
                (true, true) => tb - ta,
                (false, false) => 0.0,
                _ => {
                    // Bisect for the crossing: [lo, hi] keeps the status of ta at lo and of tb at hi.
                    let (mut lo, mut hi) = (ta, tb);
                    for _ in 0..40 {
                        let mid = 0.5 * (lo + hi);
                        if self.at_limit(&torque_at(mid), j) == sa {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                        if hi - lo <= 1e-12 * (1.0 + tb.abs()) {
                            break;
                        }
                    }
                    let cross = 0.5 * (lo + hi);
                    if sa {
                        cross - ta
                    } else {
                        tb - cross
                    }
                }
            };
            self.saturated[j] += inside;
        }
    }
}

struct Recorder<'b, 'c, const N: usize, L: LoopSystem<N>> {
    sys: &'b L,
    cfg: &'b SimConfig,
    ws: L::Ws,
    out: &'c mut Trajectory,
    next: usize,
    count: usize,
    /// The reference and `FK(q_d)` on the record grid from an earlier run with the same reference and plant (a
    /// sweep reuses it).
    grid: Option<&'b ReferenceGrid<N>>,
    /// Progress and stop requests of a watched run.
    watch: Option<&'b Watch>,
    /// Looks at the watch so far (the clock is read every [`crate::watch::CLOCK_EVERY`]).
    looks: u32,
}

impl<const N: usize, L: LoopSystem<N>> Recorder<'_, '_, N, L> {
    fn next_time(&self) -> Option<f64> {
        (self.next < self.count).then(|| self.cfg.record_time(self.next))
    }

    /// Records every grid time `<= t_limit` (or `< t_limit` when not inclusive) from the state function.
    fn record_until(
        &mut self,
        t_limit: f64,
        inclusive: bool,
        held: Option<VecN<N>>,
        state_at: impl Fn(f64) -> L::X,
    ) -> Result<(), SimError> {
        if let Some(w) = self.watch {
            self.looks = self.looks.wrapping_add(1);
            if let Some(reason) = w.look(
                t_limit,
                self.looks.is_multiple_of(crate::watch::CLOCK_EVERY),
            ) {
                return Err(SimError::Stopped { t: t_limit, reason });
            }
        }
        let eps = 1e-9 * self.cfg.record_dt;
        while let Some(t) = self.next_time() {
            let due = if inclusive {
                t <= t_limit + eps
            } else {
                t < t_limit - eps
            };
            if !due {
                break;
            }
            let x = state_at(t);
            self.push(t, &x, held)?;
            self.next += 1;
        }
        Ok(())
    }

    fn push(&mut self, t: f64, x: &L::X, held: Option<VecN<N>>) -> Result<(), SimError> {
        let cached = self.grid.and_then(|g| g.get(self.next, t));
        let r: RefSample<N> = match cached {
            Some((r, _)) => {
                self.sys.prime_reference(&mut self.ws, t, r);
                *r
            }
            None => self.sys.reference_sample(&mut self.ws, t),
        };
        let tau = match held {
            Some(u) => u,
            None => self.sys.continuous_torque(&mut self.ws, t, x),
        };
        let x = L::arm(x);
        let plant = self.sys.plant();
        let pws = L::plant_workspace(&mut self.ws);
        let mass = plant.mass_matrix(pws, &x.q);
        let lyap = thesis_v(
            self.sys.kp(),
            &mass,
            &(x.q - r.q),
            &(x.v - r.v),
            self.cfg.lyapunov_alpha,
        );
        if !(x.is_finite() && tau.iter().all(|u| u.is_finite()) && lyap.is_finite()) {
            return Err(SimError::Diverged {
                t,
                state: x.to_vec(),
                reason: "the state, the torque or the reference is not finite".into(),
            });
        }
        let tip = plant.tip_position(pws, &x.q);
        let tip_ref = match cached {
            Some((_, p)) => nalgebra::Vector3::new(p[0], p[1], p[2]),
            None => plant.tip_position(pws, &r.q),
        };
        let o = &mut *self.out;
        o.t.push(t);
        o.q.extend_from_slice(x.q.as_slice());
        o.q_ref.extend_from_slice(r.q.as_slice());
        o.v.extend_from_slice(x.v.as_slice());
        o.v_ref.extend_from_slice(r.v.as_slice());
        o.tau.extend_from_slice(tau.as_slice());
        o.tip.push([tip[0], tip[1], tip[2]]);
        o.tip_ref.push([tip_ref[0], tip_ref[1], tip_ref[2]]);
        o.lyapunov.push(lyap);
        Ok(())
    }
}

fn check_state<const N: usize, X: OdeState>(
    t: f64,
    x: &X,
    arm: impl Fn(&X) -> ArmState<N>,
    limit: f64,
) -> Result<(), SimError> {
    if !x.is_finite() {
        return Err(SimError::Diverged {
            t,
            state: arm(x).to_vec(),
            reason: "the state is not finite".into(),
        });
    }
    if x.max_abs() > limit {
        return Err(SimError::Diverged {
            t,
            state: arm(x).to_vec(),
            reason: format!("|state| exceeds the blow-up limit {limit:e}"),
        });
    }
    Ok(())
}

/// Simulates `sys` from `x0` at `t = 0` over `[0, cfg.t_end]`, recording into `out` (reset first; its allocation is
/// reused, so repeated runs do not allocate once it is large enough).
///
/// # Errors
/// [`SimError::InvalidConfig`] for bad settings, [`SimError::Reference`] when the reference is not defined on the
/// horizon (checked before the run starts), [`SimError::Diverged`] naming the time and state of a blow-up, and
/// [`SimError::Ode`] when the adaptive integrator fails.
pub fn simulate<const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized>(
    sys: &ClosedLoop<'_, N, D, R>,
    x0: ArmState<N>,
    cfg: &SimConfig,
    out: &mut Trajectory,
) -> Result<SimStats, SimError> {
    run_loop(sys, x0, cfg, out, None, RunOptions::default())
}

/// After an adaptive integrator returned: where `auto` switches methods ([`AutoChoice`]), replacing `ode` and
/// adding the counters of the one it leaves to `done`; `None` when the integrator finished its segment. The new
/// integrator's pace check looks at the run up to `run_end` (s).
fn auto_switch(
    ode: &mut Adaptive,
    integrator: Integrator,
    choice: Option<&mut AutoChoice>,
    done: &mut OdeStats,
    run_end: f64,
) -> Option<f64> {
    let (Integrator::Auto { rtol, atol, h_max }, Some(choice)) = (integrator, choice) else {
        return None;
    };
    let retired = ode.stats();
    let t = match ode {
        Adaptive::Dopri5(o) => {
            let stiff = o.stiff_at.take()?;
            choice.to_radau = Some(stiff);
            *ode = Adaptive::Radau(Radau::new(AdaptiveOptions {
                rtol: rtol * AUTO_RADAU_TOLERANCE,
                atol: atol * AUTO_RADAU_TOLERANCE,
                h_max,
                give_up: Some((AUTO_TRIAL_STEPS, AUTO_STEP_GAIN * stiff.h)),
                run_end: Some(run_end),
                ..AdaptiveOptions::default()
            }));
            stiff.t
        }
        Adaptive::Bdf(_) => return None,
        Adaptive::Radau(o) => {
            let (t, mean) = o.gave_up_at.take()?;
            choice.back = Some((t, mean));
            *ode = Adaptive::Dopri5(Dopri5::new(AdaptiveOptions {
                rtol,
                atol,
                h_max,
                run_end: Some(run_end),
                ..AdaptiveOptions::default()
            }));
            t
        }
    };
    *done = *done + retired;
    Some(t)
}

/// The adaptive integrator a run starts with (`None` for RK4), its step budget and pace check over the whole
/// horizon; under `auto` also the record of the choice (`auto`).
fn new_adaptive(cfg: &SimConfig, sampled: bool, auto: &mut Option<AutoChoice>) -> Option<Adaptive> {
    let (Integrator::Dopri5 { rtol, atol, h_max }
    | Integrator::Auto { rtol, atol, h_max }
    | Integrator::Bdf { rtol, atol, h_max }
    | Integrator::Radau { rtol, atol, h_max }) = cfg.integrator
    else {
        return None;
    };
    let opts = AdaptiveOptions {
        rtol,
        atol,
        h_max,
        run_end: Some(cfg.t_end),
        ..AdaptiveOptions::default()
    };
    Some(match cfg.integrator {
        Integrator::Bdf { .. } => Adaptive::Bdf(Bdf::new(opts)),
        Integrator::Radau { .. } => Adaptive::Radau(Radau::new(opts)),
        _ => {
            let is_auto = matches!(cfg.integrator, Integrator::Auto { .. });
            if is_auto {
                *auto = Some(AutoChoice {
                    sampled,
                    ..AutoChoice::default()
                });
            }
            Adaptive::Dopri5(Dopri5::new(AdaptiveOptions {
                // `auto` watches for stiffness under continuous control only.
                stiffness_exit: (is_auto && !sampled).then_some(AUTO_H_RHO),
                ..opts
            }))
        }
    })
}

/// How one run uses the machine, apart from what it simulates.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions<'w> {
    /// Progress and stop requests from another thread (see [`crate::watch`]).
    pub watch: Option<&'w Watch>,
    /// Record on the process's helper thread while the integrator goes on ([`crate::helper`]): for a run under
    /// continuous control with an adaptive integrator, alone on a machine with a free core. The trajectory, the
    /// statistics and any error are those of the sequential run, to the bit; a run that finds the helper busy
    /// runs sequentially. Off in sweeps, whose runs already keep every core busy.
    pub parallel_recording: bool,
}

/// Steps the integrator may run ahead of the recorder on the helper thread (about a fifth of the thesis run,
/// enough to cover the helper's wake-up when it was asleep).
const PIPELINE_SLOTS: usize = 128;

/// The numbers of one step handed to the recorder: start, size, whether the end torque is known, that torque, and
/// the interpolant's five coefficient states of `dim` components each.
fn step_words<const N: usize>(dim: usize) -> usize {
    3 + N + 5 * dim
}

/// Writes `step` and its end torque as [`step_words`] numbers.
fn write_step<const N: usize, S: OdeState>(
    msg: &mut [f64],
    step: &DenseStep<S>,
    tau_end: Option<VecN<N>>,
) {
    msg[0] = step.t;
    msg[1] = step.h;
    msg[2] = if tau_end.is_some() { 1.0 } else { 0.0 };
    if let Some(tau) = tau_end {
        msg[3..3 + N].copy_from_slice(tau.as_slice());
    }
    let coefficients = step.coefficients();
    let dim = coefficients[0].dim();
    for (k, r) in coefficients.iter().enumerate() {
        for (i, w) in msg[3 + N + k * dim..3 + N + (k + 1) * dim]
            .iter_mut()
            .enumerate()
        {
            *w = r.get(i);
        }
    }
}

/// The step written by [`write_step`]; `template` gives the state type its shape (every component is set).
fn read_step<const N: usize, S: OdeState>(
    msg: &[f64],
    template: S,
) -> (DenseStep<S>, Option<VecN<N>>) {
    let dim = template.dim();
    let tau_end = (msg[2] != 0.0).then(|| VecN::<N>::from_column_slice(&msg[3..3 + N]));
    let coefficients = std::array::from_fn(|k| {
        let mut r = template;
        for (i, w) in msg[3 + N + k * dim..3 + N + (k + 1) * dim]
            .iter()
            .enumerate()
        {
            r.set(i, *w);
        }
        r
    });
    (DenseStep::from_parts(msg[0], msg[1], coefficients), tau_end)
}

/// What follows an accepted step under continuous control or within a sample period: the torque statistics over
/// the step and the samples it covers. The recorder's part of a step, on whichever thread records.
struct AfterStep<'s, const N: usize, L> {
    sys: &'s L,
    held: Option<VecN<N>>,
    /// The last step's end and its torque.
    step_start: (f64, VecN<N>),
}

impl<const N: usize, L: LoopSystem<N>> AfterStep<'_, N, L> {
    /// Takes `step` (ending at the torque `tau_end` when the integrator knows it).
    fn take(
        &mut self,
        rec: &mut Recorder<'_, '_, N, L>,
        torques: &mut TorqueStats<N>,
        step: &DenseStep<L::X>,
        tau_end: Option<VecN<N>>,
    ) -> Result<(), SimError> {
        let t_end = step.t_end();
        if self.held.is_none() {
            let (sys, ws) = (self.sys, &mut rec.ws);
            let tau_end =
                tau_end.unwrap_or_else(|| sys.continuous_torque(ws, t_end, &step.eval(t_end)));
            let (ta, tau_a) = self.step_start;
            torques.step(ta, t_end, &tau_a, &tau_end, |t| {
                sys.continuous_torque(ws, t, &step.eval(t))
            });
            self.step_start = (t_end, tau_end);
        }
        rec.record_until(t_end, false, self.held, |t| step.eval(t))
    }
}

/// One segment's adaptive integration, with `auto`'s switches between the methods.
struct Segment<'a> {
    ode: &'a mut Adaptive,
    integrator: Integrator,
    auto: Option<&'a mut AutoChoice>,
    done: &'a mut OdeStats,
    run_end: f64,
    /// Whether the right-hand side's last torque is the step's end torque (see `run_loop`).
    fsal: &'a std::cell::Cell<bool>,
}

impl Segment<'_> {
    /// Integrates `x` from `t0` to `t1`, calling `on_step` after every accepted step.
    fn integrate<S: OdeState, F: OdeSystem<S>>(
        &mut self,
        rhs: &mut F,
        t0: f64,
        mut x: S,
        t1: f64,
        mut on_step: impl FnMut(&DenseStep<S>) -> Result<(), SimError>,
    ) -> Result<S, SimError> {
        let mut t_from = t0;
        loop {
            x = match &mut *self.ode {
                Adaptive::Dopri5(o) => o.integrate(rhs, t_from, x, t1, &mut on_step)?,
                Adaptive::Bdf(o) => o.integrate(rhs, t_from, x, t1, &mut on_step)?,
                Adaptive::Radau(o) => o.integrate(rhs, t_from, x, t1, &mut on_step)?,
            };
            match auto_switch(
                &mut *self.ode,
                self.integrator,
                self.auto.as_deref_mut(),
                self.done,
                self.run_end,
            ) {
                Some(t) => t_from = t,
                None => return Ok(x),
            }
            self.fsal.set(self.ode.last_evaluation_is_the_end());
        }
    }
}

/// The integration engine shared by every loop: segments between sample instants, Dormand-Prince with dense
/// output or RK4 landing on the record grid, divergence checks, recording. `grid`, when given, is the reference and
/// `FK(q_d)` on the record grid from an earlier run with the same reference and plant, read instead of recomputed
/// (by the recorder, and by the controller at sample instants on the grid). `watch`, when given, sees the progress
/// after every step and can stop the run.
pub(crate) fn run_loop<const N: usize, L: LoopSystem<N>>(
    sys: &L,
    x0: L::X,
    cfg: &SimConfig,
    out: &mut Trajectory,
    grid: Option<&ReferenceGrid<N>>,
    run: RunOptions<'_>,
) -> Result<SimStats, SimError> {
    let watch = run.watch;
    cfg.validate()?;
    sys.reference().validate(0.0, cfg.t_end)?;
    check_state(0.0, &x0, L::arm, cfg.blowup_limit)?;
    let count = cfg.record_count();
    out.reset(N, count);
    let last_tau = std::cell::Cell::new(VecN::<N>::zeros());
    let mut rhs = Rhs {
        sys,
        ws: sys.workspace(),
        held: None,
        last_tau: &last_tau,
    };
    let mut torques = TorqueStats {
        peak: VecN::<N>::zeros(),
        saturated: VecN::<N>::zeros(),
        limit: sys.torque_limit(),
    };
    let mut sampled_state = sys.sampled_state(&x0);
    let mut rec = Recorder {
        sys,
        cfg,
        ws: sys.workspace(),
        out,
        next: 0,
        count,
        grid,
        watch,
        looks: 0,
    };
    let mut stats = SimStats::default();
    let sampled = matches!(cfg.timing, ControlTiming::Sampled { .. });
    let mut adaptive = new_adaptive(cfg, sampled, &mut stats.auto);
    let period = match cfg.timing {
        ControlTiming::Continuous => cfg.t_end,
        ControlTiming::Sampled { period } => period,
    };
    let segments = (cfg.t_end / period - 1e-9).ceil().max(1.0) as usize;
    let mut x = x0;
    // Counters of integrators `auto` has switched away from.
    let mut done = OdeStats::default();
    for k in 0..segments {
        let t0 = k as f64 * period;
        let t1 = if k + 1 == segments {
            cfg.t_end
        } else {
            (k + 1) as f64 * period
        };
        rhs.held = if sampled {
            stats.control_updates += 1;
            // A sample instant on the record grid (control at the record rate) has its reference there.
            if let Some((r, _)) = rec.grid.and_then(|g| g.get(k, t0)) {
                sys.prime_reference(&mut rhs.ws, t0, r);
            }
            let u = sys.control_update(&mut rhs.ws, &mut sampled_state, k, t0, &x);
            torques.held(&u, t1 - t0);
            Some(u)
        } else {
            None
        };
        let held = rhs.held;
        let x_start = x;
        rec.record_until(t0, true, held, |_| x_start)?;
        match (&mut adaptive, cfg.integrator) {
            (Some(ode), _) => {
                let limit = cfg.blowup_limit;
                // Dormand-Prince's last stage is the step's end point (FSAL), and Radau evaluates the end point before
                // it reports the step, so the right-hand side's last torque is the end torque; the NDF method's last
                // evaluation is a Newton iterate, not the end point.
                let fsal = std::cell::Cell::new(ode.last_evaluation_is_the_end());
                let tau0 = held.unwrap_or_else(|| sys.continuous_torque(&mut rec.ws, t0, &x));
                torques.see(&tau0);
                let mut after = AfterStep {
                    sys,
                    held,
                    step_start: (t0, tau0),
                };
                let mut segment = Segment {
                    ode,
                    integrator: cfg.integrator,
                    auto: stats.auto.as_mut(),
                    done: &mut done,
                    run_end: cfg.t_end,
                    fsal: &fsal,
                };
                // What the integrating side does with an accepted step on either path: the divergence check at its
                // end, and the end torque when the right-hand side's last evaluation gave it.
                let accepted = |step: &DenseStep<L::X>| {
                    let t_end = step.t_end();
                    check_state(t_end, &step.eval(t_end), L::arm, limit)?;
                    Ok::<_, SimError>(fsal.get().then(|| last_tau.get()))
                };
                let helper = if held.is_none() && run.parallel_recording {
                    crate::helper::lease()
                } else {
                    None
                };
                x = match helper {
                    None => segment.integrate(&mut rhs, t0, x, t1, |step| {
                        let tau_end = accepted(step)?;
                        after.take(&mut rec, &mut torques, step, tau_end)
                    })?,
                    Some(lease) => {
                        stats.parallel_recording = true;
                        let dim = x.dim();
                        let ring = crate::helper::Ring::new(step_words::<N>(dim), PIPELINE_SLOTS);
                        let (tx, mut rx) = ring.ends();
                        let (rec_side, torques_side) = (&mut rec, &mut torques);
                        let (integrated, recorded) = lease.pair(
                            || {
                                // Owned here, so that the recorder learns when no more steps come (and also when
                                // this side unwinds).
                                let mut tx = tx;
                                let mut msg = vec![0.0; step_words::<N>(dim)];
                                segment.integrate(&mut rhs, t0, x, t1, |step| {
                                    write_step(&mut msg, step, accepted(step)?);
                                    if tx.push(&msg) {
                                        Ok(())
                                    } else {
                                        // The recorder has stopped, with the error that ends the run.
                                        Err(SimError::Stopped {
                                            t: step.t_end(),
                                            reason: crate::watch::StopReason::Requested,
                                        })
                                    }
                                })
                            },
                            move || {
                                let mut msg = vec![0.0; step_words::<N>(dim)];
                                while rx.pop(&mut msg) {
                                    let (step, tau_end) = read_step::<N, L::X>(&msg, x_start);
                                    after.take(rec_side, torques_side, &step, tau_end)?;
                                }
                                Ok::<(), SimError>(())
                            },
                        );
                        // In the sequential order the recorder's error comes first: the integrator would not have
                        // gone on past the step whose samples failed.
                        recorded?;
                        integrated?
                    }
                };
            }
            (None, Integrator::Rk4 { dt }) => {
                let mut t = t0;
                while t < t1 {
                    // The next stop: a record instant inside the segment, or its end.
                    let stop = rec
                        .next_time()
                        .filter(|&tr| tr > t + 1e-12 && tr < t1 - 1e-12)
                        .unwrap_or(t1);
                    let steps = ((stop - t) / dt - 1e-9).ceil().max(1.0) as usize;
                    let h = (stop - t) / steps as f64;
                    for i in 0..steps {
                        let ti = t + i as f64 * h;
                        let x_prev = x;
                        x = rk4_step(&mut rhs, ti, &x, h);
                        check_state(ti + h, &x, L::arm, cfg.blowup_limit)?;
                        if held.is_none() {
                            // The end points of the step; crossings located on the straight line between its states.
                            let ws = &mut rec.ws;
                            let tau_a = sys.continuous_torque(ws, ti, &x_prev);
                            let tau_b = sys.continuous_torque(ws, ti + h, &x);
                            let (xa, xb) = (x_prev, x);
                            torques.see(&tau_a);
                            torques.step(ti, ti + h, &tau_a, &tau_b, |tm| {
                                let w = (tm - ti) / h;
                                sys.continuous_torque(ws, tm, &xa.scale(1.0 - w).add_scaled(w, &xb))
                            });
                        }
                    }
                    stats.ode.accepted += steps;
                    stats.ode.rhs_evals += 4 * steps;
                    t = stop;
                    if t < t1 {
                        let xs = x;
                        rec.record_until(t, true, held, |_| xs)?;
                    }
                }
            }
            (
                None,
                Integrator::Dopri5 { .. }
                | Integrator::Bdf { .. }
                | Integrator::Radau { .. }
                | Integrator::Auto { .. },
            ) => {
                unreachable!("an adaptive run always has its integrator")
            }
        }
    }
    // The final sample: a fresh control update at t_end for sampled control.
    let held_end = if sampled {
        Some(sys.control_update(&mut rhs.ws, &mut sampled_state, segments, cfg.t_end, &x))
    } else {
        None
    };
    let x_end = x;
    rec.record_until(cfg.t_end, true, held_end, |_| x_end)?;
    if let Some(ode) = &adaptive {
        stats.ode = done + ode.stats();
    }
    stats.samples = rec.out.len();
    if let Some(u) = held_end {
        torques.see(&u);
    }
    // The recorded samples are applied torques too (the record grid's sample at t = 0 included).
    for i in 0..rec.out.len() {
        torques.see(&VecN::<N>::from_column_slice(rec.out.tau_at(i)));
    }
    rec.out.tau_peak.copy_from_slice(torques.peak.as_slice());
    rec.out
        .time_saturated
        .copy_from_slice(torques.saturated.as_slice());
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ode::StiffExit;

    const AUTO: Integrator = Integrator::Auto {
        rtol: 1e-5,
        atol: 1e-7,
        h_max: 0.1,
    };

    /// `auto`'s two switches: Dormand-Prince that stopped as stiff hands over to Radau at tightened tolerances
    /// with the trial floor from the explicit step; Radau that gave up hands back to Dormand-Prince for good (no
    /// stiffness exit). The counters of each retired integrator are kept.
    #[test]
    fn auto_switches_to_radau_and_back() {
        let mut choice = AutoChoice::default();
        let mut done = OdeStats::default();
        let mut dp = Dopri5::new(AdaptiveOptions {
            stiffness_exit: Some(AUTO_H_RHO),
            ..AdaptiveOptions::default()
        });
        dp.stats.accepted = 7;
        let stiff = StiffExit {
            t: 0.25,
            rho: 1e4,
            h: 3.3e-4,
        };
        dp.stiff_at = Some(stiff);
        let mut ode = Adaptive::Dopri5(dp);
        assert_eq!(
            auto_switch(&mut ode, AUTO, Some(&mut choice), &mut done, 1.0),
            Some(0.25)
        );
        let Adaptive::Radau(radau) = &mut ode else {
            panic!("stiff: Radau next");
        };
        assert_eq!(radau.opts.rtol, 1e-5 * AUTO_RADAU_TOLERANCE);
        assert_eq!(radau.opts.atol, 1e-7 * AUTO_RADAU_TOLERANCE);
        assert_eq!(
            radau.opts.give_up,
            Some((AUTO_TRIAL_STEPS, AUTO_STEP_GAIN * 3.3e-4))
        );
        assert_eq!(
            (choice.to_radau, choice.final_method()),
            (Some(stiff), "radau")
        );
        assert_eq!(done.accepted, 7);
        radau.stats.accepted = 100;
        radau.gave_up_at = Some((0.3, 5e-4));
        assert_eq!(
            auto_switch(&mut ode, AUTO, Some(&mut choice), &mut done, 1.0),
            Some(0.3)
        );
        let Adaptive::Dopri5(dp) = &ode else {
            panic!("gave up: Dormand-Prince again");
        };
        assert_eq!(dp.options().stiffness_exit, None);
        assert_eq!(
            (choice.back, choice.final_method()),
            (Some((0.3, 5e-4)), "dopri5")
        );
        assert_eq!(done.accepted, 107);
        assert!(
            choice
                .describe()
                .contains("then dopri5 again from t = 0.3000 s"),
            "{}",
            choice.describe()
        );
        // A finished segment, or another integrator setting: no switch.
        assert_eq!(
            auto_switch(&mut ode, AUTO, Some(&mut choice), &mut done, 1.0),
            None
        );
        let mut ode = Adaptive::Dopri5(Dopri5::new(AdaptiveOptions::default()));
        assert_eq!(
            auto_switch(&mut ode, Integrator::DEFAULT, None, &mut done, 1.0),
            None
        );
    }
}
