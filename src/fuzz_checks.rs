//! The properties the fuzz targets (`fuzz/`) check on arbitrary bytes, kept
//! here so that the committed fuzz corpus replays in the normal test suite
//! (`tests/fuzz_corpus.rs`). Each function panics when a property fails;
//! an `Err` from the reader or the analysis is a correct answer to bad
//! input, never a failure.

use crate::clip::Clip;
use crate::descriptor::Form;
use crate::format::bvh;
use crate::query::QueryPose;
use std::path::Path;

/// The reader never panics; what it accepts, the writer writes and the
/// reader reads back to the same file.
pub fn parse_and_write(data: &[u8]) {
    let Ok(b) = bvh::parse(data, Path::new("fuzz.bvh")) else {
        return;
    };
    let text = bvh::write::to_string(&b);
    let back = bvh::parse(text.as_bytes(), Path::new("written.bvh"))
        .unwrap_or_else(|e| panic!("a file the reader accepted, once written, fails: {e}"));
    assert_eq!(back.hierarchy.nodes.len(), b.hierarchy.nodes.len());
    assert_eq!(back.hierarchy.channel_count, b.hierarchy.channel_count);
    assert_eq!(back.motion.frame_count, b.motion.frame_count);
    assert_eq!(
        back.motion.values, b.motion.values,
        "values change in a round trip"
    );
}

/// Parse, analyse, describe and compare never panic, and every accepted
/// pose has finite descriptors and distance 0 to itself.
pub fn parse_analyse_describe(data: &[u8]) {
    let Ok(b) = bvh::parse(data, Path::new("fuzz.bvh")) else {
        return;
    };
    let Ok(clip) = Clip::from_bvh(b, Path::new("fuzz.bvh")) else {
        return;
    };
    let n = clip.frame_count();
    for f in [0, n / 2, n.saturating_sub(1)] {
        if f >= n {
            continue;
        }
        let dirs = clip.describer.directions(&clip.positions(f));
        assert!(
            dirs.iter().all(|d| d.is_finite()),
            "non-finite direction in frame {f}"
        );
        let pose = QueryPose::new(&dirs);
        assert!(pose.directions().iter().all(|p| p.is_finite()));
        for form in [Form::Directions, Form::Positions, Form::Joints] {
            let c = clip.cloud(f, form);
            assert!(c.points.iter().all(|p| p.is_finite()), "{form:?}");
            let d = crate::align::compare(&c, &c, &Default::default()).distance;
            assert!(d.is_finite() && d < 1e-3, "{form:?}: self-distance {d}");
        }
    }
}

/// The ASF/AMC reader never panics: `data` is an ASF, a NUL byte, then an
/// AMC; what both accept analyses or is refused, and an accepted pose is
/// finite.
pub fn asf_amc(data: &[u8]) {
    let (asf, amc) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let Ok(skeleton) = crate::format::asf::parse_asf(asf, Path::new("fuzz.asf")) else {
        return;
    };
    let Ok(b) = crate::format::asf::parse_amc(amc, Path::new("fuzz.amc"), &skeleton) else {
        return;
    };
    // The converted file is a BVH the reader takes back.
    let text = bvh::write::to_string(&b);
    let back = bvh::parse(text.as_bytes(), Path::new("converted.bvh"))
        .unwrap_or_else(|e| panic!("a converted AMC, once written, fails: {e}"));
    assert_eq!(back.motion.frame_count, b.motion.frame_count);
    let Ok(clip) = Clip::from_bvh(b, Path::new("fuzz.amc")) else {
        return;
    };
    let dirs = clip.describer.directions(&clip.positions(0));
    assert!(dirs.iter().all(|d| d.is_finite()));
}

/// The glTF and FBX readers never panic: the first byte picks the reader
/// (even: glTF/GLB, odd: FBX), the rest is the file. Every take a reader
/// accepts is a BVH the BVH reader takes back, and analyses or is refused.
pub fn gltf_fbx(data: &[u8]) {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    let takes = if which % 2 == 0 {
        crate::format::gltf::takes(bytes, Path::new("fuzz.glb"), &[])
    } else {
        crate::format::fbx::takes(bytes, Path::new("fuzz.fbx"))
    };
    let Ok(takes) = takes else { return };
    for t in takes.takes {
        let text = bvh::write::to_string(&t.bvh);
        let back = bvh::parse(text.as_bytes(), Path::new("converted.bvh"))
            .unwrap_or_else(|e| panic!("a converted take, once written, fails: {e}"));
        assert_eq!(back.motion.frame_count, t.bvh.motion.frame_count);
        if let Ok(clip) = Clip::from_bvh(t.bvh, Path::new("fuzz.glb"))
            && clip.frame_count() > 0
        {
            let dirs = clip.describer.directions(&clip.positions(0));
            assert!(dirs.iter().all(|d| d.is_finite()));
        }
    }
}
