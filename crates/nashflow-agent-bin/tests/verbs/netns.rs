//! Hosts for tests that cross a network, on one machine: Linux network namespaces, one per
//! host, each with an `eth0` on one bridge (in a namespace of its own, the switch), host k
//! at 10.77.0.k/24, a private subnet that exists only inside these namespaces (each set of
//! hosts has its own switch, so tests running at once never meet). Every process a test
//! starts on a host is held by [`Hosts`], which kills it and removes every namespace when
//! dropped, also when the test fails. Namespaces left by a test that was killed (its
//! process gone) are removed by the next one. Making namespaces needs root: where they
//! cannot be made, [`Hosts::new`] says why and the test skips.

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The prefix of every namespace these tests make: `nft-<pid>-<set>-…`.
const PREFIX: &str = "nft-";

/// A set of hosts and the processes started on them.
pub struct Hosts {
    /// The namespace of each host, host k + 1 at index k.
    names: Vec<String>,
    /// The switch's namespace.
    switch: String,
    /// What was started on the hosts.
    children: Vec<Child>,
}

/// `ip ARGS`, true when it succeeded; its stderr kept for the reason.
fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    match o.status.success() {
        true => Ok(()),
        false => Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        )),
    }
}

/// Removes the namespaces of sets whose test process is gone.
fn sweep_stale() {
    let Ok(o) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let pid = name
            .strip_prefix(PREFIX)
            .and_then(|rest| rest.split('-').next())
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid
            && !std::path::Path::new(&format!("/proc/{pid}")).exists()
        {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

impl Hosts {
    /// `n` hosts on one switch, or why they cannot be made (not root, no `ip`).
    pub fn new(n: usize) -> Result<Hosts, String> {
        static SETS: AtomicUsize = AtomicUsize::new(0);
        sweep_stale();
        let set = format!(
            "{PREFIX}{}-{}",
            std::process::id(),
            SETS.fetch_add(1, Ordering::Relaxed)
        );
        let mut hosts = Hosts {
            names: Vec::new(),
            switch: format!("{set}-sw"),
            children: Vec::new(),
        };
        ip(&["netns", "add", &hosts.switch])?;
        let sw = hosts.switch.clone();
        ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &sw, "link", "set", "br0", "up"])?;
        for k in 1..=n {
            let name = format!("{set}-h{k}");
            ip(&["netns", "add", &name])?;
            hosts.names.push(name.clone());
            let port = format!("p{k}");
            ip(&[
                "link", "add", "eth0", "netns", &name, "type", "veth", "peer", "name", &port,
                "netns", &sw,
            ])?;
            ip(&["-n", &sw, "link", "set", &port, "master", "br0"])?;
            ip(&["-n", &sw, "link", "set", &port, "up"])?;
            let address = format!("{}/24", Hosts::address(k));
            ip(&["-n", &name, "addr", "add", &address, "dev", "eth0"])?;
            ip(&["-n", &name, "link", "set", "eth0", "up"])?;
            ip(&["-n", &name, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    /// Host k's address (1-based).
    pub fn address(k: usize) -> String {
        format!("10.77.0.{k}")
    }

    /// `program` to be run on host k.
    pub fn command(&self, k: usize, program: &std::path::Path) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.names[k - 1]])
            .arg(program)
            .current_dir(super::repo())
            .stdin(Stdio::null());
        cmd
    }

    /// Starts `cmd` (from [`Hosts::command`]) and holds it; its index among those held.
    pub fn spawn(&mut self, mut cmd: Command) -> usize {
        self.children.push(cmd.spawn().expect("ip netns exec runs"));
        self.children.len() - 1
    }

    /// The process started `i`-th ([`Hosts::spawn`]).
    pub fn child(&mut self, i: usize) -> &mut Child {
        &mut self.children[i]
    }

    /// Takes host k's link to the switch down, or up again.
    pub fn link(&self, k: usize, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.names[k - 1], "link", "set", "eth0", state]).unwrap();
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for child in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
        for name in self.names.iter().chain(std::iter::once(&self.switch)) {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

/// The TCP sockets listening in process `pid`'s network namespace, as `ADDR:PORT`, from
/// `/proc/PID/net/tcp` and `tcp6`.
pub fn listening(pid: u32) -> Vec<String> {
    // st 0A is LISTEN
    sockets(pid, "tcp", |st| st == "0A")
}

/// The UDP sockets bound in the network namespace of process `pid` (from
/// `/proc/PID/net/udp` and `udp6`), as `ADDR:PORT`, sorted: where a QUIC process receives.
pub fn bound_udp(pid: u32) -> Vec<String> {
    sockets(pid, "udp", |_| true)
}

/// The sockets of `/proc/PID/net/{protocol}` and `{protocol}6` whose state `keep` takes.
fn sockets(pid: u32, protocol: &str, keep: impl Fn(&str) -> bool) -> Vec<String> {
    let mut out = Vec::new();
    for (file, v6) in [(protocol.to_owned(), false), (format!("{protocol}6"), true)] {
        let text = std::fs::read_to_string(format!("/proc/{pid}/net/{file}")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let fields: Vec<&str> = line.split_whitespace().collect();
            // sl local_address rem_address st …
            if fields.len() < 4 || !keep(fields[3]) {
                continue;
            }
            let Some((addr, port)) = fields[1].split_once(':') else {
                continue;
            };
            let port = u16::from_str_radix(port, 16).unwrap_or(0);
            out.push(match v6 {
                false => {
                    let raw = u32::from_str_radix(addr, 16).unwrap_or(0);
                    format!("{}:{port}", std::net::Ipv4Addr::from(raw.to_le_bytes()))
                }
                true => format!("[{addr}]:{port}"),
            });
        }
    }
    out.sort();
    out
}
