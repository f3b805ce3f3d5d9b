//! The library of candidate effects: physical model extensions the textbook leg model (3.86)–(3.90)
//! lacks, each with a stable id, a physical name, its parameters and the signature by which it shows
//! in the residuals.
//!
//! Every effect enters the latent-q1 ML problem as extra linear columns of the residuals
//! ([`ExtraColumns`]): with parameters θ, residual group g at sample k becomes r_g(k) − Σ θ_j c_j,g(k).
//! Nonlinear shape parameters (the Stribeck velocity, the cogging period, the backlash transition
//! width) are grid-searched; they count as parameters in the information criteria. Signs follow the
//! simulated bench (`estimator::bench::effects`), so a fitted θ can be compared with the bench's
//! configuration directly:
//!
//! | id | model (knee torque row unless noted) | θ |
//! |----|------|---|
//! | `stribeck_friction` | extra friction A·exp(−(q̇2/v_s)²)·sgn(q̇2) | A = F_s − F_c [N·m], grid v_s |
//! | `asymmetric_coulomb` | extra friction δ·\|sgn(q̇2)\| | δ [N·m] |
//! | `cogging` | applied torque A·sin(2π q2/P + φ) | (A cos φ, A sin φ), grid P |
//! | `knee_spring` | applied torque −k (q2 − q2₀) | (k, −k q2₀) |
//! | `rotor_inertia` | J q̈2 added to the knee row (D22 += J) | J [kg·m²] |
//! | `backlash` | link angle = optical q2 − (p/2)·tanh(τ/w), linearized in p (both torque rows) | p [rad], grid w |
//! | `imu_delay` | IMU lags by δ: gyro and accelerometer rows −δ·d/dt(signal) | δ [s] |
//! | `gyro_bias` | gyro row + b | b [rad/s] |
//! | `accel_misalignment` | accelerometer axes rotated by α: a_x + α a_y, a_y − α a_x | α [rad] |
//! | `current_offset` | measured knee torque = true + c | c [N·m] |
//!
//! Besides the named effects there are *generic* detectors (`residual_vs_knee_velocity`,
//! `residual_vs_knee_angle`): flexible piecewise-linear functions of one
//! variable in the knee row. They name nothing; they measure how much of the residual a smooth
//! function of that variable could explain, so that a named effect that explains much less than the
//! generic function of its own variable is not reported as the answer (see `decide`).

use serde::{Deserialize, Serialize};

use crate::identify::Prepared;
use crate::identify::diff::central_difference;
use crate::identify::latent::{NR, through_knee_filter};
use crate::identify::regressor::{Sample, coulomb, dot, rows_vs};
use crate::model::leg::{Beta, KNEE_COULOMB};

/// Residual group indices (gyro, accel x, accel y, pivot torque, knee torque).
pub const G_GYRO: usize = 0;
/// Accelerometer x group.
pub const G_AX: usize = 1;
/// Accelerometer y group.
pub const G_AY: usize = 2;
/// Pivot torque row.
pub const G_PIVOT: usize = 3;
/// Knee torque row.
pub const G_KNEE: usize = 4;

/// Stable identifiers of the candidate effects (serialized as the ids of the table above).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum EffectId {
    /// Stribeck friction on the knee.
    StribeckFriction,
    /// Direction-dependent Coulomb friction on the knee.
    AsymmetricCoulomb,
    /// Position-periodic cogging torque on the knee.
    Cogging,
    /// Linear spring at the knee.
    KneeSpring,
    /// Reflected motor rotor inertia at the knee.
    RotorInertia,
    /// Gearbox backlash between motor (optical encoder) and link.
    Backlash,
    /// Delay of the IMU stream relative to the encoder and current streams.
    ImuDelay,
    /// Constant gyroscope bias.
    GyroBias,
    /// Accelerometer axes rotated in the plane of motion.
    AccelMisalignment,
    /// Offset of the current-sensor (knee torque) reading.
    CurrentOffset,
    /// Generic detector: a smooth function of the knee velocity (not a named effect).
    ResidualVsKneeVelocity,
    /// Generic detector: a smooth function of the knee angle (not a named effect).
    ResidualVsKneeAngle,
}

/// What a grid-searched shape parameter is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridSpec {
    /// Name of the parameter (e.g. `stribeck_velocity_rad_s`).
    pub name: &'static str,
    /// Values searched.
    pub values: &'static [f64],
}

/// Catalogue entry of one effect.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EffectInfo {
    /// The id.
    pub id: EffectId,
    /// Physical name.
    pub name: &'static str,
    /// Whether this is a named physical effect (false for the generic detectors).
    pub named: bool,
    /// Names of the linear parameters θ, with units.
    pub parameters: &'static [&'static str],
    /// The grid-searched shape parameter, if any.
    pub grid: Option<GridSpec>,
    /// How the effect shows in the residuals.
    pub signature: &'static str,
}

const STRIBECK_V: &[f64] = &[0.03, 0.05, 0.08, 0.12, 0.18, 0.27, 0.4, 0.6];
const BACKLASH_W: &[f64] = &[0.005, 0.01, 0.02, 0.04, 0.08, 0.16];

impl EffectId {
    /// The named effects of the library, in report order.
    pub const NAMED: [EffectId; 10] = [
        EffectId::StribeckFriction,
        EffectId::AsymmetricCoulomb,
        EffectId::Cogging,
        EffectId::KneeSpring,
        EffectId::RotorInertia,
        EffectId::Backlash,
        EffectId::ImuDelay,
        EffectId::GyroBias,
        EffectId::AccelMisalignment,
        EffectId::CurrentOffset,
    ];
    /// The generic detectors. (A smooth function of the measured knee torque is not among them: the
    /// torque is the input, and a function of it trades off against β and the latent q1 — it fits
    /// clean sessions far better in-sample and far worse held-out.)
    pub const GENERIC: [EffectId; 2] = [
        EffectId::ResidualVsKneeVelocity,
        EffectId::ResidualVsKneeAngle,
    ];

    /// Stable id string (as serialized).
    pub fn id(self) -> &'static str {
        match self {
            EffectId::StribeckFriction => "stribeck_friction",
            EffectId::AsymmetricCoulomb => "asymmetric_coulomb",
            EffectId::Cogging => "cogging",
            EffectId::KneeSpring => "knee_spring",
            EffectId::RotorInertia => "rotor_inertia",
            EffectId::Backlash => "backlash",
            EffectId::ImuDelay => "imu_delay",
            EffectId::GyroBias => "gyro_bias",
            EffectId::AccelMisalignment => "accel_misalignment",
            EffectId::CurrentOffset => "current_offset",
            EffectId::ResidualVsKneeVelocity => "residual_vs_knee_velocity",
            EffectId::ResidualVsKneeAngle => "residual_vs_knee_angle",
        }
    }

    /// Parse a stable id.
    pub fn from_id(s: &str) -> Option<EffectId> {
        Self::NAMED
            .into_iter()
            .chain(Self::GENERIC)
            .find(|e| e.id() == s)
    }

    /// Whether this is a named physical effect.
    pub fn is_named(self) -> bool {
        !Self::GENERIC.contains(&self)
    }

    /// The catalogue entry.
    pub fn info(self) -> EffectInfo {
        let (name, parameters, grid, signature): (_, &'static [&'static str], _, _) = match self {
            EffectId::StribeckFriction => (
                "Stribeck friction (knee)",
                &["stribeck_excess_nm"],
                Some(GridSpec {
                    name: "stribeck_velocity_rad_s",
                    values: STRIBECK_V,
                }),
                "odd knee-torque residual concentrated at low knee speed, vanishing above a few v_s",
            ),
            EffectId::AsymmetricCoulomb => (
                "direction-dependent Coulomb friction (knee)",
                &["coulomb_asymmetry_nm"],
                None,
                "even knee-torque residual: a constant of the same sign in both directions of motion, absent at rest",
            ),
            EffectId::Cogging => (
                "position-periodic cogging torque (knee)",
                &["cogging_sin_nm", "cogging_cos_nm"],
                Some(GridSpec {
                    name: "cogging_wavenumber_per_rad",
                    values: &[],
                }),
                "knee-torque residual periodic in the knee angle (a peak of the angle-domain periodogram)",
            ),
            EffectId::KneeSpring => (
                "linear spring at the knee",
                &["spring_stiffness_nm_rad", "spring_preload_nm"],
                None,
                "knee-torque residual linear in the knee angle",
            ),
            EffectId::RotorInertia => (
                "reflected motor rotor inertia (knee)",
                &["rotor_inertia_kg_m2"],
                None,
                "knee-torque residual proportional to the knee acceleration, absent from the pivot row",
            ),
            EffectId::Backlash => (
                "gearbox backlash between motor and link",
                &["backlash_play_rad"],
                Some(GridSpec {
                    name: "backlash_transition_nm",
                    values: BACKLASH_W,
                }),
                "torque-row residual pulses where the knee torque changes sign (the optical angle jumps across the play)",
            ),
            EffectId::ImuDelay => (
                "delay of the IMU stream",
                &["imu_delay_s"],
                None,
                "IMU residuals proportional to the time derivative of the IMU signals; lag of the best cross-correlation between streams",
            ),
            EffectId::GyroBias => (
                "gyroscope bias",
                &["gyro_bias_rad_s"],
                None,
                "non-zero mean of the gyroscope residual",
            ),
            EffectId::AccelMisalignment => (
                "accelerometer axis misalignment (in-plane rotation)",
                &["accel_misalignment_rad"],
                None,
                "accelerometer x residual proportional to a_y and y residual to −a_x",
            ),
            EffectId::CurrentOffset => (
                "current-sensor offset",
                &["current_offset_nm"],
                None,
                "constant knee-torque residual, present at rest and in both directions",
            ),
            EffectId::ResidualVsKneeVelocity => (
                "unexplained knee torque as a function of knee velocity",
                &[],
                None,
                "generic detector: piecewise-linear function of q̇2",
            ),
            EffectId::ResidualVsKneeAngle => (
                "unexplained knee torque as a function of knee angle",
                &[],
                None,
                "generic detector: piecewise-linear function of q2",
            ),
        };
        EffectInfo {
            id: self,
            name,
            named: self.is_named(),
            parameters,
            grid,
            signature,
        }
    }

    /// Whether this effect and `other` are one torque wherever the knee moves, so that a session
    /// can tell them apart only by how the knee's friction law turns over near its reversals —
    /// the part of the baseline least like a real joint (docs/discrepancy.md, "Aliases").
    ///
    /// One pair: an asymmetric Coulomb level D·|c(q̇2)| and a current offset. Under a sign-like law
    /// |c| = 1 wherever the knee moves, and where it sticks the friction takes up whatever torque
    /// holds it, an offset's as well as an asymmetry's: the knee's equation of motion is the same
    /// for both, and the pivot's holds neither (both act between the links). Only the current
    /// read with the drive disabled separates them ([`EffectId::separating_experiment`]).
    pub fn is_alias_of(self, other: EffectId) -> bool {
        use EffectId::*;
        matches!(
            (self, other),
            (AsymmetricCoulomb, CurrentOffset) | (CurrentOffset, AsymmetricCoulomb)
        )
    }

    /// An experiment that separates this effect from `other` when the data cannot.
    pub fn separating_experiment(self, other: EffectId) -> String {
        use EffectId::*;
        let pair =
            |a: EffectId, b: EffectId| (self == a && other == b) || (self == b && other == a);
        if pair(AsymmetricCoulomb, CurrentOffset) {
            "read the current sensor with the drive disabled (`leg board check` reports the shunt offset): an offset reads there, asymmetric friction cannot; wherever the knee moves, or sticks under a held torque, the two are one constant torque".into()
        } else if pair(KneeSpring, CurrentOffset) {
            "read the current sensor with the drive disabled (zero current): what it reads is the offset; a spring's preload is the rest of the constant torque".into()
        } else if pair(StribeckFriction, AsymmetricCoulomb) || pair(StribeckFriction, Backlash) {
            "slow constant-speed sweeps of the knee in both directions at several speeds: Stribeck friction falls with speed".into()
        } else if pair(Cogging, KneeSpring) {
            "a slow full-range knee sweep: cogging repeats with the angle, a spring grows linearly"
                .into()
        } else if pair(RotorInertia, Backlash) {
            "a high-frequency small-amplitude knee excitation around a non-zero mean torque (no torque reversals)".into()
        } else if pair(ImuDelay, AccelMisalignment) || pair(ImuDelay, GyroBias) {
            "a sharp knee torque step with the leg at rest: the IMU response onset shows the delay"
                .into()
        } else {
            format!(
                "an excitation that emphasizes the signature of {} ({}) over that of {} ({})",
                self.id(),
                self.info().signature,
                other.id(),
                other.info().signature
            )
        }
    }
}

/// One candidate to evaluate: an effect at one value of its grid parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// The effect.
    pub effect: EffectId,
    /// The grid value (None for effects without a grid).
    pub setting: Option<f64>,
}

/// Signals the columns are built from, on the prepared grid.
pub struct ColumnContext<'a> {
    /// Prepared data.
    pub p: &'a Prepared,
    /// β at which β-dependent (linearized) columns are formed.
    pub beta: Beta,
    /// Low-passed accelerometer signals and their time derivatives (the gyro's is `qdd1_imu`).
    imu: ImuSignals,
}

struct ImuSignals {
    ax_f: Vec<f64>,
    ay_f: Vec<f64>,
    dax: Vec<f64>,
    day: Vec<f64>,
}

impl<'a> ColumnContext<'a> {
    /// Context on `p` with β for linearized columns.
    pub fn new(p: &'a Prepared, beta: Beta) -> Self {
        let ax_f: Vec<f64> = (0..p.len())
            .map(|k| p.g * p.s1_imu[k] + p.l_s * p.qdd1_imu[k])
            .collect();
        let ay_f: Vec<f64> = (0..p.len())
            .map(|k| p.g * p.c1_imu[k] + p.l_s * p.qd1_imu[k].powi(2))
            .collect();
        let dax = central_difference(&ax_f, 1, p.ts);
        let day = central_difference(&ay_f, 1, p.ts);
        Self {
            p,
            beta,
            imu: ImuSignals {
                ax_f,
                ay_f,
                dax,
                day,
            },
        }
    }

    /// A knee friction column: `f` at every sample, through the knee's wide-band filter as the
    /// baseline's Coulomb column is ([`through_knee_filter`]).
    fn knee_friction(&self, f: impl Fn(usize) -> f64) -> Vec<[f64; NR]> {
        let x = through_knee_filter(self.p, (0..self.p.len()).map(f).collect());
        self.knee(|k| x[k])
    }

    fn knee(&self, f: impl Fn(usize) -> f64) -> Vec<[f64; NR]> {
        (0..self.p.len())
            .map(|k| {
                let mut c = [0.0; NR];
                c[G_KNEE] = f(k);
                c
            })
            .collect()
    }

    /// The columns of a candidate (one per linear parameter).
    pub fn columns(&self, c: &Candidate) -> Vec<Vec<[f64; NR]>> {
        let p = self.p;
        let vs = p.coulomb_vs;
        let shape = |k: usize| coulomb(p.qd2_w[k], vs);
        match c.effect {
            EffectId::StribeckFriction => {
                let v = c.setting.unwrap_or(0.1).max(1e-6);
                vec![self.knee_friction(|k| (-(p.qd2_w[k] / v).powi(2)).exp() * shape(k))]
            }
            EffectId::AsymmetricCoulomb => vec![self.knee_friction(|k| shape(k).abs())],
            EffectId::Cogging => {
                let w = c.setting.unwrap_or(1.0);
                vec![
                    self.knee(|k| -(w * p.q2_w[k]).sin()),
                    self.knee(|k| -(w * p.q2_w[k]).cos()),
                ]
            }
            EffectId::KneeSpring => vec![self.knee(|k| p.q2_w[k]), self.knee(|_| 1.0)],
            EffectId::RotorInertia => vec![self.knee(|k| p.qdd2_w[k])],
            EffectId::CurrentOffset => vec![self.knee(|_| 1.0)],
            EffectId::GyroBias => vec![
                (0..p.len())
                    .map(|_| {
                        let mut c = [0.0; NR];
                        c[G_GYRO] = 1.0;
                        c
                    })
                    .collect(),
            ],
            EffectId::AccelMisalignment => vec![
                (0..p.len())
                    .map(|k| {
                        let mut c = [0.0; NR];
                        c[G_AX] = self.imu.ay_f[k];
                        c[G_AY] = -self.imu.ax_f[k];
                        c
                    })
                    .collect(),
            ],
            EffectId::ImuDelay => vec![
                (0..p.len())
                    .map(|k| {
                        let mut c = [0.0; NR];
                        c[G_GYRO] = -p.qdd1_imu[k];
                        c[G_AX] = -self.imu.dax[k];
                        c[G_AY] = -self.imu.day[k];
                        c
                    })
                    .collect(),
            ],
            EffectId::Backlash => vec![self.backlash_column(c.setting.unwrap_or(0.02))],
            EffectId::ResidualVsKneeVelocity => {
                let knots = [
                    -8.0, -4.0, -2.0, -1.0, -0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0,
                    8.0,
                ];
                hats(&knots)
                    .into_iter()
                    .map(|h| self.knee(|k| h(p.qd2_w[k])))
                    .collect()
            }
            EffectId::ResidualVsKneeAngle => {
                let (lo, hi) = range(&p.q2_w);
                let knots: Vec<f64> = (0..14).map(|i| lo + (hi - lo) * i as f64 / 13.0).collect();
                hats(&knots)
                    .into_iter()
                    .map(|h| self.knee(|k| h(p.q2_w[k])))
                    .collect()
            }
        }
    }

    /// Backlash linearized in the play p at the current β: the link angle is the optical one minus
    /// (p/2)·s with s = tanh(τ/w), so the torque rows change by −(p/2)·(∂Zβ/∂q2 s + ∂Zβ/∂q̇2 ṡ +
    /// ∂Zβ/∂q̈2 s̈); ṡ and s̈ come from s low-passed like the wide-band knee signals. The knee
    /// Coulomb term's share passes through the knee's wide-band filter, as the baseline's Coulomb
    /// column does ([`through_knee_filter`]).
    fn backlash_column(&self, w: f64) -> Vec<[f64; NR]> {
        let p = self.p;
        let n = p.len();
        // s from the 10 Hz low-passed torque, then smoothed like the wide-band knee signals: built
        // from the raw torque (or the torque at the 80 Hz wide-band cut-off), the column would
        // correlate with the torque row's own measurement noise and fit it (the fitted play then
        // came out at a fifth of the simulated one).
        let s: Vec<f64> = p.tau2_f.iter().map(|t| (t / w.max(1e-9)).tanh()).collect();
        let sf = through_knee_filter(p, s);
        let ds = central_difference(&sf, 1, p.ts);
        let dds = central_difference(&ds, 1, p.ts);
        let b: [f64; 9] = std::array::from_fn(|i| self.beta[i]);
        // β without the knee's Coulomb term, which is differentiated and filtered on its own.
        let mut b_rest = b;
        b_rest[KNEE_COULOMB] = 0.0;
        let eps = 1e-4;
        let mut cols = Vec::with_capacity(n);
        let mut knee_coulomb = Vec::with_capacity(n);
        for k in 0..n {
            let (s1, c1) = p.s1_imu[k].atan2(p.c1_imu[k]).sin_cos();
            let x = Sample {
                s1,
                c1,
                qd1: p.qd1_imu[k],
                qdd1: p.qdd1_imu[k],
                q2: p.q2_w[k],
                qd2: p.qd2_w[k],
                qdd2: p.qdd2_w[k],
            };
            let xp = Sample {
                q2: x.q2 - 0.5 * eps * sf[k],
                qd2: x.qd2 - 0.5 * eps * ds[k],
                qdd2: x.qdd2 - 0.5 * eps * dds[k],
                ..x
            };
            let (z1, z2) = rows_vs(&x, p.g, p.coulomb_vs);
            let (y1, y2) = rows_vs(&xp, p.g, p.coulomb_vs);
            let mut c = [0.0; NR];
            // r = τ − Z(q2_link)β = τ − Zβ − p·(dZβ/dp): the column is dZβ/dp.
            c[G_PIVOT] = (dot(&y1, &b) - dot(&z1, &b)) / eps;
            c[G_KNEE] = (dot(&y2, &b_rest) - dot(&z2, &b_rest)) / eps;
            cols.push(c);
            knee_coulomb.push(b[KNEE_COULOMB] * (y2[KNEE_COULOMB] - z2[KNEE_COULOMB]) / eps);
        }
        let knee_coulomb = through_knee_filter(p, knee_coulomb);
        for (c, f) in cols.iter_mut().zip(knee_coulomb) {
            c[G_KNEE] += f;
        }
        cols
    }
}

fn range(x: &[f64]) -> (f64, f64) {
    let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}

/// Piecewise-linear hat functions on sorted knots (the outer ones extend flat beyond the range).
#[allow(clippy::type_complexity)]
fn hats(knots: &[f64]) -> Vec<Box<dyn Fn(f64) -> f64 + '_>> {
    (0..knots.len())
        .map(|i| {
            Box::new(move |x: f64| {
                let k = knots;
                let c = k[i];
                if x <= c {
                    if i == 0 {
                        1.0
                    } else if x <= k[i - 1] {
                        0.0
                    } else {
                        (x - k[i - 1]) / (c - k[i - 1])
                    }
                } else if i + 1 == k.len() {
                    1.0
                } else if x >= k[i + 1] {
                    0.0
                } else {
                    (k[i + 1] - x) / (k[i + 1] - c)
                }
            }) as Box<dyn Fn(f64) -> f64 + '_>
        })
        .collect()
}

/// Wavenumbers of the cogging scan [1/rad]: periods from 0.05 rad to 1.5 rad, on a grid fine
/// enough that the phase error across the visited knee range stays below a quarter period.
pub fn cogging_wavenumbers(q2_span_rad: f64) -> Vec<f64> {
    let (kmin, kmax) = (std::f64::consts::TAU / 1.5, std::f64::consts::TAU / 0.05);
    let dk = (std::f64::consts::FRAC_PI_2 / q2_span_rad.max(0.1)) / 4.0;
    let mut v = Vec::new();
    let mut k = kmin;
    while k <= kmax {
        v.push(k);
        k += dk;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_round_trip_and_are_unique() {
        let all: Vec<EffectId> = EffectId::NAMED
            .into_iter()
            .chain(EffectId::GENERIC)
            .collect();
        for e in &all {
            assert_eq!(EffectId::from_id(e.id()), Some(*e));
            let json = serde_json::to_string(e).unwrap();
            assert_eq!(json, format!("\"{}\"", e.id()));
        }
        let mut ids: Vec<&str> = all.iter().map(|e| e.id()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), all.len());
    }

    #[test]
    fn hats_partition_unity_inside_the_knots() {
        let knots = [-2.0, -1.0, 0.0, 0.5, 3.0];
        let h = hats(&knots);
        for x in [-3.0, -2.0, -1.5, -0.2, 0.0, 0.3, 1.0, 2.9, 5.0] {
            let s: f64 = h.iter().map(|f| f(x)).sum();
            assert!((s - 1.0).abs() < 1e-12, "sum {s} at {x}");
        }
        assert_eq!(h[2](0.0), 1.0);
        assert_eq!(h[1](0.0), 0.0);
    }
}
