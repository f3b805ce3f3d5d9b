//! Foxglove viewers inside `leg perf-daemon`: WebSocket clients (tokio-tungstenite, the SDK's own
//! WebSocket library, speaking the `foxglove.sdk.v1` subprotocol) that subscribe to every channel
//! the endpoint advertises and either read everything (as a viewer does) or stop reading right
//! after subscribing (a viewer that hangs, whose queue inside the server then fills).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Result, anyhow};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

/// `--viewers`: the live endpoint off, or on with so many viewers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewerSetting {
    /// No endpoint (`off`).
    Off,
    /// The endpoint on, with `reading` viewers that read and `hung` that stop reading (`R` or
    /// `R+H`).
    On {
        /// Viewers that read everything.
        reading: usize,
        /// Viewers that subscribe and then never read again.
        hung: usize,
    },
}

impl std::fmt::Display for ViewerSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ViewerSetting::Off => f.write_str("off"),
            ViewerSetting::On { reading, hung: 0 } => write!(f, "{reading}"),
            ViewerSetting::On { reading, hung } => write!(f, "{reading}+{hung}"),
        }
    }
}

/// Parse one `--viewers` entry: `off`, `R` or `R+H`.
pub fn parse_viewer_setting(s: &str) -> Result<ViewerSetting, String> {
    if s == "off" {
        return Ok(ViewerSetting::Off);
    }
    let bad =
        || format!("`{s}`: a viewer setting is off, R or R+H (R reading viewers, H hung ones)");
    let (r, h) = s.split_once('+').unwrap_or((s, "0"));
    Ok(ViewerSetting::On {
        reading: r.trim().parse().map_err(|_| bad())?,
        hung: h.trim().parse().map_err(|_| bad())?,
    })
}

/// What one viewer saw.
#[derive(Debug, Clone, Default)]
pub struct ViewerReport {
    /// Whether it stopped reading after subscribing.
    pub hung: bool,
    /// Messages received.
    pub messages: u64,
    /// Their bytes.
    pub bytes: u64,
    /// Per message: receive time − log time [ns] (both Unix time: the age of the data it carries).
    pub age_ns: Vec<u64>,
}

/// The viewer threads of one benchmark run.
pub struct Viewers {
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<ViewerReport>>,
}

impl Viewers {
    /// Connect `reading` + `hung` viewers to `url` from threads pinned to `cpus`.
    pub fn spawn(url: &str, reading: usize, hung: usize, cpus: &[usize]) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut handles = Vec::new();
        for k in 0..reading + hung {
            let (url, stop, cpus) = (url.to_string(), stop.clone(), cpus.to_vec());
            handles.push(
                std::thread::Builder::new()
                    .name("fg-viewer".into())
                    .spawn(move || viewer(&url, k >= reading, &stop, &cpus))?,
            );
        }
        Ok(Self { stop, handles })
    }

    /// Stop them and collect what they saw.
    pub fn finish(self) -> Result<Vec<ViewerReport>> {
        self.stop.store(true, Ordering::Relaxed);
        self.handles
            .into_iter()
            .map(|h| h.join().map_err(|_| anyhow!("a viewer thread panicked")))
            .collect()
    }
}

fn viewer(url: &str, hung: bool, stop: &AtomicBool, cpus: &[usize]) -> ViewerReport {
    let _ = crate::rt::sched::pin_to_cpus(cpus);
    let mut rep = ViewerReport {
        hung,
        ..ViewerReport::default()
    };
    let Ok(rt) = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    else {
        return rep;
    };
    rt.block_on(async {
        let Ok(mut req) = url.into_client_request() else {
            return;
        };
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static("foxglove.sdk.v1"),
        );
        let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
            return;
        };
        while !stop.load(Ordering::Relaxed) {
            let next = tokio::time::timeout(Duration::from_millis(100), ws.next()).await;
            let msg = match next {
                Err(_) => continue,
                Ok(Some(Ok(m))) => m,
                Ok(_) => return,
            };
            match msg {
                Message::Text(t) => {
                    let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str()) else {
                        continue;
                    };
                    if v["op"] != "advertise" {
                        continue;
                    }
                    let subs: Vec<serde_json::Value> = v["channels"]
                        .as_array()
                        .map(|cs| {
                            cs.iter()
                                .enumerate()
                                .map(
                                    |(i, c)| serde_json::json!({"id": i + 1, "channelId": c["id"]}),
                                )
                                .collect()
                        })
                        .unwrap_or_default();
                    let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    if ws.send(Message::text(sub.to_string())).await.is_err() {
                        return;
                    }
                    if hung {
                        // Keep the connection, read nothing more.
                        while !stop.load(Ordering::Relaxed) {
                            tokio::time::sleep(Duration::from_millis(100)).await;
                        }
                        break;
                    }
                }
                Message::Binary(b) if b.len() >= 13 && b[0] == 1 => {
                    let mut t = [0u8; 8];
                    t.copy_from_slice(&b[5..13]);
                    let log_time = u64::from_le_bytes(t);
                    rep.messages += 1;
                    rep.bytes += b.len() as u64;
                    rep.age_ns
                        .push(leg_recorder::writer::unix_now_ns().saturating_sub(log_time));
                }
                _ => {}
            }
        }
        // A viewer that leaves says so (a hung one may not get that far: the server may have
        // dropped it).
        let _ = tokio::time::timeout(Duration::from_millis(500), ws.close(None)).await;
    });
    rep
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viewer_settings_parse_and_print_back() {
        for s in ["off", "0", "1", "8", "1+1", "0+2"] {
            assert_eq!(parse_viewer_setting(s).unwrap().to_string(), s);
        }
        assert_eq!(
            parse_viewer_setting("2+1").unwrap(),
            ViewerSetting::On {
                reading: 2,
                hung: 1
            }
        );
        for bad in ["", "x", "1+", "+1", "-1", "on"] {
            assert!(parse_viewer_setting(bad).is_err(), "{bad}");
        }
    }
}
