//! Pictures of poses: SVG stick figures of the canonical clouds the score
//! compares (38 points, canonical proportions, up = +Y), one figure per pose
//! in a row, each group in its own colour (left limbs blue, right limbs red),
//! every match turned and shifted onto the query by the alignment the
//! distance used, all drawn from one camera: a three-quarter view of the
//! query. Plain SVG text, no system libraries.

use crate::descriptor::{POINTS, layout_offsets};
use crate::index::HIPS;
use crate::skeleton::Group;
use glam::Vec3;
use std::fmt::Write;

/// One pose to draw and the lines under it.
pub struct Figure {
    /// A canonical cloud (`POINTS` points, the layout of `rebuild`).
    pub cloud: Vec<Vec3>,
    pub label: Vec<String>,
}

/// Colour of each group (by `Group::index`).
const COLOURS: [&str; 6] = [
    "#1f5fd6", // left leg: blue
    "#d62728", // right leg: red
    "#4fa3f7", // left arm: light blue
    "#ff7f50", // right arm: coral
    "#444444", // spine
    "#2ca02c", // head
];

const CELL_W: f64 = 220.0;
const CELL_H: f64 = 330.0;
const FIGURE_H: f64 = 250.0;
const SCALE: f64 = 220.0;
/// Longer label lines keep their end (the file name) behind an ellipsis.
const LABEL_CHARS: usize = 32;

/// The camera: a turn about +Y putting the query's hip line 30 degrees off
/// the picture plane, so that left and right stay apart.
fn camera(query: &[Vec3]) -> f32 {
    let h = query[HIPS.0] - query[HIPS.1];
    let heading = h.z.atan2(h.x);
    heading + 30f32.to_radians()
}

fn project(p: Vec3, turn: f32) -> (f64, f64, f64) {
    let (s, c) = turn.sin_cos();
    let x = p.x * c + p.z * s;
    let z = -p.x * s + p.z * c;
    (x as f64, p.y as f64, z as f64)
}

fn esc(s: &str) -> String {
    let n = s.chars().count();
    let s: String = if n > LABEL_CHARS {
        std::iter::once('…')
            .chain(s.chars().skip(n - (LABEL_CHARS - 1)))
            .collect()
    } else {
        s.to_string()
    };
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The polylines of a cloud: each group from where it hangs (legs and spine
/// from the pelvis, arms and head from the top of the spine).
fn strokes(cloud: &[Vec3]) -> Vec<(usize, Vec<Vec3>)> {
    let off = layout_offsets();
    let pelvis = Vec3::ZERO;
    let chest = cloud[off[Group::Spine.index() + 1] - 1];
    (0..6)
        .map(|g| {
            let start = if g == Group::LeftArm.index()
                || g == Group::RightArm.index()
                || g == Group::Head.index()
            {
                chest
            } else {
                pelvis
            };
            let mut pts = vec![start];
            pts.extend_from_slice(&cloud[off[g]..off[g + 1]]);
            (g, pts)
        })
        .collect()
}

/// A group's screen polyline with its mean depth.
type Stroke = (f64, usize, Vec<(f64, f64)>);

/// The figures in a row, as an SVG document. The first figure sets the
/// camera; the others are drawn as given (align them first).
pub fn svg(figures: &[Figure]) -> String {
    let n = figures.len().max(1);
    let w = CELL_W * n as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{CELL_H}" viewBox="0 0 {w} {CELL_H}" font-family="sans-serif" font-size="12">
<rect width="{w}" height="{CELL_H}" fill="white"/>"#
    );
    let turn = figures
        .first()
        .filter(|f| f.cloud.len() == POINTS)
        .map_or(0.0, |f| camera(&f.cloud));
    for (i, f) in figures.iter().enumerate() {
        let cx = CELL_W * (i as f64 + 0.5);
        let floor = FIGURE_H - 10.0;
        if i > 0 {
            let _ = writeln!(
                s,
                r##"<line x1="{:.1}" y1="10" x2="{:.1}" y2="{}" stroke="#ddd"/>"##,
                CELL_W * i as f64,
                CELL_W * i as f64,
                CELL_H - 10.0
            );
        }
        if f.cloud.len() == POINTS {
            // The lowest point stands on the floor line.
            let lowest = f.cloud.iter().map(|p| p.y).fold(0.0f32, f32::min) as f64;
            let to_screen = |p: Vec3| {
                let (x, y, z) = project(p, turn);
                (cx + x * SCALE, floor - (y - lowest) * SCALE, z)
            };
            let _ = writeln!(
                s,
                r##"<line x1="{:.1}" y1="{floor}" x2="{:.1}" y2="{floor}" stroke="#bbb"/>"##,
                cx - 80.0,
                cx + 80.0
            );
            // Far groups first.
            let mut groups: Vec<Stroke> = strokes(&f.cloud)
                .into_iter()
                .map(|(g, pts)| {
                    let scr: Vec<(f64, f64, f64)> = pts.into_iter().map(to_screen).collect();
                    let depth = scr.iter().map(|p| p.2).sum::<f64>() / scr.len() as f64;
                    (depth, g, scr.into_iter().map(|p| (p.0, p.1)).collect())
                })
                .collect();
            groups.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, g, pts) in groups {
                let path: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{}" stroke-width="4" stroke-linecap="round" stroke-linejoin="round" points="{}"><title>{}</title></polyline>"#,
                    COLOURS[g],
                    path.join(" "),
                    Group::ALL[g].name()
                );
            }
            let (hx, hy, _) = to_screen(f.cloud[layout_offsets()[Group::Head.index() + 1] - 1]);
            let _ = writeln!(
                s,
                r#"<circle cx="{hx:.1}" cy="{hy:.1}" r="6" fill="{}"/>"#,
                COLOURS[Group::Head.index()]
            );
        }
        for (k, line) in f.label.iter().enumerate() {
            let _ = writeln!(
                s,
                r#"<text x="{cx:.1}" y="{:.1}" text-anchor="middle"{}>{}</text>"#,
                FIGURE_H + 22.0 + 18.0 * k as f64,
                if k == 0 { r#" font-weight="bold""# } else { "" },
                esc(line)
            );
        }
    }
    // A legend.
    let legend = [
        ("left leg", 0),
        ("right leg", 1),
        ("left arm", 2),
        ("right arm", 3),
    ];
    for (k, (name, g)) in legend.iter().enumerate() {
        let x = 10.0 + 80.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<rect x="{x}" y="8" width="12" height="4" fill="{}"/><text x="{}" y="14" font-size="10">{name}</text>"#,
            COLOURS[*g],
            x + 16.0
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::{Weights, YawTransform, align_global};
    use crate::descriptor::rebuild;

    fn pose() -> Vec<Vec3> {
        let dirs: Vec<Vec3> = (0..POINTS)
            .map(|i| Vec3::new((i as f32 * 0.7).sin(), -1.0, (i as f32 * 0.3).cos()).normalize())
            .collect();
        rebuild(&dirs).points
    }

    #[test]
    fn a_picture_has_a_stroke_per_group_and_the_labels() {
        let f = |l: &str| Figure {
            cloud: pose(),
            label: vec![l.into(), "similarity 0.99 <&>".into()],
        };
        let s = svg(&[f("query"), f("1. a.bvh")]);
        assert_eq!(s.matches("<polyline").count(), 12);
        assert!(s.contains("1. a.bvh") && s.contains("similarity 0.99 &lt;&amp;&gt;"));
        for c in COLOURS {
            assert!(s.contains(c), "{c}");
        }
    }

    #[test]
    fn the_drawing_alignment_undoes_a_turn_and_a_shift() {
        let a = pose();
        let t = YawTransform {
            theta: 0.9,
            x0: 0.3,
            z0: -0.2,
        };
        let b: Vec<Vec3> = a.iter().map(|&p| t.apply(p)).collect();
        let back = align_global(&a, &b, &layout_offsets(), &Weights::default());
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(back.apply(*q)) < 1e-4);
        }
    }
}
