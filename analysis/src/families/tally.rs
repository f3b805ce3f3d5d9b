//! What the matrix measured: per level of every factor, the acceptance rates of the discrepancy
//! workflow, and the confusion matrix of hidden effect → first answer.

use std::collections::BTreeMap;

use leg_estimator::discrepancy::decide::{HIGH_CONFIDENCE, Verdict};
use leg_estimator::discrepancy::study::{RunOutcome, first_answer};
use serde::Serialize;

use super::design::{Effect, Hidden, Row, factors};

/// One run of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FamilyRun {
    /// Index of the row in the design.
    pub index: usize,
    /// The row.
    pub row: Row,
    /// What the workflow said.
    pub outcome: RunOutcome,
}

/// Counts over a group of runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Rates {
    /// Clean runs.
    pub clean: usize,
    /// … that ended with "no significant missing effect" and named nothing.
    pub clean_ok: usize,
    /// … that named something with high confidence.
    pub clean_high: usize,
    /// Runs with one hidden library effect.
    pub single: usize,
    /// … whose first named effect is the hidden one.
    pub single_top1: usize,
    /// … of those, runs that added a second (spurious) effect.
    pub single_spurious: usize,
    /// … of those, runs whose held-out gap reduction is ≥ 50 %.
    pub single_gap_ok: usize,
    /// Runs with two hidden library effects.
    pub pair: usize,
    /// … that named both within two iterations.
    pub pair_both: usize,
    /// Runs with the out-of-library drag.
    pub drag: usize,
    /// … that named something with high confidence.
    pub drag_high: usize,
    /// Runs whose workflow failed.
    pub errors: usize,
}

impl Rates {
    /// Count `r` in.
    pub fn add(&mut self, r: &FamilyRun) {
        let o = &r.outcome;
        if o.error.is_some() {
            self.errors += 1;
        }
        let high = o.named.iter().any(|(_, c)| *c >= HIGH_CONFIDENCE);
        let truth = r.row.hidden.truth();
        match r.row.hidden {
            Hidden::Clean => {
                self.clean += 1;
                self.clean_ok += usize::from(
                    o.error.is_none()
                        && o.named.is_empty()
                        && o.final_verdict == Verdict::NoSignificantMissingEffect,
                );
                self.clean_high += usize::from(high);
            }
            Hidden::One {
                effect: Effect::Drag,
                ..
            } => {
                self.drag += 1;
                self.drag_high += usize::from(high);
            }
            Hidden::One { .. } => {
                self.single += 1;
                if o.named.first().is_some_and(|(e, _)| truth.contains(e)) {
                    self.single_top1 += 1;
                    self.single_spurious += usize::from(o.named.len() > 1);
                    self.single_gap_ok += usize::from(o.gap_reduction_percent >= 50.0);
                }
            }
            Hidden::Pair { .. } => {
                self.pair += 1;
                self.pair_both += usize::from(
                    truth
                        .iter()
                        .all(|t| o.named.iter().take(2).any(|(e, _)| e == t)),
                );
            }
        }
    }
}

impl Rates {
    /// The seven rates of the tables, as "k/n": clean with nothing named, clean with a
    /// high-confidence naming, single top-1, spurious second (of top-1), gap ≥ 50 % (of top-1),
    /// pairs both within two iterations, drag with a high-confidence naming.
    pub fn fractions(&self) -> [String; 7] {
        let r = self;
        [
            frac(r.clean_ok, r.clean),
            frac(r.clean_high, r.clean),
            frac(r.single_top1, r.single),
            frac(r.single_spurious, r.single_top1),
            frac(r.single_gap_ok, r.single_top1),
            frac(r.pair_both, r.pair),
            frac(r.drag_high, r.drag),
        ]
    }
}

fn frac(k: usize, n: usize) -> String {
    if n == 0 {
        "—".into()
    } else {
        format!("{k}/{n}")
    }
}

/// The per-level table of every factor, as Markdown.
pub fn per_level_markdown(runs: &[FamilyRun]) -> String {
    let mut s = String::new();
    for (f, (name, labels)) in factors().iter().enumerate() {
        if *name == "hidden" {
            continue;
        }
        s.push_str(&format!(
            "\n**{name}**\n\n| level | clean: nothing named | clean: high-conf. | one effect: top-1 | spurious 2nd | gap ≥ 50 % (of top-1) | pairs: both ≤ 2 it. | drag: high-conf. |\n|---|---|---|---|---|---|---|---|\n"
        ));
        for (l, label) in labels.iter().enumerate() {
            let mut r = Rates::default();
            for run in runs.iter().filter(|x| x.row.levels()[f] == l) {
                r.add(run);
            }
            s.push_str(&format!("| {label} | {} |\n", r.fractions().join(" | ")));
        }
    }
    s
}

/// Hidden effect (both strengths together) → first answer → count, as Markdown.
pub fn confusion_markdown(runs: &[FamilyRun]) -> String {
    let key = |h: Hidden| match h {
        Hidden::One { effect, .. } => effect.label(),
        h => h.label(),
    };
    let mut table: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for r in runs {
        *table
            .entry(key(r.row.hidden))
            .or_default()
            .entry(first_answer(&r.outcome))
            .or_insert(0) += 1;
    }
    let mut cols: Vec<String> = table.values().flat_map(|m| m.keys().cloned()).collect();
    cols.sort();
    cols.dedup();
    let mut s = format!(
        "| hidden \\ first answer | {} |\n|---|{}\n",
        cols.join(" | "),
        "---|".repeat(cols.len())
    );
    for (h, m) in &table {
        let cells: Vec<String> = cols
            .iter()
            .map(|c| m.get(c).map_or(String::new(), |n| n.to_string()))
            .collect();
        s.push_str(&format!("| {h} | {} |\n", cells.join(" | ")));
    }
    s
}

/// The totals over every run.
pub fn totals(runs: &[FamilyRun]) -> Rates {
    let mut r = Rates::default();
    for run in runs {
        r.add(run);
    }
    r
}

/// The totals as Markdown lines.
pub fn totals_markdown(r: &Rates) -> String {
    let f = r.fractions();
    format!(
        "- clean: nothing named {}, high-confidence naming {}\n\
         - one hidden effect: right effect first {}, spurious second effect {} (of those), held-out gap reduction ≥ 50 % {} (of those)\n\
         - two hidden effects: both named within two iterations {}\n\
         - out-of-library drag: high-confidence naming {}\n\
         - workflow errors: {}\n",
        f[0], f[1], f[2], f[3], f[4], f[5], f[6], r.errors,
    )
}
