//! The client side: read-only subscribers to live state and events (used by `leg watch`, tests and the
//! benchmark).

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe;

use super::config::LiveConfig;
use super::error::LiveError;
use super::event::LiveEvent;
use super::publisher::{create_node, service_name};
use super::state::LiveState;

fn open_error(service: String, e: PublishSubscribeOpenError) -> LiveError {
    match e {
        PublishSubscribeOpenError::DoesNotExist => LiveError::NotPublished { service },
        e => LiveError::Service {
            service,
            reason: format!("{e:?}"),
        },
    }
}

/// A read-only subscriber to the live-state service. Not `Send`: create it on the thread that reads.
pub struct LiveSubscriber {
    subscriber: Subscriber<ipc::Service, LiveState, ()>,
    service: publish_subscribe::PortFactory<ipc::Service, LiveState, ()>,
    _node: Node<ipc::Service>,
    service_name: String,
}

impl std::fmt::Debug for LiveSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSubscriber")
            .field("service", &self.service_name)
            .finish_non_exhaustive()
    }
}

impl LiveSubscriber {
    /// Open the live-state service (never creates it) and attach a subscriber that requests the
    /// history sample. [`LiveError::NotPublished`] if no daemon has created the service.
    pub fn new(config: &LiveConfig) -> Result<Self, LiveError> {
        let node = create_node::<ipc::Service>("leg-live-sub")?;
        let name = config.state_service();
        let service = node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<LiveState>()
            .open()
            .map_err(|e| open_error(name.clone(), e))?;
        let buffer = service.static_config().subscriber_max_buffer_size();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| LiveError::Port {
                port: "subscriber",
                service: name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            subscriber,
            service,
            _node: node,
            service_name: name,
        })
    }

    /// The next buffered sample, oldest first, or `None` if none is waiting.
    pub fn receive(&self) -> Result<Option<LiveState>, LiveError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(LiveError::Transfer {
                op: "receiving live state",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Drain the buffer and return the newest sample, if any arrived since the last call.
    pub fn latest(&self) -> Result<Option<LiveState>, LiveError> {
        let mut last = None;
        while let Some(s) = self.receive()? {
            last = Some(s);
        }
        Ok(last)
    }

    /// Poll every `poll` until a sample arrives or `timeout` passes; returns the newest one.
    pub fn wait_latest(
        &self,
        timeout: Duration,
        poll: Duration,
    ) -> Result<Option<LiveState>, LiveError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.latest()? {
                return Ok(Some(s));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(poll);
        }
    }

    /// Publishers currently attached (0 when the daemon has exited or died and was cleaned up).
    pub fn publisher_count(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// The service name.
    pub fn service_name(&self) -> &str {
        &self.service_name
    }
}

/// A read-only subscriber to the events service, with a listener to sleep until the next event.
pub struct EventSubscriber {
    subscriber: Subscriber<ipc::Service, LiveEvent, ()>,
    listener: Listener<ipc::Service>,
    _notify_service: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    _service: publish_subscribe::PortFactory<ipc::Service, LiveEvent, ()>,
    _node: Node<ipc::Service>,
    service_name: String,
}

impl std::fmt::Debug for EventSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventSubscriber")
            .field("service", &self.service_name)
            .finish_non_exhaustive()
    }
}

impl EventSubscriber {
    /// Open the events services (never creates them); the subscriber receives up to the service's
    /// history of recent events first.
    pub fn new(config: &LiveConfig) -> Result<Self, LiveError> {
        let node = create_node::<ipc::Service>("leg-event-sub")?;
        let name = config.events_service();
        let sname = service_name(&name)?;
        let service = node
            .service_builder(&sname)
            .publish_subscribe::<LiveEvent>()
            .open()
            .map_err(|e| open_error(name.clone(), e))?;
        let buffer = service.static_config().subscriber_max_buffer_size();
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| LiveError::Port {
                port: "subscriber",
                service: name.clone(),
                reason: format!("{e:?}"),
            })?;
        let notify_service =
            node.service_builder(&sname)
                .event()
                .open()
                .map_err(|e| LiveError::Service {
                    service: format!("{name} (event)"),
                    reason: format!("{e:?}"),
                })?;
        let listener = notify_service
            .listener_builder()
            .create()
            .map_err(|e| LiveError::Port {
                port: "listener",
                service: name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            subscriber,
            listener,
            _notify_service: notify_service,
            _service: service,
            _node: node,
            service_name: name,
        })
    }

    /// The next buffered event, oldest first, or `None`.
    pub fn try_next(&self) -> Result<Option<LiveEvent>, LiveError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(LiveError::Transfer {
                op: "receiving an event",
                service: self.service_name.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// The next event, sleeping on the notification listener up to `timeout` if none is buffered.
    pub fn next_timeout(&self, timeout: Duration) -> Result<Option<LiveEvent>, LiveError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(e) = self.try_next()? {
                return Ok(Some(e));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            // Wake on a notification, but re-check at least every 50 ms in case one was missed.
            let wait = (deadline - now).min(Duration::from_millis(50));
            self.listener
                .timed_wait(|_| {}, wait)
                .map_err(|e| LiveError::Transfer {
                    op: "waiting for an event",
                    service: self.service_name.clone(),
                    reason: format!("{e:?}"),
                })?;
        }
    }
}
