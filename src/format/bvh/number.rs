//! Decimal number parsing for the frame lines.
//!
//! Clinger's fast path: when the decimal significand has at most 19 digits
//! (leading zeros counted) and is below 2^53, and the decimal exponent is
//! within +-22, one exact `f64` multiply or divide gives the correctly
//! rounded value. Everything else (long significands, large exponents)
//! falls back to `str::parse`, which is correct for all inputs. So the
//! result always equals `str::parse::<f64>` on the accepted syntax.

const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Parses `[+-]digits[.digits][(e|E)[+-]digits]` (also `.5` and `5.`).
/// Returns `None` for anything else, including `nan` and `inf`; may return
/// an infinite value when the number overflows `f64`.
pub fn parse_f64(s: &[u8]) -> Option<f64> {
    let (neg, body) = match s.first()? {
        b'-' => (true, &s[1..]),
        b'+' => (false, &s[1..]),
        _ => (false, s),
    };
    let n = body.len();
    // Every digit goes into `mant`; past 19 digits it may wrap, and then
    // the slow path below decides (so no per-digit bookkeeping here).
    let mut mant: u64 = 0;
    let mut i = 0;
    let digits = |i: &mut usize, mant: &mut u64| {
        let start = *i;
        while *i < n {
            let d = body[*i].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            *mant = mant.wrapping_mul(10).wrapping_add(d as u64);
            *i += 1;
        }
        *i - start
    };
    let int_digits = digits(&mut i, &mut mant);
    let mut frac_digits = 0;
    if i < n && body[i] == b'.' {
        i += 1;
        frac_digits = digits(&mut i, &mut mant);
    }
    if int_digits + frac_digits == 0 {
        return None;
    }
    let mut exp10 = -(frac_digits as i64);
    if i < n && (body[i] == b'e' || body[i] == b'E') {
        i += 1;
        let eneg = match body.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let start = i;
        let mut e: i64 = 0;
        while i < n && body[i].is_ascii_digit() {
            if e < 100_000 {
                e = e * 10 + (body[i] - b'0') as i64;
            }
            i += 1;
        }
        if i == start {
            return None;
        }
        exp10 += if eneg { -e } else { e };
    }
    if i != n {
        return None;
    }
    if int_digits + frac_digits <= 19 && mant < (1u64 << 53) && (-22..=22).contains(&exp10) {
        let m = mant as f64;
        let v = if exp10 >= 0 {
            m * POW10[exp10 as usize]
        } else {
            m / POW10[(-exp10) as usize]
        };
        return Some(if neg { -v } else { v });
    }
    // Slow path: the standard library is correct for every input we accept.
    std::str::from_utf8(s).ok()?.parse::<f64>().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn accepts_the_forms_seen_in_real_files() {
        for (s, v) in [
            ("0", 0.0),
            ("-0", -0.0),
            ("12.5", 12.5),
            (".0083333", 0.0083333),
            ("5.", 5.0),
            ("+3", 3.0),
            ("-7.10543e-015", -7.10543e-15),
            ("5.1072e-06", 5.1072e-06),
            ("1E3", 1000.0),
            ("0.0417083750417", 0.0417083750417),
        ] {
            assert_eq!(parse_f64(s.as_bytes()), Some(v), "{s}");
        }
    }

    #[test]
    fn refuses_non_numbers() {
        for s in [
            "", "-", ".", "e5", "1e", "1e+", "nan", "NaN", "inf", "-inf", "1.2.3", "1,5", "0x10",
            "12a",
        ] {
            assert_eq!(parse_f64(s.as_bytes()), None, "{s}");
        }
    }

    #[test]
    fn overflow_is_infinite() {
        assert_eq!(parse_f64(b"1e400"), Some(f64::INFINITY));
    }

    proptest! {
        #[test]
        fn equals_std_on_formatted_floats(x in proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO) {
            for s in [format!("{x}"), format!("{x:e}"), format!("{x:.6}"), format!("{x:.3e}")] {
                let want: f64 = s.parse().unwrap();
                prop_assert_eq!(parse_f64(s.as_bytes()).map(f64::to_bits), Some(want.to_bits()), "{}", s);
            }
        }

        #[test]
        fn equals_std_on_digit_strings(int in "[0-9]{0,25}", frac in "[0-9]{0,25}", exp in proptest::option::of(-330i32..330)) {
            let mut s = int.clone();
            if !frac.is_empty() { s.push('.'); s.push_str(&frac); }
            if let Some(e) = exp { s.push_str(&format!("e{e}")); }
            let want = s.parse::<f64>().ok();
            prop_assert_eq!(parse_f64(s.as_bytes()).map(f64::to_bits), want.map(f64::to_bits), "{}", s);
        }
    }
}
