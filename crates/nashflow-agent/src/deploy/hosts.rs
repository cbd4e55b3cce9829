//! Host addresses: an IP address or a DNS name, as a plan and its certificates name a
//! machine, and the hosts file `nashflow plan --hosts` reads (one address a line).

use super::{DeployError, read_bounded};
use std::fmt;
use std::net::IpAddr;
use std::path::Path;

/// The largest hosts file read.
pub const MAX_HOSTS_BYTES: u64 = 1 << 20;

/// The most hosts a hosts file may list.
pub const MAX_HOSTS: usize = 4096;

/// A machine's address: an IP address, or a DNS name (letters, digits and `-` in labels of
/// at most 63 bytes, joined by `.`, at most 253 bytes).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Host {
    /// An IPv4 or IPv6 address.
    Ip(IpAddr),
    /// A DNS name.
    Name(String),
}

impl Host {
    /// The host `text` names.
    ///
    /// # Errors
    /// What is wrong with `text`, when it is neither an IP address nor a DNS name, or an
    /// address of no one machine (unspecified, broadcast, multicast). An IPv4 address
    /// mapped into IPv6 (`::ffff:127.0.0.1`) is read as the IPv4 address, and `localhost` as
    /// the address it resolves to, so that one socket has one spelling.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow_agent::deploy::hosts::Host;
    ///
    /// assert!(matches!(Host::parse("10.77.0.1"), Ok(Host::Ip(_))));
    /// assert_eq!(Host::parse("gen-3.grid.example").unwrap().to_string(), "gen-3.grid.example");
    /// assert!(Host::parse("not a host").is_err());
    /// ```
    pub fn parse(text: &str) -> Result<Host, String> {
        if let Ok(ip) = text.parse::<IpAddr>() {
            return Host::machine(ip.to_canonical(), text);
        }
        if text.eq_ignore_ascii_case("localhost") {
            // the address it resolves to (from /etc/hosts), so that `localhost` and
            // 127.0.0.1 are seen as one socket beside the same port
            use std::net::ToSocketAddrs;
            let first = ("localhost", 1)
                .to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next());
            if let Some(at) = first {
                return Ok(Host::Ip(at.ip().to_canonical()));
            }
        }
        let label_ok = |l: &str| {
            (1..=63).contains(&l.len())
                && l.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        };
        let all_digits = text.bytes().all(|b| b.is_ascii_digit() || b == b'.');
        if text.len() <= 253 && !all_digits && text.split('.').all(label_ok) {
            Ok(Host::Name(text.to_ascii_lowercase()))
        } else {
            Err(format!(
                "`{}` is neither an IP address nor a DNS name",
                text.escape_debug()
            ))
        }
    }

    /// `ip` (spelt `text`) as a machine's address: not the unspecified address (0.0.0.0,
    /// `::`), a broadcast or a multicast one, which name no one machine.
    fn machine(ip: IpAddr, text: &str) -> Result<Host, String> {
        let broadcast = matches!(ip, IpAddr::V4(v4) if v4.is_broadcast());
        let what = match () {
            _ if ip.is_unspecified() => "the unspecified address",
            _ if broadcast => "the broadcast address",
            _ if ip.is_multicast() => "a multicast address",
            _ => return Ok(Host::Ip(ip)),
        };
        Err(format!(
            "`{}` is {what}, not one machine's: give the host's own address",
            text.escape_debug()
        ))
    }

    /// True for a loopback address (127.0.0.0/8, ::1) or `localhost`.
    pub fn is_loopback(&self) -> bool {
        match self {
            Host::Ip(ip) => ip.is_loopback(),
            Host::Name(name) => name == "localhost",
        }
    }

    /// The host and `port` as a zenoh locator of `protocol` (`tls/10.0.0.1:7448`,
    /// `tls/[fd00::1]:7448`).
    pub fn locator(&self, protocol: &str, port: u16) -> String {
        match self {
            Host::Ip(IpAddr::V6(ip)) => format!("{protocol}/[{ip}]:{port}"),
            other => format!("{protocol}/{other}:{port}"),
        }
    }
}

impl fmt::Display for Host {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Host::Ip(ip) => ip.fmt(f),
            Host::Name(name) => f.write_str(name),
        }
    }
}

/// The hosts listed in `path`: one address a line; blank lines and `#` comments skipped.
///
/// # Errors
/// A file that cannot be read or is too large, a line that is not an address (named by its
/// number), more than [`MAX_HOSTS`] hosts, or none.
pub fn read_hosts(path: &Path) -> Result<Vec<Host>, DeployError> {
    let text = read_bounded(path, MAX_HOSTS_BYTES, "the hosts file")?;
    let mut hosts = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        if hosts.len() == MAX_HOSTS {
            return Err(DeployError::new(
                path,
                format!("line {}", k + 1),
                format!("more than {MAX_HOSTS} hosts"),
            ));
        }
        let host = Host::parse(line)
            .map_err(|why| DeployError::new(path, format!("line {}", k + 1), why))?;
        hosts.push(host);
    }
    if hosts.is_empty() {
        return Err(DeployError::new(path, "the hosts file", "lists no host"));
    }
    Ok(hosts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first address `name` resolves to (the system's resolver: an oracle apart).
    fn resolved(name: &str) -> IpAddr {
        use std::net::ToSocketAddrs;
        let first = (name, 1).to_socket_addrs().unwrap().next().unwrap();
        first.ip().to_canonical()
    }

    #[test]
    fn addresses_and_names_are_told_apart_and_bad_ones_refused() {
        assert_eq!(
            Host::parse("fd00::7").unwrap().locator("tls", 7448),
            "tls/[fd00::7]:7448"
        );
        assert_eq!(
            Host::parse("10.77.0.2").unwrap().locator("tls", 1),
            "tls/10.77.0.2:1"
        );
        assert_eq!(Host::parse("Gen-1").unwrap(), Host::Name("gen-1".into()));
        assert!(Host::parse("localhost").unwrap().is_loopback());
        assert!(Host::parse("::1").unwrap().is_loopback());
        assert!(!Host::parse("10.77.0.2").unwrap().is_loopback());
        // one socket, one spelling (issue 49, class 10): a mapped IPv4 address is the IPv4
        // one, localhost the address it resolves to
        let v4 = Host::parse("127.0.0.1").unwrap();
        assert_eq!(Host::parse("::ffff:127.0.0.1").unwrap(), v4);
        assert_eq!(
            Host::parse("localhost").unwrap(),
            Host::Ip(resolved("localhost"))
        );
        // no one machine's address
        for (none, what) in [
            ("0.0.0.0", "unspecified"),
            ("::", "unspecified"),
            ("255.255.255.255", "broadcast"),
            ("224.0.0.1", "multicast"),
            ("ff02::1", "multicast"),
        ] {
            let refused = Host::parse(none).unwrap_err();
            assert!(refused.contains(what), "{none}: {refused}");
        }
        for bad in [
            "",
            "a b",
            "-gen",
            "gen-",
            "a..b",
            "10.0.0.300",
            "x:7447",
            "tls/a",
        ] {
            assert!(Host::parse(bad).is_err(), "{bad}");
        }
        assert!(Host::parse(&"a".repeat(64)).is_err());
    }

    #[test]
    fn a_hosts_file_skips_comments_and_names_its_bad_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hosts.txt");
        std::fs::write(&path, "# the rig\n10.77.0.1\n\n gen-2 # second\n").unwrap();
        let hosts = read_hosts(&path).unwrap();
        assert_eq!(hosts.len(), 2);
        assert_eq!(hosts[1], Host::Name("gen-2".into()));
        std::fs::write(&path, "10.77.0.1\n10.77.0.2:7447\n").unwrap();
        let e = read_hosts(&path).unwrap_err().to_string();
        assert!(e.contains("hosts.txt: line 2: `10.77.0.2:7447`"), "{e}");
        std::fs::write(&path, "# nothing\n").unwrap();
        let e = read_hosts(&path).unwrap_err().to_string();
        assert!(e.contains("lists no host"), "{e}");
        std::fs::write(&path, "10.0.0.1\n".repeat(MAX_HOSTS + 1)).unwrap();
        let e = read_hosts(&path).unwrap_err().to_string();
        assert!(
            e.contains(&format!("line {}: more than", MAX_HOSTS + 1)),
            "{e}"
        );
    }
}
