//! TCP ports on 127.0.0.1 for the processes of a run, held until each process is about to
//! listen on its own.
//!
//! A port found free and released before its process binds it can be taken in between: by
//! another process's bind, or, far more often when many runs share a machine, as the local
//! end of some outgoing connection, which the kernel draws from its ephemeral range. So the
//! ports are drawn at random *below* that range (`/proc/sys/net/ipv4/ip_local_port_range`;
//! where it cannot be read, 32768–60999, Linux's default), where no outgoing connection
//! lands, and each is kept bound here until [`Ports::release`] is called for it right before
//! its process starts. What remains is another process binding that very port between
//! release and the process's own bind (its start-up: milliseconds, longer on a loaded
//! machine); [`Ports::taken`] tells that case from a process's own failure, so that the
//! launch can start again on fresh ports.

use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
use std::cell::Cell;
use std::net::TcpListener;

/// The lowest port drawn: above the ports of well-known local services.
const LOWEST: u16 = 16384;

/// Held ports, one per process of a run.
pub struct Ports {
    ports: Vec<u16>,
    held: Vec<Cell<Option<TcpListener>>>,
}

impl std::fmt::Debug for Ports {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ports").field("ports", &self.ports).finish()
    }
}

impl Ports {
    /// `n` distinct ports, each free now and held until released.
    ///
    /// # Errors
    /// The OS error of the last bind tried when `n` free ports are not found in `64·n + 64`
    /// draws, or of reading a bound port's address.
    pub fn reserve(n: usize) -> std::io::Result<Ports> {
        let (lo, hi) = draw_range();
        let seed = u64::from(std::process::id())
            ^ std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ports = Vec::with_capacity(n);
        let mut held = Vec::with_capacity(n);
        let mut last = None;
        for _ in 0..64 * n + 64 {
            if ports.len() == n {
                break;
            }
            let port = rng.random_range(lo..hi);
            if ports.contains(&port) {
                continue;
            }
            match TcpListener::bind(("127.0.0.1", port)) {
                Ok(l) => {
                    ports.push(l.local_addr()?.port());
                    held.push(Cell::new(Some(l)));
                }
                Err(e) => last = Some(e),
            }
        }
        if ports.len() < n {
            return Err(last.unwrap_or_else(|| {
                std::io::Error::other(format!("no {n} free ports between {lo} and {hi}"))
            }));
        }
        Ok(Ports { ports, held })
    }

    /// The port of process `k`.
    pub fn port(&self, k: usize) -> u16 {
        self.ports[k]
    }

    /// The zenoh endpoint of process `k`, `tcp/127.0.0.1:<port>`.
    pub fn endpoint(&self, k: usize) -> String {
        format!("tcp/127.0.0.1:{}", self.ports[k])
    }

    /// Lets process `k`'s port go, for the process about to bind it (again, after a restart,
    /// it is already released).
    pub fn release(&self, k: usize) {
        drop(self.held[k].take());
    }

    /// Whether process `k`'s port, released, is now bound by another process: asked when
    /// process `k` has exited, which then no longer holds it itself. False while it is held
    /// here.
    pub fn taken(&self, k: usize) -> bool {
        let held = self.held[k].take();
        let released = held.is_none();
        self.held[k].set(held);
        released
            && TcpListener::bind(("127.0.0.1", self.ports[k]))
                .is_err_and(|e| e.kind() == std::io::ErrorKind::AddrInUse)
    }
}

/// `[lo, hi)`: below the kernel's ephemeral range, or, when too little lies below it, the
/// whole unprivileged range (binds then check what is free).
fn draw_range() -> (u16, u16) {
    let ephemeral_low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u16>().ok())
        .unwrap_or(32768);
    if ephemeral_low >= LOWEST + 4096 {
        (LOWEST, ephemeral_low)
    } else {
        (1024, u16::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_ports_are_distinct_bound_and_free_once_released() {
        let ports = Ports::reserve(8).unwrap();
        let (lo, hi) = draw_range();
        for k in 0..8 {
            let p = ports.port(k);
            assert!((lo..hi).contains(&p), "{p} outside [{lo}, {hi})");
            assert!(ports.ports[..k].iter().all(|&q| q != p));
            assert!(TcpListener::bind(("127.0.0.1", p)).is_err(), "{p} not held");
        }
        assert!(!ports.taken(3), "held here is not taken");
        ports.release(3);
        assert!(!ports.taken(3), "released and free");
        let thief = TcpListener::bind(("127.0.0.1", ports.port(3))).unwrap();
        assert!(ports.taken(3));
        drop(thief);
        assert!(!ports.taken(3));
        assert_eq!(
            ports.endpoint(3),
            format!("tcp/127.0.0.1:{}", ports.port(3))
        );
    }
}
