//! Numbers for people and for files, in one place: [`sig`] for tables, reports, figure labels and method strings,
//! [`round_trip`] for data (CSV, keys) that must read back exactly.

/// `x` with `digits` significant digits: fixed-point in `[1e-3, 1e5)`, scientific outside (`1.234e-5`), `0` for
/// zero, `inf`/`-inf`/`NaN` as they are.
pub fn sig(x: f64, digits: usize) -> String {
    let digits = digits.max(1);
    if !x.is_finite() {
        format!("{x}")
    } else if x == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&x.abs()) {
        format!("{x:.prec$e}", prec = digits - 1)
    } else {
        let places = (digits as i32 - 1 - x.abs().log10().floor() as i32).max(0) as usize;
        format!("{x:.places$}")
    }
}

/// [`sig`] with trailing zeros of the fraction removed (`0.5000` -> `0.5`), for labels.
pub fn sig_trimmed(x: f64, digits: usize) -> String {
    let s = sig(x, digits);
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The shortest text that reads back as exactly `x` (`inf`, `-inf`, `nan` for the special values).
pub fn round_trip(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits_and_round_trips() {
        assert_eq!(sig(0.648_123, 4), "0.6481");
        assert_eq!(sig(1543.2, 4), "1543");
        assert_eq!(sig(2.5e-5, 4), "2.500e-5");
        assert_eq!(sig(0.0, 4), "0");
        assert_eq!(sig_trimmed(0.5, 4), "0.5");
        assert_eq!(sig_trimmed(2.5e-5, 4), "2.500e-5");
        for x in [0.1, 1.0 / 3.0, 1e300, -2.5e-308, f64::INFINITY] {
            assert_eq!(round_trip(x).parse::<f64>().unwrap(), x);
        }
    }
}
