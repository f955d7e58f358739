//! CMU's native format: an ASF skeleton and AMC motion, read into the same
//! [`Bvh`] the rest of posedb uses.
//!
//! The ASF gives each bone a direction and length in the global rest frame
//! and a local frame `C` (its `axis` angles, applied in the order named:
//! `XYZ` means X first, `C = Rz Ry Rx`). An AMC frame gives each bone's
//! rotation `M` from its `dof` values, applied in the order listed (`rx ry
//! rz`: `M = Rz Ry Rx`), and the root's translation and rotation in the
//! order of its `order` line. A bone's global frame is `G = G_parent
//! C_parent^-1 C M`; its end is its start plus `G C^-1 (direction *
//! length)`.
//!
//! As a BVH: one joint per bone at the bone's start (its parent's end), each
//! child's OFFSET the parent bone's `direction * length`, an End Site at the
//! end of every leaf bone, and the joint rotation `C M C^-1` (identity at
//! rest), so forward kinematics gives the ASF positions exactly. AMC files
//! carry no frame rate: [`AMC_FRAME_TIME`] (CMU's 120 Hz) is used.

use crate::format::bvh::{Bvh, Channel, Node, ParseError, ParseErrorKind, ReadError};
use crate::kinematics::locals::{self, Local, Locals, euler_rotation_f64};
use glam::{DQuat, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Seconds per AMC frame (CMU captures are 120 Hz; AMC does not say).
pub const AMC_FRAME_TIME: f64 = 1.0 / 120.0;

/// One ASF bone.
#[derive(Clone, Debug, PartialEq)]
struct Bone {
    name: String,
    /// Global rest direction times length.
    vector: DVec3,
    /// The local frame `C`.
    frame: DQuat,
    /// Rotation dofs in AMC value order (0 = x, 1 = y, 2 = z).
    dofs: Vec<usize>,
    line: usize,
}

/// A parsed ASF skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct Asf {
    bones: Vec<Bone>,
    /// Parent of each bone (`None`: the root).
    parent: Vec<Option<usize>>,
    /// The root's AMC values: (is rotation, axis) in order.
    root_order: Vec<(bool, usize)>,
    root_frame: DQuat,
    root_position: DVec3,
    degrees: bool,
}

fn err(
    file: &Path,
    line: usize,
    expected: impl Into<String>,
    found: impl Into<String>,
) -> ParseError {
    ParseError {
        file: file.to_path_buf(),
        line,
        kind: ParseErrorKind::Expected {
            expected: expected.into(),
            found: found.into(),
        },
    }
}

/// Numbers beyond this are refused: positions and angles become `f32`
/// channel values, and their squares must stay finite.
const MAX_NUMBER: f64 = 1e15;

fn number(file: &Path, line: usize, tok: &str) -> Result<f64, ParseError> {
    match tok.parse::<f64>() {
        Ok(v) if v.is_finite() && v.abs() <= MAX_NUMBER => Ok(v),
        _ => Err(err(
            file,
            line,
            "a finite number below 1e15",
            format!("`{tok}`"),
        )),
    }
}

fn axis_of(c: char) -> Option<usize> {
    match c.to_ascii_lowercase() {
        'x' => Some(0),
        'y' => Some(1),
        'z' => Some(2),
        _ => None,
    }
}

/// Rotations about `axes` by `angles` (radians), the first applied first
/// (ASF's order: `XYZ` is `Rz Ry Rx`, the BVH product of the reversed list).
fn compose(axes: &[usize], angles: &[f64]) -> DQuat {
    euler_rotation_f64(axes.iter().copied().zip(angles.iter().copied()).rev())
}

fn text(file: &Path, bytes: &[u8]) -> Result<String, ParseError> {
    String::from_utf8(bytes.to_vec()).map_err(|_| ParseError {
        file: file.to_path_buf(),
        line: 0,
        kind: ParseErrorKind::NotUtf8 {
            hint: " (Latin-1 or another 8-bit encoding? save it as UTF-8)",
        },
    })
}

/// Parses ASF text.
pub fn parse_asf(bytes: &[u8], file: &Path) -> Result<Asf, ParseError> {
    let text = text(file, bytes)?;
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .collect();
    let mut degrees = true;
    let mut root_order = Vec::new();
    let mut root_axis = vec![0usize, 1, 2];
    let mut root_position = DVec3::ZERO;
    let mut bones: Vec<Bone> = Vec::new();
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::new();
    let mut hierarchy: Vec<(usize, Vec<String>)> = Vec::new();
    let mut section = String::new();
    let mut i = 0;
    let mut orientation = [0.0f64; 3];
    while i < lines.len() {
        let (no, l) = lines[i];
        i += 1;
        if let Some(s) = l.strip_prefix(':') {
            let mut t = s.split_whitespace();
            section = t.next().unwrap_or("").to_ascii_lowercase();
            continue;
        }
        let toks: Vec<&str> = l.split_whitespace().collect();
        let key = toks[0].to_ascii_lowercase();
        match section.as_str() {
            "units" if key == "angle" => {
                degrees = !toks.get(1).is_some_and(|u| u.eq_ignore_ascii_case("rad"));
            }
            "root" => match key.as_str() {
                "order" => root_order = root_channel_order(file, no, &toks)?,
                "axis" => root_axis = root_axis_order(file, no, &toks)?,
                "position" | "orientation" => {
                    if toks.len() < 4 {
                        return Err(err(file, no, format!("3 numbers after {key}"), l));
                    }
                    let v = [
                        number(file, no, toks[1])?,
                        number(file, no, toks[2])?,
                        number(file, no, toks[3])?,
                    ];
                    if key == "position" {
                        root_position = DVec3::from(v);
                    } else {
                        orientation = v;
                    }
                }
                _ => {}
            },
            "bonedata" if key == "begin" => {
                let bone = bone(file, &lines, &mut i, no, degrees)?;
                if bones.len() >= crate::format::bvh::MAX_NODES / 2 {
                    return Err(err(file, no, "at most 50000 bones", "more"));
                }
                if !seen.insert(bone.name.clone()) || bone.name.eq_ignore_ascii_case("root") {
                    return Err(err(
                        file,
                        no,
                        "unique bone names (and none called root)",
                        format!("a second `{}`", bone.name),
                    ));
                }
                bones.push(bone);
            }
            "hierarchy" => {
                if key == "begin" || key == "end" {
                    continue;
                }
                hierarchy.push((no, toks.iter().map(|s| s.to_string()).collect()));
            }
            _ => {}
        }
    }
    if bones.is_empty() {
        return Err(err(file, 0, "a :bonedata section with bones", "none"));
    }
    let parent = parents(file, &bones, &hierarchy)?;
    if root_order.is_empty() {
        // TX TY TZ RX RY RZ.
        root_order = (0..6).map(|c| (c >= 3, c % 3)).collect();
    }
    let ang: Vec<f64> = root_axis
        .iter()
        .map(|&a| orientation[a])
        .map(|v| if degrees { v.to_radians() } else { v })
        .collect();
    let root_frame = compose(&root_axis, &ang);
    Ok(Asf {
        bones,
        parent,
        root_order,
        root_frame,
        root_position,
        degrees,
    })
}

/// The root's `order` line: (rotation?, axis) per channel.
fn root_channel_order(
    file: &Path,
    no: usize,
    toks: &[&str],
) -> Result<Vec<(bool, usize)>, ParseError> {
    toks[1..]
        .iter()
        .map(|t| {
            let lt = t.to_ascii_lowercase();
            let rot = lt.starts_with('r');
            let axis = lt.chars().nth(1).and_then(axis_of);
            match (lt.len(), axis) {
                (2, Some(a)) if rot || lt.starts_with('t') => Ok((rot, a)),
                _ => Err(err(
                    file,
                    no,
                    "TX TY TZ RX RY RZ in some order",
                    format!("`{t}`"),
                )),
            }
        })
        .collect::<Result<_, _>>()
}

/// The root's `axis` line: a rotation order such as XYZ.
fn root_axis_order(file: &Path, no: usize, toks: &[&str]) -> Result<Vec<usize>, ParseError> {
    let s = toks.get(1).copied().unwrap_or("");
    let order: Option<Vec<usize>> = s.chars().map(axis_of).collect();
    match order {
        Some(o) if o.len() == 3 => Ok(o),
        _ => Err(err(
            file,
            no,
            "a rotation order such as XYZ",
            format!("`{s}`"),
        )),
    }
}

/// One `begin` ... `end` block of :bonedata (`i` past its `begin` line,
/// `no`), with the BVH reader's name limits.
fn bone(
    file: &Path,
    lines: &[(usize, &str)],
    i: &mut usize,
    no: usize,
    degrees: bool,
) -> Result<Bone, ParseError> {
    let mut name = None;
    let mut dir = None;
    let mut length = None;
    let mut frame = DQuat::IDENTITY;
    let mut dofs = Vec::new();
    loop {
        let Some(&(bno, bl)) = lines.get(*i) else {
            return Err(ParseError {
                file: file.to_path_buf(),
                line: no,
                kind: ParseErrorKind::UnexpectedEof {
                    expected: "`end` closing the bone".into(),
                },
            });
        };
        *i += 1;
        let bt: Vec<&str> = bl.split_whitespace().collect();
        match bt[0].to_ascii_lowercase().as_str() {
            "end" => break,
            "name" => name = bt.get(1).map(|s| s.to_string()),
            "direction" if bt.len() >= 4 => {
                dir = Some(DVec3::new(
                    number(file, bno, bt[1])?,
                    number(file, bno, bt[2])?,
                    number(file, bno, bt[3])?,
                ))
            }
            "length" if bt.len() >= 2 => length = Some(number(file, bno, bt[1])?),
            "axis" if bt.len() >= 5 => {
                let order: Option<Vec<usize>> = bt[4].chars().map(axis_of).collect();
                let Some(order) = order.filter(|o| o.len() == 3) else {
                    return Err(err(file, bno, "axis A B C ORDER (ORDER such as XYZ)", bl));
                };
                let ang = [
                    number(file, bno, bt[1])?,
                    number(file, bno, bt[2])?,
                    number(file, bno, bt[3])?,
                ];
                let ang: Vec<f64> = order
                    .iter()
                    .map(|&a| if degrees { ang[a].to_radians() } else { ang[a] })
                    .collect();
                frame = compose(&order, &ang);
            }
            "dof" => {
                for d in &bt[1..] {
                    let ld = d.to_ascii_lowercase();
                    match (
                        ld.strip_prefix('r')
                            .and_then(|a| a.chars().next())
                            .and_then(axis_of),
                        ld.len(),
                    ) {
                        (Some(a), 2) => dofs.push(a),
                        _ => {
                            return Err(err(
                                file,
                                bno,
                                "rotation dofs rx, ry, rz (translation and length dofs are not read)",
                                format!("`{d}`"),
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let (Some(name), Some(dir), Some(length)) = (name, dir, length) else {
        return Err(err(
            file,
            no,
            "a bone with name, direction and length",
            "a bone without them",
        ));
    };
    // The BVH reader's limits, so that whatever is read can be
    // written back as BVH and read again.
    if name.len() > crate::format::bvh::MAX_NAME_LEN {
        return Err(err(
            file,
            no,
            "a bone name of at most 1024 bytes",
            format!("one of {} bytes", name.len()),
        ));
    }
    if name.contains(['{', '}']) || name.chars().any(char::is_control) {
        return Err(err(
            file,
            no,
            "a bone name without braces or control characters",
            format!("`{}`", name.escape_debug()),
        ));
    }
    Ok(Bone {
        name,
        vector: dir * length,
        frame,
        dofs,
        line: no,
    })
}

/// Each bone's parent (`None`: the root) from the :hierarchy lines: every
/// bone under exactly one parent, and no cycle (a linear check).
fn parents(
    file: &Path,
    bones: &[Bone],
    hierarchy: &[(usize, Vec<String>)],
) -> Result<Vec<Option<usize>>, ParseError> {
    let index: HashMap<&str, usize> = bones
        .iter()
        .enumerate()
        .map(|(k, b)| (b.name.as_str(), k))
        .collect();
    let mut parent: Vec<Option<usize>> = vec![None; bones.len()];
    let mut has_parent = vec![false; bones.len()];
    for (no, names) in hierarchy {
        let p = if names[0].eq_ignore_ascii_case("root") {
            None
        } else {
            Some(*index.get(names[0].as_str()).ok_or_else(|| {
                err(
                    file,
                    *no,
                    "a bone named in :bonedata",
                    format!("`{}`", names[0]),
                )
            })?)
        };
        for c in &names[1..] {
            let k = *index
                .get(c.as_str())
                .ok_or_else(|| err(file, *no, "a bone named in :bonedata", format!("`{c}`")))?;
            if has_parent[k] {
                return Err(err(
                    file,
                    *no,
                    "each bone under one parent",
                    format!("`{c}` a second time"),
                ));
            }
            has_parent[k] = true;
            parent[k] = p;
        }
    }
    if let Some(k) = (0..bones.len()).find(|&k| !has_parent[k]) {
        return Err(err(
            file,
            bones[k].line,
            "every bone in :hierarchy",
            format!("`{}` missing from it", bones[k].name),
        ));
    }
    // Cycles: every bone must reach the root. Each walk stops at a bone
    // already known to reach it, so the whole check is linear.
    let mut reaches = vec![false; bones.len()];
    let mut on_walk = vec![false; bones.len()];
    for (k, bone) in bones.iter().enumerate() {
        let mut walk = Vec::new();
        let mut cur = Some(k);
        while let Some(c) = cur {
            if reaches[c] {
                break;
            }
            if on_walk[c] {
                return Err(err(
                    file,
                    bone.line,
                    "a tree of bones",
                    "a cycle in :hierarchy",
                ));
            }
            on_walk[c] = true;
            walk.push(c);
            cur = parent[c];
        }
        for c in walk {
            reaches[c] = true;
        }
    }
    Ok(parent)
}

/// One AMC frame: root translation, root rotation, bone rotations M.
type AmcFrame = (DVec3, DQuat, Vec<DQuat>);

/// The frames of AMC text, against its skeleton.
fn amc_frames(text: &str, file: &Path, asf: &Asf) -> Result<Vec<AmcFrame>, ParseError> {
    let index: HashMap<&str, usize> = asf
        .bones
        .iter()
        .enumerate()
        .map(|(k, b)| (b.name.as_str(), k))
        .collect();
    let nb = asf.bones.len();
    let to_rad = |v: f64| if asf.degrees { v.to_radians() } else { v };
    let mut frames: Vec<AmcFrame> = Vec::new();
    let mut cur: Option<AmcFrame> = None;
    for (i, raw) in text.lines().enumerate() {
        let no = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') || l.starts_with(':') {
            continue;
        }
        let toks: Vec<&str> = l.split_whitespace().collect();
        if toks.len() == 1 && toks[0].bytes().all(|b| b.is_ascii_digit()) {
            if let Some(f) = cur.take() {
                frames.push(f);
            }
            cur = Some((DVec3::ZERO, DQuat::IDENTITY, vec![DQuat::IDENTITY; nb]));
            continue;
        }
        let Some(f) = cur.as_mut() else {
            return Err(err(
                file,
                no,
                "a frame number before the bone lines",
                format!("`{}`", toks[0]),
            ));
        };
        let vals: Vec<f64> = toks[1..]
            .iter()
            .map(|t| number(file, no, t))
            .collect::<Result<_, _>>()?;
        if toks[0].eq_ignore_ascii_case("root") {
            if vals.len() != asf.root_order.len() {
                return Err(err(
                    file,
                    no,
                    format!("{} root values", asf.root_order.len()),
                    format!("{}", vals.len()),
                ));
            }
            let mut t = asf.root_position;
            let (mut axes, mut ang) = (Vec::new(), Vec::new());
            for (&(rot, a), &v) in asf.root_order.iter().zip(&vals) {
                if rot {
                    axes.push(a);
                    ang.push(to_rad(v));
                } else {
                    t[a] += v;
                }
            }
            f.0 = t;
            f.1 = compose(&axes, &ang);
        } else {
            let Some(&k) = index.get(toks[0]) else {
                return Err(err(
                    file,
                    no,
                    "a bone of the skeleton",
                    format!("`{}`", toks[0]),
                ));
            };
            let b = &asf.bones[k];
            if vals.len() != b.dofs.len() {
                return Err(err(
                    file,
                    no,
                    format!("{} values for `{}` (its dofs)", b.dofs.len(), b.name),
                    format!("{}", vals.len()),
                ));
            }
            let ang: Vec<f64> = vals.iter().map(|&v| to_rad(v)).collect();
            f.2[k] = compose(&b.dofs, &ang);
        }
    }
    if let Some(f) = cur.take() {
        frames.push(f);
    }
    if frames.is_empty() {
        return Err(err(file, 0, "at least one frame", "none"));
    }
    Ok(frames)
}

/// The BVH nodes of a skeleton: 0 = root, 1 + k = bone k, then End Sites
/// of leaf bones.
fn asf_nodes(asf: &Asf) -> Vec<Node> {
    let nb = asf.bones.len();
    let rot = [Channel::Zrotation, Channel::Yrotation, Channel::Xrotation];
    let mut nodes = vec![Node {
        name: "root".into(),
        parent: None,
        offset: [0.0; 3],
        channels: [Channel::Xposition, Channel::Yposition, Channel::Zposition]
            .into_iter()
            .chain(rot)
            .collect(),
        first_channel: 0,
        end_site: false,
        line: 0,
    }];
    let mut leaf = vec![true; nb];
    for k in 0..nb {
        if let Some(p) = asf.parent[k] {
            leaf[p] = false;
        }
        nodes.push(Node {
            name: asf.bones[k].name.clone(),
            parent: Some(asf.parent[k].map_or(0, |p| p + 1)),
            offset: asf.parent[k].map_or([0.0; 3], |p| asf.bones[p].vector.to_array()),
            channels: rot.to_vec(),
            first_channel: 0,
            end_site: false,
            line: asf.bones[k].line,
        });
    }
    for k in (0..nb).filter(|&k| leaf[k]) {
        nodes.push(Node {
            name: format!("{} End", asf.bones[k].name),
            parent: Some(k + 1),
            offset: asf.bones[k].vector.to_array(),
            channels: Vec::new(),
            first_channel: 0,
            end_site: true,
            line: asf.bones[k].line,
        });
    }
    nodes
}

/// Reads AMC text against its skeleton into a BVH.
pub fn parse_amc(bytes: &[u8], file: &Path, asf: &Asf) -> Result<Bvh, ParseError> {
    let text = text(file, bytes)?;
    let frames = amc_frames(&text, file, asf)?;
    let nodes = asf_nodes(asf);
    let nb = asf.bones.len();
    let n_nodes = nodes.len();
    let frames: Vec<Vec<Local>> = frames
        .iter()
        .map(|(t, r, ms)| {
            let mut v = vec![Local::IDENTITY; n_nodes];
            let c = asf.root_frame;
            v[0] = Local {
                t: *t,
                r: c * *r * c.inverse(),
            };
            for k in 0..nb {
                let c = asf.bones[k].frame;
                v[k + 1] = Local {
                    t: DVec3::from(nodes[k + 1].offset),
                    r: c * ms[k] * c.inverse(),
                };
            }
            v
        })
        .collect();
    Ok(locals::encode(Locals {
        nodes,
        frames,
        frame_time: AMC_FRAME_TIME,
    }))
}

/// Whether a path is an AMC motion file.
pub fn is_amc(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("amc"))
}

/// The ASF of an AMC file: in its folder, the `.asf` whose name is the
/// AMC's name up to its last `_` (`01_01.amc` -> `01.asf`), else the only
/// `.asf` there.
pub fn skeleton_of(amc: &Path) -> Result<PathBuf, ReadError> {
    let dir = amc.parent().map_or_else(
        || PathBuf::from("."),
        |d| {
            if d.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                d.to_path_buf()
            }
        },
    );
    let stem = amc
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let subject = stem.rsplit_once('_').map_or(stem.as_str(), |(s, _)| s);
    let mut asfs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("asf")))
                .collect()
        })
        .unwrap_or_default();
    asfs.sort();
    if let Some(p) = asfs.iter().find(|p| {
        p.file_stem()
            .is_some_and(|s| s.to_string_lossy().eq_ignore_ascii_case(subject))
    }) {
        return Ok(p.clone());
    }
    if asfs.len() == 1 {
        return Ok(asfs.remove(0));
    }
    Err(ReadError::Io {
        file: amc.to_path_buf(),
        error: std::io::Error::other(format!(
            "cannot find its skeleton: expected `{subject}.asf` (or a single .asf file) in {}",
            dir.display()
        )),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Kinematics;

    const ASF: &str = ":version 1.10
:units
  length 1
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rz
  end
  begin
     id 2
     name b
     direction 0 1 0
     length 1
     axis 0 0 0 XYZ
    dof rx ry rz
  end
:hierarchy
  begin
    root a
    a b
  end
";

    fn positions(amc: &str) -> Vec<glam::Vec3> {
        let asf = parse_asf(ASF.as_bytes(), Path::new("t.asf")).unwrap();
        let b = parse_amc(amc.as_bytes(), Path::new("t.amc"), &asf).unwrap();
        let k = Kinematics::for_motion(&b.hierarchy, &b.motion);
        let mut p = Vec::new();
        k.positions(b.motion.frame(0), &mut p);
        // root, a, b, b's End Site.
        let at = |n: &str| b.hierarchy.nodes.iter().position(|x| x.name == n).unwrap();
        vec![p[at("root")], p[at("a")], p[at("b")], p[at("b End")]]
    }

    fn near(a: glam::Vec3, b: [f32; 3]) -> bool {
        a.distance(glam::Vec3::from(b)) < 1e-4
    }

    #[test]
    fn rest_pose_is_the_bone_directions_end_to_end() {
        let p = positions(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 5 0 0 0 0 0\na 0\nb 0 0 0\n");
        assert!(near(p[0], [5.0, 0.0, 0.0]) && near(p[1], [5.0, 0.0, 0.0]));
        assert!(near(p[2], [7.0, 0.0, 0.0]), "{:?}", p[2]);
        assert!(near(p[3], [7.0, 1.0, 0.0]), "{:?}", p[3]);
    }

    #[test]
    fn rotations_act_in_the_bone_frame_and_carry_the_children() {
        // a turns 90 degrees about its local z (= global z, its axis being a
        // turn about z): its end goes from +x to +y, b follows.
        let p = positions("1\nroot 0 0 0 0 0 0\na 90\nb 0 0 0\n");
        assert!(near(p[2], [0.0, 2.0, 0.0]), "{:?}", p[2]);
        assert!(near(p[3], [-1.0, 2.0, 0.0]), "{:?}", p[3]);
        // b turns 90 degrees about x: its direction (0, 1, 0) goes to +z.
        let p = positions("1\nroot 0 0 0 0 0 0\na 0\nb 90 0 0\n");
        assert!(near(p[3], [2.0, 0.0, 1.0]), "{:?}", p[3]);
        // The root's rotation turns everything (about y here).
        let p = positions("1\nroot 0 0 0 0 90 0\na 0\nb 0 0 0\n");
        assert!(near(p[2], [0.0, 0.0, -2.0]), "{:?}", p[2]);
    }

    #[test]
    fn bad_amc_lines_name_the_line() {
        let asf = parse_asf(ASF.as_bytes(), Path::new("t.asf")).unwrap();
        let e = parse_amc(b"1\nroot 0 0 0 0 0 0\nc 1\n", Path::new("t.amc"), &asf).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.amc:3: expected a bone of the skeleton"),
            "{e}"
        );
        let e = parse_amc(b"1\nroot 0 0 0 0 0 0\na 1 2\n", Path::new("t.amc"), &asf).unwrap_err();
        assert!(
            e.to_string().contains("t.amc:3: expected 1 values for `a`"),
            "{e}"
        );
        let e = parse_amc(b"root 0 0 0 0 0 0\n", Path::new("t.amc"), &asf).unwrap_err();
        assert!(
            e.to_string().contains("t.amc:1: expected a frame number"),
            "{e}"
        );
        let bad = ASF.replace("    a b\n", "");
        let e = parse_asf(bad.as_bytes(), Path::new("t.asf")).unwrap_err();
        assert!(e.to_string().contains("every bone in :hierarchy"), "{e}");
    }

    #[test]
    fn names_and_sizes_have_the_bvh_readers_limits() {
        let with = |name: &str| ASF.replace("name b", &format!("name {name}"));
        let long = "x".repeat(1025);
        for (name, says) in [
            ("l{hand}", "without braces"),
            (long.as_str(), "at most 1024 bytes"),
        ] {
            let e = parse_asf(with(name).as_bytes(), Path::new("t.asf")).unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
        }
        // A cycle of 40,000 bones (b1 -> b2 -> ... -> b1) beside b0: found,
        // by a walk that is linear (the quadratic one took 4.3 s here).
        let n = 40_000;
        let mut text = String::from(":root\n order TX TY TZ RX RY RZ\n:bonedata\n");
        for k in 0..n {
            text += &format!(
                " begin\n name b{k}\n direction 1 0 0\n length 1\n axis 0 0 0 XYZ\n end\n"
            );
        }
        text += ":hierarchy\n begin\n root b0\n";
        for k in 1..n - 1 {
            text += &format!(" b{k} b{}\n", k + 1);
        }
        text += &format!(" b{} b1\n end\n", n - 1);
        let e = parse_asf(text.as_bytes(), Path::new("t.asf")).unwrap_err();
        assert!(e.to_string().contains("a cycle in :hierarchy"), "{e}");
    }
}
