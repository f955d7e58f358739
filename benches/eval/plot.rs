//! Small SVG charts (no dependencies): lines on linear or log axes, and
//! grouped bars.

use std::fmt::Write;

const W: f64 = 640.0;
const H: f64 = 400.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 170.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 55.0;

/// Colours of successive series.
pub const COLOURS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b",
];

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

pub struct Axis {
    pub label: String,
    pub log: bool,
    /// Fixed range, else from the data.
    pub range: Option<(f64, f64)>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn header(title: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">
<rect width="{W}" height="{H}" fill="white"/>
<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>
"#,
        (LEFT + W - RIGHT) / 2.0,
        esc(title)
    );
    s
}

/// Tick values of an axis over `lo..hi`.
fn ticks(lo: f64, hi: f64, log: bool) -> Vec<f64> {
    if log {
        let mut v = Vec::new();
        let mut e = lo.log10().floor() as i32;
        while 10f64.powi(e) <= hi * 1.0001 {
            for m in [1.0, 2.0, 5.0] {
                let t = m * 10f64.powi(e);
                if t >= lo * 0.9999 && t <= hi * 1.0001 {
                    v.push(t);
                }
            }
            e += 1;
        }
        v
    } else {
        let span = (hi - lo).max(1e-12);
        let raw = span / 5.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 2.5, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| span / s <= 6.0)
            .unwrap_or(mag * 10.0);
        let mut t = (lo / step).ceil() * step;
        let mut v = Vec::new();
        while t <= hi + step * 1e-9 {
            v.push(t);
            t += step;
        }
        v
    }
}

fn label(v: f64) -> String {
    if v.abs() >= 1e6 {
        format!("{}M", v / 1e6)
    } else if v.abs() >= 1e4 {
        format!("{}k", v / 1e3)
    } else if v.fract() == 0.0 {
        format!("{v}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').to_string()
    }
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    if log {
        (
            10f64.powf(lo.log10().floor()),
            10f64.powf(hi.log10().ceil()),
        )
    } else if hi - lo < 1e-12 {
        (lo - 1.0, hi + 1.0)
    } else {
        (lo, hi)
    }
}

/// A line chart; every point is also marked.
pub fn lines(title: &str, x: &Axis, y: &Axis, series: &[Series]) -> String {
    let all = || series.iter().flat_map(|s| s.points.iter());
    let (x0, x1) = x.range.unwrap_or_else(|| range(all().map(|p| p.0), x.log));
    let (y0, y1) = y.range.unwrap_or_else(|| range(all().map(|p| p.1), y.log));
    let map = |v: f64, lo: f64, hi: f64, log: bool| {
        if log {
            (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
        } else {
            (v - lo) / (hi - lo)
        }
    };
    let px = |v: f64| LEFT + map(v, x0, x1, x.log) * (W - LEFT - RIGHT);
    let py = |v: f64| H - BOTTOM - map(v, y0, y1, y.log) * (H - TOP - BOTTOM);
    let mut s = header(title);
    frame_and_ticks(&mut s, x, y, (x0, x1), (y0, y1), &px, &py);
    for (i, ser) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<String> = ser
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1)))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline fill="none" stroke="{c}" stroke-width="2" points="{}"/>"#,
            pts.join(" ")
        );
        for p in &pts {
            let (a, b) = p.split_once(',').unwrap_or(("0", "0"));
            let _ = writeln!(s, r#"<circle cx="{a}" cy="{b}" r="3.5" fill="{c}"/>"#);
        }
        legend(&mut s, i, &ser.name, c);
    }
    s.push_str("</svg>\n");
    s
}

fn legend(s: &mut String, i: usize, name: &str, c: &str) {
    let ly = TOP + 10.0 + 20.0 * i as f64;
    let lx = W - RIGHT + 15.0;
    let _ = writeln!(
        s,
        r#"<rect x="{lx}" y="{}" width="14" height="10" fill="{c}"/><text x="{}" y="{}">{}</text>"#,
        ly - 9.0,
        lx + 20.0,
        ly,
        esc(name)
    );
}

fn frame_and_ticks(
    s: &mut String,
    x: &Axis,
    y: &Axis,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    px: &dyn Fn(f64) -> f64,
    py: &dyn Fn(f64) -> f64,
) {
    let (l, r, t, b) = (LEFT, W - RIGHT, TOP, H - BOTTOM);
    let _ = writeln!(
        s,
        r##"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
        r - l,
        b - t
    );
    for v in ticks(x0, x1, x.log) {
        let xv = px(v);
        let _ = writeln!(
            s,
            r##"<line x1="{xv:.1}" y1="{t}" x2="{xv:.1}" y2="{b}" stroke="#ddd"/><text x="{xv:.1}" y="{}" text-anchor="middle">{}</text>"##,
            b + 16.0,
            label(v)
        );
    }
    for v in ticks(y0, y1, y.log) {
        let yv = py(v);
        let _ = writeln!(
            s,
            r##"<line x1="{l}" y1="{yv:.1}" x2="{r}" y2="{yv:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
            l - 6.0,
            yv + 4.0,
            label(v)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        (l + r) / 2.0,
        H - 12.0,
        esc(&x.label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(16 {}) rotate(-90)" text-anchor="middle">{}</text>"#,
        (t + b) / 2.0,
        esc(&y.label)
    );
}

/// Grouped bars: one group per category, one bar per series (values in
/// `y`'s range).
pub fn bars(title: &str, categories: &[String], y: &Axis, series: &[Series]) -> String {
    let (y0, y1) = y.range.unwrap_or_else(|| {
        range(
            series.iter().flat_map(|s| s.points.iter().map(|p| p.1)),
            false,
        )
    });
    let n = categories.len().max(1) as f64;
    let gw = (W - LEFT - RIGHT) / n;
    let bw = gw * 0.8 / series.len().max(1) as f64;
    let py = |v: f64| H - BOTTOM - ((v - y0) / (y1 - y0)).clamp(0.0, 1.0) * (H - TOP - BOTTOM);
    let px = |v: f64| LEFT + (v + 0.5) * gw;
    let mut s = header(title);
    let xa = Axis {
        label: String::new(),
        log: false,
        range: None,
    };
    // Frame and y ticks only; the categories label the x axis.
    frame_and_ticks(&mut s, &xa, y, (f64::NAN, f64::NAN), (y0, y1), &px, &py);
    for (ci, cat) in categories.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<text transform="translate({:.1} {}) rotate(30)" font-size="11">{}</text>"#,
            LEFT + ci as f64 * gw + gw * 0.25,
            H - BOTTOM + 12.0,
            esc(cat)
        );
    }
    for (si, ser) in series.iter().enumerate() {
        let c = COLOURS[si % COLOURS.len()];
        for &(ci, v) in &ser.points {
            let x = LEFT + ci * gw + gw * 0.1 + si as f64 * bw;
            let top = py(v);
            let _ = writeln!(
                s,
                r#"<rect x="{x:.1}" y="{top:.1}" width="{:.1}" height="{:.1}" fill="{c}"><title>{}: {v:.3}</title></rect>"#,
                bw * 0.95,
                (H - BOTTOM - top).max(0.0),
                esc(&ser.name)
            );
        }
        legend(&mut s, si, &ser.name, c);
    }
    s.push_str("</svg>\n");
    s
}
