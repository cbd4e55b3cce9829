//! `nashflow tune`: gain suggestion, printed beside the scenario's own gains, with measured
//! runs of both.

use crate::exit::{Failure, bad_input};
use crate::say::sayln;
use nashflow::scenario::Problem;
use nashflow::sim::{Flow, Sample, metrics};
use nashflow::tune::{Bounds, Candidate, GainAxis, Goal, TunedGains, tune};
use std::path::{Path, PathBuf};

/// The command's arguments.
pub struct Args<'a> {
    /// The scenario file.
    pub path: &'a Path,
    /// `--goal`.
    pub goal: Goal,
    /// `--bound`, as given.
    pub bounds: &'a [String],
    /// `--budget`.
    pub budget: usize,
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--set`.
    pub overrides: &'a [String],
    /// Simulate the original and the tuned scenario (not `--no-run`).
    pub simulate: bool,
    /// `--force`.
    pub force: bool,
}

/// Where the tuned scenario goes, checked before tuning: never the input scenario, never a
/// folder, an existing file given with `--out` only with `--force` (the default file is
/// nashflow's own and replaced), and a place that can be written.
fn out_file(args: &Args<'_>, name: &str) -> Result<PathBuf, Failure> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(format!("{name}-tuned.toml")));
    let refuse = |why: &str| bad_input(anyhow::anyhow!("--out {}: {why}", out.display()));
    if out.is_dir() {
        return Err(refuse("is a folder; give the file to write"));
    }
    let same = |a: &Path, b: &Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(a), Ok(b)) if a == b);
    if same(&out, args.path) {
        return Err(refuse(
            "is the input scenario; write the tuned one beside it",
        ));
    }
    if out.exists() && args.out.is_some() && !args.force {
        return Err(refuse("already exists: pass --force to replace it"));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| refuse(&format!("its folder cannot be created: {e}")))?;
    }
    Ok(out)
}

fn parse_bounds(args: &[String], gains: &TunedGains) -> Result<Bounds, Failure> {
    let mut bounds = Bounds::around(gains);
    for arg in args {
        let err = |m: &str| bad_input(anyhow::anyhow!("--bound {arg}: {m}"));
        let (name, range) = arg
            .split_once('=')
            .ok_or_else(|| err("expected GAIN=LO:HI"))?;
        let unknown =
            || err("unknown gain (eps, alpha1, alpha2, alpha3, and mu for the output law)");
        let axis = GainAxis::from_name(name.trim()).ok_or_else(unknown)?;
        let (lo, hi) = range.split_once(':').ok_or_else(|| err("expected LO:HI"))?;
        let lo: f64 = lo.trim().parse().map_err(|_| err("LO is not a number"))?;
        let hi: f64 = hi.trim().parse().map_err(|_| err("HI is not a number"))?;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(err("need 0 < LO ≤ HI, finite"));
        }
        if !bounds.set(axis, lo, hi) {
            return Err(unknown());
        }
    }
    Ok(bounds)
}

/// Measured (settling time, rate) of a problem's run.
fn measure(problem: &Problem) -> Result<(Option<f64>, Option<f64>, usize), Failure> {
    let never = std::sync::atomic::AtomicBool::new(false);
    let r = nashflow::report::run(problem, &never, &mut |_: &Sample<'_>| Flow::Continue)
        .map_err(super::run_failure)?
        .result;
    let rel = r.relative_distance();
    Ok((
        metrics::settling_time(&r.times, &rel, crate::output::SETTLING_TOLERANCE),
        metrics::convergence_rate(&r.times, &r.distance),
        r.stats.steps,
    ))
}

fn describe(c: &Candidate) -> String {
    let g = c.gains;
    let mut s = format!(
        "ε = {:.4}, α1 = {:.4}, α2 = {:.4}, α3 = {:.4}",
        g.eps, g.alpha1, g.alpha2, g.alpha3
    );
    if let Some(mu) = g.mu {
        s.push_str(&format!(", μ = {mu:.5}"));
    }
    let rate = c.predicted_rate.map_or("?".into(), |r| format!("{r:.5}/s"));
    let cert = match c.certificate_margin {
        Some(m) if m > 0.0 => format!("certificate holds (min ρ = {m:.3e})"),
        Some(m) => format!("certificate fails (min ρ = {m:.3e})"),
        None => "no certificate".into(),
    };
    format!("{s}\n      predicted local rate {rate}; {cert}")
}

/// `--goal`'s values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GoalArg {
    /// Maximise the predicted local rate.
    Rate,
    /// Satisfy the sufficient conditions with the least gain.
    Certificate,
}

impl From<GoalArg> for Goal {
    fn from(goal: GoalArg) -> Self {
        match goal {
            GoalArg::Rate => Goal::Rate,
            GoalArg::Certificate => Goal::Certificate,
        }
    }
}

/// Refuses a scenario with `[network]` or `[controller]`: the search ranks gains by the
/// continuous loop's predicted rate, which says nothing of a sampled loop's (a digital loop
/// at gains it ranks first can diverge).
fn refuse_sampled(path: &std::path::Path, scenario: &Problem) -> Result<(), Failure> {
    let sampling = &scenario.sim().sampling;
    let section = match (&sampling.controller, &sampling.network) {
        (Some(_), _) => "controller",
        (None, Some(_)) => "network",
        (None, None) => return Ok(()),
    };
    Err(bad_input(anyhow::anyhow!(
        "{}: [{section}]: tune ranks gains by the continuous loop's predicted rate, which is not \
         the rate of a loop with [{section}]; tune a copy without [{section}], then check the \
         tuned gains with it (`nashflow check --limits` gives the sampled loop's rate)",
        path.display()
    )))
}

/// Runs the command.
pub fn run(args: &Args<'_>) -> Result<(), Failure> {
    let goal = args.goal;
    if args.budget < 2 {
        return Err(bad_input(anyhow::anyhow!(
            "--budget {}: must be at least 2",
            args.budget
        )));
    }
    let scenario = Problem::load(args.path, args.overrides).map_err(bad_input)?;
    refuse_sampled(args.path, &scenario)?;
    let name = scenario.name().to_owned();
    let out = out_file(args, &name)?;
    let Some(start) = scenario.gains() else {
        return Err(bad_input(anyhow::anyhow!(
            "{}: algorithm.kind = \"{}\": tune searches the gains of the paper's laws \
             (\"state\", \"output\") only",
            args.path.display(),
            scenario.spec().algorithm.kind.name()
        )));
    };
    let bounds = parse_bounds(args.bounds, &start)?;
    let tuned = tune(scenario.tuner(), start, &bounds, goal, args.budget).map_err(bad_input)?;
    sayln!(
        "Tuning {name} for {} over {} candidates",
        goal.name(),
        tuned.evaluated
    )?;
    for (axis, lo, hi) in &bounds.0 {
        sayln!("  {} in [{lo}, {hi}]", axis.name())?;
    }
    sayln!("  scenario's gains: {}", describe(&tuned.original))?;
    sayln!("  tuned gains:      {}", describe(&tuned.best))?;
    if goal == Goal::Certificate && !tuned.certificate_found {
        sayln!(
            "  no gains within the bounds satisfy the sufficient conditions; the best margin is shown"
        )?;
    }
    let description = format!(
        "{} — gains tuned by `nashflow tune --goal {}`",
        scenario
            .spec()
            .scenario
            .description
            .clone()
            .unwrap_or_default(),
        goal.name()
    );
    let resolved = scenario
        .edit(|spec| {
            spec.set_gains(&tuned.best.gains);
            spec.scenario.name = format!("{name}-tuned");
            spec.scenario.description = Some(description);
        })
        .map_err(bad_input)?;
    crate::output::write_atomic(&out, resolved.to_toml().as_bytes()).map_err(Failure::run)?;
    if args.simulate {
        let (s0, r0, n0) = measure(&scenario)?;
        let (s1, r1, n1) = measure(&resolved)?;
        let rate = |v: Option<f64>| v.map_or("?".into(), |v| format!("{v:.5}/s"));
        let settle =
            |v: Option<f64>| v.map_or("never (within t_end)".into(), |v| format!("{v:.4} s"));
        sayln!(
            "  measured: scenario's gains rate {}, settling {} ({n0} steps)",
            rate(r0),
            settle(s0)
        )?;
        sayln!(
            "            tuned gains      rate {}, settling {} ({n1} steps)",
            rate(r1),
            settle(s1)
        )?;
    }
    sayln!("Tuned scenario: {}", out.display())?;
    Ok(())
}
