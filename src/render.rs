//! Pictures of poses: SVG stick figures of what the score compares (the
//! landmark bone directions walked with canonical lengths, up = +Y), one
//! figure per pose in a row, each group in its own colour (left limbs blue,
//! right limbs red), every match turned onto the query by the turn its
//! distance used, all drawn from one camera: a three-quarter view of the
//! query. Plain SVG text, no system libraries.

use crate::align::{Weights, direction_weights, yaw};
use crate::descriptor::{Directions, HIP_LINE, stick_figure};
use crate::skeleton::Group;
use glam::{Mat3, Vec3};
use std::fmt::Write;

/// One pose to draw and the lines under it.
pub struct Figure {
    /// The pose (turn it onto the first figure with [`aligned_onto`]).
    pub pose: Directions,
    pub label: Vec<String>,
}

/// `pose` turned onto `query` by the turn the distance uses.
pub fn aligned_onto(query: &Directions, pose: &Directions, weights: &Weights) -> Directions {
    let r = Mat3::from_rotation_y(yaw(query, pose, &direction_weights(weights)));
    pose.map(|d| r * d)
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
fn camera(query: &Directions) -> f32 {
    let h = query[HIP_LINE];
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

/// The polylines of a pose, per group.
fn strokes(pose: &Directions) -> Vec<(usize, Vec<Vec3>)> {
    stick_figure(pose).into_iter().enumerate().collect()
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
    let turn = figures.first().map_or(0.0, |f| camera(&f.pose));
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
        {
            let figure = stick_figure(&f.pose);
            // The lowest point stands on the floor line.
            let lowest = figure.iter().flatten().map(|p| p.y).fold(0.0f32, f32::min) as f64;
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
            let mut groups: Vec<Stroke> = strokes(&f.pose)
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
            let top = *figure[Group::Head.index()].last().expect("a head");
            let (hx, hy, _) = to_screen(top);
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

    fn pose() -> Directions {
        std::array::from_fn(|i| {
            Vec3::new((i as f32 * 0.7).sin(), -1.0, (i as f32 * 0.3).cos()).normalize()
        })
    }

    #[test]
    fn a_picture_has_a_stroke_per_group_and_the_labels() {
        let f = |l: &str| Figure {
            pose: pose(),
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
    fn the_drawing_alignment_undoes_a_turn() {
        let a = pose();
        let r = Mat3::from_rotation_y(0.9);
        let b = a.map(|d| r * d);
        let back = aligned_onto(&a, &b, &Weights::default());
        for (p, q) in a.iter().zip(&back) {
            assert!(p.distance(*q) < 1e-4);
        }
    }
}
