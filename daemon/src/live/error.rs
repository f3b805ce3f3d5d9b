//! What can go wrong publishing or reading live state.

/// Errors of the live-state services. iceoryx2's own error is kept as text in `reason`.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The configuration is not usable.
    #[error("invalid live-state configuration: {0}")]
    Config(String),
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node: {reason}")]
    Node {
        /// iceoryx2's error.
        reason: String,
    },
    /// A service could not be created or opened.
    #[error("cannot open service '{service}': {reason}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// No service of that name exists: no daemon has published live state (or it exited).
    #[error(
        "no daemon is publishing on '{service}' (is legd running, with the same --service-prefix?)"
    )]
    NotPublished {
        /// Service name.
        service: String,
    },
    /// A port (publisher, subscriber, notifier) could not be created.
    #[error("cannot create a {port} on '{service}': {reason}")]
    Port {
        /// Port kind.
        port: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// Sending or receiving failed.
    #[error("{op} on '{service}' failed: {reason}")]
    Transfer {
        /// Operation.
        op: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
}
