//! A BVH file read a block at a time: the header parsed once, then the
//! frame lines scanned in blocks of [`BLOCK_BYTES`], so a file of any size
//! is read in bounded memory (two blocks and their values, not the file).
//! What ingest uses for files over `ingest::STREAM_BYTES`. The same
//! parser (`Parser::header`, `scan_frames`) reads both ways, so the values,
//! the errors and their line numbers are those of [`super::parse`]
//! (tested on every shipped fixture, in blocks of a few bytes too).

use super::{
    Hierarchy, MotionHeader, ParseError, ParseErrorKind, Parser, ReadError, SampledFrames,
    scan_frames,
};
use rayon::prelude::*;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Bytes of frame lines scanned at a time.
pub const BLOCK_BYTES: usize = 8 << 20;

/// The header must end within this many bytes (a hierarchy of the
/// parser's maximum node count is far smaller).
pub const MAX_HEADER_BYTES: usize = 64 << 20;

/// Files over this are refused even streamed: their frames would not fit
/// the store's 32-bit frame ids anyway.
pub const MAX_STREAMED_BYTES: u64 = 256 << 30;

/// An open BVH file whose header is parsed and whose frame lines are read
/// when asked ([`Streamed::scan`]).
#[derive(Debug)]
pub struct Streamed {
    path: PathBuf,
    pub hierarchy: Hierarchy,
    head: MotionHeader,
    /// Byte offset of the first frame line.
    data_start: u64,
    /// Lines before it.
    header_lines: usize,
    /// Bytes scanned per block (tests use tiny blocks).
    block: usize,
    /// The file's size when it was opened.
    file_bytes: u64,
}

impl Streamed {
    /// Opens `path` and parses its header.
    pub fn open(path: &Path) -> Result<Streamed, ReadError> {
        Streamed::open_with_block(path, BLOCK_BYTES)
    }

    /// As [`Streamed::open`], scanning `block` bytes at a time.
    pub fn open_with_block(path: &Path, block: usize) -> Result<Streamed, ReadError> {
        let io = |error| ReadError::Io {
            file: path.to_path_buf(),
            error,
        };
        let file_bytes = super::check_size(path, MAX_STREAMED_BYTES, "")?;
        // Read a prefix that ends at a line end, longer until the header
        // parses (or the limit is reached).
        let mut f = std::fs::File::open(path).map_err(io)?;
        let mut prefix: Vec<u8> = Vec::new();
        let mut want = 1 << 16;
        loop {
            let before = prefix.len();
            (&mut f)
                .take((want - before) as u64)
                .read_to_end(&mut prefix)
                .map_err(io)?;
            let at_end = prefix.len() < want;
            // A first line longer than the prefix is judged as it starts
            // (it cannot complete a header).
            let cut = match prefix.iter().rposition(|&b| b == b'\n') {
                Some(i) if !at_end => i + 1,
                _ => prefix.len(),
            };
            let bom = if prefix.starts_with(b"\xEF\xBB\xBF") {
                3
            } else {
                0
            };
            let mut p = Parser::new(&prefix[..cut], path);
            match p.header() {
                Ok((hierarchy, head)) => {
                    return Ok(Streamed {
                        path: path.to_path_buf(),
                        hierarchy,
                        head,
                        data_start: (bom + p.lines.pos) as u64,
                        header_lines: p.lines.line,
                        block: block.max(1),
                        file_bytes,
                    });
                }
                Err(e) if !at_end && matches!(e.kind, ParseErrorKind::UnexpectedEof { .. }) => {
                    if want >= MAX_HEADER_BYTES {
                        return Err(ReadError::Parse(ParseError {
                            file: path.to_path_buf(),
                            line: e.line,
                            kind: ParseErrorKind::Expected {
                                expected: format!(
                                    "the MOTION header within the first {MAX_HEADER_BYTES} bytes"
                                ),
                                found: "a longer header".into(),
                            },
                        }));
                    }
                    want *= 4;
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// The file's size when it was opened.
    pub fn file_bytes(&self) -> u64 {
        self.file_bytes
    }

    /// Frames the header declares (the scan checks it).
    pub fn declared_frames(&self) -> usize {
        self.head.declared
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f64 {
        self.head.frame_time
    }

    /// Values per frame line.
    pub fn stride(&self) -> usize {
        self.head.stride
    }

    /// Reads the whole file once: `hasher` (if any) sees every byte, and
    /// `each(first, values)` every block of frames (`values` holds whole
    /// frames, `first` the index of its first). Returns the frame count,
    /// which must be the declared one.
    pub fn scan(
        &self,
        hasher: Option<&mut blake3::Hasher>,
        mut each: impl FnMut(usize, &[f32]),
    ) -> Result<usize, ReadError> {
        let mut frames = 0usize;
        let parts = 2 * rayon::current_num_threads();
        self.blocks(hasher, |data, line| {
            // The block's lines in parts scanned in parallel, handed on in
            // order; the first error in the file's order wins.
            let mut pieces: Vec<(&[u8], usize)> = Vec::with_capacity(parts);
            let (mut rest, mut before) = (data, line);
            for k in (1..parts).rev() {
                let cut = line_cut(&rest[..rest.len() - rest.len() * k / (k + 1)]);
                let (piece, tail) = rest.split_at(cut);
                pieces.push((piece, before));
                before += line_ends(piece);
                rest = tail;
            }
            pieces.push((rest, before));
            let scanned: Vec<_> = pieces
                .par_iter()
                .map(|&(piece, before)| {
                    let mut values = Vec::new();
                    scan_frames(piece, before, self.head.stride, &mut values).map(|n| (n, values))
                })
                .collect();
            for r in scanned {
                let (n, values) = r.map_err(|(l, kind)| self.err(l, kind))?;
                if n > 0 {
                    each(frames, &values);
                }
                frames += n;
            }
            Ok(())
        })?;
        self.head
            .check_count(frames)
            .map_err(|kind| self.err(self.head.frames_line, kind))?;
        Ok(frames)
    }

    /// The frames `wanted` (ascending indices) and, in the same read, the
    /// file's hash. Only the wanted lines are parsed (the others are
    /// counted: a frame is a line that is not blank, as in the parser), so
    /// a bad value elsewhere is found by [`Streamed::scan`], not here.
    pub fn sample(&self, wanted: &[usize]) -> Result<(SampledFrames, [u8; 32]), ReadError> {
        let stride = self.head.stride;
        let mut hasher = blake3::Hasher::new();
        let mut out = SampledFrames {
            count: 0,
            stride,
            index: Vec::with_capacity(wanted.len()),
            values: Vec::with_capacity(wanted.len() * stride),
        };
        let (mut next, mut frame) = (0usize, 0usize);
        self.blocks(Some(&mut hasher), |data, line| {
            let mut no = line;
            let mut start = 0;
            while start < data.len() {
                let end =
                    memchr::memchr2(b'\n', b'\r', &data[start..]).map_or(data.len(), |i| start + i);
                no += 1;
                let text = &data[start..end];
                if text.iter().any(|&b| b != b' ' && b != b'\t') {
                    if next < wanted.len() && wanted[next] == frame {
                        scan_frames(text, no - 1, stride, &mut out.values)
                            .map_err(|(l, kind)| self.err(l, kind))?;
                        out.index.push(frame);
                        next += 1;
                    }
                    frame += 1;
                }
                start = end + 1;
                if data.get(end) == Some(&b'\r') && data.get(end + 1) == Some(&b'\n') {
                    start += 1;
                }
            }
            Ok(())
        })?;
        out.count = frame;
        Ok((out, *hasher.finalize().as_bytes()))
    }

    /// The error of a file of `found` frames where the header declares
    /// another count.
    pub fn count_error(&self, found: usize) -> ReadError {
        let kind = ParseErrorKind::FrameCount {
            declared: self.head.declared,
            found,
        };
        self.err(self.head.frames_line, kind)
    }

    fn err(&self, line: usize, kind: ParseErrorKind) -> ReadError {
        ReadError::Parse(ParseError {
            file: self.path.clone(),
            line,
            kind,
        })
    }

    /// Reads the file in blocks, hashing every byte into `hasher` (if
    /// any), and hands `each(lines, line_before)` the frame lines of each
    /// block, whole lines only, with the number of the line before them.
    fn blocks(
        &self,
        mut hasher: Option<&mut blake3::Hasher>,
        mut each: impl FnMut(&[u8], usize) -> Result<(), ReadError>,
    ) -> Result<(), ReadError> {
        let io = |error| ReadError::Io {
            file: self.path.clone(),
            error,
        };
        let mut f = std::fs::File::open(&self.path).map_err(io)?;
        let mut buf: Vec<u8> = Vec::with_capacity(self.block + (1 << 16));
        let (mut offset, mut line) = (0u64, self.header_lines);
        loop {
            let carried = buf.len();
            (&mut f)
                .take(self.block as u64)
                .read_to_end(&mut buf)
                .map_err(io)?;
            let eof = buf.len() == carried;
            if let Some(h) = hasher.as_deref_mut() {
                h.update(&buf[carried..]);
            }
            // The header's bytes are hashed, not scanned.
            let skip = (self.data_start.saturating_sub(offset) as usize).min(buf.len());
            offset += (buf.len() - carried) as u64;
            let data = &buf[skip..];
            let cut = if eof { data.len() } else { line_cut(data) };
            if cut == 0 && data.len() > MAX_HEADER_BYTES {
                return Err(self.err(
                    line + 1,
                    ParseErrorKind::Expected {
                        expected: format!("frame lines shorter than {MAX_HEADER_BYTES} bytes"),
                        found: "a longer line".into(),
                    },
                ));
            }
            each(&data[..cut], line)?;
            line += line_ends(&data[..cut]);
            buf.drain(..skip + cut);
            if eof {
                return Ok(());
            }
        }
    }
}

/// Where to end a block of frame lines: after its last `\n`, else after
/// its last lone `\r` that is not the block's last byte (it may be half
/// of a `\r\n`), else nowhere (a line longer than the block: the next
/// read adds to it).
fn line_cut(data: &[u8]) -> usize {
    if let Some(i) = data.iter().rposition(|&b| b == b'\n') {
        return i + 1;
    }
    let body = &data[..data.len().saturating_sub(1)];
    body.iter().rposition(|&b| b == b'\r').map_or(0, |i| i + 1)
}

/// Line terminators in `data` (`\r\n` counts once).
fn line_ends(data: &[u8]) -> usize {
    memchr::memchr2_iter(b'\n', b'\r', data)
        .filter(|&i| data[i] == b'\n' || data.get(i + 1) != Some(&b'\n'))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shipped BVH (good and bad), in blocks of 7, 100 and 4096 bytes
    /// and the default: the same hierarchy, values, count and errors
    /// (line and kind) as parsing the whole file.
    #[test]
    fn streamed_equals_parsed_on_every_fixture() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let mut files = super::super::fixture_files();
        assert!(files.len() > 30, "fixtures found: {}", files.len());
        // Line ends of other systems, and a byte-order mark.
        let dir = tempfile::tempdir().expect("temporary folder");
        let walk = std::fs::read(root.join("bad/good_walk_5_frames.bvh")).expect("fixture");
        let text = String::from_utf8(walk)
            .expect("UTF-8")
            .replace("\r\n", "\n");
        for (name, bytes) in [
            ("crlf.bvh", text.replace('\n', "\r\n").into_bytes()),
            ("cr.bvh", text.replace('\n', "\r").into_bytes()),
            (
                "bom.bvh",
                [b"\xEF\xBB\xBF".as_slice(), text.as_bytes()].concat(),
            ),
            (
                "crlf_bad.bvh",
                text.replace('\n', "\r\n")
                    .replacen("0.0", "x", 3)
                    .into_bytes(),
            ),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, bytes).expect("write");
            files.push(p);
        }
        let (mut good, mut bad) = (0, 0);
        for path in &files {
            let bytes = std::fs::read(path).expect("fixture");
            let whole = super::super::parse(&bytes, path);
            for block in [7, 100, 4096, BLOCK_BYTES] {
                let streamed = Streamed::open_with_block(path, block).and_then(|s| {
                    let mut values = Vec::new();
                    let mut hasher = blake3::Hasher::new();
                    let n = s.scan(Some(&mut hasher), |first, v| {
                        assert_eq!(first * s.stride(), values.len(), "{}", path.display());
                        values.extend_from_slice(v);
                    })?;
                    assert_eq!(hasher.finalize(), blake3::hash(&bytes));
                    Ok((s, n, values))
                });
                match (&whole, streamed) {
                    (Ok(b), Ok((s, n, values))) => {
                        assert_eq!(s.hierarchy, b.hierarchy, "{}", path.display());
                        assert_eq!(n, b.motion.frame_count);
                        assert_eq!(s.frame_time(), b.motion.frame_time);
                        assert_eq!(values, b.motion.values, "{} block {block}", path.display());
                    }
                    (Err(e), Err(ReadError::Parse(f))) => {
                        assert_eq!(
                            (e.line, &e.kind),
                            (f.line, &f.kind),
                            "{} block {block}",
                            path.display()
                        );
                    }
                    (w, s) => panic!(
                        "{} block {block}: whole {:?}, streamed {:?}",
                        path.display(),
                        w.as_ref().err(),
                        s.err()
                    ),
                }
            }
            if whole.is_ok() {
                good += 1;
            } else {
                bad += 1;
            }
        }
        assert!(good > 10 && bad > 15, "good {good}, bad {bad}");
    }

    #[test]
    fn sampled_frames_are_the_parsed_ones() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cmu_12_01_walk.bvh");
        let b = super::super::read_file(&path).expect("fixture");
        let s = Streamed::open_with_block(&path, 1000).expect("open");
        let wanted = crate::skeleton::analysis_frames(s.declared_frames());
        let (got, hash) = s.sample(&wanted).expect("sample");
        assert_eq!(
            hash,
            *blake3::hash(&std::fs::read(&path).unwrap()).as_bytes()
        );
        assert_eq!(got.index, wanted);
        for &f in &wanted {
            assert_eq!(super::super::Frames::frame(&got, f), b.motion.frame(f));
        }
    }

    /// Files longer than the first read, without a line end in it: the
    /// whole-file parser's error.
    #[test]
    fn a_long_first_line_is_the_parsers_error() {
        let dir = tempfile::tempdir().expect("temporary folder");
        for (name, bytes) in [
            ("x.bvh", vec![b'x'; 300_000]),
            (
                "nul.bvh",
                [b"HIERARCHY ".as_slice(), &[0u8; 300_000]].concat(),
            ),
            (
                "h.bvh",
                [b"HIERARCHY".as_slice(), &[b' '; 300_000], b"\nROOT"].concat(),
            ),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, &bytes).expect("write");
            let whole = super::super::parse(&bytes, &p).expect_err("bad file");
            match Streamed::open(&p) {
                Err(ReadError::Parse(e)) => {
                    assert_eq!((e.line, &e.kind), (whole.line, &whole.kind), "{name}")
                }
                other => panic!("{name}: {:?}", other.err()),
            }
        }
    }

    #[test]
    fn line_ends_and_cuts() {
        assert_eq!(line_ends(b"a\nb\r\nc\rd"), 3);
        assert_eq!(line_cut(b"1 2\n3 4\n5"), 8);
        assert_eq!(line_cut(b"1 2\r3 4\r"), 4);
        assert_eq!(line_cut(b"1 2 3"), 0);
    }
}
