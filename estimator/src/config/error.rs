//! What a rig file can get wrong: the error of a load, and the refusal a section's `validate`
//! returns, with the two range checks the sections share.

use std::path::PathBuf;

/// Errors while loading or validating a rig configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read rig config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, a key is unknown, a value has the wrong type or is out of range.
    #[error("{file}: key `{key}`: {message}")]
    Invalid {
        /// The file (or `<embedded default>` / `<string>`).
        file: String,
        /// Dotted path of the offending key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// A value a section's `validate` refuses: the dotted key and what is wrong. [`RigConfig::validate`]
/// adds the file and turns it into [`ConfigError::Invalid`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidValue {
    /// Dotted path of the offending key (`leg.m1_kg`).
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl InvalidValue {
    /// A refusal of `key`.
    pub fn new(key: &str, message: impl Into<String>) -> Self {
        Self {
            key: key.to_string(),
            message: message.into(),
        }
    }

    /// The refusal as a [`ConfigError::Invalid`] of `file`.
    pub fn in_file(self, file: &str) -> ConfigError {
        ConfigError::Invalid {
            file: file.to_string(),
            key: self.key,
            message: self.message,
        }
    }
}

/// Refuse the first of `values` that is not a finite number > 0.
pub(crate) fn positive(values: &[(&str, f64)]) -> Result<(), InvalidValue> {
    for &(key, v) in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(InvalidValue::new(
                key,
                format!("must be a finite number > 0, got {v}"),
            ));
        }
    }
    Ok(())
}

/// Refuse the first of `values` that is not a finite number ≥ 0.
pub(crate) fn non_negative(values: &[(&str, f64)]) -> Result<(), InvalidValue> {
    for &(key, v) in values {
        if !(v.is_finite() && v >= 0.0) {
            return Err(InvalidValue::new(
                key,
                format!("must be a finite number ≥ 0, got {v}"),
            ));
        }
    }
    Ok(())
}
