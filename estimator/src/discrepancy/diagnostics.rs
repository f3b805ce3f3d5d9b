//! Statistical diagnostics of model residuals: tools to find *where* a model and the measurements
//! disagree.
//!
//! Every function takes plain `f64` slices: one residual series `r[k]` sampled uniformly in time and,
//! where relevant, a candidate explanatory signal of the same length (a joint angle, a velocity, an
//! input). Slices of unequal length are truncated to the shorter one. Degenerate input (fewer than two
//! samples, zero variance, empty bins, no reversals) gives `NaN` statistics or empty vectors, never a
//! panic. The functions are pure and allocate little beyond their results.
//!
//! What each diagnostic detects:
//!
//! * [`ljung_box`] — left-over *temporal structure*: a residual that is not white (unmodelled
//!   dynamics, a filter or delay mismatch) has large sample autocorrelations at small lags.
//! * [`cross_correlation`] — a *linear* dependence of the residual on a signal, possibly delayed.
//!   Convention: `ρ(τ) = Σ_k (r_k − r̄)(u_{k−τ} − ū) / (n σ_r σ_u)`, summing over the `k` for which both
//!   samples exist and normalising with the population standard deviations. A peak at **positive τ
//!   means the residual follows the signal τ samples later** (u leads r); e.g. `r_k = u_{k−3}` peaks
//!   at τ = +3. The 95 % band `±1.96/√n` holds for one lag of a white residual; the flag
//!   `significant` compares the *largest* |ρ| over all lags with it, so across many lags it fires by
//!   chance more often than 5 % of the time.
//! * [`billings_tests`] — *nonlinear* dependences that linear correlation misses (Billings & Voon,
//!   1986): `φ_{u²'ξ}` (the residual depends on the square of the signal, e.g. an unmodelled
//!   quadratic drag), `φ_{u²'ξ²'}` (the residual *power* depends on the signal, e.g. noise or error
//!   that grows with speed) and `φ_{ξ(ξu)}` (the residual depends on products of past residuals and
//!   the signal, i.e. a missing noise-model or cross term).
//! * [`binned_view`] — a *static* dependence of the residual mean on a variable (any shape: offsets,
//!   steps, dead zones), with a χ² test that every bin mean is zero. The test shrinks the sample size
//!   to `n_eff = n (1 − ρ₁)/(1 + ρ₁)` to account for a correlated residual.
//! * [`periodic_view`] and [`angle_periodogram`] — a dependence *periodic in an angle* (cogging,
//!   gear-tooth or encoder-eccentricity errors): the residual folded modulo a period, and a scan over
//!   wavenumbers for the strongest such period.
//! * [`reversal_view`] — errors locked to *direction reversals* of a velocity (Coulomb friction,
//!   backlash, hysteresis): the residual averaged in a window around each reversal.
//! * [`lag_scan`] — a *time offset* between two streams: a user cost evaluated on integer lags, with
//!   a parabolic sub-sample refinement of the minimum.
//! * [`chi2_sf`] — the χ² survival function used for the p-values above.

use serde::{Deserialize, Serialize};

use super::json::null_as_nan;

/// Result of the Ljung–Box portmanteau test of whiteness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LjungBox {
    /// Number of autocorrelation lags actually used (the request, capped at `n − 1`).
    pub lags: usize,
    /// The statistic `Q = n (n + 2) Σ_{k=1..h} ρ_k² / (n − k)`.
    #[serde(deserialize_with = "null_as_nan")]
    pub q: f64,
    /// `P(χ²_h > Q)`: small values reject whiteness.
    #[serde(deserialize_with = "null_as_nan")]
    pub p_value: f64,
}

/// Ljung–Box test of whiteness of `r` over `lags` autocorrelation lags, with a χ²(`lags`) p-value.
///
/// Autocorrelations are the biased estimates `ρ_k = Σ_{t≥k} (r_t − r̄)(r_{t−k} − r̄) / Σ_t (r_t − r̄)²`.
/// No degrees of freedom are subtracted for fitted model parameters. A constant series, fewer than
/// two samples or zero lags give `NaN` for `q` and `p_value`.
pub fn ljung_box(r: &[f64], lags: usize) -> LjungBox {
    let n = r.len();
    let h = lags.min(n.saturating_sub(1));
    let nan = LjungBox {
        lags: h,
        q: f64::NAN,
        p_value: f64::NAN,
    };
    if n < 2 || h == 0 {
        return nan;
    }
    let m = mean(r);
    let c0: f64 = r.iter().map(|x| (x - m) * (x - m)).sum();
    if !(c0 > 0.0) || !c0.is_finite() {
        return nan;
    }
    let nf = n as f64;
    let mut sum = 0.0;
    for k in 1..=h {
        let rho = autocovariance_sum(r, m, k) / c0;
        sum += rho * rho / (nf - k as f64);
    }
    let q = nf * (nf + 2.0) * sum;
    LjungBox {
        lags: h,
        q,
        p_value: chi2_sf(q, h as f64),
    }
}

/// Normalised cross-correlation of a residual with one signal over a symmetric range of lags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossCorrelation {
    /// Name of the signal (or of the derived series for the Billings tests).
    pub signal: String,
    /// Largest lag magnitude evaluated.
    pub max_lag: usize,
    /// `rho[i]` is the correlation at lag `i − max_lag`; `NaN` if either series has zero variance.
    #[serde(deserialize_with = "null_as_nan")]
    pub rho: Vec<f64>,
    /// Lag of the largest |ρ| (over the lags the test considers; see [`billings_tests`]).
    pub peak_lag: i64,
    /// The correlation at `peak_lag` (signed).
    #[serde(deserialize_with = "null_as_nan")]
    pub peak_rho: f64,
    /// Half-width of the 95 % band for one lag of a white residual, `1.96/√n`.
    #[serde(deserialize_with = "null_as_nan")]
    pub band: f64,
    /// Whether `|peak_rho| > band`.
    pub significant: bool,
}

/// Cross-correlation `ρ_{ru}(τ)` for `τ` in `−max_lag..=max_lag`; positive `τ` means `u` leads `r`.
///
/// See the module documentation for the exact definition. Lags with no overlapping samples give 0.
pub fn cross_correlation(name: &str, r: &[f64], u: &[f64], max_lag: usize) -> CrossCorrelation {
    correlate(name.to_string(), r, u, max_lag, 0, None)
}

/// The Billings–Voon correlation tests for residuals of a nonlinear model, against signal `u`.
///
/// Returns, in this order (each `rho[i]` at lag `τ = i − max_lag`, same sign convention as
/// [`cross_correlation`]):
///
/// 1. `"<name>^2→r"`: `φ_{u²'ξ}(τ)`, correlation of `r_k` with `u²_{k−τ}` (centred). Zero for all τ
///    when the residual has no quadratic dependence on the signal.
/// 2. `"<name>^2→r^2"`: `φ_{u²'ξ²'}(τ)`, correlation of `r²_k` with `u²_{k−τ}` (both centred). Zero
///    for all τ when the residual's power does not depend on the signal's magnitude.
/// 3. `"r→(r·<name>)"`: `φ_{ξ(ξu)}(τ) = E[ξ_k ξ_{k−1−τ} u'_{k−1−τ}]` with `ξ = r − r̄` and
///    `u' = u − ū`; the product series is `(ξu)_k = ξ_k u'_k` and `τ` counts from one step back, so
///    `τ = 0` pairs `r_k` with `r_{k−1} u_{k−1}`. The theory only requires zero for `τ ≥ 0`, so the
///    peak and the `significant` flag of this entry consider `τ ≥ 0` only (`rho` still holds every lag).
pub fn billings_tests(name: &str, r: &[f64], u: &[f64], max_lag: usize) -> Vec<CrossCorrelation> {
    let n = r.len().min(u.len());
    let (r, u) = (&r[..n], &u[..n]);
    let u2: Vec<f64> = u.iter().map(|x| x * x).collect();
    let r2: Vec<f64> = r.iter().map(|x| x * x).collect();
    let (rm, um) = (mean(r), mean(u));
    let ru: Vec<f64> = r.iter().zip(u).map(|(a, b)| (a - rm) * (b - um)).collect();
    vec![
        correlate(format!("{name}^2→r"), r, &u2, max_lag, 0, None),
        correlate(format!("{name}^2→r^2"), &r2, &u2, max_lag, 0, None),
        correlate(format!("r→(r·{name})"), r, &ru, max_lag, 1, Some(0)),
    ]
}

/// Residual mean in bins of an explanatory variable, with a χ² test that all bin means are zero.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinnedView {
    /// Name of the explanatory variable.
    pub variable: String,
    /// Bin centres: the mean of the variable in each bin ([`binned_view`]) or the phase at the middle
    /// of each bin, in `[0, 1)` ([`periodic_view`]). `NaN` for an empty bin.
    #[serde(deserialize_with = "null_as_nan")]
    pub centers: Vec<f64>,
    /// Residual mean in each bin (`NaN` if empty).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean: Vec<f64>,
    /// Standard error of each mean, inflated for autocorrelation (`NaN` with fewer than two samples).
    #[serde(deserialize_with = "null_as_nan")]
    pub stderr: Vec<f64>,
    /// Samples in each bin.
    pub count: Vec<usize>,
    /// `Σ (mean_b / stderr_b)²` over the bins with a finite, positive standard error.
    #[serde(deserialize_with = "null_as_nan")]
    pub chi2: f64,
    /// Number of bins entering `chi2`.
    pub dof: usize,
    /// `P(χ²_dof > chi2)`; `NaN` when `dof == 0`.
    #[serde(deserialize_with = "null_as_nan")]
    pub p_value: f64,
}

/// Residual `r` averaged in `bins` equal-count bins of `x` (sorted by `x`).
///
/// The standard error of bin `b` is `s_b / √(count_b · f)` with `s_b` the sample standard deviation in
/// the bin and `f = (1 − ρ₁)/(1 + ρ₁)`, `ρ₁` being the lag-1 autocorrelation of `r` in time order,
/// clamped to `[0, 0.99]` (the effective-sample-size correction for an AR(1)-like residual). The
/// correction is conservative when consecutive samples fall in different bins.
pub fn binned_view(variable: &str, x: &[f64], r: &[f64], bins: usize) -> BinnedView {
    let n = x.len().min(r.len());
    let (x, r) = (&x[..n], &r[..n]);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut groups = vec![Vec::new(); bins];
    if bins > 0 {
        for (rank, &i) in order.iter().enumerate() {
            groups[rank * bins / n].push(i);
        }
    }
    let centers = groups
        .iter()
        .map(|g| mean_of(g.iter().map(|&i| x[i])))
        .collect();
    summarize(variable, centers, &groups, r)
}

/// Residual `r` folded modulo `period` of `x`: phase `rem_euclid(x, period)/period` in `[0, 1)`, split
/// into `bins` equal-width phase bins, with the same statistics as [`binned_view`].
///
/// `centers` are phases (bin middles). A non-finite or non-positive period leaves every bin empty.
pub fn periodic_view(variable: &str, x: &[f64], r: &[f64], period: f64, bins: usize) -> BinnedView {
    let n = x.len().min(r.len());
    let (x, r) = (&x[..n], &r[..n]);
    let mut groups = vec![Vec::new(); bins];
    if bins > 0 && period.is_finite() && period > 0.0 {
        for (i, &xi) in x.iter().enumerate() {
            let phase = xi.rem_euclid(period) / period;
            if phase.is_finite() {
                let b = ((phase * bins as f64) as usize).min(bins - 1);
                groups[b].push(i);
            }
        }
    }
    let centers = (0..bins).map(|b| (b as f64 + 0.5) / bins as f64).collect();
    summarize(variable, centers, &groups, r)
}

/// Periodogram of the residual in the angle domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnglePeriodogram {
    /// The wavenumbers scanned (cycles per 2π of the angle, i.e. rad⁻¹ in angle units).
    #[serde(deserialize_with = "null_as_nan")]
    pub wavenumbers: Vec<f64>,
    /// `|Σ_j (r_j − r̄) e^{−i k x_j}|² / n` for each wavenumber `k`.
    #[serde(deserialize_with = "null_as_nan")]
    pub power: Vec<f64>,
    /// Wavenumber with the largest power (`NaN` for an empty grid).
    #[serde(deserialize_with = "null_as_nan")]
    pub best_wavenumber: f64,
    /// The corresponding period in the angle, `2π / best_wavenumber`.
    #[serde(deserialize_with = "null_as_nan")]
    pub best_period: f64,
    /// The largest power.
    #[serde(deserialize_with = "null_as_nan")]
    pub best_power: f64,
    /// `best_power` divided by the mean power over the grid: how much the peak stands out.
    #[serde(deserialize_with = "null_as_nan")]
    pub peak_ratio: f64,
}

/// Lomb-like periodogram of `r` against the angle `x` (not against time), evaluated on `wavenumbers`.
///
/// The residual mean is removed first so that small wavenumbers over a short angle range do not pick
/// up the offset. For white noise of variance σ² the power is about σ² at every wavenumber; a term
/// `a·sin(k x)` over a wide range of `x` adds about `a² n / 4` at `k`.
pub fn angle_periodogram(x: &[f64], r: &[f64], wavenumbers: &[f64]) -> AnglePeriodogram {
    let n = x.len().min(r.len());
    let (x, r) = (&x[..n], &r[..n]);
    let m = mean(r);
    let power: Vec<f64> = wavenumbers
        .iter()
        .map(|&k| {
            let (mut re, mut im) = (0.0, 0.0);
            for (&xi, &ri) in x.iter().zip(r) {
                let (s, c) = (k * xi).sin_cos();
                re += (ri - m) * c;
                im -= (ri - m) * s;
            }
            (re * re + im * im) / n as f64
        })
        .collect();
    let best = argbest(&power, |a, b| a > b);
    let (best_wavenumber, best_power) = match best {
        Some(i) => (wavenumbers[i], power[i]),
        None => (f64::NAN, f64::NAN),
    };
    let mean_power = mean(&power);
    AnglePeriodogram {
        wavenumbers: wavenumbers.to_vec(),
        power,
        best_wavenumber,
        best_period: std::f64::consts::TAU / best_wavenumber,
        best_power,
        peak_ratio: best_power / mean_power,
    }
}

/// Residual averaged around the direction reversals of a velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReversalView {
    /// Reversals from positive to negative velocity that were used.
    pub reversals_pos_to_neg: usize,
    /// Reversals from negative to positive velocity that were used.
    pub reversals_neg_to_pos: usize,
    /// Sample offsets from the reversal, `−half..=half`.
    pub offsets: Vec<i64>,
    /// Mean residual at each offset for + → − reversals (`NaN` with no sample).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean_pos_to_neg: Vec<f64>,
    /// Mean residual at each offset for − → + reversals (`NaN` with no sample).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean_neg_to_pos: Vec<f64>,
    /// Standard error at each offset, shared by both directions (see [`reversal_view`]).
    #[serde(deserialize_with = "null_as_nan")]
    pub stderr: Vec<f64>,
    /// Largest `|mean| / stderr` over all offsets and both directions (`NaN` if none is defined).
    #[serde(deserialize_with = "null_as_nan")]
    pub peak_z: f64,
}

/// Residual `r` around the sign changes of `v`, for offsets `−half..=half` samples.
///
/// The sign of `v` is tracked through zeros (a zero sample keeps the previous sign); a reversal is at
/// the first sample that has the new sign, which is offset 0. A reversal closer than `min_gap`
/// samples to the previous *accepted* one is ignored, which suppresses chatter around zero velocity.
/// Window samples outside the record are skipped. `stderr[o]` is the pooled within-direction sample
/// standard deviation at offset `o` divided by the square root of the smaller non-zero event count —
/// conservative for the more frequent direction. Events are treated as independent, which holds when
/// reversals are further apart than the residual's correlation time.
pub fn reversal_view(v: &[f64], r: &[f64], half: usize, min_gap: usize) -> ReversalView {
    let n = v.len().min(r.len());
    let (v, r) = (&v[..n], &r[..n]);
    let mut pos_to_neg = Vec::new();
    let mut neg_to_pos = Vec::new();
    let mut sign = 0i8;
    let mut last: Option<usize> = None;
    for (k, &vk) in v.iter().enumerate() {
        let s = if vk > 0.0 {
            1
        } else if vk < 0.0 {
            -1
        } else {
            0
        };
        if s == 0 || s == sign {
            continue;
        }
        let previous = std::mem::replace(&mut sign, s);
        if previous == 0 || last.is_some_and(|l| k - l < min_gap) {
            continue;
        }
        last = Some(k);
        if s < 0 {
            pos_to_neg.push(k);
        } else {
            neg_to_pos.push(k);
        }
    }
    let offsets: Vec<i64> = (-(half as i64)..=half as i64).collect();
    let mut mean_pn = Vec::with_capacity(offsets.len());
    let mut mean_np = Vec::with_capacity(offsets.len());
    let mut stderr = Vec::with_capacity(offsets.len());
    let mut peak_z = f64::NAN;
    for &o in &offsets {
        let a = Moments::of(window_samples(&pos_to_neg, o, r));
        let b = Moments::of(window_samples(&neg_to_pos, o, r));
        let dof = a.count + b.count;
        let pooled_var = if dof >= 3 {
            (a.ss + b.ss) / (dof as f64 - if a.count > 0 && b.count > 0 { 2.0 } else { 1.0 })
        } else {
            f64::NAN
        };
        let min_count = match (a.count, b.count) {
            (0, c) | (c, 0) => c,
            (c, d) => c.min(d),
        };
        let se = (pooled_var / min_count as f64).sqrt();
        for m in [a.mean, b.mean] {
            let z = m.abs() / se;
            if se > 0.0 && z.is_finite() && !(z <= peak_z) {
                peak_z = z;
            }
        }
        mean_pn.push(a.mean);
        mean_np.push(b.mean);
        stderr.push(se);
    }
    ReversalView {
        reversals_pos_to_neg: pos_to_neg.len(),
        reversals_neg_to_pos: neg_to_pos.len(),
        offsets,
        mean_pos_to_neg: mean_pn,
        mean_neg_to_pos: mean_np,
        stderr,
        peak_z,
    }
}

/// A cost evaluated on a range of integer lags, with its minimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LagScan {
    /// The lags evaluated, `−max_lag..=max_lag`.
    pub lags: Vec<i64>,
    /// The cost at each lag.
    #[serde(deserialize_with = "null_as_nan")]
    pub cost: Vec<f64>,
    /// Lag of the smallest finite cost (0 if no cost is finite).
    pub best_lag: i64,
    /// `best_lag` refined by a parabola through it and its two neighbours, moved by at most half a
    /// sample; equal to `best_lag` at the ends of the range or without upward curvature, `NaN` if no
    /// cost is finite.
    #[serde(deserialize_with = "null_as_nan")]
    pub refined_lag: f64,
}

/// Evaluates `cost(L)` for each integer lag `L` in `−max_lag..=max_lag` and locates its minimum.
///
/// What a lag means is up to the closure; typically the residual sum of squares with one stream
/// shifted by `L` samples. Non-finite costs are never chosen as the minimum.
pub fn lag_scan(max_lag: usize, mut cost: impl FnMut(i64) -> f64) -> LagScan {
    let lags: Vec<i64> = (-(max_lag as i64)..=max_lag as i64).collect();
    let cost: Vec<f64> = lags.iter().map(|&l| cost(l)).collect();
    let Some(i) = argbest(&cost, |a, b| a < b) else {
        return LagScan {
            lags,
            cost,
            best_lag: 0,
            refined_lag: f64::NAN,
        };
    };
    let best_lag = lags[i];
    let mut refined_lag = best_lag as f64;
    if i > 0 && i + 1 < cost.len() {
        let (cm, c0, cp) = (cost[i - 1], cost[i], cost[i + 1]);
        let curvature = cm - 2.0 * c0 + cp;
        if curvature > 0.0 && curvature.is_finite() {
            let delta = 0.5 * (cm - cp) / curvature;
            refined_lag += delta.clamp(-0.5, 0.5);
        }
    }
    LagScan {
        lags,
        cost,
        best_lag,
        refined_lag,
    }
}

/// Survival function `P(X > x)` of the χ² distribution with `dof` degrees of freedom.
///
/// Computed as the regularised upper incomplete gamma function `Q(dof/2, x/2)`. Returns 1 for
/// `x ≤ 0`, 0 for `x = +∞` and `NaN` for a `NaN` argument or a non-positive `dof`.
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    if x.is_nan() || dof.is_nan() || !(dof > 0.0) {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 1.0;
    }
    if x == f64::INFINITY {
        return 0.0;
    }
    gamma_q(0.5 * dof, 0.5 * x)
}

// ---------------------------------------------------------------------------------------------------
// Private helpers.

/// Arithmetic mean (`NaN` for an empty slice).
fn mean(xs: &[f64]) -> f64 {
    mean_of(xs.iter().copied())
}

/// Arithmetic mean of an iterator (`NaN` when empty).
fn mean_of(xs: impl Iterator<Item = f64>) -> f64 {
    let (sum, count) = xs.fold((0.0, 0usize), |(s, c), x| (s + x, c + 1));
    if count == 0 {
        f64::NAN
    } else {
        sum / count as f64
    }
}

/// `Σ_{t≥k} (r_t − m)(r_{t−k} − m)`.
fn autocovariance_sum(r: &[f64], m: f64, k: usize) -> f64 {
    r[k..].iter().zip(r).map(|(a, b)| (a - m) * (b - m)).sum()
}

/// Index of the best finite value under `better(candidate, incumbent)`.
fn argbest(values: &[f64], better: impl Fn(f64, f64) -> bool) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in values.iter().enumerate() {
        if v.is_finite() && best.is_none_or(|b| better(v, values[b])) {
            best = Some(i);
        }
    }
    best
}

/// Cross-correlation at lags `τ ∈ −max_lag..=max_lag`, each evaluated at the sample shift `τ + shift`;
/// the peak is sought among `τ ≥ min_peak_lag` (all lags when `None`).
fn correlate(
    signal: String,
    r: &[f64],
    u: &[f64],
    max_lag: usize,
    shift: i64,
    min_peak_lag: Option<i64>,
) -> CrossCorrelation {
    let n = r.len().min(u.len());
    let (r, u) = (&r[..n], &u[..n]);
    let (rm, um) = (mean(r), mean(u));
    let srr: f64 = r.iter().map(|x| (x - rm) * (x - rm)).sum();
    let suu: f64 = u.iter().map(|x| (x - um) * (x - um)).sum();
    let denom = (srr * suu).sqrt();
    let valid = n >= 2 && denom > 0.0 && denom.is_finite();
    let rho: Vec<f64> = (-(max_lag as i64)..=max_lag as i64)
        .map(|tau| {
            if !valid {
                return f64::NAN;
            }
            let s = tau + shift;
            let (start, end) = (s.max(0), (n as i64).min(n as i64 + s));
            let sum: f64 = (start..end)
                .map(|k| (r[k as usize] - rm) * (u[(k - s) as usize] - um))
                .sum();
            sum / denom
        })
        .collect();
    let first = min_peak_lag.map_or(0, |l| {
        (l + max_lag as i64).clamp(0, rho.len() as i64) as usize
    });
    let abs: Vec<f64> = rho[first..].iter().map(|x| x.abs()).collect();
    let (peak_lag, peak_rho) = match argbest(&abs, |a, b| a > b) {
        Some(j) => ((first + j) as i64 - max_lag as i64, rho[first + j]),
        None => (0, f64::NAN),
    };
    let band = 1.96 / (n as f64).sqrt();
    CrossCorrelation {
        signal,
        max_lag,
        rho,
        peak_lag,
        peak_rho,
        band,
        significant: peak_rho.abs() > band,
    }
}

/// Count, mean and sum of squared deviations of a sample.
struct Moments {
    count: usize,
    mean: f64,
    ss: f64,
}

impl Moments {
    /// Moments of the values produced by `xs` (iterated twice).
    fn of<I: Iterator<Item = f64> + Clone>(xs: I) -> Self {
        let count = xs.clone().count();
        let mean = mean_of(xs.clone());
        let ss = if count == 0 {
            f64::NAN
        } else {
            xs.map(|x| (x - mean) * (x - mean)).sum()
        };
        Self { count, mean, ss }
    }
}

/// Residual samples at offset `o` from each event, skipping those outside the record.
fn window_samples<'a>(
    events: &'a [usize],
    o: i64,
    r: &'a [f64],
) -> impl Iterator<Item = f64> + Clone + 'a {
    events.iter().filter_map(move |&e| {
        let k = e as i64 + o;
        (k >= 0 && (k as usize) < r.len()).then(|| r[k as usize])
    })
}

/// Lag-1 autocorrelation of `r`, clamped to `[0, 0.99]` (0 when undefined).
fn lag1_clamped(r: &[f64]) -> f64 {
    if r.len() < 2 {
        return 0.0;
    }
    let m = mean(r);
    let c0: f64 = r.iter().map(|x| (x - m) * (x - m)).sum();
    let rho = autocovariance_sum(r, m, 1) / c0;
    if rho.is_finite() {
        rho.clamp(0.0, 0.99)
    } else {
        0.0
    }
}

/// Per-bin statistics and the χ² test shared by [`binned_view`] and [`periodic_view`].
fn summarize(variable: &str, centers: Vec<f64>, groups: &[Vec<usize>], r: &[f64]) -> BinnedView {
    let rho1 = lag1_clamped(r);
    let factor = (1.0 - rho1) / (1.0 + rho1);
    let mut means = Vec::with_capacity(groups.len());
    let mut stderr = Vec::with_capacity(groups.len());
    let mut count = Vec::with_capacity(groups.len());
    let (mut chi2, mut dof) = (0.0, 0usize);
    for g in groups {
        let mo = Moments::of(g.iter().map(|&i| r[i]));
        let se = if mo.count >= 2 {
            (mo.ss / (mo.count as f64 - 1.0) / (mo.count as f64 * factor)).sqrt()
        } else {
            f64::NAN
        };
        if se > 0.0 && se.is_finite() && mo.mean.is_finite() {
            chi2 += (mo.mean / se).powi(2);
            dof += 1;
        }
        means.push(mo.mean);
        stderr.push(se);
        count.push(mo.count);
    }
    let (chi2, p_value) = if dof == 0 {
        (f64::NAN, f64::NAN)
    } else {
        (chi2, chi2_sf(chi2, dof as f64))
    };
    BinnedView {
        variable: variable.to_string(),
        centers,
        mean: means,
        stderr,
        count,
        chi2,
        dof,
        p_value,
    }
}

/// `ln Γ(x)` for `x > 0` by the Lanczos approximation (g = 7, nine terms), with reflection below 1/2.
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin().abs()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let series = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    let t = x + G + 0.5;
    0.5 * std::f64::consts::TAU.ln() + (x + 0.5) * t.ln() - t + series.ln()
}

/// Regularised upper incomplete gamma function `Q(a, x)` for `a > 0`, `x > 0`: the power series of
/// `P(a, x)` below `x = a + 1`, a continued fraction (modified Lentz) above.
fn gamma_q(a: f64, x: f64) -> f64 {
    const EPS: f64 = 1e-15;
    const TINY: f64 = 1e-300;
    const MAX_ITER: usize = 10_000;
    let prefactor = (-x + a * x.ln() - ln_gamma(a)).exp();
    if x < a + 1.0 {
        let (mut ap, mut term) = (a, 1.0 / a);
        let mut sum = term;
        for _ in 0..MAX_ITER {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * EPS {
                break;
            }
        }
        (1.0 - sum * prefactor).clamp(0.0, 1.0)
    } else {
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..=MAX_ITER {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < EPS {
                break;
            }
        }
        (prefactor * h).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn noise(seed: u64, n: usize, sigma: f64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, sigma).unwrap();
        (0..n).map(|_| normal.sample(&mut rng)).collect()
    }

    #[test]
    fn chi2_sf_matches_tabulated_quantiles() {
        assert!((chi2_sf(3.841458820694124, 1.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(18.307038053275146, 10.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(6.634896601021214, 1.0) - 0.01).abs() < 1e-6);
        assert!((chi2_sf(124.34211340400407, 100.0) - 0.05).abs() < 1e-6);
        assert_eq!(chi2_sf(0.0, 3.0), 1.0);
        assert!(chi2_sf(1.0, 0.0).is_nan());
    }

    #[test]
    fn chi2_sf_with_two_dof_is_exponential() {
        for &x in &[0.01, 0.5, 1.0, 2.0, 5.0, 20.0, 60.0] {
            let expected = (-x / 2.0_f64).exp();
            assert!(
                (chi2_sf(x, 2.0) - expected).abs() < 1e-12 * expected.max(1e-3),
                "x = {x}"
            );
        }
    }

    #[test]
    fn ljung_box_accepts_white_noise_and_rejects_ar1() {
        let accepted = (0..100)
            .filter(|&seed| ljung_box(&noise(seed, 500, 1.0), 20).p_value > 0.01)
            .count();
        assert!(accepted >= 90, "accepted {accepted} of 100");

        let e = noise(7, 500, 1.0);
        let mut ar = vec![0.0; e.len()];
        for k in 1..e.len() {
            ar[k] = 0.5 * ar[k - 1] + e[k];
        }
        let lb = ljung_box(&ar, 20);
        assert_eq!(lb.lags, 20);
        assert!(lb.p_value < 1e-6, "p = {}", lb.p_value);
    }

    #[test]
    fn ljung_box_is_nan_for_constant_or_short_input() {
        assert!(ljung_box(&[1.0; 50], 10).q.is_nan());
        let short = ljung_box(&[1.0, 2.0], 10);
        assert_eq!(short.lags, 1);
        assert!(ljung_box(&[], 10).p_value.is_nan());
    }

    #[test]
    fn cross_correlation_peaks_at_positive_lag_when_signal_leads() {
        let u = noise(1, 2000, 1.0);
        let e = noise(2, 2000, 0.5);
        let r: Vec<f64> = (0..u.len())
            .map(|k| if k >= 3 { u[k - 3] } else { 0.0 } + e[k])
            .collect();
        let cc = cross_correlation("u", &r, &u, 10);
        assert_eq!(cc.rho.len(), 21);
        assert_eq!(cc.peak_lag, 3);
        assert!(cc.peak_rho > 0.8, "peak ρ = {}", cc.peak_rho);
        assert!(cc.significant);
        // The mirror image: u lagging r gives the negative lag.
        let back = cross_correlation("r", &u, &r, 10);
        assert_eq!(back.peak_lag, -3);
    }

    #[test]
    fn cross_correlation_is_nan_for_constant_signal() {
        let r = noise(3, 100, 1.0);
        let cc = cross_correlation("c", &r, &[2.0; 100], 5);
        assert!(cc.rho.iter().all(|x| x.is_nan()));
        assert!(!cc.significant);
    }

    #[test]
    fn billings_quadratic_test_flags_square_but_not_linear_dependence() {
        let n = 3000;
        for seed in 0..5 {
            let u = noise(10 + seed, n, 1.0);
            let e = noise(20 + seed, n, 0.5);
            let mu2 = u.iter().map(|x| x * x).sum::<f64>() / n as f64;
            let quad: Vec<f64> = u.iter().zip(&e).map(|(a, b)| a * a - mu2 + b).collect();
            let lin: Vec<f64> = u.iter().zip(&e).map(|(a, b)| a + b).collect();

            let t = billings_tests("u", &quad, &u, 10);
            assert_eq!(t[0].signal, "u^2→r");
            assert!(t[0].significant && t[0].peak_lag == 0 && t[0].peak_rho > 0.5);
            // Linear cross-correlation misses the (symmetric) quadratic dependence.
            let linear = cross_correlation("u", &quad, &u, 10);
            assert!(linear.peak_rho.abs() < 4.0 / (n as f64).sqrt());

            // A linear dependence is caught by the linear test but not the quadratic one.
            let t = billings_tests("u", &lin, &u, 10);
            assert!(t[0].peak_rho.abs() < 4.0 / (n as f64).sqrt(), "seed {seed}");
            assert!(cross_correlation("u", &lin, &u, 10).significant);
        }
    }

    #[test]
    fn billings_power_test_flags_signal_dependent_noise_level() {
        let n = 3000;
        let u = noise(30, n, 1.0);
        let e = noise(31, n, 1.0);
        let hetero: Vec<f64> = u.iter().zip(&e).map(|(a, b)| a.abs() * b).collect();
        let t = billings_tests("u", &hetero, &u, 10);
        assert_eq!(t[1].signal, "u^2→r^2");
        assert!(t[1].significant && t[1].peak_lag == 0 && t[1].peak_rho > 0.2);
        // The mean of the residual does not depend on u: the first test stays quiet.
        assert!(t[0].peak_rho.abs() < 4.0 / (n as f64).sqrt());
    }

    #[test]
    fn billings_cross_product_test_flags_white_but_dependent_residual() {
        let n = 4000;
        let u = noise(40, n, 1.0);
        let e = noise(41, n, 1.0);
        // r_k = e_k + 0.5 e_{k−1} u_{k−1}: uncorrelated in time, yet predictable from r_{k−1} u_{k−1}.
        let r: Vec<f64> = (0..n)
            .map(|k| {
                e[k] + if k > 0 {
                    0.5 * e[k - 1] * u[k - 1]
                } else {
                    0.0
                }
            })
            .collect();
        let white = cross_correlation("r", &r, &r, 5);
        assert!(
            white.rho[6].abs() < 4.0 / (n as f64).sqrt(),
            "lag-1 autocorrelation"
        );
        let t = billings_tests("u", &r, &u, 10);
        assert_eq!(t[2].signal, "r→(r·u)");
        assert!(t[2].significant && t[2].peak_lag == 0 && t[2].peak_rho > 0.3);

        let t = billings_tests("u", &e, &u, 10);
        assert!(t[2].peak_rho.abs() < 4.0 / (n as f64).sqrt());
    }

    #[test]
    fn binned_view_detects_step_and_accepts_noise() {
        let n = 5000;
        let x = noise(50, n, 1.0);
        let e = noise(51, n, 1.0);
        let r: Vec<f64> = x
            .iter()
            .zip(&e)
            .map(|(a, b)| 0.1 * a.signum() + b)
            .collect();
        let view = binned_view("x", &x, &r, 10);
        assert_eq!(view.count.iter().sum::<usize>(), n);
        assert!(view.count.iter().all(|&c| c == n / 10));
        assert!(view.centers.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(view.dof, 10);
        assert!(view.p_value < 1e-4, "p = {}", view.p_value);
        assert!(view.mean[0] < 0.0 && view.mean[9] > 0.0);

        let accepted = (0..50)
            .filter(|&s| {
                binned_view(
                    "x",
                    &noise(100 + s, 2000, 1.0),
                    &noise(200 + s, 2000, 1.0),
                    10,
                )
                .p_value
                    > 0.01
            })
            .count();
        assert!(accepted >= 45, "accepted {accepted} of 50");
    }

    #[test]
    fn binned_view_widens_errors_for_correlated_residual() {
        let n = 4000;
        let x = noise(60, n, 1.0);
        let e = noise(61, n, 1.0);
        let mut ar = vec![0.0; n];
        for k in 1..n {
            ar[k] = 0.9 * ar[k - 1] + e[k];
        }
        let corrected = binned_view("x", &x, &ar, 8);
        let white = binned_view("x", &x, &e, 8);
        // Same bins; ρ₁ ≈ 0.9 inflates the stderr by about √19 relative to the sample spread.
        let ratio_ar =
            corrected.stderr[0] / (ar.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let ratio_white =
            white.stderr[0] / (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        assert!(
            ratio_ar / ratio_white > 3.5,
            "ratio {}",
            ratio_ar / ratio_white
        );
    }

    #[test]
    fn binned_view_handles_degenerate_input() {
        let v = binned_view("x", &[1.0, 2.0], &[0.0, 0.0], 4);
        assert_eq!(v.count.iter().sum::<usize>(), 2);
        assert_eq!(v.dof, 0);
        assert!(v.p_value.is_nan());
        let empty = binned_view("x", &[1.0, 2.0], &[0.5, 0.1], 0);
        assert!(empty.mean.is_empty() && empty.chi2.is_nan());
    }

    /// A slow random walk with drift, spanning a wide angle range, and `sin(8.5 x) + noise` on it.
    fn folded_signal(seed: u64, n: usize) -> (Vec<f64>, Vec<f64>) {
        let steps = noise(seed, n, 0.01);
        let mut x = Vec::with_capacity(n);
        let mut acc = 0.0;
        for s in steps {
            acc += 0.002 + s;
            x.push(acc);
        }
        let e = noise(seed + 1, n, 1.0);
        let r = x.iter().zip(&e).map(|(a, b)| (8.5 * a).sin() + b).collect();
        (x, r)
    }

    #[test]
    fn angle_periodogram_finds_period_of_angle_locked_error() {
        let (x, r) = folded_signal(70, 20_000);
        let grid: Vec<f64> = (0..=1900).map(|i| 1.0 + 0.01 * i as f64).collect();
        let pg = angle_periodogram(&x, &r, &grid);
        let truth = std::f64::consts::TAU / 8.5;
        assert!(
            (pg.best_period - truth).abs() < 0.02 * truth,
            "period {}",
            pg.best_period
        );
        assert!(pg.peak_ratio > 20.0, "peak ratio {}", pg.peak_ratio);
    }

    #[test]
    fn periodic_view_folds_the_error_onto_its_phase() {
        let (x, r) = folded_signal(80, 20_000);
        let view = periodic_view("q2", &x, &r, std::f64::consts::TAU / 8.5, 12);
        assert!(view.p_value < 1e-6, "p = {}", view.p_value);
        // sin(2π·phase) peaks at phase 1/4 and bottoms out at 3/4.
        let imax = argbest(&view.mean, |a, b| a > b).unwrap();
        let imin = argbest(&view.mean, |a, b| a < b).unwrap();
        assert!((view.centers[imax] - 0.25).abs() <= 1.0 / 12.0);
        assert!((view.centers[imin] - 0.75).abs() <= 1.0 / 12.0);

        let accepted = (0..30)
            .filter(|&s| {
                let (x, _) = folded_signal(300 + 2 * s, 5000);
                periodic_view("q2", &x, &noise(400 + s, 5000, 1.0), 0.7, 12).p_value > 0.01
            })
            .count();
        assert!(accepted >= 26, "accepted {accepted} of 30");
    }

    /// A velocity that reverses every `period / 2` samples.
    fn square_velocity(n: usize, period: usize) -> Vec<f64> {
        (0..n)
            .map(|k| {
                if (k / (period / 2)) & 1 == 0 {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect()
    }

    #[test]
    fn reversal_view_finds_pulse_at_reversals() {
        let n = 10_000;
        let v = square_velocity(n, 200);
        let mut r = noise(90, n, 1.0);
        for k in 1..n {
            if v[k] != v[k - 1] {
                r[k] += 1.0;
            }
        }
        let view = reversal_view(&v, &r, 20, 10);
        assert_eq!(view.reversals_pos_to_neg + view.reversals_neg_to_pos, 99);
        assert!(view.peak_z > 5.0, "peak z {}", view.peak_z);
        assert_eq!(view.offsets[20], 0);
        assert!(view.mean_pos_to_neg[20] > 0.5 && view.mean_neg_to_pos[20] > 0.5);

        for seed in 0..5 {
            let quiet = reversal_view(&v, &noise(500 + seed, n, 1.0), 20, 10);
            assert!(quiet.peak_z < 4.0, "seed {seed}: peak z {}", quiet.peak_z);
        }
    }

    #[test]
    fn reversal_view_ignores_chatter_and_handles_no_reversal() {
        // +, then chatter (−, +, −) within 3 samples, then steady −: one accepted reversal.
        let v = [1.0, 1.0, 1.0, -1.0, 1.0, -1.0, 0.0, -1.0, -1.0, -1.0];
        let r = [0.0; 10];
        let view = reversal_view(&v, &r, 2, 5);
        assert_eq!(view.reversals_pos_to_neg, 1);
        assert_eq!(view.reversals_neg_to_pos, 0);

        let none = reversal_view(&[1.0; 20], &noise(1, 20, 1.0), 3, 1);
        assert_eq!(none.reversals_pos_to_neg + none.reversals_neg_to_pos, 0);
        assert!(none.peak_z.is_nan());
        assert!(none.mean_pos_to_neg.iter().all(|m| m.is_nan()));
    }

    #[test]
    fn lag_scan_refines_minimum_of_parabola() {
        let scan = lag_scan(10, |l| (l as f64 - 2.3).powi(2));
        assert_eq!(scan.lags.len(), 21);
        assert_eq!(scan.best_lag, 2);
        assert!(
            (scan.refined_lag - 2.3).abs() < 0.05,
            "refined {}",
            scan.refined_lag
        );

        let edge = lag_scan(3, |l| -(l as f64));
        assert_eq!(edge.best_lag, 3);
        assert_eq!(edge.refined_lag, 3.0);

        let none = lag_scan(2, |_| f64::NAN);
        assert!(none.refined_lag.is_nan());
    }
}
