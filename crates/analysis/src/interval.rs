//! Outward-rounded interval arithmetic, forward-mode derivatives and degree-2 Taylor models, for rigorous bounds on
//! model quantities over boxes of joint angles (docs/theory.md §8.1, "RIGOROUS by interval arithmetic").
//!
//! [`Interval`] encloses every real result of an operation on its operands: each bound of a sum or product is
//! rounded to nearest and then moved outwards by at least one ulp, which covers the half-ulp error of IEEE-754
//! rounding. `sin`
//! and `cos` take the library's values at the end points, widened by [`TRIG_MARGIN`] (far more than the library's
//! error), and the extrema that fall inside the interval. [`Jet`] carries a value and `D` partial derivatives in any
//! [`Num`], so `Jet<Interval, D>` encloses a function and its gradient over a box at once. [`Taylor2`] keeps a
//! function's value, linear and quadratic dependence on the box coordinates as floating-point coefficients and
//! encloses the rest (higher orders and every rounding error) in a remainder.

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

/// Inflates a sum or product of non-negative terms (a remainder bound) past the rounding of its computation: a
/// relative `64 eps` covers the round-to-nearest error of up to 64 operations (`gamma_k = k u / (1 - k u)`,
/// `u = eps / 2`), and `f64::MIN_POSITIVE` the absolute error of any underflow.
#[inline(always)]
fn up_bound(x: f64) -> f64 {
    x * (1.0 + 64.0 * f64::EPSILON) + f64::MIN_POSITIVE
}

/// `sum |x|` of a slice.
#[inline(always)]
fn abs_sum(x: &[f64]) -> f64 {
    x.iter().map(|v| v.abs()).sum()
}

/// A degree-2 Taylor model `c + sum_l a_l e_l + sum_{l <= k} b_lk e_l e_k + [-r, r]` over `D` noise symbols
/// `e_l in [-1, 1]`: the value, linear and quadratic dependence of a result on the box coordinates are kept exactly
/// (in floating point), so that what depends on a coordinate in several places cancels to second order, and
/// everything of third order and above goes into the remainder `r`. Rigorous: each operation adds to `r` bounds of
/// the terms it drops (with `|e_l| <= 1`, `|e_l e_k e_m| <= 1`) and of the rounding errors of its coefficients (at
/// most `k eps` relative for an expression of `k` roundings); remainders are rounded up. A box coordinate
/// `q_l in [c_l - w_l, c_l + w_l]` is [`Taylor2::var`]`(c_l, w_l, l)`. Only `b[l][k]` with `l <= k` are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taylor2<const D: usize> {
    /// The centre value.
    pub c: f64,
    /// The linear coefficients.
    pub a: [f64; D],
    /// The quadratic coefficients (`b[l][k]`, `l <= k`; the rest is zero).
    pub b: [[f64; D]; D],
    /// The radius of the remainder (non-negative).
    pub r: f64,
}

impl<const D: usize> Taylor2<D> {
    /// The box coordinate `centre + half_width e_k` (exact).
    pub fn var(centre: f64, half_width: f64, k: usize) -> Self {
        let mut t = Self::cst(centre);
        t.a[k] = half_width;
        t
    }

    /// `(sum |a_l|, sum |b_lk|)`: bounds of the linear and the quadratic part over the box (rounded up).
    fn parts(&self) -> (f64, f64) {
        (
            up_bound(abs_sum(&self.a)),
            up_bound(self.b.iter().map(|row| abs_sum(row)).sum::<f64>()),
        )
    }

    /// The sum of the magnitudes of every coefficient, rounded up (for rounding-error bounds).
    pub(crate) fn coef_mass(&self) -> f64 {
        let (l, q) = self.parts();
        self.c.abs() + l + q
    }

    /// Elementwise `f(self, o)` of the coefficients (a sum or difference), with one rounding each.
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut t = Self {
            c: f(self.c, o.c),
            a: std::array::from_fn(|l| f(self.a[l], o.a[l])),
            b: std::array::from_fn(|l| std::array::from_fn(|k| f(self.b[l][k], o.b[l][k]))),
            r: 0.0,
        };
        t.r = up_bound(self.r + o.r + f64::EPSILON * t.coef_mass());
        t
    }
}

impl<const D: usize> Add for Taylor2<D> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        self.zip(o, |x, y| x + y)
    }
}

impl<const D: usize> Sub for Taylor2<D> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        self.zip(o, |x, y| x - y)
    }
}

impl<const D: usize> Neg for Taylor2<D> {
    type Output = Self;
    fn neg(self) -> Self {
        Self {
            c: -self.c,
            a: self.a.map(|x| -x),
            b: self.b.map(|row| row.map(|x| -x)),
            r: self.r,
        }
    }
}

impl<const D: usize> Mul for Taylor2<D> {
    type Output = Self;
    // (c1 + L1 + Q1 + R1)(c2 + L2 + Q2 + R2): c1 c2, c1 L2 + c2 L1 and c1 Q2 + c2 Q1 + L1 L2 are kept; the third-
    // and fourth-order L1 Q2 + Q1 L2 + Q1 Q2 and the remainder products go into r.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn mul(self, o: Self) -> Self {
        let (l1, q1) = self.parts();
        let (l2, q2) = o.parts();
        let (c1, c2) = (self.c, o.c);
        let mut t = Self {
            c: c1 * c2,
            a: std::array::from_fn(|l| c1 * o.a[l] + c2 * self.a[l]),
            b: [[0.0; D]; D],
            r: 0.0,
        };
        // Rounding: one for c, three for each a_l, five for each b_lk, of the magnitudes of their terms.
        let mut err = (c1 * c2).abs();
        for l in 0..D {
            err += 3.0 * ((c1 * o.a[l]).abs() + (c2 * self.a[l]).abs());
            for k in l..D {
                let cross = if l == k {
                    self.a[l] * o.a[l]
                } else {
                    self.a[l] * o.a[k] + self.a[k] * o.a[l]
                };
                t.b[l][k] = c1 * o.b[l][k] + c2 * self.b[l][k] + cross;
                err += 5.0
                    * ((c1 * o.b[l][k]).abs()
                        + (c2 * self.b[l][k]).abs()
                        + (self.a[l] * o.a[k]).abs()
                        + (self.a[k] * o.a[l]).abs());
            }
        }
        let dropped = l1 * q2 + q1 * l2 + q1 * q2;
        let rem = (c1.abs() + l1 + q1 + self.r) * o.r + (c2.abs() + l2 + q2) * self.r;
        t.r = up_bound(dropped + rem + f64::EPSILON * err);
        t
    }
}

impl<const D: usize> Num for Taylor2<D> {
    fn cst(x: f64) -> Self {
        Self {
            c: x,
            a: [0.0; D],
            b: [[0.0; D]; D],
            r: 0.0,
        }
    }

    /// With `t = L + Q + R` the deviation from the centre (`|t| <= rho`):
    /// `sin(c + t) = sin c + cos c t - sin c t^2 / 2 + R3`, `|R3| <= rho^3 / 6`, and `t^2 = L L + [...]` with
    /// `|t^2 - L L| <= (|Q| + r)(2 |L| + |Q| + r)`; likewise `cos(c + t) = cos c - sin c t - cos c t^2 / 2 + R3`. The
    /// library's `sin c`, `cos c` are off by at most [`TRIG_MARGIN`], times `1 + rho + rho^2` through the
    /// coefficients. A wide argument (`rho >= 1`) gives the unit interval.
    fn sin_cos(self) -> (Self, Self) {
        let (l, q) = self.parts();
        let rho = up_bound(l + q + self.r);
        if !(rho < 1.0 && self.c.is_finite()) {
            let mut unit = Self::cst(0.0);
            unit.r = 1.0;
            return (unit, unit);
        }
        let (s, co) = self.c.sin_cos();
        let square_rest = up_bound((q + self.r) * (2.0 * l + q + self.r));
        let third = up_bound(rho * rho * rho / 6.0);
        let lib = TRIG_MARGIN * (1.0 + rho + rho * rho);
        // value + slope t - (value / 2) t^2, for (sin, cos) = (s, co) with slopes (co, -s).
        let part = |value: f64, slope: f64| {
            let half = -0.5 * value;
            let mut t = Self {
                c: value,
                a: self.a.map(|x| slope * x),
                b: [[0.0; D]; D],
                r: 0.0,
            };
            for i in 0..D {
                for k in i..D {
                    let sq = if i == k {
                        self.a[i] * self.a[i]
                    } else {
                        2.0 * self.a[i] * self.a[k]
                    };
                    t.b[i][k] = slope * self.b[i][k] + half * sq;
                }
            }
            let rem = slope.abs() * self.r + half.abs() * square_rest + third + lib;
            t.r = up_bound(rem + 4.0 * f64::EPSILON * t.coef_mass());
            t
        };
        (part(s, co), part(co, -s))
    }

    fn scale(self, x: f64) -> Self {
        let mut t = Self {
            c: self.c * x,
            a: self.a.map(|y| y * x),
            b: self.b.map(|row| row.map(|y| y * x)),
            r: 0.0,
        };
        t.r = up_bound(self.r * x.abs() + f64::EPSILON * t.coef_mass());
        t
    }
}
