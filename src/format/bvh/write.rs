//! BVH text out: the inverse of the reader, value for value.
//!
//! Numbers are written in Rust's shortest round-trip form (`{}`), so reading
//! the text back gives exactly the stored `f32` frame values and `f64`
//! offsets.

use super::{Bvh, Hierarchy, Motion};
use std::fmt::Write;

/// Writes a whole file.
pub fn to_string(bvh: &Bvh) -> String {
    let mut s = String::new();
    write_hierarchy(&bvh.hierarchy, &mut s);
    write_motion(&bvh.motion, &mut s);
    s
}

fn write_hierarchy(h: &Hierarchy, s: &mut String) {
    s.push_str("HIERARCHY\n");
    let children = h.children();
    // Iterative depth-first walk (nesting may be deep): (node, entered?).
    let roots: Vec<usize> = (0..h.nodes.len())
        .filter(|&i| h.nodes[i].parent.is_none())
        .collect();
    let mut stack: Vec<(usize, bool)> = roots.iter().rev().map(|&r| (r, false)).collect();
    let mut depth = 0usize;
    while let Some((i, entered)) = stack.pop() {
        let n = &h.nodes[i];
        if entered {
            depth -= 1;
            let _ = writeln!(s, "{}}}", "\t".repeat(depth));
            continue;
        }
        let ind = "\t".repeat(depth);
        if n.end_site {
            let _ = writeln!(s, "{ind}End Site");
        } else if n.parent.is_none() {
            let _ = writeln!(s, "{ind}ROOT {}", n.name);
        } else {
            let _ = writeln!(s, "{ind}JOINT {}", n.name);
        }
        let _ = writeln!(s, "{ind}{{");
        let _ = writeln!(
            s,
            "{ind}\tOFFSET {} {} {}",
            n.offset[0], n.offset[1], n.offset[2]
        );
        if !n.end_site {
            let _ = write!(s, "{ind}\tCHANNELS {}", n.channels.len());
            for c in &n.channels {
                let _ = write!(s, " {}", c.name());
            }
            s.push('\n');
        }
        depth += 1;
        stack.push((i, true));
        for &c in children[i].iter().rev() {
            stack.push((c, false));
        }
    }
}

fn write_motion(m: &Motion, s: &mut String) {
    let _ = writeln!(
        s,
        "MOTION\nFrames: {}\nFrame Time: {}",
        m.frame_count, m.frame_time
    );
    for f in 0..m.frame_count {
        let frame = m.frame(f);
        for (k, v) in frame.iter().enumerate() {
            if k > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{v}");
        }
        s.push('\n');
    }
}
