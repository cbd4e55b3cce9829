//! An agent killed (SIGKILL) and started again from its checkpoint goes on where it was:
//! every one of its own states (plant, y_i, x̂^i, observer) is continuous across the restart,
//! under both laws. In lockstep nothing moves while it is down, so the run is the one it
//! would have been without the kill, to the last bit; on the wall clock its plant flows under
//! the held input meanwhile and its controller holds its states.

use nashflow::scenario::Problem;
use nashflow_agent::launch::{self, Kill, Launched, Options};
use nashflow_agent::trace::Trace;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// Example 2 under the state law (order 4) and Example 1 under the output law (order 2, with
/// its high-gain observer), each with a digital controller, to t = 12.
fn problem(which: &str) -> Problem {
    let (scenario, period) = match which {
        "state" => ("scenarios/paper-example2-state.toml", "0.01"),
        _ => ("scenarios/paper-example1-output.toml", "0.005"),
    };
    let sets = [
        format!("controller.period={period}"),
        "controller.method=\"exact\"".into(),
        format!("network.period={period}"),
        "simulation.t_end=12".into(),
        "simulation.samples=241".into(),
    ];
    Problem::load(&super::repo().join(scenario), &sets).unwrap()
}

fn launched(problem: &Problem, wall_speed: Option<f64>, kills: &[Kill]) -> Launched {
    let x_star = nashflow::report::equilibrium(problem).unwrap().x;
    let options = Options {
        wall_speed,
        kills,
        ..Options::default()
    };
    let exe = Path::new(env!("CARGO_BIN_EXE_nashflow-agent"));
    launch::launch(problem, &x_star, exe, &options, &AtomicBool::new(false)).unwrap()
}

/// Agent 3 killed at t = 4 and started again 1 later (a second of real time in lockstep).
const KILL: Kill = Kill {
    player: 3,
    at: 4.0,
    back: Some(1.0),
};

/// The largest step of state `c` between consecutive grid rows of `trace` whose times lie
/// in `[from, to]`.
fn largest_step(trace: &Trace, c: usize, (from, to): (f64, f64)) -> f64 {
    let len = trace.rows.len() / trace.times.len();
    let value = |j: usize| trace.rows[j * len + c];
    (1..trace.times.len())
        .filter(|&j| trace.times[j - 1] >= from && trace.times[j] <= to)
        .map(|j| (value(j) - value(j - 1)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn in_lockstep_a_killed_and_restarted_agent_gives_the_run_it_would_have_given() {
    for law in ["state", "output"] {
        let p = problem(law);
        let killed = launched(&p, None, &[KILL]);
        let plain = launched(&p, None, &[]);
        let back = &killed.traces[2].restarts;
        assert_eq!(back.len(), 1, "{law}: agent 3 restarted once: {back:?}");
        assert!((4.0..5.0).contains(&back[0]), "{law}: resumed at {back:?}");
        // every agent's every own state at every grid time, to the last bit
        for (k, (a, b)) in killed.traces.iter().zip(&plain.traces).enumerate() {
            assert_eq!(a.times, b.times, "{law}: agent {}", k + 1);
            assert_eq!(a.rows, b.rows, "{law}: agent {}'s own states", k + 1);
        }
        assert_eq!(killed.result.decisions, plain.result.decisions, "{law}");
        assert_eq!(killed.result.stop, plain.result.stop, "{law}");
    }
}

#[test]
fn on_the_wall_clock_a_restarted_agent_continues_from_its_checkpoint_with_no_jump() {
    // (law, n·m: the plant's states, first in an agent's own row, m: its decision's)
    for (law, plant, m) in [("state", 4, 1), ("output", 4, 2)] {
        let p = problem(law);
        let killed = launched(&p, Some(10.0), &[KILL]);
        let trace = &killed.traces[2];
        let back = trace.restarts.first().copied().expect("agent 3 restarted");
        // D = 1 after the kill, plus the new process's start-up, ×10 on this clock (more on a
        // loaded machine); before the end, so that the gap and the run after it show
        assert!((5.0..11.0).contains(&back), "{law}: resumed at {back}");
        assert_eq!(trace.times.len(), 241, "{law}: every grid time recorded");
        let len = trace.rows.len() / trace.times.len();
        let scale = |c: usize| {
            trace.rows[c..]
                .iter()
                .step_by(len)
                .fold(1.0, |m, v| v.abs().max(m))
        };
        // its decision x_i flows on across the kill and the restart, moving between grid
        // rows no further than in the second before the kill (a controller restarted from
        // zero sent x_3 from 126 to 4e5); its derivatives may kick when the controller meets
        // the plant that drifted under the held input, as any controller would
        for c in 0..m {
            let before = largest_step(trace, c, (KILL.at - 1.0, KILL.at));
            let across = largest_step(trace, c, (KILL.at, back + 0.2));
            assert!(
                across <= 10.0 * before + 1e-6 * scale(c),
                "{law}: state {c} of agent 3 jumped by {across} across the restart at {back}, \
                 against steps of {before} before the kill"
            );
        }
        // its controller's states (y_i, x̂^i, the observer) are held while it is down, at
        // the values they had before the kill (not zero, not reset): constant over the gap,
        // and reached from before the kill in steps like those before it
        let gap: Vec<usize> = (0..trace.times.len())
            .filter(|&j| trace.times[j] > KILL.at + 0.2 && trace.times[j] < back - 0.05)
            .collect();
        assert!(gap.len() >= 10, "{law}: a gap of {} rows", gap.len());
        for c in plant..len {
            let held = trace.rows[gap[0] * len + c];
            for &j in &gap {
                assert_eq!(trace.rows[j * len + c], held, "{law}: state {c} at row {j}");
            }
            let before = largest_step(trace, c, (KILL.at - 1.0, KILL.at));
            let into = largest_step(trace, c, (KILL.at, trace.times[gap[0]]));
            assert!(
                into <= 10.0 * before + 1e-6 * scale(c),
                "{law}: controller state {c} of agent 3 jumped by {into} into the gap, against \
                 steps of {before} before the kill"
            );
        }
        assert!(
            killed.result.stop == nashflow::sim::StopReason::Finished,
            "{law}: {:?}",
            killed.result.stop
        );
    }
}
