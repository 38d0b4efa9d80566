//! The sampled loop's flow: the continuous loop and one sample of the held torque integrated by RK4, with its
//! tangent-linear Jacobians, and the simulated sampled loop settling onto its orbit.

use super::*;

impl<const N: usize, D: Dynamics<N>> SampledLoop<'_, N, D> {
    pub(super) fn ws(&self) -> Ws<D::Workspace> {
        Ws {
            plant: self.plant.workspace(),
            model: self.model.workspace(),
        }
    }

    pub(super) fn law(&self, ws: &mut Ws<D::Workspace>, t: f64, x: &DVector<f64>) -> VecN<N> {
        let (q, v) = split::<N>(x);
        let r = self.reference.sample(t);
        self.controller
            .torque(self.model, &mut ws.model, &q, &v, &r)
    }

    /// The plant from `x` over `[t, t + dt]` with the torque `u` held.
    pub(super) fn flow(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        dt: f64,
    ) -> DVector<f64> {
        let steps = (dt / FLOW_STEP).ceil().max(2.0) as usize;
        let h = dt / steps as f64;
        let (mut q, mut v) = split::<N>(x);
        let mut f = |q: &VecN<N>, v: &VecN<N>| self.plant.forward_dynamics(&mut ws.plant, q, v, u);
        for _ in 0..steps {
            let a1 = f(&q, &v);
            let (q2, v2) = (q + v * (h / 2.0), v + a1 * (h / 2.0));
            let a2 = f(&q2, &v2);
            let (q3, v3) = (q + v2 * (h / 2.0), v + a2 * (h / 2.0));
            let a3 = f(&q3, &v3);
            let (q4, v4) = (q + v3 * h, v + a3 * h);
            let a4 = f(&q4, &v4);
            q += (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
        join(&q, &v)
    }

    /// One sample `x_(k+1) = Phi(x_k, law(t_k, x_(k-d)))` from `x = x_k` with the delayed measurement `xm =
    /// x_(k-d)`: the next state and, when `jacobian` gives a relative difference step, `A = dPhi/dx` (the
    /// tangent-linear RK4 flow, [`Self::flow_tangent`]) and `BK = dPhi/du dlaw/dx` (the law's Jacobian by
    /// Richardson-extrapolated central differences).
    pub(super) fn sample(
        &self,
        ws: &mut Ws<D::Workspace>,
        t: f64,
        dt: f64,
        x: &DVector<f64>,
        xm: &DVector<f64>,
        jacobian: Option<f64>,
    ) -> (DVector<f64>, Option<SampleLinearisation>) {
        let n2 = 2 * N;
        let u = self.law(ws, t, xm);
        let next = self.flow(ws, x, &u, dt);
        let Some(step) = jacobian else {
            return (next, None);
        };
        let (a, b) = self.flow_tangent(ws, x, &u, dt, step);
        let law_at = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let tau = self.law(ws, t, y);
            DVector::from_column_slice(tau.as_slice())
        };
        let mut k = DMatrix::zeros(N, n2);
        for c in 0..n2 {
            let col = richardson(ws, xm, c, step * xm[c].abs().max(1.0), law_at);
            k.set_column(c, &col);
        }
        (next, Some((a, b * k)))
    }

    /// The plant's acceleration as a vector, and its Jacobians `(d acc / d (q, q'), d acc / d u)` at `x` with the
    /// torque `u` (Richardson-extrapolated central differences in the state, about 1e-13 relative; exact central
    /// differences in `u`, in which the acceleration is linear).
    pub(super) fn acc_jacobians(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        step: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let acc = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let (q, v) = split::<N>(y);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, u);
            DVector::from_column_slice(a.as_slice())
        };
        let mut jx = DMatrix::zeros(N, 2 * N);
        for c in 0..2 * N {
            let col = richardson(ws, x, c, step * x[c].abs().max(1.0), acc);
            jx.set_column(c, &col);
        }
        let (q, v) = split::<N>(x);
        let mut ju = DMatrix::zeros(N, N);
        for c in 0..N {
            let h = u[c].abs().max(1.0);
            let (mut up, mut un) = (*u, *u);
            up[c] += h;
            un[c] -= h;
            let ap = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &up);
            let an = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &un);
            for r in 0..N {
                ju[(r, c)] = (ap[r] - an[r]) / (2.0 * h);
            }
        }
        (jx, ju)
    }

    /// [`Self::flow`] differentiated: `(dPhi/dx, dPhi/du)` of the same RK4 steps, by the chain rule through every
    /// stage (the tangent-linear scheme), with the stage Jacobians of [`Self::acc_jacobians`].
    pub(super) fn flow_tangent(
        &self,
        ws: &mut Ws<D::Workspace>,
        x: &DVector<f64>,
        u: &VecN<N>,
        dt: f64,
        step: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let n2 = 2 * N;
        let steps = (dt / FLOW_STEP).ceil().max(2.0) as usize;
        let h = dt / steps as f64;
        let mut x = x.clone();
        let mut phi = DMatrix::<f64>::identity(n2, n2);
        let mut gam = DMatrix::<f64>::zeros(n2, N);
        // f(x) = [v; acc], J = [[0, I], [Jq, Jv]], Ju = [[0], [Ju]].
        let stage = |ws: &mut Ws<D::Workspace>, y: &DVector<f64>| {
            let (q, v) = split::<N>(y);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, u);
            let (jx, ju) = self.acc_jacobians(ws, y, u, step);
            let mut j = DMatrix::zeros(n2, n2);
            for i in 0..N {
                j[(i, N + i)] = 1.0;
            }
            j.view_mut((N, 0), (N, n2)).copy_from(&jx);
            let mut b = DMatrix::zeros(n2, N);
            b.view_mut((N, 0), (N, N)).copy_from(&ju);
            (join(&v, &a), j, b)
        };
        let eye = DMatrix::<f64>::identity(n2, n2);
        for _ in 0..steps {
            let (k1, j1, b1) = stage(ws, &x);
            let x2 = &x + &k1 * (h / 2.0);
            let (k2, j2, b2) = stage(ws, &x2);
            let x3 = &x + &k2 * (h / 2.0);
            let (k3, j3, b3) = stage(ws, &x3);
            let x4 = &x + &k3 * h;
            let (k4, j4, b4) = stage(ws, &x4);
            // Stage derivatives with respect to the step's start state (S) and to u (T).
            let s1 = &j1;
            let s2 = &j2 * (&eye + s1 * (h / 2.0));
            let s3 = &j3 * (&eye + &s2 * (h / 2.0));
            let s4 = &j4 * (&eye + &s3 * h);
            let t1 = b1;
            let t2 = &j2 * &t1 * (h / 2.0) + b2;
            let t3 = &j3 * &t2 * (h / 2.0) + b3;
            let t4 = &j4 * &t3 * h + b4;
            let step_x = &eye + (s1 + &s2 * 2.0 + &s3 * 2.0 + &s4) * (h / 6.0);
            let step_u = (&t1 + &t2 * 2.0 + &t3 * 2.0 + &t4) * (h / 6.0);
            gam = &step_x * &gam + step_u;
            phi = &step_x * &phi;
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        (phi, gam)
    }

    /// The loop under continuous control from `x` over `[t, t + dt]` (RK4 with steps of at most [`FLOW_STEP`], the
    /// law evaluated at every stage): the initial guess of the sampled orbit.
    pub(super) fn flow_continuous(
        &self,
        ws: &mut Ws<D::Workspace>,
        t: f64,
        x: &DVector<f64>,
        dt: f64,
    ) -> DVector<f64> {
        let steps = (dt / FLOW_STEP).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        let mut x = x.clone();
        let f = |ws: &mut Ws<D::Workspace>, t: f64, x: &DVector<f64>| {
            let u = self.law(ws, t, x);
            let (q, v) = split::<N>(x);
            let a = self.plant.forward_dynamics(&mut ws.plant, &q, &v, &u);
            join(&v, &a)
        };
        for i in 0..steps {
            let ti = t + i as f64 * h;
            let k1 = f(ws, ti, &x);
            let k2 = f(ws, ti + h / 2.0, &(&x + &k1 * (h / 2.0)));
            let k3 = f(ws, ti + h / 2.0, &(&x + &k2 * (h / 2.0)));
            let k4 = f(ws, ti + h, &(&x + &k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        x
    }

    /// The sampled loop from the continuous orbit's states `xs` (one per sample, with their delay line), for up to
    /// [`SETTLE_MAX_PERIODS`] periods: the states of its last period, and whether they repeat after a period (to
    /// 1e-10: the loop settled onto a periodic orbit). A loop that does not settle but stays near an orbit (an
    /// unstable orbit surrounded by a small invariant circle, past a Neimark-Sacker bifurcation) still gives a far
    /// better start for Newton than the continuous orbit; `None` when the loop leaves the state space.
    pub(super) fn settle(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        dt: f64,
        d: usize,
        periods: usize,
    ) -> Option<(Vec<DVector<f64>>, bool, f64)> {
        let m = xs.len();
        // The delay line of sample 0: the guessed states of the samples before it.
        let mut line: std::collections::VecDeque<DVector<f64>> = (0..=d)
            .map(|i| xs[(m * (d / m + 1) - i) % m].clone())
            .collect();
        let mut start = xs[0].clone();
        let mut last = Vec::new();
        let mut last_change = f64::INFINITY;
        for _ in 0..periods {
            let mut states = Vec::with_capacity(m);
            for k in 0..m {
                let x = line.front().expect("at least one state").clone();
                states.push(x.clone());
                let xm = line.back().expect("at least one state").clone();
                let (next, _) = self.sample(ws, k as f64 * dt, dt, &x, &xm, None);
                if !next.iter().all(|c| c.is_finite()) || next.amax() > 1e6 {
                    return None;
                }
                line.push_front(next);
                line.truncate(d + 1);
            }
            let end = line.front().expect("at least one state");
            let change = (end - &start).amax();
            start = end.clone();
            let relative = change / (1.0 + start.amax());
            if relative <= 1e-10 {
                return Some((states, true, relative));
            }
            last = states;
            last_change = relative;
        }
        Some((last, false, last_change))
    }
}

/// `d f / d y_c` at `y` by Richardson extrapolation of central differences with steps `h` and `h / 2`:
/// `(4 D(h/2) - D(h)) / 3`, error of order `h^4`.
pub(super) fn richardson<W>(
    ws: &mut W,
    y: &DVector<f64>,
    c: usize,
    h: f64,
    mut f: impl FnMut(&mut W, &DVector<f64>) -> DVector<f64>,
) -> DVector<f64> {
    let mut d = |ws: &mut W, h: f64| {
        let (mut yp, mut yn) = (y.clone(), y.clone());
        yp[c] += h;
        yn[c] -= h;
        (f(ws, &yp) - f(ws, &yn)) / (2.0 * h)
    };
    let coarse = d(ws, h);
    let fine = d(ws, h / 2.0);
    (fine * 4.0 - coarse) / 3.0
}

pub(super) fn split<const N: usize>(x: &DVector<f64>) -> (VecN<N>, VecN<N>) {
    (
        VecN::<N>::from_fn(|j, _| x[j]),
        VecN::<N>::from_fn(|j, _| x[N + j]),
    )
}

pub(super) fn join<const N: usize>(q: &VecN<N>, v: &VecN<N>) -> DVector<f64> {
    DVector::from_iterator(2 * N, q.iter().chain(v.iter()).copied())
}
