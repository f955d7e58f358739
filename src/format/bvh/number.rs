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

/// The number at the start of `s`, if it is a plain decimal
/// (`[-]digits[.digits]`, no exponent) on Clinger's fast path and is
/// followed by a separator (space, tab, line end, vertical tab, form feed)
/// or the end of `s`: its value and its length. `None` says only "not on
/// this path": the caller then takes the token and asks [`parse_f64`],
/// which also judges it. When `Some`, the value is `parse_f64`'s on the
/// token, bit for bit: the significand is below 2^53 and at most 22
/// digits follow the point, so one division of two exact `f64`s gives the
/// correctly rounded value, which is what `parse_f64` returns.
///
/// Unlike `parse_f64`'s own fast path, leading zeros do not count
/// against it: real files write tiny values as `0.0000000000000021502865`.
///
/// The digits are read eight bytes at a time where `s` has eight bytes
/// left (frame lines are long).
#[inline]
pub fn parse_prefix(s: &[u8]) -> Option<(f64, usize)> {
    let n = s.len();
    let neg = s.first() == Some(&b'-');
    let mut i = neg as usize;
    let mut mant: u64 = 0;
    let int_digits = digit_run(s, &mut i, &mut mant)?;
    let mut frac_digits = 0;
    if i < n && s[i] == b'.' {
        i += 1;
        frac_digits = digit_run(s, &mut i, &mut mant)?;
    }
    if int_digits + frac_digits == 0 || mant >= (1u64 << 53) || frac_digits > 22 {
        return None;
    }
    if i < n && !matches!(s[i], b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c) {
        return None;
    }
    let v = mant as f64 / POW10[frac_digits];
    // The sign bit set without a branch: signs in frame data are random.
    Some((f64::from_bits(v.to_bits() | (neg as u64) << 63), i))
}

/// Reads the decimal digits at `s[*i..]` into `mant` (eight at a time
/// while eight bytes remain), moving `*i` past them; returns how many were
/// read. `None` when `mant` grows past what can take more digits without
/// wrapping: more than 11 significant digits before a block of eight, or
/// 2^53 before one more (the value would be off the fast path anyway, or
/// nearly).
#[inline(always)]
fn digit_run(s: &[u8], i: &mut usize, mant: &mut u64) -> Option<usize> {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let start = *i;
    while let Some(chunk) = s.get(*i..*i + 8) {
        let v = u64::from_le_bytes(chunk.try_into().unwrap());
        // A byte is a digit when its high nibble is 3 and adding 6 keeps it
        // 3. Carries only run towards later bytes, so every byte up to the
        // first non-digit is judged right, which is all that is used.
        let odd = ((v & (0xF0 * ONES)) ^ (0x30 * ONES))
            | ((v.wrapping_add(6 * ONES) & (0xF0 * ONES)) ^ (0x30 * ONES));
        let k = (odd.trailing_zeros() / 8) as usize;
        if k == 0 {
            break;
        }
        // Below 10^11, eight more digits stay below 10^19 < 2^64.
        if *mant >= 100_000_000_000 {
            return None;
        }
        // The k digits moved to the top bytes (zero digits below them)
        // read as one eight-digit number.
        let d = v.wrapping_sub(0x30 * ONES) << (8 * (8 - k));
        *mant = *mant * POW10_U64[k] + eight_digits(d);
        *i += k;
        if k < 8 {
            return Some(*i - start);
        }
    }
    while *i < s.len() && s[*i].is_ascii_digit() {
        if *mant >= 1 << 53 {
            return None;
        }
        *mant = *mant * 10 + (s[*i] - b'0') as u64;
        *i += 1;
    }
    Some(*i - start)
}

const POW10_U64: [u64; 9] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
];

/// The eight-digit number whose digits (0 to 9, the first most
/// significant) are the bytes of `d` in memory order.
#[inline(always)]
fn eight_digits(d: u64) -> u64 {
    // Pairs, then fours, then the eight (Lemire's SWAR conversion).
    let d = d.wrapping_mul(10).wrapping_add(d >> 8);
    let lo = (d & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32));
    let hi = ((d >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32));
    lo.wrapping_add(hi) >> 32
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

    /// `parse_prefix` on `s` followed by `after`, checked against
    /// `parse_f64` on the token (what the frame scan did before).
    fn prefix_agrees(s: &str, after: &str) -> Result<(), TestCaseError> {
        let text = format!("{s}{after}");
        let token_end = text
            .bytes()
            .position(|b| matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c))
            .unwrap_or(text.len());
        let want = parse_f64(&text.as_bytes()[..token_end]);
        match parse_prefix(text.as_bytes()) {
            Some((v, len)) => {
                prop_assert_eq!(len, token_end, "{:?}", text);
                prop_assert_eq!(Some(v.to_bits()), want.map(f64::to_bits), "{:?}", text);
            }
            // Declining is allowed only where the fast path does not apply.
            None => prop_assert!(
                want.is_none()
                    || text[..token_end].contains(['e', 'E', '+'])
                    || significant_digits(&text[..token_end]) > 11
                    || text[..token_end]
                        .split_once('.')
                        .is_some_and(|(_, f)| f.len() > 22),
                "declined {:?}",
                text
            ),
        }
        Ok(())
    }

    /// Digits from the first non-zero one on.
    fn significant_digits(token: &str) -> usize {
        let digits: String = token.chars().filter(char::is_ascii_digit).collect();
        digits.trim_start_matches('0').len()
    }

    #[test]
    fn the_prefix_is_the_token_on_real_forms_and_edges() {
        for s in [
            "0",
            "-0",
            "12.5",
            ".0083333",
            "5.",
            "-298.01697",
            "0.066766724",
            "-0.000000",
            "123456789012345678",
            "1234567.12345678",
            "0.00000000000000000001",
            "7",
            "-",
            ".",
            "-.",
            "1.2.3",
            "12a",
            "1e5",
            "+3",
            "1,5",
            "99999999",
            "100000000",
            "9007199254740993",
            "12345678901234567890",
        ] {
            for after in ["", " ", "\t1", "\r\n", "\n", "x", ".", "-", " 0.5 1"] {
                prefix_agrees(s, after).unwrap();
            }
        }
        // Accepted where the scan needs it: the real files' tokens.
        assert_eq!(parse_prefix(b"-298.01697 15.1"), Some((-298.01697, 10)));
        assert_eq!(parse_prefix(b"0.066766724"), Some((0.066766724, 11)));
        assert_eq!(parse_prefix(b"5.1072e-06 "), None);
        assert_eq!(
            parse_prefix(b"-0.0000000000000021502865 1"),
            Some((-0.0000000000000021502865, 25))
        );
        assert_eq!(
            parse_prefix(b"-0\n").map(|(v, l)| (v.to_bits(), l)),
            Some(((-0.0f64).to_bits(), 2))
        );
    }

    proptest! {
        #[test]
        fn the_prefix_equals_the_token_parse_on_formatted_floats(
            x in proptest::num::f32::NORMAL | proptest::num::f32::ZERO,
            after in "[ \t\r\n]{0,2}[-0-9.e]{0,12}",
        ) {
            for s in [format!("{x}"), format!("{x:.6}"), format!("{x:.4}"), format!("{x:e}")] {
                prefix_agrees(&s, &after)?;
            }
        }

        #[test]
        fn the_prefix_equals_the_token_parse_on_digit_strings(
            sign in "-?", int in "[0-9]{0,22}", dot in any::<bool>(), frac in "[0-9]{0,22}",
            after in "[ \t\r\n\x0b\x0c]?[-0-9.a-z]{0,3}",
        ) {
            let mut s = sign + &int;
            if dot { s.push('.'); s.push_str(&frac); }
            prefix_agrees(&s, &after)?;
        }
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
