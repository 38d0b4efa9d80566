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
/// `1.5 * 2^52`: a double this large has no fraction bits, so adding it rounds to an integer.
const SHIFT: f64 = 6_755_399_441_055_744.0;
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

/// `c0 + c1 z + ... + c5 z^5` by Estrin's scheme: `((c0 + c1 z) + z^2 (c2 + c3 z)) + z^4 (c4 + c5 z)`. The three
/// pairs and the powers of `z` are independent, so the dependency chain is about half of Horner's (five dependent
/// multiply-adds), which is what the closed-form models wait on at every new configuration.
#[inline(always)]
fn estrin(z: f64, c: [f64; 6]) -> f64 {
    let z2 = z * z;
    let z4 = z2 * z2;
    ((c[0] + z * c[1]) + z2 * (c[2] + z * c[3])) + z4 * (c[4] + z * c[5])
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= LIMIT {
        return x.sin_cos();
    }
    // k = round(x 2/pi) without a libm call: adding 1.5 * 2^52 leaves k (ties to even) in the low mantissa bits
    // (|x 2/pi| < 2^19), and subtracting it again gives k exactly as a double.
    let shifted = x * TWO_OVER_PI + SHIFT;
    let kd = shifted - SHIFT;
    let k = shifted.to_bits() as i64;
    let r = ((x - kd * PIO2_HI) - kd * PIO2_MID) - kd * PIO2_LO;
    // sin r = r + r^3 P(r^2) and cos r = 1 - r^2/2 + r^4 Q(r^2), P and Q of degree 5: minimax fits on
    // |r| <= pi/4 (Lawson's iteration in 40-digit arithmetic; relative error of the sine polynomial 3.6e-18,
    // absolute error of the cosine polynomial 4.7e-20), so that rounding, not truncation, bounds the result.
    let z = r * r;
    let p = estrin(z, [S1, S2, S3, S4, S5, S6]);
    let s = r + (r * z) * p;
    let q = estrin(z, [C1, C2, C3, C4, C5, C6]);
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

/// `[(sin x0, cos x0), (sin x1, cos x1)]`: [`sin_cos`] of two angles at once, bit for bit the same results.
///
/// On x86-64 the two angles share every instruction (SSE2, part of the baseline target: 128-bit lanes of two
/// doubles): the reduction, both polynomials, and the quadrant's swap and signs from the bits of `k`, each the same
/// operation as in [`sin_cos`], so the results are identical. Either argument beyond [`sin_cos`]'s range or not
/// finite: two scalar calls.
///
/// Always inlined: as a call it costs about 15 of its 95 instructions (arguments and results through memory).
#[inline(always)]
pub fn sin_cos2(x: [f64; 2]) -> [(f64, f64); 2] {
    #[cfg(target_arch = "x86_64")]
    {
        if x[0].abs() < LIMIT && x[1].abs() < LIMIT {
            // SAFETY: SSE2 is part of every x86-64 target; the intrinsics only read and write their operands.
            return unsafe { sin_cos2_sse2(x) };
        }
    }
    [sin_cos(x[0]), sin_cos(x[1])]
}

/// The two-lane body of [`sin_cos2`] (`|x_i| < LIMIT`, both finite).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sin_cos2_sse2(x: [f64; 2]) -> [(f64, f64); 2] {
    use std::arch::x86_64::*;
    let splat = |v: f64| _mm_set1_pd(v);
    let xv = _mm_set_pd(x[1], x[0]);
    // k = round(x 2/pi) in the low bits of `shifted`, as in `sin_cos`.
    let shifted = _mm_add_pd(_mm_mul_pd(xv, splat(TWO_OVER_PI)), splat(SHIFT));
    let kd = _mm_sub_pd(shifted, splat(SHIFT));
    let kbits = _mm_castpd_si128(shifted);
    let r = _mm_sub_pd(
        _mm_sub_pd(
            _mm_sub_pd(xv, _mm_mul_pd(kd, splat(PIO2_HI))),
            _mm_mul_pd(kd, splat(PIO2_MID)),
        ),
        _mm_mul_pd(kd, splat(PIO2_LO)),
    );
    let z = _mm_mul_pd(r, r);
    // `estrin`, operation for operation.
    let z2 = _mm_mul_pd(z, z);
    let z4 = _mm_mul_pd(z2, z2);
    let estrin2 = |c: [f64; 6]| {
        let pair = |a: f64, b: f64| _mm_add_pd(splat(a), _mm_mul_pd(z, splat(b)));
        let low = _mm_add_pd(pair(c[0], c[1]), _mm_mul_pd(z2, pair(c[2], c[3])));
        _mm_add_pd(low, _mm_mul_pd(z4, pair(c[4], c[5])))
    };
    let p = estrin2([S1, S2, S3, S4, S5, S6]);
    let sv = _mm_add_pd(r, _mm_mul_pd(_mm_mul_pd(r, z), p));
    let q = estrin2([C1, C2, C3, C4, C5, C6]);
    let cv = _mm_add_pd(
        _mm_sub_pd(splat(1.0), _mm_mul_pd(splat(0.5), z)),
        _mm_mul_pd(_mm_mul_pd(z, z), q),
    );
    // Quadrant k mod 4: swap (s, c) for odd k; negate the first of the pair when bit 1 of k is set, the second when
    // bit 1 of k + 1 is set (the sign bit is bit 63: shift bit 1 there).
    let one = _mm_set1_epi64x(1);
    let swap = _mm_castsi128_pd(_mm_sub_epi64(
        _mm_setzero_si128(),
        _mm_and_si128(kbits, one),
    ));
    let first = _mm_or_pd(_mm_and_pd(swap, cv), _mm_andnot_pd(swap, sv));
    let second = _mm_or_pd(_mm_and_pd(swap, sv), _mm_andnot_pd(swap, cv));
    let sign = _mm_castsi128_pd(_mm_set1_epi64x(i64::MIN));
    let flip_a = _mm_and_pd(_mm_castsi128_pd(_mm_slli_epi64(kbits, 62)), sign);
    let flip_b = _mm_and_pd(
        _mm_castsi128_pd(_mm_slli_epi64(_mm_add_epi64(kbits, one), 62)),
        sign,
    );
    let a = _mm_xor_pd(first, flip_a);
    let b = _mm_xor_pd(second, flip_b);
    let mut sa = [0.0; 2];
    let mut sb = [0.0; 2];
    _mm_storeu_pd(sa.as_mut_ptr(), a);
    _mm_storeu_pd(sb.as_mut_ptr(), b);
    [(sa[0], sb[0]), (sa[1], sb[1])]
}

#[cfg(test)]
mod tests {
    use super::{sin_cos, sin_cos2};

    /// The two-lane form equals the one-lane form bit for bit on a dense grid, at quadrant edges, at the range
    /// limit and on the fallback (NaN, huge arguments).
    #[test]
    fn two_lanes_equal_one_lane_exactly() {
        let mut x = -3000.0;
        let mut other = 2.5;
        while x < 3000.0 {
            let [a, b] = sin_cos2([x, other]);
            assert_eq!(a, sin_cos(x), "x = {x}");
            assert_eq!(b, sin_cos(other), "x = {other}");
            x += 0.000_731_3;
            other = -0.37 * x + 1.1;
        }
        let pio4 = std::f64::consts::FRAC_PI_4;
        for &v in &[
            0.0,
            -0.0,
            1e-300,
            pio4,
            -pio4,
            3.0 * pio4,
            7.9e5,
            -7.99e5,
            1e9,
            f64::INFINITY,
        ] {
            let [a, b] = sin_cos2([v, -v]);
            let same = |p: (f64, f64), q: (f64, f64)| {
                p.0.to_bits() == q.0.to_bits() && p.1.to_bits() == q.1.to_bits()
                    || (p.0.is_nan() && q.0.is_nan() && p.1.is_nan() && q.1.is_nan())
            };
            assert!(
                same(a, sin_cos(v)) && same(b, sin_cos(-v)),
                "x = {v}: {a:?} {b:?}"
            );
        }
        let [a, _] = sin_cos2([f64::NAN, 0.0]);
        assert!(a.0.is_nan() && a.1.is_nan());
    }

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
