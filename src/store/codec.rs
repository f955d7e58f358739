//! Every byte layout of the store: bincode 2 records and the raw descriptor
//! chunks. The only module that knows bincode. `schema.md` specifies the
//! bytes, so the format outlives the crate.

use bincode::{Decode, Encode};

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
    /// The joint-name patterns the analysis left out (`--ignore-joints`):
    /// a file re-ingested with others is analysed again.
    pub ignore_joints: Vec<String>,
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

/// Frames per descriptor chunk (one redb value): 256 frames of 48 bytes
/// (12,288 bytes), with room for redb's own bytes within four 4 KiB pages.
pub const CHUNK_FRAMES: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;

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
            ignore_joints: vec!["Prop*".into()],
        };
        let bytes = encode(&c);
        assert_eq!(decode::<ClipRecord>(&bytes, "clip").unwrap(), c);
        assert!(decode::<ClipRecord>(&bytes[..bytes.len() - 3], "clip").is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(decode::<ClipRecord>(&longer, "clip").is_err());
    }
}
