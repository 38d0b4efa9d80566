//! `sin` and `cos` together, for the hot path of the closed-form models.
//!
//! Cody-Waite reduction `r = x - k pi/2` with a three-part `pi/2` (the first two parts have 33 significant bits, so
//! `k * part` is exact for `|k| < 2^20`), then minimax polynomials of degree 13 (`sin`) and 14 (`cos`) on
//! `|r| <= pi/4`, whose approximation error (below 4e-18) is far under the rounding error (the coefficients come
//! from `scripts/fit_sincos.py`). Accurate to a few ulp (tested against `f64::sin_cos`); about twice as fast as the
//! C library's `sincos` on the baseline x86-64 target. Arguments beyond `|x| > 8e5` or
//! not finite fall back on [`f64::sin_cos`].

const PIO2_HI: f64 = 1.570_796_326_734_125_6; // 0x1.921fb544p+0, 33 bits
const PIO2_MID: f64 = 6.077_100_506_303_966e-11; // 33 bits
const PIO2_LO: f64 = 2.022_266_248_795_950_6e-21;
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
const LIMIT: f64 = 8.0e5;
// Minimax coefficients of P (sine) and Q (cosine), see `sin_cos`.
const S1: f64 = -0.1666666666666663;
const S2: f64 = 0.008333333333322118;
const S3: f64 = -0.00019841269829589425;
const S4: f64 = 2.755731362135225e-06;
const S5: f64 = -2.5050747758253173e-08;
const S6: f64 = 1.5896229918324403e-10;
const C1: f64 = 0.0416666666666666;
const C2: f64 = -0.0013888888888874138;
const C3: f64 = 2.4801587289491624e-05;
const C4: f64 = -2.755731435518904e-07;
const C5: f64 = 2.0875723677878e-09;
const C6: f64 = -1.1359669554439624e-11;

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= LIMIT {
        return x.sin_cos();
    }
    // Round to nearest without a libm call: |x * 2/pi| < 2^19.
    let kf = x * TWO_OVER_PI;
    let k = if kf >= 0.0 {
        (kf + 0.5) as i64
    } else {
        (kf - 0.5) as i64
    };
    let kd = k as f64;
    let r = ((x - kd * PIO2_HI) - kd * PIO2_MID) - kd * PIO2_LO;
    // sin r = r + r^3 P(r^2) and cos r = 1 - r^2/2 + r^4 Q(r^2), P and Q of degree 5: minimax fits on
    // |r| <= pi/4 (Lawson's iteration in 40-digit arithmetic; relative error of the sine polynomial 3.6e-18,
    // absolute error of the cosine polynomial 4.7e-20), so that rounding, not truncation, bounds the result.
    let z = r * r;
    let p = S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6))));
    let s = r + (r * z) * p;
    let q = C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))));
    let c = (1.0 - 0.5 * z) + (z * z) * q;
    // Quadrant k mod 4: (s, c), (c, -s), (-s, -c), (-c, s); selected without branches (k alternates
    // unpredictably for angles near multiples of pi/4).
    const SIGN: [f64; 2] = [1.0, -1.0];
    let swap = k & 1 != 0;
    let (a, b) = if swap { (c, s) } else { (s, c) };
    (
        a * SIGN[((k >> 1) & 1) as usize],
        b * SIGN[(((k + 1) >> 1) & 1) as usize],
    )
}

#[cfg(test)]
mod tests {
    use super::sin_cos;

    /// Absolute error bound (a few ulp of 1).
    const TOL: f64 = 4.5e-16;

    #[test]
    fn matches_the_standard_library() {
        let mut worst = 0.0f64;
        let mut x = -2000.0;
        while x < 2000.0 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            x += 0.000_973_1;
        }
        for &x in &[
            0.0,
            -0.0,
            1e-300,
            1e-8,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::PI,
            7.0e5,
            -7.9e5,
        ] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < TOL, "worst error {worst:e}");
        assert_eq!(sin_cos(1e-300).0, 1e-300);
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        assert_eq!(sin_cos(1e9), 1e9f64.sin_cos());
    }
}
