//! An in-process virtual CAN bus: every port that joins the same name sees every frame the others send
//! (not its own, as on a real bus). Frames sent together ([`CanTransport::send_batch`]) travel as
//! one bus message, so a receiver is woken once for them, as a controller's receive FIFO would
//! interrupt once for frames that arrived back to back.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use tokio::sync::broadcast;

use super::error::CanError;
use super::frame::{CanFrame, ReceivedFrame};
use super::transport::{BoxFuture, CanTransport};

/// Frames buffered per receiver before the slowest one starts losing frames.
pub const BUS_CAPACITY: usize = 4096;

/// Frames one bus message carries at most (a longer batch goes as several).
const BURST: usize = 4;

/// Frames sent together.
#[derive(Debug, Clone, Copy)]
struct Burst {
    frames: [CanFrame; BURST],
    len: usize,
}

impl Burst {
    /// The frames of `chunk` (1 to [`BURST`] of them).
    fn of(chunk: &[CanFrame]) -> Option<Self> {
        let first = *chunk.first()?;
        let mut frames = [first; BURST];
        let len = chunk.len().min(BURST);
        frames[..len].copy_from_slice(&chunk[..len]);
        Some(Self { frames, len })
    }
}

type Packet = (u64, Burst, Instant);

/// A port's receive side: the bus subscription and the rest of the burst being delivered.
#[derive(Debug)]
struct PortRx {
    rx: broadcast::Receiver<Packet>,
    pending: Option<(Burst, usize, Instant)>,
}

fn registry() -> &'static Mutex<HashMap<String, broadcast::Sender<Packet>>> {
    static BUSES: OnceLock<Mutex<HashMap<String, broadcast::Sender<Packet>>>> = OnceLock::new();
    BUSES.get_or_init(|| Mutex::new(HashMap::new()))
}

static NEXT_PORT: AtomicU64 = AtomicU64::new(1);

/// One port on a named virtual bus.
#[derive(Debug)]
pub struct VirtualBus {
    name: String,
    port: u64,
    tx: broadcast::Sender<Packet>,
    rx: tokio::sync::Mutex<PortRx>,
    lost: AtomicU64,
}

impl VirtualBus {
    /// Join (creating if needed) the bus called `name`.
    pub fn join(name: &str) -> Self {
        let mut reg = registry().lock().unwrap_or_else(|p| p.into_inner());
        let tx = reg
            .entry(name.to_string())
            .or_insert_with(|| broadcast::channel(BUS_CAPACITY).0)
            .clone();
        let rx = tx.subscribe();
        Self {
            name: name.to_string(),
            port: NEXT_PORT.fetch_add(1, Ordering::Relaxed),
            tx,
            rx: tokio::sync::Mutex::new(PortRx { rx, pending: None }),
            lost: AtomicU64::new(0),
        }
    }

    /// Bus messages (single frames or bursts) this port missed because it fell more than
    /// [`BUS_CAPACITY`] messages behind: a lower bound on the frames lost.
    pub fn lost_frames(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }

    async fn recv_frame(&self) -> Result<ReceivedFrame, CanError> {
        let mut port = self.rx.lock().await;
        loop {
            // The rest of a burst first; the state outlives the call, so a cancelled call loses
            // nothing.
            if let Some((burst, next, sent)) = port.pending {
                let frame = burst.frames[next];
                port.pending = (next + 1 < burst.len).then_some((burst, next + 1, sent));
                return Ok(ReceivedFrame {
                    frame,
                    host_time: sent.max(Instant::now()),
                    device_time_ms: None,
                });
            }
            match port.rx.recv().await {
                Ok((from, _, _)) if from == self.port => continue,
                Ok((_, burst, sent)) => port.pending = Some((burst, 0, sent)),
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    self.lost.fetch_add(n, Ordering::Relaxed);
                    tracing::warn!(bus = %self.name, lost = n, "virtual CAN port fell behind");
                }
                Err(broadcast::error::RecvError::Closed) => {
                    return Err(CanError::Closed(self.describe()));
                }
            }
        }
    }

    /// Put `frames` on the bus in order, [`BURST`] per message. No receiver is not an error: a
    /// bus with nobody listening just drops the frames.
    fn transmit(&self, frames: &[CanFrame]) {
        let now = Instant::now();
        for chunk in frames.chunks(BURST) {
            if let Some(b) = Burst::of(chunk) {
                let _ = self.tx.send((self.port, b, now));
            }
        }
    }
}

impl CanTransport for VirtualBus {
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
        self.transmit(std::slice::from_ref(&frame));
        Box::pin(async { Ok(()) })
    }

    fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
        self.transmit(frames);
        Box::pin(async { Ok(()) })
    }

    fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>> {
        Box::pin(self.recv_frame())
    }

    fn describe(&self) -> String {
        format!("virtual:{}", self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn frames_reach_other_ports_but_not_the_sender() {
        let a = VirtualBus::join("vb-test-1");
        let b = VirtualBus::join("vb-test-1");
        let c = VirtualBus::join("vb-test-other");
        let f = CanFrame::new(0x181, &[1, 2]).unwrap();
        a.send(f).await.unwrap();
        b.send(CanFrame::new(0x182, &[]).unwrap()).await.unwrap();
        assert_eq!(b.recv().await.unwrap().frame, f);
        assert_eq!(a.recv().await.unwrap().frame.id(), 0x182);
        let none = tokio::time::timeout(std::time::Duration::from_millis(20), c.recv()).await;
        assert!(none.is_err(), "another bus must not see the frame");
    }

    #[tokio::test]
    async fn a_batch_arrives_whole_and_in_order_also_when_longer_than_a_burst() {
        let a = VirtualBus::join("vb-test-batch");
        let b = VirtualBus::join("vb-test-batch");
        let frames: Vec<CanFrame> = (0..(2 * BURST as u16 + 1))
            .map(|i| CanFrame::new(0x180 + i, &[i as u8]).unwrap())
            .collect();
        a.send_batch(&frames).await.unwrap();
        a.send(CanFrame::new(0x700, &[5]).unwrap()).await.unwrap();
        for f in &frames {
            assert_eq!(b.recv().await.unwrap().frame, *f);
        }
        assert_eq!(b.recv().await.unwrap().frame.id(), 0x700);
        // A receive cancelled while it waits loses nothing of the burst that comes after it.
        let waited = tokio::time::timeout(std::time::Duration::from_millis(5), b.recv()).await;
        assert!(waited.is_err(), "nothing was on the bus");
        a.send_batch(&frames[..3]).await.unwrap();
        for f in &frames[..3] {
            assert_eq!(b.recv().await.unwrap().frame, *f, "no frame skipped");
        }
    }
}
