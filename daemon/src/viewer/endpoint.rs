//! [`FoxgloveEndpoint`]: the Foxglove SDK's WebSocket server and the thread that publishes on it.
//!
//! Threads: `leg-foxglove` (a one-worker tokio runtime running the SDK's server: handshakes,
//! subscriptions, one bounded queue per client whose oldest messages are dropped when it fills) and
//! `leg-viewer` (takes the [`ViewerTap`]'s records off its queue, encodes them and logs them on
//! their channels, derives the leg's transforms and log lines, repeats the scene every second).
//! Both run at the default scheduling policy.
//!
//! The server advertises no capability: a client can subscribe and nothing else (no publishing,
//! no services, no parameters). It is unauthenticated: see docs/foxglove.md for where it may listen.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use leg_recorder::schema::{FILE_DESCRIPTOR_SET, MESSAGE_ENCODING, SCHEMA_ENCODING, Topic};
use leg_recorder::viewer::{LegGeometry, LegPicture, ViewerRecord, ViewerTopic};

use super::tap::{EndpointStats, ViewerMsg, ViewerTap};

/// Why the endpoint did not start.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The runtime or a thread could not be created.
    #[error("starting the live endpoint's threads: {0}")]
    Thread(#[source] std::io::Error),
    /// A channel could not be created.
    #[error("creating the live channel {topic}: {source}")]
    Channel {
        /// Its topic.
        topic: &'static str,
        /// Why.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The server could not listen.
    #[error("the Foxglove endpoint cannot listen on {addr}: {source}")]
    Listen {
        /// The address asked for.
        addr: SocketAddr,
        /// Why (an address in use, one this machine does not have, …).
        #[source]
        source: foxglove::FoxgloveError,
    },
}

/// The live endpoint: listening from [`start`](Self::start) until dropped, across sessions.
pub struct FoxgloveEndpoint {
    addr: SocketAddr,
    tx: Option<Sender<ViewerMsg>>,
    stats: Arc<EndpointStats>,
    server: Option<WebSocketServerHandle>,
    publisher: Option<JoinHandle<()>>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for FoxgloveEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveEndpoint")
            .field("addr", &self.addr)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl FoxgloveEndpoint {
    /// Records the publisher's queue holds (a few seconds of the decimated stream).
    pub const QUEUE: usize = 4096;
    /// The scene is published again this often, for viewers that connect later.
    pub const SCENE_EVERY: Duration = Duration::from_secs(1);
    /// Messages a client's queue inside the server holds before its oldest are dropped (about two
    /// seconds of the live channels).
    pub const CLIENT_BACKLOG: usize = 2048;

    /// Listen on `addr` (port 0: any free port, see [`local_addr`](Self::local_addr)).
    pub fn start(addr: SocketAddr) -> Result<Self, ViewerError> {
        crate::rt::sched::with_normal_policy(|| Self::start_here(addr))
    }

    fn start_here(addr: SocketAddr) -> Result<Self, ViewerError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(1)
            .thread_name("leg-foxglove")
            .enable_all()
            .build()
            .map_err(ViewerError::Thread)?;
        let ctx = Context::new();
        let channels = Channels::new(&ctx)?;
        let server = ctx
            .websocket_server()
            .name("legd")
            .bind(addr.ip().to_string(), addr.port())
            .message_backlog_size(Self::CLIENT_BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| ViewerError::Listen { addr, source })?;
        let bound = SocketAddr::new(addr.ip(), server.port());
        let stats = Arc::new(EndpointStats::default());
        let (tx, rx) = bounded(Self::QUEUE);
        let s = Arc::clone(&stats);
        let publisher = std::thread::Builder::new()
            .name("leg-viewer".into())
            .spawn(move || publish(rx, channels, &s))
            .map_err(ViewerError::Thread)?;
        Ok(Self {
            addr: bound,
            tx: Some(tx),
            stats,
            server: Some(server),
            publisher: Some(publisher),
            runtime: Some(runtime),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Viewers connected now.
    pub fn client_count(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Wait until at least `n` viewers are connected; false if they are not within `timeout`.
    pub fn wait_for_clients(&self, n: usize, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while self.client_count() < n {
            if t0.elapsed() > timeout {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Its counters.
    pub fn stats(&self) -> &EndpointStats {
        &self.stats
    }

    /// Show a new session, of a leg of `geometry` whose log times are host time +
    /// `log_time_offset_ns`: the tap to give its recorder.
    pub fn session_tap(
        &self,
        geometry: LegGeometry,
        log_time_offset_ns: i64,
    ) -> Option<Arc<ViewerTap>> {
        let tx = self.tx.as_ref()?;
        self.stats.sessions.fetch_add(1, Ordering::Relaxed);
        // Waits at most for room in the queue, which the publisher drains continuously; a
        // publisher that has died leaves the session without a live view.
        tx.send_timeout(
            ViewerMsg::Session {
                geometry,
                log_time_offset_ns,
            },
            Duration::from_millis(200),
        )
        .ok()?;
        Some(Arc::new(ViewerTap::new(
            tx.clone(),
            Arc::clone(&self.stats),
        )))
    }
}

impl Drop for FoxgloveEndpoint {
    fn drop(&mut self) {
        // The publisher ends when the last sender (ours; the taps' end with their sessions) is gone.
        drop(self.tx.take());
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        if let (Some(server), Some(rt)) = (self.server.take(), self.runtime.as_ref()) {
            let shutdown = server.stop();
            let _ = rt.block_on(async {
                tokio::time::timeout(Duration::from_secs(2), shutdown.wait()).await
            });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

/// One channel per recording topic and per viewer topic, same names and schemas as the file.
struct Channels {
    /// In [`Topic::ALL`] order; none for `/recorder/stats`, which the writer thread makes itself
    /// and the tap never sees.
    project: Vec<Option<Arc<RawChannel>>>,
    viewer: Vec<Arc<RawChannel>>,
    /// The SDK context the channels belong to: dropping it closes them.
    _context: Arc<Context>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Result<Self, ViewerError> {
        let mut project = Vec::with_capacity(Topic::ALL.len());
        for t in Topic::ALL {
            if t == Topic::RecorderStats {
                project.push(None);
                continue;
            }
            let schema = Schema::new(t.schema_name(), SCHEMA_ENCODING, FILE_DESCRIPTOR_SET);
            project.push(Some(build(ctx, t.name(), schema)?));
        }
        let mut viewer = Vec::with_capacity(ViewerTopic::ALL.len());
        for t in ViewerTopic::ALL {
            let (name, data) = t.schema();
            viewer.push(build(
                ctx,
                t.name(),
                Schema::new(name, SCHEMA_ENCODING, data),
            )?);
        }
        Ok(Self {
            project,
            viewer,
            _context: Arc::clone(ctx),
        })
    }
}

fn build(
    ctx: &Arc<Context>,
    topic: &'static str,
    schema: Schema,
) -> Result<Arc<RawChannel>, ViewerError> {
    ctx.channel_builder(topic)
        .message_encoding(MESSAGE_ENCODING)
        .schema(schema)
        .build_raw()
        .map_err(|source| ViewerError::Channel { topic, source })
}

/// The publisher thread: until every sender is gone.
fn publish(rx: Receiver<ViewerMsg>, ch: Channels, stats: &EndpointStats) {
    let mut picture: Option<LegPicture> = None;
    let mut offset = 0i64;
    let mut buf = Vec::with_capacity(1024);
    let mut last_scene = Instant::now();
    let log = |c: &RawChannel, buf: &[u8], host_time_ns: u64, offset: i64| {
        c.log_with_meta(
            buf,
            PartialMetadata::with_log_time(host_time_ns.saturating_add_signed(offset)),
        );
        stats.published.fetch_add(1, Ordering::Relaxed);
    };
    let log_viewer = |r: &ViewerRecord, buf: &mut Vec<u8>, offset: i64| {
        buf.clear();
        r.encode_into(buf);
        log(&ch.viewer[r.topic().index()], buf, r.host_time_ns, offset);
    };
    loop {
        match rx.recv_timeout(FoxgloveEndpoint::SCENE_EVERY) {
            Ok(ViewerMsg::Session {
                geometry,
                log_time_offset_ns,
            }) => {
                offset = log_time_offset_ns;
                // The tap hands over every tenth sample: a transform from each of them.
                let p = LegPicture::new(geometry, offset).with_period(LegPicture::PERIOD_NS / 2);
                log_viewer(&p.scene(crate::live::monotonic_ns()), &mut buf, offset);
                last_scene = Instant::now();
                picture = Some(p);
            }
            Ok(ViewerMsg::Record(r)) => {
                if let Some(c) = &ch.project[r.topic().index()] {
                    buf.clear();
                    r.encode_into(&mut buf);
                    log(c, &buf, r.host_time_ns(), offset);
                }
                if let Some(v) = picture.as_mut().and_then(|p| p.observe(&r)) {
                    log_viewer(&v, &mut buf, offset);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return,
        }
        if let Some(p) = &picture
            && last_scene.elapsed() >= FoxgloveEndpoint::SCENE_EVERY
        {
            log_viewer(&p.scene(crate::live::monotonic_ns()), &mut buf, offset);
            last_scene = Instant::now();
        }
    }
}
