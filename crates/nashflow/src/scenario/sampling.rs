//! `[network]` and `[controller]`: validated into the message model and the digital
//! controller of module [`crate::sampled`]; drawn phases are resolved into one per player.

use super::ScenarioError;
use super::context::{Collector, Ctx};
use super::draw;
use super::spec::*;
use crate::graph::Digraph;
use crate::sampled::{
    ControlMethod, Controller, Delay, Loss, Network, Phase, Sampling, Schedule, ScheduleError,
};

/// The most message values a run may hold at once: what every receiver holds (|E|·(N + 1)·m)
/// plus what can be in flight (N messages per period of the longest delay, (N + 1)·m each),
/// 800 MB of f64; more is refused before the run starts.
pub const MAX_MESSAGE_VALUES: u64 = 100_000_000;

/// Validates both sections (every error at once) for N players on `graph` (`[graph]`, when it
/// could be built); drawn phases and the schedule's generators are written back into `spec`
/// as lists.
pub(super) fn build(
    cx: &Ctx<'_>,
    spec: &mut ScenarioFile,
    n: usize,
    graph: Option<&Digraph>,
) -> Result<Sampling, ScenarioError> {
    let mut found = Collector::default();
    let controller = spec
        .controller
        .as_ref()
        .and_then(|c| found.take(controller(cx, c)));
    let network = match spec.network.as_mut() {
        Some(net) => found.take(network(cx, net, n, graph)),
        None => None,
    };
    found.finish()?;
    if let (Some(net), Some(c)) = (&network, &controller) {
        let ratio = net.period / c.period;
        let every = crate::sampled::samples_per_message(net.period, c.period) as f64;
        if (ratio - every).abs() > 1e-9 * ratio.max(1.0) {
            return Err(cx.err(
                "network.period",
                format!(
                    "{} is not a multiple of controller.period = {}: a digital controller sends at its samples",
                    net.period, c.period
                ),
            ));
        }
    }
    Ok(Sampling {
        network,
        controller,
    })
}

/// Refuses message traffic above [`MAX_MESSAGE_VALUES`] for a graph of `edges` edges, N
/// players and dimension m, over `t_end`.
pub(super) fn check_traffic(
    cx: &Ctx<'_>,
    sampling: &Sampling,
    edges: usize,
    n: usize,
    m: usize,
    t_end: f64,
) -> Result<(), ScenarioError> {
    if sampling.is_continuous() {
        return Ok(());
    }
    let width = (n as f64 + 1.0) * m as f64;
    let held = edges as f64 * width;
    let (period, longest) = match &sampling.network {
        Some(net) => (net.period, net.delay.longest()),
        None => (sampling.controller.map_or(1.0, |c| c.period), 0.0),
    };
    let flying = n as f64 * (longest.min(t_end) / period + 1.0).ceil() * width;
    let total = held + flying;
    if total > MAX_MESSAGE_VALUES as f64 {
        let key = if sampling.network.is_some() {
            "network.delay"
        } else {
            "controller.period"
        };
        return Err(cx.err(
            key,
            format!(
                "the messages held and in flight would take {total:.3e} values ((N + 1)·m = {width} each), above the limit of {MAX_MESSAGE_VALUES}"
            ),
        ));
    }
    Ok(())
}

/// The most events a run may have (each player's samples, sends and arrivals, and the
/// topology's switches); more is refused before the run starts, as no run that long ends.
pub const MAX_EVENTS: f64 = 1e9;

/// Refuses a run of more than [`MAX_EVENTS`] events over `t_end` for N players on a graph of
/// `edges` edges, naming the keys that set their count.
pub(super) fn check_events(
    cx: &Ctx<'_>,
    sampling: &Sampling,
    (edges, n): (usize, usize),
    t_end: f64,
) -> Result<(), ScenarioError> {
    let over = |period: f64| (t_end / period).floor() + 1.0;
    let mut counts: Vec<(&str, &str, f64)> = Vec::new();
    if let Some(c) = &sampling.controller {
        counts.push(("controller.period", "samples", n as f64 * over(c.period)));
    }
    // a digital controller without [network] sends at every sample
    let sends = match (&sampling.network, &sampling.controller) {
        (Some(net), _) => Some(("network.period", net.period)),
        (None, Some(c)) => Some(("controller.period", c.period)),
        (None, None) => None,
    };
    if let Some((key, period)) = sends {
        let sent = (n + edges) as f64 * over(period);
        counts.push((key, "sends and arrivals", sent));
    }
    if let Some(schedule) = sampling
        .network
        .as_ref()
        .and_then(|net| net.schedule.as_ref())
    {
        let switches = schedule.count_until(t_end) as f64;
        counts.push(("network.schedule", "switches", switches));
    }
    let total: f64 = counts.iter().map(|(_, _, c)| c).sum();
    if total <= MAX_EVENTS {
        return Ok(());
    }
    let (key, _, _) = counts
        .iter()
        .copied()
        .fold(("", "", -1.0), |a, b| if b.2 > a.2 { b } else { a });
    let parts: Vec<String> = counts
        .iter()
        .map(|(k, what, c)| format!("{c:.3e} {what} by {k}"))
        .collect();
    Err(cx.err(
        key,
        format!(
            "the run would have {total:.3e} events over simulation.t_end = {t_end} ({}), above the limit of {MAX_EVENTS:e}: lengthen the period or shorten the run",
            parts.join(", ")
        ),
    ))
}

/// Refuses a quantisation step `network.quantise` that cannot represent the state's scale:
/// a transmitted value v is sent as round(v/q)·q, so every |v| up to the divergence bound
/// must give a finite v/q (a subnormal q, or one below bound/f64::MAX, makes it infinite).
pub(super) fn check_quantise(
    cx: &Ctx<'_>,
    sim: &crate::sim::SimConfig,
) -> Result<(), ScenarioError> {
    let Some(q) = sim.sampling.network.as_ref().and_then(|n| n.quantise) else {
        return Ok(());
    };
    let bound = sim.divergence_bound;
    let least = (bound / f64::MAX).max(f64::MIN_POSITIVE);
    if q >= least && (bound / q).is_finite() {
        return Ok(());
    }
    Err(cx.err(
        "network.quantise",
        format!(
            "{q:e} cannot represent the state's scale: values up to simulation.divergence_bound = {bound:e} would be sent as infinitely many steps; use a step of at least {least:e}"
        ),
    ))
}

fn controller(cx: &Ctx<'_>, spec: &ControllerSpec) -> Result<Controller, ScenarioError> {
    let mut found = Collector::default();
    let period = found.take(positive(cx, "controller.period", spec.period));
    let method = match spec.method.as_str() {
        "euler" => Some(ControlMethod::Euler),
        "exact" => Some(ControlMethod::Exact),
        other => {
            found.push(cx.err(
                "controller.method",
                format!("unknown method {other:?}: expected \"euler\" (one forward-Euler step per period, what an embedded loop runs) or \"exact\" (the controller's ODE integrated over the period)"),
            ));
            None
        }
    };
    found.finish()?;
    Ok(Controller {
        period: period.expect("checked"),
        method: method.expect("checked"),
    })
}

fn network(
    cx: &Ctx<'_>,
    spec: &mut NetworkSpec,
    n: usize,
    graph: Option<&Digraph>,
) -> Result<Network, ScenarioError> {
    let mut found = Collector::default();
    let schedule = found.take(schedule(cx, spec, n, graph)).flatten();
    let period = found.take(positive(cx, "network.period", spec.period));
    let phase = period.and_then(|ts| found.take(phase(cx, &mut spec.phase, ts, n)));
    let delay = found.take(delay(cx, spec.delay.as_ref()));
    let loss = found.take(loss(cx, spec.loss.as_ref()));
    let noise = match &spec.noise {
        Some(noise) if noise.std < 0.0 => {
            found.push(cx.err("network.noise.std", format!("{} must be ≥ 0", noise.std)));
            None
        }
        noise => noise.as_ref().map(|n| (n.std, n.seed)),
    };
    if let Some(q) = spec.quantise {
        found.take(positive(cx, "network.quantise", q));
    }
    found.finish()?;
    Ok(Network {
        period: period.expect("checked"),
        phase: phase.expect("checked"),
        delay: delay.expect("checked"),
        loss: loss.expect("checked"),
        noise,
        quantise: spec.quantise,
        schedule,
    })
}

/// `network.schedule` and `network.schedule_period` on `[graph]` (`None` without a schedule,
/// or when `[graph]` was refused: its error is reported already).
fn schedule(
    cx: &Ctx<'_>,
    spec: &mut NetworkSpec,
    n: usize,
    first: Option<&Digraph>,
) -> Result<Option<Schedule>, ScenarioError> {
    const KEY: &str = "network.schedule";
    if spec.schedule.as_ref().is_some_and(Vec::is_empty) && spec.schedule_period.is_some() {
        return Err(cx.err(
            "network.schedule_period",
            "repeats an empty network.schedule: there is nothing to repeat",
        ));
    }
    let Some(entries) = spec.schedule.as_mut() else {
        return match spec.schedule_period {
            Some(_) => Err(cx.err(
                "network.schedule_period",
                "is given without network.schedule: there is nothing to repeat",
            )),
            None => Ok(None),
        };
    };
    if entries.len() > MAX_SWITCHES {
        return Err(cx.err(
            KEY,
            format!(
                "has {} entries, above the limit of {MAX_SWITCHES}",
                entries.len()
            ),
        ));
    }
    let mut found = Collector::default();
    let mut switches = Vec::with_capacity(entries.len());
    let mut edges = first.map_or(0, Digraph::edge_count);
    for (j, entry) in entries.iter_mut().enumerate() {
        let key = format!("{KEY}[{}]", j + 1);
        // generators make up to MAX_EDGES each: bound what the schedule holds in all
        if edges > crate::graph::generate::MAX_EDGES {
            found.push(cx.err(
                &key,
                format!(
                    "the schedule's graphs so far have {edges} edges in all, above the limit of {}",
                    crate::graph::generate::MAX_EDGES
                ),
            ));
            break;
        }
        let mut graph = GraphSpec {
            nodes: n as i64,
            generator: entry.generator.take(),
            edges: entry.edges.take(),
            adjacency: entry.adjacency.take(),
        };
        let built = found.take(super::graph::build_graph(cx, &key, &mut graph, n));
        (entry.edges, entry.adjacency) = (graph.edges, graph.adjacency);
        if let Some(g) = built {
            edges += g.edge_count();
            switches.push((entry.at, g));
        }
    }
    found.finish()?;
    let Some(first) = first else {
        return Ok(None);
    };
    Schedule::new(first.clone(), switches, spec.schedule_period)
        .map(Some)
        .map_err(|e| {
            let key = match &e {
                ScheduleError::Time { index, .. } => format!("{KEY}[{index}].at"),
                ScheduleError::Repeat(_) => "network.schedule_period".to_string(),
                _ => KEY.to_string(),
            };
            cx.caused(key, e)
        })
}

/// The most entries `network.schedule` may have.
pub const MAX_SWITCHES: usize = 10_000;

fn phase(
    cx: &Ctx<'_>,
    spec: &mut Option<PhaseSpec>,
    period: f64,
    n: usize,
) -> Result<Phase, ScenarioError> {
    const KEY: &str = "network.phase";
    let phases = match spec {
        None => return Ok(Phase::Aligned),
        Some(PhaseSpec::Named(name)) => {
            return match name.as_str() {
                "aligned" => Ok(Phase::Aligned),
                "staggered" => Ok(Phase::Staggered),
                other => Err(cx.err(
                    KEY,
                    format!("unknown phase {other:?}: expected \"aligned\", \"staggered\", one phase per player, or {{ uniform = [lo, hi], seed }}"),
                )),
            };
        }
        Some(PhaseSpec::Drawn(d)) => {
            let [lo, hi] = d.uniform;
            if !(0.0 <= lo && hi <= period) {
                return Err(cx.err(
                    format!("{KEY}.uniform"),
                    format!("[{lo}, {hi}] must lie within [0, network.period = {period}]"),
                ));
            }
            draw::sample(cx.file, KEY, d, n)?
        }
        Some(PhaseSpec::List(list)) => {
            if list.len() != n {
                return Err(cx.err(
                    KEY,
                    format!("has {} phases, expected {n} (one per player)", list.len()),
                ));
            }
            if let Some(k) = list.iter().position(|p| !(0.0..=period).contains(p)) {
                return Err(cx.err(
                    format!("{KEY}[{}]", k + 1),
                    format!("{} must lie within [0, network.period = {period}]", list[k]),
                ));
            }
            list.clone()
        }
    };
    *spec = Some(PhaseSpec::List(phases.clone()));
    Ok(Phase::Given(phases))
}

fn delay(cx: &Ctx<'_>, spec: Option<&DelaySpec>) -> Result<Delay, ScenarioError> {
    match spec {
        None => Ok(Delay::Constant(0.0)),
        Some(DelaySpec::Fixed(tau)) if *tau >= 0.0 => Ok(Delay::Constant(*tau)),
        Some(DelaySpec::Fixed(tau)) => {
            Err(cx.err("network.delay", format!("{tau} must be ≥ 0 (seconds)")))
        }
        Some(DelaySpec::Drawn(d)) => {
            let [lo, hi] = d.uniform;
            if !(0.0 <= lo && lo <= hi) {
                return Err(cx.err(
                    "network.delay.uniform",
                    format!("[{lo}, {hi}] must have 0 ≤ lo ≤ hi"),
                ));
            }
            Ok(Delay::Uniform {
                lo,
                hi,
                seed: d.seed,
            })
        }
    }
}

fn loss(cx: &Ctx<'_>, spec: Option<&LossSpec>) -> Result<Loss, ScenarioError> {
    let probability = |key: &str, p: f64| {
        if (0.0..=1.0).contains(&p) {
            Ok(p)
        } else {
            Err(cx.err(key, format!("{p} is not a probability: must be in [0, 1]")))
        }
    };
    match spec {
        None => Ok(Loss::None),
        Some(LossSpec::Bernoulli { p, seed }) => Ok(Loss::Bernoulli {
            p: probability("network.loss.p", *p)?,
            seed: *seed,
        }),
        Some(LossSpec::Gilbert { gilbert, seed }) => {
            let mut found = Collector::default();
            let p_bad = found.take(probability("network.loss.gilbert.p_bad", gilbert.p_bad));
            let p_good = found.take(probability("network.loss.gilbert.p_good", gilbert.p_good));
            let loss_bad = found.take(probability(
                "network.loss.gilbert.loss_bad",
                gilbert.loss_bad,
            ));
            found.finish()?;
            Ok(Loss::Gilbert {
                p_bad: p_bad.expect("checked"),
                p_good: p_good.expect("checked"),
                loss_bad: loss_bad.expect("checked"),
                seed: *seed,
            })
        }
    }
}

fn positive(cx: &Ctx<'_>, key: &str, value: f64) -> Result<f64, ScenarioError> {
    if value > 0.0 && value.is_finite() {
        Ok(value)
    } else {
        Err(cx.err(key, format!("{value} must be > 0")))
    }
}
