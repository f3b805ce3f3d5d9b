//! What one run of `leg identify` produced, as the table, the JSON and the HTML report read it.

use leg_estimator::identify::Estimate;
use leg_estimator::identify::Method;
use leg_estimator::identify::validate::Validation;
use leg_estimator::model::leg::LegParams;

/// One method's outcome: its estimate and validation, or why it failed.
pub type MethodResult = (Method, Result<(Estimate, Validation), String>);

/// Index of the successful method with the smallest validation Σe²(q1), if any.
pub fn best_method(results: &[MethodResult]) -> Option<usize> {
    results
        .iter()
        .enumerate()
        .filter_map(|(i, (_, r))| r.as_ref().ok().map(|(_, v)| (i, v.q1.sse)))
        .filter(|(_, sse)| sse.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Physical parameters shown in the report (those exported to URDF).
#[derive(Debug, Clone)]
pub struct PhysicalSummary {
    /// Method they were derived from.
    pub method: Method,
    /// The parameters (masses, l1, l2 as assumed; the rest from β̂).
    pub params: LegParams,
    /// First-order σ of (lc1, I1, lc2, I2).
    pub sigma: [f64; 4],
    /// β̂3/β̂5, which equals l1 for a consistent estimate [m].
    pub implied_l1_m: f64,
}
