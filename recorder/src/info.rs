//! [`SessionInfo`]: what a recording says about itself (metadata records and attachments).

use std::collections::BTreeMap;

use leg_estimator::RigConfig;
use leg_estimator::sensors::calibration::Calibration;

/// Name of the metadata record holding the rig configuration (key `toml`).
pub const META_RIG: &str = "rig";
/// Name of the metadata record holding the calibration constants derived from the rig.
pub const META_CALIBRATION: &str = "calibration";
/// Name of the metadata record holding the experiment specification.
pub const META_EXPERIMENT: &str = "experiment";
/// Name of the metadata record holding the software version.
pub const META_SOFTWARE: &str = "software";
/// Name of the metadata record describing the session (source, creation time).
pub const META_SESSION: &str = "session";
/// Name of the metadata record the writer adds on a clean finish (counts, overflow).
pub const META_RECORDER: &str = "recorder";
/// Name of the metadata record `leg recover` adds to a recovered file.
pub const META_RECOVERY: &str = "recovery";

/// A file stored in the recording as an MCAP attachment.
#[derive(Debug, Clone, PartialEq)]
pub struct AttachmentFile {
    /// File name (e.g. `rig.toml`).
    pub name: String,
    /// Media type (e.g. `application/toml`).
    pub media_type: String,
    /// Content.
    pub data: Vec<u8>,
}

/// Everything written at the start of a recording besides the messages.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionInfo {
    /// Where the data come from: `sim`, `import`, `daemon`, `bench`, ...
    pub source: String,
    /// The rig configuration (metadata `rig`, and the derived `calibration`).
    pub rig: Option<RigConfig>,
    /// Experiment specification as key/value pairs (metadata `experiment`).
    pub experiment: BTreeMap<String, String>,
    /// Extra entries for the `session` metadata record.
    pub session: BTreeMap<String, String>,
    /// Configuration files stored verbatim as attachments.
    pub attachments: Vec<AttachmentFile>,
}

impl SessionInfo {
    /// An info with only the source set.
    pub fn new(source: impl Into<String>) -> Self {
        Self {
            source: source.into(),
            ..Self::default()
        }
    }

    /// The metadata records (name → key/value map) this info produces.
    pub fn metadata_records(&self) -> Vec<(String, BTreeMap<String, String>)> {
        let mut out = Vec::new();
        let mut sw = BTreeMap::new();
        sw.insert("name".into(), "leg".into());
        sw.insert("recorder_crate".into(), env!("CARGO_PKG_NAME").into());
        sw.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        sw.insert("format".into(), crate::schema::PACKAGE.into());
        out.push((META_SOFTWARE.to_string(), sw));

        let mut session = self.session.clone();
        session.insert("source".into(), self.source.clone());
        let created = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos().to_string())
            .unwrap_or_default();
        session.insert("created_unix_ns".into(), created);
        out.push((META_SESSION.to_string(), session));

        if let Some(rig) = &self.rig {
            let mut m = BTreeMap::new();
            m.insert("name".into(), rig.name.clone());
            m.insert("toml".into(), rig.to_toml_string());
            out.push((META_RIG.to_string(), m));
            out.push((META_CALIBRATION.to_string(), calibration_map(rig)));
        }
        if !self.experiment.is_empty() {
            out.push((META_EXPERIMENT.to_string(), self.experiment.clone()));
        }
        out
    }
}

/// The calibration constants of `rig`, as printed key/value pairs.
pub fn calibration_map(rig: &RigConfig) -> BTreeMap<String, String> {
    let c = Calibration::from_config(rig);
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put(
        "optical_counts_per_rad",
        c.optical_counts_per_rad.to_string(),
    );
    put("hall_span", c.hall_span.to_string());
    put("hall_pivot_zero", c.hall_pivot_zero.to_string());
    put("hall_knee_zero", c.hall_knee_zero.to_string());
    put("shunt_mid_code", c.shunt_mid_code.to_string());
    put("shunt_max_code", c.shunt_max_code.to_string());
    put("shunt_amps_per_code", c.shunt_amps_per_code.to_string());
    put("knee_torque_per_amp", c.knee_torque_per_amp.to_string());
    put("accel_lsb_m_s2", c.accel_lsb.to_string());
    put("gyro_lsb_rad_s", c.gyro_lsb.to_string());
    put(
        "rated_knee_torque_nm",
        rig.motor.rated_knee_torque_nm().to_string(),
    );
    put("imu_distance_m", rig.sensors.imu.distance_m.to_string());
    put("gravity_m_s2", rig.leg.gravity_m_s2.to_string());
    m
}
