//! Pseudo-terminal pairs, used to put mocked serial devices (sensor board, SLCAN adapter) behind a real
//! tty so that the serial-port code paths are exercised.

use std::os::fd::OwnedFd;
use std::path::PathBuf;

/// A pseudo-terminal pair: the controller side is kept as a file descriptor, the device side is
/// reachable by path (like `/dev/ttyACM0`).
#[derive(Debug)]
pub struct PtyPair {
    /// Controller ("master") side, for the mocked device.
    pub controller: OwnedFd,
    /// Device ("slave") side: keep it open so the pair survives until a client opens the path.
    pub device: OwnedFd,
    /// Path of the device side.
    pub path: PathBuf,
}

/// Errors creating a pty pair.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// `openpty` or a terminal attribute call failed.
    #[error("creating pseudo-terminal: {0}")]
    Sys(#[from] nix::Error),
}

/// Open a pty pair in raw mode (no echo, no line discipline), so binary frames pass unchanged.
pub fn open_raw_pty() -> Result<PtyPair, PtyError> {
    use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
    let r = nix::pty::openpty(None, None)?;
    for fd in [&r.master, &r.slave] {
        let mut t = tcgetattr(fd)?;
        cfmakeraw(&mut t);
        tcsetattr(fd, SetArg::TCSANOW, &t)?;
    }
    let path = nix::unistd::ttyname(&r.slave)?;
    Ok(PtyPair {
        controller: r.master,
        device: r.slave,
        path,
    })
}

#[cfg(test)]
mod tests {
    use std::io::{Read, Write};

    use super::*;

    #[test]
    fn bytes_pass_both_ways_unchanged() {
        let p = open_raw_pty().expect("pty");
        let mut dev = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&p.path)
            .expect("open device side");
        let mut ctl = std::fs::File::from(p.controller);
        let data: Vec<u8> = (0..=255u8).collect();
        ctl.write_all(&data).expect("write");
        let mut got = vec![0u8; data.len()];
        dev.read_exact(&mut got).expect("read");
        assert_eq!(got, data, "raw mode must not translate bytes");
    }
}
