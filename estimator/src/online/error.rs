//! Errors of the online estimators.

/// Errors of the online estimators.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// Parameters could not be loaded or are unusable.
    #[error("filter parameters: {0}")]
    Params(String),
    /// Invalid settings.
    #[error("filter settings: {0}")]
    Settings(String),
}
