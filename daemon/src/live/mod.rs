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
mod config;
mod error;
mod event;
mod publisher;
mod state;
mod subscriber;

pub mod demo;
pub mod perf;

pub use clock::monotonic_ns;
pub use config::{DEFAULT_PREFIX, LiveConfig};
pub use error::LiveError;
pub use event::{EVENT_TEXT_LEN, EventKind, LIVE_EVENT_TYPE_NAME, LIVE_EVENT_VERSION, LiveEvent};
pub use publisher::{
    CleanupReport, EventPublisher, LivePublisher, PublishFailure, cleanup_stale_resources,
};
pub use state::{
    ExperimentPhase, FieldLayout, LIVE_STATE_SIZE, LIVE_STATE_TYPE_NAME, LIVE_STATE_VERSION,
    LiveState, fault, live_state_layout,
};
pub use subscriber::{EventSubscriber, LiveSubscriber};
