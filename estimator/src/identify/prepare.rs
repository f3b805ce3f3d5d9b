//! Preprocessing shared by every estimator: zero-phase low-pass filtering, decimation and filtered
//! central differences, trimmed to the samples where all derivatives are genuine.

use super::dataset::Dataset;
use super::diff::{central_difference, decimate, fcd, valid_range};
use super::error::IdentifyError;
use super::filter::{TransferFunction, butter_lowpass, filtfilt, filtfilt_or_pass};
use super::knee_cutoff;
use super::regressor::{Sample, coulomb};

/// Preprocessing settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PrepSettings {
    /// Butterworth order.
    pub order: usize,
    /// Cut-off (−3 dB of one pass) of the low-pass applied to every signal [Hz].
    pub cutoff_hz: f64,
    /// Half-width n_cd of the central differences (3.83)–(3.84), in (decimated) samples.
    pub n_cd: usize,
    /// Keep every `decimate`-th sample after filtering (1 = none).
    pub decimate: usize,
    /// Samples discarded at each end beyond the central-difference margin, in periods of the
    /// cut-off (1/f_c): the forward–backward filter's edge transients, harmless on the signals
    /// themselves, are amplified by the differences.
    pub edge_periods: f64,
    /// Coulomb shape of the model: 0 = sign() as in (3.89); v_s > 0 = tanh(q̇/v_s) (the simulated
    /// bench's regularization, `simulation.coulomb_smoothing_rad_s`) [rad/s].
    pub coulomb_smoothing_rad_s: f64,
    /// Cut-off of the second, wide-band version of the optical knee angle and its derivatives
    /// (`q2_w`, `qd2_w`, `qdd2_w`) used by `ml_latent`, whose IMU and torque residuals are
    /// unfiltered: the precise optical encoder needs little filtering, and the narrow default
    /// cut-off smooths away the q̈2 kinks of the friction torque at knee reversals [Hz].
    pub knee_wide_cutoff_hz: f64,
    /// Central-difference half-width of the wide-band knee signals [samples].
    pub knee_wide_n_cd: usize,
    /// `Some(r)`: `knee_wide_cutoff_hz` is the highest candidate, and the cut-off is lowered by
    /// steps of √2 (not below `cutoff_hz`) until the optical encoder's noise power in `qdd2_w` is at
    /// most `r` times the knee acceleration's (`identify::knee_cutoff`); `None`: the cut-off is
    /// `knee_wide_cutoff_hz`.
    pub knee_wide_max_noise_ratio: Option<f64>,
}

impl Default for PrepSettings {
    fn default() -> Self {
        Self {
            order: 4,
            cutoff_hz: 10.0,
            n_cd: 5,
            decimate: 1,
            edge_periods: 3.0,
            coulomb_smoothing_rad_s: 0.0,
            knee_wide_cutoff_hz: 80.0,
            knee_wide_n_cd: 1,
            knee_wide_max_noise_ratio: Some(knee_cutoff::DEFAULT_MAX_NOISE_RATIO),
        }
    }
}

impl PrepSettings {
    /// These settings with the wide-band knee cut-off fixed at `fixed` [Hz]; `None`: unchanged.
    pub fn with_fixed_knee_cutoff(&self, fixed: Option<f64>) -> Self {
        match fixed {
            Some(fc) => Self {
                knee_wide_cutoff_hz: fc,
                knee_wide_max_noise_ratio: None,
                ..self.clone()
            },
            None => self.clone(),
        }
    }

    /// These settings with the wide-band knee cut-off fixed at the one `p` was formed with: for
    /// the held-out part of a session, which must see the knee through the same filter as the part
    /// the model was identified on.
    pub fn with_knee_cutoff_of(&self, p: &Prepared) -> Self {
        self.with_fixed_knee_cutoff(Some(p.knee_cutoff.cutoff_hz))
    }
}

/// Preprocessed session on the trimmed grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// Sampling period after decimation [s].
    pub ts: f64,
    /// g [m/s²].
    pub g: f64,
    /// l_s [m].
    pub l_s: f64,
    /// Coulomb shape v_s of the model (0 = sign()) [rad/s]: the knee's, and the pivot's unless
    /// [`pivot_coulomb_vs`](Self::pivot_coulomb_vs) gives the pivot its own.
    pub coulomb_vs: f64,
    /// The pivot's own Coulomb shape v_s (0 = sign()) [rad/s] when it differs from the knee's
    /// (`None`: both joints share `coulomb_vs`). Only the latent-q1 ML reads it.
    pub pivot_coulomb_vs: Option<f64>,
    /// Stick band [rad/s] of the latent ML (0 = none): while a joint's measured velocity (gyro for
    /// the pivot, encoder for the knee) is below it, its Coulomb friction may take any value up to
    /// its Coulomb level (a Karnopp stick phase), see [`crate::identify::latent::band_sample_cost`].
    pub stick_band_rad_s: f64,
    /// Time [s].
    pub t: Vec<f64>,
    /// Measured knee torque, unfiltered [N·m].
    pub tau2: Vec<f64>,
    /// Measured knee torque, low-passed like the kinematics [N·m].
    pub tau2_f: Vec<f64>,
    /// Knee angle (optical, filtered) [rad].
    pub q2: Vec<f64>,
    /// q̇2 by filtered central differences [rad/s].
    pub qd2: Vec<f64>,
    /// q̈2 by filtered central differences [rad/s²].
    pub qdd2: Vec<f64>,
    /// The wide-band cut-off the knee signals `q2_w`, `qd2_w`, `qdd2_w` were formed with
    /// (`PrepSettings::knee_wide_cutoff_hz`, or lower as chosen by `knee_wide_max_noise_ratio`),
    /// and the optical encoder's estimated noise share of `qdd2_w` there: about the fraction by
    /// which that noise biases the knee's inertial parameters towards zero.
    pub knee_cutoff: knee_cutoff::KneeCutoff,
    /// Knee angle (optical) low-passed at the wide-band cut-off `knee_cutoff` [rad].
    pub q2_w: Vec<f64>,
    /// q̇2 from `q2_w` by central differences (half-width `knee_wide_n_cd`) [rad/s].
    pub qd2_w: Vec<f64>,
    /// q̈2 from `q2_w` by filtered central differences [rad/s²].
    pub qdd2_w: Vec<f64>,
    /// The zero-phase low-pass that formed `q2_w`, at the decimated rate (`None`: none). The
    /// latent ML, MLE-IMU (with its wide-band knee signals) and the discrepancy library pass their
    /// knee friction columns through it (`identify::latent::through_knee_filter`): q̈2_w sees the
    /// friction torque's steps at knee reversals through this filter, so the friction column the
    /// torque row balances them with must see them the same way.
    pub knee_wide_filter: Option<TransferFunction>,
    /// The common zero-phase low-pass (`cutoff_hz`) at the decimated rate (`None`: none). The
    /// methods on the 10 Hz signals (WLS-Hall, WLS-IMU, RLS, MLE-IMU without its wide-band knee
    /// signals) and the validation's torque prediction pass their knee Coulomb column through it,
    /// for the reason `knee_wide_filter` serves the latent ML: their torque target went through
    /// this filter (`identify::wls::narrow_knee_coulomb_column`).
    pub narrow_filter: Option<TransferFunction>,
    /// Pivot angle (Hall, filtered) [rad] — benchmark only.
    pub q1_hall: Vec<f64>,
    /// q̇1 from the Hall encoder [rad/s] — benchmark only.
    pub qd1_hall: Vec<f64>,
    /// q̈1 from the Hall encoder [rad/s²] — benchmark only.
    pub qdd1_hall: Vec<f64>,
    /// Knee angle (Hall, filtered) [rad] — benchmark only.
    pub q2_hall: Vec<f64>,
    /// q̇2 from the Hall encoder [rad/s] — benchmark only.
    pub qd2_hall: Vec<f64>,
    /// Accelerometer x_s, unfiltered [m/s²].
    pub ax: Vec<f64>,
    /// Accelerometer y_s, unfiltered [m/s²].
    pub ay: Vec<f64>,
    /// Gyroscope z_s, unfiltered [rad/s].
    pub gz: Vec<f64>,
    /// Filtered gyroscope z_s: the IMU's q̇1 [rad/s].
    pub qd1_imu: Vec<f64>,
    /// Central difference of the filtered gyroscope: the IMU's q̈1 [rad/s²].
    pub qdd1_imu: Vec<f64>,
    /// sin q1 from the measurement model, (a_x,f − l_s q̈1)/g.
    pub s1_imu: Vec<f64>,
    /// cos q1 from the measurement model, (a_y,f − l_s q̇1²)/g.
    pub c1_imu: Vec<f64>,
}

impl Prepared {
    /// The same data with the model's Coulomb shape v_s set to `vs` (0 = sign()) [rad/s].
    pub fn with_coulomb_vs(&self, vs: f64) -> Self {
        Self {
            coulomb_vs: vs,
            ..self.clone()
        }
    }

    /// The same data with the pivot's own Coulomb shape set to `vs` (`None`: the knee's) [rad/s].
    pub fn with_pivot_coulomb_vs(&self, vs: Option<f64>) -> Self {
        Self {
            pivot_coulomb_vs: vs,
            ..self.clone()
        }
    }

    /// The pivot's Coulomb shape v_s (0 = sign()) [rad/s]: its own, or the knee's.
    pub fn pivot_vs(&self) -> f64 {
        self.pivot_coulomb_vs.unwrap_or(self.coulomb_vs)
    }

    /// The same data with the stick band set to `band` (0 = none) [rad/s].
    pub fn with_stick_band(&self, band: f64) -> Self {
        Self {
            stick_band_rad_s: band,
            ..self.clone()
        }
    }

    /// Filter, decimate, differentiate and trim `data`.
    pub fn new(data: &Dataset, s: &PrepSettings) -> Result<Self, IdentifyError> {
        let fs = 1.0 / data.ts;
        let tf = butter_lowpass(s.order, s.cutoff_hz, fs)?;
        let f = |x: &[f64]| -> Result<Vec<f64>, IdentifyError> {
            Ok(decimate(&filtfilt(&tf, x)?, s.decimate))
        };
        let d = |x: &[f64]| decimate(x, s.decimate);
        let ts = data.ts * s.decimate.max(1) as f64;
        let q2 = f(&data.q2_opt)?;
        let (qd2, qdd2) = fcd(&q2, s.n_cd, ts);
        let q1_hall = f(&data.q1_hall)?;
        let (qd1_hall, qdd1_hall) = fcd(&q1_hall, s.n_cd, ts);
        let q2_hall = f(&data.q2_hall)?;
        let qd2_hall = central_difference(&q2_hall, s.n_cd, ts);
        let ax_f = f(&data.ax)?;
        let ay_f = f(&data.ay)?;
        let qd1_imu = f(&data.gz)?;
        let qdd1_imu = central_difference(&qd1_imu, s.n_cd, ts);
        let (g, l_s) = (data.g, data.l_s);
        let s1_imu: Vec<f64> = ax_f
            .iter()
            .zip(&qdd1_imu)
            .map(|(a, qdd)| (a - l_s * qdd) / g)
            .collect();
        let c1_imu: Vec<f64> = ay_f
            .iter()
            .zip(&qd1_imu)
            .map(|(a, qd)| (a - l_s * qd * qd) / g)
            .collect();
        let tau2_f = f(&data.tau2)?;
        let r0 = valid_range(q2.len(), s.n_cd.max(s.knee_wide_n_cd));
        let extra = (s.edge_periods.max(0.0) / (s.cutoff_hz * ts)).ceil() as usize;
        let r = (r0.start + extra)..r0.end.saturating_sub(extra);
        if r.end < r.start + 10 {
            return Err(IdentifyError::Settings(format!(
                "session too short: {} samples after decimation by {} and n_cd = {}",
                q2.len(),
                s.decimate,
                s.n_cd
            )));
        }
        let fs_dec = 1.0 / ts;
        let highest = s.knee_wide_cutoff_hz.min(0.45 * fs_dec).max(s.cutoff_hz);
        let noise_var = knee_cutoff::encoder_noise_variance(&data.q2_opt);
        let gain = |fc: f64, n_cd: usize| -> Result<f64, IdentifyError> {
            Ok(knee_cutoff::acceleration_noise_gain(
                &butter_lowpass(s.order, fc, fs)?,
                s.decimate,
                n_cd,
                ts,
            ))
        };
        // The knee acceleration's power, below the narrow cut-off, without its own noise.
        let narrow_power = qdd2[r.clone()].iter().map(|a| a * a).sum::<f64>() / r.len() as f64;
        let signal = narrow_power - noise_var * gain(s.cutoff_hz.min(0.45 * fs_dec), s.n_cd)?;
        let ratio_at = |fc: f64| match gain(fc, s.knee_wide_n_cd) {
            Ok(g) if signal > 0.0 => noise_var * g / signal,
            _ => f64::INFINITY,
        };
        let knee_cutoff = match s.knee_wide_max_noise_ratio {
            Some(max) => knee_cutoff::choose(highest, s.cutoff_hz, max, ratio_at),
            None => knee_cutoff::KneeCutoff {
                cutoff_hz: highest,
                noise_ratio: ratio_at(highest),
            },
        };
        let wide_cut = knee_cutoff.cutoff_hz;
        let tf_w = butter_lowpass(s.order, wide_cut, fs)?;
        let q2_w = decimate(&filtfilt(&tf_w, &data.q2_opt)?, s.decimate);
        let (qd2_w, qdd2_w) = fcd(&q2_w, s.knee_wide_n_cd, ts);
        let cut = |v: Vec<f64>| v[r.clone()].to_vec();
        Ok(Self {
            ts,
            g,
            l_s,
            coulomb_vs: s.coulomb_smoothing_rad_s.max(0.0),
            pivot_coulomb_vs: None,
            stick_band_rad_s: 0.0,
            t: cut(d(&data.t)),
            tau2: cut(d(&data.tau2)),
            tau2_f: cut(tau2_f),
            q2: cut(q2),
            qd2: cut(qd2),
            qdd2: cut(qdd2),
            knee_cutoff,
            q2_w: cut(q2_w),
            qd2_w: cut(qd2_w),
            qdd2_w: cut(qdd2_w),
            knee_wide_filter: Some(butter_lowpass(s.order, wide_cut, fs_dec)?),
            narrow_filter: Some(butter_lowpass(
                s.order,
                s.cutoff_hz.min(0.45 * fs_dec),
                fs_dec,
            )?),
            q1_hall: cut(q1_hall),
            qd1_hall: cut(qd1_hall),
            qdd1_hall: cut(qdd1_hall),
            q2_hall: cut(q2_hall),
            qd2_hall: cut(qd2_hall),
            ax: cut(d(&data.ax)),
            ay: cut(d(&data.ay)),
            gz: cut(d(&data.gz)),
            qd1_imu: cut(qd1_imu),
            qdd1_imu: cut(qdd1_imu),
            s1_imu: cut(s1_imu),
            c1_imu: cut(c1_imu),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The knee's Coulomb column: the law's shape at the wide-band knee velocity `qd2_w`, passed
    /// through `filter` (the one the regression's torque and knee signals went through; see
    /// `knee_wide_filter` and `narrow_filter`).
    pub(crate) fn knee_coulomb_through(&self, filter: Option<&TransferFunction>) -> Vec<f64> {
        let x = self
            .qd2_w
            .iter()
            .map(|v| coulomb(*v, self.coulomb_vs))
            .collect();
        filtfilt_or_pass(filter, x)
    }

    /// The regressor sample at `k` on the Hall benchmark's pivot kinematics and the filtered optical
    /// knee signals (WLS-Hall, and the torque predictions of the validation).
    pub fn hall_sample(&self, k: usize) -> Sample {
        let (s1, c1) = self.q1_hall[k].sin_cos();
        Sample {
            s1,
            c1,
            qd1: self.qd1_hall[k],
            qdd1: self.qdd1_hall[k],
            q2: self.q2[k],
            qd2: self.qd2[k],
            qdd2: self.qdd2[k],
        }
    }
}
