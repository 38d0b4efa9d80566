//! RIGOROUS trajectory constants `v_d = sup |q_d'|`, `a_d = sup |q_d''|`, `j_d = sup |q_d'''|` of the closed-form
//! references (docs/theory.md §8.4): set points, joint sinusoids, quintic moves and the 2-link arm's analytic-IK circle.
//!
//! The joint velocity is written as a function of time that interval arithmetic can evaluate ([`Taylor`] series
//! with [`Interval`] coefficients: sums, products, quotients, square roots and `sin`/`cos` only, no inverse
//! trigonometric function), so that one evaluation over a time interval `[t]` encloses `q_d'`, `q_d''`, ... over
//! all of it. The enclosure used for a box is the Taylor form about its midpoint `m`,
//! `g(t) in g(m) + g'(m) d + g''([t]) d^2 / 2`, `d = t - m`, whose width shrinks like the box width cubed. A
//! branch-and-bound over the analysis window keeps the boxes whose upper bound could still hold the supremum and
//! splits the largest, until it is within a relative [`REL_TOL`] of the best value at a point. The reported value is
//! the largest upper bound left: an upper bound of the supremum by construction.

use crate::interval::{Interval, Num};
use armctl_control::reference::Analytic;
use std::collections::BinaryHeap;
use std::ops::{Add, Mul, Neg, Sub};

/// Relative gap between the rigorous upper bound and the best value found at a point at which the search stops.
pub const REL_TOL: f64 = 1e-6;

/// Boxes the search may evaluate before it gives up (the caller then falls back to sampling).
pub const MAX_BOXES: usize = 400_000;

/// Scalars with division and square root, for [`Taylor`] series: `f64` (point values) and [`Interval`].
pub trait Scalar: Num {
    /// `self / o`; `None` when `o` may be zero.
    fn div(self, o: Self) -> Option<Self>;
    /// `sqrt(self)` of a quantity known to be non-negative (an enclosure reaching below 0 is cut at 0); `None`
    /// when it lies wholly below 0.
    fn sqrt(self) -> Option<Self>;
    /// An upper bound of `|self|`.
    fn mag(self) -> f64;
}

impl Scalar for f64 {
    fn div(self, o: Self) -> Option<Self> {
        (o != 0.0).then(|| self / o)
    }
    fn sqrt(self) -> Option<Self> {
        (self >= 0.0).then(|| f64::sqrt(self))
    }
    fn mag(self) -> f64 {
        self.abs()
    }
}

impl Scalar for Interval {
    fn div(self, o: Self) -> Option<Self> {
        if !(o.lo > 0.0 || o.hi < 0.0) {
            return None;
        }
        let q = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        if q.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let lo = q.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // IEEE division is correctly rounded: one ulp outwards covers it.
        Some(Interval::new(lo.next_down(), hi.next_up()))
    }
    fn sqrt(self) -> Option<Self> {
        if self.hi < 0.0 || !self.hi.is_finite() || self.lo.is_nan() {
            return None;
        }
        let lo = self.lo.max(0.0).sqrt().next_down().max(0.0);
        Some(Interval::new(lo, self.hi.sqrt().next_up()))
    }
    fn mag(self) -> f64 {
        Interval::mag(self)
    }
}

/// A truncated Taylor series in time: `c[k] = g^(k)(t) / k!` for `k < K`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taylor<T, const K: usize> {
    /// The normalised derivatives.
    pub c: [T; K],
}

impl<T: Scalar, const K: usize> Taylor<T, K> {
    /// The constant `x`.
    pub fn cst(x: f64) -> Self {
        let mut c = [T::cst(0.0); K];
        c[0] = T::cst(x);
        Self { c }
    }

    /// Time itself at `t`: `(t, 1, 0, ...)`.
    pub fn time(t: T) -> Self {
        let mut c = [T::cst(0.0); K];
        c[0] = t;
        if K > 1 {
            c[1] = T::cst(1.0);
        }
        Self { c }
    }

    /// `self * x` for a constant `x`.
    pub fn scale(self, x: f64) -> Self {
        Self {
            c: self.c.map(|v| v.scale(x)),
        }
    }

    /// `self + x` for a constant `x`.
    pub fn offset(mut self, x: f64) -> Self {
        self.c[0] = self.c[0] + T::cst(x);
        self
    }

    /// The quotient, by `h_k = (f_k - sum_{j=1..k} g_j h_(k-j)) / g_0`; `None` when `g_0` may vanish.
    pub fn checked_div(self, g: Self) -> Option<Self> {
        let mut h = [T::cst(0.0); K];
        for k in 0..K {
            let mut s = self.c[k];
            for j in 1..=k {
                s = s - g.c[j] * h[k - j];
            }
            h[k] = s.div(g.c[0])?;
        }
        Some(Self { c: h })
    }

    /// The square root of a non-negative series, by `h_k = (f_k - sum_{j=1..k-1} h_j h_(k-j)) / (2 h_0)`;
    /// `None` when `h_0` may vanish.
    pub fn sqrt(self) -> Option<Self> {
        let mut h = [T::cst(0.0); K];
        h[0] = self.c[0].sqrt()?;
        let two_h0 = h[0].scale(2.0);
        for k in 1..K {
            let mut s = self.c[k];
            for j in 1..k {
                s = s - h[j] * h[k - j];
            }
            h[k] = s.div(two_h0)?;
        }
        Some(Self { c: h })
    }

    /// `(sin g, cos g)` by `s_k = (1/k) sum_{j=1..k} j g_j c_(k-j)`, `c_k = -(1/k) sum_{j=1..k} j g_j s_(k-j)`;
    /// `None` when a coefficient is not finite.
    pub fn sin_cos(self) -> Option<(Self, Self)> {
        let mut s = [T::cst(0.0); K];
        let mut c = [T::cst(0.0); K];
        (s[0], c[0]) = self.c[0].sin_cos();
        for k in 1..K {
            let (mut ss, mut cs) = (T::cst(0.0), T::cst(0.0));
            for j in 1..=k {
                let jg = self.c[j].scale(j as f64);
                ss = ss + jg * c[k - j];
                cs = cs + jg * s[k - j];
            }
            // Division by the integer k is exact up to the division's own rounding.
            s[k] = ss.div(T::cst(k as f64))?;
            c[k] = -cs.div(T::cst(k as f64))?;
        }
        Some((Self { c: s }, Self { c }))
    }

    /// The derivative's series, one order shorter (the last coefficient is zero and must not be used).
    pub fn derivative(self) -> Self {
        let mut d = [T::cst(0.0); K];
        for k in 0..K.saturating_sub(1) {
            d[k] = self.c[k + 1].scale((k + 1) as f64);
        }
        Self { c: d }
    }
}

impl<T: Scalar, const K: usize> Add for Taylor<T, K> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            c: std::array::from_fn(|k| self.c[k] + o.c[k]),
        }
    }
}

impl<T: Scalar, const K: usize> Sub for Taylor<T, K> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            c: std::array::from_fn(|k| self.c[k] - o.c[k]),
        }
    }
}

impl<T: Scalar, const K: usize> Neg for Taylor<T, K> {
    type Output = Self;
    fn neg(self) -> Self {
        Self {
            c: self.c.map(|v| -v),
        }
    }
}

impl<T: Scalar, const K: usize> Mul for Taylor<T, K> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self {
            c: std::array::from_fn(|k| {
                let mut s = T::cst(0.0);
                for i in 0..=k {
                    s = s + self.c[i] * o.c[k - i];
                }
                s
            }),
        }
    }
}

/// Orders of the velocity series: `q_d'` and its next four derivatives (`a_d` and `j_d` need two beyond them).
const ORDER: usize = 5;

/// The velocity series `q_d'(t)` of a closed-form reference at `t` (a point or an interval), one per joint:
/// coefficients `(q', q'', q'''/2, q''''/6, q'''''/24)`. `None` where the formula cannot be evaluated (the
/// enclosure of a denominator reaches zero).
fn velocity_series<T: Scalar, const N: usize>(
    r: &Analytic<N>,
    t: T,
) -> Option<[Taylor<T, ORDER>; N]> {
    match r {
        Analytic::SetPoint => Some([Taylor::cst(0.0); N]),
        Analytic::Sinusoid {
            amplitude,
            frequency_hz,
            phase,
            ..
        } => {
            let mut out = [Taylor::cst(0.0); N];
            for (i, o) in out.iter_mut().enumerate() {
                let w = std::f64::consts::TAU * frequency_hz[i];
                let arg = Taylor::<T, ORDER>::time(t).scale(w).offset(phase[i]);
                let (_, c) = arg.sin_cos()?;
                *o = c.scale(amplitude[i] * w);
            }
            Some(out)
        }
        Analytic::Quintic {
            start,
            goal,
            t_start,
            duration,
        } => {
            // s'(tau) = 30 tau^2 (1 - tau)^2 on [0, 1]; the caller keeps t inside the move.
            let tau = Taylor::<T, ORDER>::time(t)
                .offset(-t_start)
                .checked_div(Taylor::cst(*duration))?;
            let one_minus = Taylor::<T, ORDER>::cst(1.0) - tau;
            let ds = (tau * tau * one_minus * one_minus).scale(30.0);
            let ds = ds.checked_div(Taylor::cst(*duration))?;
            Some(std::array::from_fn(|i| ds.scale(goal[i] - start[i])))
        }
        Analytic::PlanarCircle {
            l1,
            l2,
            center,
            radius,
            frequency_hz,
            phase,
            elbow_up,
        } => {
            if N != 2 {
                return None;
            }
            let (l1, l2) = (*l1, *l2);
            let w = std::f64::consts::TAU * frequency_hz;
            // One order more for the angles, whose derivative is the velocity.
            let phi = Taylor::<T, { ORDER + 1 }>::time(t).scale(w).offset(*phase);
            let (s, c) = phi.sin_cos()?;
            let y = s.scale(*radius).offset(center[0]);
            let z = c.scale(*radius).offset(center[1]);
            let r2 = y * y + z * z;
            let c2 = r2
                .offset(-(l1 * l1 + l2 * l2))
                .checked_div(Taylor::cst(2.0 * l1 * l2))?;
            let mut s2 = (Taylor::cst(1.0) - c2 * c2).sqrt()?;
            if *elbow_up {
                s2 = -s2;
            }
            let k = c2.scale(l2).offset(l1);
            let ls2 = s2.scale(l2);
            let c1 = (k * y + ls2 * z).checked_div(r2)?;
            let s1 = (k * z - ls2 * y).checked_div(r2)?;
            let c12 = (y - c1.scale(l1)).checked_div(Taylor::cst(l2))?;
            let s12 = (z - s1.scale(l1)).checked_div(Taylor::cst(l2))?;
            // d/dt atan2(s, c) = c s' - s c' on the unit circle.
            let rate = |cc: Taylor<T, { ORDER + 1 }>, ss: Taylor<T, { ORDER + 1 }>| {
                let v = cc * ss.derivative() - ss * cc.derivative();
                Taylor::<T, ORDER> {
                    c: std::array::from_fn(|k| v.c[k]),
                }
            };
            let v1 = rate(c1, s1);
            let v12 = rate(c12, s12);
            let v2 = v12 - v1;
            let mut out = [Taylor::cst(0.0); N];
            out[0] = v1;
            out[1] = v2;
            Some(out)
        }
    }
}

/// Which derivative of `q_d` a search bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derivative {
    /// `q_d'`.
    Velocity,
    /// `q_d''`.
    Acceleration,
    /// `q_d'''`.
    Jerk,
}

/// Enclosures of the chosen derivative over `[lo, hi]` (Taylor form about the midpoint), per joint, and the
/// point value at the midpoint.
fn enclose<const N: usize>(
    r: &Analytic<N>,
    which: Derivative,
    lo: f64,
    hi: f64,
) -> Option<([Interval; N], f64)> {
    let m = 0.5 * lo + 0.5 * hi;
    let at_box = velocity_series::<Interval, N>(r, Interval::new(lo, hi))?;
    let at_mid = velocity_series::<Interval, N>(r, Interval::point(m))?;
    let point = velocity_series::<f64, N>(r, m);
    let shift = |s: Taylor<Interval, ORDER>| match which {
        Derivative::Velocity => s,
        Derivative::Acceleration => s.derivative(),
        Derivative::Jerk => s.derivative().derivative(),
    };
    // d = t - m lies in [-h, h] (rounded up), d^2 in [0, h^2].
    let h = (hi - m).max(m - lo).next_up();
    let d = Interval::symmetric(h);
    let d2 = Interval::new(0.0, (h * h).next_up());
    let mut enc = [Interval::point(0.0); N];
    for j in 0..N {
        let (b, c) = (shift(at_box[j]), shift(at_mid[j]));
        let taylor = c.c[0] + c.c[1] * d + b.c[2] * d2;
        // The natural enclosure of the box series is also valid; keep the tighter of the two.
        enc[j] = taylor.meet(b.c[0]);
    }
    let value = point.map(|p| {
        let s = p.map(|s| match which {
            Derivative::Velocity => s.c[0],
            Derivative::Acceleration => s.c[1],
            Derivative::Jerk => 2.0 * s.c[2],
        });
        s.iter().map(|x| x * x).sum::<f64>().sqrt()
    });
    Some((enc, value.unwrap_or(0.0)))
}

/// An upper bound of `|v|` for `v` in the box `enc` (outward rounded).
fn norm_upper<const N: usize>(enc: &[Interval; N]) -> f64 {
    let mut s = 0.0f64;
    for e in enc {
        let m = e.mag();
        s = (s + (m * m).next_up()).next_up();
    }
    s.sqrt().next_up()
}

#[derive(Debug, Clone, Copy)]
struct BoxBound {
    upper: f64,
    lo: f64,
    hi: f64,
}

impl PartialEq for BoxBound {
    fn eq(&self, o: &Self) -> bool {
        self.upper.total_cmp(&o.upper).is_eq()
    }
}
impl Eq for BoxBound {}
impl PartialOrd for BoxBound {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for BoxBound {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.upper.total_cmp(&o.upper)
    }
}

/// The outcome of one search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupBound {
    /// Rigorous upper bound of the supremum.
    pub upper: f64,
    /// The largest value found at a point (a lower bound up to rounding).
    pub best: f64,
    /// Boxes evaluated.
    pub boxes: usize,
}

/// `sup_{t in [t0, t1]} |q_d^(k)(t)|` for the derivative `which`, rigorously bounded; `None` when the budget runs
/// out or the formula cannot be enclosed (a singular point inside the window).
pub fn sup_norm<const N: usize>(
    r: &Analytic<N>,
    which: Derivative,
    t0: f64,
    t1: f64,
) -> Option<SupBound> {
    if matches!(r, Analytic::SetPoint) {
        return Some(SupBound {
            upper: 0.0,
            best: 0.0,
            boxes: 0,
        });
    }
    let (t0, t1) = match r {
        // The move is polynomial on [t_start, t_start + duration] and at rest elsewhere.
        Analytic::Quintic {
            t_start, duration, ..
        } => (t0.max(*t_start), t1.min(t_start + duration)),
        _ => (t0, t1),
    };
    if !(t1 >= t0) {
        return Some(SupBound {
            upper: 0.0,
            best: 0.0,
            boxes: 0,
        });
    }
    let mut heap = BinaryHeap::new();
    let mut best = 0.0f64;
    let mut boxes = 0usize;
    let push =
        |heap: &mut BinaryHeap<BoxBound>, lo: f64, hi: f64, best: &mut f64, boxes: &mut usize| {
            *boxes += 1;
            match enclose(r, which, lo, hi) {
                Some((enc, value)) => {
                    *best = best.max(value);
                    heap.push(BoxBound {
                        upper: norm_upper(&enc),
                        lo,
                        hi,
                    });
                }
                None => heap.push(BoxBound {
                    upper: f64::INFINITY,
                    lo,
                    hi,
                }),
            }
        };
    const START: usize = 64;
    for k in 0..START {
        let lo = t0 + (t1 - t0) * k as f64 / START as f64;
        let hi = if k + 1 == START {
            t1
        } else {
            t0 + (t1 - t0) * (k + 1) as f64 / START as f64
        };
        push(&mut heap, lo, hi, &mut best, &mut boxes);
    }
    while let Some(top) = heap.pop() {
        if top.upper.is_finite() && top.upper <= best * (1.0 + REL_TOL) + 1e-300 {
            return Some(SupBound {
                upper: top.upper,
                best,
                boxes,
            });
        }
        let mid = 0.5 * top.lo + 0.5 * top.hi;
        if boxes >= MAX_BOXES || !(mid > top.lo && mid < top.hi) {
            return None;
        }
        push(&mut heap, top.lo, mid, &mut best, &mut boxes);
        push(&mut heap, mid, top.hi, &mut best, &mut boxes);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use armctl_dynamics::VecN;

    /// Relative agreement of series arithmetic with closed-form derivatives.
    const SERIES_TOL: f64 = 1e-12;

    #[test]
    fn series_arithmetic_matches_closed_form_derivatives() {
        // g(t) = sqrt(1 + t^2) / (2 + sin 3t) at t = 0.4: compare the first three derivatives with central
        // differences of the closed form.
        let g = |t: f64| (1.0 + t * t).sqrt() / (2.0 + (3.0 * t).sin());
        let t = 0.4;
        let tt = Taylor::<f64, 4>::time(t);
        let (s, _) = tt.scale(3.0).sin_cos().unwrap();
        let num = (tt * tt).offset(1.0).sqrt().unwrap();
        let series = num.checked_div(s.offset(2.0)).unwrap();
        assert!((series.c[0] - g(t)).abs() < SERIES_TOL);
        let h = 1e-3;
        let d1 = (g(t + h) - g(t - h)) / (2.0 * h);
        let d2 = (g(t + h) - 2.0 * g(t) + g(t - h)) / (h * h);
        assert!((series.c[1] - d1).abs() < 1e-6, "{} vs {d1}", series.c[1]);
        assert!(
            (2.0 * series.c[2] - d2).abs() < 1e-5,
            "{} vs {d2}",
            2.0 * series.c[2]
        );
    }

    #[test]
    fn interval_series_enclose_point_series() {
        let r = Analytic::<2>::PlanarCircle {
            l1: 0.25,
            l2: 0.16,
            center: [0.2, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            elbow_up: false,
        };
        let (lo, hi) = (0.1, 0.11);
        let boxed = velocity_series::<Interval, 2>(&r, Interval::new(lo, hi)).unwrap();
        for k in 0..=20 {
            let t = lo + (hi - lo) * k as f64 / 20.0;
            let p = velocity_series::<f64, 2>(&r, t).unwrap();
            for j in 0..2 {
                for o in 0..ORDER {
                    assert!(
                        boxed[j].c[o].contains(p[j].c[o]),
                        "joint {j} order {o} at t = {t}: {} not in {:?}",
                        p[j].c[o],
                        boxed[j].c[o]
                    );
                }
            }
        }
    }

    #[test]
    fn sinusoid_bounds_are_the_amplitude_times_the_frequency() {
        // One joint: sup |q'| = A w exactly, sup |q''| = A w^2.
        let r = Analytic::<1>::Sinusoid {
            offset: VecN::<1>::new(0.3),
            amplitude: VecN::<1>::new(0.5),
            frequency_hz: VecN::<1>::new(1.5),
            phase: VecN::<1>::new(0.2),
        };
        let w = std::f64::consts::TAU * 1.5;
        let v = sup_norm(&r, Derivative::Velocity, 0.0, 2.0).unwrap();
        assert!(v.upper >= 0.5 * w && v.upper <= 0.5 * w * (1.0 + 2.0 * REL_TOL));
        let a = sup_norm(&r, Derivative::Acceleration, 0.0, 2.0).unwrap();
        assert!(a.upper >= 0.5 * w * w && a.upper <= 0.5 * w * w * (1.0 + 2.0 * REL_TOL));
    }

    #[test]
    fn quintic_bounds_are_the_polynomial_extremes() {
        // s' peaks at tau = 1/2 with 15/8, s'' at tau = (3 -+ sqrt 3)/6 with 10 sqrt(3)/3.
        let r = Analytic::<2>::Quintic {
            start: VecN::<2>::new(0.0, 1.0),
            goal: VecN::<2>::new(3.0, -3.0),
            t_start: 0.5,
            duration: 2.0,
        };
        let delta = (9.0f64 + 16.0).sqrt();
        let v = sup_norm(&r, Derivative::Velocity, 0.0, 5.0).unwrap();
        let want = delta * 15.0 / 8.0 / 2.0;
        assert!(
            v.upper >= want && v.upper <= want * (1.0 + 2.0 * REL_TOL),
            "{v:?} vs {want}"
        );
        let a = sup_norm(&r, Derivative::Acceleration, 0.0, 5.0).unwrap();
        let want = delta * 10.0 * 3f64.sqrt() / 3.0 / 4.0;
        assert!(
            a.upper >= want && a.upper <= want * (1.0 + 2.0 * REL_TOL),
            "{a:?} vs {want}"
        );
    }
}
