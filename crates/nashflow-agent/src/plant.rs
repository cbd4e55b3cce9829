//! A plant in another process (`nashflow agent --plant external`): what an agent and the
//! process that owns its plant exchange over zenoh, the agent's side of it
//! ([`ExternalPlant`]), and a plant process of nashflow's own ([`serve`], `nashflow plant`),
//! which simulates the player's plant from the scenario and is the template for a real one.
//!
//! Keys, for run `R` and player i (1-based):
//! - `nashflow/R/plant/i/u`: the agent's actuations ([`Actuation`]);
//! - `nashflow/R/plant/i/y`: the plant's measurements ([`Measured`]);
//! - `nashflow/R/plant/i/agent`: a liveliness token the agent declares once it subscribes to
//!   the measurements.
//!
//! Both are CBOR maps (RFC 8949), like the players' messages (module [`crate::wire`]):
//!
//! | key | CBOR type | in | meaning |
//! |---|---|---|---|
//! | `"v"` | unsigned | both | [`FORMAT_VERSION`] |
//! | `"run"` | text | both | the run's id |
//! | `"seq"` | unsigned | both | the sample s the message belongs to |
//! | `"t"` | float | both | t_s, the sample's time (seconds) |
//! | `"until"` | float | u | the next sample's time: u is held over [t, until) |
//! | `"u"` | array of m floats | u | u_i |
//! | `"end"` | bool | u | the run ends at t: nothing is held, the plant may exit |
//! | `"y"` | array of floats | y | the measurement at t: x_i (m values) under the output law (o.al), x_i, …, x_i^(n−1) (n·m) under the state law (s.al) |
//!
//! **The exchange** (lockstep): the plant subscribes to `u`, waits for the agent's token and
//! publishes its measurement at t = 0 as `seq` 0. Then for s = 0, 1, …: the agent reads
//! measurement s, samples, and publishes actuation s; the plant flows from t_s to `until`
//! under u and publishes measurement s + 1 at `until`. The last actuation has `end` set.
//! Either side drops (and counts) what does not check: another version or run, the wrong
//! length, a value that is not finite, a sequence number other than the one awaited.
//!
//! The measurement is all the agent's controller learns of the plant: it goes through
//! [`Measurement::new`], which refuses any other length, so under (o.al) no derivative of
//! x_i can reach the controller.

use crate::error::{AgentError, PATIENCE, next_or_stop};
use crate::net::{self, NetError};
use crate::wire::{Dropped, FORMAT_VERSION, decode};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::graph::Player;
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, Measurement, PlantSim};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;
use zenoh::Wait;

/// The agent's actuation of sample `seq`: u_i held from `t` to `until`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuation {
    /// The format version.
    #[serde(rename = "v")]
    pub version: u32,
    /// The run's id.
    pub run: String,
    /// The sample.
    pub seq: u64,
    /// Its time.
    pub t: f64,
    /// The next sample's time.
    pub until: f64,
    /// u_i (m values).
    pub u: Vec<f64>,
    /// The run ends at `t`.
    pub end: bool,
}

/// The plant's measurement at sample `seq`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measured {
    /// The format version.
    #[serde(rename = "v")]
    pub version: u32,
    /// The run's id.
    pub run: String,
    /// The sample.
    pub seq: u64,
    /// Its time.
    pub t: f64,
    /// The measured values.
    pub y: Vec<f64>,
}

impl Measured {
    /// `bytes` as the measurement of sample `seq` in `run` with `len` values, checked.
    ///
    /// # Errors
    /// Why it is dropped.
    pub fn accept(bytes: &[u8], run: &str, seq: u64, len: usize) -> Result<Self, Dropped> {
        accept(bytes, run, seq, len)
    }
}

impl Actuation {
    /// `bytes` as the actuation of sample `seq` in `run` with `len` inputs, checked.
    ///
    /// # Errors
    /// Why it is dropped.
    pub fn accept(bytes: &[u8], run: &str, seq: u64, len: usize) -> Result<Self, Dropped> {
        accept(bytes, run, seq, len)
    }
}

/// The key of player i's actuations.
pub fn actuation_key(run: &str, i: usize) -> String {
    format!("nashflow/{run}/plant/{i}/u")
}

/// The key of player i's measurements.
pub fn measurement_key(run: &str, i: usize) -> String {
    format!("nashflow/{run}/plant/{i}/y")
}

/// The liveliness token of player i's agent, once it listens to its plant.
pub fn agent_token(run: &str, i: usize) -> String {
    format!("nashflow/{run}/plant/{i}/agent")
}

/// The largest plant message, in bytes: a header and at most this many floats.
const MAX_PLANT_BYTES: usize = 1 << 20;

fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let mut bytes = Vec::new();
    // writing into a Vec cannot fail, and every field is a plain CBOR value
    ciborium::into_writer(message, &mut bytes).expect("a message encodes into memory");
    bytes
}

fn zerr(e: zenoh::Error) -> AgentError {
    AgentError::Net(NetError::Zenoh(e.to_string()))
}

/// What the checks read of a plant message: its header, its values and whether its times
/// are sound.
trait PlantMessage: serde::de::DeserializeOwned {
    fn header(&self) -> (u32, &str, u64);
    fn values(&self) -> &[f64];
    fn times_sound(&self) -> bool;
}

impl PlantMessage for Measured {
    fn header(&self) -> (u32, &str, u64) {
        (self.version, &self.run, self.seq)
    }
    fn values(&self) -> &[f64] {
        &self.y
    }
    fn times_sound(&self) -> bool {
        self.t.is_finite()
    }
}

impl PlantMessage for Actuation {
    fn header(&self) -> (u32, &str, u64) {
        (self.version, &self.run, self.seq)
    }
    fn values(&self) -> &[f64] {
        &self.u
    }
    fn times_sound(&self) -> bool {
        self.t.is_finite() && self.until.is_finite() && self.until >= self.t
    }
}

/// `bytes` decoded as a message of `run` for sample `seq` with `len` values, or why not.
fn accept<T: PlantMessage>(bytes: &[u8], run: &str, seq: u64, len: usize) -> Result<T, Dropped> {
    if bytes.len() > MAX_PLANT_BYTES {
        return Err(Dropped::TooLarge);
    }
    let message: T = decode(bytes)?;
    let (version, from_run, from_seq) = message.header();
    if version != FORMAT_VERSION {
        return Err(Dropped::Version);
    }
    if from_run != run {
        return Err(Dropped::Run);
    }
    if from_seq != seq {
        return Err(Dropped::Stale);
    }
    if message.values().len() != len {
        return Err(Dropped::Length);
    }
    if !message.times_sound() || message.values().iter().any(|v| !v.is_finite()) {
        return Err(Dropped::NonFinite);
    }
    Ok(message)
}

/// Waits on `rx` for the message `accept` takes, dropping (and counting in `dropped`) what
/// it refuses, for at most `patience` or until `stop` is set; `what` names it if it never
/// comes.
fn await_message<T>(
    rx: &mpsc::Receiver<Vec<u8>>,
    (player, what, patience): (usize, &str, Duration),
    stop: &AtomicBool,
    dropped: &mut u64,
    mut accept: impl FnMut(&[u8]) -> Result<T, Dropped>,
) -> Result<T, AgentError> {
    loop {
        let silent = || AgentError::Silent {
            player,
            what: what.to_owned(),
            secs: patience.as_secs(),
        };
        let bytes = next_or_stop(rx, patience, stop)?.ok_or_else(silent)?;
        match accept(&bytes) {
            Ok(message) => return Ok(message),
            Err(_) => *dropped += 1,
        }
    }
}

/// The agent's side: its plant's measurements as they come, and its actuations sent.
pub struct ExternalPlant {
    run: String,
    player: usize,
    len: usize,
    dim: usize,
    rx: mpsc::Receiver<Vec<u8>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    last: Vec<f64>,
    /// How long it waits for a measurement.
    patience: Duration,
    /// Plant messages dropped by the checks.
    pub dropped: u64,
}

impl ExternalPlant {
    /// Listens in `session` to the plant of `player` (1-based) in `run`, whose measurements
    /// have `len` values and whose inputs `dim`.
    ///
    /// # Errors
    /// zenoh's.
    pub fn open(
        session: &zenoh::Session,
        run: &str,
        player: usize,
        len: usize,
        dim: usize,
    ) -> Result<Self, AgentError> {
        let (tx, rx) = mpsc::channel();
        let subscriber = session
            .declare_subscriber(measurement_key(run, player))
            .callback(move |sample| {
                let _ = tx.send(sample.payload().to_bytes().into_owned());
            })
            .wait()
            .map_err(zerr)?;
        let publisher = session
            .declare_publisher(actuation_key(run, player))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(zerr)?;
        let token = session
            .liveliness()
            .declare_token(agent_token(run, player))
            .wait()
            .map_err(zerr)?;
        Ok(ExternalPlant {
            run: run.to_owned(),
            player,
            len,
            dim,
            rx,
            _subscriber: subscriber,
            publisher,
            _token: token,
            last: vec![0.0; len],
            patience: PATIENCE,
            dropped: 0,
        })
    }

    /// The same, waiting at most `patience` for each measurement ([`PATIENCE`] unless set).
    pub fn waiting(self, patience: Duration) -> Self {
        ExternalPlant { patience, ..self }
    }

    /// The measurement of sample `seq` at `t`, checked as `player`'s
    /// ([`Measurement::new`]); waits for it at most its patience, or until `stop` is set.
    ///
    /// # Errors
    /// No such measurement in time.
    pub fn measure<'m, G: Game, D: PlayerDynamics>(
        &'m mut self,
        (seq, t): (u64, f64),
        player: &DigitalPlayer<'_, G, D>,
        stop: &AtomicBool,
    ) -> Result<Measurement<'m>, AgentError> {
        let (run, len) = (&self.run, self.len);
        let what = format!("no measurement of sample {seq} (t = {t}) from its plant");
        let accepted = |bytes: &[u8]| Measured::accept(bytes, run, seq, len);
        let who = (self.player, what.as_str(), self.patience);
        let y = await_message(&self.rx, who, stop, &mut self.dropped, accepted)?.y;
        self.last = y;
        Measurement::new(player, &self.last).map_err(|why| AgentError::Plant {
            player: self.player,
            why: format!("its plant's measurement cannot be read: {why}"),
        })
    }

    /// Sends actuation `seq`: `u` held from `t` to `until`, or the end of the run.
    ///
    /// # Errors
    /// zenoh's.
    pub fn actuate(
        &self,
        seq: u64,
        (t, until): (f64, f64),
        u: &[f64],
        end: bool,
    ) -> Result<(), AgentError> {
        debug_assert_eq!(u.len(), self.dim);
        let message = Actuation {
            version: FORMAT_VERSION,
            run: self.run.clone(),
            seq,
            t,
            until,
            u: u.to_vec(),
            end,
        };
        self.publisher.put(encode(&message)).wait().map_err(zerr)
    }
}

/// What `nashflow plant` is told: the player, the run, and how to reach its agent.
#[derive(Clone, Debug)]
pub struct PlantArgs {
    /// The player (1-based).
    pub player: usize,
    /// The run's id.
    pub run: String,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to (the agent's).
    pub connect: Vec<String>,
    /// The run's secret file.
    pub secret: std::path::PathBuf,
}

/// What a plant process did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Served {
    /// Actuations applied.
    pub actuations: u64,
    /// Messages dropped by the checks.
    pub dropped: u64,
}

/// The plant's side of the exchange: what any plant process (nashflow's own or yours) needs
/// to publish its measurements and receive its actuations.
pub struct PlantLink {
    session: zenoh::Session,
    run: String,
    player: usize,
    dim: usize,
    rx: mpsc::Receiver<Vec<u8>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// What was done so far.
    pub served: Served,
}

impl PlantLink {
    /// Opens a session as `args` say, subscribes to player `args.player`'s actuations (u_i
    /// of `dim` values) and waits for its agent to listen (or until `stop` is set).
    ///
    /// # Errors
    /// A session that cannot open, or no agent within [`PATIENCE`].
    pub fn open(args: &PlantArgs, dim: usize, stop: &AtomicBool) -> Result<Self, AgentError> {
        let session = net::open(net::config(&args.listen, &args.connect, &args.secret)?)?;
        let (tx, rx) = mpsc::channel();
        let subscriber = session
            .declare_subscriber(actuation_key(&args.run, args.player))
            .callback(move |sample| {
                let _ = tx.send(sample.payload().to_bytes().into_owned());
            })
            .wait()
            .map_err(zerr)?;
        let publisher = session
            .declare_publisher(measurement_key(&args.run, args.player))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(zerr)?;
        let token = agent_token(&args.run, args.player);
        let keys = vec![token.clone()];
        net::wait_for_tokens(&session, (&token, keys), PATIENCE, stop).map_err(
            |unmet| match unmet {
                net::Unmet::Stopped => AgentError::Interrupted,
                net::Unmet::Missing(_) => AgentError::Silent {
                    player: args.player,
                    what: "its agent did not come up".into(),
                    secs: PATIENCE.as_secs(),
                },
            },
        )?;
        Ok(PlantLink {
            session,
            run: args.run.clone(),
            player: args.player,
            dim,
            rx,
            _subscriber: subscriber,
            publisher,
            served: Served::default(),
        })
    }

    /// Publishes the measurement `y` of sample `seq` at `t`.
    ///
    /// # Errors
    /// zenoh's.
    pub fn publish(&self, seq: u64, t: f64, y: &[f64]) -> Result<(), AgentError> {
        let measured = Measured {
            version: FORMAT_VERSION,
            run: self.run.clone(),
            seq,
            t,
            y: y.to_vec(),
        };
        self.publisher.put(encode(&measured)).wait().map_err(zerr)
    }

    /// The actuation of sample `seq`, waited for at most [`PATIENCE`] (or until `stop` is
    /// set); what does not check is dropped and counted.
    ///
    /// # Errors
    /// None in time.
    pub fn actuation(&mut self, seq: u64, stop: &AtomicBool) -> Result<Actuation, AgentError> {
        let (run, m) = (&self.run, self.dim);
        let what = format!("no actuation of sample {seq} from its agent");
        let accepted = |bytes: &[u8]| Actuation::accept(bytes, run, seq, m);
        let who = (self.player, what.as_str(), PATIENCE);
        let a = await_message(&self.rx, who, stop, &mut self.served.dropped, accepted)?;
        if !a.end {
            self.served.actuations += 1;
        }
        Ok(a)
    }

    /// Closes the session, once the last measurement has had time to leave.
    pub fn close(self) -> Served {
        std::thread::sleep(Duration::from_millis(20));
        let _ = self.session.close().wait();
        self.served
    }
}

/// Runs player `args.player`'s plant of `problem` as its own process: simulated from the
/// scenario ([`PlantSim`]), it publishes what the controller measures (x_i alone under
/// (o.al)) and flows under the actuations it receives, until the last one.
///
/// # Errors
/// A player out of range, a session that cannot open, an agent silent for [`PATIENCE`], or
/// a plant that cannot be integrated over a period.
pub fn serve(problem: &Problem, args: &PlantArgs, stop: &AtomicBool) -> Result<Served, AgentError> {
    let cl = problem.closed_loop();
    let (players, m) = (cl.layout().players(), cl.layout().dim());
    if args.player == 0 || args.player > players {
        return Err(AgentError::Player(args.player, players));
    }
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    let config = problem.sim();
    let me = Player::new(args.player - 1);
    let mut plant = PlantSim::new(cl, me, &config.solver, problem.initial());
    let mut link = PlantLink::open(args, m, stop)?;
    let (mut seq, mut t) = (0u64, 0.0);
    loop {
        link.publish(seq, t, plant.measurement())?;
        let a = link.actuation(seq, stop)?;
        if a.end || stop.load(Ordering::Relaxed) {
            break;
        }
        plant
            .advance(a.t, a.until, &a.u, stop, config.divergence_bound)
            .map_err(|reason| AgentError::Plant {
                player: args.player,
                why: format!("its plant could not be integrated: {reason}"),
            })?;
        (seq, t) = (seq + 1, a.until);
    }
    Ok(link.close())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn actuation(seq: u64) -> Actuation {
        Actuation {
            version: FORMAT_VERSION,
            run: "r1".into(),
            seq,
            t: 0.01 * seq as f64,
            until: 0.01 * (seq + 1) as f64,
            u: vec![1.5, -2.0],
            end: false,
        }
    }

    fn measured(y: Vec<f64>) -> Measured {
        Measured {
            version: FORMAT_VERSION,
            run: "r1".into(),
            seq: 3,
            t: 0.03,
            y,
        }
    }

    #[test]
    fn what_checks_is_accepted_and_the_rest_dropped_by_reason() {
        let a = actuation(4);
        assert_eq!(Actuation::accept(&encode(&a), "r1", 4, 2), Ok(a.clone()));
        assert_eq!(
            Actuation::accept(&encode(&a), "r1", 5, 2),
            Err(Dropped::Stale)
        );
        assert_eq!(
            Actuation::accept(&encode(&a), "r2", 4, 2),
            Err(Dropped::Run)
        );
        assert_eq!(
            Actuation::accept(&encode(&a), "r1", 4, 3),
            Err(Dropped::Length)
        );
        let back = Actuation {
            until: a.t - 1.0,
            ..a.clone()
        };
        assert_eq!(
            Actuation::accept(&encode(&back), "r1", 4, 2),
            Err(Dropped::NonFinite)
        );
        let old = Actuation { version: 9, ..a };
        assert_eq!(
            Actuation::accept(&encode(&old), "r1", 4, 2),
            Err(Dropped::Version)
        );
        // under the output law a plant that sends its velocity too is refused
        let both = measured(vec![1.0, 2.0, 0.5, 0.1]);
        assert_eq!(
            Measured::accept(&encode(&both), "r1", 3, 2),
            Err(Dropped::Length)
        );
        let nan = measured(vec![f64::NAN, 2.0]);
        assert_eq!(
            Measured::accept(&encode(&nan), "r1", 3, 2),
            Err(Dropped::NonFinite)
        );
        // a player's message is not a measurement
        assert_eq!(
            Measured::accept(&encode(&a_message()), "r1", 3, 2),
            Err(Dropped::Malformed)
        );
        let huge = vec![0u8; MAX_PLANT_BYTES + 1];
        assert_eq!(Measured::accept(&huge, "r1", 3, 2), Err(Dropped::TooLarge));
    }

    fn a_message() -> crate::wire::Message {
        crate::wire::Message {
            version: FORMAT_VERSION,
            run: "r1".into(),
            from: 1,
            seq: 3,
            t: 0.03,
            x: vec![1.0, 2.0],
            xhat: vec![0.0; 4],
        }
    }

    proptest! {
        #[test]
        fn no_bytes_panic_the_checks(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            let _ = Measured::accept(&bytes, "r1", 0, 2);
            let _ = Actuation::accept(&bytes, "r1", 0, 2);
        }
    }
}
