//! BVH text -> hierarchy + motion. No geometry lives here.
//!
//! The reader takes the files people actually have: any channel count and
//! order per joint (position channels on non-root joints, rotations before
//! positions), several rotation orders in one file, `End Site` (any case),
//! CRLF / LF / mixed line ends, tabs, blank lines, `Frames:<TAB>N`,
//! scientific notation (`-7.1e-015`), no final newline, names with colons,
//! dots, hyphens or spaces, a UTF-8 byte-order mark.
//!
//! It refuses, with the file, the line and what was expected: truncated
//! files, a wrong value count on a frame line, a frame count that disagrees
//! with `Frames:`, NaN / inf / out-of-range numbers, unknown keywords or
//! channel names, unbalanced braces, non-UTF-8 text in the hierarchy, empty
//! files. It never panics.

mod number;
pub mod write;

use std::fmt;
use std::path::{Path, PathBuf};

pub use number::parse_f64;

/// Nesting deeper than this is refused (a real skeleton is < 100 deep); it
/// keeps every later recursive walk bounded.
pub const MAX_DEPTH: usize = 1000;
/// Longer joint names are refused.
pub const MAX_NAME_LEN: usize = 1024;
/// At most this many nodes (joints + end sites).
pub const MAX_NODES: usize = 100_000;

/// One of the six BVH channel kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }

    /// The axis index: 0 = X, 1 = Y, 2 = Z.
    pub fn axis(self) -> usize {
        match self {
            Channel::Xposition | Channel::Xrotation => 0,
            Channel::Yposition | Channel::Yrotation => 1,
            Channel::Zposition | Channel::Zrotation => 2,
        }
    }

    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
}

/// A ROOT, JOINT or End Site.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// The name as written (End Sites get `"<parent> End"`).
    pub name: String,
    /// Index of the parent node; `None` for a ROOT.
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Index of this node's first channel in a frame line.
    pub first_channel: usize,
    pub end_site: bool,
    /// 1-based line of the node's keyword, for messages.
    pub line: usize,
}

/// The HIERARCHY section: nodes in file (depth-first) order, so a parent
/// always comes before its children.
#[derive(Clone, Debug, PartialEq)]
pub struct Hierarchy {
    pub nodes: Vec<Node>,
    /// Sum of all channel counts = values per frame line.
    pub channel_count: usize,
}

impl Hierarchy {
    /// ROOT and JOINT nodes (no End Sites), in file order.
    pub fn joints(&self) -> impl Iterator<Item = (usize, &Node)> {
        self.nodes.iter().enumerate().filter(|(_, n)| !n.end_site)
    }

    pub fn joint_count(&self) -> usize {
        self.nodes.iter().filter(|n| !n.end_site).count()
    }

    /// Children of every node, in file order.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut c = vec![Vec::new(); self.nodes.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            if let Some(p) = n.parent {
                c[p].push(i);
            }
        }
        c
    }
}

/// The MOTION section.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub frame_count: usize,
    /// Seconds per frame, as declared.
    pub frame_time: f64,
    /// Values per frame (= `Hierarchy::channel_count`).
    pub stride: usize,
    /// `frame_count * stride` values, frame-major.
    pub values: Vec<f32>,
}

/// Frame lines by index: a whole [`Motion`], or only the few frames an
/// analysis reads of a file streamed past ([`SampledFrames`]).
pub trait Frames {
    /// Frames of the motion (all of them, not only those held).
    fn count(&self) -> usize;
    /// The values of frame `i` (one the source holds).
    fn frame(&self, i: usize) -> &[f32];
}

impl Frames for Motion {
    fn count(&self) -> usize {
        self.frame_count
    }
    fn frame(&self, i: usize) -> &[f32] {
        Motion::frame(self, i)
    }
}

/// `n` (at most `count`) evenly spaced frame indices of a motion of
/// `count` frames, first and last included: the frames every sampling of
/// a motion reads (analysis, world-position channel test), so that a file
/// read whole and one streamed read the same frames.
pub fn spaced(count: usize, n: usize) -> impl Iterator<Item = usize> {
    let n = n.min(count);
    (0..n).map(move |s| if n == 1 { 0 } else { s * (count - 1) / (n - 1) })
}

/// Some frames of a motion of `count` frames, by index (ascending).
#[derive(Clone, Debug, Default)]
pub struct SampledFrames {
    pub count: usize,
    pub stride: usize,
    /// The indices held, ascending.
    pub index: Vec<usize>,
    /// `index.len() * stride` values.
    pub values: Vec<f32>,
}

impl Frames for SampledFrames {
    fn count(&self) -> usize {
        self.count
    }
    /// # Panics
    /// When frame `i` is not held: a caller asked for a frame outside the
    /// sample it built the source for (a bug, not bad input).
    fn frame(&self, i: usize) -> &[f32] {
        let k = self
            .index
            .binary_search(&i)
            .unwrap_or_else(|_| panic!("frame {i} is not among the sampled frames"));
        &self.values[k * self.stride..(k + 1) * self.stride]
    }
}

impl Motion {
    pub fn frame(&self, i: usize) -> &[f32] {
        &self.values[i * self.stride..(i + 1) * self.stride]
    }

    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }
}

/// A parsed file.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub hierarchy: Hierarchy,
    pub motion: Motion,
}

/// What went wrong, without the location.
#[derive(Clone, Debug, PartialEq)]
pub enum ParseErrorKind {
    Empty,
    NotUtf8 { hint: &'static str },
    Expected { expected: String, found: String },
    UnexpectedEof { expected: String },
    BadNumber { token: String },
    NonFinite { token: String },
    UnknownChannel { name: String },
    DuplicateChannel { name: String },
    TooManyChannels { count: usize },
    ChannelCount { declared: usize, listed: usize },
    Unbalanced,
    TooDeep,
    NameTooLong { len: usize },
    TooManyNodes,
    DuplicateName { name: String, first_line: usize },
    ValueCount { expected: usize, found: usize },
    FrameCount { declared: usize, found: usize },
    BadFrameTime { value: f64 },
}

impl fmt::Display for ParseErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ParseErrorKind::*;
        match self {
            Empty => write!(
                f,
                "the file is empty; expected a BVH file starting with HIERARCHY"
            ),
            NotUtf8 { hint } => write!(f, "the text is not valid UTF-8{hint}"),
            Expected { expected, found } => write!(f, "expected {expected}, found {found}"),
            UnexpectedEof { expected } => {
                write!(
                    f,
                    "the file ends too early (truncated?): expected {expected}"
                )
            }
            BadNumber { token } => write!(f, "expected a number, found `{token}`"),
            NonFinite { token } => {
                write!(
                    f,
                    "`{token}` is not a finite number (NaN, inf or out of range)"
                )
            }
            UnknownChannel { name } => write!(
                f,
                "unknown channel `{name}`; expected Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation"
            ),
            DuplicateChannel { name } => write!(f, "channel `{name}` is listed twice"),
            TooManyChannels { count } => {
                write!(f, "a joint has {count} channels; at most 6 are allowed")
            }
            ChannelCount { declared, listed } => write!(
                f,
                "CHANNELS declares {declared} channels but lists {listed}"
            ),
            Unbalanced => write!(f, "unbalanced braces: `}}` without a matching `{{`"),
            TooDeep => write!(f, "the hierarchy is nested deeper than {MAX_DEPTH} levels"),
            NameTooLong { len } => {
                write!(
                    f,
                    "a joint name is {len} bytes long; at most {MAX_NAME_LEN} are allowed"
                )
            }
            TooManyNodes => write!(f, "the hierarchy has more than {MAX_NODES} nodes"),
            DuplicateName { name, first_line } => write!(
                f,
                "joint name `{name}` is already used on line {first_line}; expected unique joint names"
            ),
            ValueCount { expected, found } => write!(
                f,
                "a frame line has {found} values; the hierarchy's channels expect {expected}"
            ),
            FrameCount { declared, found } => write!(
                f,
                "`Frames:` declares {declared} frames but the file has {found} frame lines"
            ),
            BadFrameTime { value } => write!(
                f,
                "`Frame Time:` is {value:e}; expected a positive number of seconds per frame, at most 3600"
            ),
        }
    }
}

/// A parse error with its place: `file:line: message`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct ParseError {
    pub file: PathBuf,
    /// 1-based line; 0 when the error concerns the whole file.
    pub line: usize,
    pub kind: ParseErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.file.display(), self.line, self.kind)
        } else {
            write!(f, "{}: {}", self.file.display(), self.kind)
        }
    }
}

/// Reading a file: IO or parse.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{}: cannot read: {error}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        error: std::io::Error,
    },
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// A glTF or FBX file its reader refused; `detail` says why.
    #[error("{}: {detail}", file.display())]
    Format { file: PathBuf, detail: String },
    /// A glTF or FBX file with a skeleton but no animation.
    #[error("{}: no animation in the file (a skeleton alone is not a clip)", file.display())]
    NoAnimation { file: PathBuf },
    /// Every animation of the file was skipped.
    #[error("{}: no usable animation: {reasons}", file.display())]
    NoUsableAnimation { file: PathBuf, reasons: String },
    /// `FILE#ANIMATION` named an animation the file does not have.
    #[error("{}: no animation `{wanted}`; it has {available}", file.display())]
    NoSuchAnimation {
        file: PathBuf,
        wanted: String,
        available: String,
    },
}

/// Files larger than this are refused before they are read: parsing holds a
/// file's text and its values (4 bytes each) in memory at once, about 1.5
/// times the file (2 GiB is some 2.5 million frames of a 31-joint skeleton,
/// six hours at 120 fps).
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Reads a file's bytes for parsing: a clear error for folders, unreadable
/// files and files over [`MAX_FILE_BYTES`].
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    check_size(path, MAX_FILE_BYTES, "(2 GiB) ")?;
    std::fs::read(path).map_err(|error| ReadError::Io {
        file: path.to_path_buf(),
        error,
    })
}

/// A clear error for a folder, an unreadable file and a file over `max`
/// bytes (`max_words` names the size in words, e.g. `"(2 GiB) "`); else
/// the file's size.
fn check_size(path: &Path, max: u64, max_words: &str) -> Result<u64, ReadError> {
    let io = |error| ReadError::Io {
        file: path.to_path_buf(),
        error,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.is_dir() {
        return Err(io(std::io::Error::other(
            "it is a directory, not a BVH file",
        )));
    }
    if meta.len() > max {
        return Err(io(std::io::Error::other(format!(
            "the file is {} bytes; files over {max} bytes {max_words}are refused: split the take into shorter clips",
            meta.len(),
        ))));
    }
    Ok(meta.len())
}

/// The `.bvh` files of `tests/data` and `tests/data/bad`, sorted.
#[cfg(test)]
pub(crate) fn fixture_files() -> Vec<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut files: Vec<std::path::PathBuf> = ["", "bad"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root.join(d)).expect("fixture folder"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    files.sort();
    files
}

/// Reads and parses one BVH file.
pub fn read_file(path: &Path) -> Result<Bvh, ReadError> {
    let bytes = read_bytes(path)?;
    Ok(parse(&bytes, path)?)
}

/// Parses BVH bytes; `file` only names the source in errors.
pub fn parse(bytes: &[u8], file: &Path) -> Result<Bvh, ParseError> {
    Parser::new(bytes, file).run()
}

/// One line of the header, with its 1-based number.
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    /// The next line without its terminator (`\n`, `\r\n` or a lone `\r`).
    fn next_line(&mut self) -> Option<(usize, &'a [u8])> {
        if self.pos >= self.bytes.len() {
            return None;
        }
        let rest = &self.bytes[self.pos..];
        let end = rest
            .iter()
            .position(|&b| b == b'\n' || b == b'\r')
            .unwrap_or(rest.len());
        let line = &rest[..end];
        let mut adv = end;
        if end < rest.len() {
            adv += 1;
            if rest[end] == b'\r' && rest.get(end + 1) == Some(&b'\n') {
                adv += 1;
            }
        }
        self.pos += adv;
        self.line += 1;
        Some((self.line, line))
    }
}

struct Parser<'a> {
    lines: Lines<'a>,
    file: &'a Path,
}

fn is_space(b: u8) -> bool {
    b == b' ' || b == b'\t' || b == b'\r' || b == b'\n' || b == 0x0b || b == 0x0c
}

fn describe(tok: &str) -> String {
    let mut s: String = tok.chars().take(40).collect();
    if s.len() < tok.len() {
        s.push('…');
    }
    format!("`{s}`")
}

impl<'a> Parser<'a> {
    fn new(bytes: &'a [u8], file: &'a Path) -> Self {
        let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        Parser {
            lines: Lines {
                bytes,
                pos: 0,
                line: 0,
            },
            file,
        }
    }

    fn err(&self, line: usize, kind: ParseErrorKind) -> ParseError {
        ParseError {
            file: self.file.to_path_buf(),
            line,
            kind,
        }
    }

    /// The next non-blank header line as trimmed UTF-8 text.
    fn next_text(&mut self, expected: &str) -> Result<(usize, &'a str), ParseError> {
        loop {
            let Some((no, raw)) = self.lines.next_line() else {
                return Err(self.err(
                    self.lines.line,
                    ParseErrorKind::UnexpectedEof {
                        expected: expected.to_string(),
                    },
                ));
            };
            let text = std::str::from_utf8(raw).map_err(|_| {
                let hint = " (Latin-1 or another 8-bit encoding? save it as UTF-8)";
                self.err(no, ParseErrorKind::NotUtf8 { hint })
            })?;
            if raw.contains(&0) {
                let hint = " (it holds NUL bytes: binary data, not a BVH text file)";
                return Err(self.err(no, ParseErrorKind::NotUtf8 { hint }));
            }
            let t = text.trim_matches(|c: char| c.is_ascii_whitespace());
            if !t.is_empty() {
                return Ok((no, t));
            }
        }
    }

    fn run(mut self) -> Result<Bvh, ParseError> {
        let (hierarchy, head) = self.header()?;
        let motion = self.frames(&head)?;
        Ok(Bvh { hierarchy, motion })
    }

    /// Everything before the frame lines: the hierarchy and the MOTION
    /// header.
    fn header(&mut self) -> Result<(Hierarchy, MotionHeader), ParseError> {
        let bytes = self.lines.bytes;
        if bytes.iter().all(|&b| is_space(b)) {
            return Err(self.err(0, ParseErrorKind::Empty));
        }
        // UTF-16 (with or without a byte-order mark) and binary files: NUL
        // bytes are valid UTF-8, so look for them explicitly.
        let head = &bytes[..bytes.len().min(4096)];
        if head.starts_with(&[0xFF, 0xFE]) || head.starts_with(&[0xFE, 0xFF]) || head.contains(&0) {
            let at = head.iter().position(|&b| b == 0).unwrap_or(0);
            let line = 1 + head[..at].iter().filter(|&&b| b == b'\n').count();
            let hint = if head.starts_with(&[0xFF, 0xFE])
                || head.starts_with(&[0xFE, 0xFF])
                || head.get(1) == Some(&0)
            {
                " (it looks like UTF-16: save it as UTF-8 text)"
            } else {
                " (it holds NUL bytes: binary data, not a BVH text file)"
            };
            return Err(self.err(line, ParseErrorKind::NotUtf8 { hint }));
        }
        let (no, first) = self.next_text("HIERARCHY")?;
        if !first.eq_ignore_ascii_case("HIERARCHY") {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "`HIERARCHY` as the first line".into(),
                    found: describe(first),
                },
            ));
        }
        let hierarchy = self.hierarchy()?;
        let head = self.motion_header(&hierarchy)?;
        Ok((hierarchy, head))
    }

    fn hierarchy(&mut self) -> Result<Hierarchy, ParseError> {
        let mut h = Building::default();
        loop {
            let expected = if h.pending.is_some() {
                "`{`"
            } else if h.stack.is_empty() {
                "ROOT or MOTION"
            } else {
                "JOINT, End Site, OFFSET, CHANNELS or `}`"
            };
            let (no, text) = self.next_text(expected)?;
            let (kw, rest) = match text.find(|c: char| c.is_ascii_whitespace()) {
                Some(i) => (&text[..i], text[i..].trim_start()),
                None => (text, ""),
            };
            if let Some(p) = h.pending {
                self.open_pending(&mut h, p, no, kw, text, rest)?;
                continue;
            }
            let lower = kw.to_ascii_lowercase();
            match lower.as_str() {
                "root" | "joint" | "end" => self.node(&mut h, no, kw, &lower, text, rest)?,
                "{" => {
                    return Err(self.err(
                        no,
                        ParseErrorKind::Expected {
                            expected: "ROOT, JOINT or End Site before `{`".into(),
                            found: "`{`".into(),
                        },
                    ));
                }
                "}" => self.close(&mut h, no, text, rest)?,
                "offset" => self.offset(&mut h, no, text, rest)?,
                "channels" => self.channels(&mut h, no, text, rest)?,
                "motion" => return self.finish(&mut h, no),
                _ => {
                    return Err(self.err(
                        no,
                        ParseErrorKind::Expected {
                            expected: expected.into(),
                            found: describe(text),
                        },
                    ));
                }
            }
        }
    }

    /// The `{` of node `p` (named on the line before).
    fn open_pending(
        &self,
        h: &mut Building,
        p: usize,
        no: usize,
        kw: &str,
        text: &str,
        rest: &str,
    ) -> Result<(), ParseError> {
        if kw != "{" {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("`{{` to open `{}`", h.nodes[p].name),
                    found: describe(text),
                },
            ));
        }
        h.pending = None;
        h.stack.push(p);
        if h.stack.len() > MAX_DEPTH {
            return Err(self.err(no, ParseErrorKind::TooDeep));
        }
        if !rest.is_empty() {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "nothing after `{`".into(),
                    found: describe(rest),
                },
            ));
        }
        Ok(())
    }

    /// `ROOT name`, `JOINT name` or `End Site`, with or without its `{`.
    fn node(
        &self,
        h: &mut Building,
        no: usize,
        kw: &str,
        lower: &str,
        text: &str,
        rest: &str,
    ) -> Result<(), ParseError> {
        let is_root = lower == "root";
        let end_site = lower == "end";
        if is_root != h.stack.is_empty() {
            let expected = if is_root {
                "JOINT or End Site inside a joint (ROOT opens a new hierarchy only at the top level)"
            } else {
                "ROOT or MOTION at the top level"
            };
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: expected.into(),
                    found: describe(text),
                },
            ));
        }
        let (mut name, opens) = match rest.strip_suffix('{') {
            Some(n) => (n.trim_end().to_string(), true),
            None => (rest.to_string(), false),
        };
        if end_site {
            name = self.end_site_name(h, no, text, &name)?;
        } else {
            self.check_joint_name(h, no, kw, text, &name)?;
            h.names.insert(name.clone(), no);
        }
        if h.nodes.len() >= MAX_NODES {
            return Err(self.err(no, ParseErrorKind::TooManyNodes));
        }
        h.nodes.push(Node {
            name,
            parent: h.stack.last().copied(),
            offset: [0.0; 3],
            channels: Vec::new(),
            first_channel: h.channel_count,
            end_site,
            line: no,
        });
        let idx = h.nodes.len() - 1;
        if opens {
            h.stack.push(idx);
            if h.stack.len() > MAX_DEPTH {
                return Err(self.err(no, ParseErrorKind::TooDeep));
            }
        } else {
            h.pending = Some(idx);
        }
        Ok(())
    }

    /// The name of an `End Site` line: its joint's, with ` End`.
    fn end_site_name(
        &self,
        h: &Building,
        no: usize,
        text: &str,
        name: &str,
    ) -> Result<String, ParseError> {
        let site = name.split_ascii_whitespace().next().unwrap_or("");
        if !site.eq_ignore_ascii_case("site") {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "`End Site`".into(),
                    found: describe(text),
                },
            ));
        }
        let parent = *h.stack.last().expect("inside a block");
        if h.nodes[parent].end_site {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "`}` (an End Site has no children)".into(),
                    found: describe(text),
                },
            ));
        }
        Ok(format!("{} End", h.nodes[parent].name))
    }

    /// A joint's name: present, short, without braces, new, and not
    /// inside an End Site.
    fn check_joint_name(
        &self,
        h: &Building,
        no: usize,
        kw: &str,
        text: &str,
        name: &str,
    ) -> Result<(), ParseError> {
        if name.is_empty() {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("a name after {kw}"),
                    found: "nothing".into(),
                },
            ));
        }
        if name.len() > MAX_NAME_LEN {
            return Err(self.err(no, ParseErrorKind::NameTooLong { len: name.len() }));
        }
        if name.contains(['{', '}']) {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("a name after {kw} (without braces), then `{{`"),
                    found: describe(name),
                },
            ));
        }
        if let Some(&parent) = h.stack.last()
            && h.nodes[parent].end_site
        {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "`}` (an End Site has no children)".into(),
                    found: describe(text),
                },
            ));
        }
        if let Some(&first_line) = h.names.get(name) {
            return Err(self.err(
                no,
                ParseErrorKind::DuplicateName {
                    name: name.to_string(),
                    first_line,
                },
            ));
        }
        Ok(())
    }

    /// `}` (or several on one line).
    fn close(&self, h: &mut Building, no: usize, text: &str, rest: &str) -> Result<(), ParseError> {
        if h.stack.pop().is_none() {
            return Err(self.err(no, ParseErrorKind::Unbalanced));
        }
        if !rest.is_empty() {
            // `} }` on one line: handle each brace.
            for tok in rest.split_ascii_whitespace() {
                if tok != "}" {
                    return Err(self.err(
                        no,
                        ParseErrorKind::Expected {
                            expected: "a line holding only `}`".into(),
                            found: describe(text),
                        },
                    ));
                }
                if h.stack.pop().is_none() {
                    return Err(self.err(no, ParseErrorKind::Unbalanced));
                }
            }
        }
        Ok(())
    }

    /// `OFFSET x y z`.
    fn offset(
        &self,
        h: &mut Building,
        no: usize,
        text: &str,
        rest: &str,
    ) -> Result<(), ParseError> {
        let Some(&cur) = h.stack.last() else {
            return Err(self.unexpected_top(no, text));
        };
        let mut vals = [0.0f64; 3];
        let mut n = 0;
        for tok in rest.split_ascii_whitespace() {
            if n == 3 {
                return Err(self.err(
                    no,
                    ParseErrorKind::Expected {
                        expected: "3 numbers after OFFSET".into(),
                        found: format!("more ({})", describe(tok)),
                    },
                ));
            }
            vals[n] = self.number(no, tok)?;
            n += 1;
        }
        if n < 3 {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "3 numbers after OFFSET".into(),
                    found: format!("{n}"),
                },
            ));
        }
        h.nodes[cur].offset = vals;
        Ok(())
    }

    /// `CHANNELS n name...`.
    fn channels(
        &self,
        h: &mut Building,
        no: usize,
        text: &str,
        rest: &str,
    ) -> Result<(), ParseError> {
        let Some(&cur) = h.stack.last() else {
            return Err(self.unexpected_top(no, text));
        };
        if h.nodes[cur].end_site {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "OFFSET or `}` in an End Site (it has no channels)".into(),
                    found: describe(text),
                },
            ));
        }
        if !h.nodes[cur].channels.is_empty() {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "one CHANNELS line per joint".into(),
                    found: "a second CHANNELS line".into(),
                },
            ));
        }
        let mut toks = rest.split_ascii_whitespace();
        let count_tok = toks.next().ok_or_else(|| {
            self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "a channel count after CHANNELS".into(),
                    found: "nothing".into(),
                },
            )
        })?;
        let declared: usize = count_tok.parse().map_err(|_| {
            self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "a channel count (0 to 6) after CHANNELS".into(),
                    found: describe(count_tok),
                },
            )
        })?;
        if declared > 6 {
            return Err(self.err(no, ParseErrorKind::TooManyChannels { count: declared }));
        }
        let mut chans = Vec::with_capacity(declared);
        for tok in toks {
            let c = Channel::parse(tok).ok_or_else(|| {
                self.err(
                    no,
                    ParseErrorKind::UnknownChannel {
                        name: describe(tok).trim_matches('`').to_string(),
                    },
                )
            })?;
            if chans.contains(&c) {
                return Err(self.err(
                    no,
                    ParseErrorKind::DuplicateChannel {
                        name: c.name().into(),
                    },
                ));
            }
            chans.push(c);
        }
        if chans.len() != declared {
            return Err(self.err(
                no,
                ParseErrorKind::ChannelCount {
                    declared,
                    listed: chans.len(),
                },
            ));
        }
        h.nodes[cur].first_channel = h.channel_count;
        h.channel_count += chans.len();
        h.nodes[cur].channels = chans;
        Ok(())
    }

    /// `MOTION`: the hierarchy is complete.
    fn finish(&self, h: &mut Building, no: usize) -> Result<Hierarchy, ParseError> {
        if let Some(&open) = h.stack.last() {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!(
                        "`}}` to close `{}` (opened on line {}) before MOTION",
                        h.nodes[open].name, h.nodes[open].line
                    ),
                    found: "MOTION".into(),
                },
            ));
        }
        if h.nodes.is_empty() {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "a ROOT joint before MOTION".into(),
                    found: "MOTION".into(),
                },
            ));
        }
        Ok(Hierarchy {
            nodes: std::mem::take(&mut h.nodes),
            channel_count: h.channel_count,
        })
    }

    fn unexpected_top(&self, no: usize, text: &str) -> ParseError {
        self.err(
            no,
            ParseErrorKind::Expected {
                expected: "ROOT or MOTION at the top level".into(),
                found: describe(text),
            },
        )
    }

    fn number(&self, line: usize, tok: &str) -> Result<f64, ParseError> {
        match parse_f64(tok.as_bytes()) {
            Some(v) if v.is_finite() => Ok(v),
            Some(_) => Err(self.err(
                line,
                ParseErrorKind::NonFinite {
                    token: tok.to_string(),
                },
            )),
            None => {
                let lower = tok.to_ascii_lowercase();
                if lower.contains("nan") || lower.contains("inf") {
                    Err(self.err(
                        line,
                        ParseErrorKind::NonFinite {
                            token: describe(tok).trim_matches('`').to_string(),
                        },
                    ))
                } else {
                    Err(self.err(
                        line,
                        ParseErrorKind::BadNumber {
                            token: describe(tok).trim_matches('`').to_string(),
                        },
                    ))
                }
            }
        }
    }

    /// `Frames: N` then `Frame Time: T`, each `Key:` followed by spaces or
    /// tabs (or nothing) and the number.
    fn header_value<'t>(&self, no: usize, text: &'t str, key: &str) -> Result<&'t str, ParseError> {
        let lower = text.to_ascii_lowercase();
        let norm: String = lower.split_ascii_whitespace().collect::<Vec<_>>().join(" ");
        let key_l = key.to_ascii_lowercase();
        if !norm.starts_with(&key_l) {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("`{key} <number>`"),
                    found: describe(text),
                },
            ));
        }
        // The value is the last whitespace-separated token after the colon.
        let after = &text[text.find(':').map(|i| i + 1).unwrap_or(text.len())..];
        let mut toks = after.split_ascii_whitespace();
        match (toks.next(), toks.next()) {
            (Some(v), None) => Ok(v),
            (None, _) => Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("a number after `{key}`"),
                    found: "nothing".into(),
                },
            )),
            (Some(_), Some(extra)) => Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: format!("one number after `{key}`"),
                    found: describe(extra),
                },
            )),
        }
    }

    fn motion_header(&mut self, h: &Hierarchy) -> Result<MotionHeader, ParseError> {
        let (frames_line, text) = self.next_text("`Frames: N`")?;
        let no = frames_line;
        let tok = self.header_value(no, text, "Frames:")?;
        let declared: usize = match tok.parse::<i64>() {
            Ok(n) if n >= 0 => n as usize,
            _ => {
                return Err(self.err(
                    no,
                    ParseErrorKind::Expected {
                        expected: "a frame count (a whole number >= 0) after `Frames:`".into(),
                        found: describe(tok),
                    },
                ));
            }
        };
        let (no, text) = self.next_text("`Frame Time: T`")?;
        let tok = self.header_value(no, text, "Frame Time:")?;
        let frame_time = self.number(no, tok)?;
        if frame_time <= 0.0 || frame_time > 3600.0 {
            return Err(self.err(no, ParseErrorKind::BadFrameTime { value: frame_time }));
        }
        let stride = h.channel_count;
        if stride == 0 {
            return Err(self.err(
                no,
                ParseErrorKind::Expected {
                    expected: "at least one joint with CHANNELS in the hierarchy".into(),
                    found: "no channels at all".into(),
                },
            ));
        }
        Ok(MotionHeader {
            frames_line,
            declared,
            frame_time,
            stride,
        })
    }

    /// The frame lines, after [`Parser::header`].
    fn frames(&mut self, head: &MotionHeader) -> Result<Motion, ParseError> {
        let stride = head.stride;
        // Never trust `Frames:` for the allocation size: a lying header must
        // not allocate memory the data does not back.
        let remaining = self.lines.bytes.len() - self.lines.pos;
        let cap = head
            .declared
            .saturating_mul(stride)
            .min(remaining / 2 + stride);
        let mut values: Vec<f32> = Vec::with_capacity(cap);
        let found = scan_frames(
            &self.lines.bytes[self.lines.pos..],
            self.lines.line,
            stride,
            &mut values,
        )
        .map_err(|(line, kind)| self.err(line, kind))?;
        head.check_count(found)
            .map_err(|kind| self.err(head.frames_line, kind))?;
        Ok(Motion {
            frame_count: found,
            frame_time: head.frame_time,
            stride,
            values,
        })
    }
}

/// A hierarchy being read.
#[derive(Default)]
struct Building {
    nodes: Vec<Node>,
    /// Joint names and the line each was declared on.
    names: std::collections::HashMap<String, usize>,
    /// Open blocks: index of the node each `{` belongs to.
    stack: Vec<usize>,
    /// A node whose `{` has not been seen yet.
    pending: Option<usize>,
    channel_count: usize,
}

/// The MOTION header: `Frames:` (and its line) and `Frame Time:`.
#[derive(Clone, Debug)]
struct MotionHeader {
    frames_line: usize,
    declared: usize,
    frame_time: f64,
    /// Values per frame line.
    stride: usize,
}

impl MotionHeader {
    fn check_count(&self, found: usize) -> Result<(), ParseErrorKind> {
        if found == self.declared {
            Ok(())
        } else {
            Err(ParseErrorKind::FrameCount {
                declared: self.declared,
                found,
            })
        }
    }
}

/// Scans the frame lines. `line_before` is the number of the last header
/// line. Returns the number of frame lines.
///
/// This is the hot loop (the frame data is > 99% of a file), so it works on
/// bytes: no UTF-8 check (a non-number byte is an error anyway), no
/// allocation per line. Each line is first tried the fast way
/// ([`scan_line_fast`]); a line it declines is read again by
/// [`scan_line`], which judges every token and words every error, so the
/// values and errors are [`scan_line`]'s alone.
fn scan_frames(
    bytes: &[u8],
    line_before: usize,
    stride: usize,
    values: &mut Vec<f32>,
) -> Result<usize, (usize, ParseErrorKind)> {
    scan_frames_with(bytes, line_before, stride, values, true)
}

/// [`scan_frames`], with the fast path off when `fast` is false (the
/// oracle its tests compare it with).
fn scan_frames_with(
    bytes: &[u8],
    line_before: usize,
    stride: usize,
    values: &mut Vec<f32>,
    fast: bool,
) -> Result<usize, (usize, ParseErrorKind)> {
    let mut line = line_before;
    let mut frames = 0usize;
    let mut i = 0usize;
    let n = bytes.len();
    let mut tokens = Tokens::default();
    while i < n {
        line += 1;
        let end = memchr::memchr2(b'\n', b'\r', &bytes[i..]).map_or(n, |p| i + p);
        let text = &bytes[i..end];
        let mark = values.len();
        let count = match fast
            .then(|| scan_line_fast(text, stride, values, &mut tokens))
            .flatten()
        {
            Some(count) => count,
            None => {
                values.truncate(mark);
                scan_line(text, stride, values).map_err(|kind| (line, kind))?
            }
        };
        // Consume the terminator ("\r\n" is one).
        i = end;
        if i < n {
            if bytes[i] == b'\r' && i + 1 < n && bytes[i + 1] == b'\n' {
                i += 2;
            } else {
                i += 1;
            }
        }
        if count == 0 {
            // Blank lines are not frames.
            continue;
        }
        if count != stride {
            return Err((
                line,
                ParseErrorKind::ValueCount {
                    expected: stride,
                    found: count,
                },
            ));
        }
        frames += 1;
    }
    Ok(frames)
}

/// One frame line (`text`, without its terminator) read a token at a time:
/// each token parsed by [`parse_f64`], every error worded. Returns the
/// number of values pushed; a line of more than `stride` values is an
/// error here, one of fewer is left to the caller.
fn scan_line(text: &[u8], stride: usize, values: &mut Vec<f32>) -> Result<usize, ParseErrorKind> {
    let mut count = 0usize;
    let mut i = 0usize;
    let n = text.len();
    loop {
        // Skip spaces and tabs.
        while i < n && (text[i] == b' ' || text[i] == b'\t') {
            i += 1;
        }
        if i >= n {
            return Ok(count);
        }
        let start = i;
        while i < n && !is_space(text[i]) {
            i += 1;
        }
        let tok = &text[start..i];
        let v = match parse_f64(tok) {
            Some(v) => v as f32,
            None => {
                let t = String::from_utf8_lossy(tok).into_owned();
                let lower = t.to_ascii_lowercase();
                return Err(if lower.contains("nan") || lower.contains("inf") {
                    ParseErrorKind::NonFinite { token: t }
                } else {
                    ParseErrorKind::BadNumber {
                        token: describe(&t).trim_matches('`').to_string(),
                    }
                });
            }
        };
        if !v.is_finite() {
            return Err(ParseErrorKind::NonFinite {
                token: String::from_utf8_lossy(tok).into_owned(),
            });
        }
        if count == stride {
            // Count the rest of the line for the message.
            let mut found = count + 1;
            while i < n {
                if !is_space(text[i]) && is_space(text[i - 1]) {
                    found += 1;
                }
                i += 1;
            }
            return Err(ParseErrorKind::ValueCount {
                expected: stride,
                found,
            });
        }
        values.push(v);
        count += 1;
    }
}

/// Where a line's tokens start and end, reused from line to line.
#[derive(Default)]
struct Tokens {
    starts: Vec<u32>,
    ends: Vec<u32>,
}

/// One frame line the fast way, or `None` where [`scan_line`] must judge
/// it: a token neither [`number::parse_prefix`] nor `parse_f64` reads
/// whole (a stray byte, a vertical tab, a value that is not finite as
/// `f32`...), or a count that is neither 0 nor `stride` (an error, worded
/// there). When `Some`, the values pushed are [`scan_line`]'s: the same
/// tokens (runs of bytes other than space and tab) and, for each,
/// `parse_f64`'s value.
///
/// The tokens are found first, for the whole line, from a mask of its
/// blanks; then each is parsed from its own start. So one number's parse
/// does not wait for the last one to find where it ended, and the core's
/// out-of-order window holds several numbers at once.
fn scan_line_fast(
    text: &[u8],
    stride: usize,
    values: &mut Vec<f32>,
    tokens: &mut Tokens,
) -> Option<usize> {
    if text.len() > u32::MAX as usize {
        return None;
    }
    tokens.starts.clear();
    tokens.ends.clear();
    // Whether the byte before the current block is a token's.
    let mut inside = 0u64;
    for (b, block) in text.chunks(64).enumerate() {
        let word = !blanks64(block);
        let before = (word << 1) | inside;
        let (mut starts, mut ends) = (word & !before, !word & before);
        let base = (b * 64) as u32;
        while starts != 0 {
            tokens.starts.push(base + starts.trailing_zeros());
            starts &= starts - 1;
        }
        while ends != 0 {
            tokens.ends.push(base + ends.trailing_zeros());
            ends &= ends - 1;
        }
        inside = word >> 63;
        // More tokens than a frame holds: an error, worded by the careful
        // scan after `stride + 1` tokens, and a line of any length (a file
        // without line ends) must not fill these lists first.
        if tokens.starts.len() > stride {
            return None;
        }
    }
    if inside != 0 {
        tokens.ends.push(text.len() as u32);
    }
    let count = tokens.starts.len();
    if count != stride && count != 0 {
        return None;
    }
    for (&s, &e) in tokens.starts.iter().zip(&tokens.ends) {
        let v = match number::parse_prefix(&text[s as usize..]) {
            Some((v, len)) if len == (e - s) as usize => v as f32,
            // Off the fast path (more than 22 digits after the point, an
            // exponent): the token alone through `parse_f64`, as the
            // token-by-token scan reads it, so the rest of the line stays
            // on this path. A token it refuses, or one holding another
            // separator, goes back to that scan, which words the error.
            _ => match number::parse_f64(&text[s as usize..e as usize]) {
                Some(v) if (v as f32).is_finite() => v as f32,
                _ => return None,
            },
        };
        values.push(v);
    }
    Some(count)
}

/// Bit j set when byte j of `block` (at most 64 bytes) is a space or a tab,
/// and for every j past its end.
fn blanks64(block: &[u8]) -> u64 {
    let mut padded = [b' '; 64];
    let block = if block.len() == 64 {
        block
    } else {
        padded[..block.len()].copy_from_slice(block);
        &padded[..]
    };
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let mut mask = 0u64;
        for k in 0..4 {
            // SAFETY: SSE2 is part of x86_64; the 16 bytes read are
            // block[16k..16k + 16], within its 64.
            let m = unsafe {
                let v = _mm_loadu_si128(block.as_ptr().add(16 * k) as *const __m128i);
                let blank = _mm_or_si128(
                    _mm_cmpeq_epi8(v, _mm_set1_epi8(b' ' as i8)),
                    _mm_cmpeq_epi8(v, _mm_set1_epi8(b'\t' as i8)),
                );
                _mm_movemask_epi8(blank) as u32 as u64
            };
            mask |= m << (16 * k);
        }
        mask
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        block
            .iter()
            .enumerate()
            .filter(|(_, &c)| c == b' ' || c == b'\t')
            .fold(0u64, |m, (j, _)| m | 1 << j)
    }
}

pub mod stream;

#[cfg(test)]
mod tests;
