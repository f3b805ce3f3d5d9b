//! `FdStream` on a real pseudo-terminal: short reads (which clear the readiness) lose nothing that
//! arrives around them, a write into a full buffer waits and completes once the other side reads,
//! and the serial-port opener configures a tty that the same stream then drives.

use std::os::fd::OwnedFd;
use std::time::Duration;

use leg_drivers::can::fd_stream::{FdStream, open_serial};
use leg_drivers::pty::open_raw_pty;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::timeout;

/// Write `bytes` on `from` and check that `to` reads exactly them within 2 s.
async fn send_and_receive(from: &mut FdStream, to: &mut FdStream, bytes: &[u8], what: &str) {
    from.write_all(bytes).await.unwrap();
    let mut buf = vec![0u8; bytes.len()];
    timeout(Duration::from_secs(2), to.read_exact(&mut buf))
        .await
        .unwrap_or_else(|_| panic!("{what}: nothing arrived"))
        .unwrap();
    assert_eq!(buf, bytes, "{what}");
}

fn write_all_blocking(fd: &OwnedFd, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        let n = nix::unistd::write(fd, bytes).expect("writing the device side");
        bytes = &bytes[n..];
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn bytes_arriving_around_short_reads_are_all_received() {
    // A writer thread sends small chunks at irregular, short intervals, so chunks land while the
    // reader is between a short read (which clears the readiness) and its next wait.
    let pty = open_raw_pty().unwrap();
    let mut s = FdStream::new(pty.controller).unwrap();
    const CHUNKS: usize = 2_000;
    let device = pty.device;
    let writer = std::thread::spawn(move || {
        let mut sent = Vec::new();
        for i in 0..CHUNKS {
            let len = 1 + i % 7;
            let chunk: Vec<u8> = (0..len).map(|k| (i * 7 + k) as u8).collect();
            write_all_blocking(&device, &chunk);
            sent.extend_from_slice(&chunk);
            // 0–60 µs between chunks.
            let until = std::time::Instant::now() + Duration::from_micros((i % 4 * 20) as u64);
            while std::time::Instant::now() < until {
                std::hint::spin_loop();
            }
        }
        (sent, device)
    });
    let total: usize = (0..CHUNKS).map(|i| 1 + i % 7).sum();
    let mut got = Vec::new();
    // Smaller than most chunks: many reads fill the buffer (and must not clear the readiness,
    // bytes are left), many do not (and do).
    let mut buf = [0u8; 5];
    let mut full_reads = 0;
    let mut short_reads = 0;
    while got.len() < total {
        let n = timeout(Duration::from_secs(2), s.read(&mut buf))
            .await
            .unwrap_or_else(|_| {
                panic!(
                    "{} of {total} bytes received: data after a short read never woke the reader",
                    got.len()
                )
            })
            .unwrap();
        if n < buf.len() {
            short_reads += 1;
        } else {
            full_reads += 1;
        }
        got.extend_from_slice(&buf[..n]);
    }
    let (sent, _device) = writer.join().unwrap();
    assert_eq!(got, sent);
    assert!(
        short_reads > 100 && full_reads > 100,
        "{short_reads} short and {full_reads} full reads: the test did not exercise both"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_write_into_a_full_buffer_completes_once_the_other_side_reads() {
    let pty = open_raw_pty().unwrap();
    let mut s = FdStream::new(pty.controller).unwrap();
    // Fill the terminal's buffer: nobody reads the device side yet.
    let chunk = [0x55u8; 1024];
    let mut queued = 0usize;
    loop {
        match timeout(Duration::from_millis(50), s.write(&chunk)).await {
            Ok(Ok(n)) => queued += n,
            Ok(Err(e)) => panic!("write failed: {e}"),
            Err(_) => break, // the write is waiting for room
        }
        assert!(queued < 64 << 20, "the buffer never filled");
    }
    assert!(queued > 0);
    // Drain the device side on a plain thread while a full-size write waits.
    let device = pty.device;
    {
        use nix::fcntl::{FcntlArg, OFlag, fcntl};
        let flags = OFlag::from_bits_truncate(fcntl(&device, FcntlArg::F_GETFL).unwrap());
        fcntl(&device, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).unwrap();
    }
    let reader = std::thread::spawn(move || {
        let mut total = 0usize;
        let mut b = [0u8; 4096];
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while total < queued + chunk.len() && std::time::Instant::now() < deadline {
            match nix::unistd::read(&device, &mut b) {
                Ok(n) => total += n,
                Err(nix::errno::Errno::EAGAIN) => std::thread::sleep(Duration::from_millis(1)),
                Err(e) => panic!("reading the device side: {e}"),
            }
        }
        total
    });
    timeout(Duration::from_secs(3), s.write_all(&chunk))
        .await
        .expect("the write never completed after the other side read")
        .unwrap();
    let read = reader.join().unwrap();
    assert_eq!(read, queued + chunk.len(), "bytes lost or duplicated");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_serial_port_opens_as_a_configured_stream() {
    use std::os::fd::AsRawFd;
    let pty = open_raw_pty().unwrap();
    let path = pty.path.display().to_string();
    let mut port = open_serial(tokio_serial::new(&path, 115_200)).unwrap();
    // The terminal attributes were set on the tty itself (seen through the other descriptor).
    // (`serialport` sets the rate with termios2, so it is read back the same way.)
    // SAFETY: `termios2` is plain old data; all zeros is a valid value.
    let mut t2: libc::termios2 = unsafe { std::mem::zeroed() };
    // SAFETY: TCGETS2 fills a `termios2` on an open tty descriptor; `t2` outlives the call.
    let r = unsafe { libc::ioctl(pty.device.as_raw_fd(), libc::TCGETS2, &mut t2) };
    assert_eq!(r, 0, "TCGETS2: {}", std::io::Error::last_os_error());
    assert_eq!(t2.c_ospeed, 115_200);
    assert_eq!(t2.c_cflag & libc::CSIZE, libc::CS8, "not 8 data bits");
    let mut controller = FdStream::new(pty.controller).unwrap();
    send_and_receive(&mut controller, &mut port, b"t0800\r", "device → port").await;
    send_and_receive(&mut port, &mut controller, b"O\r", "port → device").await;
    assert!(open_serial(tokio_serial::new("/dev/leg-no-such-port", 115_200)).is_err());
}
