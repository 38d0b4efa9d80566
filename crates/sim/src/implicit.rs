//! The linear algebra of the implicit integrators ([`crate::bdf`], [`crate::radau`]): the Jacobian of the
//! right-hand side by forward differences, and the LU factors of `I - c J` for a real `c` ([`RealLu`]) or a complex
//! one ([`ComplexLu`]), with partial pivoting. The buffers are sized on the first call of a run and reused: nothing
//! allocates afterwards. Also [`Trial`], the test by which `auto` hands a run back to Dormand-Prince.

use crate::ode::{OdeState, OdeSystem};

/// `J = df/dy` (row-major, `n x n`) at one point.
#[derive(Debug, Clone, Default)]
pub(crate) struct Jacobian {
    pub(crate) n: usize,
    pub(crate) jac: Vec<f64>,
}

impl Jacobian {
    /// Sizes the buffer for states of `n` components; `true` when it was resized (its entries are then zero).
    pub(crate) fn ensure(&mut self, n: usize) -> bool {
        if self.n == n && self.jac.len() == n * n {
            return false;
        }
        self.n = n;
        self.jac = vec![0.0; n * n];
        true
    }

    /// `J` at `(t, y)` by forward differences (`f0 = f(t, y)`): `n` evaluations of `sys`, returned.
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
        n
    }
}

/// The LU factors of `I - c J` for a real `c` (row-major) and the row permutation.
#[derive(Debug, Clone, Default)]
pub(crate) struct RealLu {
    lu: Vec<f64>,
    perm: Vec<usize>,
}

impl RealLu {
    /// Factors `I - c J`; `false` when it is singular or not finite.
    pub(crate) fn factor(&mut self, jac: &Jacobian, c: f64) -> bool {
        let n = jac.n;
        self.lu.resize(n * n, 0.0);
        self.perm.resize(n, 0);
        let a = &mut self.lu;
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = if i == j { 1.0 } else { 0.0 } - c * jac.jac[i * n + j];
            }
            self.perm[i] = i;
        }
        for col in 0..n {
            let p = (col..n)
                .max_by(|&x, &y| a[x * n + col].abs().total_cmp(&a[y * n + col].abs()))
                .unwrap_or(col);
            if !(a[p * n + col].abs() > 0.0) || !a[p * n + col].is_finite() {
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
                let l = a[r * n + col] / pivot;
                a[r * n + col] = l;
                for j in col + 1..n {
                    a[r * n + j] -= l * a[col * n + j];
                }
            }
        }
        true
    }

    /// Solves `(I - c J) x = b` with the factors (forward substitution with the row permutation, then backward).
    pub(crate) fn solve<S: OdeState>(&self, b: &S) -> S {
        let n = b.dim();
        let a = &self.lu;
        let mut x = *b;
        for i in 0..n {
            let mut s = b.get(self.perm[i]);
            for j in 0..i {
                s -= a[i * n + j] * x.get(j);
            }
            x.set(i, s);
        }
        for i in (0..n).rev() {
            let mut s = x.get(i);
            for j in i + 1..n {
                s -= a[i * n + j] * x.get(j);
            }
            x.set(i, s / a[i * n + i]);
        }
        x
    }
}

/// A complex number `(re, im)`, for [`ComplexLu`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Cx(f64, f64);

impl Cx {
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
    fn sub(self, o: Cx) -> Cx {
        Cx(self.0 - o.0, self.1 - o.1)
    }
    fn abs2(self) -> f64 {
        self.0 * self.0 + self.1 * self.1
    }
}

/// The LU factors of `I - c J` for a complex `c` (row-major) and the row permutation.
#[derive(Debug, Clone, Default)]
pub(crate) struct ComplexLu {
    lu: Vec<Cx>,
    perm: Vec<usize>,
}

impl ComplexLu {
    /// Factors `I - c J` with `c = (re, im)`; `false` when it is singular or not finite.
    pub(crate) fn factor(&mut self, jac: &Jacobian, (cr, ci): (f64, f64)) -> bool {
        let n = jac.n;
        self.lu.resize(n * n, Cx::default());
        self.perm.resize(n, 0);
        let a = &mut self.lu;
        for i in 0..n {
            for j in 0..n {
                let x = jac.jac[i * n + j];
                a[i * n + j] = Cx(if i == j { 1.0 } else { 0.0 } - cr * x, -ci * x);
            }
            self.perm[i] = i;
        }
        for col in 0..n {
            let p = (col..n)
                .max_by(|&x, &y| a[x * n + col].abs2().total_cmp(&a[y * n + col].abs2()))
                .unwrap_or(col);
            let m = a[p * n + col].abs2();
            if !(m > 0.0) || !m.is_finite() {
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

    /// Solves `(I - c J) (x_re + i x_im) = b_re + i b_im` with the factors: `(x_re, x_im)`.
    pub(crate) fn solve<S: OdeState>(&self, b_re: &S, b_im: &S) -> (S, S) {
        let n = b_re.dim();
        let a = &self.lu;
        let (mut xr, mut xi) = (*b_re, *b_im);
        for i in 0..n {
            let p = self.perm[i];
            let mut s = Cx(b_re.get(p), b_im.get(p));
            for j in 0..i {
                s = s.sub(a[i * n + j].mul(Cx(xr.get(j), xi.get(j))));
            }
            xr.set(i, s.0);
            xi.set(i, s.1);
        }
        for i in (0..n).rev() {
            let mut s = Cx(xr.get(i), xi.get(i));
            for j in i + 1..n {
                s = s.sub(a[i * n + j].mul(Cx(xr.get(j), xi.get(j))));
            }
            let x = s.div(a[i * n + i]);
            xr.set(i, x.0);
            xi.set(i, x.1);
        }
        (xr, xi)
    }
}

/// The trial of an implicit method under `auto` (its `give_up` option `(n, h_least)`): the call stops after its
/// `n`-th accepted step when the last `n - n / 2` of them average less than `h_least` s. The first half is left out:
/// the method starts from a short step (and the NDF method from order 1) and needs some steps to reach its pace.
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
