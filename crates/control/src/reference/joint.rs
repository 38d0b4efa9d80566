//! Joint-space references: set point, sinusoid, quintic point-to-point move.

use super::{Analytic, RefSample, Reference};
use crate::ControlError;
use armctl_dynamics::VecN;
use std::f64::consts::TAU;

/// Constant desired position: `q_d = q*`, `q_d' = q_d'' = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSetPoint<const N: usize> {
    /// The target `q*` (rad).
    pub target: VecN<N>,
}

impl<const N: usize> Reference<N> for JointSetPoint<N> {
    fn sample(&self, _t: f64) -> RefSample<N> {
        RefSample {
            q: self.target,
            v: VecN::zeros(),
            a: VecN::zeros(),
        }
    }

    fn is_set_point(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        format!("joint set point q* = {}", fmt_vec(self.target.as_slice()))
    }

    fn analytic(&self) -> Option<Analytic<N>> {
        Some(Analytic::SetPoint)
    }
}

/// Per-joint sinusoid `q_d,i = offset_i + amplitude_i sin(2 pi f_i t + phase_i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSinusoid<const N: usize> {
    /// Offsets (rad).
    pub offset: VecN<N>,
    /// Amplitudes (rad).
    pub amplitude: VecN<N>,
    /// Frequencies (Hz).
    pub frequency_hz: VecN<N>,
    /// Phases (rad).
    pub phase: VecN<N>,
}

impl<const N: usize> JointSinusoid<N> {
    /// Validates the parameters.
    ///
    /// # Errors
    /// [`ControlError::Parameter`] for a negative frequency or a non-finite entry.
    pub fn new(
        offset: VecN<N>,
        amplitude: VecN<N>,
        frequency_hz: VecN<N>,
        phase: VecN<N>,
    ) -> Result<Self, ControlError> {
        for (key, v) in [
            ("offset", &offset),
            ("amplitude", &amplitude),
            ("frequency_hz", &frequency_hz),
            ("phase", &phase),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(ControlError::Parameter {
                    name: key.into(),
                    reason: "entries must be finite".into(),
                });
            }
        }
        if frequency_hz.iter().any(|&f| f < 0.0) {
            return Err(ControlError::Parameter {
                name: "frequency_hz".into(),
                reason: "frequencies must be non-negative".into(),
            });
        }
        Ok(Self {
            offset,
            amplitude,
            frequency_hz,
            phase,
        })
    }
}

impl<const N: usize> Reference<N> for JointSinusoid<N> {
    fn sample(&self, t: f64) -> RefSample<N> {
        let mut s = RefSample {
            q: self.offset,
            v: VecN::zeros(),
            a: VecN::zeros(),
        };
        for i in 0..N {
            let w = TAU * self.frequency_hz[i];
            let (sn, cs) = (w * t + self.phase[i]).sin_cos();
            s.q[i] += self.amplitude[i] * sn;
            s.v[i] = self.amplitude[i] * w * cs;
            s.a[i] = -self.amplitude[i] * w * w * sn;
        }
        s
    }

    fn describe(&self) -> String {
        format!(
            "joint sinusoid: offset {}, amplitude {}, frequency {} Hz",
            fmt_vec(self.offset.as_slice()),
            fmt_vec(self.amplitude.as_slice()),
            fmt_vec(self.frequency_hz.as_slice())
        )
    }

    fn period(&self) -> Option<f64> {
        // Common period only when every moving joint shares one frequency.
        let mut f0: Option<f64> = None;
        for i in 0..N {
            if self.amplitude[i] != 0.0 && self.frequency_hz[i] > 0.0 {
                match f0 {
                    None => f0 = Some(self.frequency_hz[i]),
                    Some(f) if (f - self.frequency_hz[i]).abs() <= 1e-12 * f => {}
                    Some(_) => return None,
                }
            }
        }
        f0.map(|f| 1.0 / f)
    }

    fn analytic(&self) -> Option<Analytic<N>> {
        Some(Analytic::Sinusoid {
            offset: self.offset,
            amplitude: self.amplitude,
            frequency_hz: self.frequency_hz,
            phase: self.phase,
        })
    }
}

/// Quintic (minimum-jerk) point-to-point move from `start` to `goal` over `duration`, beginning at `t_start`:
/// `q_d = start + (goal - start) s(tau)`, `s = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = (t - t_start) / duration`
/// clamped to [0, 1]. Zero velocity and acceleration at both ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Quintic<const N: usize> {
    /// Start configuration (rad).
    pub start: VecN<N>,
    /// Goal configuration (rad).
    pub goal: VecN<N>,
    /// Start time of the move (s).
    pub t_start: f64,
    /// Duration of the move (s), positive.
    pub duration: f64,
}

impl<const N: usize> Quintic<N> {
    /// Validates the parameters.
    ///
    /// # Errors
    /// [`ControlError::Parameter`] when the duration is not positive or an entry is not finite.
    pub fn new(
        start: VecN<N>,
        goal: VecN<N>,
        t_start: f64,
        duration: f64,
    ) -> Result<Self, ControlError> {
        if !(duration > 0.0 && duration.is_finite()) {
            return Err(ControlError::Parameter {
                name: "duration".into(),
                reason: format!("must be positive and finite, got {duration}"),
            });
        }
        if !t_start.is_finite() || start.iter().chain(goal.iter()).any(|x| !x.is_finite()) {
            return Err(ControlError::Parameter {
                name: "parameters".into(),
                reason: "start, goal and t_start must be finite".into(),
            });
        }
        Ok(Self {
            start,
            goal,
            t_start,
            duration,
        })
    }
}

impl<const N: usize> Reference<N> for Quintic<N> {
    fn sample(&self, t: f64) -> RefSample<N> {
        let tau = ((t - self.t_start) / self.duration).clamp(0.0, 1.0);
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let (ds, dds) = if tau > 0.0 && tau < 1.0 {
            (
                30.0 * t2 * (1.0 - tau) * (1.0 - tau) / self.duration,
                60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (self.duration * self.duration),
            )
        } else {
            (0.0, 0.0)
        };
        let delta = self.goal - self.start;
        RefSample {
            q: self.start + delta * s,
            v: delta * ds,
            a: delta * dds,
        }
    }

    fn describe(&self) -> String {
        format!(
            "quintic move {} -> {} over {} s from t = {} s",
            fmt_vec(self.start.as_slice()),
            fmt_vec(self.goal.as_slice()),
            self.duration,
            self.t_start
        )
    }

    fn analytic(&self) -> Option<Analytic<N>> {
        Some(Analytic::Quintic {
            start: self.start,
            goal: self.goal,
            t_start: self.t_start,
            duration: self.duration,
        })
    }
}

pub(crate) fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    format!("({})", parts.join(", "))
}
