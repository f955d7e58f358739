//! Joint names, used only where geometry cannot decide (left and right of
//! a skeleton whose cues are weak) and to report what was decided.

/// Name hint for a side: `Some(true)` for left.
pub fn name_side(name: &str) -> Option<bool> {
    let lower = name.to_ascii_lowercase();
    // Strip a namespace such as "mixamorig:".
    let base_l = lower.rsplit(':').next().unwrap_or(&lower);
    let base = name.rsplit(':').next().unwrap_or(name);
    let has = |w: &str| base_l.contains(w);
    if has("left") {
        return Some(true);
    }
    if has("right") {
        return Some(false);
    }
    for (suffix, left) in [
        ("_l", true),
        (".l", true),
        ("-l", true),
        ("_r", false),
        (".r", false),
        ("-r", false),
    ] {
        if base_l.ends_with(suffix) || base_l.contains(&format!("{suffix}_")) {
            return Some(left);
        }
    }
    if base_l.starts_with("l_") || base_l.starts_with("l.") {
        return Some(true);
    }
    if base_l.starts_with("r_") || base_l.starts_with("r.") {
        return Some(false);
    }
    // CMU / Daz style: "LHipJoint", "lhumerus", "rShldr", "lFoot".
    let mut chars = base.chars();
    match (chars.next(), chars.next()) {
        (Some('L'), Some(c)) if c.is_ascii_uppercase() => Some(true),
        (Some('R'), Some(c)) if c.is_ascii_uppercase() => Some(false),
        (Some('l'), Some(c)) if c.is_ascii_uppercase() => Some(true),
        (Some('r'), Some(c)) if c.is_ascii_uppercase() => Some(false),
        (Some('l'), Some(_)) | (Some('r'), Some(_)) => {
            const PARTS: [&str; 18] = [
                "hip", "femur", "tibia", "foot", "toe", "clavicle", "humerus", "radius", "wrist",
                "hand", "finger", "thumb", "shoulder", "elbow", "knee", "collar", "shldr", "thigh",
            ];
            if PARTS.iter().any(|p| base_l[1..].starts_with(p)) {
                Some(base_l.starts_with('l'))
            } else {
                None
            }
        }
        _ => None,
    }
}

/// How the names of two limbs side them: `Some(true)` when every named
/// node of the first says left and every named node of the second right
/// (and at least one of each), `Some(false)` for the opposite, `None` when
/// the names are absent or mixed.
pub fn names_side_pair(names: [&[&str]; 2]) -> Option<bool> {
    let votes = |ns: &[&str]| -> (usize, usize) {
        ns.iter().fold((0, 0), |(l, r), n| match name_side(n) {
            Some(true) => (l + 1, r),
            Some(false) => (l, r + 1),
            None => (l, r),
        })
    };
    let (a, b) = (votes(names[0]), votes(names[1]));
    match (a, b) {
        ((l0, 0), (0, r1)) if l0 > 0 && r1 > 0 => Some(true),
        ((0, r0), (l1, 0)) if r0 > 0 && l1 > 0 => Some(false),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn name_hints() {
        for (n, want) in [
            ("LeftUpLeg", Some(true)),
            ("mixamorig:RightHand", Some(false)),
            ("LHipJoint", Some(true)),
            ("rShldr", Some(false)),
            ("lhumerus", Some(true)),
            ("UpperArm_L", Some(true)),
            ("foot.r", Some(false)),
            ("Hips", None),
            ("lowerback", None),
            ("Spine", None),
            ("RightInHandIndex", Some(false)),
        ] {
            assert_eq!(name_side(n), want, "{n}");
        }
    }

    #[test]
    fn a_pair_is_sided_only_by_unanimous_names() {
        assert_eq!(
            names_side_pair([&["LeftUpLeg", "LeftFoot"], &["RightUpLeg"]]),
            Some(true)
        );
        assert_eq!(
            names_side_pair([&["rThigh"], &["lThigh", "lShin"]]),
            Some(false)
        );
        assert_eq!(
            names_side_pair([&["LeftUpLeg", "RightFoot"], &["RightUpLeg"]]),
            None
        );
        assert_eq!(names_side_pair([&["bone1"], &["bone2"]]), None);
    }
}
