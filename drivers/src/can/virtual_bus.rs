//! An in-process virtual CAN bus: every port that joins the same name sees every frame the others send
//! (not its own, as on a real bus).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use tokio::sync::broadcast;

use super::{BoxFuture, CanError, CanFrame, CanTransport, ReceivedFrame};

/// Frames buffered per receiver before the slowest one starts losing frames.
pub const BUS_CAPACITY: usize = 4096;

type Packet = (u64, CanFrame, Instant);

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
    rx: tokio::sync::Mutex<broadcast::Receiver<Packet>>,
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
            rx: tokio::sync::Mutex::new(rx),
            lost: AtomicU64::new(0),
        }
    }

    /// Frames this port missed because it fell more than [`BUS_CAPACITY`] frames behind.
    pub fn lost_frames(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }

    async fn recv_frame(&self) -> Result<ReceivedFrame, CanError> {
        let mut rx = self.rx.lock().await;
        loop {
            match rx.recv().await {
                Ok((from, _, _)) if from == self.port => continue,
                Ok((_, frame, sent)) => {
                    return Ok(ReceivedFrame {
                        frame,
                        host_time: sent.max(Instant::now()),
                        device_time_ms: None,
                    });
                }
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
}

impl CanTransport for VirtualBus {
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
        // No receiver is not an error: a bus with nobody listening just drops the frame.
        let _ = self.tx.send((self.port, frame, Instant::now()));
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
}
