//! Shell-style name patterns (`*` any run of characters, `?` one
//! character, everything else itself), for `--ignore-joints` and
//! `--clips`. Matching is on whole names, case-sensitive, by characters
//! (so `tête*` works).

/// Whether `name` matches `pattern` as a whole.
pub fn matches(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = name.chars().collect();
    // Iterative matching with one backtrack point (the last `*`): linear
    // in practice, quadratic at worst, never exponential.
    let (mut pi, mut ti) = (0usize, 0usize);
    let mut star: Option<(usize, usize)> = None;
    while ti < t.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == t[ti]) {
            pi += 1;
            ti += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some((pi, ti));
            pi += 1;
        } else if let Some((sp, st)) = star {
            pi = sp + 1;
            ti = st + 1;
            star = Some((sp, st + 1));
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

/// Whether any of `patterns` matches `name`.
pub fn any(patterns: &[String], name: &str) -> bool {
    patterns.iter().any(|p| matches(p, name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns() {
        for (p, n, want) in [
            ("Prop*", "Prop1", true),
            ("Prop*", "prop1", false),
            ("*Twist*", "LeftArmTwist01", true),
            ("ik_?oot_*", "ik_foot_l", true),
            ("ik_?oot_*", "ik_hand_l", false),
            ("bandai/*", "bandai/walk/a.bvh", true),
            ("*.bvh", "a.bvh", true),
            ("*.bvh", "a.bvhx", false),
            ("tête*", "tête_01", true),
            ("", "", true),
            ("*", "", true),
            ("a*b*c", "axxbyyc", true),
            ("a*b*c", "axxbyy", false),
        ] {
            assert_eq!(matches(p, n), want, "{p} {n}");
        }
    }
}
