//! Reading a damaged MCAP never allocates more than the reader's record limit, whatever lengths the
//! damage declares: a global allocator notes the largest single request while every `mcap_reader`
//! corpus input (among them a record that declares a 4 GiB string) and hand-made damaged chunks are
//! scanned.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use leg_recorder::scan::{RECORD_LIMIT, Scan};

struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every method forwards to the system allocator with the caller's arguments unchanged, so
// the allocator contract is `System`'s; the bookkeeping touches only an atomic and never allocates.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::SeqCst);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`'s contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::SeqCst);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`'s contract.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`'s contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::SeqCst);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Largest = Largest;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

/// An uncompressed chunk holding `records` (CRC 0: not checked).
fn chunk(records: &[u8]) -> Vec<u8> {
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&(records.len() as u64).to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes()); // compression ""
    body.extend_from_slice(&(records.len() as u64).to_le_bytes());
    body.extend_from_slice(records);
    record(0x06, &body)
}

/// A channel record whose topic declares `topic_len` bytes and holds six.
fn channel(topic_len: u32) -> Vec<u8> {
    let mut body = vec![1, 0, 0, 0];
    body.extend_from_slice(&topic_len.to_le_bytes());
    body.extend_from_slice(b"/topic");
    body.extend_from_slice(&0u32.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    record(0x04, &body)
}

fn file(records: &[Vec<u8>]) -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    for r in records {
        f.extend_from_slice(r);
    }
    f
}

fn scan_within_limit(what: &str, bytes: &[u8]) -> Scan {
    LARGEST.store(0, Ordering::SeqCst);
    let scan = Scan::of(bytes);
    let largest = LARGEST.load(Ordering::SeqCst);
    assert!(
        largest <= 2 * RECORD_LIMIT,
        "{what}: one allocation of {largest} bytes for a {}-byte input",
        bytes.len()
    );
    scan
}

#[test]
fn no_declared_length_is_allocated_beyond_the_record_limit() {
    // A channel at the top level and inside a chunk, its topic declaring 4 GiB.
    let top = file(&[channel(u32::MAX)]);
    let scan = scan_within_limit("top-level channel", &top);
    assert!(scan.damage.is_some());
    assert_eq!(
        scan.intact_bytes,
        MAGIC.len() as u64,
        "the damage is the channel"
    );
    let inner = file(&[chunk(&channel(u32::MAX))]);
    let scan = scan_within_limit("channel in a chunk", &inner);
    assert!(scan.damage.is_some());
    assert_eq!(scan.intact_bytes, MAGIC.len() as u64);
    // A record inside a chunk declaring 1 TiB.
    let mut huge = vec![0x05];
    huge.extend_from_slice(&(1u64 << 40).to_le_bytes());
    huge.extend_from_slice(&[0; 22]);
    let scan = scan_within_limit("1 TiB message in a chunk", &file(&[chunk(&huge)]));
    assert!(scan.damage.is_some());
    // A record inside an uncompressed chunk that declares more than the chunk holds (the `mcap`
    // reader's own walk overflows on this one).
    let mut overrun = channel(6);
    overrun[1..9].copy_from_slice(&100u64.to_le_bytes());
    let scan = scan_within_limit("record past its chunk", &file(&[chunk(&overrun)]));
    assert!(
        scan.damage
            .as_deref()
            .is_some_and(|d| d.contains("the chunk holds")),
        "{:?}",
        scan.damage
    );
    assert_eq!(scan.intact_bytes, MAGIC.len() as u64);
    // The same records whole are read.
    let whole = file(&[chunk(&channel(6)), channel(6)]);
    let scan = scan_within_limit("whole", &whole);
    assert_eq!(scan.channels.len(), 1);
    assert_eq!(scan.intact_bytes, whole.len() as u64);

    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../corpus/mcap_reader");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("the mcap_reader corpus") {
        let path = entry.expect("corpus entry").path();
        let bytes = std::fs::read(&path).expect("corpus file");
        scan_within_limit(&path.display().to_string(), &bytes);
        n += 1;
    }
    assert!(n > 0, "the corpus is empty");
}
