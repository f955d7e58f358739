use super::*;

fn p(s: &str) -> Result<Bvh, ParseError> {
    parse(s.as_bytes(), Path::new("t.bvh"))
}

const SMALL: &str = "HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT mixamorig:Left.Up-Leg
\t{
\t\tOFFSET 1 -2 0.5
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -3 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 4 5 6 7 8 9
-1 -2.5e-3 3E2 0 0 0 1.5 .5 -0.
";

fn err(s: &str) -> ParseError {
    p(s).expect_err("must be refused")
}

#[test]
fn parses_a_small_file() {
    let b = p(SMALL).unwrap();
    let h = &b.hierarchy;
    assert_eq!(h.nodes.len(), 3);
    assert_eq!(h.joint_count(), 2);
    assert_eq!(h.channel_count, 9);
    assert_eq!(h.nodes[1].name, "mixamorig:Left.Up-Leg");
    assert_eq!(h.nodes[1].parent, Some(0));
    assert_eq!(h.nodes[1].first_channel, 6);
    assert_eq!(h.nodes[2].name, "mixamorig:Left.Up-Leg End");
    assert!(h.nodes[2].end_site);
    assert_eq!(h.nodes[2].offset, [0.0, -3.0, 0.0]);
    assert_eq!(
        h.nodes[1].channels,
        vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
    );
    let m = &b.motion;
    assert_eq!(m.frame_count, 2);
    assert!((m.frame_time - 0.0333333).abs() < 1e-12);
    assert_eq!(
        m.frame(1),
        &[-1.0, -2.5e-3, 300.0, 0.0, 0.0, 0.0, 1.5, 0.5, -0.0]
    );
}

#[test]
fn line_ends_tabs_blank_lines_and_no_final_newline() {
    let crlf = SMALL.replace('\n', "\r\n");
    let mixed: String = SMALL
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i % 2 == 0 {
                format!("{l}\r\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let lone_cr = SMALL.replace('\n', "\r");
    let spaced = SMALL
        .replace("MOTION\n", "MOTION\n\n  \t\n")
        .replace("Frames: 2", "Frames:\t2")
        .replace("Frame Time: 0.0333333", "Frame Time:   \t0.0333333")
        .replace("\t\t}\n\t}", "\n\t\t}\n\n\t}");
    let no_final = SMALL.trim_end().to_string();
    let bom = format!("\u{feff}{SMALL}");
    let want = p(SMALL).unwrap();
    for (what, text) in [
        ("crlf", crlf),
        ("mixed", mixed),
        ("lone cr", lone_cr),
        ("spaced", spaced),
        ("no final newline", no_final),
        ("bom", bom),
    ] {
        let got = p(&text).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(got.motion, want.motion, "{what}");
        assert_eq!(
            got.hierarchy.nodes.len(),
            want.hierarchy.nodes.len(),
            "{what}"
        );
    }
}

#[test]
fn keyword_variants() {
    // `End site`, braces on the keyword line, lower-case keywords, `} }`.
    let text = SMALL
        .replace("End Site\n\t\t{", "End site {")
        .replace("ROOT Hips\n{", "root Hips {")
        .replace("\t\t}\n\t}\n}", "\t\t} }\n}");
    let b = p(&text).unwrap();
    assert_eq!(b.hierarchy.nodes.len(), 3);
    assert!(b.hierarchy.nodes[2].end_site);
}

#[test]
fn rotations_before_positions_and_any_channel_count() {
    let text = "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition\n JOINT a\n {\n  OFFSET 0 1 0\n  CHANNELS 0\n  JOINT b\n  {\n   OFFSET 0 1 0\n   CHANNELS 1 Yposition\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 1\n1 2 3 4 5 6 7\n";
    let b = p(text).unwrap();
    assert_eq!(b.hierarchy.channel_count, 7);
    assert_eq!(b.hierarchy.nodes[1].channels.len(), 0);
    assert_eq!(b.hierarchy.nodes[2].first_channel, 6);
}

#[test]
fn several_roots() {
    let text = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xposition\n}\nROOT b\n{\n OFFSET 0 0 0\n CHANNELS 1 Xposition\n}\nMOTION\nFrames: 1\nFrame Time: 1\n1 2\n";
    let b = p(text).unwrap();
    assert_eq!(b.hierarchy.nodes[1].parent, None);
}

fn assert_err(text: &str, line: usize, needle: &str) {
    let e = err(text);
    assert_eq!(e.line, line, "{e}");
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!("t.bvh:{line}: ")) || line == 0,
        "{msg}"
    );
    assert!(msg.contains(needle), "`{msg}` lacks `{needle}`");
}

#[test]
fn malformed_input_names_the_line_and_what_was_expected() {
    assert_err("", 0, "empty");
    assert_err("  \n\t\r\n", 0, "empty");
    assert_err("HIERARCH\n", 1, "HIERARCHY");
    // Truncated in the hierarchy.
    let cut = &SMALL[..SMALL.find("End Site").unwrap()];
    assert_err(cut, 10, "ends too early");
    // Truncated mid-frame: the last line has too few values.
    let mid = &SMALL[..SMALL.len() - 8];
    assert_err(mid, 20, "has 7 values; the hierarchy's channels expect 9");
    // Too many values.
    assert_err(&SMALL.replace("7 8 9", "7 8 9 10"), 19, "has 10 values");
    // Frame count mismatch, both ways.
    assert_err(
        &SMALL.replace("Frames: 2", "Frames: 3"),
        17,
        "declares 3 frames but the file has 2",
    );
    assert_err(
        &SMALL.replace("Frames: 2", "Frames: 1"),
        17,
        "declares 1 frames but the file has 2",
    );
    assert_err(
        &SMALL.replace("Frames: 2", "Frames: -4"),
        17,
        "whole number",
    );
    assert_err(
        &SMALL.replace("Frames: 2", "Frames: lots"),
        17,
        "whole number",
    );
    // NaN / inf / overflow.
    assert_err(
        &SMALL.replace("7 8 9", "7 nan 9"),
        19,
        "not a finite number",
    );
    assert_err(
        &SMALL.replace("7 8 9", "7 -inf 9"),
        19,
        "not a finite number",
    );
    assert_err(
        &SMALL.replace("7 8 9", "7 1e999 9"),
        19,
        "not a finite number",
    );
    assert_err(
        &SMALL.replace("7 8 9", "7 8,5 9"),
        19,
        "expected a number, found `8,5`",
    );
    assert_err(
        &SMALL.replace("OFFSET 1 -2 0.5", "OFFSET 1 nan 0.5"),
        8,
        "not a finite number",
    );
    // Unknown keyword / channel, bad channel counts.
    assert_err(
        &SMALL.replace("\tOFFSET 0 0 0", "\tOFFSETS 0 0 0"),
        4,
        "expected JOINT, End Site, OFFSET, CHANNELS or `}`",
    );
    assert_err(
        &SMALL.replace(
            "Zrotation Yrotation Xrotation",
            "Zrotation Yrotation Wrotation",
        ),
        9,
        "unknown channel `Wrotation`",
    );
    assert_err(
        &SMALL.replace("CHANNELS 3 Zrotation", "CHANNELS 9 Zrotation"),
        9,
        "9 channels",
    );
    assert_err(
        &SMALL.replace("CHANNELS 3 Zrotation", "CHANNELS 2 Zrotation"),
        9,
        "declares 2 channels but lists 3",
    );
    assert_err(
        &SMALL.replace(
            "Zrotation Yrotation Xrotation",
            "Zrotation Yrotation Zrotation",
        ),
        9,
        "listed twice",
    );
    assert_err(
        &SMALL.replace("OFFSET 1 -2 0.5", "OFFSET 1 -2"),
        8,
        "3 numbers after OFFSET",
    );
    // Unbalanced braces.
    assert_err(
        &SMALL.replace("}\nMOTION", "}\n}\nMOTION"),
        16,
        "unbalanced",
    );
    assert_err(
        &SMALL.replace("\t}\n}\nMOTION", "\t}\nMOTION"),
        15,
        "to close `Hips`",
    );
    // Frame time.
    assert_err(
        &SMALL.replace("Frame Time: 0.0333333", "Frame Time: 0"),
        18,
        "positive number",
    );
    assert_err(
        &SMALL.replace("Frame Time: 0.0333333", "Frame Time: -1"),
        18,
        "positive number",
    );
}

#[test]
fn non_utf8_text_is_refused_with_a_hint() {
    let mut latin1 = SMALL.as_bytes().to_vec();
    let at = SMALL.find("Hips").unwrap();
    latin1[at + 1] = 0xE9; // "Hips" -> "H\xe9ps"
    let e = parse(&latin1, Path::new("t.bvh")).unwrap_err();
    assert_eq!(e.line, 2);
    assert!(e.to_string().contains("not valid UTF-8"), "{e}");
    let utf16: Vec<u8> = SMALL.encode_utf16().flat_map(|u| u.to_le_bytes()).collect();
    let e = parse(&utf16, Path::new("t.bvh")).unwrap_err();
    assert!(e.to_string().contains("UTF-16"), "{e}");
    // Binary garbage in the frame data.
    let mut bin = SMALL.as_bytes().to_vec();
    let at = SMALL.find("7 8 9").unwrap();
    bin[at] = 0xFF;
    let e = parse(&bin, Path::new("t.bvh")).unwrap_err();
    assert_eq!(e.line, 19);
}

#[test]
fn limits_are_errors_not_crashes() {
    let deep = {
        let mut s = String::from(
            "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n",
        );
        for i in 0..(MAX_DEPTH + 5) {
            s.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n"));
        }
        s
    };
    assert!(err(&deep).to_string().contains("deeper"));
    let long = SMALL.replace("Hips", &"x".repeat(MAX_NAME_LEN + 1));
    assert!(err(&long).to_string().contains("bytes long"));
}

#[test]
fn a_lying_frame_count_does_not_allocate() {
    // 10^15 frames declared, none present: a clean error, no huge allocation.
    let e = err(&SMALL.replace("Frames: 2", "Frames: 1000000000000000"));
    assert!(
        e.to_string().contains("declares 1000000000000000 frames"),
        "{e}"
    );
}

#[test]
fn writer_round_trips_value_for_value() {
    let b = p(SMALL).unwrap();
    let text = write::to_string(&b);
    let back = p(&text).unwrap();
    assert_eq!(back.motion, b.motion);
    for (x, y) in back.hierarchy.nodes.iter().zip(&b.hierarchy.nodes) {
        assert_eq!(
            (&x.name, x.parent, x.offset, &x.channels),
            (&y.name, y.parent, y.offset, &y.channels)
        );
    }
}

mod frame_scan {
    use super::super::{Tokens, blanks64, scan_frames_with, scan_line_fast};
    use proptest::prelude::*;

    /// Tokens real files hold, ones the number parser's fast path leaves to
    /// `parse_f64` (exponents, a plus sign, long fractions), and ones only
    /// the careful scan may read: stray bytes, vertical tabs, non-finite
    /// words.
    fn token() -> impl Strategy<Value = String> {
        prop_oneof![
            6 => any::<f32>().prop_filter("finite", |x| x.is_finite()).prop_map(|x| format!("{x}")),
            4 => (-400.0f64..400.0).prop_map(|x| format!("{x:.6}")),
            2 => (-400.0f32..400.0).prop_map(|x| format!("{x:.4}")),
            1 => any::<f64>().prop_filter("finite", |x| x.is_finite()).prop_map(|x| format!("{x:e}")),
            1 => "-?[0-9]{0,3}\\.?[0-9]{0,25}",
            2 => prop::sample::select(vec![
                "+3", "nan", "-inf", "1e400", "1.5\u{b}2", "-3.25\u{c}", "7\u{b}", "\u{c}", "abc",
                "1,5", "-", ".", "5.", ".5", "-0", "0x10", "\u{e9}",
            ])
            .prop_map(str::to_string),
        ]
    }

    /// Frame lines of about `stride` tokens (sometimes one more or fewer,
    /// sometimes blank), joined by spaces and tabs, ended by \n, \r\n or
    /// \r, the last sometimes unterminated.
    fn frames_text(stride: usize) -> impl Strategy<Value = String> {
        let line = (
            prop::collection::vec((token(), "[ \t]{1,3}"), 0..=stride + 1),
            "[ \t]{0,2}",
            prop::sample::select(vec!["\n", "\r\n", "\r", "\n\n"]),
            0u8..8,
        )
            .prop_map(move |(toks, lead, end, odd)| {
                // Most lines have the right count, so the scan gets past them.
                let keep = if odd == 0 {
                    toks.len()
                } else {
                    toks.len().min(stride)
                };
                let mut s = lead;
                for (t, sep) in toks.iter().take(keep) {
                    s.push_str(t);
                    s.push_str(sep);
                }
                s + end
            });
        (prop::collection::vec(line, 1..6), any::<bool>()).prop_map(|(lines, cut)| {
            let mut s = lines.concat();
            if cut {
                s.pop();
            }
            s
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn the_fast_scan_is_the_token_by_token_scan(
            (stride, text) in (1usize..40).prop_flat_map(|k| (Just(k), frames_text(k))),
            before in 0usize..50,
        ) {
            let (mut fast, mut slow) = (Vec::new(), Vec::new());
            let a = scan_frames_with(text.as_bytes(), before, stride, &mut fast, true);
            let b = scan_frames_with(text.as_bytes(), before, stride, &mut slow, false);
            prop_assert_eq!(&a, &b, "{:?}", text);
            if a.is_ok() {
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                prop_assert_eq!(bits(&fast), bits(&slow), "{:?}", text);
            }
        }

        #[test]
        fn blanks64_marks_spaces_tabs_and_the_padding(bytes in prop::collection::vec(
            prop::sample::select(vec![b' ', b'\t', b'1', b'.', 0x0b, 0xe9]), 0..=64,
        )) {
            let want = (0..64).fold(0u64, |m, j| match bytes.get(j) {
                Some(b' ' | b'\t') | None => m | 1 << j,
                _ => m,
            });
            prop_assert_eq!(blanks64(&bytes), want);
        }
    }

    #[test]
    fn real_lines_take_the_fast_path() {
        // Declining every line would pass the test above; the lines real
        // files hold must not be declined.
        let mut tokens = Tokens::default();
        let mut values = Vec::new();
        let line = b"-298.01697 15.11808 -78.61767 1.0946751\t-2.054656 0.000000 0 -0 5. .5 123456789.1234";
        assert_eq!(scan_line_fast(line, 11, &mut values, &mut tokens), Some(11));
        assert_eq!(values[0], -298.01697);
        assert_eq!(values[10], 123456789.1234);
        let long = "12.345678 ".repeat(30);
        values.clear();
        assert_eq!(
            scan_line_fast(long.as_bytes(), 30, &mut values, &mut tokens),
            Some(30)
        );
        assert!(values.iter().all(|&v| v == 12.345678));
        // A token off the fast path (an exponent, more than 22 digits after
        // the point, as real files write tiny values) is read alone by
        // parse_f64, the rest of its line staying on the fast path.
        values.clear();
        assert_eq!(
            scan_line_fast(
                b"1 2e-3 -0.00000000000000030251663",
                3,
                &mut values,
                &mut tokens
            ),
            Some(3)
        );
        assert_eq!(values, [1.0, 2e-3, -0.00000000000000030251663]);
        // Not finite as f32, and a token the number parser stops inside of
        // (a vertical tab is not a blank here): the careful way, which
        // words the error.
        assert_eq!(scan_line_fast(b"1 1e39", 2, &mut values, &mut tokens), None);
        assert_eq!(
            scan_line_fast(b"1 1.5\x0b2", 2, &mut values, &mut tokens),
            None
        );
        assert_eq!(
            scan_line_fast(b"1 1.5\x0b", 2, &mut values, &mut tokens),
            None
        );
    }
}
