//! The run from the agents' traces: the closed-loop state at each grid time every agent
//! reached, rebuilt from their own states ([`nashflow::sim::Scatter`]) and measured by the
//! same recorder as an in-process run, with the network's and the controller's counters
//! summed over the agents.

use super::folder::RunFolder;
use super::{LaunchError, io};
use crate::trace::{CheckpointFile, RowLog, Trace};
use nashflow::graph::{Digraph, Player};
use nashflow::sampled::{ControllerStats, NetworkStats};
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, Recorder, SimResult, StopReason};
use nashflow::solve::SolverStats;
use std::path::Path;
use std::time::Instant;

/// Every agent's trace from `folder`: an agent killed for good (`away`) ends at its last
/// checkpoint; after the run was `stopped` (interrupted, or stopped after an agent's own run
/// ended early) an agent that wrote nothing left an empty trace.
pub(super) fn traces(
    problem: &Problem,
    folder: &RunFolder,
    away: &[bool],
    stopped: bool,
) -> Result<Vec<Trace>, LaunchError> {
    let len = |_| own_len(problem);
    (0..away.len())
        .map(|k| match away[k] {
            // an interrupted agent that had not written its trace yet left nothing
            false if stopped && !folder.trace(k).exists() => Ok(Trace::default()),
            false => Trace::read(&folder.trace(k)).map_err(io("reading an agent's trace")),
            true => dead_trace(&folder.trace(k), len(k))
                .map_err(io("reading a killed agent's checkpoint")),
        })
        .collect()
}

/// The length of an agent's own state (a row of its trace): plant, y_i, x̂^i, observer.
pub(super) fn own_len(problem: &Problem) -> usize {
    let controller = (problem.sim().sampling.controller).expect("agents run a controller");
    let (solver, initial) = (&problem.sim().solver, problem.initial());
    let cl = problem.closed_loop();
    DigitalPlayer::new(cl, Player::new(0), controller, solver, initial)
        .state()
        .len()
}

/// The run from the agents' traces: the closed-loop state at each grid time every agent
/// reached, measured as in process; `away` marks the agents killed for good.
pub fn assemble(problem: &Problem, x_star: &[f64], traces: &[Trace], away: &[bool]) -> SimResult {
    let started = Instant::now();
    let cl = problem.closed_loop();
    let config = problem.sim();
    let layout = *cl.layout();
    let controller = config.sampling.controller.expect("agents run a controller");
    let initial = problem.initial();
    let scatters: Vec<_> = Player::all(layout.players())
        .map(|i| DigitalPlayer::new(cl, i, controller, &config.solver, initial))
        .collect();
    let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
    let rows = traces.iter().map(|t| t.times.len()).min().unwrap_or(0);
    let mut state = initial.to_vec();
    for j in 0..rows {
        for (p, trace) in scatters.iter().zip(traces) {
            let len = p.state().len();
            p.scatter()
                .write(&trace.rows[j * len..(j + 1) * len], &mut state);
        }
        recorder.record(traces[0].times[j], &state);
    }
    let t = if rows > 0 {
        traces[0].times[rows - 1]
    } else {
        0.0
    };
    // an agent's own early stop (diverged, …) first: the others were stopped after it
    let own = traces.iter().find_map(|tr| tr.reason.clone());
    let stop = match traces
        .iter()
        .zip(away)
        .find_map(|(tr, &away)| tr.stopped.as_ref().map(|s| (tr.player, s, away)))
    {
        _ if own.is_some() => own.unwrap_or(StopReason::Finished),
        Some((player, why, true)) => StopReason::AgentLost {
            t,
            player: player as usize,
            why: why.clone(),
        },
        Some((player, why, false)) => StopReason::SolverFailed {
            t,
            message: format!("agent {player} stopped: {why}"),
        },
        None => StopReason::Finished,
    };
    let mut result = recorder.finish(
        state,
        stop,
        config.solver.method,
        solver_stats(traces),
        traces
            .iter()
            .map(|t| t.wall_seconds)
            .fold(0.0, f64::max)
            .max(started.elapsed().as_secs_f64()),
    );
    let plan = config
        .sampling
        .send_plan()
        .expect("agents run a controller");
    let window = in_flight_window(plan.network.delay.longest(), plan.network.period);
    result.network = Some(network_stats(cl.graph(), traces, window));
    result.controller = Some(ControllerStats {
        period: controller.period,
        method: controller.method.name(),
        samples: traces.iter().map(|tr| tr.samples).max().unwrap_or(0),
    });
    result
}

/// The agents' integrator counters, summed.
fn solver_stats(traces: &[Trace]) -> SolverStats {
    let mut stats = SolverStats::default();
    for tr in traces {
        stats.steps += tr.solver[0] as usize;
        stats.rejected_steps += tr.solver[1] as usize;
        stats.rhs_evaluations += tr.solver[2] as usize;
        stats.jacobian_evaluations += tr.solver[3] as usize;
        stats.jvp_evaluations += tr.solver[4] as usize;
    }
    stats
}

/// The most messages one link can still carry when a run ends: those sent within the longest
/// delay of the end, one per message period, and the last one sent.
fn in_flight_window(longest_delay: f64, period: f64) -> u64 {
    (longest_delay / period).ceil().min(1e9) as u64 + 1
}

/// What the network carried, from the agents' counters on `graph`: each message sent once
/// per out-neighbour; of what is neither delivered nor lost, at most `window` per link is
/// still in flight ([`in_flight_window`]) and the rest never arrived.
fn network_stats(graph: &Digraph, traces: &[Trace], window: u64) -> NetworkStats {
    let sent: u64 = traces
        .iter()
        .map(|tr| {
            let out = graph
                .edges()
                .filter(|e| e.from.index() + 1 == tr.player as usize);
            tr.sent * out.count() as u64
        })
        .sum();
    let delivered: u64 = traces.iter().map(|tr| tr.received + tr.stale).sum();
    let lost: u64 = traces.iter().map(|tr| tr.lost).sum();
    let (age_sum, age_count) = traces
        .iter()
        .fold((0.0, 0u64), |(s, n), tr| (s + tr.age_sum, n + tr.age_count));
    let missing = sent.saturating_sub(delivered + lost);
    let in_flight = missing.min(window.saturating_mul(graph.edge_count() as u64));
    NetworkStats {
        messages_sent: sent,
        delivered,
        lost,
        in_flight,
        undelivered: missing - in_flight,
        stale: traces.iter().map(|tr| tr.stale).sum(),
        mean_age: if age_count > 0 {
            age_sum / age_count as f64
        } else {
            0.0
        },
        max_age: traces.iter().map(|tr| tr.max_age).fold(0.0, f64::max),
        events: traces.iter().map(|tr| tr.samples).max().unwrap_or(0),
    }
}

/// The trace of an agent killed for good: its last checkpoint's counters and its row log up
/// to that checkpoint, marked stopped.
fn dead_trace(trace: &Path, len: usize) -> std::io::Result<Trace> {
    let ck = CheckpointFile::read(&trace.with_extension("ckpt"))?;
    let (_, times, rows) = RowLog::resume(&trace.with_extension("rows"), len, ck.t)?;
    let mut dead = ck.trace;
    (dead.times, dead.rows, dead.samples) = (times, rows, ck.player.samples);
    dead.stopped = Some(format!("killed after its sample at t = {}", ck.t));
    Ok(dead)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Of what neither arrived nor was lost, one window per link is in flight and the rest
    /// never arrived: 2 players sending 100 messages each on a 2-link ring, 50 delivered.
    #[test]
    fn messages_past_the_in_flight_window_are_undelivered() {
        let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)]).unwrap();
        let trace = |player| Trace {
            player,
            sent: 100,
            received: 20,
            stale: 5,
            ..Trace::default()
        };
        let traces = [trace(1), trace(2)];
        // a delay of 0.12 s at T_s = 0.05 s: 3 periods and the last message, 4 per link
        let window = in_flight_window(0.12, 0.05);
        assert_eq!(window, 4);
        let net = network_stats(&graph, &traces, window);
        assert_eq!((net.messages_sent, net.delivered), (200, 50));
        assert_eq!((net.in_flight, net.undelivered), (8, 142));
        let all = network_stats(&graph, &traces, 1000);
        assert_eq!((all.in_flight, all.undelivered), (150, 0));
    }
}
