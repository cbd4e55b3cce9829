//! `nashflow sweep`: every combination of `--grid KEY=V1,V2,…` axes run in parallel, with a
//! progress bar, a results table (CSV and terminal) and, for two axes, a heat map; and
//! `nashflow sweep-merge`, which joins the folders of `--shard K/M` slices.
//!
//! The folder holds `sweep.json` (the manifest: scenario, overrides, axes, shard, and a SHA-256
//! of the first point's resolved scenario, which `--resume` compares), one
//! `points/<point>.json` per finished point (`point` 1-based, as in the tables; each written
//! atomically the moment it finishes, so an interrupted sweep keeps them and `--resume` runs
//! only the rest), `sweep.csv` (the
//! table in grid order) and `heatmap.png`/`.svg`. Point k of the grid is the row-major index
//! over the axes in the order given (the last axis varies fastest); shard K/M runs the points
//! with k mod M = K − 1.
//!
//! With `--seeds K` each point runs K times (module `seeds`): run k of the sweep is point
//! ⌊k/K⌋ with seed offset k mod K, its file `points/<point>-<r>.json` (r = offset + 1);
//! `sweep.csv` gains a `seed_offset` column, and `seeds.csv`, `bands.csv` and `band.png`
//! summarise each point over its seeds. Shards slice the runs.

mod seeds;

use super::{execute, interrupt_flag};
use crate::exit::{Exit, Failure, bad_input};
use crate::folder;
use crate::output;
use crate::say::{say, sayln};
use anyhow::{Context, anyhow};
use nashflow::scenario::Problem;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

/// One `--grid` axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// A dotted scenario key, as for `--set`.
    pub key: String,
    /// Its values, as written.
    pub values: Vec<String>,
}

impl Axis {
    /// The axis as a heat map labels it.
    fn heat_axis(&self) -> crate::plots::HeatAxis<'_> {
        crate::plots::HeatAxis {
            key: &self.key,
            values: &self.values,
        }
    }
}

/// The version of the sweep folder's layout: 2 since point files are 1-based and the
/// manifest carries the scenario's hash.
const FOLDER_FORMAT: u32 = 2;

/// `sweep.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `FOLDER_FORMAT` (absent, read as 1, in folders of earlier versions).
    #[serde(default = "format_one")]
    pub format: u32,
    /// The scenario file, as given (informational: `--resume` compares the hash).
    pub scenario: PathBuf,
    /// SHA-256 (hex) of the first point's resolved scenario (`scenario.resolved.toml`'s text):
    /// every default, draw and `--set` applied.
    #[serde(default)]
    pub resolved_sha256: String,
    /// `--set` overrides applied to every point.
    pub overrides: Vec<String>,
    /// The axes.
    pub grid: Vec<Axis>,
    /// Points in the whole grid.
    pub points: usize,
    /// `[K, M]` when this folder holds one slice.
    pub shard: Option<[usize; 2]>,
    /// `--seeds K`: repetitions per point (absent: one run per point, seeds as given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<usize>,
}

fn format_one() -> u32 {
    1
}

impl Manifest {
    /// Why a folder started with `previous` is not this sweep, or `None` when it is.
    fn differs_from(&self, previous: &Manifest) -> Option<&'static str> {
        if previous.format != self.format {
            Some("it was written by an earlier nashflow (0-based point files, no scenario hash)")
        } else if previous.resolved_sha256 != self.resolved_sha256 {
            Some("the scenario (with its --set) resolves differently")
        } else if previous.grid != self.grid || previous.points != self.points {
            Some("the --grid differs")
        } else if previous.shard != self.shard {
            Some("the --shard differs")
        } else if previous.seeds != self.seeds {
            Some("the --seeds differs")
        } else {
            None
        }
    }
}

/// `points/<point>.json`: the outcome of one grid point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Row-major index in the grid, 0-based.
    pub index: usize,
    /// The point number of the tables and the file name: `index + 1`.
    pub point: usize,
    /// One value per axis.
    pub values: Vec<String>,
    /// finished | diverged | … | invalid (the point's scenario was refused).
    pub stop_kind: String,
    /// The stop reason or the error, in words.
    pub message: String,
    /// Whether the run reached the NE (summary.json's `converged`).
    pub converged: bool,
    /// summary.json's `settling_time`.
    pub settling_time: Option<f64>,
    /// summary.json's `convergence_rate`.
    pub convergence_rate: Option<f64>,
    /// summary.json's `final.relative_distance`.
    pub final_relative_distance: Option<f64>,
    /// Solver steps.
    pub steps: Option<u64>,
    /// Wall time of the point (building, equilibrium and simulation).
    pub wall_seconds: f64,
    /// Start and end of the point, seconds after the sweep (or the resumed sweep) started.
    pub span: [f64; 2],
    /// With `--seeds`: the offset added to every seed of the scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed_offset: Option<u64>,
    /// With `--seeds`: the sample times of the run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub times: Vec<f64>,
    /// With `--seeds`: ‖x − x*‖/‖x(0) − x*‖ at each sample (for `bands.csv`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub relative_distance: Vec<f64>,
}

impl Point {
    /// The run number of this point in its sweep (0-based; see [`Manifest::runs`]).
    fn run(&self, manifest: &Manifest) -> usize {
        self.index * manifest.repetitions() + self.seed_offset.unwrap_or(0) as usize
    }
}

impl Manifest {
    /// Runs per point: K with `--seeds K`, else 1.
    fn repetitions(&self) -> usize {
        self.seeds.unwrap_or(1)
    }

    /// Runs in the whole sweep: points × repetitions.
    fn runs(&self) -> usize {
        self.points * self.repetitions()
    }
}

/// What `nashflow sweep` was asked.
pub struct Args<'a> {
    /// The scenario file.
    pub path: &'a Path,
    /// `--grid` axes, as written.
    pub grids: &'a [String],
    /// `--set` overrides.
    pub overrides: &'a [String],
    /// `--jobs`.
    pub jobs: Option<usize>,
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--resume`.
    pub resume: bool,
    /// `--force`.
    pub force: bool,
    /// `--shard K/M`.
    pub shard: Option<Shard>,
    /// Draw the heat map.
    pub plots: bool,
    /// `--seeds K`.
    pub seeds: Option<usize>,
}

fn parse_axis(text: &str) -> Result<Axis, Failure> {
    let (key, values) = text.split_once('=').ok_or_else(|| {
        bad_input(anyhow!(
            "--grid {text:?}: expected KEY=V1,V2,… (e.g. algorithm.eps=5,10,20)"
        ))
    })?;
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_owned()).collect();
    if key.trim().is_empty() || values.iter().any(String::is_empty) {
        return Err(bad_input(anyhow!(
            "--grid {text:?}: the key and every value must be non-empty"
        )));
    }
    Ok(Axis {
        key: key.trim().to_owned(),
        values,
    })
}

/// `--shard K/M`: slice K (1-based) of M.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard(pub [usize; 2]);

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("--shard {text:?}: expected K/M with 1 ≤ K ≤ M");
        let (k, m) = text.split_once('/').ok_or_else(bad)?;
        let (k, m): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            m.trim().parse().map_err(|_| bad())?,
        );
        if k == 0 || k > m {
            return Err(bad());
        }
        Ok(Shard([k, m]))
    }
}

/// The values of point `index` (row-major, last axis fastest).
fn values_of(grid: &[Axis], mut index: usize) -> Vec<String> {
    let mut values = vec![String::new(); grid.len()];
    for (slot, axis) in values.iter_mut().zip(grid).rev() {
        *slot = axis.values[index % axis.values.len()].clone();
        index /= axis.values.len();
    }
    values
}

/// The `--set` list of one point.
fn point_overrides(manifest: &Manifest, values: &[String]) -> Vec<String> {
    let mut all = manifest.overrides.clone();
    all.extend(
        manifest
            .grid
            .iter()
            .zip(values)
            .map(|(a, v)| format!("{}={v}", a.key)),
    );
    all
}

/// The scenario of run `run`: its point's, re-seeded by the run's offset with `--seeds`.
fn run_scenario(manifest: &Manifest, run: usize) -> anyhow::Result<Problem> {
    let index = run / manifest.repetitions();
    let values = values_of(&manifest.grid, index);
    let scenario = Problem::load(&manifest.scenario, &point_overrides(manifest, &values))?;
    match manifest.seeds {
        None => Ok(scenario),
        Some(k) => match scenario.reseeded((run % k) as u64) {
            Some(reseeded) => Ok(reseeded?),
            None => Err(anyhow!(
                "--seeds: the scenario has no seeded draw (no `seed` key): every repetition would be the same run"
            )),
        },
    }
}

/// Runs run `run` (point `run / K`); `None` when interrupted (nothing is recorded,
/// `--resume` reruns it).
fn run_point(manifest: &Manifest, run: usize, epoch: Instant) -> Option<Point> {
    let started = epoch.elapsed().as_secs_f64();
    let index = run / manifest.repetitions();
    let values = values_of(&manifest.grid, index);
    let mut point = Point {
        index,
        point: index + 1,
        values: values.clone(),
        stop_kind: "invalid".into(),
        message: String::new(),
        converged: false,
        settling_time: None,
        convergence_rate: None,
        final_relative_distance: None,
        steps: None,
        wall_seconds: 0.0,
        span: [started, started],
        seed_offset: manifest.seeds.map(|k| (run % k) as u64),
        times: Vec::new(),
        relative_distance: Vec::new(),
    };
    let outcome = (|| -> anyhow::Result<Option<output::Summary>> {
        let scenario = run_scenario(manifest, run)?;
        let ran = execute(scenario, true).map_err(|f| f.error)?;
        if matches!(
            ran.result.stop,
            nashflow::sim::StopReason::Interrupted { .. }
        ) {
            return Ok(None);
        }
        if manifest.seeds.is_some() {
            point.times.clone_from(&ran.result.times);
            point.relative_distance = ran.result.relative_distance();
        }
        Ok(Some(output::Summary::new(
            &ran.scenario,
            &ran.eq,
            &ran.result,
        )))
    })();
    match outcome {
        Ok(None) => return None,
        Ok(Some(s)) => {
            point.stop_kind = s.stop_kind.to_string();
            point.message = s.stop_reason;
            point.converged = s.converged;
            point.settling_time = s.settling_time;
            point.convergence_rate = s.convergence_rate;
            point.final_relative_distance =
                Some(s.last.relative_distance).filter(|v| v.is_finite());
            point.steps = Some(s.solver.steps as u64);
        }
        Err(e) => point.message = format!("{e:#}"),
    }
    let finished = epoch.elapsed().as_secs_f64();
    point.wall_seconds = finished - started;
    point.span = [started, finished];
    Some(point)
}

/// Writes `value` as pretty JSON to `path`, atomically.
fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).expect("sweep records serialise");
    output::write_atomic(path, text.as_bytes())
}

/// Creates `out/points/` and writes the manifest `out/sweep.json`.
fn start_folder(out: &Path, manifest: &Manifest) -> anyhow::Result<()> {
    std::fs::create_dir_all(out.join("points"))
        .with_context(|| format!("creating {}", out.display()))?;
    write_json(&out.join("sweep.json"), manifest)
}

/// The file of run `run` in a sweep folder: `<point>.json`, or `<point>-<r>.json` with
/// `--seeds` (both 1-based).
fn point_path(out: &Path, manifest: &Manifest, run: usize) -> PathBuf {
    let name = match manifest.seeds {
        None => format!("{}.json", run + 1),
        Some(k) => format!("{}-{}.json", run / k + 1, run % k + 1),
    };
    out.join("points").join(name)
}

/// The largest sweep manifest or point file read, in bytes.
const MAX_JSON_BYTES: u64 = 64 << 20;

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    let text = nashflow::scenario::read_text(path, MAX_JSON_BYTES)
        .map_err(|e| anyhow!("reading {}: {e}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// The finished points of a sweep folder, by index.
fn read_points(dir: &Path) -> anyhow::Result<Vec<Point>> {
    let mut points = Vec::new();
    let pdir = dir.join("points");
    if let Ok(entries) = std::fs::read_dir(&pdir) {
        for entry in entries {
            let path = entry?.path();
            if path.extension().is_some_and(|e| e == "json") {
                points.push(read_json::<Point>(&path)?);
            }
        }
    }
    points.sort_by_key(|p| (p.index, p.seed_offset));
    Ok(points)
}

/// The sweep's folder, locked for this sweep and checked (or, with `--resume`, matched against
/// the manifest it was started with), and the points it already holds.
fn prepare_folder(
    args: &Args<'_>,
    manifest: &mut Manifest,
) -> Result<(PathBuf, folder::Lock, Vec<Point>), Failure> {
    // the first point's scenario must build: a wrong key or file is bad input for the sweep
    let first = run_scenario(manifest, 0).map_err(bad_input)?;
    if let Some(k) = manifest.seeds {
        let samples = first.sim().samples as u64;
        let values = (manifest.runs() as u64).saturating_mul(samples);
        if values > MAX_BAND_VALUES {
            return Err(bad_input(anyhow!(
                "--seeds {k}: the runs' curves would hold {values} values (runs × simulation.samples = {samples}), above the limit of {MAX_BAND_VALUES}; lower simulation.samples, the grid or --seeds"
            )));
        }
    }
    let mut name = format!("{}-sweep", first.spec().scenario.name);
    if let Some([k, m]) = manifest.shard {
        name.push_str(&format!("-{k}of{m}"));
    }
    manifest.resolved_sha256 = super::resolved_sha256(&first);
    drop(first);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(name));
    let lock = folder::Lock::take(&out)?;
    let done = if args.resume {
        let previous: Manifest = read_json(&out.join("sweep.json")).map_err(bad_input)?;
        if let Some(why) = manifest.differs_from(&previous) {
            return Err(bad_input(anyhow!(
                "--resume: {} is another sweep: {why}; rerun with the same scenario, --set, --grid and --shard, or without --resume into a new --out",
                out.display(),
            )));
        }
        read_points(&out).map_err(bad_input)?
    } else {
        folder::check_in_place(&out, args.force)?;
        if args.force {
            let _ = std::fs::remove_dir_all(out.join("points"));
        }
        Vec::new()
    };
    Ok((out, lock, done))
}

/// `nashflow sweep`.
pub fn run(args: &Args<'_>) -> Result<(), Failure> {
    interrupt_flag(); // handle SIGINT from the start: finished points are kept
    let (mut manifest, jobs) = manifest_of(args)?;
    let (out, _lock, done) = prepare_folder(args, &mut manifest)?;
    start_folder(&out, &manifest).map_err(Failure::run)?;

    let mine: Vec<usize> = (0..manifest.runs())
        .filter(|k| manifest.shard.is_none_or(|[s, m]| k % m == s - 1))
        .collect();
    let finished: HashSet<usize> = done.iter().map(|p| p.run(&manifest)).collect();
    let todo: Vec<usize> = mine
        .iter()
        .copied()
        .filter(|k| !finished.contains(k))
        .collect();
    let epoch = Instant::now();
    run_points(&out, &manifest, &todo, mine.len(), jobs, epoch)?;
    let wall = epoch.elapsed().as_secs_f64();
    let points = read_points(&out).map_err(Failure::run)?;
    write_table(&out, &manifest, &points, args.plots).map_err(Failure::run)?;
    say!("{}", terminal_table(&manifest, &points))?;
    let ran: Vec<&Point> = points
        .iter()
        .filter(|p| !finished.contains(&p.run(&manifest)))
        .collect();
    let busy: f64 = ran.iter().map(|p| p.wall_seconds).sum();
    // with --seeds a run is one seed of a point
    let unit = if manifest.seeds.is_some() {
        "runs"
    } else {
        "points"
    };
    sayln!(
        "{} {unit} run in {wall:.2} s with {jobs} job(s) ({:.2} {unit}/s; busy {:.0} % of {jobs} job(s)); table: {}",
        ran.len(),
        ran.len() as f64 / wall.max(1e-9),
        100.0 * busy / (wall.max(1e-9) * jobs as f64),
        out.join("sweep.csv").display()
    )?;
    if points.len() < mine.len() {
        return Err(Failure {
            exit: Exit::Interrupted,
            error: anyhow!(
                "the sweep was interrupted: {} of {} points done (kept in {}); continue with --resume",
                points.len(),
                mine.len(),
                out.display()
            ),
        });
    }
    Ok(())
}

/// The sweep's manifest from the command line (its grid, shard and seeds checked, the
/// resolved hash still to fill in) and the jobs it runs with.
fn manifest_of(args: &Args<'_>) -> Result<(Manifest, usize), Failure> {
    if args.grids.is_empty() {
        return Err(bad_input(anyhow!("give at least one --grid KEY=V1,V2,…")));
    }
    let grid = args
        .grids
        .iter()
        .map(|g| parse_axis(g))
        .collect::<Result<Vec<_>, _>>()?;
    for (k, axis) in grid.iter().enumerate() {
        if grid[..k].iter().any(|a| a.key == axis.key) {
            return Err(bad_input(anyhow!(
                "--grid {}: the key is given twice; give each axis once, with all its values",
                axis.key
            )));
        }
    }
    let points = grid
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
        .filter(|&n| n <= MAX_POINTS)
        .ok_or_else(|| bad_input(anyhow!("the grid has more than {MAX_POINTS} points")))?;
    let jobs = match args.jobs {
        Some(0) => return Err(bad_input(anyhow!("--jobs 0: need at least one job"))),
        Some(j) if j > MAX_JOBS => {
            return Err(bad_input(anyhow!(
                "--jobs {j}: at most {MAX_JOBS} (each job is a thread; more than the cores gives no speed)"
            )));
        }
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    match args.seeds {
        Some(0) => {
            return Err(bad_input(anyhow!(
                "--seeds 0: need at least one repetition"
            )));
        }
        Some(k) if points.saturating_mul(k) > MAX_POINTS => {
            return Err(bad_input(anyhow!(
                "--seeds {k}: {points} points × {k} seeds is more than the {MAX_POINTS} runs a sweep accepts"
            )));
        }
        _ => {}
    }
    let manifest = Manifest {
        format: FOLDER_FORMAT,
        scenario: args.path.to_path_buf(),
        resolved_sha256: String::new(),
        overrides: args.overrides.to_vec(),
        points,
        grid,
        shard: args.shard.map(|s| s.0),
        seeds: args.seeds,
    };
    Ok((manifest, jobs))
}

/// Runs the points `todo` (of the `mine` this shard owns) on `jobs` threads, each written to
/// its file as it finishes, with a progress bar; an interrupt stops taking new points.
fn run_points(
    out: &Path,
    manifest: &Manifest,
    todo: &[usize],
    mine: usize,
    jobs: usize,
    epoch: Instant,
) -> Result<(), Failure> {
    let bar = indicatif::ProgressBar::new(mine as u64).with_position((mine - todo.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(if manifest.seeds.is_some() {
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} runs, ETA {eta}"
        } else {
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} points, ETA {eta}"
        })
        .expect("valid template"),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(Failure::run)?;
    let written: Vec<anyhow::Result<()>> = pool.install(|| {
        todo.par_iter()
            .with_max_len(1)
            .filter_map(|&k| {
                if interrupt_flag().load(Ordering::Relaxed) {
                    return None;
                }
                let point = run_point(manifest, k, epoch)?;
                let r = write_json(&point_path(out, manifest, k), &point);
                bar.inc(1);
                Some(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    written
        .into_iter()
        .try_for_each(|r| r.map_err(Failure::run))
}

/// The most points (runs, with `--seeds`) a sweep accepts.
pub const MAX_POINTS: usize = 10_000_000;

/// The most curve values (runs × samples) a `--seeds` sweep keeps for its bands.
pub const MAX_BAND_VALUES: u64 = 50_000_000;

/// The most jobs `--jobs` accepts.
pub const MAX_JOBS: usize = 256;

/// The CSV header: the axes, then the outcome columns.
fn header(manifest: &Manifest) -> Vec<String> {
    let mut h = vec!["point".to_owned()];
    if manifest.seeds.is_some() {
        h.push("seed_offset".into());
    }
    h.extend(manifest.grid.iter().map(|a| a.key.clone()));
    h.extend(nashflow::report::SWEEP_COLUMNS.map(String::from));
    h
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:e}"))
}

/// `sweep.csv` (and the heat map for two complete axes), written whole.
fn write_table(
    out: &Path,
    manifest: &Manifest,
    points: &[Point],
    plots: bool,
) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header(manifest))?;
    for p in points {
        let mut row = vec![(p.index + 1).to_string()];
        row.extend(p.seed_offset.map(|r| r.to_string()));
        row.extend(p.values.iter().cloned());
        row.extend([
            p.stop_kind.clone(),
            p.converged.to_string(),
            opt(p.settling_time),
            opt(p.convergence_rate),
            opt(p.final_relative_distance),
            p.steps.map_or(String::new(), |s| s.to_string()),
            format!("{:.6}", p.wall_seconds),
            p.message.clone(),
        ]);
        w.write_record(row)?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow!("{e}"))?;
    output::write_atomic(&out.join("sweep.csv"), &bytes)?;
    let complete = points.len() == manifest.runs();
    if plots && manifest.grid.len() == 2 && complete {
        crate::plots::render_heatmap(out, &heatmap(manifest, points))?;
    }
    if manifest.seeds.is_some() && !points.is_empty() {
        seeds::write(out, manifest, points, plots)?;
    }
    Ok(())
}

fn heatmap<'a>(manifest: &'a Manifest, points: &[Point]) -> crate::plots::Heatmap<'a> {
    crate::plots::Heatmap {
        title: format!(
            "{}: settling time to a relative distance of 1e-3 (grey: never; d = final distance)",
            manifest
                .scenario
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("sweep")
        ),
        x: manifest.grid[1].heat_axis(),
        y: manifest.grid[0].heat_axis(),
        cells: match manifest.seeds {
            None => points
                .iter()
                .map(|p| (p.final_relative_distance, p.settling_time))
                .collect(),
            // over seeds: the medians (+∞: most runs never settled)
            Some(_) => seeds::summarise(points)
                .iter()
                .map(|s| {
                    let finite = |v: f64| Some(v).filter(|v| v.is_finite());
                    (finite(s.distance.median), finite(s.settling.median))
                })
                .collect(),
        },
    }
}

/// The table for the terminal (per point over its seeds with `--seeds`).
fn terminal_table(manifest: &Manifest, points: &[Point]) -> String {
    if manifest.seeds.is_some() {
        return seeds::terminal(manifest, points);
    }
    let mut s = String::new();
    let keys: Vec<&str> = manifest.grid.iter().map(|a| a.key.as_str()).collect();
    s.push_str(&format!(
        "{:>5}  {}  {:>10} {:>9} {:>11} {:>10} {:>11} {:>9}\n",
        "point",
        keys.iter()
            .map(|k| format!("{k:>16}"))
            .collect::<Vec<_>>()
            .join(" "),
        "stop",
        "converged",
        "settling",
        "rate",
        "final dist",
        "wall (s)"
    ));
    let f = |v: Option<f64>| v.map_or("—".to_owned(), |x| format!("{x:.4e}"));
    for p in points {
        s.push_str(&format!(
            "{:>5}  {}  {:>10} {:>9} {:>11} {:>10} {:>11} {:>9.3}\n",
            p.index + 1,
            p.values
                .iter()
                .map(|v| format!("{v:>16}"))
                .collect::<Vec<_>>()
                .join(" "),
            p.stop_kind,
            p.converged,
            f(p.settling_time),
            f(p.convergence_rate),
            f(p.final_relative_distance),
            p.wall_seconds
        ));
    }
    s
}

/// `nashflow sweep-merge`: joins shard folders into one table.
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool, plots: bool) -> Result<(), Failure> {
    let mut manifest: Option<Manifest> = None;
    let mut points: Vec<Point> = Vec::new();
    for dir in dirs {
        let m: Manifest = read_json(&dir.join("sweep.json")).map_err(bad_input)?;
        let m = Manifest { shard: None, ..m };
        let first = manifest.as_ref().unwrap_or(&m);
        let why = if m.format == FOLDER_FORMAT {
            first.differs_from(&m)
        } else {
            Some("it was written by an earlier nashflow (0-based point files): rerun its shard")
        };
        if let Some(why) = why {
            return Err(bad_input(anyhow!(
                "{} cannot be merged with {}: {why}",
                dir.display(),
                dirs[0].display()
            )));
        }
        for p in read_points(dir).map_err(bad_input)? {
            if !points
                .iter()
                .any(|q| (q.index, q.seed_offset) == (p.index, p.seed_offset))
            {
                points.push(p);
            }
        }
        manifest.get_or_insert(m);
    }
    let Some(manifest) = manifest else {
        return Err(bad_input(anyhow!("give at least one sweep folder")));
    };
    points.sort_by_key(|p| (p.index, p.seed_offset));
    let staged = folder::stage(out, force)?;
    let written = write_merged(staged.dir(), &manifest, &points, plots);
    let committed = staged
        .commit(written.is_ok() && points.len() == manifest.runs())
        .with_context(|| format!("writing {}", out.display()))
        .map_err(Failure::run)?;
    written
        .with_context(|| format!("writing {}", committed.path.display()))
        .map_err(Failure::run)?;
    say!("{}", terminal_table(&manifest, &points))?;
    sayln!(
        "merged {} of {} points from {} folder(s) into {}",
        points.len(),
        manifest.runs(),
        dirs.len(),
        committed.path.join("sweep.csv").display()
    )?;
    if points.len() < manifest.runs() {
        let have: HashSet<usize> = points.iter().map(|p| p.run(&manifest)).collect();
        let missing: Vec<String> = (0..manifest.runs())
            .filter(|k| !have.contains(k))
            .take(10)
            .map(|k| match manifest.seeds {
                None => (k + 1).to_string(),
                Some(r) => format!("{}-{}", k / r + 1, k % r + 1),
            })
            .collect();
        return Err(Failure {
            exit: Exit::RunFailed,
            error: anyhow!(
                "the merged table is incomplete: points {} … are missing (run or resume their shards)",
                missing.join(", ")
            ),
        });
    }
    Ok(())
}

/// The merged folder's files, into `dir`.
fn write_merged(
    dir: &Path,
    manifest: &Manifest,
    points: &[Point],
    plots: bool,
) -> anyhow::Result<()> {
    start_folder(dir, manifest)?;
    for p in points {
        write_json(&point_path(dir, manifest, p.run(manifest)), p)?;
    }
    write_table(dir, manifest, points, plots)
}
