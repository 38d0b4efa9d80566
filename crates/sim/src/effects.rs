//! Real-world effects on the closed loop: actuator saturation and rate limits, encoder quantization, sensor noise
//! and delay, velocity from a filtered derivative, two-rate control, extra plant friction and joint elasticity.
//!
//! All are off by default ([`Effects::default`]); a run with no effect goes through the plain loop of
//! [`crate::closed_loop`] unchanged. With effects the integrated state is [`ExtState`]:
//!
//! * link `q`, `q'`; for elastic joints also the motor position `theta` and velocity `theta'`
//!   (Spong's flexible-joint model `M(q) q'' + C q' + G + F = K (theta - q)`, `B theta'' + K (theta - q) = tau`);
//! * the state `z` of the dirty-derivative filter `v_hat = w_c (y - z)`, `z' = w_c (y - z)` under continuous control.
//!
//! A run with neither integrates the link state alone (`LeanState`), one with only one of them the link state and
//! that part (`ElasticState`, `FilterState`): the explicit methods give the same numbers, the implicit ones smaller
//! linear systems.
//!
//! Measurement effects act at the sample instants of sampled control (`simulation.control_rate_hz`), in this
//! order: position source (link or motor), quantization to `2 pi / counts` (rad; metres for prismatic joints),
//! Gaussian noise (seeded), a delay of whole samples, then the velocity estimate (measured, or the dirty
//! derivative discretised ramp-invariantly, exact when `y` is linear between samples:
//! `z_k = e^{-a} z_{k-1} + (1 - e^{-a}) y_{k-1} + (1 - (1 - e^{-a}) / a) (y_k - y_{k-1})`, `a = w_c T`,
//! `v_hat_k = w_c (y_k - z_k)`). The torque is then
//! computed by the law, its gravity term optionally held over `gravity_divider` samples (two-rate control), rate
//! limited (`|tau_k - tau_{k-1}| <= rate T`) and saturated (`|tau_j| <= limit_j`). Under continuous control only
//! saturation, extra friction, elasticity and the dirty derivative apply; the others are an error there.

use crate::closed_loop::{
    run_loop, ArmState, ClosedLoop, ControlTiming, LoopSystem, PlainWs, RunOptions, SimConfig,
    SimStats,
};
use crate::ode::OdeState;
use crate::trajectory::{ReferenceGrid, Trajectory};
use crate::SimError;
use armctl_control::{GravityTerm, RefSample, Reference};
use armctl_dynamics::{Dynamics, MatN, VecN};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// The longest measurement delay (samples).
pub const MAX_DELAY_SAMPLES: usize = 64;

/// Torque limits of the actuators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturation<const N: usize> {
    /// `|tau_j| <= limit_j` (N m); `f64::INFINITY` for none.
    pub torque_limit: VecN<N>,
    /// `|tau_j(t_k) - tau_j(t_{k-1})| <= rate_j T` (N m/s; sampled control only); `None` for none.
    pub rate_limit: Option<VecN<N>>,
}

/// How the controller gets the joint velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocitySource {
    /// Measured directly (with its own noise).
    Measured,
    /// Estimated from position by the first-order filtered derivative `w_c s / (s + w_c)`.
    DirtyDerivative {
        /// Filter bandwidth `w_c` (rad/s).
        cutoff_rad_s: f64,
    },
}

/// Sensor effects (sampled control only, except the velocity source).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors<const N: usize> {
    /// Encoder counts per revolution per joint (`None`: exact positions).
    pub counts_per_rev: Option<VecN<N>>,
    /// Standard deviation of the position noise per joint (rad).
    pub q_noise_std: VecN<N>,
    /// Standard deviation of the velocity noise per joint (rad/s; measured velocity only).
    pub v_noise_std: VecN<N>,
    /// Measurement delay (whole samples, at most [`MAX_DELAY_SAMPLES`]).
    pub delay_samples: usize,
    /// Measured or estimated velocity.
    pub velocity: VelocitySource,
}

impl<const N: usize> Default for Sensors<N> {
    fn default() -> Self {
        Self {
            counts_per_rev: None,
            q_noise_std: VecN::zeros(),
            v_noise_std: VecN::zeros(),
            delay_samples: 0,
            velocity: VelocitySource::Measured,
        }
    }
}

impl<const N: usize> Sensors<N> {
    fn any_sampled(&self) -> bool {
        self.counts_per_rev.is_some()
            || self.q_noise_std.iter().any(|&s| s > 0.0)
            || self.v_noise_std.iter().any(|&s| s > 0.0)
            || self.delay_samples > 0
    }
}

/// Friction added to the plant: `b v + (Fc + (Fs - Fc) exp(-(v / v_s)^2)) sgn(v)` per joint, with
/// `sgn(v) = tanh(v / eps)` (or the exact sign for `eps = 0`): viscous, Coulomb and a Stribeck stiction band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction<const N: usize> {
    /// Viscous coefficients `b` (N m s/rad).
    pub viscous: VecN<N>,
    /// Coulomb levels `Fc` (N m).
    pub coulomb: VecN<N>,
    /// Breakaway (static) levels `Fs >= Fc` (N m).
    pub stiction: VecN<N>,
    /// Stribeck velocity `v_s` (rad/s) of the stiction band.
    pub stribeck_velocity: f64,
    /// Smoothing velocity `eps` (rad/s); 0 selects the exact sign.
    pub smoothing: f64,
}

impl<const N: usize> Friction<N> {
    /// The friction torque at velocity `v`.
    #[inline]
    pub fn torque(&self, v: &VecN<N>) -> VecN<N> {
        VecN::from_fn(|j, _| {
            let s = armctl_dynamics::smooth_sign(v[j], self.smoothing);
            self.viscous[j] * v[j] + self.level(j, v[j]) * s
        })
    }

    /// The level `Fc + (Fs - Fc) exp(-(v / v_s)^2)` that multiplies `sgn(v)` for joint `j` at velocity `v`.
    #[inline]
    pub fn level(&self, j: usize, v: f64) -> f64 {
        let band = if self.stiction[j] != self.coulomb[j] {
            (self.stiction[j] - self.coulomb[j]) * (-(v / self.stribeck_velocity).powi(2)).exp()
        } else {
            0.0
        };
        self.coulomb[j] + band
    }

    /// Whether the sign is exact (`eps = 0`) and some joint has a positive level: what can stick
    /// ([`crate::stick`]).
    pub fn exact_sign(&self) -> bool {
        self.smoothing == 0.0 && (0..N).any(|j| self.coulomb[j] > 0.0 || self.stiction[j] > 0.0)
    }
}

/// What an elastic-joint controller measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feedback {
    /// Motor-side positions and velocities (`theta`, `theta'`).
    Motor,
    /// Link-side positions and velocities (`q`, `q'`).
    Link,
}

/// Joint elasticity (Spong's model; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elasticity<const N: usize> {
    /// Spring stiffness `K` per joint (N m/rad).
    pub stiffness: VecN<N>,
    /// Motor inertia `B` per joint, reflected through the gear (kg m^2).
    pub motor_inertia: VecN<N>,
    /// What the controller measures.
    pub feedback: Feedback,
}

/// Every effect of a run (all off by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects<const N: usize> {
    /// Actuator limits.
    pub saturation: Option<Saturation<N>>,
    /// Sensors.
    pub sensors: Sensors<N>,
    /// Two-rate control: the law's gravity term is refreshed every `gravity_divider` control samples.
    pub gravity_divider: Option<usize>,
    /// Extra plant friction.
    pub friction: Option<Friction<N>>,
    /// Joint elasticity.
    pub elasticity: Option<Elasticity<N>>,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Stream of the noise generator (a sweep's run index), so that runs of one seed differ.
    pub stream: u64,
}

impl<const N: usize> Default for Effects<N> {
    fn default() -> Self {
        Self {
            saturation: None,
            sensors: Sensors::default(),
            gravity_divider: None,
            friction: None,
            elasticity: None,
            seed: 0,
            stream: 0,
        }
    }
}

fn bad(key: &str, reason: impl Into<String>) -> SimError {
    SimError::InvalidConfig {
        key: key.into(),
        reason: reason.into(),
    }
}

fn check_vec<const N: usize>(
    key: &str,
    v: &VecN<N>,
    allow_zero: bool,
    allow_inf: bool,
) -> Result<(), SimError> {
    for j in 0..N {
        let x = v[j];
        let ok = (x > 0.0 || (allow_zero && x == 0.0))
            && (x.is_finite() || (allow_inf && x == f64::INFINITY));
        if !ok {
            return Err(bad(
                key,
                format!(
                    "entry for joint {} is {x}; must be {}",
                    j + 1,
                    if allow_zero { ">= 0" } else { "> 0" }
                ),
            ));
        }
    }
    Ok(())
}

impl<const N: usize> Effects<N> {
    /// No effect is on.
    pub fn is_none(&self) -> bool {
        *self
            == Self {
                seed: self.seed,
                stream: self.stream,
                ..Self::default()
            }
    }

    /// Whether the friction effect has exact-sign levels that can stick ([`Friction::exact_sign`]).
    pub fn exact_friction(&self) -> bool {
        self.friction.as_ref().is_some_and(Friction::exact_sign)
    }

    /// The effects that are on, one line each; `model_error` adds the line for an estimated controller model.
    pub fn describe(&self, model_error: bool) -> Vec<String> {
        let list = |v: &VecN<N>| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut out = Vec::new();
        if let Some(s) = &self.saturation {
            out.push(format!("torque limit [{}] N m", list(&s.torque_limit)));
            if let Some(r) = &s.rate_limit {
                out.push(format!("torque rate limit [{}] N m/s", list(r)));
            }
        }
        let se = &self.sensors;
        if let Some(c) = &se.counts_per_rev {
            out.push(format!("encoders [{}] counts/rev", list(c)));
        }
        if se.q_noise_std.iter().any(|&x| x > 0.0) {
            out.push(format!(
                "position noise std [{}] rad (seed {})",
                list(&se.q_noise_std),
                self.seed
            ));
        }
        if se.v_noise_std.iter().any(|&x| x > 0.0) {
            out.push(format!(
                "velocity noise std [{}] rad/s (seed {})",
                list(&se.v_noise_std),
                self.seed
            ));
        }
        if se.delay_samples > 0 {
            out.push(format!("measurement delay {} samples", se.delay_samples));
        }
        if let VelocitySource::DirtyDerivative { cutoff_rad_s } = se.velocity {
            out.push(format!(
                "velocity by dirty derivative, cutoff {:.4} Hz",
                cutoff_rad_s / std::f64::consts::TAU
            ));
        }
        if let Some(d) = self.gravity_divider {
            out.push(format!("two-rate control: gravity term every {d} samples"));
        }
        if let Some(f) = &self.friction {
            out.push(format!(
                "extra friction: viscous [{}], Coulomb [{}], breakaway [{}]",
                list(&f.viscous),
                list(&f.coulomb),
                list(&f.stiction)
            ));
        }
        if let Some(e) = &self.elasticity {
            out.push(format!(
                "elastic joints: K [{}] N m/rad, B [{}] kg m^2, {} feedback",
                list(&e.stiffness),
                list(&e.motor_inertia),
                match e.feedback {
                    Feedback::Motor => "motor",
                    Feedback::Link => "link",
                }
            ));
        }
        if model_error {
            out.push("controller model differs from the plant (effects.model_error)".into());
        }
        out
    }

    /// Checks the values and that the sampled-only effects have sampled control.
    ///
    /// # Errors
    /// [`SimError::InvalidConfig`] naming the key.
    pub fn validate(
        &self,
        timing: &ControlTiming,
        law: armctl_control::ControlLaw,
    ) -> Result<(), SimError> {
        let sampled = matches!(timing, ControlTiming::Sampled { .. });
        let need = |key: &str| {
            bad(
                key,
                "acts at the control samples: set `simulation.control_rate_hz` (sampled control)",
            )
        };
        if let Some(s) = &self.saturation {
            check_vec(
                "effects.saturation.torque_limit",
                &s.torque_limit,
                false,
                true,
            )?;
            if let Some(r) = &s.rate_limit {
                check_vec("effects.saturation.rate_limit", r, false, true)?;
                if !sampled {
                    return Err(need("effects.saturation.rate_limit"));
                }
            }
        }
        let se = &self.sensors;
        if let Some(c) = &se.counts_per_rev {
            check_vec("effects.sensors.counts_per_rev", c, false, false)?;
        }
        check_vec("effects.sensors.q_noise_std", &se.q_noise_std, true, false)?;
        check_vec("effects.sensors.v_noise_std", &se.v_noise_std, true, false)?;
        if se.delay_samples > MAX_DELAY_SAMPLES {
            return Err(bad(
                "effects.sensors.delay_samples",
                format!("at most {MAX_DELAY_SAMPLES}, got {}", se.delay_samples),
            ));
        }
        if se.any_sampled() && !sampled {
            let key = if se.counts_per_rev.is_some() {
                "effects.sensors.counts_per_rev"
            } else if se.delay_samples > 0 {
                "effects.sensors.delay_samples"
            } else {
                "effects.sensors (noise)"
            };
            return Err(need(key));
        }
        if let VelocitySource::DirtyDerivative { cutoff_rad_s } = se.velocity {
            if !(cutoff_rad_s > 0.0 && cutoff_rad_s.is_finite()) {
                return Err(bad(
                    "effects.sensors.derivative_cutoff_hz",
                    "must be positive",
                ));
            }
            if se.v_noise_std.iter().any(|&s| s > 0.0) {
                return Err(bad(
                    "effects.sensors.v_noise_std",
                    "the velocity is estimated from position (velocity = \"dirty-derivative\"); put the noise on q",
                ));
            }
        }
        if let Some(d) = self.gravity_divider {
            if !sampled {
                return Err(need("effects.gravity_rate_hz"));
            }
            if d == 0 {
                return Err(bad("effects.gravity_rate_hz", "must be positive"));
            }
            if law.gravity_term().is_none() {
                return Err(bad(
                    "effects.gravity_rate_hz",
                    format!("the law `{law}` has no gravity term to update at a second rate"),
                ));
            }
        }
        if let Some(f) = &self.friction {
            check_vec("effects.friction.viscous", &f.viscous, true, false)?;
            check_vec("effects.friction.coulomb", &f.coulomb, true, false)?;
            check_vec("effects.friction.stiction", &f.stiction, true, false)?;
            if let Some(j) = (0..N).find(|&j| f.stiction[j] < f.coulomb[j]) {
                return Err(bad(
                    "effects.friction.stiction",
                    format!(
                        "joint {}: the breakaway level must be at least the Coulomb level",
                        j + 1
                    ),
                ));
            }
            if !(f.stribeck_velocity > 0.0 && f.stribeck_velocity.is_finite()) {
                return Err(bad(
                    "effects.friction.stribeck_velocity",
                    "must be positive",
                ));
            }
            if !(f.smoothing >= 0.0 && f.smoothing.is_finite()) {
                return Err(bad("effects.friction.smoothing", "must be >= 0"));
            }
        }
        if let Some(e) = &self.elasticity {
            check_vec("effects.elasticity.stiffness", &e.stiffness, false, false)?;
            check_vec(
                "effects.elasticity.motor_inertia",
                &e.motor_inertia,
                false,
                false,
            )?;
        }
        Ok(())
    }
}

/// The integrated state with effects: link `q`, `q'`, the dirty-derivative filter `z`, motor `theta`, `theta'`.
/// Unused parts stay zero and add nothing to the error norm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtState<const N: usize> {
    /// Link positions (rad).
    pub q: VecN<N>,
    /// Link velocities (rad/s).
    pub v: VecN<N>,
    /// Filter state (rad).
    pub z: VecN<N>,
    /// Motor positions (rad).
    pub th: VecN<N>,
    /// Motor velocities (rad/s).
    pub om: VecN<N>,
}

/// `sum += (e_j / (atol + rtol max(|a_j|, |b_j|)))^2` over the joints, in joint order: one part's terms of the error
/// norm of [`ExtState`] and [`LeanState`].
#[inline(always)]
fn add_scaled_squares<const N: usize>(
    sum: &mut f64,
    e: &VecN<N>,
    (a, b): (&VecN<N>, &VecN<N>),
    (rtol, atol): (f64, f64),
) {
    for j in 0..N {
        let s = atol + rtol * a[j].abs().max(b[j].abs());
        *sum += (e[j] / s).powi(2);
    }
}

/// `OdeState` for a state made of `VecN<N>` parts: `add_scaled` and `scale` part by part, the error norm as the RMS
/// over the arm's `2 N` components with every part's scaled errors summed in the order `norm` lists them (the
/// order of [`ExtState`]'s parts, so that a state without some of them sums the same terms in the same order), the
/// components of `get` and `set` in the order `layout` lists the parts.
macro_rules! parts_state {
    ($name:ident, norm: [$($n:ident),+], layout: [$($l:ident),+]) => {
        impl<const N: usize> OdeState for $name<N> {
            #[inline]
            fn add_scaled(&self, h: f64, k: &Self) -> Self {
                Self { $($n: self.$n + k.$n * h),+ }
            }

            #[inline]
            fn scale(&self, s: f64) -> Self {
                Self { $($n: self.$n * s),+ }
            }

            #[inline]
            fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64 {
                let mut sum = 0.0;
                $(add_scaled_squares(&mut sum, &err.$n, (&y0.$n, &y1.$n), (rtol, atol));)+
                (sum / (2 * N) as f64).sqrt()
            }

            #[inline]
            fn is_finite(&self) -> bool {
                [$(&self.$n),+].iter().all(|x| x.iter().all(|c| c.is_finite()))
            }

            #[inline]
            fn max_abs(&self) -> f64 {
                [$(self.$n.amax()),+].into_iter().fold(0.0, f64::max)
            }

            #[inline]
            fn dim(&self) -> usize {
                [$(stringify!($l)),+].len() * N
            }

            #[inline]
            fn get(&self, i: usize) -> f64 {
                [$(&self.$l),+][i / N][i % N]
            }

            #[inline]
            fn set(&mut self, i: usize, x: f64) {
                let parts = [$(&mut self.$l),+];
                parts[i / N][i % N] = x;
            }
        }
    };
}

parts_state!(ExtState, norm: [q, v, z, th, om], layout: [q, v, z, th, om]);

/// The state a loop with effects integrates: [`ExtState`] when elastic joints and a continuous dirty derivative
/// both add their states, [`LeanState`] when no effect adds one, [`ElasticState`] or [`FilterState`] when only one
/// of them does.
pub(crate) trait EffectState<const N: usize>: OdeState {
    /// The state with every part (the parts this type lacks are zero).
    fn ext(&self) -> ExtState<N>;
    /// The state from every part (the parts this type lacks are dropped: zero wherever it is used).
    fn from_ext(x: ExtState<N>) -> Self;
}

impl<const N: usize> EffectState<N> for ExtState<N> {
    #[inline(always)]
    fn ext(&self) -> ExtState<N> {
        *self
    }

    #[inline(always)]
    fn from_ext(x: ExtState<N>) -> Self {
        x
    }
}

/// The link state `q`, `q'` alone, for runs whose effects add no state: no elastic joints and no continuous dirty
/// derivative (under sampled control its filter is discrete). [`ExtState`]'s extra parts are zero in every state
/// and derivative of such a run, so leaving them out changes nothing but the work: the integrators' arithmetic,
/// error norm and checks on `2 N` numbers instead of `5 N`, and the implicit methods' finite-difference Jacobian
/// over `2 N` columns. The error norm sums in [`ExtState`]'s order (every `q` term, then every `q'` term) and the
/// components come in its order, so a run with an explicit method (Dormand-Prince, RK4; `auto` under sampled
/// control) gives the same numbers bit for bit. The implicit methods solve `2 N`-wide systems instead of `5 N`-wide
/// ones with zero rows, and recognise the rows `q' = v` (as in the plain loop), so their runs move by rounding and
/// Newton's path, within their accuracy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LeanState<const N: usize>(ArmState<N>);

impl<const N: usize> EffectState<N> for LeanState<N> {
    #[inline(always)]
    fn ext(&self) -> ExtState<N> {
        ExtState {
            q: self.0.q,
            v: self.0.v,
            z: VecN::zeros(),
            th: VecN::zeros(),
            om: VecN::zeros(),
        }
    }

    #[inline(always)]
    fn from_ext(x: ExtState<N>) -> Self {
        Self(ArmState { q: x.q, v: x.v })
    }
}

impl<const N: usize> OdeState for LeanState<N> {
    #[inline]
    fn add_scaled(&self, h: f64, k: &Self) -> Self {
        Self(self.0.add_scaled(h, &k.0))
    }

    #[inline]
    fn scale(&self, s: f64) -> Self {
        Self(self.0.scale(s))
    }

    /// [`ExtState::error_norm`]'s sum without its zero terms: every `q` term, then every `q'` term.
    #[inline]
    fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64 {
        let mut sum = 0.0;
        add_scaled_squares(&mut sum, &err.0.q, (&y0.0.q, &y1.0.q), (rtol, atol));
        add_scaled_squares(&mut sum, &err.0.v, (&y0.0.v, &y1.0.v), (rtol, atol));
        (sum / (2 * N) as f64).sqrt()
    }

    #[inline]
    fn is_finite(&self) -> bool {
        self.0.is_finite()
    }

    #[inline]
    fn max_abs(&self) -> f64 {
        self.0.max_abs()
    }

    #[inline]
    fn dim(&self) -> usize {
        2 * N
    }

    /// `q`, then `q'`, as in [`ExtState`].
    #[inline]
    fn get(&self, i: usize) -> f64 {
        self.0.get(i)
    }

    #[inline]
    fn set(&mut self, i: usize, x: f64) {
        self.0.set(i, x)
    }
}

/// The link and motor states of elastic joints, for runs without a continuous dirty derivative: [`ExtState`]
/// without its filter part `z`, which is zero in every state and derivative of such a run. The error norm sums in
/// [`ExtState`]'s order without the zero terms (every `q`, `q'`, `theta`, then `theta'` term), so Dormand-Prince
/// and RK4 give the same steps bit for bit. The components come positions first, `(q, theta, q', theta')`: with
/// `q' = v` and `theta' = omega` the Jacobian's first half of rows is exactly `[0 | 1]`, and the implicit methods
/// solve systems of `2 N` instead of `5 N` unknowns ([`crate::implicit`]'s second-order reduction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ElasticState<const N: usize> {
    q: VecN<N>,
    v: VecN<N>,
    th: VecN<N>,
    om: VecN<N>,
}

impl<const N: usize> EffectState<N> for ElasticState<N> {
    #[inline(always)]
    fn ext(&self) -> ExtState<N> {
        ExtState {
            q: self.q,
            v: self.v,
            z: VecN::zeros(),
            th: self.th,
            om: self.om,
        }
    }

    #[inline(always)]
    fn from_ext(x: ExtState<N>) -> Self {
        Self {
            q: x.q,
            v: x.v,
            th: x.th,
            om: x.om,
        }
    }
}

parts_state!(ElasticState, norm: [q, v, th, om], layout: [q, th, v, om]);

/// The link state and the dirty-derivative filter `z`, for runs under continuous control with that filter and no
/// elastic joints: [`ExtState`] without its motor parts, which are zero in every state and derivative of such a run.
/// The error norm and the components come in [`ExtState`]'s order without the zero parts (`q`, `q'`, `z`), so
/// Dormand-Prince gives the same steps bit for bit; the implicit methods solve `3 N`-wide systems instead of
/// `5 N`-wide ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FilterState<const N: usize> {
    q: VecN<N>,
    v: VecN<N>,
    z: VecN<N>,
}

impl<const N: usize> EffectState<N> for FilterState<N> {
    #[inline(always)]
    fn ext(&self) -> ExtState<N> {
        ExtState {
            q: self.q,
            v: self.v,
            z: self.z,
            th: VecN::zeros(),
            om: VecN::zeros(),
        }
    }

    #[inline(always)]
    fn from_ext(x: ExtState<N>) -> Self {
        Self {
            q: x.q,
            v: x.v,
            z: x.z,
        }
    }
}

parts_state!(FilterState, norm: [q, v, z], layout: [q, v, z]);

/// The loop with effects, integrating the state `X`.
struct EffectLoop<'s, 'a, const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized, X> {
    base: &'s ClosedLoop<'a, N, D, R>,
    fx: &'s Effects<N>,
    /// Sample period (s), for sampled control.
    period: f64,
    /// `e^{-w_c T}` of the discrete dirty derivative.
    filter_decay: f64,
    /// `1 - (1 - e^{-w_c T}) / (w_c T)`: the weight of the input's ramp over one sample.
    filter_ramp: f64,
    /// The friction effect has exact-sign levels that can stick ([`Friction::exact_sign`]).
    exact_friction: bool,
    /// The integrated state type ([`ExtState`], [`LeanState`], [`ElasticState`] or [`FilterState`]).
    state: std::marker::PhantomData<X>,
}

/// What is carried between samples.
struct Sampled<const N: usize> {
    rng: ChaCha8Rng,
    /// Ring buffer of measurements `(y, y')`.
    delay: [(VecN<N>, VecN<N>); MAX_DELAY_SAMPLES + 1],
    z: VecN<N>,
    y_prev: VecN<N>,
    g_held: VecN<N>,
    prev_tau: Option<VecN<N>>,
}

/// `x.round()` (to the nearest integer, ties away from zero), without the C library call the baseline x86-64
/// target makes for it: `|x| < 2^52` truncates through `i64` (exact there) and corrects by the remainder, which is
/// exact too; the sign of a zero result is `x`'s, as `round` gives it. Larger or non-finite `x` are returned as they
/// are (already integers, infinite or NaN), as `round` returns them.
#[inline]
fn round_half_away(x: f64) -> f64 {
    const NO_FRACTION: f64 = 4_503_599_627_370_496.0; // 2^52
    if !(x.abs() < NO_FRACTION) {
        return x;
    }
    let t = x as i64 as f64;
    let d = x - t;
    let r = if d >= 0.5 {
        t + 1.0
    } else if d <= -0.5 {
        t - 1.0
    } else {
        t
    };
    r.copysign(x)
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(rand_distr::StandardNormal)
}

impl<'s, 'a, const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized, X: EffectState<N>>
    EffectLoop<'s, 'a, N, D, R, X>
{
    /// The loop of `base` with the effects `fx` under `timing`: the sample period and the discrete filter's
    /// constants derived once.
    fn new(base: &'s ClosedLoop<'a, N, D, R>, fx: &'s Effects<N>, timing: &ControlTiming) -> Self {
        let period = match *timing {
            ControlTiming::Sampled { period } => period,
            ControlTiming::Continuous => 0.0,
        };
        let filter_decay = match fx.sensors.velocity {
            VelocitySource::DirtyDerivative { cutoff_rad_s } => (-cutoff_rad_s * period).exp(),
            VelocitySource::Measured => 0.0,
        };
        let filter_ramp = match fx.sensors.velocity {
            VelocitySource::DirtyDerivative { cutoff_rad_s } if period > 0.0 => {
                let a = cutoff_rad_s * period;
                1.0 - (1.0 - filter_decay) / a
            }
            _ => 0.0,
        };
        Self {
            base,
            fx,
            period,
            filter_decay,
            filter_ramp,
            exact_friction: fx.exact_friction(),
            state: std::marker::PhantomData,
        }
    }

    /// The measured position and velocity sources (link, or motor for motor-side feedback).
    #[inline]
    fn sources(&self, x: &ExtState<N>) -> (VecN<N>, VecN<N>) {
        match &self.fx.elasticity {
            Some(e) if e.feedback == Feedback::Motor => (x.th, x.om),
            _ => (x.q, x.v),
        }
    }

    #[inline]
    fn saturate(&self, tau: VecN<N>) -> VecN<N> {
        match &self.fx.saturation {
            Some(s) => VecN::from_fn(|j, _| tau[j].clamp(-s.torque_limit[j], s.torque_limit[j])),
            None => tau,
        }
    }

    fn initial(&self, x0: &ArmState<N>) -> X {
        let mut x = ExtState {
            q: x0.q,
            v: x0.v,
            z: VecN::zeros(),
            th: VecN::zeros(),
            om: VecN::zeros(),
        };
        if let Some(e) = &self.fx.elasticity {
            // The springs start loaded against gravity: theta = q + K^-1 G(q).
            let mut ws = self.base.plant.workspace();
            let g = self.base.plant.gravity(&mut ws, &x0.q);
            x.th = x0.q + g.component_div(&e.stiffness);
            x.om = x0.v;
        }
        if let VelocitySource::DirtyDerivative { cutoff_rad_s } = self.fx.sensors.velocity {
            // The estimate starts at the true velocity: z = y - y' / w_c.
            let (y, yv) = self.sources(&x);
            x.z = y - yv / cutoff_rad_s;
        }
        X::from_ext(x)
    }
}

impl<const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized, X: EffectState<N>> LoopSystem<N>
    for EffectLoop<'_, '_, N, D, R, X>
{
    type Plant = D;
    type Ref = R;
    type X = X;
    type Ws = PlainWs<N, D::Workspace>;
    type Sampled = Sampled<N>;

    fn plant(&self) -> &D {
        self.base.plant
    }

    fn reference(&self) -> &R {
        self.base.reference
    }

    fn kp(&self) -> &MatN<N> {
        &self.base.controller.gains.kp
    }

    fn workspace(&self) -> Self::Ws {
        self.base.plain_workspace()
    }

    fn sampled_state(&self, x0: &X) -> Sampled<N> {
        let (y, yv) = self.sources(&x0.ext());
        let mut rng = ChaCha8Rng::seed_from_u64(self.fx.seed);
        rng.set_stream(self.fx.stream);
        let z = match self.fx.sensors.velocity {
            VelocitySource::DirtyDerivative { cutoff_rad_s } => y - yv / cutoff_rad_s,
            VelocitySource::Measured => VecN::zeros(),
        };
        Sampled {
            rng,
            delay: [(y, yv); MAX_DELAY_SAMPLES + 1],
            z,
            y_prev: y,
            g_held: VecN::zeros(),
            prev_tau: None,
        }
    }

    fn torque_limit(&self) -> Option<VecN<N>> {
        self.fx.saturation.map(|s| s.torque_limit)
    }

    #[inline]
    fn derivative(&self, ws: &mut Self::Ws, t: f64, x: &X, held: Option<&VecN<N>>) -> (X, VecN<N>) {
        let tau = match held {
            Some(u) => *u,
            None => self.continuous_torque(ws, t, x),
        };
        let x = &x.ext();
        let mut dx = ExtState {
            q: x.v,
            v: VecN::zeros(),
            z: VecN::zeros(),
            th: VecN::zeros(),
            om: VecN::zeros(),
        };
        let mut link = match &self.fx.elasticity {
            Some(e) => {
                let spring = e.stiffness.component_mul(&(x.th - x.q));
                dx.th = x.om;
                dx.om = (tau - spring).component_div(&e.motor_inertia);
                spring
            }
            None => tau,
        };
        if let Some(f) = &self.fx.friction {
            link -= f.torque(&x.v);
        }
        dx.v = self
            .base
            .plant
            .forward_dynamics(Self::plant_workspace(ws), &x.q, &x.v, &link);
        let stick = self.base.stick();
        if stick.can_stick(self.exact_friction) {
            let mut levels = stick.plant_levels;
            if let Some(f) = self.fx.friction.as_ref().filter(|_| self.exact_friction) {
                for j in 0..N {
                    levels[j] += f.level(j, x.v[j]);
                }
            }
            let plant = self.base.plant;
            dx.v = stick.correct(plant, Self::plant_workspace(ws), &x.q, &x.v, dx.v, &levels);
        }
        if held.is_none() {
            if let VelocitySource::DirtyDerivative { cutoff_rad_s } = self.fx.sensors.velocity {
                let (y, _) = self.sources(x);
                dx.z = (y - x.z) * cutoff_rad_s;
            }
        }
        (X::from_ext(dx), tau)
    }

    #[inline]
    fn continuous_torque(&self, ws: &mut Self::Ws, t: f64, x: &X) -> VecN<N> {
        let x = &x.ext();
        let (y, yv) = self.sources(x);
        let v = match self.fx.sensors.velocity {
            VelocitySource::DirtyDerivative { cutoff_rad_s } => (y - x.z) * cutoff_rad_s,
            VelocitySource::Measured => yv,
        };
        self.saturate(self.base.law_torque(ws, t, &y, &v))
    }

    fn control_update(
        &self,
        ws: &mut Self::Ws,
        st: &mut Sampled<N>,
        k: usize,
        t: f64,
        x: &X,
    ) -> VecN<N> {
        let x = &x.ext();
        let se = &self.fx.sensors;
        let (mut y, mut yv) = self.sources(x);
        if let Some(c) = &se.counts_per_rev {
            for j in 0..N {
                let step = std::f64::consts::TAU / c[j];
                y[j] = round_half_away(y[j] / step) * step;
            }
        }
        for j in 0..N {
            if se.q_noise_std[j] > 0.0 {
                y[j] += se.q_noise_std[j] * gaussian(&mut st.rng);
            }
            if se.v_noise_std[j] > 0.0 {
                yv[j] += se.v_noise_std[j] * gaussian(&mut st.rng);
            }
        }
        let slots = se.delay_samples + 1;
        st.delay[k % slots] = (y, yv);
        if k >= se.delay_samples {
            (y, yv) = st.delay[(k - se.delay_samples) % slots];
        } else {
            (y, yv) = st.delay[0];
        }
        let v = match se.velocity {
            VelocitySource::DirtyDerivative { cutoff_rad_s } => {
                if k > 0 {
                    // Ramp-invariant step from y_{k-1} to y_k (exact for a linear input between samples).
                    let d = self.filter_decay;
                    st.z = st.z * d + st.y_prev * (1.0 - d) + (y - st.y_prev) * self.filter_ramp;
                }
                st.y_prev = y;
                (y - st.z) * cutoff_rad_s
            }
            VelocitySource::Measured => yv,
        };
        let mut tau = self.base.law_torque(ws, t, &y, &v);
        if let Some(div) = self.fx.gravity_divider {
            let at = match self.base.controller.law.gravity_term() {
                Some(GravityTerm::Desired) => self.base.cached_reference(ws, t).q,
                _ => y,
            };
            let g_now = self.base.model.gravity(self.base.model_ws(ws), &at);
            if k.is_multiple_of(div) {
                st.g_held = g_now;
            }
            tau += st.g_held - g_now;
        }
        if let (Some(s), Some(prev)) = (&self.fx.saturation, st.prev_tau) {
            if let Some(rate) = &s.rate_limit {
                for j in 0..N {
                    let d = rate[j] * self.period;
                    tau[j] = tau[j].clamp(prev[j] - d, prev[j] + d);
                }
            }
        }
        let tau = self.saturate(tau);
        st.prev_tau = Some(tau);
        tau
    }

    #[inline]
    fn arm(x: &X) -> ArmState<N> {
        let x = x.ext();
        ArmState { q: x.q, v: x.v }
    }

    #[inline]
    fn reference_sample(&self, ws: &mut Self::Ws, t: f64) -> RefSample<N> {
        self.base.cached_reference(ws, t)
    }

    #[inline]
    fn prime_reference(&self, ws: &mut Self::Ws, t: f64, r: &RefSample<N>) {
        ClosedLoop::<N, D, R>::prime_reference_of(ws, t, r);
    }

    #[inline]
    fn plant_workspace(ws: &mut Self::Ws) -> &mut D::Workspace {
        ClosedLoop::<N, D, R>::plant_workspace_of(ws)
    }
}

/// Simulates `sys` with the effects `fx` from the arm state `x0` (motor and filter states derived from it: see
/// the module docs). With no effect on, this is exactly [`crate::simulate`].
///
/// # Errors
/// As [`crate::simulate`], and [`SimError::InvalidConfig`] for invalid effects.
pub fn simulate_with_effects<const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized>(
    sys: &ClosedLoop<'_, N, D, R>,
    fx: &Effects<N>,
    x0: ArmState<N>,
    cfg: &SimConfig,
    out: &mut Trajectory,
) -> Result<SimStats, SimError> {
    simulate_with_effects_recorded(sys, fx, x0, cfg, out, None, RunOptions::default())
}

/// [`simulate_with_effects`] with the reference and `FK(q_d)` on the record grid given instead of recomputed
/// ([`ReferenceGrid`], from an earlier run with the same reference, plant and record grid: a sweep's runs share
/// it). With `None` they are computed, as in [`simulate_with_effects`]. `run.watch`, when given, sees
/// the run's progress after every step and can stop it ([`crate::watch::Watch`]); `run.parallel_recording` lets
/// the run record on the helper thread ([`RunOptions`]).
///
/// # Errors
/// As [`simulate_with_effects`], and [`SimError::Stopped`] when the watch stops the run.
pub fn simulate_with_effects_recorded<const N: usize, D: Dynamics<N>, R: Reference<N> + ?Sized>(
    sys: &ClosedLoop<'_, N, D, R>,
    fx: &Effects<N>,
    x0: ArmState<N>,
    cfg: &SimConfig,
    out: &mut Trajectory,
    grid: Option<&ReferenceGrid<N>>,
    run: RunOptions<'_>,
) -> Result<SimStats, SimError> {
    if fx.is_none() {
        return run_loop(sys, x0, cfg, out, grid, run);
    }
    cfg.validate()?;
    fx.validate(&cfg.timing, sys.controller.law)?;
    let continuous_filter = matches!(cfg.timing, ControlTiming::Continuous)
        && matches!(fx.sensors.velocity, VelocitySource::DirtyDerivative { .. });
    macro_rules! run_with {
        ($state:ty) => {{
            let lp = EffectLoop::<N, D, R, $state>::new(sys, fx, &cfg.timing);
            run_loop(&lp, lp.initial(&x0), cfg, out, grid, run)
        }};
    }
    match (fx.elasticity.is_some(), continuous_filter) {
        (false, false) => run_with!(LeanState<N>),
        (true, false) => run_with!(ElasticState<N>),
        (false, true) => run_with!(FilterState<N>),
        (true, true) => run_with!(ExtState<N>),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::{ClosedLoop, Integrator};
    use armctl_control::reference::JointSinusoid;
    use armctl_control::{ControlLaw, Controller, Gains};
    use armctl_dynamics::planar2::Planar2;
    use nalgebra::Vector2;

    /// Agreement of two integrations of one loop whose implicit method solves differently shaped systems (rad).
    const CLOSE: f64 = 1e-6;

    fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// The recorded positions, velocities and torques of `a` and `b` are equal bit for bit.
    fn assert_same(a: &Trajectory, b: &Trajectory, what: &str) {
        let same = a.q == b.q && a.v == b.v && a.tau == b.tau;
        assert!(
            same,
            "{what}: q {:e}, v {:e}, tau {:e} apart",
            largest_difference(&a.q, &b.q),
            largest_difference(&a.v, &b.v),
            largest_difference(&a.tau, &b.tau)
        );
    }

    /// Runs `sys` with `fx` integrating the state `X` (`simulate_with_effects_recorded` chooses it).
    fn run_as<X: EffectState<2>>(
        sys: &ClosedLoop<'_, 2, Planar2, JointSinusoid<2>>,
        fx: &Effects<2>,
        cfg: &SimConfig,
    ) -> (Trajectory, SimStats) {
        let lp = EffectLoop::<2, Planar2, JointSinusoid<2>, X>::new(sys, fx, &cfg.timing);
        let x0 = ArmState {
            q: Vector2::new(0.3, -0.2),
            v: Vector2::zeros(),
        };
        let mut out = Trajectory::default();
        let stats = run_loop(
            &lp,
            lp.initial(&x0),
            cfg,
            &mut out,
            None,
            RunOptions::default(),
        )
        .unwrap();
        (out, stats)
    }

    /// `round_half_away` is `f64::round` bit for bit: ties, values next to ties, signed zeros, the range ends,
    /// non-finite values and a seeded sweep of magnitudes.
    #[test]
    fn round_half_away_is_the_librarys_round() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.3,
            -0.3,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
        ];
        xs.extend([
            -0.49999999999999994,
            4503599627370495.5,
            -4503599627370495.5,
            4503599627370496.0,
        ]);
        xs.extend([
            9.1e15,
            -9.1e15,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ]);
        for k in -2000..2000 {
            let tie = k as f64 + 0.5;
            xs.extend([tie, tie.next_up(), tie.next_down()]);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..100_000 {
            let scale = 10f64.powi(rng.random_range(-6..16));
            xs.push((rng.random::<f64>() - 0.5) * scale);
        }
        for x in xs {
            assert_eq!(round_half_away(x).to_bits(), x.round().to_bits(), "{x:e}");
        }
        assert!(round_half_away(f64::NAN).is_nan());
    }

    /// The arm, reference and controller of the state tests.
    fn state_test_parts() -> (Planar2, JointSinusoid<2>, Controller<2>) {
        let reference = JointSinusoid::new(
            Vector2::new(0.5, 1.0),
            Vector2::new(0.4, 0.3),
            Vector2::new(1.0, 0.7),
            Vector2::zeros(),
        )
        .unwrap();
        let controller = Controller {
            law: ControlLaw::PdGravityTracking,
            gains: Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0))
                .unwrap(),
        };
        (Planar2::thesis(), reference, controller)
    }

    /// The effects of the state tests: saturation, friction, encoders (the latter dropped under continuous control).
    fn state_test_effects() -> Effects<2> {
        Effects {
            saturation: Some(Saturation {
                torque_limit: Vector2::new(60.0, 25.0),
                rate_limit: None,
            }),
            friction: Some(Friction {
                viscous: Vector2::new(0.3, 0.1),
                coulomb: Vector2::new(0.6, 0.4),
                stiction: Vector2::new(0.6, 0.4),
                stribeck_velocity: 0.1,
                smoothing: 0.01,
            }),
            sensors: Sensors {
                counts_per_rev: Some(Vector2::new(4096.0, 4096.0)),
                ..Sensors::default()
            },
            ..Effects::default()
        }
    }

    /// A run whose effects add no state integrates the link state alone and gives the full state's numbers bit for
    /// bit under sampled control and with Dormand-Prince; with Radau its linear systems lose the zero rows, its
    /// Jacobian the zero columns (fewer evaluations), and the result stays within the integration's accuracy.
    #[test]
    fn the_lean_state_gives_the_full_states_run() {
        smaller_state_gives_the_full_states_run::<LeanState<2>>(&state_test_effects());
    }

    /// A run with elastic joints and no continuous filter integrates the link and motor states alone, with the
    /// same guarantees; its implicit steps solve `2 N`-wide systems (the second-order reduction on `(q, theta)`).
    #[test]
    fn the_elastic_state_gives_the_full_states_run() {
        let fx = Effects {
            elasticity: Some(Elasticity {
                stiffness: Vector2::new(2.0e4, 1.0e4),
                motor_inertia: Vector2::new(0.05, 0.03),
                feedback: Feedback::Motor,
            }),
            ..state_test_effects()
        };
        smaller_state_gives_the_full_states_run::<ElasticState<2>>(&fx);
        // Positions first: the derivative's first 2 N components are the state's last 2 N (q' = v, theta' = omega),
        // the layout the implicit methods' second-order reduction needs.
        let (arm, reference, controller) = state_test_parts();
        let sys = ClosedLoop::exact(&arm, controller, &reference);
        let lp = EffectLoop::<2, Planar2, JointSinusoid<2>, ElasticState<2>>::new(
            &sys,
            &fx,
            &ControlTiming::Continuous,
        );
        let x = ElasticState {
            q: Vector2::new(0.3, -0.2),
            v: Vector2::new(1.5, -0.7),
            th: Vector2::new(0.31, -0.18),
            om: Vector2::new(1.2, -0.4),
        };
        let (dx, _) = lp.derivative(&mut lp.workspace(), 0.1, &x, None);
        for i in 0..4 {
            assert_eq!(dx.get(i), x.get(4 + i), "component {i}");
        }
    }

    /// A run under continuous control with a dirty derivative and no elastic joints integrates the link state and
    /// the filter alone, with the same guarantees.
    #[test]
    fn the_filter_state_gives_the_full_states_run() {
        let fx = Effects {
            sensors: Sensors {
                velocity: VelocitySource::DirtyDerivative {
                    cutoff_rad_s: 300.0,
                },
                ..state_test_effects().sensors
            },
            ..state_test_effects()
        };
        smaller_state_gives_the_full_states_run::<FilterState<2>>(&fx);
    }

    /// `X` against [`ExtState`] on `fx`: sampled (with `fx`) and Dormand-Prince runs (without its sensors but the
    /// velocity source) bit for bit, Radau within [`CLOSE`] with fewer evaluations.
    fn smaller_state_gives_the_full_states_run<X: EffectState<2>>(fx: &Effects<2>) {
        let (arm, reference, controller) = state_test_parts();
        let sys = ClosedLoop::exact(&arm, controller, &reference);
        let sampled = SimConfig {
            t_end: 1.0,
            timing: ControlTiming::Sampled { period: 1e-3 },
            ..SimConfig::default()
        };
        let both = |fx: &Effects<2>, cfg: &SimConfig| {
            (
                run_as::<ExtState<2>>(&sys, fx, cfg),
                run_as::<X>(&sys, fx, cfg),
            )
        };
        let ((full, full_stats), (lean, lean_stats)) = both(fx, &sampled);
        assert_same(&full, &lean, "sampled");
        assert_eq!(full_stats.ode, lean_stats.ode);
        let continuous = |integrator| SimConfig {
            t_end: 1.0,
            integrator,
            ..SimConfig::default()
        };
        let fx = Effects {
            sensors: Sensors {
                velocity: fx.sensors.velocity,
                ..Sensors::default()
            },
            ..*fx
        };
        let dopri5 = continuous(Integrator::Dopri5 {
            rtol: 1e-6,
            atol: 1e-8,
            h_max: f64::INFINITY,
        });
        let ((full, full_stats), (lean, lean_stats)) = both(&fx, &dopri5);
        assert_same(&full, &lean, "Dormand-Prince");
        assert_eq!(full_stats.ode, lean_stats.ode);
        let radau = continuous(Integrator::Radau {
            rtol: 1e-6,
            atol: 1e-8,
            h_max: f64::INFINITY,
        });
        let ((full, full_stats), (lean, lean_stats)) = both(&fx, &radau);
        let apart = largest_difference(&full.q, &lean.q);
        assert!(apart < CLOSE, "{apart}");
        assert!(
            lean_stats.ode.rhs_evals < full_stats.ode.rhs_evals,
            "{} against {}",
            lean_stats.ode.rhs_evals,
            full_stats.ode.rhs_evals
        );
    }
}
