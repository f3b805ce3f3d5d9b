//! The master's send queue, the path the 1 kHz control thread sends on: frames queued from a
//! thread outside the runtime reach the transport in order and together, a full queue and a dead
//! link are reported, and neither the normal path nor the failures allocate (a counting global
//! allocator watches the calling thread).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use leg_drivers::can::{BoxFuture, CanError, CanFrame, CanTransport, ReceivedFrame};
use leg_drivers::canopen::master::{Master, MasterError, TX_QUEUE};

struct Counting;

thread_local! {
    /// Whether this thread's allocations are being counted, and how many there were.
    static WATCH: Cell<(bool, usize)> = const { Cell::new((false, 0)) };
}

fn note() {
    // `try_with`: the allocator also runs while thread-locals are being torn down.
    let _ = WATCH.try_with(|w| {
        let (on, n) = w.get();
        if on {
            w.set((on, n + 1));
        }
    });
}

// SAFETY: every method forwards to the system allocator with the caller's arguments unchanged, so
// the allocator contract is `System`'s; the counting touches only atomics and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread, and its result.
fn allocations<T>(f: impl FnOnce() -> T) -> (usize, T) {
    WATCH.with(|w| w.set((true, 0)));
    let r = f();
    let n = WATCH.with(|w| {
        let (_, n) = w.get();
        w.set((false, 0));
        n
    });
    (n, r)
}

/// Records every batch the send task hands over; fails every send once `fail` is set; never
/// receives anything.
#[derive(Default)]
struct Recording {
    batches: Mutex<Vec<Vec<CanFrame>>>,
    fail: std::sync::atomic::AtomicBool,
}

impl Recording {
    fn batches(&self) -> Vec<Vec<CanFrame>> {
        self.batches.lock().unwrap().clone()
    }
}

impl CanTransport for Recording {
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
        self.send_batch_owned(vec![frame])
    }
    fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
        self.send_batch_owned(frames.to_vec())
    }
    fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>> {
        Box::pin(std::future::pending())
    }
    fn describe(&self) -> String {
        "recording".into()
    }
}

impl Recording {
    fn send_batch_owned(&self, frames: Vec<CanFrame>) -> BoxFuture<'_, Result<(), CanError>> {
        let fail = self.fail.load(std::sync::atomic::Ordering::SeqCst);
        if !fail {
            self.batches.lock().unwrap().push(frames);
        }
        Box::pin(async move {
            if fail {
                Err(CanError::Closed("recording".into()))
            } else {
                Ok(())
            }
        })
    }
}

fn frames() -> (CanFrame, CanFrame) {
    (
        CanFrame::new(0x201, &[0x0F, 0x00, 0x10, 0x00]).unwrap(),
        CanFrame::new(0x080, &[]).unwrap(),
    )
}

/// Wait (on a plain thread) until `cond` or 2 s.
fn wait_for(mut cond: impl FnMut() -> bool) -> bool {
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    cond()
}

/// A master on a recording transport, in a one-worker runtime like the daemon's I/O runtime.
fn master_on_one_worker() -> (tokio::runtime::Runtime, Arc<Recording>, Master) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let t = Arc::new(Recording::default());
    let m = rt.block_on(async { Master::new(t.clone(), Duration::from_millis(100)) });
    (rt, t, m)
}

#[test]
fn frames_from_a_foreign_thread_go_out_together_in_order_without_allocating() {
    let (rt, t, m) = master_on_one_worker();
    let (rpdo, sync) = frames();
    // Let the send task go to sleep first: the frames must wake it.
    std::thread::sleep(Duration::from_millis(20));
    for round in 0..50 {
        let (allocs, queued) = allocations(|| m.try_send_all(&[rpdo, sync]));
        assert_eq!(queued.unwrap(), 2);
        assert_eq!(allocs, 0, "round {round}: try_send_all allocated");
        assert!(
            wait_for(|| t.batches().len() == round + 1),
            "round {round}: the kick did not wake the send task ({} batches)",
            t.batches().len()
        );
    }
    assert!(t.batches().iter().all(|b| *b == vec![rpdo, sync]));
    let (allocs, one) = allocations(|| m.try_send(sync));
    one.unwrap();
    assert_eq!(allocs, 0, "try_send allocated");
    assert!(wait_for(|| t.batches().len() == 51));
    drop(m);
    drop(rt);
}

#[test]
fn a_full_queue_is_reported_and_nothing_is_lost_before_it() {
    // A current-thread runtime that is not running: the send task cannot drain the queue.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let t = Arc::new(Recording::default());
    let m = rt.block_on(async { Master::new(t.clone(), Duration::from_millis(100)) });
    let (rpdo, sync) = frames();
    // The queue takes TX_QUEUE - 1 frames: its last slot is never filled (a push into a full
    // crossbeam array can spin).
    let fill: Vec<CanFrame> = (0..TX_QUEUE - 3).map(|_| rpdo).collect();
    assert_eq!(m.try_send_all(&fill).unwrap(), TX_QUEUE - 3);
    m.try_send(rpdo).unwrap();
    // One place left: the first frame of the pair goes in, the second does not.
    assert_eq!(m.try_send_all(&[sync, sync]).unwrap(), 1);
    let (allocs, full) = allocations(|| m.try_send(sync));
    assert!(matches!(full, Err(MasterError::TxQueueFull)), "{full:?}");
    assert_eq!(allocs, 0, "the full-queue error allocated");
    // Now let the runtime run: everything queued goes out, in order.
    rt.block_on(async {
        let until = tokio::time::Instant::now() + Duration::from_secs(2);
        while t.batches().concat().len() < TX_QUEUE - 1 && tokio::time::Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    });
    let sent: Vec<CanFrame> = t.batches().concat();
    assert_eq!(sent.len(), TX_QUEUE - 1);
    assert!(sent[..TX_QUEUE - 2].iter().all(|f| *f == rpdo));
    assert_eq!(sent[TX_QUEUE - 2], sync);
}

#[test]
fn frames_pushed_back_to_back_from_another_thread_all_arrive_in_order() {
    let (rt, t, m) = master_on_one_worker();
    const N: u32 = 20_000;
    let producer = {
        let m = m.clone();
        std::thread::spawn(move || {
            let mut full = 0u64;
            for i in 0..N {
                let f = CanFrame::new(0x201, &i.to_le_bytes()).unwrap();
                loop {
                    match m.try_send(f) {
                        Ok(()) => break,
                        Err(MasterError::TxQueueFull) => {
                            full += 1;
                            std::thread::yield_now();
                        }
                        Err(e) => panic!("frame {i}: {e}"),
                    }
                }
            }
            full
        })
    };
    producer.join().unwrap();
    assert!(
        wait_for(|| t.batches().concat().len() == N as usize),
        "{} of {N} frames arrived",
        t.batches().concat().len()
    );
    let got: Vec<u32> = t
        .batches()
        .concat()
        .iter()
        .map(|f| u32::from_le_bytes(f.data().try_into().unwrap()))
        .collect();
    assert!(
        got.iter().copied().eq(0..N),
        "frames lost, repeated or reordered"
    );
    drop(m);
    drop(rt);
}

#[test]
fn async_and_cyclic_sends_keep_their_order() {
    let (rt, t, m) = master_on_one_worker();
    let (rpdo, sync) = frames();
    let nmt = CanFrame::new(0x000, &[0x01, 0x04]).unwrap();
    rt.block_on(async {
        for _ in 0..20 {
            m.send(nmt).await.unwrap();
            m.try_send_all(&[rpdo, sync]).unwrap();
        }
    });
    assert!(wait_for(|| t.batches().concat().len() == 60));
    let sent = t.batches().concat();
    assert!(
        sent.chunks(3).all(|c| c == [nmt, rpdo, sync]),
        "an async frame and the cyclic frames queued after it went out of order"
    );
}

#[test]
fn a_dead_link_is_reported_without_allocating() {
    let (rt, t, m) = master_on_one_worker();
    let mut events = m.subscribe();
    t.fail.store(true, std::sync::atomic::Ordering::SeqCst);
    let (rpdo, _) = frames();
    m.try_send(rpdo).unwrap();
    let down =
        rt.block_on(async { tokio::time::timeout(Duration::from_secs(2), events.recv()).await });
    assert!(
        matches!(
            down,
            Ok(Ok(leg_drivers::canopen::master::MasterEvent::LinkDown(_)))
        ),
        "{down:?}"
    );
    for _ in 0..10 {
        let (allocs, r) = allocations(|| m.try_send(rpdo));
        match r {
            Err(MasterError::Stopped(why)) => assert!(why.contains("recording"), "{why}"),
            other => panic!("expected the dead link, got {other:?}"),
        }
        assert_eq!(allocs, 0, "reporting the dead link allocated");
    }
}
