//! Where live state is published: the iceoryx2 service names and the publishing options.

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
