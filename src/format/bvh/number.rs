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
    match parse_prefix(s) {
        Some((v, k)) if k == s.len() => Some(v),
        _ => None,
    }
}

/// Whether all 8 bytes of `v` (little-endian) are ASCII digits.
#[inline]
fn eight_digits(v: u64) -> bool {
    (v & 0xF0F0_F0F0_F0F0_F0F0) == 0x3030_3030_3030_3030
        && (v.wrapping_add(0x0606_0606_0606_0606) & 0xF0F0_F0F0_F0F0_F0F0) == 0x3030_3030_3030_3030
}

/// The value of 8 ASCII digits (little-endian bytes, the first digit in the
/// lowest byte), combined in three multiplies (as fast_float does).
#[inline]
fn eight_digits_value(v: u64) -> u64 {
    let v = v - 0x3030_3030_3030_3030;
    let v = (v * 10) + (v >> 8);
    let lo = (v & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32));
    let hi = ((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32));
    (lo.wrapping_add(hi)) >> 32
}

/// The longest prefix of `s` that is a number of [`parse_f64`]'s syntax
/// (digits read 8 at a time where 8 follow), as its value and length; `None`
/// when `s` does not start with one, or starts with one cut short (`1e`,
/// `1e+`). The caller checks what follows. `parse_f64(&s[..k])` equals the
/// value for the returned `k`.
pub fn parse_prefix(s: &[u8]) -> Option<(f64, usize)> {
    let n = scan(s)?;
    Some((n.value(s)?, n.len))
}

/// The parts of the longest number at the start of `s` ([`parse_prefix`]).
fn scan(s: &[u8]) -> Option<Scanned> {
    let (neg, skip) = match s.first()? {
        b'-' => (true, 1),
        b'+' => (false, 1),
        _ => (false, 0),
    };
    let body = &s[skip..];
    let n = body.len();
    // Every digit goes into `mant`; past 19 digits it may wrap, and then
    // the slow path below decides (so no per-digit bookkeeping here).
    let mut mant: u64 = 0;
    let mut i = 0;
    let digits = |i: &mut usize, mant: &mut u64| {
        let start = *i;
        while *i + 8 <= n {
            let word = u64::from_le_bytes(body[*i..*i + 8].try_into().expect("8 bytes"));
            if !eight_digits(word) {
                break;
            }
            *mant = mant
                .wrapping_mul(100_000_000)
                .wrapping_add(eight_digits_value(word));
            *i += 8;
        }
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
    let len = skip + i;
    Some(Scanned {
        neg,
        mant,
        digits: int_digits + frac_digits,
        exp10,
        len,
    })
}

/// A number's parts as [`scan`] reads them: sign, every digit in `mant`
/// (wrapped past 19 digits), the decimal exponent, the bytes taken.
struct Scanned {
    neg: bool,
    mant: u64,
    digits: usize,
    exp10: i64,
    len: usize,
}

impl Scanned {
    /// Clinger's fast path applies: one exact operation rounds correctly.
    fn fast(&self) -> bool {
        self.digits <= 19 && self.mant < (1u64 << 53) && (-22..=22).contains(&self.exp10)
    }

    /// The correctly rounded `f64`: the fast path, else the standard
    /// library on the bytes.
    fn value(&self, s: &[u8]) -> Option<f64> {
        if self.fast() {
            let m = self.mant as f64;
            let v = if self.exp10 >= 0 {
                m * POW10[self.exp10 as usize]
            } else {
                m / POW10[(-self.exp10) as usize]
            };
            return Some(if self.neg { -v } else { v });
        }
        // Slow path: the standard library is correct for every input we
        // accept.
        std::str::from_utf8(&s[..self.len])
            .ok()?
            .parse::<f64>()
            .ok()
    }
}

/// Inverse powers of ten, each the `f64` nearest `10^-k`.
const INV_POW10: [f64; 23] = [
    1e0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14,
    1e-15, 1e-16, 1e-17, 1e-18, 1e-19, 1e-20, 1e-21, 1e-22,
];

/// `f64` units in the last place, either side of an `f32` rounding
/// midpoint, within which the product by [`INV_POW10`] is not trusted: it
/// is within 2 units of the exact quotient, and the correctly rounded
/// quotient within half a unit of that.
const MIDPOINT_GUARD: i64 = 4;

/// As [`parse_prefix`], the value rounded to `f32` as `v as f32` rounds the
/// `f64` (so equal to it, bit for bit), with a multiply where the `f64` path
/// divides: the product is off the correctly rounded quotient by a few
/// units of its last place, which changes its `f32` rounding only near the
/// midpoint between two `f32` values; there the division decides.
pub fn parse_prefix_f32(s: &[u8]) -> Option<(f32, usize)> {
    let n = scan(s)?;
    if n.fast() && n.exp10 < 0 {
        let w = n.mant as f64 * INV_POW10[(-n.exp10) as usize];
        // The low 29 bits of the f64 significand are what f32 rounds off;
        // the midpoint is 1 << 28 of them.
        let off = (w.to_bits() & ((1 << 29) - 1)) as i64 - (1 << 28);
        if off.abs() > MIDPOINT_GUARD {
            let v = w as f32;
            return Some((if n.neg { -v } else { v }, n.len));
        }
    }
    Some((n.value(s)? as f32, n.len))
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

    #[test]
    fn eight_digits_at_a_time() {
        let word = |s: &[u8]| u64::from_le_bytes(s.try_into().unwrap());
        assert_eq!(eight_digits_value(word(b"12345678")), 12_345_678);
        assert_eq!(eight_digits_value(word(b"00000000")), 0);
        assert_eq!(eight_digits_value(word(b"99999999")), 99_999_999);
        assert!(eight_digits(word(b"01234567")));
        // Every byte that is not a digit, in every place.
        for place in 0..8 {
            for b in 0..=255u8 {
                let mut w = *b"55555555";
                w[place] = b;
                assert_eq!(eight_digits(word(&w)), b.is_ascii_digit(), "{b} at {place}");
            }
        }
    }

    #[test]
    fn the_f32_path_near_f32_midpoints() {
        // Decimals at and next to the midpoint between two f32 values (the
        // multiply would round them wrong without the guard), and every f32
        // printed shortest, over a spread of magnitudes.
        let mut checked = 0;
        for bits in (0x3000_0000u32..0x5000_0000).step_by(0x0001_3579) {
            let a = f32::from_bits(bits);
            let b = f32::from_bits(bits + 1);
            let mid = (a as f64 + b as f64) / 2.0;
            for x in [mid, mid.next_up(), mid.next_down(), a as f64] {
                // 15 and 16 significant digits: the fast path's.
                for s in [format!("{x:.14e}"), format!("{x:.15e}"), format!("{a}")] {
                    let want = parse_prefix(s.as_bytes()).map(|(v, k)| ((v as f32).to_bits(), k));
                    let got = parse_prefix_f32(s.as_bytes()).map(|(v, k)| (v.to_bits(), k));
                    assert_eq!(got, want, "{s}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000, "{checked}");
    }

    #[test]
    fn the_prefix_stops_where_the_number_does() {
        assert_eq!(parse_prefix(b"12.5 3"), Some((12.5, 4)));
        assert_eq!(
            parse_prefix(b"-0.0417083750417\n"),
            Some((-0.0417083750417, 16))
        );
        assert_eq!(parse_prefix(b"1e5x"), Some((1e5, 3)));
        assert_eq!(parse_prefix(b"1.5.3"), Some((1.5, 3)));
        for cut in [&b"1e"[..], b"1e+ 2", b"- 1", b". 5", b"x1"] {
            assert_eq!(parse_prefix(cut), None, "{:?}", cut);
        }
    }

    proptest! {
        #[test]
        fn the_prefix_of_a_token_and_what_follows_is_the_token(int in "[0-9]{0,30}", frac in proptest::option::of("[0-9]{0,30}"), exp in proptest::option::of(-330i32..330), sign in "[+-]?", tail in "[ \t\r\na-z.+-]{0,3}") {
            let mut s = format!("{sign}{int}");
            if let Some(f) = &frac { s.push('.'); s.push_str(f); }
            if let Some(e) = exp { s.push_str(&format!("e{e}")); }
            let token = s.clone();
            s.push_str(&tail);
            let want = parse_f64(token.as_bytes());
            match parse_prefix(s.as_bytes()) {
                // A number followed by a delimiter: the token's value.
                Some((v, k)) if k == token.len() => prop_assert_eq!(Some(v.to_bits()), want.map(f64::to_bits), "{}", s),
                // Longer: the tail continued it ("5" + "e" is not; "5" +
                // ".": 5.), and that prefix parses as a token itself.
                Some((v, k)) => prop_assert_eq!(parse_f64(&s.as_bytes()[..k]).map(f64::to_bits), Some(v.to_bits()), "{}", s),
                None => prop_assert!(want.is_none() || !tail.is_empty(), "{}", s),
            }
        }

        #[test]
        fn the_f32_path_is_the_f64_value_rounded(int in "[0-9]{0,12}", frac in "[0-9]{0,14}", exp in proptest::option::of(-30i32..30), tail in "[ \n]?") {
            let mut s = int.clone();
            if !frac.is_empty() { s.push('.'); s.push_str(&frac); }
            if let Some(e) = exp { s.push_str(&format!("e{e}")); }
            let want = parse_prefix(s.as_bytes()).map(|(v, k)| ((v as f32).to_bits(), k));
            let got = parse_prefix_f32(s.as_bytes()).map(|(v, k)| (v.to_bits(), k));
            prop_assert_eq!(got, want, "{}", s);
            s.push_str(&tail);
            let neg = format!("-{s}");
            let want = parse_prefix(neg.as_bytes()).map(|(v, k)| ((v as f32).to_bits(), k));
            let got = parse_prefix_f32(neg.as_bytes()).map(|(v, k)| (v.to_bits(), k));
            prop_assert_eq!(got, want, "{}", neg);
        }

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
