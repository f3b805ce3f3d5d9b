//! `leg identify --report OUT.html`: one self-contained HTML file (no scripts, no external resources,
//! plots as inline SVG) with the Table-3.5-style comparison, β̂ ± σ per method, and plots on the
//! validation data: measured (Hall) vs simulated q1 and q2, the predicted pivot and knee torques
//! against the measured knee torque (thesis Fig. 3.4b), and the IMU signals against the measurement
//! model's prediction (Fig. 3.4a).

use std::fmt::Write as _;

use leg_estimator::identify::validate::{Traces, ValidateSettings, traces};
use leg_estimator::identify::{Method, Prepared};
use leg_estimator::model::leg::{BETA_NAMES, BETA_UNITS, LegParams};

use super::identify::MethodResult;

/// Most points drawn per plotted series; longer series are decimated by a constant stride.
pub const MAX_POINTS: usize = 2000;

/// Physical parameters shown in the report (those exported to URDF).
#[derive(Debug, Clone)]
pub struct PhysicalSummary {
    /// Method they were derived from.
    pub method: Method,
    /// The parameters (masses, l1, l2 as assumed; the rest from β̂).
    pub params: LegParams,
    /// First-order σ of (lc1, I1, lc2, I2).
    pub sigma: [f64; 4],
    /// β̂3/β̂5, which equals l1 for a consistent estimate [m].
    pub implied_l1_m: f64,
}

/// Everything the report shows.
#[derive(Debug)]
pub struct ReportInput<'a> {
    /// Identification session (as given on the command line).
    pub session: &'a str,
    /// Human-readable description of the validation data.
    pub validation: &'a str,
    /// The validation data.
    pub p_val: &'a Prepared,
    /// Validation settings.
    pub vset: &'a ValidateSettings,
    /// Per-method results in report order.
    pub results: &'a [MethodResult],
    /// Index into `results` of the method with the smallest validation Σe²(q1).
    pub best: Option<usize>,
    /// Physical parameters, or why they could not be derived (`None`: not attempted).
    pub physical: Option<Result<PhysicalSummary, String>>,
}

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

/// Render the report as one HTML document.
pub fn render(input: &ReportInput) -> String {
    let p = input.p_val;
    let mut h = String::new();
    h.push_str(&page_head("leg identify report", ".fail{color:#a00}\n"));
    let _ = writeln!(h, "<h1>Identification report</h1>");
    let w = if input.vset.window_s.is_finite() {
        format!(
            "windowed open-loop simulation, re-initialized on the Hall state every W = {} s",
            input.vset.window_s
        )
    } else {
        "one open-loop simulation from the first validation sample".to_string()
    };
    let _ = writeln!(
        h,
        "<p>Session <code>{}</code>; validation on {}: {} samples at {:.0} Hz; {w}. \
         Σe² sums over the validation samples against the filtered Hall benchmark.</p>",
        esc(input.session),
        esc(input.validation),
        p.len(),
        1.0 / p.ts
    );

    // Table 3.5.
    h.push_str("<h2>Validation (Table 3.5)</h2>\n<table>\n<tr><th class=\"l\">method</th>");
    for c in [
        "Σe²(q1)",
        "Σe²(q2)",
        "Σe²(q̇1)",
        "Σe²(q̇2)",
        "fit q1 %",
        "fit q2 %",
        "τ1 rms [N·m]",
        "τ2 err rms [N·m]",
        "iterations",
        "runtime [s]",
        "consistent",
    ] {
        let _ = write!(h, "<th>{c}</th>");
    }
    h.push_str("</tr>\n");
    for (i, (m, r)) in input.results.iter().enumerate() {
        let star = if input.best == Some(i) { " ★" } else { "" };
        match r {
            Ok((e, v)) => {
                let _ = writeln!(
                    h,
                    "<tr><td class=\"l\">{}{star}</td><td>{:.4}</td><td>{:.4}</td><td>{:.3}</td>\
                     <td>{:.3}</td><td>{:.1}</td><td>{:.1}</td><td>{:.4}</td><td>{:.4}</td>\
                     <td>{}</td><td>{:.3}</td><td>{}</td></tr>",
                    m.label(),
                    v.q1.sse,
                    v.q2.sse,
                    v.qd1.sse,
                    v.qd2.sse,
                    v.q1.fit_percent,
                    v.q2.fit_percent,
                    v.tau1_rms_nm,
                    v.tau2_rms_error_nm,
                    e.iterations,
                    e.runtime_s,
                    if e.consistency.consistent {
                        "yes".to_string()
                    } else {
                        "<span class=\"fail\">no</span>".to_string()
                    } + &if v.failed_windows > 0 {
                        format!(" ({} windows diverged)", v.failed_windows)
                    } else {
                        String::new()
                    }
                );
            }
            Err(err) => {
                let _ = writeln!(
                    h,
                    "<tr><td class=\"l\">{}</td><td class=\"l fail\" colspan=\"11\">failed: {}</td></tr>",
                    m.label(),
                    esc(err)
                );
            }
        }
    }
    h.push_str("</table>\n<p>★ smallest validation Σe²(q1).</p>\n");

    // β ± σ.
    h.push_str("<h2>Parameters β̂ ± σ (order of (3.85))</h2>\n<table>\n<tr><th class=\"l\">β</th><th class=\"l\">combination</th><th class=\"l\">unit</th>");
    let ok: Vec<_> = input
        .results
        .iter()
        .filter_map(|(m, r)| r.as_ref().ok().map(|(e, _)| (m, e)))
        .collect();
    for (m, _) in &ok {
        let _ = write!(h, "<th>{}</th>", m.label());
    }
    h.push_str("</tr>\n");
    for i in 0..9 {
        let _ = write!(
            h,
            "<tr><td class=\"l\">β{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td>",
            i + 1,
            esc(BETA_NAMES[i]),
            esc(BETA_UNITS[i])
        );
        for (_, e) in &ok {
            let _ = write!(h, "<td>{:.5} ± {:.5}</td>", e.beta[i], e.sigma[i]);
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");

    match &input.physical {
        Some(Ok(ph)) => physical_table(&mut h, ph),
        Some(Err(e)) => {
            let _ = writeln!(
                h,
                "<h2>Physical parameters</h2>\n<p class=\"fail\">{}</p>",
                esc(e)
            );
        }
        None => {}
    }

    plots(&mut h, input);
    h.push_str("</body>\n</html>\n");
    h
}

fn physical_table(h: &mut String, ph: &PhysicalSummary) {
    let q = &ph.params;
    let _ = writeln!(
        h,
        "<h2>Physical parameters ({}, as exported to URDF)</h2>\n\
         <p>l1, l2, m1 and m2 are taken from the rig file (β cannot separate them); the rest follows \
         from β̂ (see <code>docs/identify.md</code>). σ: first-order propagation of σ(β̂).</p>\n<table>\n\
         <tr><th class=\"l\">quantity</th><th>value</th><th>σ</th><th class=\"l\">source</th></tr>",
        ph.method.label()
    );
    let rows: [(&str, f64, Option<f64>, &str); 13] = [
        ("l1 [m]", q.l1, None, "rig"),
        ("l2 [m]", q.l2, None, "rig"),
        ("m1 [kg]", q.m1, None, "rig"),
        ("m2 [kg]", q.m2, None, "rig"),
        ("lc1 [m]", q.lc1, Some(ph.sigma[0]), "(β4 − m2 l1)/m1"),
        (
            "I1 [kg·m²]",
            q.i1,
            Some(ph.sigma[1]),
            "β1 − m2 l1² − m1 lc1²",
        ),
        ("lc2 [m]", q.lc2, Some(ph.sigma[2]), "β5/m2"),
        ("I2 [kg·m²]", q.i2, Some(ph.sigma[3]), "β2 − m2 lc2²"),
        ("viscous pivot [N·m·s/rad]", q.viscous_pivot, None, "β6"),
        ("viscous knee [N·m·s/rad]", q.viscous_knee, None, "β7"),
        ("Coulomb pivot [N·m]", q.coulomb_pivot, None, "β8"),
        ("Coulomb knee [N·m]", q.coulomb_knee, None, "β9"),
        ("β3/β5 [m] (check: = l1)", ph.implied_l1_m, None, "not used"),
    ];
    for (name, v, s, src) in rows {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{v:.6}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            esc(name),
            s.map(|s| format!("{s:.6}")).unwrap_or_default(),
            esc(src)
        );
    }
    h.push_str("</table>\n");
}

/// The plots of the report.
fn plots(h: &mut String, input: &ReportInput) {
    let p = input.p_val;
    let find = |m: Method| input.results.iter().position(|(x, r)| *x == m && r.is_ok());
    let mut shown: Vec<usize> = input.best.into_iter().collect();
    if let Some(i) = find(Method::WlsHall)
        && !shown.contains(&i)
    {
        shown.push(i);
    }
    if shown.is_empty() {
        h.push_str("<p class=\"fail\">No method succeeded: nothing to plot.</p>\n");
        return;
    }
    let tr = |i: usize| -> (Method, Traces) {
        let (m, r) = &input.results[i];
        let (e, v) = r.as_ref().expect("only successful methods are plotted");
        (
            *m,
            traces(&e.beta, p, input.vset, v, e.gyro_bias_rad_s.unwrap_or(0.0)),
        )
    };
    let sims: Vec<(Method, Traces)> = shown.iter().map(|&i| tr(i)).collect();
    const COLORS: [&str; 3] = ["#d62728", "#1f77b4", "#2ca02c"];
    const MEASURED: &str = "#555555";
    let t = &p.t;

    h.push_str("<h2>Validation signals</h2>\n");
    for (title, reference, pick) in [
        (
            "q1 [rad]: measured (Hall) vs simulated",
            &p.q1_hall,
            (|x: &Traces| &x.q1_sim) as fn(&Traces) -> &Vec<f64>,
        ),
        ("q2 [rad]: measured (Hall) vs simulated", &p.q2_hall, |x| {
            &x.q2_sim
        }),
    ] {
        let mut series = vec![Series::new("Hall (measured)", MEASURED, t, reference)];
        for (k, (m, x)) in sims.iter().enumerate() {
            series.push(Series::new(m.label(), COLORS[k], t, pick(x)));
        }
        push_figure(h, title, "t [s]", &series);
    }

    // Fig. 3.4b: torques predicted by inverse dynamics on the Hall kinematics.
    let mut s1 = Vec::new();
    let mut s2 = vec![Series::new(
        "measured τ2 (filtered)",
        MEASURED,
        t,
        &p.tau2_f,
    )];
    for (k, (m, x)) in sims.iter().enumerate() {
        s1.push(Series::new(m.label(), COLORS[k], t, &x.tau1_pred));
        s2.push(Series::new(m.label(), COLORS[k], t, &x.tau2_pred));
    }
    push_figure(
        h,
        "predicted pivot torque τ1 [N·m] (Z_pivot β̂ on the Hall kinematics; should be 0)",
        "t [s]",
        &s1,
    );
    push_figure(
        h,
        "knee torque τ2 [N·m]: measured vs predicted (Z_knee β̂ on the Hall kinematics)",
        "t [s]",
        &s2,
    );

    // Fig. 3.4a: IMU signals vs the measurement model.
    let imu_idx = find(Method::MlLatent).or(input.best);
    if let Some(i) = imu_idx {
        let (m, x) = match sims.iter().position(|(m, _)| *m == input.results[i].0) {
            Some(k) => (sims[k].0, sims[k].1.clone()),
            None => tr(i),
        };
        let src = format!(
            "the IMU model on the windowed simulation of the {} model (the latent q1 trajectory is \
             not exposed by the estimator, and covers only the identification data)",
            m.label()
        );
        for (title, measured, pred) in [
            ("a_x [m/s²]", &p.ax, &x.ax_pred),
            ("a_y [m/s²]", &p.ay, &x.ay_pred),
            ("g_z [rad/s]", &p.gz, &x.gz_pred),
        ] {
            push_figure(
                h,
                &format!("IMU {title}: measured vs {src}"),
                "t [s]",
                &[
                    Series::new("measured (raw)", MEASURED, t, measured),
                    Series::new(m.label(), COLORS[0], t, pred),
                ],
            );
        }
    }
}

fn push_figure(h: &mut String, title: &str, x_label: &str, series: &[Series]) {
    let _ = writeln!(
        h,
        "<figure>\n<figcaption>{}</figcaption>\n{}</figure>",
        esc(title),
        svg_plot(x_label, series)
    );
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
