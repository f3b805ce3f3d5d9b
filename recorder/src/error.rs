//! Errors of the recorder crate.

use std::path::PathBuf;

/// Everything that can go wrong while writing, reading or recovering a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The MCAP library reported an error. The message includes what the library wraps (the
    /// operating system's error of a failed write: "No space left on device", "File too large"),
    /// which the library's own message leaves out; so the cause is part of the message, not a
    /// separate source (an error chain would print it twice).
    #[error("{path}: MCAP: {}", mcap_message(cause))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Cause.
        cause: mcap::McapError,
    },
    /// A message could not be decoded with its channel's schema.
    #[error("{path}: channel `{topic}`, message #{index}: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// 0-based index of the message on its channel.
        index: usize,
        /// Cause.
        source: prost::DecodeError,
    },
    /// The file is damaged (truncated, crashed writer) and must be recovered first.
    #[error(
        "{path}: damaged recording: whole records end at byte {offset_bytes} of {file_bytes} \
         ({reason}); nothing after that can be read as it is. Keep what is intact with \
         `leg recover {path} -o <new name>.mcap`, then use the recovered file"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Bytes of whole records before the damage (from the start of the file).
        offset_bytes: u64,
        /// The file's length.
        file_bytes: u64,
        /// What the scan reported.
        reason: String,
    },
    /// The recording's content is not what a leg session should contain.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A session file too large to read in the memory available.
    #[error(
        "{path}: {bytes} bytes would need about {needed} bytes of memory to read, but {available} \
         are available; read it on a machine with more memory, or split the session"
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its length.
        bytes: u64,
        /// Memory reading it would need (estimated).
        needed: u64,
        /// Memory available.
        available: u64,
    },
    /// An interchange CSV could not be read.
    #[error(transparent)]
    Csv(#[from] leg_estimator::interchange::InterchangeError),
    /// A session file that is neither `.mcap` nor `.csv`.
    #[error("{path}: unsupported session format (expected .mcap or .csv)")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
    },
    /// An output that exists, or whose name was taken (see [`crate::output`]).
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// The writer thread of a [`crate::Recorder`] stopped (its error, or a panic).
    #[error("recorder writer thread: {0}")]
    WriterThread(String),
}

impl RecorderError {
    /// An [`RecorderError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
    /// An [`RecorderError::Mcap`] for `path`.
    pub fn mcap(path: impl Into<PathBuf>, source: mcap::McapError) -> Self {
        Self::Mcap {
            path: path.into(),
            cause: source,
        }
    }
}

/// The MCAP library's message followed by those of the errors it wraps.
fn mcap_message(e: &mcap::McapError) -> String {
    use std::fmt::Write;
    let mut s = e.to_string();
    let mut next = std::error::Error::source(e);
    while let Some(inner) = next {
        let _ = write!(s, ": {inner}");
        next = inner.source();
    }
    s
}
