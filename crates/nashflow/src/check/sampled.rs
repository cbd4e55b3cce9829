//! The linearised theory of hybrid runs (module [`crate::sampled`]): at the closed loop's
//! equilibrium one period of the sampled loop is a linear map, whose spectral radius ρ decides
//! local stability (ρ < 1) and whose rate −ln ρ / period stands beside the continuous
//! abscissa.
//!
//! The exact Jacobian J of (csys)/(csys1) at the equilibrium (observer in ζ^(l) = z^(l)/r^l,
//! r = ε/μ) is split by what each entry reads:
//! - the plant's own flow A_p: the derivative chain and the drift's Jacobian D;
//! - the law's u = K (p, c): the rows of x^(n) minus D;
//! - the controller's own part A_cc (y_i, x̂^i, ζ_i reading themselves) and its measurement
//!   A_cp (reading player i's own plant);
//! - the part read from messages A_h: x̂^k of other holders and x_j of other players.
//!
//! **Messages, continuous controller** (period T_s, aligned, delay τ = d·T_s + δ): over a
//! period the held messages are h_{j−d−1} on [0, δ) and h_{j−d} on [δ, T_s) (h_j = S z_j the
//! messages sent at j·T_s), so with Φ(t) = e^{A t}, Γ(t) = ∫₀^t e^{A s} ds of the live part A,
//! z_{j+1} = Φ(T_s) z_j + Φ(T_s − δ) Γ(δ) A_h h_{j−d−1} + Γ(T_s − δ) A_h h_{j−d},
//! on the state augmented by the messages in memory.
//!
//! **Digital controller** (period T_c, messages every r = T_s/T_c samples, read L =
//! max(1, ⌈τ/T_c⌉) samples after they are sent): per sample, u = K (p, c);
//! p⁺ = Φ_p p + Γ_p u; c⁺ = Φ_c c + Γ_c (A_cp p + A_h h) (`exact`) or
//! c + T_c (A_cc c + A_cp p + A_h h) (`euler`), composed over the r samples of a message
//! period.
//!
//! The limits isolate one factor each: the message period and the delay for a continuous
//! controller, the controller period with messages at every sample. Loss, noise,
//! quantisation and drawn phases or delays are outside the linear theory (their mean effect
//! is left to simulation); each search runs on a log grid from 10⁻⁶ s by doubling, then
//! bisects to 10⁻⁴ relative.

use super::local::eigenvalues;
use crate::closed_loop::{Block, ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{ControlMethod, Delay, Sampling, Schedule};
use nalgebra::DMatrix;

/// The largest period or delay the limit searches go to, in seconds.
pub const LIMIT_BOUND: f64 = 10.0;

/// The largest augmented state (the loop plus the messages in memory) the theory evaluates;
/// longer delays are not evaluated (the search stops there and says so).
pub const MAX_AUGMENTED: usize = 1500;

/// The largest closed loop (states) the sampled theory evaluates: each evaluation takes matrix
/// exponentials of twice this size.
pub const MAX_THEORY_STATES: usize = 600;

/// The sampled theory's answer for a scenario (the `sampled` key of `check --json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SampledReport {
    /// T_s (none without `[network]`; a digital controller then sends at every sample).
    pub message_period: Option<f64>,
    /// τ (constant; the largest of a drawn range).
    pub delay: Option<f64>,
    /// T_c.
    pub control_period: Option<f64>,
    /// `euler` or `exact`.
    pub control_method: Option<&'static str>,
    /// ρ of the period map.
    pub spectral_radius: f64,
    /// −ln ρ / period (the period of the map: T_s, or T_c with messages at every sample).
    pub rate: f64,
    /// The largest stable T_s for a continuous controller (with `--limits`).
    pub max_message_period: Option<f64>,
    /// The largest stable τ at T_s for a continuous controller (with `--limits`).
    pub max_delay: Option<f64>,
    /// The largest stable T_c with messages at every sample (with `--limits`).
    pub max_control_period: Option<f64>,
    /// `stable` (ρ < 1), `unstable`, or `unknown` (not evaluated: see the notes).
    pub verdict: &'static str,
    /// What the theory leaves out, and limits not found up to their bound.
    pub notes: Vec<String>,
    /// With a switching topology: each graph of the schedule, frozen (`[graph]` first).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<FrozenGraph>>,
}

/// One graph of a switching topology as if it stayed on for good.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FrozenGraph {
    /// When it is first switched on (0 for `[graph]`).
    pub at: f64,
    /// Edges.
    pub edges: usize,
    /// Assumption 1 for this graph alone.
    pub strongly_connected: bool,
    /// ρ of the period map with this graph frozen (NaN when not evaluated).
    pub spectral_radius: f64,
    /// `stable`, `unstable` or `unknown`.
    pub verdict: &'static str,
}

/// The hybrid configuration one evaluation of the map uses.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Config {
    /// Messages: period and delay.
    messages: (f64, f64),
    /// A digital controller: period and method.
    controller: Option<(f64, ControlMethod)>,
}

impl Config {
    /// The period of the map.
    fn period(&self) -> f64 {
        self.messages.0
    }
}

/// The split Jacobian of a closed loop at its equilibrium.
struct Split {
    layout: StateLayout,
    /// The coordinates messages carry: every decision and every estimate.
    carried: Vec<usize>,
    /// J with the message-read entries removed (n_z × n_z).
    live: DMatrix<f64>,
    /// The message-read entries, on the carried coordinates (n_z × |carried|).
    read: DMatrix<f64>,
    /// The drift's Jacobian D on the plant block (rows of x^(n) only, n_p × n_p).
    drift: DMatrix<f64>,
}

impl Split {
    fn new<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>, x_star: &[f64]) -> Split {
        let l = *cl.layout();
        let eq = cl.equilibrium_state(x_star);
        let mut jac = super::local::jacobian(cl, &eq);
        if let Some(obs) = cl.observer() {
            // ẽ → ζ = ẽ + x^(l)/r^l: J_ζ = (I + E) J (I − E), E plant → observer
            let n_z = l.len();
            let mut e = DMatrix::zeros(n_z, n_z);
            for i in Player::all(l.players()) {
                for lvl in 0..l.order() {
                    for c in 0..l.dim() {
                        let (row, col) = (
                            l.observer(i).start + lvl * l.dim() + c,
                            l.derivative(i, lvl).start + c,
                        );
                        e[(row, col)] = 1.0 / obs.scale(lvl);
                    }
                }
            }
            let id = DMatrix::<f64>::identity(n_z, n_z);
            jac = (&id + &e) * jac * (&id - &e);
        }
        let carried: Vec<usize> = (0..l.len())
            .filter(|&k| {
                matches!(
                    l.block_of(k),
                    Block::Plant { derivative: 0, .. } | Block::Estimate { .. }
                )
            })
            .collect();
        let mut read = DMatrix::zeros(l.len(), carried.len());
        for row in l.integral_offset()..l.len() {
            let reader = owner(&l, row);
            for (k, &col) in carried.iter().enumerate() {
                if owner(&l, col) != reader {
                    read[(row, k)] = jac[(row, col)];
                    jac[(row, col)] = 0.0;
                }
            }
        }
        let n_p = l.integral_offset();
        let mut drift = DMatrix::zeros(n_p, n_p);
        let (n, m) = (l.order(), l.dim());
        let mut dir = vec![0.0; n * m];
        let mut out = vec![0.0; m];
        for i in Player::all(l.players()) {
            let plant = l.plant(i);
            for col in 0..n * m {
                dir[col] = 1.0;
                cl.dynamics()
                    .drift_jvp_into(i, 0.0, &eq[plant.clone()], &dir, &mut out);
                dir[col] = 0.0;
                for (c, v) in out.iter().enumerate() {
                    drift[(plant.end - m + c, plant.start + col)] = *v;
                }
            }
        }
        Split {
            layout: l,
            carried,
            live: jac,
            read,
            drift,
        }
    }

    /// ρ of the period map of `config`, or why it is not evaluated: the augmented state would
    /// exceed [`MAX_AUGMENTED`], the map is not finite, or the eigenvalue iteration fails.
    fn radius(&self, config: Config) -> Result<f64, String> {
        spectral_radius(&self.map(config)?)
    }

    /// The period map of `config` (or why not, as for [`Split::radius`]).
    fn map(&self, config: Config) -> Result<DMatrix<f64>, String> {
        match config.controller {
            None => self.message_map(config.messages),
            Some(controller) => self.digital_map(config.messages, controller),
        }
    }

    /// The period map with a continuous controller and messages every `ts`, `tau` late.
    fn message_map(&self, (ts, tau): (f64, f64)) -> Result<DMatrix<f64>, String> {
        let n_z = self.live.nrows();
        let n_h = self.carried.len();
        let d = (tau / ts + 1e-12).floor();
        let delta = (tau - d * ts).max(0.0);
        let d = d as usize;
        // memory: h_{j−1} … h_{j−q}; q = d + 1 when δ > 0 (h_{j−d−1} is read), else d
        let q = d.saturating_add(usize::from(delta > 0.0));
        let dim = q.saturating_mul(n_h).saturating_add(n_z);
        if dim > MAX_AUGMENTED {
            return Err(too_many(tau, ts, "message", dim));
        }
        let (phi_a, gamma_a) = flow(&self.live, delta);
        let (phi_b, gamma_b) = flow(&self.live, ts - delta);
        let mut map = DMatrix::zeros(dim, dim);
        let select = self.selector(dim, 0);
        // h_i as a row block of w: i = 0 (sent now) or the memory slot i ≥ 1
        let message = |i: usize| -> DMatrix<f64> {
            if i == 0 {
                select.clone()
            } else {
                slot(dim, n_z, n_h, i)
            }
        };
        let mut z = &phi_b * &phi_a * row_block(dim, 0, n_z);
        if delta > 0.0 {
            z += &phi_b * &gamma_a * &self.read * message(d + 1);
        }
        z += &gamma_b * &self.read * message(d);
        map.view_mut((0, 0), (n_z, dim)).copy_from(&z);
        // shift the memory: slot 1 ← h_j, slot k ← slot k − 1
        for k in 1..=q {
            let row = message(k - 1);
            map.view_mut((n_z + (k - 1) * n_h, 0), (n_h, dim))
                .copy_from(&row);
        }
        Ok(map)
    }

    /// The period map with a digital controller: r = ts/tc samples per message period.
    fn digital_map(
        &self,
        (ts, tau): (f64, f64),
        (tc, method): (f64, ControlMethod),
    ) -> Result<DMatrix<f64>, String> {
        let l = &self.layout;
        let n_z = l.len();
        let n_p = l.integral_offset();
        let n_c = n_z - n_p;
        let n_h = self.carried.len();
        let r = crate::sampled::samples_per_message(ts, tc) as usize;
        let lag = ((tau / tc - 1e-9).ceil() as usize).max(1);
        let q = lag.div_ceil(r);
        let dim = q.saturating_mul(n_h).saturating_add(n_z);
        if r > MAX_AUGMENTED {
            return Err(format!(
                "the message period is {r} controller periods, above the {MAX_AUGMENTED} the theory composes"
            ));
        }
        if dim > MAX_AUGMENTED {
            return Err(too_many(tau, tc, "controller", dim));
        }
        // plant: ṗ = A_p p + u (rows of x^(n)); u = K (p, c)
        let mut a_p = self.live.view((0, 0), (n_p, n_p)).into_owned();
        let mut k = DMatrix::zeros(n_p, n_z);
        let m = l.dim();
        for i in Player::all(l.players()) {
            let accel = l.plant(i).end - m..l.plant(i).end;
            for row in accel {
                for col in 0..n_z {
                    let d = if col < n_p {
                        self.drift[(row, col)]
                    } else {
                        0.0
                    };
                    k[(row, col)] = self.live[(row, col)] - d;
                    if col < n_p {
                        a_p[(row, col)] = d;
                    }
                }
            }
        }
        let (phi_p, gamma_p) = flow(&a_p, tc);
        // controller: ċ = A_cc c + A_cp p + A_h h
        let a_cc = self.live.view((n_p, n_p), (n_c, n_c)).into_owned();
        let a_cp = self.live.view((n_p, 0), (n_c, n_p)).into_owned();
        let a_h = self.read.view((n_p, 0), (n_c, n_h)).into_owned();
        let (phi_c, gamma_c) = match method {
            ControlMethod::Exact => flow(&a_cc, tc),
            ControlMethod::Euler => (
                DMatrix::identity(n_c, n_c) + &a_cc * tc,
                DMatrix::identity(n_c, n_c) * tc,
            ),
        };
        // one sample: [p; c] ← F [p; c] + G h
        let mut f = DMatrix::zeros(n_z, n_z);
        f.view_mut((0, 0), (n_p, n_z)).copy_from(&(&gamma_p * &k));
        let pp = f.view((0, 0), (n_p, n_p)) + &phi_p;
        f.view_mut((0, 0), (n_p, n_p)).copy_from(&pp);
        f.view_mut((n_p, 0), (n_c, n_p))
            .copy_from(&(&gamma_c * &a_cp));
        f.view_mut((n_p, n_p), (n_c, n_c)).copy_from(&phi_c);
        let mut g = DMatrix::zeros(n_z, n_h);
        g.view_mut((n_p, 0), (n_c, n_h))
            .copy_from(&(&gamma_c * &a_h));
        let sent = self.selector(dim, 0);
        let mut x = row_block(dim, 0, n_z);
        for s in 0..r {
            // the message read at sample s was sent (s − L)/r periods from now (rounded down)
            let back = (lag as isize - s as isize + r as isize - 1).div_euclid(r as isize);
            let h = if back <= 0 {
                sent.clone()
            } else {
                slot(dim, n_z, n_h, back as usize)
            };
            x = &f * &x + &g * h;
        }
        let mut map = DMatrix::zeros(dim, dim);
        map.view_mut((0, 0), (n_z, dim)).copy_from(&x);
        for k in 1..=q {
            let row = if k == 1 {
                sent.clone()
            } else {
                slot(dim, n_z, n_h, k - 1)
            };
            map.view_mut((n_z + (k - 1) * n_h, 0), (n_h, dim))
                .copy_from(&row);
        }
        Ok(map)
    }

    /// The carried coordinates of the loop state (columns `offset..offset + n_z` of w).
    fn selector(&self, dim: usize, offset: usize) -> DMatrix<f64> {
        let mut s = DMatrix::zeros(self.carried.len(), dim);
        for (k, &c) in self.carried.iter().enumerate() {
            s[(k, offset + c)] = 1.0;
        }
        s
    }
}

/// The player whose state coordinate `k` is (for estimates: the holder).
fn owner(l: &StateLayout, k: usize) -> Player {
    match l.block_of(k) {
        Block::Plant { player, .. }
        | Block::Integral { player, .. }
        | Block::Observer { player, .. } => player,
        Block::Estimate { holder, .. } => holder,
    }
}

/// Rows `start..start + len` of the identity on w (dim columns).
fn row_block(dim: usize, start: usize, len: usize) -> DMatrix<f64> {
    let mut b = DMatrix::zeros(len, dim);
    for k in 0..len {
        b[(k, start + k)] = 1.0;
    }
    b
}

/// Memory slot i ≥ 1 (h_{j−i}) of w.
fn slot(dim: usize, n_z: usize, n_h: usize, i: usize) -> DMatrix<f64> {
    row_block(dim, n_z + (i - 1) * n_h, n_h)
}

/// Φ(t) = e^{A t} and Γ(t) = ∫₀^t e^{A s} ds, from one exponential of [[A, I], [0, 0]]·t.
fn flow(a: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    if t == 0.0 {
        return (DMatrix::identity(n, n), DMatrix::zeros(n, n));
    }
    let mut aug = DMatrix::zeros(2 * n, 2 * n);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * t));
    aug.view_mut((0, n), (n, n))
        .copy_from(&(DMatrix::<f64>::identity(n, n) * t));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, n)).into_owned(),
    )
}

/// max |λ| of `map`, or why not: a map that is not finite (one period's e^{A·T} overflows)
/// or an eigenvalue iteration that fails.
fn spectral_radius(map: &DMatrix<f64>) -> Result<f64, String> {
    if map.iter().any(|v| !v.is_finite()) {
        return Err("the map over one period is not finite (e^{A·T} overflows: the period is too long for the loop's rates)".into());
    }
    let ev =
        eigenvalues(map).ok_or("the eigenvalue iteration of the period map did not converge")?;
    Ok(ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// Why a delay `tau` of many periods `period` (of the messages or the controller) is not
/// evaluated: the messages held in memory would make `dim` states.
fn too_many(tau: f64, period: f64, of: &str, dim: usize) -> String {
    format!(
        "the delay {tau} s is {:.0} {of} periods: the messages in memory would make {dim} states, above the {MAX_AUGMENTED} the theory evaluates",
        tau / period
    )
}

/// "stable" (ρ < 1), "unstable" (ρ ≥ 1) or "unknown" (NaN).
fn verdict_of(rho: f64) -> &'static str {
    if rho < 1.0 {
        "stable"
    } else if rho >= 1.0 {
        "unstable"
    } else {
        "unknown"
    }
}

/// The theory for `sampling` (None when the run is continuous); with `limits`, the three
/// searches.
pub fn sampled<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    x_star: &[f64],
    sampling: &Sampling,
    limits: bool,
) -> Option<SampledReport> {
    if sampling.is_continuous() {
        return None;
    }
    let mut notes = Vec::new();
    let states = cl.layout().len();
    if states > MAX_THEORY_STATES {
        notes.push(format!(
            "{states} states: above the {MAX_THEORY_STATES} the sampled theory evaluates"
        ));
    }
    let schedule = sampling.network.as_ref().and_then(|n| n.schedule.as_ref());
    // a switching topology's maps are its frozen graphs' ([`switching`]), not the union's
    let split = (states <= MAX_THEORY_STATES && schedule.is_none()).then(|| Split::new(cl, x_star));
    let (ts, tau) = setting(sampling, &mut notes);
    let controller = sampling.controller.map(|c| (c.period, c.method));
    let config = Config {
        messages: (ts, tau),
        controller,
    };
    let rho = match split.as_ref().map(|s| s.radius(config)) {
        Some(Ok(rho)) => rho,
        Some(Err(why)) => {
            notes.push(format!("not evaluated: {why}"));
            f64::NAN
        }
        None => f64::NAN,
    };
    let mut report = SampledReport {
        message_period: sampling.network.as_ref().map(|n| n.period),
        delay: sampling.network.as_ref().map(|_| tau),
        control_period: controller.map(|c| c.0),
        control_method: controller.map(|c| c.1.name()),
        spectral_radius: rho,
        rate: -rho.ln() / config.period(),
        max_message_period: None,
        max_delay: None,
        max_control_period: None,
        verdict: verdict_of(rho),
        notes,
        schedule: None,
    };
    if let Some(schedule) = schedule {
        switching(cl, x_star, schedule, config, &mut report);
        if limits {
            report
                .notes
                .push("limits are not searched for a switching topology".into());
        }
        return Some(report);
    }
    if limits && let Some(split) = &split {
        search_limits(split, config, &mut report);
    }
    Some(report)
}

/// The message period and delay the theory takes for `sampling` (the controller period, no
/// delay, without `[network]`), noting in `notes` what it leaves out or bounds.
fn setting(sampling: &Sampling, notes: &mut Vec<String>) -> (f64, f64) {
    let Some(net) = &sampling.network else {
        return (sampling.controller.map_or(1.0, |c| c.period), 0.0);
    };
    let tau = match net.delay {
        Delay::Constant(t) => t,
        Delay::Uniform { hi, .. } => {
            notes.push(format!(
                "delays drawn per message: the theory takes the longest, {hi}"
            ));
            hi
        }
    };
    if !matches!(net.loss, crate::sampled::Loss::None)
        || net.noise.is_some()
        || net.quantise.is_some()
    {
        notes.push("loss, noise and quantisation are outside the linear theory".into());
    }
    if !matches!(net.phase, crate::sampled::Phase::Aligned) {
        notes.push("the theory takes the phases aligned".into());
    }
    (net.period, tau)
}

/// The three searches of `check --limits` from `config` into `report`: the largest stable
/// message period (no delay, continuous controller), delay (at the configured period) and,
/// with a digital controller, controller period (sending at every sample).
fn search_limits(split: &Split, config: Config, report: &mut SampledReport) {
    let (ts, _) = config.messages;
    let search = |name: &str, notes: &mut Vec<String>, at: &dyn Fn(f64) -> Config| {
        match first_unstable(&|v| split.radius(at(v)).ok()) {
            Search::Found(v) => Some(v),
            Search::NoneUpTo(v) => {
                notes.push(format!("{name}: none up to {v} s"));
                None
            }
            Search::UnstableFrom(v) => {
                notes.push(format!(
                    "{name}: unstable already at {v} s, the shortest tried"
                ));
                None
            }
            Search::NotEvaluatedBeyond(v) => {
                notes.push(format!(
                    "{name}: none up to {v} s, not evaluated beyond (the messages in memory would exceed {MAX_AUGMENTED} states)"
                ));
                None
            }
        }
    };
    let notes = &mut report.notes;
    report.max_message_period = search("max_message_period", notes, &|v| Config {
        messages: (v, 0.0),
        controller: None,
    });
    report.max_delay = search("max_delay", notes, &|v| Config {
        messages: (ts, v),
        controller: None,
    });
    if let Some((_, method)) = config.controller {
        report.max_control_period = search("max_control_period", notes, &|v| Config {
            messages: (v, 0.0),
            controller: Some((v, method)),
        });
    }
}

/// The theory of a switching topology into `report`: each graph frozen, and the loop's own
/// period map. Repeating every P with every switch on the message grid, one schedule period
/// is the product of the frozen graphs' maps over its message periods (powers by squaring),
/// ρ is that product's and the rate −ln ρ / P; without repeat the last graph stays, and
/// decides. The product is exact for a continuous controller with τ = 0; otherwise a message
/// held across a stretch off the graph is taken as fresh.
fn switching<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    x_star: &[f64],
    schedule: &Schedule,
    config: Config,
    report: &mut SampledReport,
) {
    let evaluate = cl.layout().len() <= MAX_THEORY_STATES;
    let mut maps = Vec::with_capacity(schedule.graphs().len());
    let mut frozen = Vec::with_capacity(schedule.graphs().len());
    for (j, graph) in schedule.graphs().iter().enumerate() {
        let map = evaluate
            .then(|| cl.on_graph(graph.clone()).ok())
            .flatten()
            .and_then(|g| Split::new(&g, x_star).map(config).ok());
        let rho = (map.as_ref().and_then(|m| spectral_radius(m).ok())).unwrap_or(f64::NAN);
        frozen.push(FrozenGraph {
            at: if j == 0 { 0.0 } else { schedule.times()[j - 1] },
            edges: graph.edge_count(),
            strongly_connected: graph.check_strongly_connected().is_ok(),
            spectral_radius: rho,
            verdict: verdict_of(rho),
        });
        maps.push(map);
    }
    report.schedule = Some(frozen);
    let ts = config.period();
    let on_grid = |t: f64| ((t / ts).round() - t / ts).abs() <= 1e-9 * (t / ts).max(1.0);
    let (rho, period) = match schedule.repeat() {
        None => {
            report
                .notes
                .push("the schedule does not repeat: its last graph stays and decides".into());
            let last = maps.last().and_then(|m| m.as_ref());
            (last.and_then(|m| spectral_radius(m).ok()), ts)
        }
        Some(p) if on_grid(p) && schedule.times().iter().all(|&t| on_grid(t)) => {
            if config.controller.is_some() || config.messages.1 > 0.0 {
                report.notes.push(
                    "a message held across a stretch off the graph is taken as fresh (exact for a continuous controller with no delay)"
                        .into(),
                );
            }
            let mut bounds: Vec<usize> = schedule
                .times()
                .iter()
                .map(|t| (t / ts).round() as usize)
                .collect();
            bounds.insert(0, 0);
            bounds.push((p / ts).round() as usize);
            let mut product: Option<DMatrix<f64>> = None;
            for (j, run) in bounds.windows(2).enumerate() {
                let Some(map) = &maps[j] else {
                    product = None;
                    break;
                };
                let power = power(map, run[1] - run[0]);
                product = Some(match product {
                    None => power,
                    Some(before) => power * before,
                });
            }
            (product.as_ref().and_then(|m| spectral_radius(m).ok()), p)
        }
        Some(_) => {
            report.notes.push(format!(
                "the switching times are not on the message grid (multiples of T_s = {ts}): the schedule's map is not evaluated"
            ));
            (None, ts)
        }
    };
    let rho = rho.unwrap_or(f64::NAN);
    report.spectral_radius = rho;
    report.rate = -rho.ln() / period;
    report.verdict = verdict_of(rho);
    if schedule.repeat().is_some() && rho.is_finite() {
        report
            .notes
            .push(format!("the period map is one schedule period, {period} s"));
    }
}

/// `map`^k by squaring (k ≥ 0).
fn power(map: &DMatrix<f64>, mut k: usize) -> DMatrix<f64> {
    let mut result = DMatrix::identity(map.nrows(), map.ncols());
    let mut base = map.clone();
    while k > 0 {
        if k & 1 == 1 {
            result = &base * &result;
        }
        k >>= 1;
        if k > 0 {
            base = &base * &base;
        }
    }
    result
}

/// The outcome of a limit search.
enum Search {
    /// The first value at which ρ reaches 1 (to 10⁻⁴ relative).
    Found(f64),
    /// Stable up to the bound.
    NoneUpTo(f64),
    /// Unstable already at the first value tried.
    UnstableFrom(f64),
    /// Stable up to this value, beyond which the augmented state would exceed
    /// [`MAX_AUGMENTED`] (or the eigenvalues failed).
    NotEvaluatedBeyond(f64),
}

/// The first v on a log grid from 10⁻⁶ (doubling up to [`LIMIT_BOUND`]) at which ρ(v) ≥ 1,
/// refined by bisection to 10⁻⁴ relative.
fn first_unstable(rho: &dyn Fn(f64) -> Option<f64>) -> Search {
    let unstable = |v: f64| rho(v).map(|r| r.is_nan() || r >= 1.0);
    let mut lo = 1e-6;
    match unstable(lo) {
        Some(true) => return Search::UnstableFrom(lo),
        None => return Search::NotEvaluatedBeyond(0.0),
        Some(false) => {}
    }
    let mut hi = lo;
    loop {
        hi = (hi * 2.0).min(LIMIT_BOUND);
        match unstable(hi) {
            Some(true) => break,
            None => return Search::NotEvaluatedBeyond(lo),
            Some(false) if hi >= LIMIT_BOUND => return Search::NoneUpTo(LIMIT_BOUND),
            Some(false) => lo = hi,
        }
    }
    while (hi - lo) > 1e-4 * hi {
        let mid = 0.5 * (lo + hi);
        match unstable(mid) {
            Some(true) => hi = mid,
            Some(false) => lo = mid,
            None => return Search::NotEvaluatedBeyond(lo),
        }
    }
    Search::Found(hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prelude::*;
    use crate::sampled::{Controller, Network};

    /// Periods and delays of any size give an answer or a note, never an overflow.
    #[test]
    fn extreme_periods_and_delays_are_answered_or_declined() {
        let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)]).unwrap();
        let game = MarketGame::new(
            MarketCosts {
                a: vec![0.0; 2],
                b: vec![1.0, 2.0],
                c: vec![1.0, 1.0],
            },
            MarketPrice { p0: 10.0, p1: 0.1 },
            1,
        )
        .unwrap();
        let law = StateLaw::new(
            Gains::new(2.0, 1.0, 5.0, 2.0),
            HurwitzPolynomial::binomial(1, 1.0),
        )
        .unwrap();
        let cl = ClosedLoop::new(graph, game, Integrator::new(2).unwrap(), law).unwrap();
        let x = solve_equilibrium(cl.game(), &NewtonOptions::default())
            .unwrap()
            .x;
        for (ts, tau, tc) in [
            (1e-300, 1e300, None),
            (1e300, 0.0, Some(1e-300)),
            (0.1, 1e300, Some(0.1)),
        ] {
            let sampling = Sampling {
                network: Some(Network {
                    delay: Delay::Constant(tau),
                    ..Network::every(ts)
                }),
                controller: tc.map(|period| Controller {
                    period,
                    method: ControlMethod::Euler,
                }),
            };
            let report = sampled(&cl, &x, &sampling, false).unwrap();
            assert_eq!(report.verdict, "unknown", "{report:?}");
        }
    }
}
