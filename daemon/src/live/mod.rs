//! Live state over iceoryx2: the daemon publishes a [`LiveState`] every control cycle and
//! [`LiveEvent`]s for experiment and fault events; `leg watch`, the Python example and any C/C++ client
//! subscribe read-only through shared memory.
//!
//! Services (with the default prefix `leg`, see [`LiveConfig::prefix`]):
//! - `leg/live/state`: publish-subscribe of [`LiveState`], history 1 (a late joiner gets the latest
//!   sample at once), safe overflow (a slow subscriber loses its oldest samples, the publisher never
//!   waits), at most [`LiveConfig::max_subscribers`] subscribers, one publisher.
//! - `leg/live/events`: publish-subscribe of [`LiveEvent`], history [`LiveConfig::event_history`].
//! - `leg/live/events`: event (notification) service of the same name; each published event also
//!   notifies with the event id = [`EventKind`] value, so clients can sleep on a listener instead of
//!   polling.
//!
//! Stale resources of a crashed daemon are removed by [`cleanup_stale_resources`], which
//! [`LivePublisher::new`] calls before it creates the services.

mod clock;
mod event;
mod publisher;
mod state;
mod subscriber;

pub mod demo;
pub mod perf;

pub use clock::monotonic_ns;
pub use event::{EVENT_TEXT_LEN, EventKind, LIVE_EVENT_TYPE_NAME, LIVE_EVENT_VERSION, LiveEvent};
pub use publisher::{
    CleanupReport, EventPublisher, LivePublisher, PublishFailure, cleanup_stale_resources,
};
pub use state::{
    ExperimentPhase, FieldLayout, LIVE_STATE_SIZE, LIVE_STATE_TYPE_NAME, LIVE_STATE_VERSION,
    LiveState, fault, live_state_layout,
};
pub use subscriber::{EventSubscriber, LiveSubscriber};

/// Default service-name prefix.
pub const DEFAULT_PREFIX: &str = "leg";

/// Configuration of the live-state services (shared by publishers and subscribers).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveConfig {
    /// Service-name prefix; tests use a unique one (e.g. containing the pid) so they do not collide.
    pub prefix: String,
    /// Maximum number of simultaneous live-state subscribers (≥ 8).
    pub max_subscribers: usize,
    /// Per-subscriber receive buffer of the live-state service, samples. When full the oldest sample is
    /// overwritten: a subscriber that reads less often than the cycle sees only the newest samples.
    pub subscriber_buffer: usize,
    /// Number of recent events a late-joining event subscriber receives.
    pub event_history: usize,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            prefix: DEFAULT_PREFIX.to_string(),
            max_subscribers: 16,
            subscriber_buffer: 4,
            event_history: 16,
        }
    }
}

impl LiveConfig {
    /// A default configuration with another prefix.
    pub fn with_prefix(prefix: impl Into<String>) -> Self {
        Self {
            prefix: prefix.into(),
            ..Self::default()
        }
    }

    /// Name of the live-state publish-subscribe service.
    pub fn state_service(&self) -> String {
        format!("{}/live/state", self.prefix)
    }

    /// Name of the events publish-subscribe service and of the event (notification) service.
    pub fn events_service(&self) -> String {
        format!("{}/live/events", self.prefix)
    }
}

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
