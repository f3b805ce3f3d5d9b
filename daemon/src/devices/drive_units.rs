//! What the drive says about its own units, against the rig's `[drive]` profile: SI unit velocity
//! 0x60A9 and, where the drive has it, the factor group's position encoder resolution 0x608F and
//! gear ratio 0x6091. Read by SDO before the drive is enabled, by a session and by
//! `leg drive check`; a contradiction is refused, an object the drive lacks is noted.

use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::Master;
use leg_drivers::cia402::objects::{ENCODER_RESOLUTION, GEAR_RATIO, SI_UNIT_VELOCITY};
use leg_estimator::RigConfig;

/// How far the drive's gear ratio may be from the rig's (a fraction): the ratio of two integers
/// the drive stores cannot always equal a ratio like 51.0 exactly.
pub const GEAR_RATIO_TOLERANCE: f64 = 1e-3;

/// The drive's encoder increments per motor revolution (0x608F:1 / 0x608F:2) against the rig's
/// `sensors.optical.counts_per_rev`.
pub fn check_encoder_resolution(
    increments: u32,
    revolutions: u32,
    rig: &RigConfig,
) -> Result<String, String> {
    let want = f64::from(rig.sensors.optical.counts_per_rev);
    if revolutions == 0 {
        return Err(format!(
            "the drive's position encoder resolution 0x608F says {increments} increments per 0 revolutions"
        ));
    }
    let have = f64::from(increments) / f64::from(revolutions);
    if (have - want).abs() > 1e-9 * want {
        return Err(format!(
            "the drive counts {have} increments per motor revolution (0x608F), the rig says {want} (sensors.optical.counts_per_rev)"
        ));
    }
    Ok(format!("{have} increments per motor revolution"))
}

/// The drive's gear ratio (0x6091:1 motor revolutions / 0x6091:2 shaft revolutions) against the
/// rig's `motor.gear_ratio`.
pub fn check_gear_ratio(motor: u32, shaft: u32, rig: &RigConfig) -> Result<String, String> {
    let want = rig.motor.gear_ratio;
    if shaft == 0 {
        return Err(format!(
            "the drive's gear ratio 0x6091 says {motor} motor revolutions per 0 shaft revolutions"
        ));
    }
    let have = f64::from(motor) / f64::from(shaft);
    if (have / want - 1.0).abs() > GEAR_RATIO_TOLERANCE {
        return Err(format!(
            "the drive's gear ratio is {have} (0x6091 = {motor}:{shaft}), the rig says {want} (motor.gear_ratio)"
        ));
    }
    Ok(format!("gear ratio {motor}:{shaft}"))
}

/// Read the drive's unit objects and check them against the rig: `Ok` with what was found and
/// checked (one line), `Err` naming both sides of the first contradiction.
pub async fn check_drive_units(
    master: &Master,
    node: NodeId,
    rig: &RigConfig,
) -> Result<String, String> {
    let mut found = Vec::new();
    match master.read_u32(node, SI_UNIT_VELOCITY, 0).await {
        Ok(code) => found.push(format!(
            "0x60A9 = {code:#010x} ({})",
            rig.drive.check_si_unit_velocity(code)?
        )),
        Err(_) => found.push(format!(
            "no 0x60A9: the rig's {} is checked against the change of position during the experiment",
            rig.drive.describe_velocity()
        )),
    }
    let resolution = (
        master.read_u32(node, ENCODER_RESOLUTION, 1).await,
        master.read_u32(node, ENCODER_RESOLUTION, 2).await,
    );
    match resolution {
        (Ok(i), Ok(r)) => found.push(format!("0x608F: {}", check_encoder_resolution(i, r, rig)?)),
        _ => found.push("no 0x608F".into()),
    }
    let gear = (
        master.read_u32(node, GEAR_RATIO, 1).await,
        master.read_u32(node, GEAR_RATIO, 2).await,
    );
    match gear {
        (Ok(m), Ok(s)) => found.push(format!("0x6091: {}", check_gear_ratio(m, s, rig)?)),
        _ => found.push("no 0x6091".into()),
    }
    Ok(found.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_group_must_agree_with_the_rig() {
        let rig = RigConfig::default();
        let counts = rig.sensors.optical.counts_per_rev;
        assert!(check_encoder_resolution(counts, 1, &rig).is_ok());
        assert!(check_encoder_resolution(2 * counts, 2, &rig).is_ok());
        let e = check_encoder_resolution(counts * 4, 1, &rig).unwrap_err();
        assert!(
            e.contains("0x608F") && e.contains("sensors.optical.counts_per_rev"),
            "{e}"
        );
        assert!(check_encoder_resolution(counts, 0, &rig).is_err());
        let g = rig.motor.gear_ratio;
        assert!(check_gear_ratio((g * 1000.0).round() as u32, 1000, &rig).is_ok());
        let e = check_gear_ratio(1, 1, &rig).unwrap_err();
        assert!(
            e.contains("0x6091") && e.contains("motor.gear_ratio"),
            "{e}"
        );
        assert!(check_gear_ratio(1, 0, &rig).is_err());
    }
}
