//! The packed form of a frame's directions: the one owner of the bytes a
//! stored frame and the index file's compact copy are made of (schema.md,
//! sections 5 and 6). Octahedral encoding of each unit direction, two
//! coordinates of `bits` bits each, bit-packed little-endian.

use super::{DIRECTIONS, Directions};
use glam::Vec3;

/// Bits per octahedral coordinate of a stored frame.
pub const STORE_BITS: u32 = 12;
/// A narrower width, decoded by the same fast path as [`STORE_BITS`]: the
/// index file's compact copy until format 6 (format 7 keeps 8-bit
/// Cartesian codes, `crate::index::cells`).
pub const INDEX_BITS: u32 = 10;

/// Bytes of a frame packed at `bits` per coordinate (every direction, two
/// coordinates each, bit-packed little-endian).
pub const fn frame_bytes(bits: u32) -> usize {
    (DIRECTIONS * 2 * bits as usize).div_ceil(8)
}

/// Bytes per stored frame.
pub const FRAME_BYTES: usize = frame_bytes(STORE_BITS);
/// Bytes per frame of the index file's copy.
pub const INDEX_FRAME_BYTES: usize = frame_bytes(INDEX_BITS);

fn sign(x: f32) -> f32 {
    if x >= 0.0 { 1.0 } else { -1.0 }
}

/// Octahedral encoding of a unit vector in two integers of `bits` bits
/// (1 ..= 2^bits - 1 each); the zero vector is `(0, 0)`.
pub fn encode_direction(v: Vec3, bits: u32) -> [u32; 2] {
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    if l1.is_nan() || l1 <= 1e-12 {
        return [0, 0];
    }
    let n = v / l1;
    let (a, b) = if n.z >= 0.0 {
        (n.x, n.y)
    } else {
        ((1.0 - n.y.abs()) * sign(n.x), (1.0 - n.x.abs()) * sign(n.y))
    };
    let q = ((1u32 << bits) - 2) as f32;
    let enc = |x: f32| round_to_u32((x.clamp(-1.0, 1.0) + 1.0) * 0.5 * q) + 1;
    [enc(a), enc(b)]
}

/// `x.round() as u32` for `x` in `[0, 2^23)` (and NaN, which gives 0 as
/// `as` does), without the library call a baseline x86-64 build makes for
/// `round`: the truncation, plus one when what is left is at least a half.
/// `x - t` is exact below 2^23, so the halves are judged as `round` judges
/// them (away from zero).
#[inline]
fn round_to_u32(x: f32) -> u32 {
    let t = x as u32;
    t + ((x - t as f32) >= 0.5) as u32
}

pub fn decode_direction(c: [u32; 2], bits: u32) -> Vec3 {
    if c[0] == 0 || c[1] == 0 {
        return Vec3::ZERO;
    }
    let q = ((1u32 << bits) - 2) as f32;
    let dec = |v: u32| (v - 1) as f32 / q * 2.0 - 1.0;
    unfold(dec(c[0]), dec(c[1]))
}

/// The unit vector of octahedral coordinates `(a, b)` in [-1, 1].
#[inline]
fn unfold(mut a: f32, mut b: f32) -> Vec3 {
    let z = 1.0 - a.abs() - b.abs();
    if z < 0.0 {
        let (oa, ob) = (a, b);
        a = (1.0 - ob.abs()) * sign(oa);
        b = (1.0 - oa.abs()) * sign(ob);
    }
    Vec3::new(a, b, z).normalize()
}

/// Appends one frame's directions packed at `bits` per coordinate.
pub fn encode_frame_bits(dirs: &Directions, bits: u32, out: &mut Vec<u8>) {
    let (mut acc, mut n) = (0u64, 0u32);
    for d in dirs {
        for c in encode_direction(*d, bits) {
            acc |= (c as u64) << n;
            n += bits;
            while n >= 8 {
                out.push(acc as u8);
                acc >>= 8;
                n -= 8;
            }
        }
    }
    if n > 0 {
        out.push(acc as u8);
    }
}

/// Decodes one frame packed at `bits` per coordinate.
pub fn decode_frame_bits(bytes: &[u8], bits: u32) -> Directions {
    match bits {
        STORE_BITS => decode_packed::<STORE_BITS>(bytes, &DECODED_12),
        INDEX_BITS => decode_packed::<INDEX_BITS>(bytes, &DECODED_10),
        _ => decode_frame_slow(bytes, bits),
    }
}

/// `decode_direction`'s coordinate values, by code, for one width.
fn decoded_values(bits: u32) -> Vec<f32> {
    let q = ((1u32 << bits) - 2) as f32;
    (0..1u32 << bits)
        .map(|v| {
            if v == 0 {
                0.0
            } else {
                (v - 1) as f32 / q * 2.0 - 1.0
            }
        })
        .collect()
}

static DECODED_12: std::sync::LazyLock<Vec<f32>> =
    std::sync::LazyLock::new(|| decoded_values(STORE_BITS));
static DECODED_10: std::sync::LazyLock<Vec<f32>> =
    std::sync::LazyLock::new(|| decoded_values(INDEX_BITS));

/// The scans' decoder (the same values as `decode_frame_slow`, tested):
/// each code read from a 4-byte window at its bit offset, its coordinate
/// from a table.
fn decode_packed<const BITS: u32>(bytes: &[u8], values: &[f32]) -> Directions {
    let len = frame_bytes(BITS);
    let mut buf = [0u8; frame_bytes(STORE_BITS) + 4];
    buf[..len].copy_from_slice(&bytes[..len]);
    let mask = (1u32 << BITS) - 1;
    let code = |j: usize| -> u32 {
        let bit = j * BITS as usize;
        let w = u32::from_le_bytes(buf[bit / 8..bit / 8 + 4].try_into().expect("4 bytes"));
        (w >> (bit % 8)) & mask
    };
    // Branch-free over arrays (the compiler vectorises it): `unfold` and
    // glam's `normalize`, operation for operation.
    let (mut a, mut b, mut live) = ([0f32; DIRECTIONS], [0f32; DIRECTIONS], [0f32; DIRECTIONS]);
    for p in 0..DIRECTIONS {
        let (ca, cb) = (code(2 * p), code(2 * p + 1));
        a[p] = values[ca as usize];
        b[p] = values[cb as usize];
        live[p] = if ca == 0 || cb == 0 { 0.0 } else { 1.0 };
    }
    let (mut x, mut y, mut z) = ([0f32; DIRECTIONS], [0f32; DIRECTIONS], [0f32; DIRECTIONS]);
    for p in 0..DIRECTIONS {
        let (pa, pb) = (a[p], b[p]);
        let pz = 1.0 - pa.abs() - pb.abs();
        let fold = pz < 0.0;
        let sa = if pa >= 0.0 { 1.0 } else { -1.0 };
        let sb = if pb >= 0.0 { 1.0 } else { -1.0 };
        let fa = if fold { (1.0 - pb.abs()) * sa } else { pa };
        let fb = if fold { (1.0 - pa.abs()) * sb } else { pb };
        let r = 1.0 / (fa * fa + fb * fb + pz * pz).sqrt();
        // A zero code (the zero vector) can make `r` infinite: its lanes
        // are 0 whatever `r` is.
        let keep = live[p] != 0.0;
        x[p] = if keep { fa * r } else { 0.0 };
        y[p] = if keep { fb * r } else { 0.0 };
        z[p] = if keep { pz * r } else { 0.0 };
    }
    std::array::from_fn(|p| Vec3::new(x[p], y[p], z[p]))
}

/// The plain bit-by-bit decoder (any width): the oracle of `decode_packed`.
fn decode_frame_slow(bytes: &[u8], bits: u32) -> Directions {
    let mask = (1u64 << bits) - 1;
    let (mut acc, mut n, mut i) = (0u64, 0u32, 0usize);
    let mut next = || {
        while n < bits {
            acc |= (bytes[i] as u64) << n;
            i += 1;
            n += 8;
        }
        let v = (acc & mask) as u32;
        acc >>= bits;
        n -= bits;
        v
    };
    std::array::from_fn(|_| {
        let a = next();
        let b = next();
        decode_direction([a, b], bits)
    })
}

/// Appends one frame in the store's packing (`STORE_BITS`).
pub fn encode_frame(dirs: &Directions, out: &mut Vec<u8>) {
    encode_frame_bits(dirs, STORE_BITS, out)
}

/// Decodes one stored frame (`FRAME_BYTES` bytes).
pub fn decode_frame(bytes: &[u8]) -> Directions {
    decode_frame_bits(bytes, STORE_BITS)
}

/// The directions a frame has once stored (quantised): queries use this too,
/// so a query and a stored frame are treated alike.
pub fn quantise(dirs: &Directions) -> Directions {
    let mut bytes = Vec::with_capacity(FRAME_BYTES);
    encode_frame(dirs, &mut bytes);
    decode_frame(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn round_to_u32_is_round_on_the_codes_range() {
        // Every float within 64 ulps of each integer and each half-integer
        // of the widest code range (the cases where truncation and a half
        // decide), then a sweep of the whole range.
        let top = ((1u32 << STORE_BITS) - 2) as f32;
        let mut xs = vec![0.0f32, f32::MIN_POSITIVE, 1e-30, top, f32::NAN];
        for k in 0..=(1u32 << STORE_BITS) {
            for centre in [k as f32, k as f32 + 0.5] {
                let b = centre.to_bits();
                xs.extend((b.saturating_sub(64)..=b + 64).map(f32::from_bits));
            }
        }
        xs.extend((0..2_000_000).map(|i| i as f32 * top / 2e6));
        for x in xs {
            assert_eq!(
                round_to_u32(x),
                x.round() as u32,
                "{x:e} ({:#x})",
                x.to_bits()
            );
        }
    }

    #[test]
    fn chord_error_is_bounded_per_width() {
        // A dense grid of the sphere: the largest chord between a direction
        // and its decoded code (schema.md section 5 quotes these bounds).
        for (bits, bound) in [(STORE_BITS, 0.0011f32), (INDEX_BITS, 0.0042)] {
            let n = 1500;
            let mut worst = 0.0f32;
            for i in 0..n {
                for j in 0..n {
                    let th = std::f32::consts::PI * (i as f32 + 0.5) / n as f32;
                    let ph = std::f32::consts::TAU * (j as f32 + 0.5) / n as f32;
                    let v = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
                    worst =
                        worst.max(v.distance(decode_direction(encode_direction(v, bits), bits)));
                }
            }
            assert!(worst < bound, "{bits} bits: chord error {worst}");
            assert!(
                worst > 0.5 * bound,
                "{bits} bits: the bound {bound} is loose ({worst})"
            );
        }
    }

    proptest! {
        #[test]
        fn table_decoder_equals_the_bit_by_bit_one(
            bytes in proptest::collection::vec(any::<u8>(), frame_bytes(STORE_BITS)),
        ) {
            for bits in [STORE_BITS, INDEX_BITS] {
                let b = &bytes[..frame_bytes(bits)];
                let (fast, slow) = (decode_frame_bits(b, bits), decode_frame_slow(b, bits));
                let bits_of = |v: &[Vec3]| -> Vec<u32> {
                    v.iter().flat_map(|p| p.to_array()).map(f32::to_bits).collect()
                };
                prop_assert_eq!(bits_of(&fast), bits_of(&slow));
            }
        }

        #[test]
        fn directions_survive_quantisation(x in -1.0f32..1.0, y in -1.0f32..1.0, z in -1.0f32..1.0) {
            let v = Vec3::new(x, y, z);
            prop_assume!(v.length() > 1e-3);
            let v = v.normalize();
            // Chord length (= angle for small angles; acos is too coarse in
            // f32): 12 bits per coordinate stay within 2e-3, 10 bits 8e-3.
            for (bits, tol) in [(STORE_BITS, 2e-3f32), (INDEX_BITS, 8e-3)] {
                let back = decode_direction(encode_direction(v, bits), bits);
                prop_assert!((back - v).length() < tol, "{} bits: {} -> {}", bits, v, back);
            }
        }

        #[test]
        fn frames_pack_and_unpack(seed in 0u64..1000) {
            let mut rng = crate::variants::Rng::new(seed);
            let dirs: Directions = std::array::from_fn(|i| if i % 9 == 0 { Vec3::ZERO } else {
                Vec3::new(rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32).normalize_or_zero()
            });
            for bits in [STORE_BITS, INDEX_BITS] {
                let mut bytes = Vec::new();
                encode_frame_bits(&dirs, bits, &mut bytes);
                prop_assert_eq!(bytes.len(), frame_bytes(bits));
                let back = decode_frame_bits(&bytes, bits);
                for (a, b) in dirs.iter().zip(&back) {
                    let single = decode_direction(encode_direction(*a, bits), bits);
                    prop_assert_eq!(single, *b);
                }
            }
        }
    }

    #[test]
    fn zero_and_axes() {
        for bits in [STORE_BITS, INDEX_BITS] {
            assert_eq!(
                decode_direction(encode_direction(Vec3::ZERO, bits), bits),
                Vec3::ZERO
            );
            for v in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
                assert!(
                    decode_direction(encode_direction(v, bits), bits).abs_diff_eq(v, 2e-3),
                    "{v}"
                );
            }
        }
    }
}
