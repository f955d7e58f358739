//! glTF 2.0 (`.gltf` with its buffers, `.glb`) with the `gltf` crate.
//!
//! The skeleton: the joints of the file's skins (their union), or with no
//! skin the nodes of the default scene; each joint's parent is its nearest
//! ancestor among them, and several tops are joined under their lowest
//! common ancestor node. Node translation, rotation and scale (or matrix)
//! are the rest pose; every animation is a take, sampled at its own key
//! rate when its keys are regular, else at [`FALLBACK_FPS`], with LINEAR,
//! STEP and CUBICSPLINE samplers; a property no channel animates keeps its
//! rest value. World matrices (every ancestor included, so a Z-up root node
//! counts) go to [`super::scene::to_bvh`]. Meshes, skin weights, morph
//! targets and materials are not read.

use super::bvh::ReadError;
use super::scene::{Sampled, regular_rate, sample_times, to_bvh};
use super::{Take, Takes};
use base64::Engine;
use glam::{DMat4, DQuat, DVec3};
use gltf::animation::{Interpolation, Property};
use std::path::{Path, PathBuf};

/// The sample rate of an animation whose keys are not on a regular grid.
pub const FALLBACK_FPS: f64 = 30.0;

/// At most this many joint-frames per animation (some 400 MB of matrices):
/// a file that claims more is refused rather than sampled.
const MAX_JOINT_FRAMES: usize = 3_000_000;

/// Extensions that compress meshes: the skeleton and animations are read
/// anyway (their accessors are never compressed), without validation.
const MESH_EXTENSIONS: [&str; 2] = ["KHR_draco_mesh_compression", "EXT_meshopt_compression"];

fn error(file: &Path, detail: impl std::fmt::Display) -> ReadError {
    ReadError::Format {
        file: file.to_path_buf(),
        detail: format!("glTF: {detail}"),
    }
}

/// Parses the JSON (and GLB container) of a glTF file, validated unless
/// only mesh-compression extensions stand in the way.
fn document(bytes: &[u8], file: &Path) -> Result<gltf::Gltf, ReadError> {
    match gltf::Gltf::from_slice(bytes) {
        Ok(g) => Ok(g),
        Err(gltf::Error::Validation(errors)) => {
            let g = gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| error(file, e))?;
            let required: Vec<&str> = g.extensions_required().collect();
            if !required.is_empty() && required.iter().all(|e| MESH_EXTENSIONS.contains(e)) {
                Ok(g)
            } else {
                let (path, e) = &errors[0];
                Err(error(
                    file,
                    format!(
                        "invalid file ({} problems; first: {e} at {path})",
                        errors.len()
                    ),
                ))
            }
        }
        Err(e) => Err(error(file, e)),
    }
}

/// The external buffer files of a `.gltf` (relative to its folder), in
/// buffer order; a GLB's BIN chunk and `data:` URIs are not files.
pub fn external_buffers(bytes: &[u8], file: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let g = document(bytes, file)?;
    let dir = file.parent().unwrap_or(Path::new("."));
    Ok(g.buffers()
        .filter_map(|b| match b.source() {
            gltf::buffer::Source::Uri(u) if !u.starts_with("data:") => Some(dir.join(u)),
            _ => None,
        })
        .collect())
}

/// Every buffer's bytes: the BIN chunk, a `data:` URI, or the next of
/// `external` (the files [`external_buffers`] named, read by the caller).
fn buffers(g: &gltf::Gltf, file: &Path, external: &[Vec<u8>]) -> Result<Vec<Vec<u8>>, ReadError> {
    let mut ext = external.iter();
    g.buffers()
        .map(|b| {
            let data = match b.source() {
                gltf::buffer::Source::Bin => g
                    .blob
                    .clone()
                    .ok_or_else(|| error(file, "a buffer refers to a missing BIN chunk"))?,
                gltf::buffer::Source::Uri(u) if u.starts_with("data:") => {
                    let (_, payload) = u
                        .split_once(";base64,")
                        .ok_or_else(|| error(file, "a data URI that is not base64"))?;
                    base64::engine::general_purpose::STANDARD
                        .decode(payload)
                        .map_err(|e| error(file, format!("a data URI: {e}")))?
                }
                gltf::buffer::Source::Uri(u) => ext
                    .next()
                    .cloned()
                    .ok_or_else(|| error(file, format!("buffer `{u}` is missing")))?,
            };
            if data.len() < b.length() {
                return Err(error(
                    file,
                    format!(
                        "buffer {} holds {} bytes; the file says {}",
                        b.index(),
                        data.len(),
                        b.length()
                    ),
                ));
            }
            Ok(data)
        })
        .collect()
}

/// One animated property of one node, as keys.
struct Track {
    node: usize,
    property: Property,
    interpolation: Interpolation,
    times: Vec<f64>,
    /// xyz(w) values; for CUBICSPLINE three per key (in-tangent, value,
    /// out-tangent), as stored.
    values: Vec<[f64; 4]>,
}

impl Track {
    fn value(&self, k: usize) -> [f64; 4] {
        match self.interpolation {
            Interpolation::CubicSpline => self.values[3 * k + 1],
            _ => self.values[k],
        }
    }

    fn sample(&self, t: f64) -> [f64; 4] {
        let n = self.times.len();
        if t <= self.times[0] || n == 1 {
            return self.value(0);
        }
        if t >= self.times[n - 1] {
            return self.value(n - 1);
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let d = t1 - t0;
        let u = if d > 0.0 { (t - t0) / d } else { 0.0 };
        let rotation = self.property == Property::Rotation;
        match self.interpolation {
            Interpolation::Step => self.value(k),
            Interpolation::Linear => {
                let (a, b) = (self.value(k), self.value(k + 1));
                if rotation {
                    let qa = DQuat::from_array(a).normalize();
                    let qb = DQuat::from_array(b).normalize();
                    qa.slerp(qb, u).to_array()
                } else {
                    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
                }
            }
            Interpolation::CubicSpline => {
                let v0 = self.values[3 * k + 1];
                let b0 = self.values[3 * k + 2];
                let a1 = self.values[3 * (k + 1)];
                let v1 = self.values[3 * (k + 1) + 1];
                let (u2, u3) = (u * u, u * u * u);
                let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
                let h10 = u3 - 2.0 * u2 + u;
                let h01 = -2.0 * u3 + 3.0 * u2;
                let h11 = u3 - u2;
                let v: [f64; 4] = std::array::from_fn(|i| {
                    h00 * v0[i] + h10 * d * b0[i] + h01 * v1[i] + h11 * d * a1[i]
                });
                if rotation {
                    DQuat::from_array(v).normalize().to_array()
                } else {
                    v
                }
            }
        }
    }
}

fn tracks(anim: &gltf::Animation, data: &[Vec<u8>], file: &Path) -> Result<Vec<Track>, ReadError> {
    use gltf::animation::util::ReadOutputs;
    let mut out = Vec::new();
    for ch in anim.channels() {
        let property = ch.target().property();
        if property == Property::MorphTargetWeights {
            continue;
        }
        let reader = ch.reader(|b| data.get(b.index()).map(|d| d.as_slice()));
        let times: Vec<f64> = reader
            .read_inputs()
            .ok_or_else(|| error(file, "an animation channel without key times"))?
            .map(f64::from)
            .collect();
        let values: Vec<[f64; 4]> = match reader
            .read_outputs()
            .ok_or_else(|| error(file, "an animation channel without values"))?
        {
            ReadOutputs::Translations(it) => {
                it.map(|v| [v[0], v[1], v[2], 0.0].map(f64::from)).collect()
            }
            ReadOutputs::Scales(it) => it.map(|v| [v[0], v[1], v[2], 0.0].map(f64::from)).collect(),
            ReadOutputs::Rotations(r) => r.into_f32().map(|v| v.map(f64::from)).collect(),
            ReadOutputs::MorphTargetWeights(_) => continue,
        };
        let interpolation = ch.sampler().interpolation();
        let per_key = if interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        if times.is_empty()
            || values.len() != per_key * times.len()
            || times.iter().any(|t| !t.is_finite())
            || times.windows(2).any(|w| w[1] < w[0])
            || values.iter().flatten().any(|v| !v.is_finite())
        {
            return Err(error(
                file,
                format!(
                    "animation `{}`: a channel of {} key times and {} values (times must rise, values be finite)",
                    anim.name().unwrap_or("unnamed"),
                    times.len(),
                    values.len()
                ),
            ));
        }
        out.push(Track {
            node: ch.target().node().index(),
            property,
            interpolation,
            times,
            values,
        });
    }
    Ok(out)
}

/// The joints (node indices, parents first) and each one's parent among
/// them, and which nodes are tips: a childless node that is no joint, mesh
/// or camera, hung under a joint (Blender's `Bone_end` nodes: where a leaf
/// bone ends), kept as an End Site so the leaf bone has its length.
fn skeleton(
    g: &gltf::Gltf,
    nodes: &[gltf::Node],
    parent_of: &[Option<usize>],
) -> (Vec<(usize, Option<usize>)>, Vec<bool>) {
    let n = parent_of.len();
    let mut is_joint = vec![false; n];
    let mut any_skin = false;
    for skin in g.skins() {
        any_skin = true;
        for j in skin.joints() {
            is_joint[j.index()] = true;
        }
    }
    if !any_skin {
        let scene = g.default_scene().or_else(|| g.scenes().next());
        let mut stack: Vec<usize> = match scene {
            Some(s) => s.nodes().map(|x| x.index()).collect(),
            None => (0..n).filter(|&i| parent_of[i].is_none()).collect(),
        };
        while let Some(i) = stack.pop() {
            if let Some(node) = nodes.get(i) {
                // Meshes and cameras are not bones.
                if node.mesh().is_none() && node.camera().is_none() {
                    is_joint[i] = true;
                }
                stack.extend(node.children().map(|c| c.index()));
            }
        }
    }
    let mut tip = vec![false; n];
    if any_skin {
        for (i, node) in nodes.iter().enumerate() {
            let under_joint = parent_of[i].is_some_and(|p| is_joint[p]);
            if under_joint
                && !is_joint[i]
                && node.children().next().is_none()
                && node.mesh().is_none()
                && node.camera().is_none()
            {
                tip[i] = true;
            }
        }
        for (i, t) in tip.iter().enumerate() {
            if *t {
                is_joint[i] = true;
            }
        }
    }
    (super::scene::joint_tree(parent_of, &mut is_joint), tip)
}

/// A node's translation, rotation and scale.
type Trs = (DVec3, DQuat, DVec3);

/// The node tree: every node parents first, and the joints picked from it.
struct Rig {
    parent_of: Vec<Option<usize>>,
    /// Every node, parents first.
    order: Vec<usize>,
    /// Each node's rest translation, rotation and scale.
    rest: Vec<Trs>,
    /// (node, parent's position among the joints), parents first.
    joints: Vec<(usize, Option<usize>)>,
    /// Per node: a tip (see [`skeleton`]).
    tip: Vec<bool>,
}

impl Rig {
    fn new(g: &gltf::Gltf, file: &Path) -> Result<Rig, ReadError> {
        let nodes: Vec<gltf::Node> = g.nodes().collect();
        let n = nodes.len();
        if n == 0 {
            return Err(error(file, "no nodes: no skeleton"));
        }
        let mut parent_of = vec![None; n];
        for node in &nodes {
            for c in node.children() {
                parent_of[c.index()] = Some(node.index());
            }
        }
        let mut order = Vec::with_capacity(n);
        let mut stack: Vec<usize> = (0..n).filter(|&i| parent_of[i].is_none()).collect();
        let mut seen = vec![false; n];
        while let Some(i) = stack.pop() {
            if std::mem::replace(&mut seen[i], true) {
                return Err(error(file, "the node tree has a cycle"));
            }
            order.push(i);
            stack.extend(nodes[i].children().map(|c| c.index()));
        }
        if order.len() != n {
            return Err(error(file, "the node tree has a cycle"));
        }
        let (joints, tip) = skeleton(g, &nodes, &parent_of);
        if joints.len() < 2 {
            return Err(error(file, "no skeleton (fewer than two joints)"));
        }
        let rest = nodes
            .iter()
            .map(|nd| {
                let (t, r, s) = nd.transform().decomposed();
                (
                    DVec3::from(t.map(f64::from)),
                    DQuat::from_array(r.map(f64::from)).normalize(),
                    DVec3::from(s.map(f64::from)),
                )
            })
            .collect();
        Ok(Rig {
            parent_of,
            order,
            rest,
            joints,
            tip,
        })
    }

    /// The joints' world matrices for node transforms `local` (every
    /// ancestor counts, joint or not).
    fn world(&self, local: &[Trs]) -> Vec<DMat4> {
        let mut w = vec![DMat4::IDENTITY; local.len()];
        for &i in &self.order {
            let (t, r, s) = local[i];
            let m = DMat4::from_scale_rotation_translation(s, r, t);
            w[i] = match self.parent_of[i] {
                Some(p) => w[p] * m,
                None => m,
            };
        }
        self.joints.iter().map(|&(i, _)| w[i]).collect()
    }

    /// The joints' world matrices at each time of `at`, the tracks applied
    /// over the rest pose.
    fn sample(&self, tracks: &[Track], at: &[f64]) -> Vec<Vec<DMat4>> {
        at.iter()
            .map(|&t| {
                let mut local = self.rest.clone();
                for track in tracks {
                    let v = track.sample(t);
                    let l = &mut local[track.node];
                    match track.property {
                        Property::Translation => l.0 = DVec3::new(v[0], v[1], v[2]),
                        Property::Rotation => l.1 = DQuat::from_array(v).normalize(),
                        Property::Scale => l.2 = DVec3::new(v[0], v[1], v[2]),
                        Property::MorphTargetWeights => {}
                    }
                }
                self.world(&local)
            })
            .collect()
    }
}

/// The sample rate of an animation's keys, and how it was chosen.
fn rate_of(tracks: &[Track]) -> (f64, String) {
    let times: Vec<Vec<f64>> = tracks.iter().map(|t| t.times.clone()).collect();
    match regular_rate(&times) {
        Some(r) => (r, format!("sampled at {r} fps, its key rate")),
        None => (
            FALLBACK_FPS,
            format!("sampled at {FALLBACK_FPS} fps (its keys are not regular)"),
        ),
    }
}

/// Every animation of a glTF file as a take; `external` are the bytes of
/// the buffer files [`external_buffers`] names.
pub fn takes(bytes: &[u8], file: &Path, external: &[Vec<u8>]) -> Result<Takes, ReadError> {
    let g = document(bytes, file)?;
    let data = buffers(&g, file, external)?;
    let rig = Rig::new(&g, file)?;
    let nodes: Vec<gltf::Node> = g.nodes().collect();
    let names: Vec<String> = rig
        .joints
        .iter()
        .map(|&(i, _)| {
            nodes[i]
                .name()
                .map_or_else(|| format!("node{i}"), str::to_string)
        })
        .collect();
    let parents: Vec<Option<usize>> = rig.joints.iter().map(|&(_, p)| p).collect();
    let tips: Vec<bool> = rig.joints.iter().map(|&(i, _)| rig.tip[i]).collect();
    let rest = rig.world(&rig.rest);
    let sampled = |frames, frame_time| Sampled {
        names: names.clone(),
        parents: parents.clone(),
        tips: tips.clone(),
        rest: rest.clone(),
        frames,
        frame_time,
    };
    let mut out = Takes::default();
    for anim in g.animations() {
        let label = anim
            .name()
            .filter(|s| !s.is_empty())
            .map_or_else(|| anim.index().to_string(), str::to_string);
        let tr = tracks(&anim, &data, file)?;
        if tr.is_empty() {
            out.skipped.push((label, "no channel moves a node".into()));
            continue;
        }
        let start = tr.iter().map(|t| t.times[0]).fold(f64::INFINITY, f64::min);
        let end = tr
            .iter()
            .map(|t| t.times[t.times.len() - 1])
            .fold(f64::NEG_INFINITY, f64::max);
        let (fps, rate) = rate_of(&tr);
        let at = sample_times(start, end, fps);
        if at.len().saturating_mul(rig.joints.len()) > MAX_JOINT_FRAMES {
            let why = format!(
                "{} frames of {} joints: too long to sample",
                at.len(),
                rig.joints.len()
            );
            out.skipped.push((label, why));
            continue;
        }
        out.takes.push(Take {
            name: label,
            bvh: to_bvh(&sampled(rig.sample(&tr, &at), 1.0 / fps)),
            rate,
        });
    }
    out.rest = Some(to_bvh(&sampled(vec![rest.clone()], 1.0 / FALLBACK_FPS)));
    Ok(out)
}
