//! Pictures of poses: SVG stick figures of what the score compares (the
//! landmark bone directions walked with canonical lengths, up = +Y), one
//! panel per pose in a grid of at most [`PER_ROW`] a row, the query first
//! and marked, each group in its own colour (left limbs blue, right limbs
//! red, spine grey, head green: the legend above says so), every match
//! turned onto the query by the turn its distance used, all drawn from one
//! camera: a three-quarter view of the query. A panel's lines are cut to
//! fit it, with the whole text in a tooltip (`<title>`); with `under` the
//! query is drawn in grey beneath a match, so differences show at a
//! glance. Plain SVG text, no system libraries.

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
    /// A pose drawn in grey beneath this one (the query, for an overlay).
    pub under: Option<Directions>,
}

/// Panels per row of the grid.
pub const PER_ROW: usize = 5;

/// `pose` turned onto `query` by the turn the distance uses.
pub fn aligned_onto(query: &Directions, pose: &Directions, weights: &Weights) -> Directions {
    let r = Mat3::from_rotation_y(yaw(query, pose, &direction_weights(weights)));
    pose.map(|d| r * d)
}

/// A stretch of poses turned onto the query's stretch by the one turn
/// that best aligns their first poses (the same turn for every pose, so
/// the stretch keeps its own change of heading). An empty stretch stays
/// empty.
pub fn stretch_onto(
    query: &[Directions],
    stretch: &[Directions],
    weights: &Weights,
) -> Vec<Directions> {
    let (Some(q0), Some(s0)) = (query.first(), stretch.first()) else {
        return stretch.to_vec();
    };
    let r = Mat3::from_rotation_y(yaw(q0, s0, &direction_weights(weights)));
    stretch.iter().map(|d| d.map(|v| r * v)).collect()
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
/// The legend's band above the grid.
const LEGEND_H: f64 = 26.0;
/// The legend's width (six entries): the picture is at least this wide.
const LEGEND_W: f64 = 6.0 * 80.0 + 20.0;
/// Longer label lines keep their end (the file name) behind an ellipsis:
/// 28 characters of 12 px sans-serif fit a 220 px panel with a margin.
const LABEL_CHARS: usize = 28;
/// The grey of the query beneath a match.
const UNDER: &str = "#c8c8c8";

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

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A label line cut to fit its panel (its end kept), escaped.
fn esc(s: &str) -> String {
    let n = s.chars().count();
    let s: String = if n > LABEL_CHARS {
        std::iter::once('…')
            .chain(s.chars().skip(n - (LABEL_CHARS - 1)))
            .collect()
    } else {
        s.to_string()
    };
    xml(&s)
}

/// The polylines of a pose, per group.
fn strokes(pose: &Directions) -> Vec<(usize, Vec<Vec3>)> {
    stick_figure(pose).into_iter().enumerate().collect()
}

/// A group's screen polyline with its mean depth.
type Stroke = (f64, usize, Vec<(f64, f64)>);

/// A panel's lines under its figure: each cut to fit, the whole text in
/// its tooltip, the first in bold.
fn labels(s: &mut String, lines: &[String], cx: f64, y0: f64) {
    for (k, line) in lines.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<text x="{cx:.1}" y="{:.1}" text-anchor="middle"{}><title>{}</title>{}</text>"#,
            y0 + FIGURE_H + 22.0 + 18.0 * k as f64,
            if k == 0 { r#" font-weight="bold""# } else { "" },
            xml(line),
            esc(line)
        );
    }
}

/// The legend above the grid: every group's colour and name.
fn legend(s: &mut String) {
    for (k, g) in Group::ALL.iter().enumerate() {
        let x = 10.0 + 80.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<rect x="{x}" y="9" width="12" height="4" fill="{}"/><text x="{}" y="15" font-size="10">{}</text>"#,
            COLOURS[g.index()],
            x + 16.0,
            g.name().replace('_', " ")
        );
    }
}

/// The panel of figure `i`: its left and top edges.
pub fn panel(i: usize) -> (f64, f64) {
    (
        CELL_W * (i % PER_ROW) as f64,
        LEGEND_H + CELL_H * (i / PER_ROW) as f64,
    )
}

/// The picture's width and height for `n` figures.
pub fn size(n: usize) -> (f64, f64) {
    let n = n.max(1);
    let cols = n.min(PER_ROW);
    let rows = n.div_ceil(PER_ROW);
    (
        (CELL_W * cols as f64).max(LEGEND_W),
        LEGEND_H + CELL_H * rows as f64,
    )
}

/// One pose's strokes, far groups first, in screen coordinates.
fn screen_strokes(pose: &Directions, turn: f32, cx: f64, floor: f64) -> Vec<Stroke> {
    let figure = stick_figure(pose);
    // The lowest point stands on the floor line.
    let lowest = figure.iter().flatten().map(|p| p.y).fold(0.0f32, f32::min) as f64;
    let to_screen = |p: Vec3| {
        let (x, y, z) = project(p, turn);
        (cx + x * SCALE, floor - (y - lowest) * SCALE, z)
    };
    let mut groups: Vec<Stroke> = strokes(pose)
        .into_iter()
        .map(|(g, pts)| {
            let scr: Vec<(f64, f64, f64)> = pts.into_iter().map(to_screen).collect();
            let depth = scr.iter().map(|p| p.2).sum::<f64>() / scr.len() as f64;
            (depth, g, scr.into_iter().map(|p| (p.0, p.1)).collect())
        })
        .collect();
    groups.sort_by(|a, b| a.0.total_cmp(&b.0));
    groups
}

/// The figures in a grid, as an SVG document. The first figure is the
/// query: it sets the camera and is marked; the others are drawn as given
/// (align them first).
pub fn svg(figures: &[Figure]) -> String {
    let (w, h) = size(figures.len());
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">
<rect width="{w}" height="{h}" fill="white"/>"#
    );
    let turn = figures.first().map_or(0.0, |f| camera(&f.pose));
    for (i, f) in figures.iter().enumerate() {
        let (x0, y0) = panel(i);
        let cx = x0 + CELL_W / 2.0;
        let floor = y0 + FIGURE_H - 10.0;
        let _ = writeln!(s, r#"<g class="panel" data-index="{i}">"#);
        if i == 0 {
            // The query's panel, marked.
            let _ = writeln!(
                s,
                r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#f3f6fb" stroke="#9ab" stroke-dasharray="4 3"/>"##,
                x0 + 2.0,
                y0 + 2.0,
                CELL_W - 4.0,
                CELL_H - 4.0
            );
        } else {
            let _ = writeln!(
                s,
                r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#e4e4e4"/>"##,
                x0 + 2.0,
                y0 + 2.0,
                CELL_W - 4.0,
                CELL_H - 4.0
            );
        }
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{floor:.1}" x2="{:.1}" y2="{floor:.1}" stroke="#bbb"/>"##,
            cx - 80.0,
            cx + 80.0
        );
        if let Some(under) = &f.under {
            for (_, _, pts) in screen_strokes(under, turn, cx, floor) {
                let path: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{UNDER}" stroke-width="6" stroke-linecap="round" stroke-linejoin="round" points="{}"/>"#,
                    path.join(" ")
                );
            }
        }
        for (_, g, pts) in screen_strokes(&f.pose, turn, cx, floor) {
            let path: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
            let _ = writeln!(
                s,
                r#"<polyline fill="none" stroke="{}" stroke-width="4" stroke-linecap="round" stroke-linejoin="round" points="{}"><title>{}</title></polyline>"#,
                COLOURS[g],
                path.join(" "),
                Group::ALL[g].name()
            );
        }
        let figure = stick_figure(&f.pose);
        let lowest = figure.iter().flatten().map(|p| p.y).fold(0.0f32, f32::min) as f64;
        let top = *figure[Group::Head.index()].last().expect("a head");
        let (hx, hy, _) = project(top, turn);
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="6" fill="{}"/>"#,
            cx + hx * SCALE,
            floor - (hy - lowest) * SCALE,
            COLOURS[Group::Head.index()]
        );
        labels(&mut s, &f.label, cx, y0);
        s.push_str("</g>\n");
    }
    legend(&mut s);
    s.push_str("</svg>\n");
    s
}

/// A stretch of motion to draw: its poses in time order (turned onto the
/// query's first pose), drawn over `seconds`, looping.
pub struct Animated {
    pub poses: Vec<Directions>,
    pub label: Vec<String>,
}

/// Stretches as animated figures (SVG animation of each stroke's points,
/// looping every `seconds`), in the grid [`svg`] uses, the query first.
/// Each panel stands its figure on the lowest point of its whole stretch,
/// so the floor does not jump.
pub fn animated_svg(figures: &[Animated], seconds: f64) -> String {
    let (w, h) = size(figures.len());
    let dur = seconds.max(0.1);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">
<rect width="{w}" height="{h}" fill="white"/>"#
    );
    let turn = figures
        .first()
        .and_then(|f| f.poses.first())
        .map_or(0.0, camera);
    for (i, f) in figures.iter().enumerate() {
        let (x0, y0) = panel(i);
        let cx = x0 + CELL_W / 2.0;
        let floor = y0 + FIGURE_H - 10.0;
        let _ = writeln!(s, r#"<g class="panel" data-index="{i}">"#);
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{}" stroke="#ccc"/>"##,
            x0 + 2.0,
            y0 + 2.0,
            CELL_W - 4.0,
            CELL_H - 4.0,
            if i == 0 { "#f3f6fb" } else { "none" }
        );
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{floor:.1}" x2="{:.1}" y2="{floor:.1}" stroke="#bbb"/>"##,
            cx - 80.0,
            cx + 80.0
        );
        let figs: Vec<_> = f.poses.iter().map(stick_figure).collect();
        let lowest = figs
            .iter()
            .flatten()
            .flatten()
            .map(|p| p.y)
            .fold(0.0f32, f32::min) as f64;
        let to_screen = |p: Vec3| {
            let (x, y, _) = project(p, turn);
            (cx + x * SCALE, floor - (y - lowest) * SCALE)
        };
        let frame_points = |g: usize, k: usize| -> String {
            figs[k][g]
                .iter()
                .map(|&p| {
                    let (x, y) = to_screen(p);
                    format!("{x:.1},{y:.1}")
                })
                .collect::<Vec<_>>()
                .join(" ")
        };
        if !figs.is_empty() {
            for (g, colour) in COLOURS.iter().enumerate() {
                let values: Vec<String> = (0..figs.len()).map(|k| frame_points(g, k)).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{colour}" stroke-width="4" stroke-linecap="round" stroke-linejoin="round" points="{}"><title>{}</title><animate attributeName="points" values="{}" dur="{dur:.3}s" repeatCount="indefinite"/></polyline>"#,
                    values[0],
                    Group::ALL[g].name(),
                    values.join(";")
                );
            }
        }
        labels(&mut s, &f.label, cx, y0);
        s.push_str("</g>\n");
    }
    legend(&mut s);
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
            under: None,
        };
        let s = svg(&[f("query"), f("1. a.bvh")]);
        assert_eq!(s.matches("<polyline").count(), 12);
        assert!(s.contains("1. a.bvh") && s.contains("similarity 0.99 &lt;&amp;&gt;"));
        for c in COLOURS {
            assert!(s.contains(c), "{c}");
        }
    }

    /// Each panel's `<g>`: its index and text.
    fn panels(s: &str) -> Vec<(usize, &str)> {
        s.split(r#"<g class="panel" data-index=""#)
            .skip(1)
            .map(|p| {
                let (i, rest) = p.split_once('"').unwrap();
                (i.parse().unwrap(), rest.split("</g>").next().unwrap())
            })
            .collect()
    }

    #[test]
    fn panels_form_a_grid_and_keep_their_strokes_and_labels_inside() {
        let long = "a/very/long/folder/name/of/a/library/with/a_take_name_that_goes_on.bvh";
        let figs: Vec<Figure> = (0..12)
            .map(|i| Figure {
                // Poses that reach out: arms and legs far from the body.
                pose: std::array::from_fn(|k| {
                    Vec3::new(
                        ((k + i) as f32).sin(),
                        ((k * 3) as f32).cos(),
                        (k as f32).sin(),
                    )
                    .normalize()
                }),
                label: vec![
                    format!("{i}. {long}"),
                    "frame 10 (0.33 s)".into(),
                    "similarity 0.999".into(),
                ],
                under: (i > 0).then(pose),
            })
            .collect();
        let s = svg(&figs);
        let (w, h) = size(12);
        assert_eq!((w, h), (5.0 * CELL_W, LEGEND_H + 3.0 * CELL_H));
        let p = panels(&s);
        assert_eq!(p.len(), 12);
        for (i, body) in p {
            let (x0, y0) = panel(i);
            // Every stroke point inside the panel: no figure reaches into
            // a neighbour (the canonical lengths keep a walk of unit
            // directions within a cell).
            for poly in body.split("points=\"").skip(1) {
                for pt in poly.split('"').next().unwrap().split(' ') {
                    let (x, y) = pt.split_once(',').unwrap();
                    let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
                    assert!(
                        x >= x0 && x <= x0 + CELL_W,
                        "panel {i}: x {x} outside {x0}.."
                    );
                    assert!(
                        y >= y0 && y <= y0 + FIGURE_H,
                        "panel {i}: y {y} outside {y0}.."
                    );
                }
            }
            // Labels: cut to fit (at most 7 px a character at 12 px), the
            // whole text in the tooltip.
            for t in body.split("<text").skip(1) {
                let shown = t
                    .split("</title>")
                    .nth(1)
                    .unwrap()
                    .split("</text>")
                    .next()
                    .unwrap();
                assert!(shown.chars().count() <= LABEL_CHARS, "{shown}");
                assert!(7.0 * shown.chars().count() as f64 <= CELL_W - 8.0);
            }
            assert!(body.contains(&format!("<title>{i}. {long}</title>")));
            // The overlay: the query in grey beneath every match.
            assert_eq!(body.contains(UNDER), i > 0, "panel {i}");
        }
        // The legend names every group, inside the picture.
        for g in Group::ALL {
            assert!(
                s.contains(&format!(">{}</text>", g.name().replace('_', " "))),
                "{g:?}"
            );
        }
        assert!(10.0 + 80.0 * 5.0 + 16.0 + 60.0 <= w);
        // One figure alone still holds the whole legend.
        assert!(size(1).0 >= LEGEND_W);
    }

    #[test]
    fn a_stretch_is_an_animated_figure_with_a_value_per_pose() {
        let poses: Vec<Directions> = (0..5)
            .map(|t| {
                let r = Mat3::from_rotation_x(0.1 * t as f32);
                pose().map(|d| r * d)
            })
            .collect();
        let f = |l: &str| Animated {
            poses: poses.clone(),
            label: vec![l.into()],
        };
        let s = animated_svg(&[f("query"), f("1. a.bvh")], 2.0);
        assert_eq!(s.matches("<animate ").count(), 12);
        assert_eq!(s.matches(r#"dur="2.000s""#).count(), 12);
        // Five poses: five point lists per stroke, and they move.
        let values = s
            .split(r#"values=""#)
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let lists: Vec<&str> = values.split(';').collect();
        assert_eq!(lists.len(), 5);
        assert_ne!(lists[0], lists[4]);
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

    #[test]
    fn a_stretch_is_turned_by_its_first_pose_as_a_whole() {
        let a = pose();
        // The query turns by 0.2 rad per pose; the stored stretch is the
        // same motion turned by 0.9 rad more.
        let query: Vec<Directions> = (0..4)
            .map(|j| a.map(|d| Mat3::from_rotation_y(0.2 * j as f32) * d))
            .collect();
        let stored: Vec<Directions> = query
            .iter()
            .map(|p| p.map(|d| Mat3::from_rotation_y(0.9) * d))
            .collect();
        let back = stretch_onto(&query, &stored, &Weights::default());
        assert_eq!(back.len(), 4);
        for (p, q) in query.iter().zip(&back) {
            for (x, y) in p.iter().zip(q) {
                assert!(x.distance(*y) < 1e-4);
            }
        }
        // One turn for all: a stretch whose later poses turn differently
        // keeps that difference.
        let mut odd = stored.clone();
        odd[3] = odd[3].map(|d| Mat3::from_rotation_y(0.5) * d);
        let back = stretch_onto(&query, &odd, &Weights::default());
        assert!(back[0][0].distance(query[0][0]) < 1e-4);
        assert!(back[3][0].distance(query[3][0]) > 1e-2);
        assert!(stretch_onto(&query, &[], &Weights::default()).is_empty());
    }
}
