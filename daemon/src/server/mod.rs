//! The daemon's command interface: a Unix-domain socket in a directory only the daemon's user can
//! enter (mode 0700, socket 0600), and a check of every client's credentials (`SO_PEERCRED`): only
//! local processes of the same user can command the daemon. Live state is separate and read-only
//! (iceoryx2).
//!
//! Protocol: [`protocol`] (one JSON object per line each way). [`client`] is its blocking client;
//! [`run_daemon`] is `legd`'s serve loop. Recordings go only below the output directory
//! ([`output::resolve`]).

pub mod client;
pub mod output;
pub mod protocol;

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};

use crate::safety::StopReason;
use crate::session::{SessionControl, SessionOptions, run_session};
use protocol::{DaemonState, Request, Response, SessionSummary};

/// Errors of the command interface.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The socket could not be set up.
    #[error("command socket {path}: {source}")]
    Socket {
        /// The socket path.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Another daemon answers on the socket.
    #[error("another legd is running on {0}")]
    InUse(PathBuf),
    /// A signal handler could not be installed.
    #[error("installing the {signal} handler: {source}")]
    Signal {
        /// The signal.
        signal: &'static str,
        /// Cause.
        source: std::io::Error,
    },
}

/// The socket path: `$LEG_SOCKET`, else `$XDG_RUNTIME_DIR/leg/legd.sock`, else
/// `/tmp/leg-<uid>/legd.sock`.
pub fn default_socket_path() -> PathBuf {
    if let Some(p) = std::env::var_os("LEG_SOCKET") {
        return PathBuf::from(p);
    }
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR") {
        return Path::new(&d).join("leg").join("legd.sock");
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    PathBuf::from(format!("/tmp/leg-{uid}/legd.sock"))
}

struct Running {
    ctl: SessionControl,
    name: String,
    output: PathBuf,
    duration_s: f64,
}

/// Bounds of the command socket: what one client may send and how many may be connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientLimits {
    /// Longest request line [bytes]; a longer one is answered with an error and the connection
    /// closed. Experiment files are a few KiB.
    pub max_request_bytes: usize,
    /// How long a connection may wait to send its next request; a silent one is then answered with
    /// an error and closed. (A running experiment's answers are not bounded by it.)
    pub idle_timeout: Duration,
    /// Connections served at once; one more is answered with an error and closed.
    pub max_clients: usize,
}

impl Default for ClientLimits {
    fn default() -> Self {
        Self {
            max_request_bytes: 1 << 20,
            idle_timeout: Duration::from_secs(60),
            max_clients: 16,
        }
    }
}

/// The daemon's state shared by connections.
pub struct Daemon {
    /// Template of every session (rig, devices, live); `spec` and `output` are replaced per run.
    pub template: SessionOptions,
    /// Where recordings go: a client names a file or a relative path below it
    /// ([`output::resolve`]).
    pub output_dir: PathBuf,
    /// Bounds of the command socket.
    pub limits: ClientLimits,
    running: Mutex<Option<Running>>,
}

impl Daemon {
    /// A daemon running sessions like `template`.
    pub fn new(template: SessionOptions, output_dir: PathBuf) -> Self {
        Self {
            template,
            output_dir,
            limits: ClientLimits::default(),
            running: Mutex::new(None),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Running>> {
        self.running.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Ask the running session to stop; false when idle.
    pub fn stop(&self, reason: StopReason) -> bool {
        match &*self.lock() {
            Some(r) => {
                r.ctl.stop.request(reason);
                true
            }
            None => false,
        }
    }

    /// Whether a session runs.
    pub fn busy(&self) -> bool {
        self.lock().is_some()
    }
}

/// A UTC timestamp `YYYYmmdd-HHMMSS` for file names.
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Bind the command socket (creating its private directory), refusing if a daemon answers there.
pub async fn bind(path: &Path) -> Result<UnixListener, ServerError> {
    let err = |source| ServerError::Socket {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(err)?;
    }
    if path.exists() {
        if UnixStream::connect(path).await.is_ok() {
            return Err(ServerError::InUse(path.to_owned()));
        }
        // A stale socket of a crashed daemon.
        std::fs::remove_file(path).map_err(err)?;
    }
    // CPUs a crashed daemon left polling (its per-CPU wake-up latency limit outlives it).
    crate::rt::resume_latency::restore_leftovers_logged();
    let l = UnixListener::bind(path).map_err(err)?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).map_err(err)?;
    Ok(l)
}

/// Whether the peer of `s` runs as our effective user.
pub fn same_user(s: &UnixStream) -> bool {
    match s.peer_cred() {
        // SAFETY: geteuid has no preconditions and cannot fail.
        Ok(c) => c.uid() == unsafe { libc::geteuid() },
        Err(_) => false,
    }
}

async fn send(w: &mut (impl AsyncWriteExt + Unpin), r: &Response) -> std::io::Result<()> {
    w.write_all(r.to_line().as_bytes()).await
}

/// `legd`'s serve loop on the current runtime: serve clients on `listener` until SIGTERM or SIGINT,
/// then stop a running experiment through the fault path, wait until it has finalized its
/// recording, and remove the socket at `path`.
pub async fn run_daemon(
    listener: UnixListener,
    path: &Path,
    daemon: Arc<Daemon>,
) -> Result<(), ServerError> {
    use tokio::signal::unix::{SignalKind, signal};
    let handler = |kind, signal_name| {
        signal(kind).map_err(|source| ServerError::Signal {
            signal: signal_name,
            source,
        })
    };
    let mut term = handler(SignalKind::terminate(), "SIGTERM")?;
    let mut int = handler(SignalKind::interrupt(), "SIGINT")?;
    let server = tokio::spawn(serve(listener, daemon.clone()));
    // Under systemd (`Type=notify`, packaging/legd@.service): ready once the socket listens and a
    // SIGTERM would be handled (a no-op without NOTIFY_SOCKET).
    let status = format!("listening on {}", path.display());
    if let Err(e) = sd_notify::notify(&[
        sd_notify::NotifyState::Ready,
        sd_notify::NotifyState::Status(&status),
    ]) {
        tracing::warn!("telling systemd that legd is ready: {e}");
    }
    let reason = tokio::select! {
        _ = term.recv() => StopReason::Terminate,
        _ = int.recv() => StopReason::Interrupt,
    };
    eprintln!("legd: {reason:?}: stopping");
    // Under systemd (`Type=notify`): the service is stopping (a no-op without NOTIFY_SOCKET).
    if let Err(e) = sd_notify::notify(&[sd_notify::NotifyState::Stopping]) {
        tracing::warn!("telling systemd that legd stops: {e}");
    }
    if daemon.stop(reason) {
        // The session ends through the fault path and finalizes its recording.
        while daemon.busy() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    server.abort();
    let _ = std::fs::remove_file(path);
    Ok(())
}

/// Serve clients on `listener` until the task is cancelled, at most
/// [`ClientLimits::max_clients`] at once.
pub async fn serve(listener: UnixListener, daemon: Arc<Daemon>) {
    let permits = Arc::new(tokio::sync::Semaphore::new(daemon.limits.max_clients));
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of descriptors, for example: wait instead of spinning on the error.
                tracing::warn!("accepting a command connection: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            let max = daemon.limits.max_clients;
            tokio::spawn(async move {
                let (_, mut w) = stream.into_split();
                let answer = Response::error(format!(
                    "too many clients: legd serves {max} connections at once; try again later"
                ));
                let _ = tokio::time::timeout(Duration::from_secs(1), send(&mut w, &answer)).await;
            });
            continue;
        };
        let d = daemon.clone();
        tokio::spawn(async move {
            let _permit = permit;
            if let Err(e) = connection(stream, d).await {
                tracing::debug!("client connection: {e}");
            }
        });
    }
}

/// One request line as [`read_request`] found it.
enum RequestLine {
    /// A line (without its newline).
    Text(String),
    /// The client closed the connection.
    Closed,
    /// The line exceeds [`ClientLimits::max_request_bytes`].
    TooLong,
    /// Nothing arrived within [`ClientLimits::idle_timeout`].
    Idle,
    /// The line is not UTF-8.
    NotText,
}

/// The next request line of `r`, read within the limits: at most `max_request_bytes` (plus its
/// newline) are buffered, and only for `idle_timeout`.
async fn read_request(
    r: &mut BufReader<tokio::net::unix::OwnedReadHalf>,
    limits: &ClientLimits,
) -> std::io::Result<RequestLine> {
    let mut buf = Vec::new();
    let cap = u64::try_from(limits.max_request_bytes)
        .unwrap_or(u64::MAX)
        .saturating_add(1);
    let mut bounded = (&mut *r).take(cap);
    let read = bounded.read_until(b'\n', &mut buf);
    let n = match tokio::time::timeout(limits.idle_timeout, read).await {
        Err(_) => return Ok(RequestLine::Idle),
        Ok(n) => n?,
    };
    if n == 0 {
        return Ok(RequestLine::Closed);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
    } else if buf.len() > limits.max_request_bytes {
        return Ok(RequestLine::TooLong);
    }
    Ok(String::from_utf8(buf).map_or(RequestLine::NotText, RequestLine::Text))
}

async fn connection(stream: UnixStream, daemon: Arc<Daemon>) -> std::io::Result<()> {
    if !same_user(&stream) {
        tracing::warn!("refused a command connection from another user");
        let (_, mut w) = stream.into_split();
        return send(
            &mut w,
            &Response::error("permission denied: only the daemon's user may command it"),
        )
        .await;
    }
    let (r, mut w) = stream.into_split();
    let mut r = BufReader::new(r);
    let limits = daemon.limits;
    loop {
        let line = match read_request(&mut r, &limits).await? {
            RequestLine::Text(line) => line,
            RequestLine::Closed => return Ok(()),
            RequestLine::TooLong => {
                let max = limits.max_request_bytes;
                let answer = format!("request longer than {max} bytes; closing the connection");
                return send(&mut w, &Response::error(answer)).await;
            }
            RequestLine::Idle => {
                let s = limits.idle_timeout.as_secs_f64();
                let answer = format!("no request within {s} s; closing the connection");
                return send(&mut w, &Response::error(answer)).await;
            }
            RequestLine::NotText => {
                send(&mut w, &Response::error("bad request: not UTF-8 text")).await?;
                continue;
            }
        };
        match Request::parse(&line) {
            Err(message) => send(&mut w, &Response::Error { message }).await?,
            Ok(Request::Status) => {
                let state = match &*daemon.lock() {
                    None => DaemonState::Idle,
                    Some(r) => DaemonState::Running {
                        experiment: r.name.clone(),
                        output: r.output.clone(),
                        duration_s: r.duration_s,
                        t_s: r
                            .ctl
                            .counters
                            .t_us
                            .load(std::sync::atomic::Ordering::Relaxed)
                            as f64
                            * 1e-6,
                    },
                };
                send(&mut w, &Response::Status(state)).await?;
            }
            Ok(Request::Stop) => {
                let r = if daemon.stop(StopReason::Client) {
                    Response::Stopping
                } else {
                    Response::error("no experiment is running")
                };
                send(&mut w, &r).await?;
            }
            Ok(Request::Run {
                experiment,
                file,
                output,
                overwrite,
            }) => {
                run(
                    &experiment,
                    &file,
                    output.as_deref(),
                    overwrite,
                    &daemon,
                    &mut w,
                )
                .await?;
            }
        }
    }
}

async fn run(
    text: &str,
    file: &str,
    output: Option<&Path>,
    overwrite: bool,
    daemon: &Arc<Daemon>,
    w: &mut (impl AsyncWriteExt + Unpin),
) -> std::io::Result<()> {
    let spec = match crate::experiment::ExperimentSpec::from_toml_str(text, file) {
        Ok(s) => s,
        Err(e) => return send(w, &Response::error(e.to_string())).await,
    };
    // Inside the output directory, new unless asked: refused here, before any device is opened.
    let default_name = format!("{}-{}.mcap", spec.name, timestamp());
    let output = match output::resolve(&daemon.output_dir, output, &default_name, overwrite) {
        Ok(p) => p,
        Err(e) => return send(w, &Response::error(e)).await,
    };
    let ctl = SessionControl::default();
    let busy = {
        let mut g = daemon.lock();
        match &*g {
            Some(r) => Some(format!("busy: experiment {:?} is running", r.name)),
            None => {
                *g = Some(Running {
                    ctl: ctl.clone(),
                    name: spec.name.clone(),
                    output: output.clone(),
                    duration_s: spec.duration_s,
                });
                None
            }
        }
    };
    if let Some(msg) = busy {
        return send(w, &Response::error(msg)).await;
    }
    let mut opts = daemon.template.clone();
    opts.spec = spec;
    opts.spec_text = text.to_string();
    opts.output = output.clone();
    opts.overwrite = overwrite;
    let rt = tokio::runtime::Handle::current();
    let (tx, mut rx) = tokio::sync::oneshot::channel();
    let thread_ctl = ctl.clone();
    let d = daemon.clone();
    let duration_s = opts.spec.duration_s;
    let spawned = std::thread::Builder::new()
        .name("leg-session".into())
        .spawn(move || {
            // Spawned from an I/O worker (SCHED_FIFO when permitted): start as an ordinary thread;
            // the session raises itself for as long as it needs.
            crate::rt::sched::set_normal_policy();
            let r = run_session(&opts, &rt, &thread_ctl);
            *d.lock() = None;
            let _ = tx.send(r);
        });
    if let Err(e) = spawned {
        *daemon.lock() = None;
        return send(w, &Response::error(format!("starting the session: {e}"))).await;
    }
    send(w, &Response::Accepted { output, duration_s }).await?;
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        tokio::select! {
            r = &mut rx => {
                let v = match r {
                    Ok(Ok(rep)) => Response::Done(Box::new(SessionSummary::from(&rep))),
                    Ok(Err(e)) => Response::error(e.to_string()),
                    Err(_) => Response::error("the session thread ended without a report"),
                };
                // The client may have gone; the session is over either way.
                let _ = send(w, &v).await;
                return Ok(());
            }
            _ = tick.tick() => {
                let t_s = ctl.counters.t_us.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-6;
                // A client that went away does not stop the experiment; keep waiting for the end.
                let _ = send(w, &Response::Progress { t_s }).await;
            }
        }
    }
}
