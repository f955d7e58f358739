//! FBX (binary 6.x/7.x and ASCII) with ufbx (its C library, built by the
//! `ufbx` crate's build script).
//!
//! The file is loaded with its axes and units converted to Y-up
//! centimetres (`target_axes`, `target_unit_meters`; ufbx applies the
//! conversion at the root, as the file declares its own). The skeleton:
//! nodes with a bone attribute (FBX LimbNodes) and the bones of skin
//! clusters, each one's parent its nearest ancestor among them, several
//! tops joined under their lowest common ancestor node; with no bone at
//! all, every node without a mesh, light or camera. The scene as loaded is
//! the rest pose. Every animation stack is a take, evaluated by ufbx
//! (`evaluate_scene`, its own evaluation of curves, layers, pivots and
//! inherit modes) at the file's frame rate (30 fps when it declares none)
//! from the stack's start to its end; a stack with no animation curve is
//! skipped with that reason. World matrices go to
//! [`super::scene::to_bvh`]. Meshes, skin weights and blend shapes are not
//! read.

use super::bvh::ReadError;
use super::scene::{Sampled, sample_times, to_bvh};
use super::{Take, Takes};
use glam::{DMat4, DVec4};
use std::path::Path;

/// The frame rate of a file that declares none (or an absurd one).
pub const FALLBACK_FPS: f64 = 30.0;

/// At most this many joint-frames per stack, as for glTF.
const MAX_JOINT_FRAMES: usize = 3_000_000;

fn error(file: &Path, detail: impl std::fmt::Display) -> ReadError {
    ReadError::Format {
        file: file.to_path_buf(),
        detail: format!("FBX: {detail}"),
    }
}

fn mat(m: &ufbx::Matrix) -> DMat4 {
    DMat4::from_cols(
        DVec4::new(m.m00, m.m10, m.m20, 0.0),
        DVec4::new(m.m01, m.m11, m.m21, 0.0),
        DVec4::new(m.m02, m.m12, m.m22, 0.0),
        DVec4::new(m.m03, m.m13, m.m23, 1.0),
    )
}

fn load(bytes: &[u8], file: &Path) -> Result<ufbx::SceneRoot, ReadError> {
    let opts = ufbx::LoadOpts {
        target_axes: ufbx::CoordinateAxes {
            right: ufbx::CoordinateAxis::PositiveX,
            up: ufbx::CoordinateAxis::PositiveY,
            front: ufbx::CoordinateAxis::PositiveZ,
        },
        target_unit_meters: 0.01,
        ignore_geometry: true,
        ignore_embedded: true,
        load_external_files: false,
        ..Default::default()
    };
    ufbx::load_memory(bytes, opts).map_err(|e| {
        let text = format!("{e:?}");
        let first = text.lines().next().unwrap_or("").trim().to_string();
        error(
            file,
            if first.is_empty() {
                e.description.to_string()
            } else {
                first
            },
        )
    })
}

/// The joints (node indices in `scene.nodes`, parents first) and each
/// one's parent among them.
fn skeleton(scene: &ufbx::Scene) -> Vec<(usize, Option<usize>)> {
    let n = scene.nodes.len();
    let parent_of: Vec<Option<usize>> = scene
        .nodes
        .iter()
        .map(|nd| nd.parent.as_ref().map(|p| p.element.typed_id as usize))
        .collect();
    let mut is_joint = vec![false; n];
    for nd in scene.nodes.iter() {
        if nd.bone.is_some() {
            is_joint[nd.element.typed_id as usize] = true;
        }
    }
    for c in scene.skin_clusters.iter() {
        if let Some(b) = &c.bone_node {
            is_joint[b.element.typed_id as usize] = true;
        }
    }
    if !is_joint.iter().any(|&j| j) {
        for nd in scene.nodes.iter() {
            if !nd.is_root && nd.mesh.is_none() && nd.light.is_none() && nd.camera.is_none() {
                is_joint[nd.element.typed_id as usize] = true;
            }
        }
    }
    super::scene::joint_tree(&parent_of, &mut is_joint)
}

/// Every animation stack of an FBX file as a take.
pub fn takes(bytes: &[u8], file: &Path) -> Result<Takes, ReadError> {
    let scene = load(bytes, file)?;
    let joints = skeleton(&scene);
    if joints.len() < 2 {
        return Err(error(file, "no skeleton (fewer than two bones)"));
    }
    let names: Vec<String> = joints
        .iter()
        .map(|&(i, _)| scene.nodes[i].element.name.to_string())
        .collect();
    let parents: Vec<Option<usize>> = joints.iter().map(|&(_, p)| p).collect();
    let pick = |s: &ufbx::Scene| -> Vec<DMat4> {
        joints
            .iter()
            .map(|&(i, _)| mat(&s.nodes[i].node_to_world))
            .collect()
    };
    let rest = pick(&scene);
    let declared = scene.settings.frames_per_second;
    let fps = if declared.is_finite() && (1.0..=1000.0).contains(&declared) {
        declared
    } else {
        FALLBACK_FPS
    };
    let mut out = Takes::default();
    for stack in scene.anim_stacks.iter() {
        let label = stack.element.name.to_string();
        let curves = stack
            .layers
            .iter()
            .flat_map(|l| l.anim_values.iter())
            .any(|v| {
                v.curves
                    .iter()
                    .any(|c| c.as_ref().is_some_and(|c| !c.keyframes.is_empty()))
            });
        if !curves {
            out.skipped
                .push((label, "no animation curve in the stack".into()));
            continue;
        }
        let (start, end) = (stack.time_begin, stack.time_end);
        if !(start.is_finite() && end.is_finite() && end >= start) {
            out.skipped
                .push((label, format!("a stack from {start} s to {end} s")));
            continue;
        }
        let at = sample_times(start, end, fps);
        if at.len().saturating_mul(joints.len()) > MAX_JOINT_FRAMES {
            out.skipped.push((
                label,
                format!(
                    "{} frames of {} joints: too long to sample",
                    at.len(),
                    joints.len()
                ),
            ));
            continue;
        }
        let mut frames = Vec::with_capacity(at.len());
        for &t in &at {
            let s = ufbx::evaluate_scene(&scene, &stack.anim, t, ufbx::EvaluateOpts::default())
                .map_err(|e| {
                    error(
                        file,
                        format!(
                            "evaluating `{label}` at {t} s: {}",
                            e.description.as_ref() as &str
                        ),
                    )
                })?;
            frames.push(pick(&s));
        }
        let bvh = to_bvh(&Sampled {
            names: names.clone(),
            parents: parents.clone(),
            tips: vec![false; parents.len()],
            rest: rest.clone(),
            frames,
            frame_time: 1.0 / fps,
        });
        out.takes.push(Take {
            name: label,
            bvh,
            rate: format!("sampled at {fps} fps, the file's frame rate"),
        });
    }
    out.rest = Some(to_bvh(&Sampled {
        tips: vec![false; parents.len()],
        names,
        parents,
        rest: rest.clone(),
        frames: vec![rest],
        frame_time: 1.0 / fps,
    }));
    Ok(out)
}
