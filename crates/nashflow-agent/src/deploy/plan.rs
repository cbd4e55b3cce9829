//! The deployment plan, `plan.toml`: the resolved scenario's sha256 and its overrides, the
//! address and port each player's agent listens on, the collector's, and the clock. Players
//! are dealt to the hosts in turn (player k to host (k − 1) mod H); player k listens on
//! port P + k and the collector on P, P the port base, so that players sharing a host never
//! share a port. Every link is mutual TLS with the run's certificates, carried by the plan's
//! transport: TLS over TCP (`tls`, the default) or QUIC over UDP (`quic`).

use super::hosts::Host;
use super::{DeployError, read_bounded};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// The plan format this version writes and reads.
pub const PLAN_FORMAT: i64 = 1;

/// The default port base: zenoh's own port.
pub const DEFAULT_PORT_BASE: u16 = 7447;

/// The largest plan file read.
pub const MAX_PLAN_BYTES: u64 = 16 << 20;

/// The most `--set` overrides a plan may carry.
pub const MAX_OVERRIDES: usize = 1024;

/// What carries a plan's links: mutual TLS with the run's certificates either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transport {
    /// TLS over TCP (zenoh's `tls/` links).
    Tls,
    /// QUIC over UDP (zenoh's `quic/` links; TLS 1.3 inside QUIC): each direction of a
    /// link its own stream, where zenoh 1.10.2's TLS link shares one TLS connection
    /// between its reading and its writing task (eclipse-zenoh/zenoh#2557).
    Quic,
}

impl Transport {
    /// The names `--transport` and a plan's `transport` take.
    pub const NAMES: [&'static str; 2] = ["tls", "quic"];

    /// Its name, zenoh's protocol prefix.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Tls => "tls",
            Transport::Quic => "quic",
        }
    }

    /// The transport named `name`.
    pub fn parse(name: &str) -> Option<Transport> {
        [Transport::Tls, Transport::Quic]
            .into_iter()
            .find(|t| t.name() == name)
    }

    /// The IP protocol its ports are opened for.
    pub fn socket(self) -> &'static str {
        match self {
            Transport::Tls => "TCP",
            Transport::Quic => "UDP",
        }
    }
}

/// Where one process of the run listens.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Place {
    /// The machine.
    pub host: Host,
    /// The port (TCP or UDP, as the plan's transport says).
    pub port: u16,
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.host {
            Host::Ip(std::net::IpAddr::V6(ip)) => write!(f, "[{ip}]:{}", self.port),
            host => write!(f, "{host}:{}", self.port),
        }
    }
}

impl Place {
    /// `HOST`, `HOST:PORT` or `[IPv6]:PORT` (`default_port` where none is given).
    ///
    /// # Errors
    /// What is wrong with the host or the port.
    pub fn parse(text: &str, default_port: u16) -> Result<Place, String> {
        let port = |p: &str| match p.parse::<u16>() {
            Ok(p) if p > 0 => Ok(p),
            _ => Err(format!("port `{}`: expected 1 to 65535", p.escape_debug())),
        };
        if let Some(rest) = text.strip_prefix('[') {
            let (ip, tail) = rest.split_once(']').ok_or("`[` without `]`")?;
            let host = Host::parse(ip)?;
            return match tail.strip_prefix(':') {
                Some(p) => Ok(Place {
                    host,
                    port: port(p)?,
                }),
                None if tail.is_empty() => Ok(Place {
                    host,
                    port: default_port,
                }),
                None => Err(format!("`{}` after the address", tail.escape_debug())),
            };
        }
        match text.rsplit_once(':') {
            // one colon: HOST:PORT; more: a bare IPv6 address
            Some((host, p)) if !host.contains(':') => Ok(Place {
                host: Host::parse(host)?,
                port: port(p)?,
            }),
            _ => Ok(Place {
                host: Host::parse(text)?,
                port: default_port,
            }),
        }
    }
}

/// How the run keeps time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlanClock {
    /// Sample by sample, in rounds: reproducible, equal to `nashflow run`.
    Lockstep,
    /// Real time, `speed` logical seconds per real second.
    Wall {
        /// Logical seconds per real second.
        speed: f64,
    },
}

/// A deployment plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The scenario file it was made from, as given (for the reader: the hash is what counts).
    pub scenario: String,
    /// The sha256 of the resolved scenario, with its overrides (64 lowercase hex digits).
    pub scenario_sha256: String,
    /// The `--set` overrides it was made with.
    pub overrides: Vec<String>,
    /// The clock.
    pub clock: PlanClock,
    /// What carries the links.
    pub transport: Transport,
    /// Where the collector listens.
    pub collector: Place,
    /// Where each player's agent listens, player k + 1 at index k.
    pub players: Vec<Place>,
}

/// What `nashflow plan` deals.
pub struct Deal<'a> {
    /// The hosts, in the order players are dealt to them.
    pub hosts: &'a [Host],
    /// The scenario's player count.
    pub players: usize,
    /// `--collector` (default: the first host, on the port base).
    pub collector: Option<&'a str>,
    /// `--port-base`.
    pub port_base: u16,
}

impl Plan {
    /// The places of a deal: player k on host (k − 1) mod H at port base + k, the collector
    /// where `--collector` says or on the first host at the port base.
    ///
    /// # Errors
    /// A port base that leaves no room for every player, a `--collector` that is not an
    /// address or that takes a player's place.
    pub fn places(deal: &Deal<'_>) -> Result<(Place, Vec<Place>), String> {
        let last = usize::from(deal.port_base) + deal.players;
        if deal.port_base == 0 || last > usize::from(u16::MAX) {
            return Err(format!(
                "--port-base {}: player k listens on the port base + k, so it must be 1 to {} for {} players",
                deal.port_base,
                usize::from(u16::MAX).saturating_sub(deal.players),
                deal.players
            ));
        }
        let players: Vec<Place> = (0..deal.players)
            .map(|k| Place {
                host: deal.hosts[k % deal.hosts.len()].clone(),
                port: deal.port_base + 1 + k as u16,
            })
            .collect();
        let collector = match deal.collector {
            Some(text) => Place::parse(text, deal.port_base)
                .map_err(|why| format!("--collector {}: {why}", text.escape_debug()))?,
            None => Place {
                host: deal.hosts[0].clone(),
                port: deal.port_base,
            },
        };
        if let Some(k) = players.iter().position(|p| *p == collector) {
            return Err(format!(
                "--collector {collector}: that is where player {} listens",
                k + 1
            ));
        }
        Ok((collector, players))
    }

    /// Where player `player` (1-based) listens, if the plan has it.
    pub fn place(&self, player: usize) -> Option<&Place> {
        player.checked_sub(1).and_then(|k| self.players.get(k))
    }

    /// The run id of the plan's agents (their zenoh keys): `p` and the first 16 hex digits
    /// of the scenario's hash.
    pub fn run_id(&self) -> String {
        format!("p{}", &self.scenario_sha256[..16])
    }

    /// The endpoints of player `player` (1-based, in the plan): where it listens, and
    /// where those it connects to listen: the lower-numbered neighbours `connections` gives
    /// it ([`crate::net::connections`]), then the collector. Over QUIC a connecting socket
    /// is bound to the player's own address where both are IP addresses of one family (a
    /// QUIC client's UDP socket is otherwise bound to every interface).
    pub fn endpoints(
        &self,
        player: usize,
        connections: &[Vec<usize>],
    ) -> (Vec<String>, Vec<String>) {
        let own = &self.players[player - 1];
        let connect = connections[player - 1]
            .iter()
            .map(|&k| &self.players[k])
            .chain(std::iter::once(&self.collector))
            .map(|to| match (self.transport, &own.host, &to.host) {
                (Transport::Quic, Host::Ip(a), Host::Ip(b)) if a.is_ipv4() == b.is_ipv4() => {
                    let from = Place {
                        host: own.host.clone(),
                        port: 0,
                    };
                    format!("{}#bind={from}", self.locator(to))
                }
                _ => self.locator(to),
            })
            .collect();
        (vec![self.locator(own)], connect)
    }

    /// The endpoint of `place` on the plan's transport.
    pub fn locator(&self, place: &Place) -> String {
        place.host.locator(self.transport.name(), place.port)
    }

    /// The plan as `plan.toml`'s text.
    pub fn to_toml(&self) -> String {
        let (clock, speed) = match self.clock {
            PlanClock::Lockstep => ("lockstep", None),
            PlanClock::Wall { speed } => ("wall", Some(speed)),
        };
        let raw = Raw {
            format: PLAN_FORMAT,
            scenario: self.scenario.clone(),
            scenario_sha256: self.scenario_sha256.clone(),
            overrides: self.overrides.clone(),
            clock: clock.into(),
            speed,
            transport: Some(self.transport.name().into()),
            collector: RawPlace::of(&self.collector),
            players: (self.players.iter().enumerate())
                .map(|(k, p)| RawPlayer {
                    player: k as i64 + 1,
                    host: p.host.to_string(),
                    port: i64::from(p.port),
                })
                .collect(),
        };
        let body = toml::to_string(&raw).expect("a plan serialises");
        format!("{HEADER}{body}")
    }

    /// The plan in `path`, checked whole.
    ///
    /// # Errors
    /// A file that cannot be read, is not a plan, or has a bad entry (named): a format other
    /// than [`PLAN_FORMAT`], a malformed hash, a bad clock or speed, a bad address or port,
    /// players out of order, or two processes on one address and port.
    pub fn read(path: &Path) -> Result<Plan, DeployError> {
        let text = read_bounded(path, MAX_PLAN_BYTES, "the plan")?;
        let raw: Raw = toml::from_str(&text)
            .map_err(|e| DeployError::new(path, "the plan", format!("not a plan: {e}")))?;
        raw.check(path)
    }

    /// Refuses a scenario that is not the plan's: its resolved sha256 `sha256` differs.
    ///
    /// # Errors
    /// The two hashes, and how the plan was made.
    pub fn check_scenario(&self, path: &Path, sha256: &str) -> Result<(), DeployError> {
        if self.scenario_sha256 == sha256 {
            return Ok(());
        }
        Err(DeployError::new(
            path,
            "scenario_sha256",
            format!(
                "the plan is for a resolved scenario with sha256 {}, and this one's is {sha256}: \
                 give the plan's scenario ({}) with its overrides {:?}, or make the plan again",
                self.scenario_sha256, self.scenario, self.overrides
            ),
        ))
    }

    /// Refuses a plan that does not place exactly the scenario's `players`.
    ///
    /// # Errors
    /// The counts, and the first player missing.
    pub fn check_players(&self, path: &Path, players: usize) -> Result<(), DeployError> {
        match self.players.len().cmp(&players) {
            std::cmp::Ordering::Equal => Ok(()),
            std::cmp::Ordering::Less => Err(DeployError::new(
                path,
                "players",
                format!(
                    "the scenario has {players} players and the plan places {}: player {} is missing",
                    self.players.len(),
                    self.players.len() + 1
                ),
            )),
            std::cmp::Ordering::Greater => Err(DeployError::new(
                path,
                "players",
                format!(
                    "the plan places {} players and the scenario has {players}",
                    self.players.len()
                ),
            )),
        }
    }
}

/// The comment at the head of a written plan.
const HEADER: &str = "\
# A nashflow deployment plan, written by `nashflow plan`: where each player's agent and the
# collector listen. `nashflow certs` issues the run's certificates from it; `nashflow agent`
# and `nashflow collect` refuse it for a scenario whose resolved sha256 differs.
";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    format: i64,
    scenario: String,
    scenario_sha256: String,
    overrides: Vec<String>,
    clock: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    speed: Option<f64>,
    /// Absent in plans written before it existed: `tls`.
    #[serde(default)]
    transport: Option<String>,
    collector: RawPlace,
    players: Vec<RawPlayer>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlace {
    host: String,
    port: i64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlayer {
    player: i64,
    host: String,
    port: i64,
}

impl RawPlace {
    fn of(place: &Place) -> RawPlace {
        RawPlace {
            host: place.host.to_string(),
            port: i64::from(place.port),
        }
    }
}

/// A bad entry of a plan: the entry and what is wrong.
type Bad = (String, String);

/// An error of `entry`.
fn bad(entry: &str, why: impl Into<String>) -> Bad {
    (entry.to_owned(), why.into())
}

impl Raw {
    /// The plan, every entry checked (errors name the entry).
    fn check(self, path: &Path) -> Result<Plan, DeployError> {
        let checked = self
            .check_header()
            .and_then(|()| self.check_clock())
            .and_then(|clock| Ok((clock, self.check_transport()?)))
            .and_then(|head| Ok((head, self.check_places()?)));
        let ((clock, transport), (collector, players)) =
            checked.map_err(|(entry, why)| DeployError::new(path, entry, why))?;
        Ok(Plan {
            scenario: self.scenario,
            scenario_sha256: self.scenario_sha256,
            overrides: self.overrides,
            clock,
            transport,
            collector,
            players,
        })
    }

    /// The format, the hash and the overrides.
    fn check_header(&self) -> Result<(), Bad> {
        if self.format != PLAN_FORMAT {
            let why = format!(
                "{}: this nashflow reads plans of format {PLAN_FORMAT}",
                self.format
            );
            return Err(bad("format", why));
        }
        let hex = |s: &str| {
            s.len() == 64
                && s.bytes()
                    .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        };
        if !hex(&self.scenario_sha256) {
            return Err(bad("scenario_sha256", "expected 64 lowercase hex digits"));
        }
        if self.overrides.len() > MAX_OVERRIDES {
            let why = format!(
                "{} overrides; at most {MAX_OVERRIDES}",
                self.overrides.len()
            );
            return Err(bad("overrides", why));
        }
        Ok(())
    }

    /// The clock and its speed.
    fn check_clock(&self) -> Result<PlanClock, Bad> {
        match (self.clock.as_str(), self.speed) {
            ("lockstep", None) => Ok(PlanClock::Lockstep),
            ("lockstep", Some(_)) => Err(bad("speed", "only with clock = \"wall\"")),
            ("wall", Some(speed)) if speed.is_finite() && speed > 0.0 => {
                Ok(PlanClock::Wall { speed })
            }
            ("wall", Some(speed)) => Err(bad("speed", format!("{speed}: must be positive"))),
            ("wall", None) => Err(bad("speed", "missing: clock = \"wall\" needs it")),
            (other, _) => Err(bad(
                "clock",
                format!(
                    "`{}`: expected \"lockstep\" or \"wall\"",
                    other.escape_debug()
                ),
            )),
        }
    }

    /// The transport (`tls` where the plan names none).
    fn check_transport(&self) -> Result<Transport, Bad> {
        let Some(name) = &self.transport else {
            return Ok(Transport::Tls);
        };
        Transport::parse(name).ok_or_else(|| {
            let why = format!("`{}`: expected \"tls\" or \"quic\"", name.escape_debug());
            bad("transport", why)
        })
    }

    /// The collector's place and the players', in order, no two the same.
    fn check_places(&self) -> Result<(Place, Vec<Place>), Bad> {
        let collector = place(&self.collector.host, self.collector.port)
            .map_err(|why| bad("collector", why))?;
        let mut taken: HashMap<Place, String> =
            HashMap::from([(collector.clone(), "the collector's".to_owned())]);
        let mut players = Vec::with_capacity(self.players.len());
        for (k, p) in self.players.iter().enumerate() {
            let entry = format!("players[{k}]");
            if p.player != k as i64 + 1 {
                let why = format!(
                    "player = {}: expected {} (players are listed 1, 2, … in order)",
                    p.player,
                    k + 1
                );
                return Err(bad(&entry, why));
            }
            let at = place(&p.host, p.port).map_err(|why| bad(&entry, why))?;
            if let Some(owner) = taken.insert(at.clone(), format!("player {}'s", k + 1)) {
                let why = format!("{at} is also {owner}: two processes cannot listen on one port");
                return Err(bad(&entry, why));
            }
            players.push(at);
        }
        if players.is_empty() {
            return Err(bad("players", "the plan places no player"));
        }
        Ok((collector, players))
    }
}

/// A place from a plan's `host` and `port`.
fn place(host: &str, port: i64) -> Result<Place, String> {
    let host = Host::parse(host)?;
    let port = u16::try_from(port)
        .ok()
        .filter(|&p| p > 0)
        .ok_or_else(|| format!("port = {port}: expected 1 to 65535"))?;
    Ok(Place { host, port })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hosts(list: &[&str]) -> Vec<Host> {
        list.iter().map(|h| Host::parse(h).unwrap()).collect()
    }

    fn plan(players: usize) -> Plan {
        let hosts = hosts(&["10.77.0.1", "10.77.0.2", "fd00::3"]);
        let deal = Deal {
            hosts: &hosts,
            players,
            collector: None,
            port_base: DEFAULT_PORT_BASE,
        };
        let (collector, players) = Plan::places(&deal).unwrap();
        Plan {
            scenario: "ex2.toml".into(),
            scenario_sha256: "ab".repeat(32),
            overrides: vec!["simulation.t_end=20".into()],
            clock: PlanClock::Wall { speed: 2.0 },
            transport: Transport::Quic,
            collector,
            players,
        }
    }

    #[test]
    fn players_are_dealt_in_turn_and_the_plan_reads_back_as_written() {
        let p = plan(6);
        assert_eq!(p.players[3].host, Host::parse("10.77.0.1").unwrap());
        assert_eq!(p.players[2].to_string(), "[fd00::3]:7450");
        assert_eq!(p.collector.to_string(), "10.77.0.1:7447");
        assert_eq!(p.place(6).unwrap().port, 7453);
        assert!(p.place(0).is_none() && p.place(7).is_none());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.toml");
        std::fs::write(&path, p.to_toml()).unwrap();
        assert_eq!(Plan::read(&path).unwrap(), p);
        // a plan written before `transport` was is over TLS
        let older = p.to_toml().replace("transport = \"quic\"\n", "");
        std::fs::write(&path, &older).unwrap();
        assert_eq!(Plan::read(&path).unwrap().transport, Transport::Tls);
    }

    #[test]
    fn endpoints_are_on_the_plans_transport_and_quic_binds_its_clients() {
        let mut p = plan(6);
        let connections = vec![vec![], vec![0], vec![], vec![0, 2], vec![], vec![]];
        let (listen, connect) = p.endpoints(4, &connections);
        assert_eq!(listen, ["quic/10.77.0.1:7451"]);
        let bind = "#bind=10.77.0.1:0";
        assert_eq!(
            connect,
            [
                format!("quic/10.77.0.1:7448{bind}"),
                // an IPv6 peer of an IPv4 host: the system picks the source
                "quic/[fd00::3]:7450".to_owned(),
                format!("quic/10.77.0.1:7447{bind}"),
            ]
        );
        assert_eq!(p.endpoints(3, &connections).1, ["quic/10.77.0.1:7447"]);
        p.transport = Transport::Tls;
        let (listen, connect) = p.endpoints(4, &connections);
        assert_eq!(listen, ["tls/10.77.0.1:7451"]);
        assert_eq!(connect[2], "tls/10.77.0.1:7447");
    }

    #[test]
    fn a_deal_refuses_a_port_base_without_room_and_a_collector_on_a_player() {
        let h = hosts(&["10.77.0.1"]);
        let deal = |players, collector, port_base| Deal {
            hosts: &h,
            players,
            collector,
            port_base,
        };
        let e = Plan::places(&deal(6, None, 65_530)).unwrap_err();
        assert!(
            e.contains("--port-base 65530") && e.contains("1 to 65529"),
            "{e}"
        );
        assert!(Plan::places(&deal(6, None, 65_529)).is_ok());
        let e = Plan::places(&deal(6, Some("10.77.0.1:7449"), 7447)).unwrap_err();
        assert!(e.contains("player 2"), "{e}");
        let (c, _) = Plan::places(&deal(6, Some("[fd00::9]:9000"), 7447)).unwrap();
        assert_eq!(c.to_string(), "[fd00::9]:9000");
        assert!(Plan::places(&deal(6, Some("10.77.0.1:0"), 7447)).is_err());
        assert_eq!(Place::parse("fd00::9", 5).unwrap().port, 5);
    }

    /// Each bad entry of a hand-edited plan is named.
    #[test]
    fn a_bad_plan_names_its_entry() {
        let good = plan(3).to_toml();
        let cases = [
            ("format = 1", "format = 2", "format: 2"),
            (
                "host = \"10.77.0.2\"\nport = 7449",
                "host = \"10.77.0.1\"\nport = 7448",
                "players[1]: 10.77.0.1:7448 is also player 1's",
            ),
            (
                "port = 7447",
                "port = 7448",
                "players[0]: 10.77.0.1:7448 is also the collector's",
            ),
            (
                "player = 2",
                "player = 3",
                "players[1]: player = 3: expected 2",
            ),
            ("speed = 2.0", "speed = -1.0", "speed: -1: must be positive"),
            (
                "clock = \"wall\"",
                "clock = \"sundial\"",
                "clock: `sundial`",
            ),
            (
                "host = \"10.77.0.2\"",
                "host = \"10.77.0.2:1\"",
                "players[1]: `10.77.0.2:1`",
            ),
            ("port = 7450", "port = 70000", "players[2]: port = 70000"),
            ("format = 1", "format = 1\nextra = 3", "not a plan"),
            (
                "transport = \"quic\"",
                "transport = \"udp\"",
                "transport: `udp`: expected \"tls\" or \"quic\"",
            ),
        ];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.toml");
        for (from, to, expected) in cases {
            assert!(good.contains(from), "{from}");
            std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
            let e = Plan::read(&path).unwrap_err().to_string();
            assert!(
                e.contains("plan.toml: ") && e.contains(expected),
                "{to}: {e}"
            );
        }
        let sha = good.replace(&"ab".repeat(32), "AB");
        std::fs::write(&path, sha).unwrap();
        assert!(
            Plan::read(&path)
                .unwrap_err()
                .to_string()
                .contains("scenario_sha256: expected 64")
        );
    }

    #[test]
    fn a_plan_refuses_another_scenario_and_a_missing_player() {
        let p = plan(5);
        let path = Path::new("plan.toml");
        assert!(p.check_scenario(path, &"ab".repeat(32)).is_ok());
        let e = p
            .check_scenario(path, &"cd".repeat(32))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("plan.toml: scenario_sha256: the plan is for") && e.contains("ex2.toml"),
            "{e}"
        );
        let e = p.check_players(path, 6).unwrap_err().to_string();
        assert_eq!(
            e,
            "plan.toml: players: the scenario has 6 players and the plan places 5: player 6 is missing"
        );
        assert!(p.check_players(path, 4).is_err() && p.check_players(path, 5).is_ok());
    }
}
