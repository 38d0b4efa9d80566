//! The linear algebra of the implicit integrators ([`crate::bdf`], [`crate::radau`]): the Jacobian of the
//! right-hand side by forward differences, and the LU factors of `I - c J` for a real `c` ([`RealLu`]) or a complex
//! one ([`ComplexLu`]), with partial pivoting. When the state is `y = (q, v)` with `q' = v` (the first half of the
//! Jacobian's rows exactly `[0 | 1]`, as for an arm), `J = [[0, 1], [A, B]]` and the system
//! `(I - c J) (x, y) = (b1, b2)` reduces to half the size: `(1 - c B - c^2 A) y = b2 + c A b1`, `x = b1 + c y`, an
//! eighth of the factorisation's work. The buffers are sized on the first call of a run and reused: nothing
//! allocates afterwards. Also [`Trial`], the test by which `auto` hands a run back to Dormand-Prince.

use crate::ode::{AdaptiveOptions, OdeState, OdeSystem};

/// The options of the implicit integrators ([`crate::bdf::Bdf`], [`crate::radau::Radau`]); their own field is
/// [`AdaptiveOptions::give_up`].
pub type ImplicitOptions = AdaptiveOptions;

/// `J = df/dy` (row-major, `n x n`) at one point.
#[derive(Debug, Clone, Default)]
pub(crate) struct Jacobian {
    pub(crate) n: usize,
    pub(crate) jac: Vec<f64>,
    /// `Some(m)` when `n = 2 m` and the first `m` rows are exactly `[0 | 1]` (`y = (q, v)` with `q' = v`).
    second_order: Option<usize>,
}

impl Jacobian {
    /// Sizes the buffer for states of `n` components; `true` when it was resized (its entries are then zero).
    pub(crate) fn ensure(&mut self, n: usize) -> bool {
        if self.n == n && self.jac.len() == n * n {
            return false;
        }
        self.n = n;
        self.jac = vec![0.0; n * n];
        self.second_order = None;
        true
    }

    /// `J` at `(t, y)` by forward differences (`f0 = f(t, y)`): `n` evaluations of `sys`, returned. (A component
    /// copied from the state, as `q' = v`, gives an entry of exactly 1: its difference is the perturbation itself.)
    pub(crate) fn fill<S: OdeState, F: OdeSystem<S>>(
        &mut self,
        sys: &mut F,
        t: f64,
        y: &S,
        f0: &S,
    ) -> usize {
        let n = y.dim();
        for j in 0..n {
            let yj = y.get(j);
            let delta = f64::EPSILON.sqrt() * yj.abs().max(1.0);
            let mut yp = *y;
            yp.set(j, yj + delta);
            let delta = yp.get(j) - yj;
            let fp = sys.derivative(t, &yp);
            for i in 0..n {
                self.jac[i * n + j] = (fp.get(i) - f0.get(i)) / delta;
            }
        }
        self.detect_second_order();
        n
    }

    /// Sets whether the first half of the rows is exactly `[0 | 1]`.
    fn detect_second_order(&mut self) {
        let (n, m) = (self.n, self.n / 2);
        let kinematic = n % 2 == 0
            && (0..m)
                .all(|i| (0..n).all(|j| self.jac[i * n + j] == if j == m + i { 1.0 } else { 0.0 }));
        self.second_order = kinematic.then_some(m);
    }
}

/// The field of an LU factorisation: `f64` or [`Cx`].
trait Scalar: Copy + Default {
    fn of(x: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    /// `|x|^2`, for pivoting.
    fn abs2(self) -> f64;
}

impl Scalar for f64 {
    fn of(x: f64) -> Self {
        x
    }
    fn add(self, o: Self) -> Self {
        self + o
    }
    fn sub(self, o: Self) -> Self {
        self - o
    }
    fn mul(self, o: Self) -> Self {
        self * o
    }
    fn div(self, o: Self) -> Self {
        self / o
    }
    fn abs2(self) -> f64 {
        self * self
    }
}

/// A complex number `(re, im)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Cx(f64, f64);

impl Scalar for Cx {
    fn of(x: f64) -> Self {
        Cx(x, 0.0)
    }
    fn add(self, o: Cx) -> Cx {
        Cx(self.0 + o.0, self.1 + o.1)
    }
    fn sub(self, o: Cx) -> Cx {
        Cx(self.0 - o.0, self.1 - o.1)
    }
    fn mul(self, o: Cx) -> Cx {
        Cx(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: Cx) -> Cx {
        let d = o.0 * o.0 + o.1 * o.1;
        Cx(
            (self.0 * o.0 + self.1 * o.1) / d,
            (self.1 * o.0 - self.0 * o.1) / d,
        )
    }
    fn abs2(self) -> f64 {
        self.0 * self.0 + self.1 * self.1
    }
}

/// The LU factors (row-major, with the row permutation) of `I - c J`, or of `1 - c B - c^2 A` when the Jacobian
/// is second-order (the module documentation), and the scratch space of a solve.
#[derive(Debug, Clone, Default)]
struct Lu<T> {
    /// The size of the factored matrix (`n`, or `m = n / 2` reduced).
    size: usize,
    lu: Vec<T>,
    perm: Vec<usize>,
    /// Reduced: `c` and the block `A` (`m x m`).
    reduced: Option<T>,
    a: Vec<T>,
    work: Vec<T>,
}

impl<T: Scalar> Lu<T> {
    /// Factors for `c`; `false` when the matrix is singular or not finite.
    #[inline]
    fn factor(&mut self, jac: &Jacobian, c: T) -> bool {
        // As in `solve`: fixed loop lengths for the small factored sizes, the same operations in the same order.
        match jac.second_order.unwrap_or(jac.n) {
            1 => self.factor_sized::<1>(jac, c),
            2 => self.factor_sized::<2>(jac, c),
            3 => self.factor_sized::<3>(jac, c),
            4 => self.factor_sized::<4>(jac, c),
            _ => self.factor_sized::<0>(jac, c),
        }
    }

    /// [`Lu::factor`] for a factored size of `S` (`S = 0`: any size).
    #[inline]
    fn factor_sized<const S: usize>(&mut self, jac: &Jacobian, c: T) -> bool {
        let n = jac.n;
        let at = |i: usize, j: usize| T::of(jac.jac[i * n + j]);
        let one = |i: usize, j: usize| T::of(if i == j { 1.0 } else { 0.0 });
        let size = if S == 0 {
            jac.second_order.unwrap_or(n)
        } else {
            S
        };
        self.size = size;
        self.lu.resize(size * size, T::default());
        self.perm.resize(size, 0);
        self.work.resize(3 * n, T::default());
        match jac.second_order {
            Some(_) => {
                let m = size;
                self.a.resize(m * m, T::default());
                let cc = c.mul(c);
                for i in 0..m {
                    for j in 0..m {
                        let (a, b) = (at(m + i, j), at(m + i, m + j));
                        self.a[i * m + j] = a;
                        self.lu[i * m + j] = one(i, j).sub(c.mul(b)).sub(cc.mul(a));
                    }
                }
                self.reduced = Some(c);
            }
            None => {
                let n = size;
                for i in 0..n {
                    for j in 0..n {
                        self.lu[i * n + j] = one(i, j).sub(c.mul(at(i, j)));
                    }
                }
                self.reduced = None;
            }
        }
        let (a, n) = (&mut self.lu, size);
        for (i, p) in self.perm.iter_mut().enumerate() {
            *p = i;
        }
        for col in 0..n {
            let p = (col..n)
                .max_by(|&x, &y| a[x * n + col].abs2().total_cmp(&a[y * n + col].abs2()))
                .unwrap_or(col);
            let pivot_size = a[p * n + col].abs2();
            if !(pivot_size > 0.0) || !pivot_size.is_finite() {
                return false;
            }
            if p != col {
                for j in 0..n {
                    a.swap(p * n + j, col * n + j);
                }
                self.perm.swap(p, col);
            }
            let pivot = a[col * n + col];
            for r in col + 1..n {
                let l = a[r * n + col].div(pivot);
                a[r * n + col] = l;
                for j in col + 1..n {
                    a[r * n + j] = a[r * n + j].sub(l.mul(a[col * n + j]));
                }
            }
        }
        true
    }

    /// Solves `(I - c J) x = b` (`b(i)`, `i < n`); the solution is `self.work[..n]`.
    #[inline]
    fn solve(&mut self, n: usize, b: impl Fn(usize) -> T) {
        // The factored sizes of arms of up to four joints (reduced) get loops of fixed length, unrolled: the same
        // operations in the same order, without the loop and bounds-check overhead that is most of a small solve.
        match self.size {
            1 => self.solve_sized::<1>(n, b),
            2 => self.solve_sized::<2>(n, b),
            3 => self.solve_sized::<3>(n, b),
            4 => self.solve_sized::<4>(n, b),
            _ => self.solve_sized::<0>(n, b),
        }
    }

    /// [`Lu::solve`] for a factored size of `S` (`S = 0`: any size, read from `self.size`).
    #[inline]
    fn solve_sized<const S: usize>(&mut self, n: usize, b: impl Fn(usize) -> T) {
        let size = if S == 0 { self.size } else { S };
        let (lu, perm) = (&self.lu[..size * size], &self.perm[..size]);
        let (x, rest) = self.work.split_at_mut(n);
        let (bb, r) = rest.split_at_mut(n);
        for (i, v) in bb.iter_mut().enumerate() {
            *v = b(i);
        }
        // The right-hand side of the factored system.
        let r: &[T] = match self.reduced {
            Some(c) => {
                let m = size;
                for i in 0..m {
                    let row = &self.a[i * m..(i + 1) * m];
                    let s = row
                        .iter()
                        .zip(&bb[..m])
                        .fold(T::default(), |s, (a, b)| s.add(a.mul(*b)));
                    r[i] = bb[m + i].add(c.mul(s));
                }
                &r[..m]
            }
            None => bb,
        };
        // Forward substitution with the row permutation, then backward, into the last `size` entries of x.
        let y = &mut x[n - size..];
        for i in 0..size {
            let mut s = r[perm[i]];
            for j in 0..i {
                s = s.sub(lu[i * size + j].mul(y[j]));
            }
            y[i] = s;
        }
        for i in (0..size).rev() {
            let mut s = y[i];
            for j in i + 1..size {
                s = s.sub(lu[i * size + j].mul(y[j]));
            }
            y[i] = s.div(lu[i * size + i]);
        }
        if let Some(c) = self.reduced {
            let m = size;
            for i in 0..m {
                x[i] = bb[i].add(c.mul(x[m + i]));
            }
        }
    }
}

/// The LU factors of `I - c J` for a real `c`.
#[derive(Debug, Clone, Default)]
pub(crate) struct RealLu(Lu<f64>);

impl RealLu {
    /// Factors `I - c J`; `false` when it is singular or not finite.
    pub(crate) fn factor(&mut self, jac: &Jacobian, c: f64) -> bool {
        self.0.factor(jac, c)
    }

    /// Solves `(I - c J) x = b` with the factors.
    pub(crate) fn solve<S: OdeState>(&mut self, b: &S) -> S {
        let n = b.dim();
        self.0.solve(n, |i| b.get(i));
        let mut x = *b;
        for (i, xi) in self.0.work[..n].iter().enumerate() {
            x.set(i, *xi);
        }
        x
    }
}

/// The LU factors of `I - c J` for a complex `c`.
#[derive(Debug, Clone, Default)]
pub(crate) struct ComplexLu(Lu<Cx>);

impl ComplexLu {
    /// Factors `I - c J` with `c = (re, im)`; `false` when it is singular or not finite.
    pub(crate) fn factor(&mut self, jac: &Jacobian, (cr, ci): (f64, f64)) -> bool {
        self.0.factor(jac, Cx(cr, ci))
    }

    /// Solves `(I - c J) (x_re + i x_im) = b_re + i b_im` with the factors: `(x_re, x_im)`.
    pub(crate) fn solve<S: OdeState>(&mut self, b_re: &S, b_im: &S) -> (S, S) {
        let n = b_re.dim();
        self.0.solve(n, |i| Cx(b_re.get(i), b_im.get(i)));
        let (mut xr, mut xi) = (*b_re, *b_im);
        for (i, x) in self.0.work[..n].iter().enumerate() {
            xr.set(i, x.0);
            xi.set(i, x.1);
        }
        (xr, xi)
    }
}

/// What a simplified Newton iteration does after an update of size `norm` ([`NewtonRate::judge`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum NewtonStep {
    /// Diverging, not finite, or too slow to converge in the iterations left: give up before applying it.
    Diverges,
    /// Apply it and stop: converged, at this contraction rate (0 when the first update is already zero).
    Converged(f64),
    /// Apply it and iterate again.
    Continue,
}

/// Shampine and Reichelt's test on a simplified Newton iteration of at most `max_iter` iterations: the contraction
/// rate `rate = norm / norm_old` predicts the remaining error `rate / (1 - rate) norm`, which must fall below `tol`.
pub(crate) struct NewtonRate {
    max_iter: usize,
    tol: f64,
    norm_old: f64,
}

impl NewtonRate {
    pub(crate) fn new(max_iter: usize, tol: f64) -> Self {
        Self {
            max_iter,
            tol,
            norm_old: f64::NAN,
        }
    }

    /// The verdict on iteration `it` (from 0), whose update has the error norm `norm`.
    pub(crate) fn judge(&mut self, it: usize, norm: f64) -> NewtonStep {
        let rate = norm / self.norm_old;
        let has_rate = self.norm_old.is_finite();
        self.norm_old = norm;
        if !norm.is_finite()
            || (has_rate
                && (rate >= 1.0
                    || rate.powi((self.max_iter - it) as i32) / (1.0 - rate) * norm > self.tol))
        {
            NewtonStep::Diverges
        } else if norm == 0.0 || (has_rate && rate / (1.0 - rate) * norm < self.tol) {
            NewtonStep::Converged(if has_rate { rate } else { 0.0 })
        } else {
            NewtonStep::Continue
        }
    }
}

/// The trial of an implicit method under `auto` ([`ImplicitOptions::give_up`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Trial {
    n: usize,
    h_least: f64,
    /// The start of the judged half.
    t_half: f64,
}

impl Trial {
    /// The trial of a call starting at `t0`, if the options ask for one.
    pub(crate) fn new(give_up: Option<(usize, f64)>, t0: f64) -> Option<Self> {
        give_up.map(|(n, h_least)| Self {
            n,
            h_least,
            t_half: t0,
        })
    }

    /// After the call's `done`-th accepted step, ending at `t` (before the call's end `t1`): `Some(mean step)` when
    /// the method gives up here.
    pub(crate) fn judge(&mut self, done: usize, t: f64, t1: f64) -> Option<f64> {
        if done == self.n / 2 {
            self.t_half = t;
        }
        let mean = (t - self.t_half) / (self.n - self.n / 2) as f64;
        (done == self.n && mean < self.h_least && t < t1).then_some(mean)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::test_state::Arr;
    type S4 = Arr<4>;

    /// Rounding of a 4 x 4 solve with entries of order 1e3.
    const SOLVE_TOL: f64 = 1e-10;

    /// `(I - c J) x` for a real or complex `c = (cr, ci)` and `x = xr + i xi`.
    fn apply(jac: &Jacobian, (cr, ci): (f64, f64), xr: &S4, xi: &S4) -> (S4, S4) {
        let (mut yr, mut yi) = (*xr, *xi);
        for i in 0..4 {
            let (mut jr, mut ji) = (0.0, 0.0);
            for j in 0..4 {
                jr += jac.jac[i * 4 + j] * xr.0[j];
                ji += jac.jac[i * 4 + j] * xi.0[j];
            }
            yr.0[i] -= cr * jr - ci * ji;
            yi.0[i] -= cr * ji + ci * jr;
        }
        (yr, yi)
    }

    /// The reduced solve of a second-order Jacobian (an arm's `[[0, 1], [A, B]]`, with a stiff `B`) and the full
    /// one of a general Jacobian both leave residuals at rounding level, real and complex.
    #[test]
    fn reduced_and_full_solves_solve() {
        let second_order = [
            0.0, 0.0, 1.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, //
            -800.0, 120.0, -1900.0, 300.0, //
            90.0, -600.0, 250.0, -1500.0,
        ];
        for (entries, reduced) in [
            (second_order, true),
            (
                {
                    let mut general = second_order;
                    general[1] = 1e-9;
                    general
                },
                false,
            ),
        ] {
            let mut jac = Jacobian::default();
            jac.ensure(4);
            jac.jac.copy_from_slice(&entries);
            jac.detect_second_order();
            assert_eq!(jac.second_order.is_some(), reduced);
            let (b, bi) = (Arr([0.3, -1.2, 2.5, 0.7]), Arr([1.0, 0.2, -0.4, 0.9]));
            let c = 2.7e-3;
            let mut real = RealLu::default();
            assert!(real.factor(&jac, c));
            let x = real.solve(&b);
            let (r, _) = apply(&jac, (c, 0.0), &x, &Arr([0.0; 4]));
            assert!(r.add_scaled(-1.0, &b).max_abs() < SOLVE_TOL, "{r:?} {b:?}");
            let cc = (1.1e-3, -1.3e-3);
            let mut complex = ComplexLu::default();
            assert!(complex.factor(&jac, cc));
            let (xr, xi) = complex.solve(&b, &bi);
            let (rr, ri) = apply(&jac, cc, &xr, &xi);
            assert!(rr.add_scaled(-1.0, &b).max_abs() < SOLVE_TOL, "{rr:?}");
            assert!(ri.add_scaled(-1.0, &bi).max_abs() < SOLVE_TOL, "{ri:?}");
        }
    }
}
