//! Every byte layout of the store: bincode 2 records and the raw descriptor
//! chunks. The only module that knows bincode. `schema.md` specifies the
//! bytes, so the format outlives the crate.

use crate::descriptor::POINTS;
use bincode::{Decode, Encode};
use glam::Vec3;

/// bincode 2 `standard()` configuration: little-endian, variable-length
/// integers (see schema.md for the exact bytes).
fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// A record could not be decoded: the store is damaged or not ours.
#[derive(Debug, thiserror::Error)]
#[error("cannot decode a stored {what}: {detail}")]
pub struct CodecError {
    pub what: &'static str,
    pub detail: String,
}

/// A skeleton, shared by every clip that has it.
#[derive(Clone, Debug, PartialEq, Encode, Decode)]
pub struct SkeletonRecord {
    /// blake3 of the hierarchy's structure (names, parents, offsets,
    /// channels): the deduplication key.
    pub fingerprint: [u8; 32],
    /// Joint (ROOT/JOINT) names in file order.
    pub joints: Vec<String>,
    /// Parent of each joint as an index into `joints`, `u32::MAX` for a root.
    pub parents: Vec<u32>,
    /// Group of each joint (`Group as u8`).
    pub groups: Vec<u8>,
    /// Up axis: axis index * 2 + (1 if negative).
    pub up_axis: u8,
    /// Size measure in file units.
    pub size: f32,
}

/// One stored clip (one file).
#[derive(Clone, Debug, PartialEq, Encode, Decode)]
pub struct ClipRecord {
    /// The clip's name: its path relative to the folder it was ingested
    /// from, `/`-separated.
    pub name: String,
    /// The absolute path it was read from.
    pub source: String,
    /// blake3 of the file's bytes.
    pub content_hash: [u8; 32],
    pub frame_time: f64,
    pub frame_count: u32,
    pub skeleton: u64,
    /// Global id of frame 0; frames are `first_gid .. first_gid + frame_count`.
    pub first_gid: u64,
    pub file_bytes: u64,
    /// Seconds since the Unix epoch.
    pub ingested_unix: u64,
}

pub fn encode<T: Encode>(v: &T) -> Vec<u8> {
    bincode::encode_to_vec(v, config()).expect("encoding into a Vec cannot fail")
}

pub fn decode<T: Decode<()>>(bytes: &[u8], what: &'static str) -> Result<T, CodecError> {
    let (v, used) = bincode::decode_from_slice(bytes, config()).map_err(|e| CodecError {
        what,
        detail: e.to_string(),
    })?;
    if used != bytes.len() {
        return Err(CodecError {
            what,
            detail: format!("{} trailing bytes", bytes.len() - used),
        });
    }
    Ok(v)
}

pub fn u64_bytes(v: u64) -> [u8; 8] {
    v.to_le_bytes()
}

pub fn read_u64(bytes: &[u8], what: &'static str) -> Result<u64, CodecError> {
    let a: [u8; 8] = bytes.try_into().map_err(|_| CodecError {
        what,
        detail: format!("expected 8 bytes, found {}", bytes.len()),
    })?;
    Ok(u64::from_le_bytes(a))
}

pub fn read_u32(bytes: &[u8], what: &'static str) -> Result<u32, CodecError> {
    let a: [u8; 4] = bytes.try_into().map_err(|_| CodecError {
        what,
        detail: format!("expected 4 bytes, found {}", bytes.len()),
    })?;
    Ok(u32::from_le_bytes(a))
}

/// Bits per octahedral coordinate of a stored frame.
pub const STORE_BITS: u32 = 12;
/// Bits per coordinate of the compact copy kept in the index file.
pub const INDEX_BITS: u32 = 10;

/// Bytes of a frame packed at `bits` per coordinate (38 directions, two
/// coordinates each, bit-packed little-endian).
pub const fn frame_bytes(bits: u32) -> usize {
    (POINTS * 2 * bits as usize).div_ceil(8)
}

/// Bytes per stored frame (114).
pub const FRAME_BYTES: usize = frame_bytes(STORE_BITS);
/// Bytes per frame of the index file's copy (95).
pub const INDEX_FRAME_BYTES: usize = frame_bytes(INDEX_BITS);

/// Frames per descriptor chunk (one redb value): 128 * 114 = 14,592 bytes,
/// with room for redb's own bytes within four 4 KiB pages.
pub const CHUNK_FRAMES: usize = 128;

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
    let enc = |x: f32| ((x.clamp(-1.0, 1.0) + 1.0) * 0.5 * q).round() as u32 + 1;
    [enc(a), enc(b)]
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

/// Appends one frame's 38 directions packed at `bits` per coordinate.
pub fn encode_frame_bits(dirs: &[Vec3], bits: u32, out: &mut Vec<u8>) {
    debug_assert_eq!(dirs.len(), POINTS);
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

/// Decodes one frame packed at `bits` per coordinate into `out`.
pub fn decode_frame_bits(bytes: &[u8], bits: u32, out: &mut Vec<Vec3>) {
    match bits {
        STORE_BITS => decode_packed::<STORE_BITS>(bytes, &DECODED_12, out),
        INDEX_BITS => decode_packed::<INDEX_BITS>(bytes, &DECODED_10, out),
        _ => decode_frame_slow(bytes, bits, out),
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
fn decode_packed<const BITS: u32>(bytes: &[u8], values: &[f32], out: &mut Vec<Vec3>) {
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
    let (mut a, mut b, mut live) = ([0f32; POINTS], [0f32; POINTS], [0f32; POINTS]);
    for p in 0..POINTS {
        let (ca, cb) = (code(2 * p), code(2 * p + 1));
        a[p] = values[ca as usize];
        b[p] = values[cb as usize];
        live[p] = if ca == 0 || cb == 0 { 0.0 } else { 1.0 };
    }
    let (mut x, mut y, mut z) = ([0f32; POINTS], [0f32; POINTS], [0f32; POINTS]);
    for p in 0..POINTS {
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
    out.clear();
    out.extend((0..POINTS).map(|p| Vec3::new(x[p], y[p], z[p])));
}

/// The plain bit-by-bit decoder (any width): the oracle of `decode_packed`.
fn decode_frame_slow(bytes: &[u8], bits: u32, out: &mut Vec<Vec3>) {
    out.clear();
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
    for _ in 0..POINTS {
        let a = next();
        let b = next();
        out.push(decode_direction([a, b], bits));
    }
}

/// Appends one frame in the store's packing (`STORE_BITS`).
pub fn encode_frame(dirs: &[Vec3], out: &mut Vec<u8>) {
    encode_frame_bits(dirs, STORE_BITS, out)
}

/// Decodes one stored frame (`FRAME_BYTES` bytes) into `out`.
pub fn decode_frame(bytes: &[u8], out: &mut Vec<Vec3>) {
    decode_frame_bits(bytes, STORE_BITS, out)
}

/// The directions a frame has once stored (quantised): queries use this too,
/// so a query and a stored frame are treated alike.
pub fn quantise(dirs: &[Vec3]) -> Vec<Vec3> {
    let mut bytes = Vec::with_capacity(FRAME_BYTES);
    encode_frame(dirs, &mut bytes);
    let mut out = Vec::with_capacity(POINTS);
    decode_frame(&bytes, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn table_decoder_equals_the_bit_by_bit_one(
            bytes in proptest::collection::vec(any::<u8>(), frame_bytes(STORE_BITS)),
        ) {
            for bits in [STORE_BITS, INDEX_BITS] {
                let b = &bytes[..frame_bytes(bits)];
                let (mut fast, mut slow) = (Vec::new(), Vec::new());
                decode_frame_bits(b, bits, &mut fast);
                decode_frame_slow(b, bits, &mut slow);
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
            let dirs: Vec<Vec3> = (0..POINTS)
                .map(|i| if i % 9 == 0 { Vec3::ZERO } else {
                    Vec3::new(rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32).normalize_or_zero()
                })
                .collect();
            for bits in [STORE_BITS, INDEX_BITS] {
                let mut bytes = Vec::new();
                encode_frame_bits(&dirs, bits, &mut bytes);
                prop_assert_eq!(bytes.len(), frame_bytes(bits));
                let mut back = Vec::new();
                decode_frame_bits(&bytes, bits, &mut back);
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

    #[test]
    fn records_round_trip_and_reject_garbage() {
        let c = ClipRecord {
            name: "a/b.bvh".into(),
            source: "/x/a/b.bvh".into(),
            content_hash: [7; 32],
            frame_time: 1.0 / 120.0,
            frame_count: 10,
            skeleton: 3,
            first_gid: 99,
            file_bytes: 1234,
            ingested_unix: 5,
        };
        let bytes = encode(&c);
        assert_eq!(decode::<ClipRecord>(&bytes, "clip").unwrap(), c);
        assert!(decode::<ClipRecord>(&bytes[..bytes.len() - 3], "clip").is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(decode::<ClipRecord>(&longer, "clip").is_err());
    }
}
