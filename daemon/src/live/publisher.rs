//! The daemon side: the per-cycle live-state publisher, the event publisher and the start-up cleanup.

use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2::node::NodeView;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;

use super::clock::monotonic_ns;
use super::config::LiveConfig;
use super::error::LiveError;
use super::event::LiveEvent;
use super::state::LiveState;

/// Node name of the daemon's iceoryx2 node.
const DAEMON_NODE_NAME: &str = "legd";

/// Why one [`LivePublisher::publish`] call did not deliver. Cheap to return (no allocation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PublishFailure {
    /// No sample could be loaned from the shared-memory pool.
    #[error("no free live-state sample to loan")]
    Loan,
    /// The sample could not be delivered.
    #[error("sending the live-state sample failed")]
    Send,
}

/// Result of [`cleanup_stale_resources`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes found and removed.
    pub cleaned: usize,
    /// Dead nodes found but not removable (e.g. owned by another user).
    pub failed: usize,
}

/// Remove the shared-memory resources left by iceoryx2 nodes whose process died (e.g. a `legd` killed
/// with SIGKILL): their publisher slots, connections and service references. Safe to call while other
/// live processes use the same services; only dead nodes are touched.
pub fn cleanup_stale_resources() -> Result<CleanupReport, LiveError> {
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            let pid = view.details().as_ref().map(|d| d.process_id().value());
            match view.try_remove_stale_resources() {
                Ok(()) => {
                    report.cleaned += 1;
                    tracing::info!(?pid, "removed stale iceoryx2 resources of a dead node");
                }
                Err(e) => {
                    report.failed += 1;
                    tracing::warn!(
                        ?pid,
                        "cannot remove stale iceoryx2 resources of a dead node: {e:?}"
                    );
                }
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| LiveError::Node {
        reason: format!("listing iceoryx2 nodes: {e:?}"),
    })?;
    Ok(report)
}

/// Create an iceoryx2 node that leaves SIGINT/SIGTERM to the process (the daemon handles them itself).
pub(crate) fn create_node<S: Service>(name: &str) -> Result<Node<S>, LiveError> {
    let name = NodeName::new(name).map_err(|e| LiveError::Node {
        reason: format!("node name {name:?}: {e:?}"),
    })?;
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| LiveError::Node {
            reason: format!("{e:?}"),
        })
}

/// Parse a service name.
pub(crate) fn service_name(name: &str) -> Result<ServiceName, LiveError> {
    ServiceName::new(name).map_err(|e| LiveError::Config(format!("service name {name:?}: {e:?}")))
}

/// Open or create the live-state service with the daemon's settings.
pub(crate) fn open_or_create_state_service<S: Service>(
    node: &Node<S>,
    config: &LiveConfig,
) -> Result<publish_subscribe::PortFactory<S, LiveState, ()>, LiveError> {
    let name = config.state_service();
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<LiveState>()
        .history_size(1)
        .subscriber_max_buffer_size(config.subscriber_buffer)
        .subscriber_max_borrowed_samples(2)
        .max_subscribers(config.max_subscribers)
        .max_publishers(1)
        .max_nodes(config.max_subscribers + 4)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| LiveError::Service {
            service: name,
            reason: format!("{e:?}"),
        })
}

/// Open or create the events publish-subscribe service.
pub(crate) fn open_or_create_events_service<S: Service>(
    node: &Node<S>,
    config: &LiveConfig,
) -> Result<publish_subscribe::PortFactory<S, LiveEvent, ()>, LiveError> {
    let name = config.events_service();
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<LiveEvent>()
        .history_size(config.event_history)
        .subscriber_max_buffer_size(config.event_history)
        .subscriber_max_borrowed_samples(2)
        .max_subscribers(config.max_subscribers)
        .max_publishers(4)
        .max_nodes(config.max_subscribers + 8)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| LiveError::Service {
            service: name,
            reason: format!("{e:?}"),
        })
}

/// Open or create the event (notification) service that accompanies the events records.
pub(crate) fn open_or_create_notify_service<S: Service>(
    node: &Node<S>,
    config: &LiveConfig,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, LiveError> {
    let name = config.events_service();
    node.service_builder(&service_name(&name)?)
        .event()
        .max_notifiers(4)
        .max_listeners(config.max_subscribers)
        .max_nodes(config.max_subscribers + 8)
        .event_id_max_value(16)
        .open_or_create()
        .map_err(|e| LiveError::Service {
            service: format!("{name} (event)"),
            reason: format!("{e:?}"),
        })
}

fn validate(config: &LiveConfig) -> Result<(), LiveError> {
    if config.max_subscribers < 8 {
        return Err(LiveError::Config(format!(
            "max_subscribers must be at least 8, got {}",
            config.max_subscribers
        )));
    }
    if config.subscriber_buffer == 0 || config.event_history == 0 {
        return Err(LiveError::Config(
            "subscriber_buffer and event_history must be at least 1".into(),
        ));
    }
    Ok(())
}

/// Publishes one [`LiveState`] per control cycle.
///
/// Create it on the thread that publishes (it is not `Send`: iceoryx2's single-threaded `ipc` service
/// has no locks). [`publish`](Self::publish) loans a sample from preallocated shared memory, writes
/// it and sends it: no lock, no system call, and no waiting on subscribers — a subscriber whose
/// buffer is full loses its oldest sample (safe overflow; the unable-to-deliver strategy is
/// `DiscardData`). It does allocate: iceoryx2 0.10 boxes a small reference-counted state for every
/// loaned sample, which is why the daemon publishes from its logger thread, not the control cycle.
pub struct LivePublisher {
    publisher: Publisher<ipc::Service, LiveState, ()>,
    service: publish_subscribe::PortFactory<ipc::Service, LiveState, ()>,
    node: Node<ipc::Service>,
    service_name: String,
    published: u64,
    failures: u64,
}

impl std::fmt::Debug for LivePublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LivePublisher")
            .field("service", &self.service_name)
            .field("published", &self.published)
            .field("failures", &self.failures)
            .finish_non_exhaustive()
    }
}

impl LivePublisher {
    /// Clean stale resources of crashed daemons, then open or create the live-state service and its
    /// publisher. Fails if another live process already publishes on this service (one publisher).
    pub fn new(config: &LiveConfig) -> Result<Self, LiveError> {
        validate(config)?;
        let report = cleanup_stale_resources()?;
        if report.cleaned > 0 || report.failed > 0 {
            tracing::info!(
                cleaned = report.cleaned,
                failed = report.failed,
                "iceoryx2 start-up cleanup"
            );
        }
        let node = create_node::<ipc::Service>(DAEMON_NODE_NAME)?;
        let service = open_or_create_state_service(&node, config)?;
        let service_name = config.state_service();
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| LiveError::Port {
                port: "publisher",
                service: service_name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            publisher,
            service,
            node,
            service_name,
            published: 0,
            failures: 0,
        })
    }

    /// Publish `state` to every subscriber (and as the history sample for late joiners), stamping
    /// [`LiveState::publish_time_ns`]. Never blocks. Returns the number of subscribers it reached.
    pub fn publish(&mut self, state: &LiveState) -> Result<usize, PublishFailure> {
        let sample = match self.publisher.loan_uninit() {
            Ok(s) => s,
            Err(_) => {
                self.failures += 1;
                return Err(PublishFailure::Loan);
            }
        };
        let mut value = *state;
        value.publish_time_ns = monotonic_ns();
        let sample = sample.write_payload(value);
        match sample.send() {
            Ok(n) => {
                self.published += 1;
                Ok(n)
            }
            Err(_) => {
                self.failures += 1;
                Err(PublishFailure::Send)
            }
        }
    }

    /// Attach subscribers that joined since the last call and hand them the history sample. `publish`
    /// does this on every call; call it only while not publishing (e.g. paused) so late joiners still
    /// get the latest value.
    pub fn update_connections(&self) -> Result<(), LiveError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| LiveError::Transfer {
                op: "updating connections",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            })
    }

    /// Samples published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Failed publish calls so far.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// Subscribers currently attached to the live-state service.
    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// The live-state service name.
    pub fn service_name(&self) -> &str {
        &self.service_name
    }

    /// The iceoryx2 node id, as text (for logs and tests).
    pub fn node_id(&self) -> String {
        format!("{:?}", self.node.id())
    }
}

/// Publishes [`LiveEvent`] records and notifies listeners. `Send + Sync` (iceoryx2's thread-safe
/// `ipc` flavour): share it between the control thread and the command interface. Events are rare;
/// `emit` does not wait on subscribers either.
pub struct EventPublisher {
    publisher: Publisher<ipc_threadsafe::Service, LiveEvent, ()>,
    notifier: Notifier<ipc_threadsafe::Service>,
    _notify_service: iceoryx2::service::port_factory::event::PortFactory<ipc_threadsafe::Service>,
    _service: publish_subscribe::PortFactory<ipc_threadsafe::Service, LiveEvent, ()>,
    _node: Node<ipc_threadsafe::Service>,
    service_name: String,
    seq: AtomicU64,
}

impl std::fmt::Debug for EventPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventPublisher")
            .field("service", &self.service_name)
            .field("seq", &self.seq.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl EventPublisher {
    /// Open or create the events services (records and notifications) and their ports.
    pub fn new(config: &LiveConfig) -> Result<Self, LiveError> {
        validate(config)?;
        let node = create_node::<ipc_threadsafe::Service>("legd-events")?;
        let service = open_or_create_events_service(&node, config)?;
        let notify_service = open_or_create_notify_service(&node, config)?;
        let service_name = config.events_service();
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| LiveError::Port {
                port: "publisher",
                service: service_name.clone(),
                reason: format!("{e:?}"),
            })?;
        let notifier = notify_service
            .notifier_builder()
            .create()
            .map_err(|e| LiveError::Port {
                port: "notifier",
                service: service_name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            publisher,
            notifier,
            _notify_service: notify_service,
            _service: service,
            _node: node,
            service_name,
            seq: AtomicU64::new(0),
        })
    }

    /// Attach event subscribers that joined since the last call and hand them the event history.
    /// `emit` does this too; call it periodically (e.g. from housekeeping at a few Hz) so a client
    /// that joins between events still receives the recent ones.
    pub fn update_connections(&self) -> Result<(), LiveError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| LiveError::Transfer {
                op: "updating connections",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            })
    }

    /// Publish `event` (its `seq` is assigned here) and notify listeners with the event id = its kind.
    /// Returns the sequence number given to the event.
    pub fn emit(&self, mut event: LiveEvent) -> Result<u64, LiveError> {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        event.seq = seq;
        self.publisher
            .send_copy(event)
            .map_err(|e| LiveError::Transfer {
                op: "publishing an event",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            })?;
        self.notifier
            .notify_with_custom_event_id(EventId::new(event.kind as usize))
            .map_err(|e| LiveError::Transfer {
                op: "notifying an event",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn event_publisher_can_be_shared_between_threads() {
        assert_send_sync::<EventPublisher>();
    }

    #[test]
    fn too_few_subscribers_is_refused() {
        let cfg = LiveConfig {
            max_subscribers: 4,
            ..LiveConfig::with_prefix(format!("leg-unit-{}", std::process::id()))
        };
        assert!(matches!(
            LivePublisher::new(&cfg),
            Err(LiveError::Config(_))
        ));
    }
}
