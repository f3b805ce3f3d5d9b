//! The async CANopen master: runs the sans-IO state machines on a [`CanTransport`].
//!
//! Three background tasks: a receiver that routes frames (SDO responses to the waiting transfer,
//! TPDOs into a latest-value store, heartbeats and EMCYs into [`MasterEvent`]s), a sender draining
//! one bounded queue in order, and a heartbeat watchdog. The cyclic path is usable from a real-time
//! thread: [`Master::try_send`] and [`Master::try_send_all`] queue frames without waiting, without a
//! lock and without allocating (a lock-free queue, and an eventfd that wakes the send task through
//! the reactor: tokio's own wake-up of a task from a foreign thread takes its scheduler's mutex).
//! The async [`Master::send`] (SDO, NMT) uses the same queue, so every frame goes out in the order
//! it was queued. [`Master::latest_pdo`] reads the newest TPDO under a short lock (it is meant for
//! the I/O side).

use std::collections::HashMap;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use tokio::io::unix::AsyncFd;

use tokio::sync::{Notify, broadcast, mpsc};
use tokio::task::JoinHandle;

use super::NodeId;
use super::cob::{CobKind, classify};
use super::emcy::Emergency;
use super::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatLost};
use super::nmt::{NmtCommand, NmtState};
use super::pdo::PdoMapping;
use super::sdo::{SdoClient, SdoError};
use crate::can::{CanError, CanFrame, CanTransport, ReceivedFrame};

/// Frames the send queue holds before [`Master::try_send`] reports it full.
pub const TX_QUEUE: usize = 512;
/// How long the heartbeat watchdog sleeps when no node is monitored (it wakes at once when one
/// is; otherwise it sleeps until the earliest deadline, so it costs no periodic wake-ups).
pub const WATCHDOG_IDLE: Duration = Duration::from_secs(1);

/// Errors of the master.
#[derive(Debug, thiserror::Error)]
pub enum MasterError {
    /// An SDO transfer failed (abort codes are decoded in the message).
    #[error(transparent)]
    Sdo(#[from] SdoError),
    /// The transport failed.
    #[error(transparent)]
    Can(#[from] CanError),
    /// The send queue is full (the link does not keep up).
    #[error("CAN send queue full ({TX_QUEUE} frames): the link does not keep up")]
    TxQueueFull,
    /// The background tasks stopped (link closed). The reason is shared, so the control cycle's
    /// `try_send` can report a dead link without allocating.
    #[error("CANopen master stopped: {0}")]
    Stopped(Arc<str>),
    /// An SDO read returned the wrong number of bytes for the expected type.
    #[error(
        "reading {index:#06x}:{subindex:02x} on node {node}: expected {expected} bytes, got {got}"
    )]
    UnexpectedLength {
        /// Node.
        node: u8,
        /// Index.
        index: u16,
        /// Sub-index.
        subindex: u8,
        /// Expected bytes.
        expected: usize,
        /// Received bytes.
        got: usize,
    },
    /// Configuring a PDO failed at one step.
    #[error("configuring PDO {cob_id:#05x} on node {node}: could not {purpose}: {source}")]
    PdoConfig {
        /// Node.
        node: u8,
        /// The PDO's COB-ID.
        cob_id: u16,
        /// The failing step.
        purpose: &'static str,
        /// Why.
        #[source]
        source: Box<MasterError>,
    },
}

/// Something the master observed on the bus.
#[derive(Debug, Clone)]
pub enum MasterEvent {
    /// An EMCY message.
    Emergency {
        /// Sending node.
        node: NodeId,
        /// Decoded message.
        emcy: Emergency,
        /// Reception time.
        at: Instant,
    },
    /// A monitored node's heartbeat changed (boot-up, new state, recovery).
    Heartbeat {
        /// Node.
        node: NodeId,
        /// What changed.
        event: HeartbeatEvent,
    },
    /// A monitored node missed its heartbeat timeout.
    HeartbeatLost(HeartbeatLost),
    /// The link closed or failed; nothing more will be received.
    LinkDown(String),
}

/// A function the receive task calls with every TPDO, right after storing it.
pub type PdoHook = Box<dyn FnMut(&ReceivedFrame) + Send>;

/// A function the receive task calls with every heartbeat of a monitored node (node, time).
pub type HeartbeatHook = Box<dyn FnMut(NodeId, Instant) + Send>;

struct Inner {
    transport: Arc<dyn CanTransport>,
    sdo_routes: Mutex<HashMap<u8, mpsc::UnboundedSender<ReceivedFrame>>>,
    pdos: Mutex<HashMap<u16, ReceivedFrame>>,
    pdo_notify: Notify,
    pdo_hook: Mutex<Option<PdoHook>>,
    heartbeat_hook: Mutex<Option<HeartbeatHook>>,
    heartbeats: Mutex<HashMap<u8, HeartbeatConsumer>>,
    /// Wakes the watchdog when its earliest deadline may have moved earlier.
    watchdog_wake: Notify,
    events: broadcast::Sender<MasterEvent>,
    /// Why the link went down; set once (a master does not come back up). Read without a lock.
    down: OnceLock<Arc<str>>,
    /// The reason [`Master::try_send`] gives once the send task has ended (made up front, so the
    /// failure does not allocate).
    send_ended: Arc<str>,
}

/// The queue of every frame to the send task.
///
/// A crossbeam array queue: lock-free, and with the capacity guard of [`Master::try_send_all`]
/// wait-free for a single producer — a push into a *full* array spins while the send task is
/// between claiming and releasing the slot the push wants, which a real-time thread that preempted
/// the send task on its CPU would do for ever; the guard never lets the queue get that full.
struct SendQueue {
    /// Frames in order; the send task only polls it, so no sender ever takes its waker lock.
    tx: crossbeam_channel::Sender<CanFrame>,
    /// Counts the kicks; the send task waits for it to become readable. Written with `write(2)`,
    /// which takes no user-space lock. Never read: epoll (edge-triggered in tokio) reports every
    /// write. At the counter's maximum (2⁶⁴ − 2 kicks) a write would fail and its kick be lost; the
    /// send task also drains the queue after every batch, before it waits again.
    kick: Arc<AsyncFd<OwnedFd>>,
}

impl SendQueue {
    /// Wake the send task.
    fn kick(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to an open eventfd. A failure (EAGAIN at the
        // counter's maximum) is covered by the send task's drain after each batch.
        unsafe {
            libc::write(
                self.kick.as_raw_fd(),
                std::ptr::from_ref(&one).cast(),
                std::mem::size_of::<u64>(),
            )
        };
    }
}

/// A non-blocking, close-on-exec eventfd registered with the reactor.
fn kick_fd() -> std::io::Result<AsyncFd<OwnedFd>> {
    // SAFETY: plain system call; the result is checked before use.
    let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` was just created and is owned by nothing else.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    // SAFETY: the `AsyncFd` owns the descriptor, which stays open and refers to the same eventfd
    // for as long as it is registered; `as_raw_fd` always returns it.
    unsafe { AsyncFd::register_with_interest(fd, tokio::io::Interest::READABLE) }
        .map_err(std::io::Error::from)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct SdoChannel {
    client: SdoClient,
    rx: mpsc::UnboundedReceiver<ReceivedFrame>,
}

struct Tasks(Vec<JoinHandle<()>>);

impl Drop for Tasks {
    fn drop(&mut self) {
        for t in &self.0 {
            t.abort();
        }
    }
}

/// A CANopen master on one CAN link. Cheap to clone; the background tasks stop when the last clone
/// is dropped.
#[derive(Clone)]
pub struct Master {
    inner: Arc<Inner>,
    queue: Arc<SendQueue>,
    sdo: Arc<tokio::sync::Mutex<HashMap<u8, Arc<tokio::sync::Mutex<SdoChannel>>>>>,
    sdo_timeout: Duration,
    _tasks: Arc<Tasks>,
}

impl Master {
    /// Start a master on `transport` (must be called within a tokio runtime). Panics if the
    /// system has no eventfd left to give (see [`Master::try_new`]).
    pub fn new(transport: Arc<dyn CanTransport>, sdo_timeout: Duration) -> Self {
        match Self::try_new(transport, sdo_timeout) {
            Ok(m) => m,
            Err(e) => panic!("starting the CANopen master: {e}"),
        }
    }

    /// Start a master on `transport` (must be called within a tokio runtime); fails only if the
    /// eventfd of the send queue cannot be created.
    pub fn try_new(
        transport: Arc<dyn CanTransport>,
        sdo_timeout: Duration,
    ) -> Result<Self, CanError> {
        let (events, _) = broadcast::channel(1024);
        let inner = Arc::new(Inner {
            transport,
            sdo_routes: Mutex::new(HashMap::new()),
            pdos: Mutex::new(HashMap::new()),
            pdo_notify: Notify::new(),
            pdo_hook: Mutex::new(None),
            heartbeat_hook: Mutex::new(None),
            heartbeats: Mutex::new(HashMap::new()),
            watchdog_wake: Notify::new(),
            events,
            down: OnceLock::new(),
            send_ended: "send task ended".into(),
        });
        let kick =
            Arc::new(kick_fd().map_err(|e| CanError::io("creating the send task's eventfd", e))?);
        let (queue_tx, queue_rx) = crossbeam_channel::bounded(TX_QUEUE);
        let queue = Arc::new(SendQueue {
            tx: queue_tx,
            kick: kick.clone(),
        });
        let tasks = vec![
            tokio::spawn(rx_task(inner.clone())),
            tokio::spawn(tx_task(inner.clone(), queue_rx, kick)),
            tokio::spawn(watchdog_task(inner.clone())),
        ];
        Ok(Self {
            inner,
            queue,
            sdo: Arc::default(),
            sdo_timeout,
            _tasks: Arc::new(Tasks(tasks)),
        })
    }

    /// Description of the link.
    pub fn link(&self) -> String {
        self.inner.transport.describe()
    }

    /// Subscribe to bus events (EMCY, heartbeat changes and losses, link failure).
    pub fn subscribe(&self) -> broadcast::Receiver<MasterEvent> {
        self.inner.events.subscribe()
    }

    fn check_up(&self) -> Result<(), MasterError> {
        match self.inner.down.get() {
            Some(why) => Err(MasterError::Stopped(why.clone())),
            None => Ok(()),
        }
    }

    /// Queue a frame without waiting (for the control cycle). Fails if the queue is full or the
    /// link is down. No lock, no allocation; one `write(2)` to wake the send task.
    pub fn try_send(&self, frame: CanFrame) -> Result<(), MasterError> {
        self.try_send_all(std::slice::from_ref(&frame)).map(|_| ())
    }

    /// Queue `frames` in order without waiting, with one wake-up of the send task for all of them
    /// (they go out in one batch when the task finds them together). Returns how many were
    /// queued before an error; the error is returned only if none was. The queue is never filled
    /// to its last slot (see [`SendQueue`]), so at most [`TX_QUEUE`] − 1 frames wait at once.
    pub fn try_send_all(&self, frames: &[CanFrame]) -> Result<usize, MasterError> {
        self.check_up()?;
        let room = (TX_QUEUE - 1).saturating_sub(self.queue.tx.len());
        let mut queued = 0;
        let mut failure = (frames.len() > room).then_some(MasterError::TxQueueFull);
        for f in &frames[..frames.len().min(room)] {
            match self.queue.tx.try_send(*f) {
                Ok(()) => queued += 1,
                Err(crossbeam_channel::TrySendError::Full(_)) => {
                    failure = Some(MasterError::TxQueueFull);
                    break;
                }
                Err(crossbeam_channel::TrySendError::Disconnected(_)) => {
                    failure = Some(MasterError::Stopped(self.inner.send_ended.clone()));
                    break;
                }
            }
        }
        if queued > 0 {
            self.queue.kick();
        }
        match failure {
            Some(e) if queued == 0 => Err(e),
            _ => Ok(queued),
        }
    }

    /// Queue a frame, waiting for queue space (polled every millisecond while the queue is full).
    pub async fn send(&self, frame: CanFrame) -> Result<(), MasterError> {
        loop {
            match self.try_send(frame) {
                Err(MasterError::TxQueueFull) => {
                    tokio::time::sleep(Duration::from_millis(1)).await;
                }
                r => return r,
            }
        }
    }

    /// Send an NMT command to `node` (`None`: all nodes).
    pub async fn nmt(&self, cmd: NmtCommand, node: Option<NodeId>) -> Result<(), MasterError> {
        self.send(cmd.frame(node)).await
    }

    /// Start monitoring `node`'s heartbeat with `timeout` from now (replaces earlier monitoring).
    pub fn monitor_heartbeat(&self, node: NodeId, timeout: Duration) {
        lock(&self.inner.heartbeats).insert(
            node.get(),
            HeartbeatConsumer::new(node, timeout, Instant::now()),
        );
        self.inner.watchdog_wake.notify_one();
    }

    /// Stop monitoring `node`'s heartbeat.
    pub fn unmonitor_heartbeat(&self, node: NodeId) {
        lock(&self.inner.heartbeats).remove(&node.get());
    }

    /// The last NMT state `node`'s heartbeat reported, if monitored and seen.
    pub fn heartbeat_state(&self, node: NodeId) -> Option<NmtState> {
        lock(&self.inner.heartbeats)
            .get(&node.get())
            .and_then(HeartbeatConsumer::state)
    }

    /// Time of `node`'s last heartbeat, if monitored.
    pub fn last_heartbeat(&self, node: NodeId) -> Option<Instant> {
        lock(&self.inner.heartbeats)
            .get(&node.get())
            .map(HeartbeatConsumer::last_seen)
    }

    /// Have the receive task call `hook` with every TPDO as soon as it is stored (replacing an
    /// earlier hook). The hook runs on the receive task: it must be quick and must not block. It
    /// lets a consumer act on feedback without a task of its own to wake.
    pub fn set_pdo_hook(&self, hook: PdoHook) {
        *lock(&self.inner.pdo_hook) = Some(hook);
    }

    /// Remove the PDO hook.
    pub fn clear_pdo_hook(&self) {
        *lock(&self.inner.pdo_hook) = None;
    }

    /// Have the receive task call `hook` with every heartbeat of a monitored node, as it arrives
    /// (replacing an earlier hook; quick and non-blocking, like the PDO hook).
    pub fn set_heartbeat_hook(&self, hook: HeartbeatHook) {
        *lock(&self.inner.heartbeat_hook) = Some(hook);
    }

    /// Remove the heartbeat hook.
    pub fn clear_heartbeat_hook(&self) {
        *lock(&self.inner.heartbeat_hook) = None;
    }

    /// The newest frame received on PDO COB-ID `cob_id` (non-blocking).
    pub fn latest_pdo(&self, cob_id: u16) -> Option<ReceivedFrame> {
        lock(&self.inner.pdos).get(&cob_id).copied()
    }

    /// Wait until a PDO on `cob_id` received after `after` is available, up to `timeout`.
    pub async fn wait_pdo(
        &self,
        cob_id: u16,
        after: Instant,
        timeout: Duration,
    ) -> Option<ReceivedFrame> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let notified = self.inner.pdo_notify.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if let Some(f) = self.latest_pdo(cob_id).filter(|f| f.host_time > after) {
                return Some(f);
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                return None;
            }
        }
    }

    async fn sdo_channel(&self, node: NodeId) -> Arc<tokio::sync::Mutex<SdoChannel>> {
        let mut map = self.sdo.lock().await;
        map.entry(node.get())
            .or_insert_with(|| {
                let (tx, rx) = mpsc::unbounded_channel();
                lock(&self.inner.sdo_routes).insert(node.get(), tx);
                Arc::new(tokio::sync::Mutex::new(SdoChannel {
                    client: SdoClient::new(node, self.sdo_timeout),
                    rx,
                }))
            })
            .clone()
    }

    async fn sdo_transfer(
        &self,
        node: NodeId,
        upload: bool,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<Vec<u8>, MasterError> {
        self.check_up()?;
        let ch = self.sdo_channel(node).await;
        let mut ch = ch.lock().await;
        let ch = &mut *ch;
        if ch.client.is_busy() {
            // A previous transfer was cancelled mid-way: abort it on the bus.
            if let Some(f) = ch.client.cancel().send {
                self.send(f).await?;
            }
        }
        while ch.rx.try_recv().is_ok() {}
        let now = Instant::now();
        let first = if upload {
            ch.client.upload(index, sub, now)?
        } else {
            ch.client.download(index, sub, data, now)?
        };
        self.send(first).await?;
        loop {
            let deadline = ch.client.deadline().unwrap_or_else(Instant::now);
            let step = match tokio::time::timeout_at(deadline.into(), ch.rx.recv()).await {
                Ok(Some(f)) => ch.client.on_frame(&f.frame, Instant::now()),
                Ok(None) => return Err(MasterError::Stopped("receive task ended".into())),
                Err(_) => ch.client.poll(Instant::now()),
            };
            if let Some(f) = step.send {
                self.send(f).await?;
            }
            if let Some(done) = step.done {
                return Ok(done?);
            }
        }
    }

    /// SDO upload (read) of `index:sub`.
    pub async fn sdo_upload(
        &self,
        node: NodeId,
        index: u16,
        sub: u8,
    ) -> Result<Vec<u8>, MasterError> {
        self.sdo_transfer(node, true, index, sub, &[]).await
    }

    /// SDO download (write) of `data` to `index:sub`.
    pub async fn sdo_download(
        &self,
        node: NodeId,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(), MasterError> {
        self.sdo_transfer(node, false, index, sub, data)
            .await
            .map(|_| ())
    }

    async fn read_n<const N: usize>(
        &self,
        node: NodeId,
        index: u16,
        sub: u8,
    ) -> Result<[u8; N], MasterError> {
        let v = self.sdo_upload(node, index, sub).await?;
        <[u8; N]>::try_from(v.as_slice()).map_err(|_| MasterError::UnexpectedLength {
            node: node.get(),
            index,
            subindex: sub,
            expected: N,
            got: v.len(),
        })
    }

    /// Read an UNSIGNED8.
    pub async fn read_u8(&self, node: NodeId, index: u16, sub: u8) -> Result<u8, MasterError> {
        Ok(self.read_n::<1>(node, index, sub).await?[0])
    }
    /// Read an UNSIGNED16.
    pub async fn read_u16(&self, node: NodeId, index: u16, sub: u8) -> Result<u16, MasterError> {
        Ok(u16::from_le_bytes(self.read_n(node, index, sub).await?))
    }
    /// Read an UNSIGNED32.
    pub async fn read_u32(&self, node: NodeId, index: u16, sub: u8) -> Result<u32, MasterError> {
        Ok(u32::from_le_bytes(self.read_n(node, index, sub).await?))
    }
    /// Read an INTEGER32.
    pub async fn read_i32(&self, node: NodeId, index: u16, sub: u8) -> Result<i32, MasterError> {
        Ok(i32::from_le_bytes(self.read_n(node, index, sub).await?))
    }

    /// Configure a PDO by SDO the CiA 301 way (see [`PdoMapping::configuration_writes`]).
    pub async fn configure_pdo(&self, node: NodeId, pdo: &PdoMapping) -> Result<(), MasterError> {
        for w in pdo.configuration_writes() {
            self.sdo_download(node, w.index, w.subindex, &w.data)
                .await
                .map_err(|e| MasterError::PdoConfig {
                    node: node.get(),
                    cob_id: pdo.cob_id,
                    purpose: w.purpose,
                    source: Box::new(e),
                })?;
        }
        Ok(())
    }
}

/// The link failed: remember why (for every later send) and tell the subscribers.
fn link_down(inner: &Inner, e: &CanError) {
    let why = format!("{}: {e}", inner.transport.describe());
    let _ = inner.down.set(why.as_str().into());
    let _ = inner.events.send(MasterEvent::LinkDown(why));
}

async fn rx_task(inner: Arc<Inner>) {
    loop {
        let f = match inner.transport.recv().await {
            Ok(f) => f,
            Err(e) => return link_down(&inner, &e),
        };
        if f.frame.is_extended() {
            continue;
        }
        match classify(f.frame.id()) {
            CobKind::SdoTx(node) => {
                if let Some(tx) = lock(&inner.sdo_routes).get(&node.get()) {
                    let _ = tx.send(f);
                }
            }
            CobKind::Tpdo(..) => {
                lock(&inner.pdos).insert(f.frame.id() as u16, f);
                if let Some(h) = lock(&inner.pdo_hook).as_mut() {
                    h(&f);
                }
                inner.pdo_notify.notify_waiters();
            }
            CobKind::Emcy(node) => {
                if let Some(emcy) = Emergency::decode(&f.frame) {
                    let _ = inner.events.send(MasterEvent::Emergency {
                        node,
                        emcy,
                        at: f.host_time,
                    });
                }
            }
            CobKind::Heartbeat(node) => {
                let (monitored, ev) = {
                    let mut hb = lock(&inner.heartbeats);
                    match hb.get_mut(&node.get()) {
                        Some(c) => (true, c.on_frame(&f.frame, f.host_time)),
                        None => (false, None),
                    }
                };
                // Only a frame the consumer takes as a heartbeat (one data byte) refreshes the
                // hook's time, as `last_heartbeat` would.
                if monitored
                    && f.frame.data().len() == 1
                    && let Some(h) = lock(&inner.heartbeat_hook).as_mut()
                {
                    h(node, f.host_time);
                }
                if let Some(event) = ev {
                    // A state change or a recovery: the node's deadline is back in play.
                    inner.watchdog_wake.notify_one();
                    let _ = inner.events.send(MasterEvent::Heartbeat { node, event });
                }
            }
            _ => {}
        }
    }
}

/// Frames the send task hands to the transport at most in one batch.
const TX_BATCH: usize = 16;

async fn tx_task(
    inner: Arc<Inner>,
    queue: crossbeam_channel::Receiver<CanFrame>,
    kick: Arc<AsyncFd<OwnedFd>>,
) {
    // Everything queued when the task wakes goes out in one batch (one write on SLCAN): the control
    // cycle's RPDO and SYNC cost one wake-up and one system call, not two.
    let mut batch = Vec::with_capacity(TX_BATCH);
    loop {
        while batch.len() < TX_BATCH {
            match queue.try_recv() {
                Ok(f) => batch.push(f),
                Err(crossbeam_channel::TryRecvError::Empty) => break,
                Err(crossbeam_channel::TryRecvError::Disconnected) if batch.is_empty() => return,
                Err(crossbeam_channel::TryRecvError::Disconnected) => break,
            }
        }
        if batch.is_empty() {
            // Clear, then look again: a kick after the clear is a new edge, so none is lost.
            match kick.readable().await {
                Ok(mut guard) => guard.clear_ready(),
                Err(_) => return,
            }
            continue;
        }
        let sent = inner.transport.send_batch(&batch).await;
        batch.clear();
        if let Err(e) = sent {
            return link_down(&inner, &e);
        }
    }
}

async fn watchdog_task(inner: Arc<Inner>) {
    loop {
        // Sleep until the earliest deadline of a node not yet lost. A heartbeat moves a deadline
        // later (the watchdog then wakes, finds nothing due and sleeps again: about one wake-up
        // per timeout, not one per tick); a new or recovered node wakes it at once.
        let next = lock(&inner.heartbeats)
            .values()
            .filter(|c| !c.is_lost())
            .map(HeartbeatConsumer::deadline)
            .min();
        let until = next.unwrap_or_else(|| Instant::now() + WATCHDOG_IDLE);
        tokio::select! {
            _ = tokio::time::sleep_until(until.into()) => {}
            _ = inner.watchdog_wake.notified() => {}
        }
        let now = Instant::now();
        let lost: Vec<HeartbeatLost> = lock(&inner.heartbeats)
            .values_mut()
            .filter_map(|c| c.check(now))
            .collect();
        for l in lost {
            let _ = inner.events.send(MasterEvent::HeartbeatLost(l));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::BoxFuture;

    /// Records every batch the send task hands over; never receives anything.
    #[derive(Default)]
    struct Recording(Mutex<Vec<Vec<CanFrame>>>);

    impl CanTransport for Recording {
        fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
            lock(&self.0).push(vec![frame]);
            Box::pin(async { Ok(()) })
        }
        fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
            lock(&self.0).push(frames.to_vec());
            Box::pin(async { Ok(()) })
        }
        fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>> {
            Box::pin(std::future::pending())
        }
        fn describe(&self) -> String {
            "recording".into()
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn frames_queued_together_go_out_in_one_batch_in_order() {
        let t = Arc::new(Recording::default());
        let m = Master::new(t.clone(), Duration::from_millis(100));
        let a = CanFrame::new(0x201, &[1, 2, 3, 4]).unwrap();
        let b = CanFrame::new(0x080, &[]).unwrap();
        // On a current-thread runtime the send task cannot run between these two calls.
        m.try_send(a).unwrap();
        m.try_send(b).unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
        m.try_send(a).unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert_eq!(*lock(&t.0), vec![vec![a, b], vec![a]]);
    }
}
