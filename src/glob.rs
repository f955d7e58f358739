//! Shell-style name patterns (`*` any run of characters, `?` one
//! character, everything else itself), for `--ignore-joints` and
//! `--clips`. Matching is on whole names, case-sensitive, by characters
//! (so `tête*` works).

/// Whether `name` matches `pattern` as a whole.
pub fn matches(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let t: Vec<char> = name.chars().collect();
    matches_chars(&p, &t)
}

/// [`matches`] on the pattern's and the name's characters.
fn matches_chars(p: &[char], t: &[char]) -> bool {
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

/// Whether any of `patterns` matches `name` ([`Patterns`], made ready
/// for this one name).
pub fn any(patterns: &[String], name: &str) -> bool {
    Patterns::new(patterns).any(name)
}

/// Patterns made ready once to be matched against many names, as a
/// search's `--clips` is against every stored clip: each pattern's
/// characters are collected once, and a name is matched in full only
/// against the patterns whose literal start (up to the first `*` or `?`)
/// it begins with. At 10M frames (27,872 clips) a filter of 70 patterns
/// made each query match 1.95M pairs, each collecting both sides'
/// characters, before.
pub struct Patterns {
    each: Vec<Ready>,
}

/// One pattern of [`Patterns`]: its literal start and its characters.
struct Ready {
    start: String,
    chars: Vec<char>,
}

impl Patterns {
    pub fn new(patterns: &[String]) -> Patterns {
        Patterns {
            each: patterns
                .iter()
                .map(|p| Ready {
                    start: p.chars().take_while(|&c| c != '*' && c != '?').collect(),
                    chars: p.chars().collect(),
                })
                .collect(),
        }
    }

    /// Whether any of the patterns matches `name` ([`any`]).
    pub fn any(&self, name: &str) -> bool {
        let mut t: Option<Vec<char>> = None;
        self.each.iter().any(|p| {
            name.starts_with(p.start.as_str())
                && matches_chars(&p.chars, t.get_or_insert_with(|| name.chars().collect()))
        })
    }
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
            assert_eq!(Patterns::new(&[p.to_string()]).any(n), want, "{p} {n}");
        }
    }

    proptest::proptest! {
        /// The prepared set against [`matches`], pattern by pattern, over
        /// patterns and names of a small alphabet (so that they match
        /// often), `*` and `?` anywhere and a letter outside ASCII.
        #[test]
        fn prepared_patterns_match_as_any_does(
            patterns in proptest::collection::vec("[ab/é*?]{0,6}", 0..5),
            names in proptest::collection::vec("[ab/é]{0,7}", 1..8),
        ) {
            let set = Patterns::new(&patterns);
            for n in &names {
                let plain = patterns.iter().any(|p| matches(p, n));
                proptest::prop_assert_eq!(set.any(n), plain, "{:?} {}", &patterns, n);
            }
        }
    }
}
