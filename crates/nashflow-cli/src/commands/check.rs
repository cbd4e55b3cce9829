//! `nashflow check`: the assumption and gain report, as text or JSON.

use crate::exit::{Exit, Failure, bad_input};
use crate::output;
use crate::progress::{Progress, Spinner};
use crate::say::{say, sayln};
use nashflow::check::{Report, Verdict};
use nashflow::scenario::Problem;
use std::path::Path;

/// The flags of `nashflow check`.
pub struct Flags {
    /// `--json`.
    pub json: bool,
    /// `--run`.
    pub run: bool,
    /// `--region`.
    pub region: f64,
    /// `--quiet`.
    pub quiet: bool,
    /// `--limits`.
    pub limits: bool,
}

/// `nashflow check`: the verdicts as text or JSON, optionally with a run and the sampled
/// loop's limits.
pub fn check_cmd(path: &Path, overrides: &[String], flags: Flags) -> Result<(), Failure> {
    let Flags {
        json,
        run,
        region,
        quiet,
        limits,
    } = flags;
    if !(region.is_finite() && region > 0.0) {
        return Err(bad_input(anyhow::anyhow!(
            "--region {region}: must be finite and > 0"
        )));
    }
    let (scenario, connectivity) = Problem::load_unconnected(path, overrides).map_err(bad_input)?;
    if run {
        scenario.check_run_budget().map_err(bad_input)?;
    }
    let options = nashflow::check::CheckOptions::default()
        .with_region(region)
        .with_sampling(scenario.sim().sampling.clone(), limits);
    let mut progress = Progress::new(scenario.name(), quiet);
    let states = scenario.closed_loop().layout().len();
    let mut theory = Spinner::new(
        scenario.name(),
        format!("the theory: {states} states"),
        quiet,
    );
    // the first sample of --run's run ends the theory (its own bar takes over)
    let running = std::sync::atomic::AtomicBool::new(false);
    let started = &running;
    let mut observe = move |s: &nashflow::sim::Sample<'_>| {
        started.store(true, std::sync::atomic::Ordering::Relaxed);
        nashflow::sim::Observe::observe(&mut progress, s)
    };
    let stop = super::interrupt_flag();
    // the dense linear algebra does not look at the flag: it runs on a worker while this
    // thread watches the flag, and a check told to stop ends at once (it writes no file)
    let checked = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let checked = nashflow::report::check_problem(
                &scenario,
                connectivity.as_ref(),
                &options,
                run,
                stop,
                &mut observe,
            );
            drop(observe);
            checked
        });
        watch(&worker, stop, &running, &mut theory);
        worker
            .join()
            .map_err(|_| Failure::run(anyhow::anyhow!("the check panicked")))
    })?;
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(Failure {
            exit: Exit::Interrupted,
            error: anyhow::anyhow!("check interrupted (nothing was written)"),
        });
    }
    let checked = checked.map_err(Failure::run)?;
    let name = &scenario.spec().scenario.name;
    let algorithm = output::algorithm_name(&scenario);
    let law = nashflow::report::law_phrase(algorithm, nashflow::report::distributed(&scenario));
    if json {
        sayln!("{}", checked.to_json(&scenario))?;
    } else {
        say!("{}", render(name, &law, &checked.report))?;
        if let Some(n) = &checked.note {
            sayln!("  {n}")?;
        }
    }
    Ok(())
}

/// Waits for the check's `worker`, spinning `theory` until the run (if any) has `running`,
/// and ends the process at once (exit 130, nothing written) when `stop` is set.
fn watch<T>(
    worker: &std::thread::ScopedJoinHandle<'_, T>,
    stop: &std::sync::atomic::AtomicBool,
    running: &std::sync::atomic::AtomicBool,
    theory: &mut Spinner,
) {
    use std::sync::atomic::Ordering::Relaxed;
    while !worker.is_finished() {
        if stop.load(Relaxed) {
            eprintln!("error: check interrupted (nothing was written)");
            std::process::exit(i32::from(Exit::Interrupted.code()));
        }
        match running.load(Relaxed) {
            true => theory.finish(),
            false => theory.tick(),
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    theory.finish();
}

/// The text form of a report, of the law `law` (as [`nashflow::report::law_phrase`] names it).
pub fn render(name: &str, law: &str, report: &Report) -> String {
    let mut out = format!("Check of {name} ({law})\n");
    for item in &report.verdicts {
        let tag = match item.verdict {
            Verdict::Holds { .. } => "holds  ",
            Verdict::Fails { .. } => "FAILS  ",
            _ => "unknown",
        };
        let est = if item.estimated { " [estimated]" } else { "" };
        let margin = item
            .verdict
            .margin()
            .map_or(String::new(), |m| format!(" (margin {m:.4e})"));
        out.push_str(&format!(
            "  [{tag}] {}{margin}{est}\n            {}\n",
            item.id.title(),
            item.reason()
        ));
    }
    let unbalanced: Vec<String> = report
        .degrees
        .iter()
        .enumerate()
        .filter(|(_, d)| (d[0] - d[1]).abs() > 1e-12 * d[0].abs().max(d[1].abs()).max(1.0))
        .map(|(i, d)| format!("{} (in {}, out {})", i + 1, d[0], d[1]))
        .collect();
    if report.balanced {
        out.push_str("  weight-balanced digraph\n");
    } else {
        out.push_str(&format!(
            "  weight-unbalanced digraph (allowed by the paper): players {}\n",
            unbalanced.join(", ")
        ));
    }
    if let Some(d) = report.rest_distance {
        out.push_str(&format!(
            "  the closed loop comes to rest at distance {d:.6e} from the Nash equilibrium \
             (the local picture is taken there)\n"
        ));
    }
    if let Some(s) = &report.sampled {
        out.push_str(&render_sampled(s, report.spectral_abscissa));
    }
    if let Some(why) = &report.run_stopped {
        out.push_str(&format!("  the run (--run) stopped early: {why}\n"));
    }
    if let (Some(p), Some(m)) = (report.predicted_rate, report.measured_rate) {
        out.push_str(&format!(
            "  local rate: predicted {p:.6e}/s, measured in a run {m:.6e}/s ({:+.1} %)\n",
            100.0 * (m - p) / p
        ));
    }
    out
}

/// The text of the sampled theory.
fn render_sampled(s: &nashflow::check::sampled::SampledReport, abscissa: Option<f64>) -> String {
    let mut setting = Vec::new();
    if let Some(ts) = s.message_period {
        setting.push(format!(
            "messages every {} s, {} s late",
            short(ts),
            short(s.delay.unwrap_or(0.0))
        ));
    }
    if let (Some(tc), Some(method)) = (s.control_period, s.control_method) {
        setting.push(format!("controller every {} s ({method})", short(tc)));
    }
    let continuous = abscissa.map_or(String::new(), |a| format!(", continuous rate {:.6e}/s", -a));
    let tag = match s.verdict {
        "stable" => "holds  ",
        "unstable" => "FAILS  ",
        _ => "unknown",
    };
    let radius = match s.spectral_radius.is_finite() {
        true => format!(
            "{:.6} ({}): rate {:.6e}/s",
            s.spectral_radius, s.verdict, s.rate
        ),
        false => "not evaluated (see the note)".to_string(),
    };
    let mut out = format!(
        "  [{tag}] Sampled loop, linearised ({})\n            spectral radius of one period {radius}{continuous}\n",
        setting.join("; "),
    );
    let limit =
        |v: Option<f64>| v.map_or("none (see its note)".to_string(), |v| format!("{v:.6e} s"));
    if s.limits.is_some() {
        out.push_str(&format!(
            "            largest stable: message period {}, delay {}, controller period {}\n",
            limit(s.max_message_period),
            limit(s.max_delay),
            limit(s.max_control_period)
        ));
    }
    for (j, g) in s.schedule.iter().flatten().enumerate() {
        let name = if j == 0 {
            "[graph]".to_string()
        } else {
            format!("network.schedule[{j}]")
        };
        out.push_str(&format!(
            "            {name} (from t = {}, {} edges) alone: {}strongly connected, spectral radius {:.6} ({})\n",
            g.at,
            g.edges,
            if g.strongly_connected { "" } else { "not " },
            g.spectral_radius,
            g.verdict
        ));
    }
    for note in &s.notes {
        out.push_str(&format!("            note: {note}\n"));
    }
    out
}

/// `v` as written where that is short, in scientific notation where it is huge or tiny.
fn short(v: f64) -> String {
    match v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        true => format!("{v:e}"),
        false => format!("{v}"),
    }
}
