//! The periodic orbit of the sampled loop by multiple-shooting Newton (banded, cyclic) and its multipliers (power
//! iteration, the monodromy matrix).

use super::*;

impl<const N: usize, D: Dynamics<N>> SampledLoop<'_, N, D> {
    /// The multipliers of the orbit with `m` samples per period `period` (a set point: `m = 1`, `period = T`) and
    /// a delay of `d` samples.
    ///
    /// The orbit is found by multiple shooting with one unknown state per sample: Newton's method on the cyclic
    /// residuals `r_k = Phi(x_k, law(t_k, x_(k-d))) - x_(k+1)`, each spanning one sample only, so that it converges
    /// on unstable orbits and on stable ones with large transient growth alike. The Newton system is banded once
    /// the samples are ordered `0, m-1, 1, m-2, ...` (cycle neighbours at most two places apart) and is solved by
    /// banded Gaussian elimination with partial pivoting (stable where condensing to one period is not). The
    /// initial guess is the loop under continuous control, run onto its orbit from the reference. The multipliers
    /// are the eigenvalues of the monodromy matrix, the product of the per-sample Jacobians on the orbit (on the
    /// state augmented by the delay line when `d > 0`).
    pub fn orbit(&self, period: f64, m: usize, d: usize) -> Multipliers {
        self.orbit_from(period, m, d, None).0
    }

    /// [`Self::orbit`], starting Newton's method from `guess` (the states of an orbit at another rate, resampled to
    /// `m` samples by linear interpolation in phase) when given: continuation in the rate. Also returns the orbit's
    /// states (empty when none was found).
    pub fn orbit_from(
        &self,
        period: f64,
        m: usize,
        d: usize,
        guess: Option<&[DVector<f64>]>,
    ) -> (Multipliers, Vec<DVector<f64>>) {
        let dt = period / m as f64;
        let mut ws = self.ws();
        let failed = |note: String| Multipliers::failed(1.0 / dt, m, note);
        let Some(mut xs) = self.continuous_orbit(&mut ws, period, m) else {
            return (
                failed("the continuous loop diverges from the reference".into()),
                Vec::new(),
            );
        };
        let scale = 1.0 + xs.iter().map(|x| x.amax()).fold(0.0, f64::max);
        // First the sampled loop itself, started on the continuous orbit: when it settles (the state repeats after
        // a period to 1e-10), its last period is the orbit; Newton then only polishes it.
        let continuous = xs.clone();
        // `near`: the loop ends within NEAR_ORBIT of repeating itself after a period. Where the loop amplifies
        // rounding by 1e10 and more within a period, the state cannot repeat to 1e-10 even on an attracting orbit;
        // staying this close to periodic is the evidence simulation can give.
        let resampled = guess
            .filter(|g| !g.is_empty())
            .map(|g| resample_orbit(g, m));
        // From a neighbouring rate's orbit the loop starts close: fewer periods to settle.
        let periods = if resampled.is_some() {
            SETTLE_CONTINUED_PERIODS
        } else {
            SETTLE_MAX_PERIODS
        };
        if let Some(r) = resampled {
            xs = r;
        }
        let settle_result = self.settle(&mut ws, &xs, dt, d, periods);
        let (settled, near) = match settle_result {
            Some((states, settled, change)) => {
                xs = states;
                (settled, change <= NEAR_ORBIT)
            }
            None => (false, false),
        };
        // Newton from where the sampled loop ended (on or near its orbit), else from the continuous orbit.
        let first = self
            .residuals(&mut ws, &xs, dt, d, Some(TANGENT_STEP))
            .or_else(|| {
                xs = continuous;
                self.residuals(&mut ws, &xs, dt, d, Some(TANGENT_STEP))
            });
        let Some(first) = first else {
            return (
                failed("the sample map leaves the state space near the continuous orbit".into()),
                Vec::new(),
            );
        };
        let (lin, residual) = match self.newton(&mut ws, &mut xs, first, dt, d, scale) {
            Ok(found) => found,
            Err(note) => return (failed(note), Vec::new()),
        };
        if residual > ORBIT_RESIDUAL * scale {
            return (
                failed(format!(
                    "no sampled orbit found near the {} (Newton residual {residual:.1e}); counted as unstable",
                    if guess.is_some() { "orbit at the next faster rate" } else { "continuous one" }
                )),
                Vec::new(),
            );
        }
        let mult = self.multipliers_on(&mut ws, &xs, &lin, (dt, m, d), residual, (settled, near));
        (mult, xs)
    }

    /// The continuous loop's orbit at the `m` sample times of a period `period` (settled for `SETTLE_PERIODS`
    /// periods from the reference; a set point, `m = 1`: its target); `None` when it diverges.
    pub(super) fn continuous_orbit(
        &self,
        ws: &mut Ws<D::Workspace>,
        period: f64,
        m: usize,
    ) -> Option<Vec<DVector<f64>>> {
        let dt = period / m as f64;
        let r0 = self.reference.sample(0.0);
        let mut x = join(&r0.q, &r0.v);
        let settle = if m == 1 {
            0.0
        } else {
            SETTLE_PERIODS as f64 * period
        };
        if settle > 0.0 {
            x = self.flow_continuous(ws, 0.0, &x, settle);
        }
        let mut xs = Vec::with_capacity(m);
        for k in 0..m {
            xs.push(x.clone());
            if m > 1 {
                x = self.flow_continuous(ws, settle + k as f64 * dt, &x, dt);
            }
        }
        xs.iter()
            .all(|x| x.iter().all(|c| c.is_finite()))
            .then_some(xs)
    }

    /// The cyclic residuals `r_k = Phi(x_k, law(t_k, x_(k-d))) - x_(k+1)` of the candidate orbit `xs` with sample
    /// period `dt` and delay `d`, with the per-sample linearisations when `jac` (the tangent step) is given:
    /// `(linearisations, residuals, largest |r_k|, sum |r_k|^2)`; `None` when a sample map leaves the state space.
    pub(super) fn residuals(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        dt: f64,
        d: usize,
        jac: Option<f64>,
    ) -> Option<Residuals> {
        let m = xs.len();
        let delayed = |k: usize| (k + m * (d / m + 1) - d) % m;
        let mut lin = Vec::with_capacity(if jac.is_some() { m } else { 0 });
        let mut rs = Vec::with_capacity(m);
        for k in 0..m {
            let (next, j) = self.sample(ws, k as f64 * dt, dt, &xs[k], &xs[delayed(k)], jac);
            if !next.iter().all(|c| c.is_finite()) || next.amax() > 1e8 {
                return None;
            }
            rs.push(next - &xs[(k + 1) % m]);
            lin.extend(j);
        }
        let worst = rs.iter().map(|r| r.amax()).fold(0.0, f64::max);
        let merit = rs.iter().map(|r| r.norm_squared()).sum::<f64>();
        Some((lin, rs, worst, merit))
    }

    /// Damped Newton on the orbit `xs` (updated in place) from its residuals `first`, until the largest residual
    /// is below 1e-11 `scale`, no step decreases the merit, or `NEWTON_MAX` steps; returns the linearisations on
    /// the final orbit and its largest residual, or why the Newton system could not be solved.
    pub(super) fn newton(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &mut Vec<DVector<f64>>,
        first: Residuals,
        dt: f64,
        d: usize,
        scale: f64,
    ) -> Result<(Vec<SampleLinearisation>, f64), String> {
        let (m, n2) = (xs.len(), 2 * N);
        let (mut lin, mut rs, mut residual, mut merit) = first;
        for _ in 0..NEWTON_MAX {
            if residual <= 1e-11 * scale {
                break;
            }
            let Some(steps) = newton_step(&lin, &rs, m, d, n2) else {
                return Err("the Newton system of the orbit is singular".into());
            };
            // Damped: halve the step until the residual decreases.
            let mut lambda = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                let trial: Vec<DVector<f64>> = xs
                    .iter()
                    .zip(&steps)
                    .map(|(xk, dk)| xk + dk * lambda)
                    .collect();
                // Accept on the sum of squared residuals (the merit function Newton's direction decreases),
                // not on the largest one, which can rise on a step that brings the orbit closer.
                if let Some((_, _, _, f)) = self.residuals(ws, &trial, dt, d, None) {
                    if f < merit {
                        *xs = trial;
                        accepted = true;
                        break;
                    }
                }
                lambda *= 0.5;
            }
            if !accepted {
                break;
            }
            match self.residuals(ws, xs, dt, d, Some(TANGENT_STEP)) {
                Some((l, r, w, f)) => (lin, rs, residual, merit) = (l, r, w, f),
                None => break,
            }
        }
        Ok((lin, residual))
    }

    /// The multipliers of the found orbit `xs` with linearisations `lin` at `(dt, m, d)`: the largest modulus by
    /// power iteration with its error estimate from a doubled tangent step, all eigenvalues of the monodromy
    /// matrix where the product is computable, and the note on how the orbit was found (`(settled, near)`).
    pub(super) fn multipliers_on(
        &self,
        ws: &mut Ws<D::Workspace>,
        xs: &[DVector<f64>],
        lin: &[SampleLinearisation],
        (dt, m, d): (f64, usize, usize),
        residual: f64,
        (settled, near): (bool, bool),
    ) -> Multipliers {
        let n2 = 2 * N;
        let failed = |note: String| Multipliers::failed(1.0 / dt, m, note);
        let factors = augmented(lin, n2, d);
        let (mono, growth) = monodromy(&factors);
        let Some((largest, spread)) = dominant_modulus(&factors) else {
            return failed("the linearised loop overflows".into());
        };
        // The same with stage Jacobians from a doubled difference step: their truncation error (order h^4, which
        // dominates rounding at these steps) is 16 times larger, so the difference is 15 times the error of the
        // modulus from the finer ones (Richardson's estimate).
        let coarse = self
            .residuals(ws, xs, dt, d, Some(2.0 * TANGENT_STEP))
            .and_then(|(l, ..)| dominant_modulus(&augmented(&l, n2, d)));
        let deviation = coarse.map_or(f64::INFINITY, |(c, _)| (c.ln() - largest.ln()).abs());
        // The doubled step estimates the truncation error only. Where the loop amplifies perturbations strongly
        // within a period, errors of the Jacobians' own size can move the modulus far more: measured directly by
        // repeating the iteration on factors perturbed entry by entry by up to JACOBIAN_ERROR (relative, seeded).
        let sensitivity = (1..=SENSITIVITY_TRIALS)
            .map(|seed| {
                dominant_modulus(&perturbed(&factors, JACOBIAN_ERROR, seed))
                    .map_or(f64::INFINITY, |(p, _)| (p.ln() - largest.ln()).abs())
            })
            .fold(0.0, f64::max);
        let error = (deviation / 15.0).max(sensitivity);
        // The power iteration avoids the rounding of forming the product, not the errors of the factors: a
        // Jacobian error of relative size JACOBIAN_ERROR in one sample can move the product by up to that times the
        // transient growth, so the modulus is only a verdict where that a-priori bound is small.
        let factors_ok = m as f64 * JACOBIAN_ERROR * growth <= MAX_PRODUCT_ERROR;
        let reliable = spread <= POWER_SPREAD && error <= MODULUS_AGREEMENT && factors_ok;
        let product_ok = mono.iter().all(|c| c.is_finite()) && factors_ok;
        let values = if product_ok {
            eig_sorted(&mono)
        } else {
            Vec::new()
        };
        let orbit_note = if settled {
            format!("the sampled loop settles onto the orbit; Newton residual {residual:.1e}")
        } else if near {
            format!(
                "the sampled loop stays within 1e-5 of repeating itself after a period (rounding is amplified \
                 {growth:.1e}-fold within each period); Newton residual {residual:.1e}"
            )
        } else {
            format!("orbit by multiple-shooting Newton, residual {residual:.1e}")
        };
        let modulus_note = format!(
            "largest multiplier by power iteration over {POWER_PERIODS} periods (per-period spread {spread:.1e}; \
             estimated error {error:.1e} in its logarithm: {:.1e} from Jacobians with a doubled step, {sensitivity:.1e} \
             from Jacobians perturbed by {JACOBIAN_ERROR:.0e}){}",
            deviation / 15.0,
            if product_ok {
                ""
            } else {
                "; the other multipliers are not listed: the product of the per-sample Jacobians is not computable \
                 in double precision at this transient growth"
            }
        );
        let note = if reliable {
            format!("{orbit_note}; {modulus_note}")
        } else {
            let why = if factors_ok {
                "not converged or not confirmed".to_string()
            } else {
                format!(
                    "Jacobian errors of {JACOBIAN_ERROR:.0e} amplified by the transient growth can move it by up to \
                     {:.1e} (more than {MAX_PRODUCT_ERROR:.0e})",
                    m as f64 * JACOBIAN_ERROR * growth
                )
            };
            format!("{orbit_note}; {modulus_note}: {why}, so no verdict")
        };
        Multipliers {
            rate_hz: 1.0 / dt,
            samples_per_period: m,
            largest,
            values,
            stable: reliable && largest.ln() + error < 0.0,
            transient_growth: growth,
            reliable,
            settles: near,
            note,
        }
    }
}

/// The Newton step of the multiple-shooting system `A_k dx_k + BK_k dx_(k-d) - dx_(k+1) = -r_k` (indices cyclic),
/// solved by banded elimination with partial pivoting in the order of [`banded_position`].
/// Residuals of a candidate orbit: `(linearisations, residuals, largest |r_k|, sum |r_k|^2)`.
pub(super) type Residuals = (Vec<SampleLinearisation>, Vec<DVector<f64>>, f64, f64);

/// The orbit `g` (states at equal phase steps) resampled to `m` states by linear interpolation in phase.
pub(super) fn resample_orbit(g: &[DVector<f64>], m: usize) -> Vec<DVector<f64>> {
    let m0 = g.len();
    (0..m)
        .map(|k| {
            let phase = k as f64 * m0 as f64 / m as f64;
            let i = phase.floor() as usize % m0;
            let w = phase - phase.floor();
            &g[i] * (1.0 - w) + &g[(i + 1) % m0] * w
        })
        .collect()
}

/// The per-sample Jacobians on the state augmented by the delay line `(x_k, x_(k-1), .., x_(k-d))`.
pub(super) fn augmented(lin: &[SampleLinearisation], n2: usize, d: usize) -> Vec<DMatrix<f64>> {
    let dim = n2 * (d + 1);
    lin.iter()
        .map(|(a, bk)| {
            let mut j = DMatrix::zeros(dim, dim);
            j.view_mut((0, 0), (n2, n2)).copy_from(a);
            let mut top = j.view_mut((0, d * n2), (n2, n2));
            top += bk;
            for i in 1..=d {
                j.view_mut((i * n2, (i - 1) * n2), (n2, n2))
                    .copy_from(&DMatrix::identity(n2, n2));
            }
            j
        })
        .collect()
}

/// The factors with every entry multiplied by `1 + size r`, `r` in `[-1, 1]` from a seeded SplitMix64 stream: what
/// Jacobian errors of relative size `size` could do to a quantity computed from them.
pub(super) fn perturbed(factors: &[DMatrix<f64>], size: f64, seed: u64) -> Vec<DMatrix<f64>> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    factors
        .iter()
        .map(|j| j.map(|x| x * (1.0 + size * uniform())))
        .collect()
}

/// The monodromy `J_m ... J_1` formed explicitly, and the transient growth: the largest norm of a partial product.
pub(super) fn monodromy(factors: &[DMatrix<f64>]) -> (DMatrix<f64>, f64) {
    let dim = factors.first().map_or(0, |j| j.nrows());
    let mut mono = DMatrix::identity(dim, dim);
    let mut growth: f64 = 1.0;
    for j in factors {
        mono = j * mono;
        growth = growth.max(mono.norm());
    }
    (mono, growth)
}

/// The largest multiplier's modulus by power iteration over the factors, renormalised after every one (the product
/// is never formed, so a transient growth of 1e13 and more within a period costs no accuracy): the geometric mean
/// of the per-period growth over the second half of [`POWER_PERIODS`] periods, and the largest deviation of one
/// period's log-growth from that mean. `None` when the iteration overflows or vanishes.
pub(super) fn dominant_modulus(factors: &[DMatrix<f64>]) -> Option<(f64, f64)> {
    let dim = factors.first()?.nrows();
    let mut v = DVector::from_fn(dim, |i, _| 1.0 + 0.1 * i as f64);
    v /= v.norm();
    let mut per_period = Vec::with_capacity(POWER_PERIODS);
    for _ in 0..POWER_PERIODS {
        let mut log_growth = 0.0;
        for j in factors {
            v = j * v;
            let nv = v.norm();
            if !(nv.is_finite() && nv > 0.0) {
                return None;
            }
            log_growth += nv.ln();
            v /= nv;
        }
        per_period.push(log_growth);
    }
    let tail = &per_period[POWER_PERIODS / 2..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread = tail.iter().map(|g| (g - mean).abs()).fold(0.0, f64::max);
    Some((mean.exp(), spread))
}

pub(super) fn newton_step(
    lin: &[SampleLinearisation],
    rs: &[DVector<f64>],
    m: usize,
    d: usize,
    n2: usize,
) -> Option<Vec<DVector<f64>>> {
    let delayed = |k: usize| (k + m * (d / m + 1) - d) % m;
    let size = m * n2;
    // Entries by (row, column, value), then the bandwidths they need.
    let mut entries: Vec<(usize, usize, f64)> = Vec::new();
    for k in 0..m {
        let row = banded_position(k, m) * n2;
        let (a, bk) = &lin[k];
        let blocks = [
            (banded_position(k, m), a, 1.0),
            (banded_position(delayed(k), m), bk, 1.0),
        ];
        for (col_block, mat, sign) in blocks {
            for i in 0..n2 {
                for j in 0..n2 {
                    entries.push((row + i, col_block * n2 + j, sign * mat[(i, j)]));
                }
            }
        }
        let next = banded_position((k + 1) % m, m) * n2;
        for i in 0..n2 {
            entries.push((row + i, next + i, -1.0));
        }
    }
    let (mut kl, mut ku) = (0usize, 0usize);
    for &(r, c, _) in &entries {
        if c < r {
            kl = kl.max(r - c);
        } else {
            ku = ku.max(c - r);
        }
    }
    let mut band = Band::new(size, kl, ku);
    for (r, c, v) in entries {
        band.add(r, c, v);
    }
    let mut rhs = vec![0.0; size];
    for k in 0..m {
        let row = banded_position(k, m) * n2;
        for i in 0..n2 {
            rhs[row + i] = -rs[k][i];
        }
    }
    let sol = band.solve(rhs)?;
    Some(
        (0..m)
            .map(|k| {
                let at = banded_position(k, m) * n2;
                DVector::from_column_slice(&sol[at..at + n2])
            })
            .collect(),
    )
}

/// A square banded matrix with room for the fill-in of partial pivoting (LAPACK's `gbtrf` layout idea): row
/// `i` keeps the columns `i - kl ..= i + ku + kl`.
pub(super) struct Band {
    n: usize,
    kl: usize,
    width: usize,
    a: Vec<f64>,
}

impl Band {
    fn new(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        Self {
            n,
            kl,
            width,
            a: vec![0.0; n * width],
        }
    }

    fn at(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.a[i * self.width + (j + self.kl - i)]
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        *self.at(i, j) += v;
    }

    /// Gaussian elimination with partial pivoting and back substitution; `None` for a singular matrix.
    fn solve(mut self, mut b: Vec<f64>) -> Option<Vec<f64>> {
        let (n, kl) = (self.n, self.kl);
        let ku_fill = self.width - 1 - kl; // ku + kl: the upper extent after pivoting
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let last_col = (k + ku_fill).min(n - 1);
            let (mut p, mut best) = (k, 0.0f64);
            for i in k..=last_row {
                let v = self.at(i, k).abs();
                if v > best {
                    (p, best) = (i, v);
                }
            }
            if !(best > 0.0) || !best.is_finite() {
                return None;
            }
            if p != k {
                for j in k..=last_col {
                    let (x, y) = (*self.at(k, j), *self.at(p, j));
                    *self.at(k, j) = y;
                    *self.at(p, j) = x;
                }
                b.swap(k, p);
            }
            let pivot = *self.at(k, k);
            for i in k + 1..=last_row {
                let l = *self.at(i, k) / pivot;
                if l == 0.0 {
                    continue;
                }
                *self.at(i, k) = 0.0;
                for j in k + 1..=last_col {
                    let u = *self.at(k, j);
                    *self.at(i, j) -= l * u;
                }
                b[i] -= l * b[k];
            }
        }
        for k in (0..n).rev() {
            let last_col = (k + ku_fill).min(n - 1);
            let mut s = b[k];
            for j in k + 1..=last_col {
                s -= *self.at(k, j) * b[j];
            }
            b[k] = s / *self.at(k, k);
        }
        b.iter().all(|x| x.is_finite()).then_some(b)
    }
}

/// Position of sample `k` in the banded order `0, m-1, 1, m-2, 2, ...` (cycle neighbours at most two apart).
pub(super) fn banded_position(k: usize, m: usize) -> usize {
    if k < m.div_ceil(2) {
        2 * k
    } else {
        2 * (m - 1 - k) + 1
    }
}
