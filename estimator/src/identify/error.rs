//! Errors of the identification.

/// Errors of the identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// Invalid settings or a session too short for them.
    #[error("identification settings: {0}")]
    Settings(String),
    /// A numerical failure (singular normal equations, non-finite values, divergence).
    #[error("numerical failure: {0}")]
    Numerical(String),
}
