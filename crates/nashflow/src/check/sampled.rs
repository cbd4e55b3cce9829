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
//! Every map is formed as its deviation from the identity, M − I, with Φ − I = A·Γ, and its
//! radius read from the eigenvalues μ of M − I as ρ² = 1 + max (2 Re μ + |μ|²): at a short
//! period ρ is 1 − (a tiny number), which M itself would round to 1 + (rounding).
//!
//! The limits isolate one factor each: the message period and the delay for a continuous
//! controller, the controller period with messages at every sample. Loss, noise,
//! quantisation and drawn phases or delays are outside the linear theory (their mean effect
//! is left to simulation); each scans a log grid from 10⁻⁶ s by doubling up to 10 s, and
//! bisects every change of verdict to 10⁻⁴ relative.

use super::local::{balance, eigenvalues, eigenvalues_of_balanced, inverse};
use crate::closed_loop::{Block, ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{ControlMethod, Delay, Sampling, Schedule};
use nalgebra::{Complex, DMatrix};

/// The largest period or delay the limit searches go to, in seconds.
pub const LIMIT_BOUND: f64 = 10.0;

/// The largest augmented state (the loop plus the messages in memory) the theory evaluates;
/// longer delays are not evaluated (the search stops there and says so).
pub const MAX_AUGMENTED: usize = 1500;

/// The largest closed loop (states) whose limits `--limits` scans (about half a minute at
/// this size on two cores).
pub const MAX_LIMIT_STATES: usize = 320;

/// The shortest period (of the messages or the controller) the theory evaluates, in seconds.
pub const MIN_PERIOD: f64 = 1e-12;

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
    /// The largest stable T_s for a continuous controller (with `--limits`): where the first
    /// stable interval of its scan ends ([`LimitScan::first_limit`]).
    pub max_message_period: Option<f64>,
    /// The largest stable τ at T_s for a continuous controller (with `--limits`), as
    /// `max_message_period`.
    pub max_delay: Option<f64>,
    /// The largest stable T_c with messages at every sample (with `--limits`), as
    /// `max_message_period`.
    pub max_control_period: Option<f64>,
    /// `stable` (ρ < 1), `unstable`, or `unknown` (not evaluated: see the notes).
    pub verdict: &'static str,
    /// What the theory leaves out, and each limit scan in words.
    pub notes: Vec<String>,
    /// With `--limits`: every stable interval of each scan.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limits: Option<Limits>,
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
    fn new<G: Game, D: PlayerDynamics>(
        cl: &ClosedLoop<G, D>,
        x_star: &[f64],
    ) -> Result<Split, String> {
        let l = *cl.layout();
        let eq = super::local::rest_point(cl, x_star)
            .map_err(|why| format!("no equilibrium of the closed loop: {why}"))?;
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
        // what messages carry: the announced decisions and the estimates
        let carried: Vec<usize> = (0..l.len())
            .filter(|&k| {
                matches!(l.block_of(k), Block::Estimate { .. })
                    || Player::all(l.players()).any(|i| l.announced(i).contains(&k))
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
        Ok(Split {
            layout: l,
            carried,
            live: jac,
            read,
            drift,
        })
    }

    /// The growth of the period map of `config`, or why it is not evaluated: a period below
    /// [`MIN_PERIOD`], an augmented state above [`MAX_AUGMENTED`], a map that is not finite,
    /// or an eigenvalue iteration that fails.
    fn growth(&self, config: Config) -> Result<Growth, String> {
        let shortest = config.controller.map_or(config.messages.0, |c| c.0);
        if shortest < MIN_PERIOD {
            return Err(format!(
                "the period {shortest:e} s is below the {MIN_PERIOD:e} s the theory evaluates; as the period goes to 0 the sampled rate tends to the continuous one"
            ));
        }
        growth(&self.map(config)?)
    }

    /// The period map of `config` as its deviation from the identity, M − I (or why not, as
    /// for [`Split::growth`]).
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
        let (dphi_a, gamma_a) = flow(&self.live, delta);
        let (dphi_b, gamma_b) = flow(&self.live, ts - delta);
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
        // Φ_b Φ_a − I = (Φ_b − I) + (Φ_a − I) + (Φ_b − I)(Φ_a − I)
        let dphi = &dphi_b + &dphi_a + &dphi_b * &dphi_a;
        let mut z = dphi * row_block(dim, 0, n_z);
        if delta > 0.0 {
            let phi_b = dphi_b + DMatrix::identity(n_z, n_z);
            z += phi_b * &gamma_a * &self.read * message(d + 1);
        }
        z += &gamma_b * &self.read * message(d);
        map.view_mut((0, 0), (n_z, dim)).copy_from(&z);
        shift_memory(&mut map, (n_z, n_h, q), message);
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
        let (df, g) = self.sample_step(tc, method);
        let sent = self.selector(dim, 0);
        // x = e0 + X over the samples, e0 the loop's rows of the identity on w:
        // x ← F x + G h is X ← X + (F − I)(e0 + X) + G h
        let e0 = row_block(dim, 0, n_z);
        let mut x = DMatrix::zeros(n_z, dim);
        for s in 0..r {
            // the message read at sample s was sent (s − L)/r periods from now (rounded down)
            let back = (lag as isize - s as isize + r as isize - 1).div_euclid(r as isize);
            let h = if back <= 0 {
                sent.clone()
            } else {
                slot(dim, n_z, n_h, back as usize)
            };
            x += &df * (&e0 + &x) + &g * h;
        }
        let mut map = DMatrix::zeros(dim, dim);
        map.view_mut((0, 0), (n_z, dim)).copy_from(&x);
        let message = |i: usize| match i {
            0 => sent.clone(),
            i => slot(dim, n_z, n_h, i),
        };
        shift_memory(&mut map, (n_z, n_h, q), message);
        Ok(map)
    }

    /// One controller sample, [p; c] ← F [p; c] + G h, with the plant held at u = K (p, c)
    /// over tc and the controller's states advanced exactly or by Euler; returns (F − I, G).
    fn sample_step(&self, tc: f64, method: ControlMethod) -> (DMatrix<f64>, DMatrix<f64>) {
        let l = &self.layout;
        let n_z = l.len();
        let n_p = l.integral_offset();
        let n_c = n_z - n_p;
        let n_h = self.carried.len();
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
        let (dphi_p, gamma_p) = flow(&a_p, tc);
        // controller: ċ = A_cc c + A_cp p + A_h h
        let a_cc = self.live.view((n_p, n_p), (n_c, n_c)).into_owned();
        let a_cp = self.live.view((n_p, 0), (n_c, n_p)).into_owned();
        let a_h = self.read.view((n_p, 0), (n_c, n_h)).into_owned();
        let (dphi_c, gamma_c) = match method {
            ControlMethod::Exact => flow(&a_cc, tc),
            ControlMethod::Euler => (&a_cc * tc, DMatrix::identity(n_c, n_c) * tc),
        };
        // one sample: [p; c] ← F [p; c] + G h, kept as F − I
        let mut f = DMatrix::zeros(n_z, n_z);
        f.view_mut((0, 0), (n_p, n_z)).copy_from(&(&gamma_p * &k));
        let pp = f.view((0, 0), (n_p, n_p)) + &dphi_p;
        f.view_mut((0, 0), (n_p, n_p)).copy_from(&pp);
        f.view_mut((n_p, 0), (n_c, n_p))
            .copy_from(&(&gamma_c * &a_cp));
        f.view_mut((n_p, n_p), (n_c, n_c)).copy_from(&dphi_c);
        let mut g = DMatrix::zeros(n_z, n_h);
        g.view_mut((n_p, 0), (n_c, n_h))
            .copy_from(&(&gamma_c * &a_h));
        (f, g)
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

/// Φ(t) − I and Γ(t) = ∫₀^t e^{A s} ds, Φ(t) = e^{A t}, block by block: the coordinates
/// split into the connected components of A's nonzeros (every player's own in the live
/// loop, where what one player reads of another comes by message), Φ and Γ are
/// block-diagonal on them, and each block is one [`dense_flow`]. For N players that is N
/// exponentials of about 2n/N rows in place of one of 2n: about N² times fewer operations.
fn flow(a: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let blocks = components(a);
    if blocks.len() <= 1 {
        return dense_flow(a, t);
    }
    let n = a.nrows();
    let (mut dphi, mut gamma) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
    for block in &blocks {
        let sub = a.select_rows(block).select_columns(block);
        let (d, g) = dense_flow(&sub, t);
        for (r, &row) in block.iter().enumerate() {
            for (c, &col) in block.iter().enumerate() {
                dphi[(row, col)] = d[(r, c)];
                gamma[(row, col)] = g[(r, c)];
            }
        }
    }
    (dphi, gamma)
}

/// The connected components of the graph of `a`'s nonzeros (i ~ j when a_ij ≠ 0 or
/// a_ji ≠ 0), each as its sorted coordinates, in the order of their first coordinate.
fn components(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = a.nrows();
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for j in 0..n {
        for i in 0..n {
            if a[(i, j)] != 0.0 {
                let (ri, rj) = (find(&mut root, i), find(&mut root, j));
                root[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut index = vec![usize::MAX; n];
    for i in 0..n {
        let r = find(&mut root, i);
        if index[r] == usize::MAX {
            index[r] = blocks.len();
            blocks.push(Vec::new());
        }
        blocks[index[r]].push(i);
    }
    blocks
}

/// Φ(t) − I and Γ(t) of a dense A, from one exponential of [[A, I], [0, 0]]·t. Φ − I is
/// formed as A·Γ, not from Φ's block: at a short period that block is I plus terms below its
/// rounding, which would put every eigenvalue of a stable map at 1 + (rounding).
fn dense_flow(a: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    if t == 0.0 {
        return (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
    }
    let mut aug = DMatrix::zeros(2 * n, 2 * n);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * t));
    aug.view_mut((0, n), (n, n))
        .copy_from(&(DMatrix::<f64>::identity(n, n) * t));
    let gamma = aug.exp().view((0, n), (n, n)).into_owned();
    (a * &gamma, gamma)
}

/// The memory rows of a period map's deviation from the identity: slot k ← h_{k−1} (`message`
/// of [`Split::message_map`]) minus slot k itself, for k = 1..q, with the loop's `n_z` states
/// first and `n_h` carried coordinates per slot.
fn shift_memory(
    map: &mut DMatrix<f64>,
    (n_z, n_h, q): (usize, usize, usize),
    message: impl Fn(usize) -> DMatrix<f64>,
) {
    let dim = map.ncols();
    for k in 1..=q {
        let row = message(k - 1) - slot(dim, n_z, n_h, k);
        map.view_mut((n_z + (k - 1) * n_h, 0), (n_h, dim))
            .copy_from(&row);
    }
}

/// The growth of a period map M given as D = M − I, or why not: a map that is not finite
/// (one period's e^{A·T} overflows) or an eigenvalue iteration that fails.
///
/// The eigenvalues of D come with an absolute error of about ε_mach·‖D‖ (D balanced), and
/// ‖D‖ is at least 1 when messages are held in memory (their rows shift: slot k ← slot
/// k − 1). The slow modes' μ ≈ T λ are then below that error at a short period, so the
/// eigenvalues of D below 10⁻⁶ ‖D‖ are taken from D⁻¹ instead, whose largest eigenvalues
/// 1/μ it gives to relative precision.
fn growth(deviation: &DMatrix<f64>) -> Result<Growth, String> {
    if deviation.iter().any(|v| !v.is_finite()) {
        return Err("the map over one period is not finite (e^{A·T} overflows: the period is too long for the loop's rates)".into());
    }
    let failed = "the eigenvalue iteration of the period map did not converge";
    let mut balanced = deviation.clone();
    balance(&mut balanced);
    let ev = eigenvalues_of_balanced(&balanced).ok_or(failed)?;
    // |1 + μ|² − 1 = 2 Re μ + |μ|², without forming 1 + μ
    let q = |mu: Complex<f64>| 2.0 * mu.re + mu.norm_sqr();
    let tiny = 1e-6 * balanced.norm();
    let mut growth = ev
        .iter()
        .filter(|mu| mu.norm() >= tiny)
        .map(|mu| q(*mu))
        .fold(f64::NEG_INFINITY, f64::max);
    if ev.iter().any(|mu| mu.norm() < tiny) {
        // the small ones from D⁻¹ (overlapping the direct ones by 2×, so none is missed
        // at the threshold); a singular D has μ = 0: ρ = 1
        let small = match inverse(deviation) {
            None => 0.0,
            Some(inverse) => eigenvalues(&inverse)
                .ok_or(failed)?
                .iter()
                .map(|nu| nu.inv())
                .filter(|mu| mu.norm() < 2.0 * tiny)
                .map(q)
                .fold(f64::NEG_INFINITY, f64::max),
        };
        growth = growth.max(small);
    }
    Ok(Growth(growth))
}

/// How one period of a linear map grows its slowest mode: q = ρ² − 1, ρ its spectral
/// radius, computed from the eigenvalues μ of M − I as max (2 Re μ + |μ|²), so that at a
/// short period, where ρ is 1 − (a tiny number), both the verdict (q < 0) and the rate
/// −ln ρ / T = −ln(1 + q) / (2T) keep their precision. NaN when not evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Growth(f64);

impl Growth {
    const UNKNOWN: Growth = Growth(f64::NAN);

    /// ρ.
    fn radius(self) -> f64 {
        (1.0 + self.q()).sqrt()
    }

    /// −ln ρ / period.
    fn rate(self, period: f64) -> f64 {
        -0.5 * self.q().ln_1p() / period
    }

    /// q, at least −1 (below only by rounding), NaN when not evaluated.
    fn q(self) -> f64 {
        if self.0 < -1.0 { -1.0 } else { self.0 }
    }

    /// "stable" (ρ < 1), "unstable" (ρ ≥ 1) or "unknown" (not evaluated).
    fn verdict(self) -> &'static str {
        if self.0 < 0.0 {
            "stable"
        } else if self.0 >= 0.0 {
            "unstable"
        } else {
            "unknown"
        }
    }

    /// ρ ≥ 1, or not evaluated.
    fn unstable(self) -> bool {
        self.verdict() != "stable"
    }
}

/// Why a delay `tau` of many periods `period` (of the messages or the controller) is not
/// evaluated: the messages held in memory would make `dim` states.
fn too_many(tau: f64, period: f64, of: &str, dim: usize) -> String {
    format!(
        "the delay {tau} s is {:.0} {of} periods: the messages in memory would make {dim} states, above the {MAX_AUGMENTED} the theory evaluates",
        tau / period
    )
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
    let split = (states <= MAX_THEORY_STATES && schedule.is_none())
        .then(|| Split::new(cl, x_star))
        .transpose()
        .unwrap_or_else(|why| {
            notes.push(format!("not evaluated: {why}"));
            None
        });
    let (ts, tau) = setting(sampling, &mut notes);
    let controller = sampling.controller.map(|c| (c.period, c.method));
    let config = Config {
        messages: (ts, tau),
        controller,
    };
    let growth = match split.as_ref().map(|s| s.growth(config)) {
        Some(Ok(growth)) => growth,
        Some(Err(why)) => {
            notes.push(format!("not evaluated: {why}"));
            Growth::UNKNOWN
        }
        None => Growth::UNKNOWN,
    };
    let mut report = SampledReport {
        message_period: sampling.network.as_ref().map(|n| n.period),
        delay: sampling.network.as_ref().map(|_| tau),
        control_period: controller.map(|c| c.0),
        control_method: controller.map(|c| c.1.name()),
        spectral_radius: growth.radius(),
        rate: growth.rate(config.period()),
        max_message_period: None,
        max_delay: None,
        max_control_period: None,
        verdict: growth.verdict(),
        notes,
        limits: None,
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
        if states > MAX_LIMIT_STATES {
            report.notes.push(format!(
                "limits not searched: {states} states, above the {MAX_LIMIT_STATES} the scans evaluate (each scan takes 30 to 100 period maps, every one a matrix exponential of twice the states and an eigenvalue problem of up to {MAX_AUGMENTED}; at this size they would take minutes)"
            ));
        } else {
            search_limits(split, config, &mut report);
        }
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

/// The three searches of `check --limits` from `config` into `report`: the stable message
/// periods (no delay, continuous controller), delays (at the configured period) and, with a
/// digital controller, controller periods (sending at every sample), each over the whole grid.
fn search_limits(split: &Split, config: Config, report: &mut SampledReport) {
    let (ts, _) = config.messages;
    let search = |name: &str, notes: &mut Vec<String>, at: &dyn Fn(f64) -> Config| {
        let found = scan(&|v| split.growth(at(v)).ok());
        notes.push(format!("{name}: {}", found.describe()));
        found
    };
    let notes = &mut report.notes;
    let message_period = search("max_message_period", notes, &|v| Config {
        messages: (v, 0.0),
        controller: None,
    });
    let delay = search("max_delay", notes, &|v| Config {
        messages: (ts, v),
        controller: None,
    });
    let control_period = config.controller.map(|(_, method)| {
        search("max_control_period", notes, &|v| Config {
            messages: (v, 0.0),
            controller: Some((v, method)),
        })
    });
    report.max_message_period = message_period.first_limit();
    report.max_delay = delay.first_limit();
    report.max_control_period = control_period.as_ref().and_then(LimitScan::first_limit);
    report.limits = Some(Limits {
        message_period,
        delay,
        control_period,
    });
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
            .and_then(|g| Split::new(&g, x_star).and_then(|s| s.map(config)).ok());
        let g = (map.as_ref().and_then(|m| growth(m).ok())).unwrap_or(Growth::UNKNOWN);
        frozen.push(FrozenGraph {
            at: if j == 0 { 0.0 } else { schedule.times()[j - 1] },
            edges: graph.edge_count(),
            strongly_connected: graph.check_strongly_connected().is_ok(),
            spectral_radius: g.radius(),
            verdict: g.verdict(),
        });
        maps.push(map);
    }
    report.schedule = Some(frozen);
    let ts = config.period();
    let on_grid = |t: f64| ((t / ts).round() - t / ts).abs() <= 1e-9 * (t / ts).max(1.0);
    let (g, period) = match schedule.repeat() {
        None => {
            report
                .notes
                .push("the schedule does not repeat: its last graph stays and decides".into());
            let last = maps.last().and_then(|m| m.as_ref());
            (last.and_then(|m| growth(m).ok()), ts)
        }
        Some(p) if on_grid(p) && schedule.times().iter().all(|&t| on_grid(t)) => {
            if config.controller.is_some() || config.messages.1 > 0.0 {
                report.notes.push(
                    "a message held across a stretch off the graph is taken as fresh (exact for a continuous controller with no delay)"
                        .into(),
                );
            }
            let product = schedule_map(&maps, schedule.times(), p, ts);
            (product.as_ref().and_then(|m| growth(m).ok()), p)
        }
        Some(_) => {
            report.notes.push(format!(
                "the switching times are not on the message grid (multiples of T_s = {ts}): the schedule's map is not evaluated"
            ));
            (None, ts)
        }
    };
    let g = g.unwrap_or(Growth::UNKNOWN);
    report.spectral_radius = g.radius();
    report.rate = g.rate(period);
    report.verdict = g.verdict();
    if schedule.repeat().is_some() && g.0.is_finite() {
        report
            .notes
            .push(format!("the period map is one schedule period, {period} s"));
    }
}

/// The map of one schedule period P: the product of the frozen graphs' maps, each to the
/// power of its message periods between the switching times (all on the grid of T_s = `ts`);
/// None when a graph's map is unknown.
fn schedule_map(
    maps: &[Option<DMatrix<f64>>],
    times: &[f64],
    p: f64,
    ts: f64,
) -> Option<DMatrix<f64>> {
    let mut bounds: Vec<usize> = times.iter().map(|t| (t / ts).round() as usize).collect();
    bounds.insert(0, 0);
    bounds.push((p / ts).round() as usize);
    let mut product: Option<DMatrix<f64>> = None;
    for (map, run) in maps.iter().zip(bounds.windows(2)) {
        let power = power(map.as_ref()?, run[1] - run[0]);
        product = Some(match product {
            None => power,
            Some(before) => compose(&power, &before),
        });
    }
    product
}

/// (I + a)(I + b) − I = a + b + a b: two maps composed (b first), as deviations.
fn compose(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    a + b + a * b
}

/// (I + D)^k − I by squaring (k ≥ 0), D a map's deviation from the identity.
fn power(map: &DMatrix<f64>, mut k: usize) -> DMatrix<f64> {
    let mut result = DMatrix::zeros(map.nrows(), map.ncols());
    let mut base = map.clone();
    while k > 0 {
        if k & 1 == 1 {
            result = compose(&base, &result);
        }
        k >>= 1;
        if k > 0 {
            base = compose(&base, &base);
        }
    }
    result
}

/// What `check --limits` found on each of its scans (the `limits` key of the sampled report).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Limits {
    /// Message periods T_s, no delay, continuous controller.
    pub message_period: LimitScan,
    /// Delays τ at the configured message period, continuous controller.
    pub delay: LimitScan,
    /// Controller periods T_c with messages at every sample (with a digital controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control_period: Option<LimitScan>,
}

/// One scan of a limit over the grid from [`LIMIT_SHORTEST`] doubling up to [`LIMIT_BOUND`]:
/// every stable interval found, each change of verdict between grid points refined by
/// bisection to 10⁻⁴ relative (an edge is the first value of the new verdict).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LimitScan {
    /// The stable intervals [from, to], in s. The first starts at `shortest` when the loop is
    /// stable there, the last ends at `evaluated_to` when it is stable there: those ends are
    /// where the scan started or stopped, not limits.
    pub stable: Vec<[f64; 2]>,
    /// The shortest value tried.
    pub shortest: f64,
    /// The largest value evaluated: [`LIMIT_BOUND`], or where the theory stopped evaluating.
    pub evaluated_to: f64,
    /// Stable at the shortest value tried.
    pub stable_at_shortest: bool,
    /// Stable at `evaluated_to`.
    pub stable_at_end: bool,
    /// The scan reached [`LIMIT_BOUND`] (false: beyond `evaluated_to` the map is not
    /// evaluated; the notes say why).
    pub reached_bound: bool,
}

/// The shortest period or delay the limit scans try, in seconds.
pub const LIMIT_SHORTEST: f64 = 1e-6;

impl LimitScan {
    /// The end of the first stable interval where the loop turns unstable (the `max_*` keys):
    /// none when no interval ends inside the scan.
    pub fn first_limit(&self) -> Option<f64> {
        let [_, to] = *self.stable.first()?;
        (!self.stable_at_end || self.stable.len() > 1).then_some(to)
    }

    /// The scan in words, for the notes and the text report.
    pub fn describe(&self) -> String {
        let intervals: Vec<String> = self
            .stable
            .iter()
            .map(|[a, b]| format!("[{}, {}]", short(*a), short(*b)))
            .collect();
        let end = match self.reached_bound {
            true => "the bound".to_string(),
            false => format!(
                "{} s, beyond which the map is not evaluated",
                short(self.evaluated_to)
            ),
        };
        match (self.stable.is_empty(), self.stable_at_shortest) {
            (true, _) => format!(
                "unstable already at {} s, the shortest tried, and at every value tried up to {end}",
                short(self.shortest)
            ),
            (false, true) if self.stable.len() == 1 && self.stable_at_end => {
                format!("none up to {end}: stable on all of {} s", intervals[0])
            }
            (false, at_shortest) => format!(
                "{}stable on {} s (scanned from {} s up to {end})",
                if at_shortest {
                    String::new()
                } else {
                    format!(
                        "unstable already at {} s, the shortest tried; ",
                        short(self.shortest)
                    )
                },
                intervals.join(", "),
                short(self.shortest),
            ),
        }
    }
}

/// A period or delay for the words of a scan: four significant digits.
fn short(v: f64) -> String {
    format!("{v:.4e}")
}

/// Scans `growth` over the grid from [`LIMIT_SHORTEST`] doubling up to [`LIMIT_BOUND`], each
/// change of verdict refined by bisection to 10⁻⁴ relative; stops where `growth` gives no
/// answer (None: the theory does not evaluate the map there).
fn scan(growth: &dyn Fn(f64) -> Option<Growth>) -> LimitScan {
    let stable = |v: f64| growth(v).map(|g| !g.unstable());
    let mut found = LimitScan {
        stable: Vec::new(),
        shortest: LIMIT_SHORTEST,
        evaluated_to: LIMIT_SHORTEST,
        stable_at_shortest: false,
        stable_at_end: false,
        reached_bound: false,
    };
    let mut open: Option<f64> = None;
    let mut prev: Option<(f64, bool)> = None;
    let mut v = LIMIT_SHORTEST;
    while let Some(now) = stable(v) {
        match prev {
            None => {
                found.stable_at_shortest = now;
                if now {
                    open = Some(v);
                }
            }
            Some((before, was)) if was != now => {
                let Some(edge) = bisect(before, v, was, &stable) else {
                    break;
                };
                match open.take() {
                    Some(from) => found.stable.push([from, edge]),
                    None => open = Some(edge),
                }
            }
            Some(_) => {}
        }
        prev = Some((v, now));
        found.evaluated_to = v;
        found.stable_at_end = now;
        if v >= LIMIT_BOUND {
            found.reached_bound = true;
            break;
        }
        v = (v * 2.0).min(LIMIT_BOUND);
    }
    if let Some(from) = open {
        found.stable.push([from, found.evaluated_to]);
    }
    found
}

/// The first value of the verdict opposite to `lo`'s (`was`) between `lo` and `hi`, to 10⁻⁴
/// relative; None when the theory stops answering in between.
fn bisect(
    mut lo: f64,
    mut hi: f64,
    was: bool,
    stable: &dyn Fn(f64) -> Option<bool>,
) -> Option<f64> {
    while (hi - lo) > 1e-4 * hi {
        let mid = 0.5 * (lo + hi);
        if stable(mid)? == was {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi)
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

    /// A loop stable on two windows, unstable at the shortest period tried: the scan finds
    /// both windows, their edges to 10⁻⁴ relative, and keeps "unstable at the shortest" apart
    /// from "stable up to the bound"; a theory that stops answering ends the scan there.
    #[test]
    fn the_scan_reports_every_stable_interval() {
        let windows = [(3e-5, 2e-3), (0.3, 20.0)];
        let stable_at = |v: f64| windows.iter().any(|(a, b)| (*a..*b).contains(&v));
        let growth = |v: f64| Some(Growth(if stable_at(v) { -1e-3 } else { 1e-3 }));
        let found = scan(&growth);
        assert!(!found.stable_at_shortest && found.stable_at_end && found.reached_bound);
        assert_eq!(found.stable.len(), 2, "{found:?}");
        let [[a, b], [c, d]] = [found.stable[0], found.stable[1]];
        for (got, want) in [(a, 3e-5), (b, 2e-3), (c, 0.3)] {
            assert!((got - want).abs() <= 2e-4 * want, "{got} against {want}");
        }
        assert_eq!(d, LIMIT_BOUND);
        assert_eq!(found.first_limit(), Some(b));
        assert!(
            found.describe().starts_with("unstable already at"),
            "{}",
            found.describe()
        );

        let cut = |v: f64| (v < 1e-2).then_some(Growth(-1.0));
        let found = scan(&cut);
        assert!(found.stable_at_shortest && found.stable_at_end && !found.reached_bound);
        assert_eq!(found.first_limit(), None);
        assert!(
            found.evaluated_to < 1e-2 && found.evaluated_to > 5e-3,
            "{found:?}"
        );

        let never = scan(&|_| Some(Growth(0.5)));
        assert!(never.stable.is_empty() && never.reached_bound && never.first_limit().is_none());
    }

    /// At a short period the verdict and the rate keep their precision: the map I + T·J of a
    /// stable J is stable with rate −max Re λ(J), where forming I + T·J itself would round.
    #[test]
    fn a_map_near_the_identity_keeps_its_rate() {
        let t = 1e-9;
        // J = [[−0.5, 3], [0, −2]] and one message slot that copies the first state
        let j = DMatrix::from_row_slice(2, 2, &[-0.5, 3.0, 0.0, -2.0]);
        let mut d = DMatrix::zeros(3, 3);
        d.view_mut((0, 0), (2, 2)).copy_from(&(&j * t));
        d[(2, 0)] = 1.0;
        d[(2, 2)] = -1.0;
        let g = growth(&d).unwrap();
        assert_eq!(g.verdict(), "stable");
        assert!((g.rate(t) - 0.5).abs() < 1e-6, "{}", g.rate(t));
    }
    /// The flow block by block equals the one exponential of the whole matrix (the oracle)
    /// on a matrix of three blocks whose coordinates interleave, one of them a single
    /// coordinate, and the components are found whatever the order of the coordinates.
    #[test]
    fn the_flow_by_blocks_equals_the_whole_exponential() {
        let n = 9;
        let block = |k: usize| [0, 1, 0, 2, 1, 0, 1, 0, 1][k];
        let a = DMatrix::from_fn(n, n, |i, j| {
            let same = block(i) == block(j) && block(i) != 2;
            if same {
                ((i * 7 + j * 3) % 11) as f64 / 3.0 - 2.0
            } else if i == j {
                -1.5
            } else {
                0.0
            }
        });
        let blocks = components(&a);
        assert_eq!(
            blocks,
            vec![vec![0, 2, 5, 7], vec![1, 4, 6, 8], vec![3]],
            "{a}"
        );
        for t in [1e-6, 0.3, 2.0] {
            let (d, g) = flow(&a, t);
            let (dd, gd) = dense_flow(&a, t);
            let err = (&d - &dd).norm().max((&g - &gd).norm());
            assert!(err <= 1e-12 * (1.0 + dd.norm()), "t = {t}: {err}");
            assert!(d.norm() > 0.0 && g.norm() > 0.0);
        }
    }
}
