//! The [`CanTransport`] trait every CAN interface implements, and the boxed future it returns.

use std::future::Future;
use std::pin::Pin;

use super::error::CanError;
use super::frame::{CanFrame, ReceivedFrame};

/// A boxed, sendable future (keeps [`CanTransport`] object-safe).
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// A CAN interface: sends and receives classic frames. Both methods take `&self`; implementations
/// serialise senders among themselves and receivers among themselves, so sending never waits for a
/// pending receive.
pub trait CanTransport: Send + Sync {
    /// Queue one frame for transmission; resolves when it has been handed to the interface.
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>>;
    /// Queue several frames in order. Transports that can hand them to the interface in one
    /// operation (SLCAN: one write) override this; the default sends them one by one.
    fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
        Box::pin(async move {
            for &f in frames {
                self.send(f).await?;
            }
            Ok(())
        })
    }
    /// The next received frame (cancel-safe: a cancelled call loses no frame).
    fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>>;
    /// Human-readable description (the spec it was opened from).
    fn describe(&self) -> String;
}
