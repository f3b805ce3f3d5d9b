//! The factors of the independent-family matrix, their levels, and the covering designs that
//! cross them.
//!
//! A full factorial of these factors has 4·3·2·3·2·3·2·25 = 21 600 cells. The design used instead
//! is a *covering array of strength 2*: every level of every factor, and every pair of levels of
//! two factors, appears in at least one row. It is built greedily (the AETG idea: each new row is
//! the best of a few random candidates, each seeded with a still-uncovered pair and completed level
//! by level with the level that covers most new pairs) from a fixed seed, so the design is the same
//! on every machine. A second covering design over the seven nuisance factors holds clean runs
//! only, so that every nuisance level has several clean runs, not one.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use leg_estimator::discrepancy::EffectId;

/// The dry-friction law of the generator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "law")]
pub enum Friction {
    /// Applied friction −F_c·tanh(q̇/v_s): sign-like for small v_s; v_s = 0.1 is the project bench's.
    Tanh {
        /// Transition width [rad/s].
        vs: f64,
    },
    /// MuJoCo's own joint `frictionloss` (a constraint solved with the dynamics).
    Frictionloss,
}

impl Friction {
    /// The levels.
    pub const LEVELS: [Friction; 4] = [
        Friction::Tanh { vs: 0.02 },
        Friction::Tanh { vs: 0.004 },
        Friction::Frictionloss,
        Friction::Tanh { vs: 0.1 },
    ];

    /// Label.
    pub fn label(self) -> String {
        match self {
            Friction::Tanh { vs: 0.1 } => "tanh 0.1 (bench law)".into(),
            Friction::Tanh { vs } => format!("tanh {vs}"),
            Friction::Frictionloss => "frictionloss".into(),
        }
    }
}

/// A hidden effect of the generator, in its own terms (see tests/python/mujoco_leg_session.py).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// A library effect.
    Library(EffectId),
    /// Quadratic knee drag, outside the library.
    Drag,
}

impl Effect {
    /// Label.
    pub fn label(self) -> String {
        match self {
            Effect::Library(e) => e.id().to_string(),
            Effect::Drag => "drag (out of library)".into(),
        }
    }
}

/// What a row hides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Hidden {
    /// Nothing.
    Clean,
    /// One effect at `strength` × its default size.
    One {
        /// The effect.
        effect: Effect,
        /// 1 (default size) or 0.5.
        strength: f64,
    },
    /// Two library effects at their default sizes.
    Pair {
        /// First.
        a: EffectId,
        /// Second.
        b: EffectId,
    },
}

/// The pairs of the design.
pub const PAIRS: [(EffectId, EffectId); 3] = [
    (EffectId::Cogging, EffectId::GyroBias),
    (EffectId::StribeckFriction, EffectId::CurrentOffset),
    (EffectId::KneeSpring, EffectId::ImuDelay),
];

impl Hidden {
    /// Every level: clean, each library effect at full and half size, the pairs, the drag.
    pub fn levels() -> Vec<Hidden> {
        let mut v = vec![Hidden::Clean];
        for e in EffectId::NAMED {
            for strength in [1.0, 0.5] {
                v.push(Hidden::One {
                    effect: Effect::Library(e),
                    strength,
                });
            }
        }
        v.extend(PAIRS.iter().map(|&(a, b)| Hidden::Pair { a, b }));
        v.push(Hidden::One {
            effect: Effect::Drag,
            strength: 1.0,
        });
        v
    }

    /// Label.
    pub fn label(self) -> String {
        match self {
            Hidden::Clean => "clean".into(),
            Hidden::One {
                effect,
                strength: 1.0,
            } => effect.label(),
            Hidden::One { effect, strength } => format!("{} ×{strength}", effect.label()),
            Hidden::Pair { a, b } => format!("{} + {}", a.id(), b.id()),
        }
    }

    /// The library effects hidden.
    pub fn truth(self) -> Vec<EffectId> {
        match self {
            Hidden::Clean => vec![],
            Hidden::One {
                effect: Effect::Library(e),
                ..
            } => vec![e],
            Hidden::One { .. } => vec![],
            Hidden::Pair { a, b } => vec![a, b],
        }
    }
}

/// The knee-torque excitation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Excitation {
    /// Six components 0.23–3.3 Hz, other frequencies and phases than the shipped multisine.
    Multisine,
    /// An exponential chirp 0.2 → 3 Hz over the session.
    Chirp,
}

/// One row of a design: one session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    /// Friction law.
    pub friction: Friction,
    /// Parameter set (0, 1, 2: see `generate::PARAMETER_SETS`).
    pub params: usize,
    /// Excitation.
    pub excitation: Excitation,
    /// Session length [s].
    pub seconds: f64,
    /// Identification fraction of the session.
    pub split: f64,
    /// Sensor noise × the rig's nominal levels.
    pub noise: f64,
    /// Initial pivot angle [rad] (0: at rest hanging down).
    pub start_q1: f64,
    /// Hidden effects.
    pub hidden: Hidden,
}

/// The factors: name and level labels, in [`Row`] order.
pub fn factors() -> Vec<(&'static str, Vec<String>)> {
    vec![
        (
            "friction",
            Friction::LEVELS.iter().map(|f| f.label()).collect(),
        ),
        (
            "parameters",
            (0..3)
                .map(|i| format!("set {}", ["A", "B", "C"][i]))
                .collect(),
        ),
        ("excitation", vec!["multisine".into(), "chirp".into()]),
        ("length", SECONDS.iter().map(|s| format!("{s} s")).collect()),
        ("split", SPLITS.iter().map(|s| format!("{s}")).collect()),
        ("noise", NOISE.iter().map(|s| format!("×{s}")).collect()),
        (
            "start",
            vec!["at rest".into(), format!("q1 = {START_Q1} rad")],
        ),
        (
            "hidden",
            Hidden::levels().iter().map(|h| h.label()).collect(),
        ),
    ]
}

/// Session lengths [s].
pub const SECONDS: [f64; 3] = [30.0, 60.0, 120.0];
/// Identification fractions.
pub const SPLITS: [f64; 2] = [0.5, 0.7];
/// Noise scales.
pub const NOISE: [f64; 3] = [0.5, 1.0, 2.0];
/// The initial pivot angle of the transient level [rad].
pub const START_Q1: f64 = 0.5;

impl Row {
    /// The row of level indices `l` (one per factor of [`factors`]).
    fn from_levels(l: &[usize]) -> Row {
        Row {
            friction: Friction::LEVELS[l[0]],
            params: l[1],
            excitation: [Excitation::Multisine, Excitation::Chirp][l[2]],
            seconds: SECONDS[l[3]],
            split: SPLITS[l[4]],
            noise: NOISE[l[5]],
            start_q1: [0.0, START_Q1][l[6]],
            hidden: Hidden::levels()[l[7]],
        }
    }

    /// The level index of each factor.
    pub fn levels(&self) -> Vec<usize> {
        let pos = |xs: &[f64], x: f64| xs.iter().position(|v| *v == x).unwrap_or(0);
        vec![
            Friction::LEVELS
                .iter()
                .position(|f| *f == self.friction)
                .unwrap_or(0),
            self.params,
            usize::from(self.excitation == Excitation::Chirp),
            pos(&SECONDS, self.seconds),
            pos(&SPLITS, self.split),
            pos(&NOISE, self.noise),
            usize::from(self.start_q1 != 0.0),
            Hidden::levels()
                .iter()
                .position(|h| *h == self.hidden)
                .unwrap_or(0),
        ]
    }
}

/// A strength-2 covering array over factors with `sizes` levels: rows of level indices.
pub fn covering_array(sizes: &[usize], seed: u64) -> Vec<Vec<usize>> {
    let nf = sizes.len();
    let idx = |f: usize, a: usize, g: usize, b: usize| (f, a, g, b);
    let mut uncovered = std::collections::BTreeSet::new();
    for f in 0..nf {
        for g in f + 1..nf {
            for a in 0..sizes[f] {
                for b in 0..sizes[g] {
                    uncovered.insert(idx(f, a, g, b));
                }
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    while !uncovered.is_empty() {
        let Some(&first) = uncovered.iter().nth(rng.random_range(0..uncovered.len())) else {
            break;
        };
        let mut best: Option<(usize, Vec<usize>)> = None;
        for _ in 0..40 {
            let mut row: Vec<Option<usize>> = vec![None; nf];
            // Seed with an uncovered pair: the first candidate with `first`, others random.
            let (f, a, g, b) = if best.is_none() {
                first
            } else {
                *uncovered
                    .iter()
                    .nth(rng.random_range(0..uncovered.len()))
                    .unwrap_or(&first)
            };
            row[f] = Some(a);
            row[g] = Some(b);
            let mut order: Vec<usize> = (0..nf).filter(|h| *h != f && *h != g).collect();
            order.shuffle(&mut rng);
            for h in order {
                let gain = |lv: usize| {
                    row.iter()
                        .enumerate()
                        .filter_map(|(o, v)| v.map(|v| (o, v)))
                        .filter(|&(o, v)| {
                            let key = if o < h {
                                idx(o, v, h, lv)
                            } else {
                                idx(h, lv, o, v)
                            };
                            uncovered.contains(&key)
                        })
                        .count()
                };
                let mut levels: Vec<usize> = (0..sizes[h]).collect();
                levels.shuffle(&mut rng);
                let pick = levels
                    .iter()
                    .copied()
                    .max_by_key(|lv| gain(*lv))
                    .unwrap_or(0);
                row[h] = Some(pick);
            }
            let row: Vec<usize> = row.into_iter().map(|v| v.unwrap_or(0)).collect();
            let score = pairs_of(&row).filter(|p| uncovered.contains(p)).count();
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, row));
            }
        }
        let Some((_, row)) = best else { break };
        for p in pairs_of(&row).collect::<Vec<_>>() {
            uncovered.remove(&p);
        }
        rows.push(row);
    }
    rows
}

fn pairs_of(row: &[usize]) -> impl Iterator<Item = (usize, usize, usize, usize)> + '_ {
    (0..row.len()).flat_map(move |f| (f + 1..row.len()).map(move |g| (f, row[f], g, row[g])))
}

/// Which design to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slice {
    /// Both covering designs.
    Full,
    /// A few rows for the test suite: the first four of each design, shortened to 30 s.
    Fast,
}

/// The design's rows: the main covering array over all factors, then the clean covering array
/// over the seven nuisance factors.
pub fn design(slice: Slice) -> Vec<Row> {
    let f = factors();
    let sizes: Vec<usize> = f.iter().map(|(_, l)| l.len()).collect();
    let main: Vec<Row> = covering_array(&sizes, 16)
        .iter()
        .map(|l| Row::from_levels(l))
        .collect();
    let clean: Vec<Row> = covering_array(&sizes[..7], 17)
        .iter()
        .map(|l| {
            let mut l = l.clone();
            l.push(0);
            Row::from_levels(&l)
        })
        .collect();
    match slice {
        Slice::Full => main.into_iter().chain(clean).collect(),
        Slice::Fast => main
            .into_iter()
            .take(4)
            .chain(clean.into_iter().take(4))
            .map(|r| Row { seconds: 30.0, ..r })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_covering_array_covers_every_pair_of_levels() {
        let sizes: Vec<usize> = factors().iter().map(|(_, l)| l.len()).collect();
        let rows = covering_array(&sizes, 16);
        for f in 0..sizes.len() {
            for g in f + 1..sizes.len() {
                for a in 0..sizes[f] {
                    for b in 0..sizes[g] {
                        assert!(
                            rows.iter().any(|r| r[f] == a && r[g] == b),
                            "pair ({f}={a}, {g}={b}) not covered"
                        );
                    }
                }
            }
        }
        // The largest factor (hidden, 25 levels) × the next (4) bounds the size from below.
        assert!(rows.len() >= 100 && rows.len() < 160, "{} rows", rows.len());
    }

    #[test]
    fn rows_map_back_to_their_levels() {
        for r in design(Slice::Full) {
            assert_eq!(Row::from_levels(&r.levels()), r);
        }
    }
}
