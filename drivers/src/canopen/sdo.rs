//! Sans-IO SDO client (CiA 301): expedited and segmented upload (read) and download (write).
//!
//! Start a transfer with [`SdoClient::upload`] or [`SdoClient::download`], send the returned frame to
//! the server's COB-ID (0x600 + node), feed every frame from 0x580 + node to [`SdoClient::on_frame`]
//! and call [`SdoClient::poll`] when [`SdoClient::deadline`] passes. Each call returns an
//! [`SdoStep`]: possibly a frame to send and possibly the transfer's outcome.

use std::fmt;
use std::time::{Duration, Instant};

use super::NodeId;
use super::abort::AbortCode;
use crate::can::CanFrame;

/// Default SDO response timeout.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(500);

/// Largest object this client accepts in a segmented upload.
pub const MAX_UPLOAD: usize = 4096;

/// Which side aborted an SDO transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AbortSide {
    /// The node's SDO server sent an abort.
    Server,
    /// This client aborted (timeout, protocol violation).
    Client,
}

/// Direction of a transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Read from the node.
    Upload,
    /// Write to the node.
    Download,
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Upload => "upload (read)",
            Self::Download => "download (write)",
        })
    }
}

/// Errors of SDO transfers.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SdoError {
    /// The transfer was aborted.
    #[error("SDO {direction} of {index:#06x}:{subindex:02x} on node {node} aborted by the {}: {code}", match side { AbortSide::Server => "drive", AbortSide::Client => "master" })]
    Aborted {
        /// Node.
        node: u8,
        /// Direction.
        direction: Direction,
        /// Object index.
        index: u16,
        /// Sub-index.
        subindex: u8,
        /// The abort code (decoded in the message).
        code: AbortCode,
        /// Who aborted.
        side: AbortSide,
        /// Extra detail from the client (what was wrong), empty for server aborts.
        detail: String,
    },
    /// A transfer is already in progress on this client.
    #[error("SDO client of node {0} is busy with another transfer")]
    Busy(u8),
    /// The data to write is empty or too large.
    #[error("SDO download of {len} bytes not possible (1…{max} bytes)")]
    BadLength {
        /// Given length.
        len: usize,
        /// Largest supported length.
        max: usize,
    },
}

impl SdoError {
    /// The abort code, if this is an abort.
    pub fn abort_code(&self) -> Option<AbortCode> {
        match self {
            Self::Aborted { code, .. } => Some(*code),
            _ => None,
        }
    }
}

/// What a call into the client produced.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SdoStep {
    /// A frame to send to the server (next request, or the client's abort).
    pub send: Option<CanFrame>,
    /// The finished transfer: uploaded data (empty for downloads) or the error.
    pub done: Option<Result<Vec<u8>, SdoError>>,
}

#[derive(Debug, Clone)]
enum Phase {
    UploadInit,
    UploadSegments {
        toggle: bool,
        data: Vec<u8>,
        size: Option<usize>,
    },
    DownloadInit {
        data: Vec<u8>,
        expedited: bool,
    },
    DownloadSegments {
        data: Vec<u8>,
        offset: usize,
        toggle: bool,
        last_sent: bool,
    },
}

#[derive(Debug, Clone)]
struct Transfer {
    index: u16,
    subindex: u8,
    deadline: Instant,
    phase: Phase,
}

/// An SDO client for one node.
#[derive(Debug, Clone)]
pub struct SdoClient {
    node: NodeId,
    timeout: Duration,
    transfer: Option<Transfer>,
}

fn frame(node: NodeId, bytes: [u8; 8]) -> CanFrame {
    CanFrame::fixed(node.sdo_rx(), &bytes)
}

fn mux(b: &mut [u8; 8], index: u16, subindex: u8) {
    b[1..3].copy_from_slice(&index.to_le_bytes());
    b[3] = subindex;
}

/// The abort frame a client (or server) sends: `0x80`, index, sub-index, code.
pub fn abort_bytes(index: u16, subindex: u8, code: AbortCode) -> [u8; 8] {
    let mut b = [0x80, 0, 0, 0, 0, 0, 0, 0];
    mux(&mut b, index, subindex);
    b[4..8].copy_from_slice(&code.0.to_le_bytes());
    b
}

impl SdoClient {
    /// A client for `node` with response timeout `timeout`.
    pub fn new(node: NodeId, timeout: Duration) -> Self {
        Self {
            node,
            timeout,
            transfer: None,
        }
    }

    /// The node this client talks to.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Whether a transfer is in progress.
    pub fn is_busy(&self) -> bool {
        self.transfer.is_some()
    }

    /// When [`SdoClient::poll`] must be called if no response arrives.
    pub fn deadline(&self) -> Option<Instant> {
        self.transfer.as_ref().map(|t| t.deadline)
    }

    /// Start reading `index:subindex`; returns the request frame.
    pub fn upload(&mut self, index: u16, subindex: u8, now: Instant) -> Result<CanFrame, SdoError> {
        if self.is_busy() {
            return Err(SdoError::Busy(self.node.get()));
        }
        let mut b = [0x40, 0, 0, 0, 0, 0, 0, 0];
        mux(&mut b, index, subindex);
        self.transfer = Some(Transfer {
            index,
            subindex,
            deadline: now + self.timeout,
            phase: Phase::UploadInit,
        });
        Ok(frame(self.node, b))
    }

    /// Start writing `data` to `index:subindex` (expedited up to 4 bytes, segmented above).
    pub fn download(
        &mut self,
        index: u16,
        subindex: u8,
        data: &[u8],
        now: Instant,
    ) -> Result<CanFrame, SdoError> {
        if self.is_busy() {
            return Err(SdoError::Busy(self.node.get()));
        }
        if data.is_empty() || data.len() > MAX_UPLOAD {
            return Err(SdoError::BadLength {
                len: data.len(),
                max: MAX_UPLOAD,
            });
        }
        let mut b = [0u8; 8];
        mux(&mut b, index, subindex);
        let expedited = data.len() <= 4;
        if expedited {
            b[0] = 0x20 | (((4 - data.len()) as u8) << 2) | 0x03;
            b[4..4 + data.len()].copy_from_slice(data);
        } else {
            b[0] = 0x21;
            b[4..8].copy_from_slice(&(data.len() as u32).to_le_bytes());
        }
        self.transfer = Some(Transfer {
            index,
            subindex,
            deadline: now + self.timeout,
            phase: Phase::DownloadInit {
                data: data.to_vec(),
                expedited,
            },
        });
        Ok(frame(self.node, b))
    }

    /// Check the timeout; after the deadline the client aborts with code 0x05040000.
    pub fn poll(&mut self, now: Instant) -> SdoStep {
        match &self.transfer {
            Some(t) if now >= t.deadline => {
                self.client_abort(AbortCode::TIMEOUT, "no response from the drive")
            }
            _ => SdoStep::default(),
        }
    }

    /// Abort the running transfer from the client side (e.g. on cancellation).
    pub fn cancel(&mut self) -> SdoStep {
        if self.transfer.is_none() {
            return SdoStep::default();
        }
        self.client_abort(AbortCode::GENERAL, "transfer cancelled by the master")
    }

    fn direction(t: &Transfer) -> Direction {
        match t.phase {
            Phase::UploadInit | Phase::UploadSegments { .. } => Direction::Upload,
            _ => Direction::Download,
        }
    }

    fn client_abort(&mut self, code: AbortCode, detail: &str) -> SdoStep {
        let Some(t) = self.transfer.take() else {
            return SdoStep::default();
        };
        SdoStep {
            send: Some(frame(self.node, abort_bytes(t.index, t.subindex, code))),
            done: Some(Err(SdoError::Aborted {
                node: self.node.get(),
                direction: Self::direction(&t),
                index: t.index,
                subindex: t.subindex,
                code,
                side: AbortSide::Client,
                detail: detail.to_string(),
            })),
        }
    }

    fn finish(&mut self, result: Vec<u8>) -> SdoStep {
        self.transfer = None;
        SdoStep {
            send: None,
            done: Some(Ok(result)),
        }
    }

    /// Handle a frame from the server (COB-ID 0x580 + node; other frames are ignored).
    pub fn on_frame(&mut self, f: &CanFrame, now: Instant) -> SdoStep {
        if f.id() != u32::from(self.node.sdo_tx()) || f.is_remote() {
            return SdoStep::default();
        }
        let Some(mut t) = self.transfer.take() else {
            return SdoStep::default();
        };
        let d = f.data();
        if d.len() < 8 {
            self.transfer = Some(t);
            return self.client_abort(AbortCode::BAD_COMMAND, "SDO response shorter than 8 bytes");
        }
        let cmd = d[0];
        let index = u16::from_le_bytes([d[1], d[2]]);
        let subindex = d[3];
        let scs = cmd >> 5;
        if scs == 4 {
            // Abort from the server. Accept it for our object (or any object during segments).
            let code = AbortCode(u32::from_le_bytes([d[4], d[5], d[6], d[7]]));
            return SdoStep {
                send: None,
                done: Some(Err(SdoError::Aborted {
                    node: self.node.get(),
                    direction: Self::direction(&t),
                    index: t.index,
                    subindex: t.subindex,
                    code,
                    side: AbortSide::Server,
                    detail: String::new(),
                })),
            };
        }
        t.deadline = now + self.timeout;
        let same_object = index == t.index && subindex == t.subindex;
        let (ti, ts) = (t.index, t.subindex);
        match std::mem::replace(&mut t.phase, Phase::UploadInit) {
            Phase::UploadInit => {
                if scs != 2 {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::BAD_COMMAND,
                        &format!("expected an upload response, got command byte {cmd:#04x}"),
                    );
                }
                if !same_object {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::GENERAL,
                        &format!("response names object {index:#06x}:{subindex:02x}"),
                    );
                }
                let expedited = cmd & 0x02 != 0;
                let size_given = cmd & 0x01 != 0;
                if expedited {
                    let n = if size_given {
                        4 - usize::from((cmd >> 2) & 0x03)
                    } else {
                        4
                    };
                    return self.finish(d[4..4 + n].to_vec());
                }
                let size = if size_given {
                    let s = u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize;
                    if s > MAX_UPLOAD {
                        self.transfer = Some(t);
                        return self.client_abort(
                            AbortCode::OUT_OF_MEMORY,
                            &format!("object of {s} bytes too large"),
                        );
                    }
                    Some(s)
                } else {
                    None
                };
                t.phase = Phase::UploadSegments {
                    toggle: false,
                    data: Vec::new(),
                    size,
                };
                self.transfer = Some(t);
                SdoStep {
                    send: Some(frame(self.node, [0x60, 0, 0, 0, 0, 0, 0, 0])),
                    done: None,
                }
            }
            Phase::UploadSegments {
                toggle,
                mut data,
                size,
            } => {
                if scs != 0 {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::BAD_COMMAND,
                        &format!("expected an upload segment, got command byte {cmd:#04x}"),
                    );
                }
                if (cmd & 0x10 != 0) != toggle {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::TOGGLE_BIT,
                        "upload segment toggle bit not alternated",
                    );
                }
                let n = 7 - usize::from((cmd >> 1) & 0x07);
                data.extend_from_slice(&d[1..1 + n]);
                let last = cmd & 0x01 != 0;
                if size.is_some_and(|s| data.len() > s) || data.len() > MAX_UPLOAD {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::LENGTH_TOO_HIGH,
                        "more data than the announced size",
                    );
                }
                if last {
                    if size.is_some_and(|s| data.len() < s) {
                        self.transfer = Some(t);
                        return self.client_abort(
                            AbortCode::LENGTH_TOO_LOW,
                            "less data than the announced size",
                        );
                    }
                    return self.finish(data);
                }
                let next = !toggle;
                t.phase = Phase::UploadSegments {
                    toggle: next,
                    data,
                    size,
                };
                self.transfer = Some(t);
                SdoStep {
                    send: Some(frame(
                        self.node,
                        [0x60 | (u8::from(next) << 4), 0, 0, 0, 0, 0, 0, 0],
                    )),
                    done: None,
                }
            }
            Phase::DownloadInit { data, expedited } => {
                if scs != 3 {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::BAD_COMMAND,
                        &format!("expected a download response, got command byte {cmd:#04x}"),
                    );
                }
                if !same_object {
                    self.transfer = Some(t);
                    return self.client_abort(AbortCode::GENERAL, &format!("response names object {index:#06x}:{subindex:02x} instead of {ti:#06x}:{ts:02x}"));
                }
                if expedited {
                    return self.finish(Vec::new());
                }
                self.send_segment(t, data, 0, false)
            }
            Phase::DownloadSegments {
                data,
                offset,
                toggle,
                last_sent,
            } => {
                if scs != 1 {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::BAD_COMMAND,
                        &format!(
                            "expected a download segment response, got command byte {cmd:#04x}"
                        ),
                    );
                }
                if (cmd & 0x10 != 0) != toggle {
                    self.transfer = Some(t);
                    return self.client_abort(
                        AbortCode::TOGGLE_BIT,
                        "download segment response toggle bit not alternated",
                    );
                }
                if last_sent {
                    return self.finish(Vec::new());
                }
                self.send_segment(t, data, offset, !toggle)
            }
        }
    }

    fn send_segment(
        &mut self,
        mut t: Transfer,
        data: Vec<u8>,
        offset: usize,
        toggle: bool,
    ) -> SdoStep {
        let chunk = &data[offset..(offset + 7).min(data.len())];
        let last = offset + chunk.len() >= data.len();
        let mut b = [0u8; 8];
        b[0] = (u8::from(toggle) << 4) | (((7 - chunk.len()) as u8) << 1) | u8::from(last);
        b[1..1 + chunk.len()].copy_from_slice(chunk);
        let offset = offset + chunk.len();
        t.phase = Phase::DownloadSegments {
            data,
            offset,
            toggle,
            last_sent: last,
        };
        self.transfer = Some(t);
        SdoStep {
            send: Some(frame(self.node, b)),
            done: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeId {
        NodeId::new(3).unwrap()
    }

    fn resp(b: [u8; 8]) -> CanFrame {
        CanFrame::new(0x583, &b).unwrap()
    }

    #[test]
    fn expedited_upload_and_download() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
        let req = c.upload(0x6041, 0, t0).unwrap();
        assert_eq!(
            (req.id(), req.data()),
            (0x603, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0][..])
        );
        let s = c.on_frame(&resp([0x4B, 0x41, 0x60, 0, 0x37, 0x02, 0, 0]), t0);
        assert_eq!(s.done, Some(Ok(vec![0x37, 0x02])));
        let req = c.download(0x6040, 0, &[0x0F, 0x00], t0).unwrap();
        assert_eq!(req.data(), &[0x2B, 0x40, 0x60, 0, 0x0F, 0, 0, 0]);
        let s = c.on_frame(&resp([0x60, 0x40, 0x60, 0, 0, 0, 0, 0]), t0);
        assert_eq!(s.done, Some(Ok(vec![])));
        assert!(!c.is_busy());
    }

    #[test]
    fn segmented_upload_collects_segments_with_toggling() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
        c.upload(0x1008, 0, t0).unwrap();
        let s = c.on_frame(&resp([0x41, 0x08, 0x10, 0, 10, 0, 0, 0]), t0);
        assert_eq!(s.send.unwrap().data()[0], 0x60);
        let s = c.on_frame(&resp([0x00, b'a', b'b', b'c', b'd', b'e', b'f', b'g']), t0);
        assert_eq!(s.send.unwrap().data()[0], 0x70);
        let s = c.on_frame(
            &resp([0x10 | (4 << 1) | 1, b'h', b'i', b'j', 0, 0, 0, 0]),
            t0,
        );
        assert_eq!(s.done, Some(Ok(b"abcdefghij".to_vec())));
    }

    #[test]
    fn segmented_download_splits_into_seven_byte_segments() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
        let data: Vec<u8> = (1..=10).collect();
        let req = c.download(0x2001, 1, &data, t0).unwrap();
        assert_eq!(req.data(), &[0x21, 0x01, 0x20, 1, 10, 0, 0, 0]);
        let s = c.on_frame(&resp([0x60, 0x01, 0x20, 1, 0, 0, 0, 0]), t0);
        assert_eq!(s.send.unwrap().data(), &[0x00, 1, 2, 3, 4, 5, 6, 7]);
        let s = c.on_frame(&resp([0x20, 0, 0, 0, 0, 0, 0, 0]), t0);
        assert_eq!(
            s.send.unwrap().data(),
            &[0x10 | (4 << 1) | 1, 8, 9, 10, 0, 0, 0, 0]
        );
        let s = c.on_frame(&resp([0x30, 0, 0, 0, 0, 0, 0, 0]), t0);
        assert_eq!(s.done, Some(Ok(vec![])));
    }

    #[test]
    fn server_abort_is_decoded() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
        c.upload(0x1234, 5, t0).unwrap();
        let s = c.on_frame(&resp(abort_bytes(0x1234, 5, AbortCode::NO_OBJECT)), t0);
        let e = s.done.unwrap().unwrap_err();
        assert_eq!(e.abort_code(), Some(AbortCode::NO_OBJECT));
        assert!(s.send.is_none(), "no reply to an abort");
        let msg = e.to_string();
        assert!(
            msg.contains("0x1234:05") && msg.contains("does not exist") && msg.contains("drive"),
            "{msg}"
        );
    }

    #[test]
    fn timeout_aborts_from_the_client() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), Duration::from_millis(10));
        c.upload(0x6041, 0, t0).unwrap();
        assert_eq!(c.poll(t0 + Duration::from_millis(5)), SdoStep::default());
        let s = c.poll(t0 + Duration::from_millis(10));
        assert_eq!(
            s.send.unwrap().data(),
            &abort_bytes(0x6041, 0, AbortCode::TIMEOUT)
        );
        assert_eq!(
            s.done.unwrap().unwrap_err().abort_code(),
            Some(AbortCode::TIMEOUT)
        );
        assert!(!c.is_busy());
    }

    #[test]
    fn protocol_violations_abort_with_the_matching_code() {
        let t0 = Instant::now();
        let cases: [(&[[u8; 8]], AbortCode); 5] = [
            (&[[0xE0, 0x08, 0x10, 0, 0, 0, 0, 0]], AbortCode::BAD_COMMAND),
            (&[[0x4B, 0x09, 0x10, 0, 0, 0, 0, 0]], AbortCode::GENERAL),
            (
                &[
                    [0x41, 0x08, 0x10, 0, 9, 0, 0, 0],
                    [0x10, 0, 0, 0, 0, 0, 0, 0],
                ],
                AbortCode::TOGGLE_BIT,
            ),
            (
                &[
                    [0x41, 0x08, 0x10, 0, 3, 0, 0, 0],
                    [0x00, 1, 2, 3, 4, 5, 6, 7],
                ],
                AbortCode::LENGTH_TOO_HIGH,
            ),
            (
                &[
                    [0x41, 0x08, 0x10, 0, 9, 0, 0, 0],
                    [0x01 | (4 << 1), 1, 2, 3, 0, 0, 0, 0],
                ],
                AbortCode::LENGTH_TOO_LOW,
            ),
        ];
        for (frames, code) in cases {
            let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
            c.upload(0x1008, 0, t0).unwrap();
            let mut last = SdoStep::default();
            for f in frames {
                last = c.on_frame(&resp(*f), t0);
            }
            assert_eq!(
                last.done.clone().unwrap().unwrap_err().abort_code(),
                Some(code),
                "{frames:?}"
            );
            assert_eq!(
                last.send.unwrap().data()[0],
                0x80,
                "client sends an abort frame"
            );
        }
    }

    #[test]
    fn busy_and_bad_lengths_are_refused() {
        let t0 = Instant::now();
        let mut c = SdoClient::new(node(), DEFAULT_TIMEOUT);
        assert!(matches!(
            c.download(1, 0, &[], t0),
            Err(SdoError::BadLength { .. })
        ));
        c.upload(1, 0, t0).unwrap();
        assert_eq!(c.upload(1, 0, t0), Err(SdoError::Busy(3)));
        let s = c.on_frame(
            &CanFrame::new(0x584, &[0x4B, 1, 0, 0, 0, 0, 0, 0]).unwrap(),
            t0,
        );
        assert_eq!(s, SdoStep::default(), "frames of other nodes are ignored");
    }
}
