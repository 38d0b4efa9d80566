//! Outward-rounded interval arithmetic and forward-mode derivatives, for rigorous bounds on model quantities over
//! boxes of joint angles (docs/theory.md §8.1, "RIGOROUS by interval arithmetic").
//!
//! [`Interval`] encloses every real result of an operation on its operands: each bound of a sum or product is
//! rounded to nearest and then moved outwards by at least one ulp, which covers the half-ulp error of IEEE-754
//! rounding. `sin`
//! and `cos` take the library's values at the end points, widened by [`TRIG_MARGIN`] (far more than the library's
//! error), and the extrema that fall inside the interval. [`Jet`] carries a value and `D` partial derivatives in any
//! [`Num`], so `Jet<Interval, D>` encloses a function and its gradient over a box at once.

use std::ops::{Add, Mul, Neg, Sub};

/// Absolute widening of interval `sin`/`cos` end-point values (the C library's error is below 1 ulp, 1.1e-16).
pub const TRIG_MARGIN: f64 = 1e-15;

/// The scalar operations the generic model algorithms use.
pub trait Num:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// The constant `x`.
    fn cst(x: f64) -> Self;
    /// `(sin self, cos self)`.
    fn sin_cos(self) -> (Self, Self);
    /// `self * x` for a constant `x`.
    fn scale(self, x: f64) -> Self {
        self * Self::cst(x)
    }
}

impl Num for f64 {
    fn cst(x: f64) -> Self {
        x
    }
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    fn scale(self, x: f64) -> Self {
        self * x
    }
}

/// The closed interval `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

impl Interval {
    /// `[lo, hi]` (the caller guarantees `lo <= hi`).
    pub fn new(lo: f64, hi: f64) -> Self {
        debug_assert!(lo <= hi || lo.is_nan() || hi.is_nan());
        Self { lo, hi }
    }

    /// The degenerate interval `[x, x]`.
    pub fn point(x: f64) -> Self {
        Self { lo: x, hi: x }
    }

    /// `[-r, r]`.
    pub fn symmetric(r: f64) -> Self {
        Self { lo: -r, hi: r }
    }

    /// The midpoint (rounded; use [`Interval::radius`] about it for enclosures).
    pub fn mid(self) -> f64 {
        0.5 * self.lo + 0.5 * self.hi
    }

    /// An upper bound of `max(hi - mid, mid - lo)`.
    pub fn radius(self) -> f64 {
        let m = self.mid();
        (self.hi - m).max(m - self.lo).next_up()
    }

    /// `max(|lo|, |hi|)`, the largest magnitude in the interval.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// The intersection with `o`, when both are known to contain the same value (so it is never empty; if rounding
    /// or a bug made them disjoint, the hull is returned instead).
    pub fn meet(self, o: Interval) -> Interval {
        let (lo, hi) = (self.lo.max(o.lo), self.hi.min(o.hi));
        if lo <= hi {
            Interval { lo, hi }
        } else {
            // Two valid enclosures of one value always overlap; should they not, keep the hull (never less safe).
            Interval {
                lo: self.lo.min(o.lo),
                hi: self.hi.max(o.hi),
            }
        }
    }

    /// Whether `x` lies in the interval.
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// `x` moved down past the rounding error of the operation that produced it: `|x| 2^-52` is at least one ulp of a
/// normal `x` (so the sum, even rounded, lands at or below `x - 1 ulp`) and the smallest subnormal covers the
/// absolute error below the normal range. Branch-free, unlike `f64::next_down`.
#[inline(always)]
fn down(x: f64) -> f64 {
    x - (x.abs() * f64::EPSILON + 5e-324)
}

/// `x` moved up past the rounding error, as [`down`].
#[inline(always)]
fn up(x: f64) -> f64 {
    x + (x.abs() * f64::EPSILON + 5e-324)
}

impl Add for Interval {
    type Output = Interval;
    #[inline]
    fn add(self, o: Interval) -> Interval {
        Interval {
            lo: down(self.lo + o.lo),
            hi: up(self.hi + o.hi),
        }
    }
}

impl Sub for Interval {
    type Output = Interval;
    #[inline]
    fn sub(self, o: Interval) -> Interval {
        Interval {
            lo: down(self.lo - o.hi),
            hi: up(self.hi - o.lo),
        }
    }
}

impl Neg for Interval {
    type Output = Interval;
    fn neg(self) -> Interval {
        Interval {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

impl Mul for Interval {
    type Output = Interval;
    #[inline]
    fn mul(self, o: Interval) -> Interval {
        let (a, b, c, d) = (
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        );
        Interval {
            lo: down(a.min(b).min(c.min(d))),
            hi: up(a.max(b).max(c.max(d))),
        }
    }
}

/// Whether `[a, b]` contains a point `phase + 2 pi k` (conservative: a near miss counts as a hit).
fn hits(a: f64, b: f64, phase: f64) -> bool {
    let tau = std::f64::consts::TAU;
    let k = ((a - phase) / tau).ceil() - 1.0;
    // Check the two candidates around `a`; the slack covers rounding of `phase + 2 pi k`.
    [k, k + 1.0, k + 2.0].iter().any(|&k| {
        let x = phase + tau * k;
        x >= a - 1e-9 && x <= b + 1e-9
    })
}

impl Num for Interval {
    fn cst(x: f64) -> Self {
        Interval::point(x)
    }

    fn sin_cos(self) -> (Self, Self) {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (a, b) = (self.lo, self.hi);
        if !(a.is_finite() && b.is_finite()) || b - a >= std::f64::consts::TAU {
            let unit = Interval::new(-1.0, 1.0);
            return (unit, unit);
        }
        let (sa, ca) = a.sin_cos();
        let (sb, cb) = b.sin_cos();
        let range = |fa: f64, fb: f64, max_at: f64, min_at: f64| {
            let hi = if hits(a, b, max_at) {
                1.0
            } else {
                (fa.max(fb) + TRIG_MARGIN).min(1.0)
            };
            let lo = if hits(a, b, min_at) {
                -1.0
            } else {
                (fa.min(fb) - TRIG_MARGIN).max(-1.0)
            };
            Interval::new(lo, hi)
        };
        (range(sa, sb, FRAC_PI_2, -FRAC_PI_2), range(ca, cb, 0.0, PI))
    }
}

/// A value and its `D` partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jet<T, const D: usize> {
    /// The value.
    pub v: T,
    /// The partial derivatives.
    pub d: [T; D],
}

impl<T: Num, const D: usize> Jet<T, D> {
    /// The independent variable `k` at `x` (derivative 1 along `k`, 0 along the others).
    pub fn var(x: T, k: usize) -> Self {
        let mut d = [T::cst(0.0); D];
        d[k] = T::cst(1.0);
        Self { v: x, d }
    }
}

impl<T: Num, const D: usize> Add for Jet<T, D> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            v: self.v + o.v,
            d: std::array::from_fn(|k| self.d[k] + o.d[k]),
        }
    }
}

impl<T: Num, const D: usize> Sub for Jet<T, D> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            v: self.v - o.v,
            d: std::array::from_fn(|k| self.d[k] - o.d[k]),
        }
    }
}

impl<T: Num, const D: usize> Neg for Jet<T, D> {
    type Output = Self;
    fn neg(self) -> Self {
        Self {
            v: -self.v,
            d: self.d.map(|x| -x),
        }
    }
}

impl<T: Num, const D: usize> Mul for Jet<T, D> {
    type Output = Self;
    // The product rule adds.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn mul(self, o: Self) -> Self {
        Self {
            v: self.v * o.v,
            d: std::array::from_fn(|k| self.v * o.d[k] + self.d[k] * o.v),
        }
    }
}

impl<T: Num, const D: usize> Num for Jet<T, D> {
    fn cst(x: f64) -> Self {
        Self {
            v: T::cst(x),
            d: [T::cst(0.0); D],
        }
    }

    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (
            Self {
                v: s,
                d: self.d.map(|x| c * x),
            },
            Self {
                v: c,
                d: self.d.map(|x| -(s * x)),
            },
        )
    }

    fn scale(self, x: f64) -> Self {
        Self {
            v: self.v.scale(x),
            d: self.d.map(|y| y.scale(x)),
        }
    }
}
