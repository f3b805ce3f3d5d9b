//! The simulated bench: the leg plant, optional unmodelled effects and all sensors, stepped at a fixed
//! rate (1 kHz by default) and deterministic for a seed.
//!
//! [`Bench::step`] takes the knee torque for the coming period, returns the sensor readings sampled at
//! the *start* of that period (t_k), then integrates the plant to t_{k+1} with the torque held (ZOH).
//! The mocked CAN drive and sensor board of the drivers crate are driven by this type.

pub mod effects;

use std::collections::VecDeque;

use nalgebra::{Vector1, Vector2};

use crate::config::RigConfig;
use crate::integrate::{ChainState, rk4_zoh};
use crate::model::PlanarChain;
use crate::model::leg::{Beta, Leg};
use crate::sensors::calibration::Calibration;
use crate::sensors::imu_kinematics;
use crate::sensors::noise::SensorNoise;

use effects::PlantEffects;

/// Errors of the simulated bench.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The integration produced a non-finite state or a singular inertia matrix.
    #[error("simulation diverged at t = {t_s:.4} s (state q = {q:?}, q̇ = {qd:?})")]
    Diverged {
        /// Time of the failing step.
        t_s: f64,
        /// Position at the start of the step.
        q: [f64; 2],
        /// Velocity at the start of the step.
        qd: [f64; 2],
    },
}

/// The plant's true motion at a sample instant (not visible to estimators; for tests and truth studies).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// q1, q2 [rad].
    pub q: [f64; 2],
    /// q̇1, q̇2 [rad/s].
    pub qd: [f64; 2],
    /// q̈1, q̈2 [rad/s²] under the torque applied from this instant on (right limit).
    pub qdd: [f64; 2],
    /// q̈1 the IMU samples: the mean of the left and right limits at this instant.
    pub qdd1_imu: f64,
    /// Motor-side knee angle (differs from q2 only with backlash) [rad].
    pub motor_q2: f64,
}

/// Raw sensor readings as the devices deliver them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RawReadings {
    /// Optical encoder position (0x6064), motor counts; 0 ↔ q2 = 0.
    pub optical_counts: i64,
    /// Hall encoder readings (pivot, knee), 0 … 2^bits − 1.
    pub hall_counts: [u32; 2],
    /// Shunt ADC code.
    pub shunt_code: u16,
    /// Accelerometer counts (x_s, y_s, z_s).
    pub accel_counts: [i16; 3],
    /// Gyroscope counts (x_s, y_s, z_s).
    pub gyro_counts: [i16; 3],
    /// Whether the IMU produced a new sample at this step (otherwise the last one is held).
    pub imu_fresh: bool,
}

/// Calibrated readings in SI units and the project's conventions. With ideal sensors they are exact
/// (unquantized); otherwise they are the calibration of [`RawReadings`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SiReadings {
    /// Knee angle from the optical encoder [rad].
    pub q2_opt_rad: f64,
    /// Pivot angle from the Hall encoder [rad].
    pub q1_hall_rad: f64,
    /// Knee angle from the Hall encoder [rad].
    pub q2_hall_rad: f64,
    /// Motor current [A].
    pub current_a: f64,
    /// Knee torque from the current shunt [N·m].
    pub tau2_meas_nm: f64,
    /// Proper acceleration in the sensor frame [m/s²].
    pub accel_m_s2: [f64; 3],
    /// Angular rate in the sensor frame [rad/s].
    pub gyro_rad_s: [f64; 3],
}

/// Everything the bench produces at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BenchSample {
    /// Step index k.
    pub step: u64,
    /// Time t_k [s].
    pub t_s: f64,
    /// Knee torque applied from t_k to t_{k+1} [N·m].
    pub tau_applied_nm: f64,
    /// The plant's true motion.
    pub truth: Truth,
    /// Raw readings.
    pub raw: RawReadings,
    /// Calibrated readings.
    pub si: SiReadings,
}

#[derive(Debug, Clone, Copy)]
struct ImuValue {
    accel: [f64; 3],
    gyro: [f64; 3],
}

/// The simulated bench.
#[derive(Debug, Clone)]
pub struct Bench {
    cfg: RigConfig,
    cal: Calibration,
    leg: Leg,
    beta: Beta,
    effects: PlantEffects,
    state: ChainState<2>,
    step: u64,
    dt: f64,
    noise: SensorNoise,
    gyro_rw_bias: f64,
    imu_every: u64,
    imu_queue: VecDeque<ImuValue>,
    imu_held: Option<(ImuValue, [i16; 3], [i16; 3])>,
    prev_tau: Option<f64>,
}

impl Bench {
    /// A bench with realistic (noisy, quantized) sensors.
    pub fn new(cfg: &RigConfig, seed: u64) -> Self {
        Self::with_noise(cfg, seed, true)
    }

    /// A bench; `noise == false` makes every sensor ideal (no noise, bias, offset or quantization).
    pub fn with_noise(cfg: &RigConfig, seed: u64, noise: bool) -> Self {
        let imu_every = (cfg.simulation.rate_hz / cfg.sensors.imu.rate_hz)
            .round()
            .max(1.0) as u64;
        Self {
            cfg: cfg.clone(),
            cal: Calibration::from_config(cfg),
            leg: Leg::new(cfg.leg.gravity_m_s2),
            beta: cfg.leg.params().beta(),
            effects: PlantEffects::from_config(cfg),
            state: ChainState::at_rest(Vector2::new(
                cfg.simulation.initial_q1_rad,
                cfg.simulation.initial_q2_rad,
            )),
            step: 0,
            dt: cfg.dt(),
            noise: SensorNoise::new(seed, noise),
            gyro_rw_bias: 0.0,
            imu_every,
            imu_queue: VecDeque::with_capacity(cfg.effects.imu_delay.delay_steps as usize + 2),
            imu_held: None,
            prev_tau: None,
        }
    }

    /// The configuration the bench runs.
    pub fn config(&self) -> &RigConfig {
        &self.cfg
    }

    /// The calibration matching the bench's sensors.
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// The true β of the plant (the baseline part; effects come on top).
    pub fn true_beta(&self) -> Beta {
        self.beta
    }

    /// Time of the next sample [s].
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// Step period [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The current true state.
    pub fn state(&self) -> ChainState<2> {
        self.state
    }

    /// Overwrite the true state (tests, scenario set-up).
    pub fn set_state(&mut self, state: ChainState<2>) {
        self.state = state;
        self.prev_tau = None;
    }

    /// True accelerations at (q, q̇) under knee torque `u`, with every enabled plant effect.
    pub fn plant_acceleration(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        u: f64,
    ) -> Option<Vector2<f64>> {
        plant_accel(&self.leg, &self.beta, &self.effects, q, qd, u)
    }

    /// Sample all sensors at t_k with torque `tau_nm` applied from now on, then advance to t_{k+1}.
    pub fn step(&mut self, tau_nm: f64) -> Result<BenchSample, BenchError> {
        let x = self.state;
        let t_s = self.time_s();
        let diverged = || BenchError::Diverged {
            t_s,
            q: [x.q[0], x.q[1]],
            qd: [x.qd[0], x.qd[1]],
        };
        let qdd = self
            .plant_acceleration(&x.q, &x.qd, tau_nm)
            .ok_or_else(diverged)?;
        // The torque steps at t_k (zero-order hold), so q̈ jumps there. The IMU samples the mean of the
        // one-sided accelerations, i.e. the acceleration under the mean of the torques before and after
        // t_k (q̈ is affine in the torque at a fixed state) — what a symmetric anti-aliasing window sees.
        let tau_imu = self.prev_tau.map_or(tau_nm, |p| 0.5 * (p + tau_nm));
        let qdd_imu = self
            .plant_acceleration(&x.q, &x.qd, tau_imu)
            .ok_or_else(diverged)?;
        let sample = self.sample(t_s, tau_nm, &x, &qdd, qdd_imu[0]);
        self.prev_tau = Some(tau_nm);
        let (leg, beta, eff) = (self.leg, self.beta, self.effects);
        let next = rk4_zoh(&x, self.dt, self.cfg.simulation.substeps, |q, qd| {
            plant_accel(&leg, &beta, &eff, q, qd, tau_nm)
                .unwrap_or_else(|| Vector2::repeat(f64::NAN))
        });
        if !next.is_finite() {
            return Err(diverged());
        }
        self.state = next;
        self.step += 1;
        Ok(sample)
    }

    fn sample(
        &mut self,
        t_s: f64,
        tau: f64,
        x: &ChainState<2>,
        qdd: &Vector2<f64>,
        qdd1_imu: f64,
    ) -> BenchSample {
        let cfg = &self.cfg;
        let e = &cfg.effects;
        let cal = self.cal;
        let ideal = !self.noise.enabled();
        let (q1, q2) = (x.q[0], x.q[1]);

        // Optical encoder on the motor side (backlash makes it lead the link in the torque's direction).
        let motor_q2 = if e.backlash.enabled {
            q2 + 0.5 * e.backlash.play_rad * (tau / e.backlash.transition_nm).tanh()
        } else {
            q2
        };
        let optical_counts = cal.optical_counts(motor_q2);

        // Hall encoders.
        let hall_sigma = cfg.sensors.hall.noise_counts;
        let n1 = self.noise.gauss(hall_sigma);
        let n2 = self.noise.gauss(hall_sigma);
        let hall_counts = [
            cal.hall_counts(q1, cal.hall_pivot_zero, n1),
            cal.hall_counts(q2, cal.hall_knee_zero, n2),
        ];

        // Current shunt: what the sensor sees of the applied torque, plus sensor offset and noise.
        let mut tau_seen = tau;
        if e.torque_constant_error.enabled {
            tau_seen *= e.torque_constant_error.scale;
        }
        if e.current_offset.enabled {
            tau_seen += e.current_offset.offset_nm;
        }
        let mut current = tau_seen / cal.knee_torque_per_amp;
        if !ideal {
            current += cfg.sensors.shunt.offset_a + self.noise.gauss(cfg.sensors.shunt.noise_a);
        }
        let shunt_code = cal.shunt_code(current);

        // IMU: exact kinematics, delayed stream, effects, noise; sampled at the IMU rate and held.
        let imu = &cfg.sensors.imu;
        let (a_true, w_true) =
            imu_kinematics(q1, x.qd[0], qdd1_imu, imu.distance_m, cfg.leg.gravity_m_s2);
        self.imu_queue.push_back(ImuValue {
            accel: a_true,
            gyro: w_true,
        });
        let delay = if e.imu_delay.enabled {
            e.imu_delay.delay_steps as usize
        } else {
            0
        };
        while self.imu_queue.len() > delay + 1 {
            self.imu_queue.pop_front();
        }
        let delayed = self.imu_queue.front().copied().unwrap_or(ImuValue {
            accel: a_true,
            gyro: w_true,
        });
        let rate_fs = imu.rate_hz;
        let bias_step = imu.gyro_bias_random_walk_rad_s2_rthz * (1.0 / rate_fs).sqrt();
        let fresh = self.step.is_multiple_of(self.imu_every) || self.imu_held.is_none();
        if fresh {
            let mut a = delayed.accel;
            if e.accel_misalignment.enabled {
                let (s, c) = e.accel_misalignment.angle_rad.sin_cos();
                a = [c * a[0] + s * a[1], -s * a[0] + c * a[1], a[2]];
            }
            let mut w = delayed.gyro;
            if e.gyro_bias.enabled {
                w[2] += e.gyro_bias.bias_rad_s;
            }
            if !ideal {
                let sa = imu.accel_noise_density_m_s2_rthz * rate_fs.sqrt();
                let sg = imu.gyro_noise_density_rad_s_rthz * rate_fs.sqrt();
                for (i, ai) in a.iter_mut().enumerate() {
                    *ai += imu.accel_bias_m_s2[i] + self.noise.gauss(sa);
                }
                self.gyro_rw_bias += self.noise.gauss(bias_step);
                w[2] += self.gyro_rw_bias;
                for wi in w.iter_mut() {
                    *wi += self.noise.gauss(sg);
                }
            }
            let ac = a.map(|v| cal.accel_counts(v));
            let wc = w.map(|v| cal.gyro_counts(v));
            let si = if ideal {
                ImuValue { accel: a, gyro: w }
            } else {
                ImuValue {
                    accel: ac.map(|c| cal.accel_m_s2(c)),
                    gyro: wc.map(|c| cal.gyro_rad_s(c)),
                }
            };
            self.imu_held = Some((si, ac, wc));
        }
        let (imu_si, accel_counts, gyro_counts) =
            self.imu_held.unwrap_or((delayed, [0; 3], [0; 3]));

        let raw = RawReadings {
            optical_counts,
            hall_counts,
            shunt_code,
            accel_counts,
            gyro_counts,
            imu_fresh: fresh,
        };
        let si = if ideal {
            SiReadings {
                q2_opt_rad: motor_q2,
                q1_hall_rad: q1,
                q2_hall_rad: q2,
                current_a: current,
                tau2_meas_nm: tau_seen,
                accel_m_s2: imu_si.accel,
                gyro_rad_s: imu_si.gyro,
            }
        } else {
            SiReadings {
                q2_opt_rad: cal.optical_rad(optical_counts),
                q1_hall_rad: cal.hall_pivot_rad(hall_counts[0]),
                q2_hall_rad: cal.hall_knee_rad(hall_counts[1]),
                current_a: cal.current_a(shunt_code),
                tau2_meas_nm: cal.knee_torque_nm(shunt_code),
                accel_m_s2: imu_si.accel,
                gyro_rad_s: imu_si.gyro,
            }
        };
        BenchSample {
            step: self.step,
            t_s,
            tau_applied_nm: tau,
            truth: Truth {
                q: [q1, q2],
                qd: [x.qd[0], x.qd[1]],
                qdd: [qdd[0], qdd[1]],
                qdd1_imu,
                motor_q2,
            },
            raw,
            si,
        }
    }
}

/// Plant accelerations: D(q)+armature, model Coriolis and gravity, simulation friction and effects.
fn plant_accel(
    leg: &Leg,
    beta: &Beta,
    eff: &PlantEffects,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    u: f64,
) -> Option<Vector2<f64>> {
    let mut d = leg.mass_matrix(beta, q);
    d[(1, 1)] += eff.armature;
    let applied = leg.input_matrix() * Vector1::new(u + eff.knee_position_torque(q[1]));
    let rhs = applied - leg.coriolis(beta, q, qd) - leg.gravity(beta, q) - eff.friction(qd);
    d.cholesky().map(|c| c.solve(&rhs))
}
