//! One sample of the sensors, the filters' input.

use crate::interchange::InterchangeRow;

/// One sample of the sensors (SI units, project conventions). `None` = no reading this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Knee angle from the optical encoder [rad].
    pub q2_opt: Option<f64>,
    /// Accelerometer (x_s, y_s) [m/s²].
    pub accel: Option<[f64; 2]>,
    /// Gyroscope z_s [rad/s].
    pub gyro_z: Option<f64>,
}

impl Measurement {
    /// All channels of an interchange row.
    pub fn from_row(r: &InterchangeRow) -> Self {
        Self {
            q2_opt: Some(r.q2_opt),
            accel: Some([r.ax, r.ay]),
            gyro_z: Some(r.gz),
        }
    }
}
