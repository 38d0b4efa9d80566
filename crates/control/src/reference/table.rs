//! A reference tabulated on a uniform time grid and interpolated by quintic Hermite polynomials.
//!
//! At every node the wrapped reference is evaluated exactly (`q_d`, `q_d'`, `q_d''`); on each interval the unique
//! quintic matching those six values per joint is used. The interpolant is C^2 and its error is
//! `O(h^6 max |q_d^(6)|)` in position (`h^5`, `h^4` in velocity and acceleration); at the default spacing it sits far
//! below integrator tolerances (measured in the tests). It costs about 20 multiply-adds per joint and is built
//! once, so that an expensive reference (inverse kinematics) is evaluated only at the nodes and shared by every run
//! of a sweep.
//!
//! A periodic reference is tabulated over one period and repeated, adding the exact per-period drift
//! `q_d(t0 + T) - q_d(t0)` (non-zero when a joint winds around, e.g. a circle around the base).

use super::{RefSample, Reference};
use crate::ControlError;
use armctl_dynamics::VecN;

/// Quintic Hermite tabulation of another reference (see the module docs).
pub struct Tabulated<const N: usize> {
    /// The exact reference, when there is one (tables built from solved nodes have none).
    inner: Option<Box<dyn Reference<N>>>,
    description: String,
    t0: f64,
    h: f64,
    intervals: usize,
    /// Per interval and joint: the six coefficients in the local variable `s = (t - t_k) / h`.
    coeffs: Vec<[VecN<N>; 6]>,
    period: Option<f64>,
    inv_period: f64,
    inv_h: f64,
    drift: VecN<N>,
    t_end: f64,
}

/// `floor(x)` without a libm call (the baseline x86-64 target has no rounding instruction).
#[inline]
fn fast_floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// The most nodes a table holds (a guard of the library; scenarios have their own, smaller budget).
pub const MAX_NODES: usize = 100_000_000;

impl<const N: usize> Tabulated<N> {
    /// Tabulates `inner` on `[t0, t1]` with a node spacing of at most `max_spacing`; a periodic reference is
    /// tabulated over one period starting at `t0` and holds for all times after `t0`.
    ///
    /// # Errors
    /// [`ControlError::Parameter`] for a non-positive spacing or an empty interval, and any error of
    /// `inner.validate(t0, t1)` (checked before tabulating).
    pub fn new(
        inner: Box<dyn Reference<N>>,
        t0: f64,
        t1: f64,
        max_spacing: f64,
    ) -> Result<Self, ControlError> {
        if !(max_spacing > 0.0 && max_spacing.is_finite()) {
            return Err(ControlError::Parameter {
                name: "max_spacing".into(),
                reason: format!("must be positive, got {max_spacing}"),
            });
        }
        if !(t1 > t0) {
            return Err(ControlError::Parameter {
                name: "t1".into(),
                reason: "the tabulated interval is empty".into(),
            });
        }
        inner.validate(t0, t1)?;
        let period = inner.period().filter(|&p| p < t1 - t0);
        let span = period.unwrap_or(t1 - t0);
        let intervals = (span / max_spacing).ceil().max(1.0);
        if intervals > MAX_NODES as f64 {
            return Err(ControlError::Parameter {
                name: "max_spacing".into(),
                reason: format!(
                    "{intervals:.3e} nodes over {span} s; a table holds at most {MAX_NODES}"
                ),
            });
        }
        let intervals = intervals as usize;
        let h = span / intervals as f64;
        let nodes: Vec<RefSample<N>> = (0..=intervals)
            .map(|k| inner.sample(t0 + k as f64 * h))
            .collect();
        let description = inner.describe();
        Ok(Self::build(
            Some(inner),
            description,
            t0,
            h,
            &nodes,
            period,
            t1,
        ))
    }

    /// A table through given nodes every `h` seconds from `t0` (not periodic); outside the nodes the first or last
    /// node is held.
    ///
    /// # Errors
    /// [`ControlError::Parameter`] for fewer than two nodes or a non-positive spacing.
    pub fn from_nodes(
        description: String,
        t0: f64,
        h: f64,
        nodes: &[RefSample<N>],
    ) -> Result<Self, ControlError> {
        if nodes.len() < 2 || !(h > 0.0) {
            return Err(ControlError::Parameter {
                name: "parameters".into(),
                reason: "a table needs two nodes or more and a positive spacing".into(),
            });
        }
        let t1 = t0 + h * (nodes.len() - 1) as f64;
        Ok(Self::build(None, description, t0, h, nodes, None, t1))
    }

    fn build(
        inner: Option<Box<dyn Reference<N>>>,
        description: String,
        t0: f64,
        h: f64,
        nodes: &[RefSample<N>],
        period: Option<f64>,
        t1: f64,
    ) -> Self {
        let intervals = nodes.len() - 1;
        let mut coeffs = Vec::with_capacity(intervals);
        for k in 0..intervals {
            let (a, b) = (&nodes[k], &nodes[k + 1]);
            // Stored by coefficient, each a vector over the joints: the evaluation then works on all joints at once.
            let mut c = [VecN::<N>::zeros(); 6];
            for j in 0..N {
                let cj = quintic_hermite(
                    [a.q[j], a.v[j] * h, a.a[j] * h * h],
                    [b.q[j], b.v[j] * h, b.a[j] * h * h],
                );
                for (ci, x) in c.iter_mut().zip(cj) {
                    ci[j] = x;
                }
            }
            coeffs.push(c);
        }
        let drift = match period {
            Some(_) => nodes[intervals].q - nodes[0].q,
            None => VecN::zeros(),
        };
        Self {
            inner,
            description,
            t0,
            h,
            intervals,
            coeffs,
            inv_period: period.map_or(0.0, |p| 1.0 / p),
            inv_h: 1.0 / h,
            period,
            drift,
            t_end: t1,
        }
    }

    /// The node spacing (s).
    pub fn spacing(&self) -> f64 {
        self.h
    }

    /// The wrapped (exact) reference, when the table was built from one.
    pub fn inner(&self) -> Option<&dyn Reference<N>> {
        self.inner.as_deref()
    }
}

/// Coefficients of `p(s) = sum c_i s^i` on [0, 1] with `p, p', p''` equal to `a` at 0 and `b` at 1
/// (derivatives already scaled to the unit interval).
fn quintic_hermite(a: [f64; 3], b: [f64; 3]) -> [f64; 6] {
    let (c0, c1, c2) = (a[0], a[1], 0.5 * a[2]);
    // Remaining conditions at s = 1 for c3, c4, c5.
    let r0 = b[0] - (c0 + c1 + c2);
    let r1 = b[1] - (c1 + 2.0 * c2);
    let r2 = b[2] - 2.0 * c2;
    let c3 = 10.0 * r0 - 4.0 * r1 + 0.5 * r2;
    let c4 = -15.0 * r0 + 7.0 * r1 - r2;
    let c5 = 6.0 * r0 - 3.0 * r1 + 0.5 * r2;
    [c0, c1, c2, c3, c4, c5]
}

impl<const N: usize> Reference<N> for Tabulated<N> {
    #[inline]
    fn sample(&self, t: f64) -> RefSample<N> {
        let mut local = t - self.t0;
        let mut shift = 0.0;
        if let Some(p) = self.period {
            let turns = fast_floor(local * self.inv_period);
            local -= turns * p;
            shift = turns;
        } else if t > self.t_end + self.h || t < self.t0 - self.h {
            // Outside the table: the exact reference, or the nearest node held.
            match &self.inner {
                Some(inner) => return inner.sample(t),
                None => {
                    let end = if t > self.t_end {
                        self.intervals as f64 * self.h
                    } else {
                        0.0
                    };
                    let mut s = self.sample(self.t0 + end);
                    s.v = VecN::zeros();
                    s.a = VecN::zeros();
                    return s;
                }
            }
        }
        let x = local * self.inv_h;
        // Through i64, not usize: the signed conversions are one instruction each way on the baseline x86-64
        // target, the unsigned ones a sequence of several (`as` saturates, NaN gives 0; the clamp as before).
        let ki = (x as i64).clamp(0, self.intervals as i64 - 1);
        let s = x - ki as f64;
        let k = ki as usize;
        let c = &self.coeffs[k];
        let (inv_h, inv_h2) = (self.inv_h, self.inv_h * self.inv_h);
        // Estrin's scheme in s (pairs `a + b s` combined with s^2 and s^4, about half the dependency chain of
        // Horner's), on every joint at once (the same operations, in the same order, as joint by joint).
        let [c0, c1, c2, c3, c4, c5] = c;
        let (s2, s4) = (s * s, (s * s) * (s * s));
        let q = (c0 + c1 * s + (c2 + c3 * s) * s2) + (c4 + c5 * s) * s4;
        let dq = (c1 + c2 * (2.0 * s) + (c3 * 3.0 + c4 * (4.0 * s)) * s2) + c5 * (5.0 * s4);
        let ddq = (c2 * 2.0 + c3 * (6.0 * s)) + (c4 * 12.0 + c5 * (20.0 * s)) * s2;
        RefSample {
            q: q + self.drift * shift,
            v: dq * inv_h,
            a: ddq * inv_h2,
        }
    }

    fn is_set_point(&self) -> bool {
        self.inner.as_ref().is_some_and(|i| i.is_set_point())
    }

    fn describe(&self) -> String {
        format!(
            "{} (tabulated every {:.3e} s, quintic Hermite)",
            self.description, self.h
        )
    }

    fn validate(&self, t0: f64, t1: f64) -> Result<(), ControlError> {
        match &self.inner {
            Some(inner) => inner.validate(t0, t1),
            None => Ok(()),
        }
    }

    fn period(&self) -> Option<f64> {
        self.inner.as_ref().and_then(|i| i.period())
    }
}
