//! The HTML and SVG pieces shared by the `leg` reports: the page head and style, text escaping, and
//! an inline SVG line plot with axes, ticks and a legend (no scripts, no external resources).

use std::fmt::Write as _;

/// Most points drawn per plotted series; longer series are decimated by a constant stride.
pub const MAX_POINTS: usize = 2000;

/// The start of a self-contained report page up to `<body>`: the shared style of the `leg` reports
/// plus `extra_css`.
pub fn page_head(title: &str, extra_css: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{title}</title>\n<style>\n\
         body{{font-family:sans-serif;margin:1.5em;max-width:1100px}}\n\
         table{{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.9em}}\n\
         th,td{{border:1px solid #bbb;padding:2px 6px;text-align:right}}\n\
         th{{background:#eee}}\ntd.l,th.l{{text-align:left}}\n\
         figure{{margin:0 0 1.5em 0}}\nfigcaption{{font-size:0.9em;color:#333}}\n\
         {extra_css}</style>\n</head>\n<body>\n"
    )
}

/// One line of a plot.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text.
    pub label: &'a str,
    /// CSS colour.
    pub color: &'a str,
    /// Abscissae.
    pub x: &'a [f64],
    /// Ordinates (NaN breaks the line).
    pub y: &'a [f64],
}

impl<'a> Series<'a> {
    /// A series of the points (x[k], y[k]).
    pub fn new(label: &'a str, color: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self { label, color, x, y }
    }
}

/// Indices of the points plotted for a series of `n` points: every k-th point with the stride k
/// chosen so that at most [`MAX_POINTS`] remain.
pub fn decimation(n: usize) -> impl Iterator<Item = usize> {
    let stride = n.div_ceil(MAX_POINTS).max(1);
    (0..n).step_by(stride)
}

const W: f64 = 900.0;
const H: f64 = 260.0;
const ML: f64 = 70.0;
const MR: f64 = 15.0;
const MT: f64 = 12.0;
const MB: f64 = 40.0;

/// An inline SVG line plot of `series` (decimated to at most [`MAX_POINTS`] points each), with axes,
/// ticks and a legend. Each series is drawn as one or more `<polyline>`s (split at NaN).
pub fn svg_plot(x_label: &str, series: &[Series]) -> String {
    let finite = |v: &[f64]| -> (f64, f64) {
        v.iter()
            .filter(|x| x.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    };
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        let (a, b) = finite(s.x);
        let (c, d) = finite(s.y);
        (x0, x1, y0, y1) = (x0.min(a), x1.max(b), y0.min(c), y1.max(d));
    }
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1) = (0.0, 1.0);
    }
    if !(y0.is_finite() && y1.is_finite()) {
        (y0, y1) = (-1.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if y1 > y0 {
        0.05 * (y1 - y0)
    } else {
        0.5 * y0.abs().max(1e-3)
    };
    (y0, y1) = (y0 - pad, y1 + pad);
    let (pw, ph) = (W - ML - MR, H - MT - MB);
    let sx = |x: f64| ML + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| MT + (y1 - y) / (y1 - y0) * ph;

    let mut s = String::new();
    let _ = writeln!(
        s,
        "<svg width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"11\">"
    );
    let _ = writeln!(
        s,
        "<rect x=\"{ML}\" y=\"{MT}\" width=\"{pw}\" height=\"{ph}\" fill=\"white\" stroke=\"#888\"/>"
    );
    for v in ticks(y0, y1) {
        let y = sy(v);
        let _ = writeln!(
            s,
            "<line x1=\"{ML}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#e4e4e4\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            ML + pw,
            ML - 4.0,
            y + 4.0,
            tick_label(v)
        );
    }
    for v in ticks(x0, x1) {
        let x = sx(v);
        let _ = writeln!(
            s,
            "<line x1=\"{x:.1}\" y1=\"{MT}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e4e4e4\"/>\
             <text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            MT + ph,
            MT + ph + 14.0,
            tick_label(v)
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
        ML + pw / 2.0,
        H - 6.0,
        esc(x_label)
    );
    for ser in series {
        let n = ser.x.len().min(ser.y.len());
        let mut line: Vec<String> = Vec::new();
        let flush = |line: &mut Vec<String>, s: &mut String| {
            if line.len() > 1 {
                let _ = writeln!(
                    s,
                    "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1\" points=\"{}\"/>",
                    ser.color,
                    line.join(" ")
                );
            }
            line.clear();
        };
        for k in decimation(n) {
            let (x, y) = (ser.x[k], ser.y[k]);
            if x.is_finite() && y.is_finite() {
                line.push(format!("{:.1},{:.1}", sx(x), sy(y)));
            } else {
                flush(&mut line, &mut s);
            }
        }
        flush(&mut line, &mut s);
    }
    // Legend, top right inside the plot area.
    for (i, ser) in series.iter().enumerate() {
        let y = MT + 14.0 + 14.0 * i as f64;
        let x = ML + pw - 170.0;
        let _ = writeln!(
            s,
            "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"2\"/>\
             <text x=\"{:.1}\" y=\"{y:.1}\">{}</text>",
            y - 4.0,
            x + 18.0,
            y - 4.0,
            ser.color,
            x + 22.0,
            esc(ser.label)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// About six round tick values covering [a, b].
fn ticks(a: f64, b: f64) -> Vec<f64> {
    let raw = (b - a) / 6.0;
    if !(raw > 0.0 && raw.is_finite()) {
        return vec![a];
    }
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|f| f * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (a / step).ceil() as i64;
    let last = (b / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn tick_label(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-3 {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Escape text for HTML/SVG content and attributes.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn polyline_points(svg: &str) -> Vec<usize> {
        svg.split("points=\"")
            .skip(1)
            .map(|r| r.split('"').next().unwrap_or("").split(' ').count())
            .collect()
    }

    #[test]
    fn long_series_are_decimated_and_nan_breaks_lines() {
        let x: Vec<f64> = (0..10_001).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = x.iter().map(|t| t.sin()).collect();
        let svg = svg_plot("t", &[Series::new("a", "red", &x, &y)]);
        let pts = polyline_points(&svg);
        assert_eq!(pts.len(), 1);
        assert!(pts[0] <= MAX_POINTS && pts[0] > MAX_POINTS / 2, "{pts:?}");
        let mut y2 = y.clone();
        for v in &mut y2[4000..6000] {
            *v = f64::NAN;
        }
        let pts = polyline_points(&svg_plot("t", &[Series::new("a", "red", &x, &y2)]));
        assert_eq!(pts.len(), 2, "{pts:?}");
        assert!(pts.iter().sum::<usize>() <= MAX_POINTS);
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(-0.37, 1.21), vec![0.0, 0.5, 1.0]);
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(
            ticks(-3e-3, 2e-3),
            vec![-3e-3, -2e-3, -1e-3, 0.0, 1e-3, 2e-3]
        );
        assert_eq!(esc("a<b&\"c\""), "a&lt;b&amp;&quot;c&quot;");
    }
}
