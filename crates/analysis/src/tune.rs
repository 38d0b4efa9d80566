//! Gain design: uniform gain scaling against the certificate (docs/theory.md §11.1), pole placement on the linearised
//! model of thesis §5.4.5, and the continuous Lyapunov equation of the linear closed loop.
//!
//! Linearised model at `q0`: `x' = A x + B tau`, `x = (e, e')`, `A = [[0, I], [0, 0]]`, `B = [[0], [M(q0)^-1]]`.
//! With `tau = -Kp e - Kd e'` the closed loop is `A_cl = [[0, I], [-M^-1 Kp, -M^-1 Kd]]`.
//! Placement is modal and symmetric: `Kp = S diag(p) S`, `Kd = S diag(d) S` with `S = M(q0)^(1/2)`; then
//! `S A_cl S^-1` decouples into one `s^2 + d_i s + p_i` per joint, so each joint gets the pair of poles it asked
//! for exactly, and both gains are symmetric positive definite whenever the poles are in the open left half-plane.

use crate::certificate::{certify_tracking, GainBounds, Inputs, Knobs, Variant};
use crate::AnalysisError;
use nalgebra::{Complex, DMatrix};

/// Smallest uniform scale `s >= s_min` of both gains whose `r1*` is at most `target` (rad), by bisection.
pub fn scale_for_r1(
    inp: &Inputs,
    g: &GainBounds,
    k: &Knobs,
    variant: Variant,
    target: f64,
) -> Option<f64> {
    let s_min = crate::certificate::min_scale(inp, g, k, variant)?;
    let r1 = |s: f64| {
        certify_tracking(inp, &g.scaled(s), k, variant)
            .bounds
            .map_or(f64::INFINITY, |b| b.r1)
    };
    let mut hi = s_min.max(1e-9) * 2.0;
    while r1(hi) > target {
        hi *= 2.0;
        if hi > 1e9 {
            return None;
        }
    }
    let mut lo = s_min;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if r1(mid) <= target {
            hi = mid;
        } else {
            lo = mid;
        }
        if hi - lo <= 1e-10 * hi {
            break;
        }
    }
    Some(hi)
}

/// A pair of closed-loop poles for one joint: two real poles, or a complex-conjugate pair `re +- i im`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PolePair {
    /// Two real poles.
    Real(f64, f64),
    /// `re +- i im`.
    Complex(f64, f64),
}

impl PolePair {
    /// `(p, d)` of `s^2 + d s + p` with these roots.
    pub fn coefficients(self) -> (f64, f64) {
        match self {
            PolePair::Real(a, b) => (a * b, -(a + b)),
            PolePair::Complex(re, im) => (re * re + im * im, -2.0 * re),
        }
    }

    /// The two poles.
    pub fn poles(self) -> [Complex<f64>; 2] {
        match self {
            PolePair::Real(a, b) => [Complex::new(a, 0.0), Complex::new(b, 0.0)],
            PolePair::Complex(re, im) => [Complex::new(re, im), Complex::new(re, -im)],
        }
    }
}

/// Symmetric square root of an SPD matrix.
fn spd_sqrt(m: &DMatrix<f64>) -> Result<DMatrix<f64>, AnalysisError> {
    let e = m.clone().symmetric_eigen();
    if e.eigenvalues.iter().any(|&l| l <= 0.0) {
        return Err(AnalysisError::Invalid {
            key: "M(q0)".into(),
            reason: "not positive definite".into(),
        });
    }
    let d = DMatrix::from_diagonal(&e.eigenvalues.map(f64::sqrt));
    Ok(&e.eigenvectors * d * e.eigenvectors.transpose())
}

/// Gains placing joint `i`'s pair of closed-loop poles at `pairs[i]` on the model linearised with inertia `mass`.
///
/// # Errors
/// [`AnalysisError::Invalid`] when the counts differ, a pole is not in the open left half-plane, or `mass` is not
/// positive definite.
pub fn place_poles(
    mass: &DMatrix<f64>,
    pairs: &[PolePair],
) -> Result<(DMatrix<f64>, DMatrix<f64>), AnalysisError> {
    let n = mass.nrows();
    if pairs.len() != n {
        return Err(AnalysisError::Invalid {
            key: "--poles".into(),
            reason: format!(
                "expected {n} pole pairs (one per joint), got {}",
                pairs.len()
            ),
        });
    }
    let mut p = DMatrix::zeros(n, n);
    let mut d = DMatrix::zeros(n, n);
    for (i, pair) in pairs.iter().enumerate() {
        if pair.poles().iter().any(|z| !(z.re < 0.0)) {
            return Err(AnalysisError::Invalid {
                key: "--poles".into(),
                reason: format!("joint {}: poles must have negative real parts", i + 1),
            });
        }
        let (pi, di) = pair.coefficients();
        p[(i, i)] = pi;
        d[(i, i)] = di;
    }
    let s = spd_sqrt(mass)?;
    Ok((&s * p * &s, &s * d * &s))
}

/// `A_cl = [[0, I], [-M^-1 Kp, -M^-1 Kd]]` (2n x 2n).
pub fn closed_loop_matrix(
    mass: &DMatrix<f64>,
    kp: &DMatrix<f64>,
    kd: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = mass.nrows();
    let minv = mass.clone().try_inverse().ok_or(AnalysisError::Singular {
        what: "M(q0)".into(),
    })?;
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n))
        .copy_from(&DMatrix::identity(n, n));
    a.view_mut((n, 0), (n, n)).copy_from(&(-(&minv * kp)));
    a.view_mut((n, n), (n, n)).copy_from(&(-(&minv * kd)));
    Ok(a)
}

/// Eigenvalues of `a`, sorted by real then imaginary part.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let mut ev: Vec<Complex<f64>> = a.complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    ev
}

/// Solves `A^T P + P A = -Q` (Kronecker form, `n^2` unknowns).
///
/// # Errors
/// [`AnalysisError::Singular`] when `A` has two eigenvalues summing to zero (e.g. it is not Hurwitz on an axis).
pub fn lyapunov_equation(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = a.nrows();
    let at = a.transpose();
    let eye = DMatrix::<f64>::identity(n, n);
    // vec(A^T P + P A) = (I kron A^T + A^T kron I) vec(P) for column-major vec.
    let big = eye.kronecker(&at) + at.kronecker(&eye);
    let rhs = DMatrix::from_column_slice(n * n, 1, (-q).as_slice());
    let sol = big.lu().solve(&rhs).ok_or(AnalysisError::Singular {
        what: "the Lyapunov equation".into(),
    })?;
    let p = DMatrix::from_column_slice(n, n, sol.as_slice());
    Ok((&p + p.transpose()) * 0.5)
}

/// Coefficients `[1, c1, ..., cn]` of `det(s I - A) = s^n + c1 s^(n-1) + ... + cn` (Faddeev-LeVerrier).
pub fn characteristic_polynomial(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut coeffs = vec![1.0];
    let mut m = DMatrix::<f64>::zeros(n, n);
    for k in 1..=n {
        m = a * &m + DMatrix::identity(n, n) * coeffs[k - 1];
        let c = -(a * &m).trace() / k as f64;
        coeffs.push(c);
    }
    coeffs
}

/// Coefficients of `prod_j (s^2 + d_j s + p_j)` for the requested pole pairs.
pub fn requested_polynomial(pairs: &[PolePair]) -> Vec<f64> {
    pairs.iter().fold(vec![1.0], |acc, pair| {
        let (p, d) = pair.coefficients();
        let mut out = vec![0.0; acc.len() + 2];
        for (i, &c) in acc.iter().enumerate() {
            out[i] += c;
            out[i + 1] += c * d;
            out[i + 2] += c * p;
        }
        out
    })
}
