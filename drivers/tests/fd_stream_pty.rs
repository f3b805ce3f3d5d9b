//! `FdStream` on a real pseudo-terminal: a short read clears the readiness without losing what
//! arrives afterwards, a write into a full buffer waits and completes once the other side reads,
//! and the serial-port opener configures a tty the same stream then drives.

use std::os::fd::OwnedFd;
use std::time::Duration;

use leg_drivers::can::fd_stream::{FdStream, open_serial};
use leg_drivers::pty::open_raw_pty;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::timeout;

fn write_all_blocking(fd: &OwnedFd, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        let n = nix::unistd::write(fd, bytes).expect("writing the device side");
        bytes = &bytes[n..];
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn data_arriving_after_a_short_read_is_not_lost() {
    let pty = open_raw_pty().unwrap();
    let mut s = FdStream::new(pty.controller).unwrap();
    let mut buf = [0u8; 256];
    for round in 0..20u8 {
        // Fewer bytes than the buffer holds: the read is short and clears the readiness.
        let msg = [round; 10];
        write_all_blocking(&pty.device, &msg);
        let mut got = Vec::new();
        while got.len() < msg.len() {
            let n = timeout(Duration::from_secs(2), s.read(&mut buf))
                .await
                .unwrap_or_else(|_| {
                    panic!("round {round}: data after a short read never woke the reader")
                })
                .unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, msg);
        // The next round's bytes come later, after the reader has gone back to waiting.
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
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
    let pty = open_raw_pty().unwrap();
    let path = pty.path.display().to_string();
    let mut port = open_serial(tokio_serial::new(&path, 1_000_000)).unwrap();
    let mut controller = FdStream::new(pty.controller).unwrap();
    controller.write_all(b"t0800\r").await.unwrap();
    let mut buf = [0u8; 16];
    let n = timeout(Duration::from_secs(2), port.read(&mut buf))
        .await
        .expect("nothing read from the serial port")
        .unwrap();
    assert_eq!(&buf[..n], b"t0800\r");
    port.write_all(b"O\r").await.unwrap();
    let n = timeout(Duration::from_secs(2), controller.read(&mut buf))
        .await
        .expect("nothing written through the serial port")
        .unwrap();
    assert_eq!(&buf[..n], b"O\r");
    // A port that does not exist is an error naming nothing worse than the open.
    assert!(open_serial(tokio_serial::new("/dev/leg-no-such-port", 115_200)).is_err());
}
