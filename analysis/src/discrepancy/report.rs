//! `leg discrepancy --report OUT.html`: one self-contained HTML page (no scripts, no external
//! resources, plots as inline SVG drawn by `identify_report::svg_plot`) with the conclusion, the
//! iterations and their verdicts, every candidate of the first iteration, the fitted effects, the
//! before/after gap tables and plots comparing the baseline with the final model.

use std::fmt::Write as _;

use leg_estimator::discrepancy::diagnostics::{BinnedView, binned_view, periodic_view};
use leg_estimator::discrepancy::library::{G_GYRO, G_KNEE};
use leg_estimator::discrepancy::workflow::{DiscrepancyReport, SignalGap};
use leg_estimator::discrepancy::{EffectId, Traces};
use leg_estimator::identify::latent::NR;

use super::describe::{ambiguity_detail, main_parameter, model_text, value_sigma, verdict_detail};
use crate::html::{Series, esc, page_head, svg_plot};

/// Bins of the fallback binned means (when the report carries no diagnostics).
const BINS: usize = 20;

/// Phase bins of the folded (periodic) view.
const PHASE_BINS: usize = 16;

const MEASURED: &str = "#555555";
const BEFORE: &str = "#d62728";
const AFTER: &str = "#1f77b4";

/// Everything the page shows.
#[derive(Debug)]
pub struct ReportInput<'a> {
    /// Session (as given on the command line).
    pub session: &'a str,
    /// Human-readable description of the held-out data.
    pub validation: &'a str,
    /// The workflow's result.
    pub report: &'a DiscrepancyReport,
    /// Plot signals (`None`: no plots).
    pub traces: Option<&'a Traces>,
}

/// Render the page.
pub fn render(input: &ReportInput) -> String {
    let r = input.report;
    let mut h = String::new();
    h.push_str(&page_head(
        "leg discrepancy report",
        "tr.sig td{background:#eef6ee}\n\
         .conclusion{font-size:1.1em;border-left:4px solid #1f77b4;padding-left:0.6em}\n",
    ));
    let _ = writeln!(h, "<h1>Model discrepancy report</h1>");
    let _ = writeln!(
        h,
        "<p>Session <code>{}</code>: {} samples to identify on; models judged on {} ({} samples). \
         Runtime {:.1} s.</p>",
        esc(input.session),
        r.samples,
        esc(input.validation),
        r.validation_samples,
        r.runtime_s
    );
    let _ = writeln!(h, "<p class=\"conclusion\">{}</p>", esc(&r.conclusion));

    iterations_table(&mut h, r);
    if let Some(first) = r.iterations.first() {
        let _ = writeln!(
            h,
            "<h2>Candidates of iteration 1 (against {})</h2>\n<p>Best ΔBIC first; shaded rows are \
             significant (ΔBIC above the threshold, lower held-out χ², and for named effects a \
             plausible, clearly non-zero main parameter).</p>",
            esc(&model_text(&first.model))
        );
        candidates_table(&mut h, &first.candidates);
    }
    effects_table(&mut h, r);
    beta_table(&mut h, r);
    gap_tables(&mut h, r);
    if !r.unidentifiable.is_empty() {
        h.push_str("<h2>What these data cannot show</h2>\n<ul>\n");
        for u in &r.unidentifiable {
            let _ = writeln!(
                h,
                "<li><code>{}</code>: {}</li>",
                esc(&u.effect),
                esc(&u.note)
            );
        }
        h.push_str("</ul>\n");
    }
    match input.traces {
        Some(t) => plots(&mut h, r, t),
        None => h.push_str("<p>No plot signals were computed.</p>\n"),
    }
    h.push_str("</body>\n</html>\n");
    h
}

fn iterations_table(h: &mut String, r: &DiscrepancyReport) {
    h.push_str(
        "<h2>Iterations</h2>\n<table>\n<tr><th>#</th><th class=\"l\">model tested</th>\
         <th>½χ² (identification)</th><th>χ² (held-out)</th><th class=\"l\">verdict</th></tr>\n",
    );
    for it in &r.iterations {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"l\">{}</td><td>{:.1}</td><td>{:.1}</td><td class=\"l\">{}</td></tr>",
            it.index,
            esc(&model_text(&it.model)),
            it.cost,
            it.held_out.chi2(),
            esc(&match &it.ambiguity {
                Some(t) => format!("{} ({})", verdict_detail(&it.verdict), ambiguity_detail(t)),
                None => verdict_detail(&it.verdict),
            })
        );
    }
    let _ = writeln!(
        h,
        "</table>\n<p>The loop stopped with: {}.</p>",
        esc(&verdict_detail(&r.final_verdict))
    );
}

fn candidates_table(
    h: &mut String,
    cands: &[leg_estimator::discrepancy::evidence::CandidateScore],
) {
    h.push_str("<table>\n<tr><th class=\"l\">id</th><th class=\"l\">effect</th>");
    for c in [
        "grid value",
        "Δχ²",
        "ΔBIC",
        "ΔAICc",
        "threshold",
        "held-out Δχ²",
        "held-out gain",
        "bootstrap",
        "collinearity R²",
        "z",
        "gain/E where moving",
    ] {
        let _ = write!(h, "<th>{c}</th>");
    }
    h.push_str(
        "<th class=\"l\">plausible</th><th>significant</th><th class=\"l\">main parameter</th></tr>\n",
    );
    for c in cands {
        let grid = c
            .grid
            .as_ref()
            .map(|(n, v)| format!("{n} = {v:.4}"))
            .unwrap_or_default();
        let plaus = if c.plausible {
            "yes".to_string()
        } else {
            format!("no: {}", c.plausibility_note)
        };
        let main = main_parameter(c)
            .map(|p| format!("{} = {}", p.name, value_sigma(p)))
            .unwrap_or_else(|| "— (generic detector)".into());
        let _ = writeln!(
            h,
            "<tr{}><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{:.1}</td>\
             <td>{:.1}</td><td>{:.1}</td><td>{:.1}</td><td>{:.1}</td><td>{:.3}</td><td>{:.2}</td>\
             <td>{:.4}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            if c.significant { " class=\"sig\"" } else { "" },
            c.effect.id(),
            esc(&c.name),
            esc(&grid),
            c.delta_chi2,
            c.delta_bic,
            c.delta_aicc,
            c.threshold,
            c.heldout_delta_chi2,
            c.heldout_gain,
            c.bootstrap_inclusion,
            c.collinearity,
            if c.z.is_finite() {
                format!("{:.1}", c.z)
            } else {
                "—".into()
            },
            match c.moving.and_then(|m| m.ratio()) {
                Some(r) => format!(
                    "{r:+.2}{}",
                    if c.contradicted {
                        " (contradicted)"
                    } else {
                        ""
                    }
                ),
                None => "—".into(),
            },
            esc(&plaus),
            if c.significant { "yes" } else { "no" },
            esc(&main)
        );
    }
    h.push_str("</table>\n");
}

fn effects_table(h: &mut String, r: &DiscrepancyReport) {
    h.push_str("<h2>Effects added to the model</h2>\n");
    if r.effects.is_empty() {
        h.push_str("<p>None: the final model is the baseline.</p>\n");
        return;
    }
    h.push_str(
        "<p>Parameters of the final model (all effects fitted together with β and the latent q1); \
         σ from the Cramér–Rao bound.</p>\n<table>\n<tr><th class=\"l\">effect</th>\
         <th>iteration</th><th>confidence</th><th class=\"l\">parameter</th><th>value</th>\
         <th>σ</th><th>σ/|value| %</th></tr>\n",
    );
    for e in &r.effects {
        let mut rows: Vec<(String, f64, f64, f64)> = e
            .parameters
            .iter()
            .map(|p| (p.name.clone(), p.value, p.sigma, p.rel_sigma_percent))
            .collect();
        if let Some((n, v)) = &e.grid {
            rows.push((format!("{n} (grid)"), *v, f64::NAN, f64::NAN));
        }
        if e.effect == EffectId::Cogging && e.parameters.len() >= 2 {
            let (a, b) = (e.parameters[0].value, e.parameters[1].value);
            rows.push((
                "amplitude_nm (derived)".into(),
                a.hypot(b),
                f64::NAN,
                f64::NAN,
            ));
        }
        for (k, (n, v, s, rel)) in rows.iter().enumerate() {
            let head = if k == 0 {
                format!(
                    "<td class=\"l\" rowspan=\"{}\"><code>{}</code><br>{}</td><td rowspan=\"{0}\">{}</td>\
                     <td rowspan=\"{0}\">{:.0} %</td>",
                    rows.len(),
                    e.effect.id(),
                    esc(&e.name),
                    e.iteration,
                    100.0 * e.confidence
                )
            } else {
                String::new()
            };
            let _ = writeln!(
                h,
                "<tr>{head}<td class=\"l\">{}</td><td>{v:.6}</td><td>{}</td><td>{}</td></tr>",
                esc(n),
                num(*s, 6),
                num(*rel, 1)
            );
        }
    }
    h.push_str("</table>\n");
}

fn beta_table(h: &mut String, r: &DiscrepancyReport) {
    h.push_str(
        "<h2>β̂: baseline and final model</h2>\n<table>\n<tr><th class=\"l\">β</th>\
         <th class=\"l\">combination</th><th>baseline</th><th>final</th><th>σ (final)</th></tr>\n",
    );
    for (i, name) in r.beta_names.iter().enumerate() {
        let get = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">β{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            i + 1,
            esc(name),
            num(get(&r.beta_baseline), 5),
            num(get(&r.beta_final), 5),
            num(get(&r.beta_final_sigma), 5)
        );
    }
    h.push_str("</table>\n");
}

fn gap_tables(h: &mut String, r: &DiscrepancyReport) {
    let g = &r.gaps;
    h.push_str("<h2>Gap between model and measurement on the held-out data</h2>\n");
    let mut gap_rows = g.residual_gap.clone();
    gap_rows.push(("total (headline)".into(), g.gap));
    gap_table(
        h,
        "Model space: held-out χ² in excess of the final model's in-sample χ² per sample (≈ 0 \
         for a model that leaves only noise), per residual group.",
        &gap_rows,
    );
    gap_table(
        h,
        "Model space: held-out Σe² per residual group (raw units; q1 re-estimated on the held-out \
         data with β and the effect parameters fixed).",
        &g.residual_sse,
    );
    let w = g
        .window_s
        .filter(|w| w.is_finite())
        .map(|w| format!("re-initialized on the Hall state every {w} s"))
        .unwrap_or_else(|| "one open-loop run".into());
    gap_table(
        h,
        &format!(
            "Simulation space: Σe² of the open-loop simulation ({w}) against the Hall encoder."
        ),
        &g.simulation_sse,
    );
}

fn gap_table(h: &mut String, caption: &str, rows: &[(String, SignalGap)]) {
    let _ = writeln!(
        h,
        "<p>{}</p>\n<table>\n<tr><th class=\"l\">signal</th><th>baseline</th><th>final</th>\
         <th>reduction %</th></tr>",
        esc(caption)
    );
    for (n, s) in rows {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{:.4e}</td><td>{:.4e}</td><td>{}</td></tr>",
            esc(n),
            s.before,
            s.after,
            num(s.reduction_percent, 1)
        );
    }
    h.push_str("</table>\n");
}

fn plots(h: &mut String, r: &DiscrepancyReport, t: &Traces) {
    h.push_str("<h2>Plots</h2>\n");
    for (name, hall, before, after) in [
        ("q1", &t.q1_hall, &t.q1_sim_before, &t.q1_sim_after),
        ("q2", &t.q2_hall, &t.q2_sim_before, &t.q2_sim_after),
    ] {
        figure(
            h,
            &format!("held-out {name} [rad]"),
            "t [s]",
            &[
                Series::new("Hall (measured)", MEASURED, &t.t_val, hall),
                Series::new("baseline model", BEFORE, &t.t_val, before),
                Series::new("final model", AFTER, &t.t_val, after),
            ],
            &format!(
                "The held-out Hall {name} against the windowed open-loop simulation of the \
                 baseline and of the final model; the closer a curve follows the grey one, the \
                 better that model predicts motion it was not fitted to."
            ),
        );
    }
    let col = |v: &[[f64; NR]], g: usize| v.iter().map(|x| x[g]).collect::<Vec<f64>>();
    let knee_b = col(&t.residual_before, G_KNEE);
    let knee_a = col(&t.residual_after, G_KNEE);
    figure(
        h,
        "knee-torque residual [N·m] over time (identification data)",
        "t [s]",
        &[
            Series::new("baseline model", BEFORE, &t.t_id, &knee_b),
            Series::new("final model", AFTER, &t.t_id, &knee_a),
        ],
        "The part of the measured knee torque each model does not explain; what the added \
         effects capture disappears from the blue curve, leaving sensor noise.",
    );
    for (var, x, label, what) in [
        ("knee_velocity", &t.qd2, "q̇2 [rad/s]", "knee velocity"),
        ("knee_angle", &t.q2, "q2 [rad]", "knee angle"),
    ] {
        let (b, a) = match &r.diagnostics {
            Some(pair) => (
                from_diagnostics(&pair.baseline, var).unwrap_or_else(|| binned_mean(x, &knee_b)),
                from_diagnostics(&pair.r#final, var).unwrap_or_else(|| binned_mean(x, &knee_a)),
            ),
            None => (binned_mean(x, &knee_b), binned_mean(x, &knee_a)),
        };
        let mut series = vec![
            Series::new("baseline: bin mean", BEFORE, &b.0, &b.1),
            Series::new("final: bin mean", AFTER, &a.0, &a.1),
        ];
        let bands = [band(&b, 2.0), band(&b, -2.0), band(&a, 2.0), band(&a, -2.0)];
        if !bands[0].is_empty() {
            series.push(Series::new("baseline + 2 s.e.", "#f2a6a6", &b.0, &bands[0]));
            series.push(Series::new("baseline − 2 s.e.", "#f2a6a6", &b.0, &bands[1]));
            series.push(Series::new("final + 2 s.e.", "#9ec3e6", &a.0, &bands[2]));
            series.push(Series::new("final − 2 s.e.", "#9ec3e6", &a.0, &bands[3]));
        }
        figure(
            h,
            &format!("knee-torque residual [N·m] vs {what}: mean in {BINS} equal-count bins"),
            label,
            &series,
            &format!(
                "The knee-torque residual averaged in bins of the {what}: a model that misses an \
                 effect depending on the {what} leaves a curve away from zero; the final model's \
                 curve should lie flat within its ±2 standard-error band."
            ),
        );
    }
    if let Some(db) = r.diagnostics.as_ref().map(|d| &d.baseline) {
        let period = db.periodogram.best_period;
        let (bx, by) = folded_mean(&t.q2, &knee_b, period);
        let (ax, ay) = folded_mean(&t.q2, &knee_a, period);
        figure(
            h,
            &format!(
                "knee-torque residual [N·m] vs knee-angle phase (period {:.4} rad, the baseline \
                 residual's strongest angle-domain periodicity)",
                db.periodogram.best_period
            ),
            "phase of q2 within one period",
            &[
                Series::new("baseline: bin mean", BEFORE, &bx, &by),
                Series::new("final: bin mean", AFTER, &ax, &ay),
            ],
            "Both models' knee-torque residuals folded onto the period at which the baseline's \
             repeats most strongly with the knee angle; a sine-like baseline curve is the mark of \
             cogging, and it should flatten once the model includes it.",
        );
    }
    let gyro_b = col(&t.residual_before, G_GYRO);
    let gyro_a = col(&t.residual_after, G_GYRO);
    figure(
        h,
        "gyroscope residual [rad/s] over time (identification data)",
        "t [s]",
        &[
            Series::new("baseline model", BEFORE, &t.t_id, &gyro_b),
            Series::new("final model", AFTER, &t.t_id, &gyro_a),
        ],
        "The gyroscope reading minus each model's latent pivot rate; an offset or a structure \
         here points to an IMU effect (bias, delay) rather than to the mechanics.",
    );
}

/// (centres, means, standard errors) of one binned view.
type Binned = (Vec<f64>, Vec<f64>, Vec<f64>);

fn from_diagnostics(
    d: &leg_estimator::discrepancy::locate::Diagnostics,
    var: &str,
) -> Option<Binned> {
    d.binned.iter().find(|b| b.variable == var).map(finite_bins)
}

/// The bins of a view that have a finite centre and mean.
fn finite_bins(v: &BinnedView) -> Binned {
    let keep: Vec<usize> = (0..v.centers.len().min(v.mean.len()))
        .filter(|&i| v.centers[i].is_finite() && v.mean[i].is_finite())
        .collect();
    (
        keep.iter().map(|&i| v.centers[i]).collect(),
        keep.iter().map(|&i| v.mean[i]).collect(),
        keep.iter()
            .map(|&i| v.stderr.get(i).copied().unwrap_or(f64::NAN))
            .collect(),
    )
}

/// Means of `r` in [`BINS`] equal-count bins of `x`, with their standard errors.
fn binned_mean(x: &[f64], r: &[f64]) -> Binned {
    finite_bins(&binned_view("", x, r, BINS))
}

/// Mean of `r` in [`PHASE_BINS`] bins of the phase of `q2` within `period`, at the bin middles.
fn folded_mean(q2: &[f64], r: &[f64], period: f64) -> (Vec<f64>, Vec<f64>) {
    let (phase, mean, _) = finite_bins(&periodic_view("", q2, r, period, PHASE_BINS));
    (phase, mean)
}

/// mean + k·stderr, or empty when there are no standard errors.
fn band(b: &Binned, k: f64) -> Vec<f64> {
    if b.2.iter().all(|s| !s.is_finite()) {
        return Vec::new();
    }
    b.1.iter().zip(&b.2).map(|(m, s)| m + k * s).collect()
}

fn figure(h: &mut String, title: &str, x_label: &str, series: &[Series], caption: &str) {
    let svg = svg_plot(x_label, series);
    let _ = writeln!(
        h,
        "<figure>\n<h3>{}</h3>\n{svg}<figcaption>{}</figcaption>\n</figure>",
        esc(title),
        esc(caption)
    );
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folding_recovers_a_periodic_residual() {
        let period = 0.7;
        let q2: Vec<f64> = (0..20_000)
            .map(|k| -2.0 + 4.0 * k as f64 / 20_000.0)
            .collect();
        let r: Vec<f64> = q2
            .iter()
            .map(|x| (std::f64::consts::TAU * x / period).sin())
            .collect();
        let (phase, mean) = folded_mean(&q2, &r, period);
        assert_eq!(phase.len(), PHASE_BINS);
        for (p, m) in phase.iter().zip(&mean) {
            // The mean of sin over a bin 1/16 period wide is sinc(π/16) ≈ 0.994 times sin at its middle.
            let expect = (std::f64::consts::TAU * p).sin();
            assert!((m - expect).abs() < 0.02, "phase {p}: {m} vs {expect}");
        }
    }

    #[test]
    fn binned_means_follow_the_variable_in_equal_count_bins() {
        let x: Vec<f64> = (0..1000).rev().map(|k| k as f64).collect();
        let r: Vec<f64> = x.iter().map(|v| 2.0 * v).collect();
        let (c, m, _) = binned_mean(&x, &r);
        assert_eq!(c.len(), BINS);
        assert!(c.windows(2).all(|w| w[1] > w[0]), "centres sorted");
        for (c, m) in c.iter().zip(&m) {
            assert!((m - 2.0 * c).abs() < 1e-9);
        }
    }
}
