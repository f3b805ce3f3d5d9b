//! `leg identify --report OUT.html`: one self-contained HTML file (no scripts, no external resources,
//! plots as inline SVG) with the Table-3.5-style comparison, β̂ ± σ per method, and plots on the
//! validation data: measured (Hall) vs simulated q1 and q2, the predicted pivot and knee torques
//! against the measured knee torque (thesis Fig. 3.4b), and the IMU signals against the measurement
//! model's prediction (Fig. 3.4a).

use std::fmt::Write as _;

use leg_estimator::identify::validate::{Traces, ValidateSettings, traces};
use leg_estimator::identify::{Method, Prepared};
use leg_estimator::model::leg::{BETA_NAMES, BETA_UNITS};

use super::results::{MethodResult, PhysicalSummary};
use crate::html::{Series, esc, page_head, svg_plot};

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
    if ok.iter().any(|(_, e)| e.sigma_law.is_some()) {
        h.push_str(
            "<p>ML-latent-q1's σ holds the friction law's part: the spread of β over the laws the \
             data cannot firmly tell from the chosen one (docs/identify-command.md).</p>\n",
        );
    }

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
         from β̂ (see <code>docs/identify-command.md</code>). σ: first-order propagation of σ(β̂).</p>\n<table>\n\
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
