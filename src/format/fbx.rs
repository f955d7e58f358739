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
//! the rest pose. Every animation stack is a take, sampled at the file's
//! frame rate (30 fps when it declares none) from the stack's start to its
//! end: baked by ufbx (`bake_anim`, its own evaluation of curves, layers
//! and pivots, resampled at that rate) into each node's local transforms,
//! composed from the root down; a scaled rig whose bones inherit scale
//! unusually is evaluated by ufbx frame by frame instead (`evaluate_scene`,
//! which copies the scene each frame, and which the bake is tested
//! against). A stack with no animation curve is skipped with that reason.
//! World matrices go to [`super::scene::to_bvh`]. Meshes, skin weights and
//! blend shapes are not read.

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

/// Every animation stack of an FBX file as a take, baked by ufbx
/// ([`baked_frames`]) where it can be.
pub fn takes(bytes: &[u8], file: &Path) -> Result<Takes, ReadError> {
    read(bytes, file, true)
}

/// [`takes`] with every stack evaluated by ufbx frame by frame
/// (`evaluate_scene`): slower, and the oracle the bake is tested against.
pub fn takes_evaluated(bytes: &[u8], file: &Path) -> Result<Takes, ReadError> {
    read(bytes, file, false)
}

fn read(bytes: &[u8], file: &Path, bake: bool) -> Result<Takes, ReadError> {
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
        let baked = if bake {
            baked_frames(&scene, &stack.anim, &joints, &at, fps)
                .map_err(|e| error(file, format!("baking `{label}`: {e}")))?
        } else {
            None
        };
        let (frames, how) = match baked {
            Some(frames) => (frames, "baked by ufbx"),
            None => (
                evaluated_frames(&scene, &stack.anim, &at, &pick, &label, file)?,
                if bake {
                    "evaluated by ufbx frame by frame (a scaled rig with bones that inherit scale unusually)"
                } else {
                    "evaluated by ufbx frame by frame"
                },
            ),
        };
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
            rate: format!("sampled at {fps} fps, the file's frame rate, {how}"),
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

/// The joints' world matrices at each time of `at`, each from a copy of
/// the scene that ufbx evaluates there (`evaluate_scene`): the slow,
/// general way, and the oracle of [`baked_frames`].
fn evaluated_frames(
    scene: &ufbx::Scene,
    anim: &ufbx::Anim,
    at: &[f64],
    pick: &dyn Fn(&ufbx::Scene) -> Vec<DMat4>,
    label: &str,
    file: &Path,
) -> Result<Vec<Vec<DMat4>>, ReadError> {
    at.iter()
        .map(|&t| {
            let s = ufbx::evaluate_scene(scene, anim, t, ufbx::EvaluateOpts::default()).map_err(
                |e| {
                    error(
                        file,
                        format!(
                            "evaluating `{label}` at {t} s: {}",
                            e.description.as_ref() as &str
                        ),
                    )
                },
            )?;
            Ok(pick(&s))
        })
        .collect()
}

/// The joints' world matrices at each time of `at`, from ufbx's own bake
/// of the animation (`bake_anim`, resampled at `fps` without key
/// reduction): every node from a joint up to the scene's root takes its
/// local transform from its baked keys at that time (its loaded one when
/// the stack does not animate it), and the world matrices are their
/// products from the root down, as ufbx composes a node that inherits its
/// parent's scale normally. `None` when a node on those chains inherits
/// scale otherwise (segment scale compensation, component-wise scale) and
/// some node there is scaled, where that product would be wrong: such a
/// stack is evaluated frame by frame ([`evaluated_frames`]).
fn baked_frames(
    scene: &ufbx::Scene,
    anim: &ufbx::Anim,
    joints: &[(usize, Option<usize>)],
    at: &[f64],
    fps: f64,
) -> Result<Option<Vec<Vec<DMat4>>>, String> {
    let n = scene.nodes.len();
    let parent = |i: usize| {
        scene.nodes[i]
            .parent
            .as_ref()
            .map(|p| p.element.typed_id as usize)
    };
    // The nodes on the joints' chains, each after its parent.
    let mut on_chain = vec![false; n];
    let mut order: Vec<usize> = Vec::new();
    for &(j, _) in joints {
        let mut up = Vec::new();
        let mut at_node = Some(j);
        while let Some(i) = at_node.filter(|&i| !on_chain[i]) {
            on_chain[i] = true;
            up.push(i);
            at_node = parent(i);
        }
        order.extend(up.into_iter().rev());
    }
    let bake = ufbx::bake_anim(
        scene,
        anim,
        ufbx::BakeOpts {
            resample_rate: fps,
            // Resample every curve, whatever its own key rate.
            minimum_sample_rate: 1e9,
            max_keyframe_segments: at.len().max(32),
            key_reduction_enabled: false,
            ..Default::default()
        },
    )
    .map_err(|e| e.description.to_string())?;
    let mut baked: Vec<Option<&ufbx::BakedNode>> = vec![None; n];
    for b in bake.nodes.iter() {
        if let Some(slot) = baked.get_mut(b.typed_id as usize) {
            *slot = Some(b);
        }
    }
    let unit = |v: &ufbx::Vec3| {
        (v.x - 1.0).abs() < 1e-9 && (v.y - 1.0).abs() < 1e-9 && (v.z - 1.0).abs() < 1e-9
    };
    let scaled = order.iter().any(|&i| {
        !unit(&scene.nodes[i].local_transform.scale)
            || baked[i].is_some_and(|b| b.scale_keys.iter().any(|k| !unit(&k.value)))
    });
    let unusual = order
        .iter()
        .any(|&i| scene.nodes[i].inherit_mode != ufbx::InheritMode::Normal);
    if scaled && unusual {
        return Ok(None);
    }
    let vec = |v: ufbx::Vec3| glam::DVec3::new(v.x, v.y, v.z);
    let quat = |q: ufbx::Quat| glam::DQuat::from_xyzw(q.x, q.y, q.z, q.w);
    let mut world = vec![DMat4::IDENTITY; n];
    let frames = at
        .iter()
        .map(|&t| {
            for &i in &order {
                let rest = &scene.nodes[i].local_transform;
                let (tr, r, sc) = match baked[i] {
                    Some(b) => (
                        ufbx::evaluate_baked_vec3(&b.translation_keys, t),
                        ufbx::evaluate_baked_quat(&b.rotation_keys, t),
                        ufbx::evaluate_baked_vec3(&b.scale_keys, t),
                    ),
                    None => (rest.translation, rest.rotation, rest.scale),
                };
                let local = DMat4::from_scale_rotation_translation(vec(sc), quat(r), vec(tr));
                world[i] = match parent(i) {
                    Some(p) => world[p] * local,
                    None => local,
                };
            }
            joints.iter().map(|&(j, _)| world[j]).collect()
        })
        .collect();
    Ok(Some(frames))
}
