//! Whether a session file can be read in the memory this machine has now: sessions are read
//! whole, so a file far larger than memory is refused from its length before it is read.

use std::path::Path;

use crate::error::RecorderError;

/// Memory an MCAP recording needs while it is read, per byte of file: the file itself, every
/// message's bytes as scanned, and the decoded records (about five times the compressed size).
pub const MCAP_MEMORY_PER_BYTE: u64 = 8;
/// Memory an interchange CSV needs while it is read, per byte of file: the rows take about as much
/// as the text.
pub const CSV_MEMORY_PER_BYTE: u64 = 2;

/// Memory the kernel could give this process now without swapping (`MemAvailable` of
/// `/proc/meminfo`) [bytes]; `None` where that is not known.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// Refuse, before reading it, a session file that would need more memory than is available:
/// its length times `per_byte` ([`MCAP_MEMORY_PER_BYTE`], [`CSV_MEMORY_PER_BYTE`]) against
/// [`available_memory`]. Sessions are read whole; a file far larger than memory would otherwise
/// end in the out-of-memory killer after minutes of reading.
pub fn ensure_fits_in_memory(path: &Path, per_byte: u64) -> Result<(), RecorderError> {
    let bytes = std::fs::metadata(path)
        .map_err(|e| RecorderError::io(path, e))?
        .len();
    let needed = bytes.saturating_mul(per_byte);
    match available_memory() {
        Some(available) if needed > available => Err(RecorderError::TooLarge {
            path: path.to_path_buf(),
            bytes,
            needed,
            available,
        }),
        _ => Ok(()),
    }
}
