//! The sampled theory of `check --limits` against simulation, for both laws on both paper
//! examples and for Example 2 with fast tuned gains: runs at 0.9 × each finite limit converge
//! and at 1.1 × diverge; where a limit is "none up to" its bound, a run at the bound converges;
//! and where the period map's radius is below 1, the rate fitted in the run is within 10 % of
//! −ln ρ / period.

use nashflow::check::CheckOptions;
use nashflow::check::sampled::SampledReport;
use nashflow::scenario::Problem;
use nashflow::sim::{SimResult, StopReason};

use crate::common;
use common::simulate_problem;

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))
}

/// Example 2 (state law) with the gains `nashflow tune --goal rate` finds (rounded): a local
/// rate of 1.57/s against the paper's 0.02/s.
const TUNED: [&str; 4] = [
    "algorithm.eps=11.45",
    "algorithm.alpha1=5000",
    "algorithm.alpha2=3180",
    "algorithm.alpha3=2549",
];

/// A scenario with `sets` applied (and its own `extra` ones first).
fn load(name: &str, extra: &[&str], sets: &[String]) -> Problem {
    let mut all: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    all.extend_from_slice(sets);
    Problem::load(&scenario(name), &all).unwrap()
}

/// The sampled theory of `problem` (with `limits`).
fn theory(problem: &Problem, limits: bool) -> SampledReport {
    let options = CheckOptions::default().with_sampling(problem.sim().sampling.clone(), limits);
    problem.closed_loop().check(&options).sampled.unwrap()
}

/// Whether the run ends (finished) below a tenth of its initial distance; and its rate,
/// fitted to the upper envelope of the distance (its running maximum from the end) where that
/// lies between 10⁻⁹ and 10⁻⁵ of the start, after the distance first fell below a tenth. Near
/// a controller-period limit the slowest mode is a lightly damped oscillation, whose dips bias
/// a fit to the distance itself (the summary's `convergence_rate`) by 10–15 %.
fn outcome(run: &SimResult) -> (bool, Option<f64>) {
    let rel = run.relative_distance();
    let converged = run.stop.is_finished() && *rel.last().unwrap() < 0.1;
    let mut envelope = rel.clone();
    for k in (0..envelope.len().saturating_sub(1)).rev() {
        envelope[k] = envelope[k].max(envelope[k + 1]);
    }
    let start = rel.iter().position(|r| *r <= 0.1).unwrap_or(rel.len());
    let points: Vec<(f64, f64)> = (start..rel.len())
        .filter(|&k| (1e-9..=1e-5).contains(&envelope[k]))
        .map(|k| (run.times[k], envelope[k].ln()))
        .collect();
    if points.len() < 10 {
        return (converged, None);
    }
    let n = points.len() as f64;
    let (mt, ml) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, l)| (a + t / n, b + l / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (t, l)| {
        (a + (t - mt) * (l - ml), b + (t - mt) * (t - mt))
    });
    (converged, Some(-sxy / sxx))
}

/// `sets` with the horizon `t_end`, tolerances tight enough that the integration error
/// stays below the rate fit's window, and 801 samples.
fn with_horizon(sets: &[String], t_end: f64) -> Vec<String> {
    let mut all = sets.to_vec();
    all.push(format!("simulation.t_end={t_end}"));
    all.push("simulation.samples=801".into());
    all.push("simulation.rtol=1e-11".into());
    all.push("simulation.atol=1e-13".into());
    all
}

/// 20 time constants of the predicted rate `rate`, within [2, 8000] s: Example 2's two slowest
/// modes, 0.020/s and 0.027/s, cross over only after 9, and the fit's window, 10⁻⁵ to 10⁻⁹ of
/// the start, ends after about 20.
fn converging_horizon(rate: f64) -> f64 {
    (20.0 / rate.abs()).clamp(2.0, 8000.0)
}

/// A run at `sets` converges, and its fitted rate is within 10 % of the theory's there.
fn converges_at_predicted_rate(name: &str, extra: &[&str], sets: &[String], what: &str) {
    let s = theory(&load(name, extra, sets), false);
    assert!(s.spectral_radius < 1.0, "{what}: predicted unstable: {s:?}");
    let horizon = converging_horizon(s.rate);
    let run = simulate_problem(&load(name, extra, &with_horizon(sets, horizon)));
    let (converged, rate) = outcome(&run);
    let rel = run.relative_distance().last().copied();
    assert!(
        converged,
        "{what}: did not converge ({}, relative {rel:?})",
        run.stop
    );
    let rate = rate.unwrap_or_else(|| panic!("{what}: too few samples to fit a rate"));
    println!("{what}: fitted {rate:.5}/s, predicted {:.5}/s", s.rate);
    assert!(
        (rate - s.rate).abs() < 0.1 * s.rate,
        "{what}: fitted {rate}, predicted {}",
        s.rate
    );
}

/// A run at `sets` diverges, as [`shows_divergence`] tells (a growing mode may start small);
/// a run that stops otherwise (its step cap, a solver's failure) without showing it is no
/// evidence, and fails. The run lasts 2 time constants of the predicted growth (at least 2 s:
/// a mode growing a thousandfold per second from rounding level needs them), and is made
/// again twice as long while it shows nothing, up to 32 time constants.
fn diverges(name: &str, extra: &[&str], sets: &[String], what: &str) {
    let s = theory(&load(name, extra, sets), false);
    assert!(s.spectral_radius > 1.0, "{what}: predicted stable: {s:?}");
    let mut constants = 2.0;
    loop {
        let t_end = (constants / s.rate.abs()).clamp(2.0, 8000.0);
        let run = simulate_problem(&load(name, extra, &with_horizon(sets, t_end)));
        let Err(why) = shows_divergence(&run) else {
            return;
        };
        assert!(
            run.stop.is_finished() && constants < 32.0 && t_end < 8000.0,
            "{what}: no divergence after {constants} time constants: {why}"
        );
        constants *= 2.0;
    }
}

/// Whether `run` shows divergence: it stopped at the divergence bound, or in the last tenth of
/// what it computed it comes farther than it started or 100 times farther than the nearest it
/// came (the largest distance there: a growing oscillation may end at any phase); else what
/// it shows instead.
fn shows_divergence(run: &SimResult) -> Result<(), String> {
    let relative = run.relative_distance();
    let nearest = relative.iter().fold(f64::INFINITY, |a, r| a.min(*r));
    let late = relative[relative.len() * 9 / 10..]
        .iter()
        .fold(0.0, |a: f64, r| a.max(*r));
    let bounded = matches!(run.stop, StopReason::Diverged { .. });
    match bounded || late > 1.0 || late > 100.0 * nearest {
        true => Ok(()),
        false => Err(format!(
            "{} with relative distance up to {late} in its last tenth (nearest {nearest})",
            run.stop
        )),
    }
}

/// The limits of one scenario under one controller method: its controller period (0.9 ×
/// converges at the predicted rate, 1.1 × diverges) and, with Euler, the message period and
/// delay (a continuous controller), at 0.9 × / 1.1 × when finite, at the bound searched
/// otherwise. Returns the controller-period limit.
fn every_limit(name: &str, extra: &[&str], method: &str) -> f64 {
    let messages = |period: f64, delay: f64| {
        vec![
            format!("network.period={period}"),
            format!("network.delay={delay}"),
        ]
    };
    // one search per method, each its own test (they run side by side); the message-period
    // and delay searches (a continuous controller at T_s = 0.05 s) do not depend on the
    // method, and are made with Euler's
    let digital = |period: f64| {
        vec![
            format!("controller.period={period}"),
            format!("controller.method={method}"),
        ]
    };
    let mut at = digital(1e-4);
    let with_messages = method == "euler";
    if with_messages {
        at.extend(messages(0.05, 0.0));
    }
    let s = theory(&load(name, extra, &at), true);
    let limit = s
        .max_control_period
        .unwrap_or_else(|| panic!("{name} {method}: no controller-period limit: {s:?}"));
    println!("{name} {method}: largest stable controller period {limit}");
    let what = format!("{name} {method} at 0.9 × {limit}");
    converges_at_predicted_rate(name, extra, &digital(0.9 * limit), &what);
    let what = format!("{name} {method} at 1.1 × {limit}");
    diverges(name, extra, &digital(1.1 * limit), &what);
    if !with_messages {
        return limit;
    }
    let scans = s.limits.as_ref().unwrap();
    println!("{name} messages: {s:?}");
    match s.max_message_period {
        Some(limit) => {
            let what = format!("{name} messages at 0.9 × {limit}");
            converges_at_predicted_rate(name, extra, &messages(0.9 * limit, 0.0), &what);
            let what = format!("{name} messages at 1.1 × {limit}");
            diverges(name, extra, &messages(1.1 * limit, 0.0), &what);
        }
        None => {
            let bound = nashflow::check::sampled::LIMIT_BOUND;
            let scan = &scans.message_period;
            assert!(scan.reached_bound && scan.stable_at_end, "{scan:?}");
            assert_eq!(scan.stable.len(), 1, "{scan:?}");
            let what = format!("{name} messages every {bound} s");
            converges_at_predicted_rate(name, extra, &messages(bound, 0.0), &what);
        }
    }
    match s.max_delay {
        Some(limit) => {
            let what = format!("{name} delay 0.9 × {limit}");
            converges_at_predicted_rate(name, extra, &messages(0.05, 0.9 * limit), &what);
            let what = format!("{name} delay 1.1 × {limit}");
            diverges(name, extra, &messages(0.05, 1.1 * limit), &what);
        }
        None => {
            // stable as far as the scan went (its bound, or the memory cap)
            let scan = &scans.delay;
            assert!(scan.stable_at_end && scan.stable.len() == 1, "{scan:?}");
            let tau = scan.evaluated_to;
            let what = format!("{name} delay {tau} (none up to it)");
            converges_at_predicted_rate(name, extra, &messages(0.05, tau), &what);
        }
    }
    limit
}

#[test]
fn example1_state_law_euler_and_messages() {
    every_limit("paper-example1-state", &[], "euler");
}

#[test]
fn example1_state_law_exact() {
    every_limit("paper-example1-state", &[], "exact");
}

#[test]
fn example1_output_law_euler_and_messages() {
    every_limit("paper-example1-output", &[], "euler");
}

#[test]
fn example1_output_law_exact() {
    every_limit("paper-example1-output", &[], "exact");
}

#[test]
fn example2_state_law_euler_and_messages() {
    every_limit("paper-example2-state", &[], "euler");
}

#[test]
fn example2_state_law_exact() {
    every_limit("paper-example2-state", &[], "exact");
}

#[test]
fn example2_tuned_fast_gains_euler_and_messages() {
    every_limit("paper-example2-state", &TUNED, "euler");
}

#[test]
fn example2_tuned_fast_gains_exact() {
    every_limit("paper-example2-state", &TUNED, "exact");
}

/// Example 2's output law with an Euler controller: every limit as for the others, and the
/// controller-period limit bracketed by simulation, the independent computation, to 10⁻³
/// relative: a run at 0.999 × converges at the predicted rate, at 1.001 × diverges. (Before
/// the period maps were formed as their deviation from the identity, the theory called this
/// loop unstable at every period.)
#[test]
fn example2_output_law_euler_and_messages_bracketed() {
    let name = "paper-example2-output";
    let limit = every_limit(name, &[], "euler");
    let at = |f: f64| {
        vec![
            format!("controller.period={}", f * limit),
            "controller.method=euler".into(),
        ]
    };
    converges_at_predicted_rate(
        name,
        &[],
        &at(0.999),
        "Example 2 output law at 0.999 × limit",
    );
    // at 1.001 × the critical mode grows at about 2/s from the little the initial state puts
    // on it: a minute lets it take over
    let s = theory(&load(name, &[], &at(1.001)), false);
    assert!(s.spectral_radius > 1.0, "{s:?}");
    let mut sets = at(1.001);
    sets.extend([
        "simulation.t_end=60".into(),
        "simulation.samples=601".into(),
    ]);
    let run = simulate_problem(&load(name, &[], &sets));
    if let Err(why) = shows_divergence(&run) {
        panic!("1.001 × limit: {why}");
    }
}

/// Example 2's output law with an exact controller: its limit is two orders below Euler's
/// (the controller's own high-gain observer integrated exactly over a period while the plant's
/// measurement is held), and a run at 1.1 × it diverges; at 0.9 × a run to 20 time constants
/// would take 10⁸ samples, which the Euler tests stand in for.
#[test]
fn example2_output_law_exact_limit() {
    let name = "paper-example2-output";
    let sets = [
        "controller.period=1e-4".to_string(),
        "controller.method=exact".into(),
        "simulation.t_end=2".into(),
    ];
    let s = theory(&load(name, &[], &sets), true);
    let limit = s.max_control_period.expect("a finite exact limit");
    assert!((1e-6..1e-4).contains(&limit), "{s:?}");
    let sets = [
        format!("controller.period={}", 1.1 * limit),
        "controller.method=exact".into(),
        "simulation.t_end=2".into(),
    ];
    diverges(
        name,
        &[],
        &sets,
        "Example 2 output law, exact, at 1.1 × limit",
    );
}

/// As the controller period goes to 0 the sampled loop's rate tends to the continuous one:
/// at T_c = 10⁻⁸ s they agree to 10⁻³ relative on both examples under both laws and both
/// methods (the period map is I minus about 10⁻¹⁰; formed directly, it rounded to a radius of
/// 1 + 10⁻⁸ and called the loop unstable).
#[test]
fn a_tiny_controller_period_has_the_continuous_rate() {
    for name in [
        "paper-example1-state",
        "paper-example1-output",
        "paper-example2-state",
        "paper-example2-output",
    ] {
        for method in ["euler", "exact"] {
            let sets = [
                "controller.period=1e-8".to_string(),
                format!("controller.method={method}"),
                "simulation.t_end=1e-3".into(),
            ];
            let problem = load(name, &[], &sets);
            let options =
                CheckOptions::default().with_sampling(problem.sim().sampling.clone(), false);
            let report = problem.closed_loop().check(&options);
            let continuous = -report.spectral_abscissa.unwrap();
            let s = report.sampled.unwrap();
            assert_eq!(s.verdict, "stable", "{name} {method}: {s:?}");
            assert!(
                (s.rate - continuous).abs() <= 1e-3 * continuous,
                "{name} {method}: sampled {} against continuous {continuous}",
                s.rate
            );
        }
    }
}
