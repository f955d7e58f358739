//! Motion files in, one in-memory model out: every reader turns its format
//! into a [`Bvh`] (a joint hierarchy with channels, and frames of channel
//! values), so nothing downstream knows which format a clip came from.
//!
//! - [`bvh`]: BVH text, and BVH written back ([`bvh::write`]).
//! - [`asf`]: CMU's ASF skeleton with AMC motion.
//! - [`gltf`] and [`fbx`]: glTF 2.0 and FBX, each animation a take,
//!   sampled into world transforms that [`scene`] turns into a BVH.
//!
//! The readers own every syntax rule, limit and parse error; they know no
//! geometry beyond what a format needs to be expressed as BVH channels
//! ([`crate::kinematics::locals`] writes those).

pub mod asf;
pub mod bvh;
pub mod fbx;
pub mod gltf;
pub mod scene;

pub use bvh::{Bvh, ReadError};

use std::path::{Path, PathBuf};

/// One animation of a file, as a BVH.
#[derive(Clone, Debug)]
pub struct Take {
    /// The animation's name (or index, when unnamed).
    pub name: String,
    pub bvh: Bvh,
    /// How it was sampled, for `skeleton` and `list` ("30 fps, its key
    /// rate").
    pub rate: String,
}

/// Every animation of a file: the usable ones and the skipped ones, with
/// the reason.
#[derive(Clone, Debug, Default)]
pub struct Takes {
    pub takes: Vec<Take>,
    pub skipped: Vec<(String, String)>,
    /// The rest pose alone, one frame (glTF and FBX): what `skeleton`,
    /// `query` and `compare` read from a file with no usable animation
    /// (ingest refuses such a file).
    pub rest: Option<Bvh>,
}

/// The formats posedb reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Bvh,
    /// CMU's AMC motion, read with its ASF skeleton.
    Amc,
    /// glTF 2.0: `.gltf` (with its buffers) or `.glb`.
    Gltf,
    Fbx,
}

impl Kind {
    /// The format of a path, by its extension (any case).
    pub fn of(p: &Path) -> Option<Kind> {
        let e = p.extension()?.to_str()?.to_ascii_lowercase();
        match e.as_str() {
            "bvh" => Some(Kind::Bvh),
            "amc" => Some(Kind::Amc),
            "gltf" | "glb" => Some(Kind::Gltf),
            "fbx" => Some(Kind::Fbx),
            _ => None,
        }
    }

    /// Whether one file can hold several animations (each a clip).
    pub fn has_takes(self) -> bool {
        matches!(self, Kind::Gltf | Kind::Fbx)
    }
}

/// Splits `FILE#ANIMATION` into the file and the animation's name or
/// index. A path that exists as written is a file, `#` and all.
pub fn split_take(p: &Path) -> (PathBuf, Option<String>) {
    if p.exists() {
        return (p.to_path_buf(), None);
    }
    let s = p.to_string_lossy();
    match s.rsplit_once('#') {
        Some((file, take)) if !file.is_empty() && Path::new(file).exists() => {
            (PathBuf::from(file), Some(take.to_string()))
        }
        _ => (p.to_path_buf(), None),
    }
}

/// Whether ingest takes a path as a motion file (by extension, any case).
pub fn is_motion_file(p: &Path) -> bool {
    Kind::of(p).is_some()
}

/// A motion file's bytes as ingest hashes them: a BVH's own bytes, or an
/// AMC's ASF ([`asf::skeleton_of`]) followed by the AMC, so that a changed
/// skeleton changes the hash too.
pub struct MotionBytes {
    path: PathBuf,
    kind: Kind,
    /// The animation `FILE#ANIMATION` asked for.
    take: Option<String>,
    /// For an AMC: its ASF and the ASF's length (the start of `bytes`).
    asf: Option<(PathBuf, usize)>,
    /// For a `.gltf`: where each external buffer's bytes start and end in
    /// `bytes` (after the JSON).
    buffers: Vec<std::ops::Range<usize>>,
    pub bytes: Vec<u8>,
}

impl MotionBytes {
    /// Reads a file (`FILE#ANIMATION` picks one animation of a glTF or
    /// FBX file): its own bytes, an AMC's ASF before it, a `.gltf`'s
    /// buffer files after it.
    pub fn read(path: &Path) -> Result<MotionBytes, ReadError> {
        let (path, take) = split_take(path);
        let kind = Kind::of(&path).unwrap_or(Kind::Bvh);
        let mut m = MotionBytes {
            path: path.clone(),
            kind,
            take,
            asf: None,
            buffers: Vec::new(),
            bytes: Vec::new(),
        };
        match kind {
            Kind::Amc => {
                let asf = asf::skeleton_of(&path)?;
                m.bytes = bvh::read_bytes(&asf)?;
                m.asf = Some((asf, m.bytes.len()));
                m.bytes.extend_from_slice(&bvh::read_bytes(&path)?);
            }
            Kind::Gltf => {
                m.bytes = bvh::read_bytes(&path)?;
                let json_len = m.bytes.len();
                for b in gltf::external_buffers(&m.bytes[..json_len], &path)? {
                    let data = bvh::read_bytes(&b).map_err(|e| ReadError::Format {
                        file: path.clone(),
                        detail: format!(
                            "glTF: buffer {} is missing or unreadable ({e})",
                            b.display()
                        ),
                    })?;
                    let start = m.bytes.len();
                    m.bytes.extend_from_slice(&data);
                    m.buffers.push(start..m.bytes.len());
                }
            }
            Kind::Bvh | Kind::Fbx => m.bytes = bvh::read_bytes(&path)?,
        }
        Ok(m)
    }

    /// The file read (without `#ANIMATION`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// blake3 of the bytes (the stored content hash).
    pub fn hash(&self) -> [u8; 32] {
        *blake3::hash(&self.bytes).as_bytes()
    }

    /// Every animation of the file; a BVH or AMC is one, named after
    /// nothing (an empty name).
    pub fn takes(&self) -> Result<Takes, ReadError> {
        let one = |bvh| Takes {
            takes: vec![Take {
                name: String::new(),
                bvh,
                rate: "the file's frame time".into(),
            }],
            skipped: Vec::new(),
            rest: None,
        };
        Ok(match (self.kind, &self.asf) {
            (Kind::Amc, Some((asf_path, len))) => {
                let skeleton = asf::parse_asf(&self.bytes[..*len], asf_path)?;
                one(asf::parse_amc(&self.bytes[*len..], &self.path, &skeleton)?)
            }
            (Kind::Gltf, _) => {
                let json_end = self.buffers.first().map_or(self.bytes.len(), |r| r.start);
                let external: Vec<Vec<u8>> = self
                    .buffers
                    .iter()
                    .map(|r| self.bytes[r.clone()].to_vec())
                    .collect();
                gltf::takes(&self.bytes[..json_end], &self.path, &external)?
            }
            (Kind::Fbx, _) => fbx::takes(&self.bytes, &self.path)?,
            _ => one(bvh::parse(&self.bytes, &self.path)?),
        })
    }

    /// The animation `FILE#ANIMATION` asked for, if any.
    pub fn wanted_take(&self) -> Option<&str> {
        self.take.as_deref()
    }

    /// The motion, as a BVH: the animation `FILE#ANIMATION` named (by name
    /// or index), else the first usable one; with its name (empty for a
    /// BVH or AMC).
    pub fn parse_take(&self) -> Result<Take, ReadError> {
        let all = self.takes()?;
        pick_take(all, self.take.as_deref(), &self.path)
    }

    /// The motion, as a BVH (see [`MotionBytes::parse_take`]).
    pub fn parse(&self) -> Result<Bvh, ReadError> {
        Ok(self.parse_take()?.bvh)
    }
}

/// The take `wanted` names (a name, else an index), or the first.
pub fn pick_take(all: Takes, wanted: Option<&str>, file: &Path) -> Result<Take, ReadError> {
    let Takes {
        mut takes,
        skipped,
        rest,
    } = all;
    let Some(w) = wanted else {
        if takes.is_empty()
            && let Some(bvh) = rest
        {
            return Ok(Take {
                name: "rest pose".into(),
                bvh,
                rate: if skipped.is_empty() {
                    "one frame: the file has no animation".into()
                } else {
                    format!(
                        "one frame: no usable animation ({})",
                        skipped
                            .iter()
                            .map(|(n, r)| format!("`{n}`: {r}"))
                            .collect::<Vec<_>>()
                            .join("; ")
                    )
                },
            });
        }
        if takes.is_empty() && skipped.is_empty() {
            return Err(ReadError::NoAnimation {
                file: file.to_path_buf(),
            });
        }
        if takes.is_empty() {
            return Err(ReadError::NoUsableAnimation {
                file: file.to_path_buf(),
                reasons: skipped
                    .iter()
                    .map(|(n, r)| format!("`{n}`: {r}"))
                    .collect::<Vec<_>>()
                    .join("; "),
            });
        }
        return Ok(takes.swap_remove(0));
    };
    if let Some(k) = takes.iter().position(|t| t.name == w) {
        return Ok(takes.swap_remove(k));
    }
    if let Ok(k) = w.parse::<usize>()
        && k < takes.len()
    {
        return Ok(takes.swap_remove(k));
    }
    let mut available: Vec<String> = takes.iter().map(|t| format!("`{}`", t.name)).collect();
    available.extend(skipped.iter().map(|(n, r)| format!("`{n}` (skipped: {r})")));
    Err(ReadError::NoSuchAnimation {
        file: file.to_path_buf(),
        wanted: w.to_string(),
        available: if available.is_empty() {
            "none".into()
        } else {
            available.join(", ")
        },
    })
}

/// Reads a motion file: BVH, AMC (with the ASF beside it), glTF or FBX
/// (`FILE#ANIMATION` for one animation; the first usable one otherwise).
pub fn read_motion(path: &Path) -> Result<Bvh, ReadError> {
    MotionBytes::read(path)?.parse()
}
