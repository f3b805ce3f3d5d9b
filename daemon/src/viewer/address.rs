//! The address of the live endpoint, as `--foxglove` takes it.

use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs};

/// The default port of the Foxglove WebSocket protocol.
pub const DEFAULT_PORT: u16 = 8765;

/// `PORT` (bound to 127.0.0.1), `HOST:PORT` or `[V6]:PORT` (a host name is resolved; the first
/// address wins).
pub fn parse_endpoint(s: &str) -> Result<SocketAddr, String> {
    let s = s.trim();
    if let Ok(port) = s.parse::<u16>() {
        return Ok(SocketAddr::from((Ipv4Addr::LOCALHOST, port)));
    }
    if let Ok(a) = s.parse::<SocketAddr>() {
        return Ok(a);
    }
    let mut addrs = s.to_socket_addrs().map_err(|e| {
        format!("`{s}` is not PORT or HOST:PORT (for example 8765 or 0.0.0.0:8765): {e}")
    })?;
    addrs
        .next()
        .ok_or_else(|| format!("`{s}` resolves to no address"))
}

/// Whether a viewer on another machine can reach an endpoint bound to `addr` (anything but a
/// loopback address).
pub fn reaches_beyond_machine(addr: &SocketAddr) -> bool {
    !addr.ip().is_loopback()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_port_alone_stays_on_the_machine() {
        let a = parse_endpoint("8765").unwrap();
        assert_eq!(a, "127.0.0.1:8765".parse().unwrap());
        assert!(!reaches_beyond_machine(&a));
    }

    #[test]
    fn an_address_is_taken_as_given() {
        let a = parse_endpoint("0.0.0.0:9000").unwrap();
        assert_eq!(a.port(), 9000);
        assert!(reaches_beyond_machine(&a));
        assert!(reaches_beyond_machine(
            &parse_endpoint("[::]:9000").unwrap()
        ));
        assert!(!reaches_beyond_machine(
            &parse_endpoint("[::1]:9000").unwrap()
        ));
        assert!(!reaches_beyond_machine(
            &parse_endpoint("localhost:9000").unwrap()
        ));
    }

    #[test]
    fn nonsense_is_refused_with_the_forms_it_takes() {
        for bad in ["", "eight", "1.2.3.4", "host:99999", "70000"] {
            let e = parse_endpoint(bad).unwrap_err();
            assert!(e.contains("PORT") || e.contains("resolves"), "{bad}: {e}");
        }
    }
}
