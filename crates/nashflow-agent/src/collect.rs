//! The collector of a run on separate machines (`nashflow collect`): a peer of the mesh,
//! listening where the plan says, to which every agent connects. It answers the agents'
//! clock probes ([`crate::offset`]); on the wall clock it announces the shared start once
//! every player is up (on its own clock, 1.5 s + 40 ms per player ahead, as `launch` gives);
//! and it takes each agent's trace when the agent is done, checks it against the scenario
//! (its player, the output grid, the length of its rows, its size) and answers with a
//! receipt. It stops when it holds every trace, or when the players it lacks have been
//! absent (their liveliness token gone, or never seen) for its patience; those it names.

use crate::agent::{Clock, now_ms};
use crate::error::AgentError;
use crate::net::{self, NetError, Tls, Unmet};
use crate::trace::Trace;
use nashflow::graph::Player;
use nashflow::scenario::Problem;
use nashflow::sim::DigitalPlayer;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Where the collector listens and who it is.
#[derive(Clone, Debug)]
pub struct CollectArgs {
    /// The run id.
    pub run: String,
    /// The endpoint it listens on (`tls/ADDR:PORT`).
    pub listen: Vec<String>,
    /// The run's secret.
    pub secret: PathBuf,
    /// Its credentials (`collector.pem`, `collector.key`).
    pub tls: Tls,
    /// How long a player may be absent before the collector gives up on it.
    pub patience: Duration,
    /// The run's clock (a wall clock's start is the collector's to give).
    pub clock: Clock,
}

/// What the collector gathered.
#[derive(Debug, Default)]
pub struct Collected {
    /// Every player's trace, by player (0-based), where it came.
    pub traces: Vec<Option<Trace>>,
    /// Why each player without a trace has none.
    pub missing: Vec<(usize, String)>,
    /// It was told to stop.
    pub interrupted: bool,
}

/// What arrives at the collector.
enum Event {
    /// Player k's (1-based) trace, as sent.
    Trace(usize, Vec<u8>),
    /// Player k's token came (false) or went (true).
    Live(usize, bool),
}

/// The player (1-based) a key `…/NAME/k` ends in.
fn player_of(key: &str) -> Option<usize> {
    key.rsplit('/').next()?.parse().ok()
}

/// A trace checked against the run: its player, each time the output grid's, each row the
/// player's own state's length, and no more than the grid.
fn check(problem: &Problem, k: usize, bytes: &[u8], lens: &[usize]) -> Result<Trace, String> {
    let config = problem.sim();
    let trace: Trace = ciborium::from_reader(bytes).map_err(|e| format!("not a trace: {e}"))?;
    if trace.player as usize != k {
        return Err(format!(
            "it is player {}'s, sent as player {k}'s",
            trace.player
        ));
    }
    if trace.times.len() > config.samples {
        return Err(format!(
            "{} output times, the grid has {}",
            trace.times.len(),
            config.samples
        ));
    }
    if let Some(j) = (0..trace.times.len()).find(|&j| trace.times[j] != config.sample_time(j)) {
        return Err(format!(
            "time {j} is {}, not the grid's {}",
            trace.times[j],
            config.sample_time(j)
        ));
    }
    if trace.rows.len() != trace.times.len() * lens[k - 1] {
        return Err(format!(
            "{} values for {} rows of {}",
            trace.rows.len(),
            trace.times.len(),
            lens[k - 1]
        ));
    }
    Ok(trace)
}

/// The longest trace a player of `len` own states may send: its rows and times on the whole
/// grid as CBOR floats (9 bytes), and a megabyte for its counters.
fn max_bytes(samples: usize, len: usize) -> usize {
    samples
        .saturating_mul(len + 1)
        .saturating_mul(9)
        .saturating_add(1 << 20)
}

/// The collector's session and what it declares, held while it collects: the subscribers to
/// the traces and to the players' liveliness (both into one channel of [`Event`]s), its clock
/// and its token (declared last: an agent that sees it knows its trace is heard).
struct Desk {
    session: zenoh::Session,
    _traces: zenoh::pubsub::Subscriber<()>,
    _live: zenoh::pubsub::Subscriber<()>,
    _clock: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Desk {
    fn open(args: &CollectArgs) -> Result<(Desk, mpsc::Receiver<Event>), AgentError> {
        let config = net::with_tls(net::config(&args.listen, &[], &args.secret)?, &args.tls)?;
        let session = net::open(config)?;
        let zerr = |e: zenoh::Error| AgentError::Net(NetError::Zenoh(e.to_string()));
        let (tx, events) = mpsc::channel();
        let traces_tx = tx.clone();
        let traces = session
            .declare_subscriber(net::trace_keys(&args.run))
            .callback(move |s| {
                if let Some(k) = player_of(s.key_expr().as_str()) {
                    let _ = traces_tx.send(Event::Trace(k, s.payload().to_bytes().into_owned()));
                }
            })
            .wait()
            .map_err(zerr)?;
        let live = session
            .liveliness()
            .declare_subscriber(net::ready_keys(&args.run))
            .history(true)
            .callback(move |s| {
                if let Some(k) = player_of(s.key_expr().as_str()) {
                    let gone = s.kind() == zenoh::sample::SampleKind::Delete;
                    let _ = tx.send(Event::Live(k, gone));
                }
            })
            .wait()
            .map_err(zerr)?;
        let clock_key = net::clock_key(&args.run, crate::deploy::certs::COLLECTOR_NAME);
        let clock = crate::offset::serve(&session, clock_key).map_err(zerr)?;
        let token = session
            .liveliness()
            .declare_token(net::collector_key(&args.run))
            .wait()
            .map_err(zerr)?;
        let desk = Desk {
            session,
            _traces: traces,
            _live: live,
            _clock: clock,
            _token: token,
        };
        Ok((desk, events))
    }

    /// Answers player k's trace with `receipt` (empty: taken).
    fn answer(&self, run: &str, k: usize, receipt: String) {
        let _ = self
            .session
            .put(net::receipt_key(run, k), receipt)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait();
    }
}

/// Each player's own state's length in `problem`.
fn own_lengths(problem: &Problem) -> Vec<usize> {
    let (cl, config) = (problem.closed_loop(), problem.sim());
    let controller = config.sampling.controller.expect("agents run a controller");
    Player::all(cl.layout().players())
        .map(|i| {
            DigitalPlayer::new(cl, i, controller, &config.solver, problem.initial())
                .state()
                .len()
        })
        .collect()
}

/// Runs the collector of `problem`'s run as `args` say, until it holds every trace or gives
/// up on the players it lacks, or `stop` is set.
///
/// # Errors
/// A session that cannot open.
pub fn collect(
    problem: &Problem,
    args: &CollectArgs,
    stop: &AtomicBool,
) -> Result<Collected, AgentError> {
    let lens = own_lengths(problem);
    let players = lens.len();
    let (desk, events) = Desk::open(args)?;
    let mut gathering = Gathering::new(players, args.patience);
    let mut _start = None;
    if let Clock::Wall { .. } = args.clock {
        match announce_start(&desk.session, args, players, stop) {
            Ok(queryable) => _start = Some(queryable),
            Err(Unmet::Stopped) => return Ok(gathering.interrupted()),
            Err(Unmet::Missing(keys)) => return Ok(gathering.never_up(&keys)),
        }
    }
    while !gathering.done() {
        if stop.load(Ordering::Relaxed) {
            return Ok(gathering.interrupted());
        }
        match events.recv_timeout(Duration::from_millis(100)) {
            Ok(Event::Live(k, gone)) => gathering.live(k, gone),
            Ok(Event::Trace(k, bytes)) if (1..=players).contains(&k) => {
                let receipt = match bytes.len() > max_bytes(problem.sim().samples, lens[k - 1]) {
                    true => Err(format!(
                        "{} bytes, more than a trace of this run holds",
                        bytes.len()
                    )),
                    false => check(problem, k, &bytes, &lens),
                };
                desk.answer(&args.run, k, gathering.take(k, receipt));
            }
            Ok(Event::Trace(..)) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    // the last receipts on their way before the session closes
    std::thread::sleep(Duration::from_millis(200));
    let _ = desk.session.close().wait();
    let secs = args.patience.as_secs();
    let absent = format!(
        "it was absent (its liveliness token gone, or never seen) for {secs} s without handing in its trace"
    );
    Ok(gathering.finish((&absent, "it was still running")))
}

/// Waits until every player is up, then answers start queries with the start it sets.
fn announce_start(
    session: &zenoh::Session,
    args: &CollectArgs,
    players: usize,
    stop: &AtomicBool,
) -> Result<zenoh::query::Queryable<()>, Unmet> {
    let keys = (1..=players)
        .map(|k| net::ready_key(&args.run, k))
        .collect();
    net::wait_for_tokens(
        session,
        (&net::ready_keys(&args.run), keys),
        args.patience,
        stop,
    )?;
    let start_ms = now_ms() + 1500 + 40 * players as u64;
    let queryable = session
        .declare_queryable(net::start_key(&args.run))
        .callback(move |q| {
            let _ = q
                .reply(q.key_expr().clone(), start_ms.to_le_bytes().to_vec())
                .wait();
        })
        .wait()
        .map_err(|e| Unmet::Missing(vec![e.to_string()]))?;
    Ok(queryable)
}

/// Who has delivered, who is up, and since when the others have been absent.
struct Gathering {
    collected: Collected,
    /// Per player: a trace taken, or refused (with why).
    settled: Vec<Option<Result<(), String>>>,
    /// Per player: up, or absent since (the collector's start when never seen).
    absent_since: Vec<Option<Instant>>,
    patience: Duration,
}

impl Gathering {
    fn new(players: usize, patience: Duration) -> Gathering {
        Gathering {
            collected: Collected {
                traces: vec![None; players],
                ..Collected::default()
            },
            settled: vec![None; players],
            absent_since: vec![Some(Instant::now()); players],
            patience,
        }
    }

    /// Every player settled, or absent for the patience.
    fn done(&self) -> bool {
        (0..self.settled.len()).all(|k| {
            self.settled[k].is_some()
                || self.absent_since[k].is_some_and(|t| t.elapsed() >= self.patience)
        })
    }

    /// Player k's (1-based) token came or went.
    fn live(&mut self, k: usize, gone: bool) {
        if let Some(slot) = self.absent_since.get_mut(k.wrapping_sub(1)) {
            *slot = match gone {
                true => Some(slot.unwrap_or_else(Instant::now)),
                false => None,
            };
        }
    }

    /// Player k's (1-based) trace, checked: the receipt (empty: taken). A second delivery of
    /// one already taken is taken again (its receipt was lost).
    fn take(&mut self, k: usize, checked: Result<Trace, String>) -> String {
        match checked {
            Ok(trace) => {
                self.collected.traces[k - 1] = Some(trace);
                self.settled[k - 1] = Some(Ok(()));
                String::new()
            }
            Err(why) => {
                if self.settled[k - 1] != Some(Ok(())) {
                    self.settled[k - 1] = Some(Err(why.clone()));
                }
                why
            }
        }
    }

    /// What it holds, and why each other player has no trace: `absent` for those absent at
    /// the end, `running` for those up.
    fn finish(mut self, (absent, running): (&str, &str)) -> Collected {
        for (k, settled) in self.settled.iter().enumerate() {
            let why = match settled {
                Some(Ok(())) => continue,
                Some(Err(why)) => format!("its trace was refused: {why}"),
                None if self.absent_since[k].is_some() => absent.to_owned(),
                None => running.to_owned(),
            };
            self.collected.missing.push((k + 1, why));
        }
        self.collected
    }

    fn interrupted(self) -> Collected {
        let why = "the collector was interrupted before it came";
        let mut c = self.finish((why, why));
        c.interrupted = true;
        c
    }

    /// The players whose tokens `missing` never came before the start.
    fn never_up(mut self, missing: &[String]) -> Collected {
        let missing: Vec<usize> = missing.iter().filter_map(|k| player_of(k)).collect();
        for k in 1..=self.settled.len() {
            if !missing.contains(&k) {
                self.live(k, false);
            }
        }
        let secs = self.patience.as_secs();
        let absent = format!("it did not come up within {secs} s, so the wall clock never started");
        self.finish((
            &absent,
            "it was up, waiting for a start that needs every player",
        ))
    }
}
