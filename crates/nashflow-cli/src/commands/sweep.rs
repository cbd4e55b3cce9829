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

use super::{execute, interrupt_flag};
use crate::exit::{Exit, Failure, bad_input};
use crate::folder;
use crate::output;
use crate::say::{say, sayln};
use anyhow::{Context, anyhow};
use nashflow::scenario::Problem;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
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
    /// [`FOLDER_FORMAT`] (absent, read as 1, in folders of earlier versions).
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

/// Runs one point; `None` when interrupted (nothing is recorded, `--resume` reruns it).
fn run_point(manifest: &Manifest, index: usize, epoch: Instant) -> Option<Point> {
    let started = epoch.elapsed().as_secs_f64();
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
    };
    let outcome = (|| -> anyhow::Result<Option<output::Summary>> {
        let scenario = Problem::load(&manifest.scenario, &point_overrides(manifest, &values))?;
        let ran = execute(scenario, &manifest.scenario, true).map_err(|f| f.error)?;
        if matches!(
            ran.result.stop,
            nashflow::sim::StopReason::Interrupted { .. }
        ) {
            return Ok(None);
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

/// Lower-case hex SHA-256 of `bytes`.
fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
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

/// The file of the point of 0-based `index` in a sweep folder (named by its 1-based number).
fn point_path(out: &Path, index: usize) -> PathBuf {
    out.join("points").join(format!("{}.json", index + 1))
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
    points.sort_by_key(|p| p.index);
    Ok(points)
}

/// The sweep's folder, locked for this sweep and checked (or, with `--resume`, matched against
/// the manifest it was started with), and the points it already holds.
fn prepare_folder(
    args: &Args<'_>,
    manifest: &mut Manifest,
) -> Result<(PathBuf, folder::Lock, Vec<Point>), Failure> {
    // the first point's scenario must build: a wrong key or file is bad input for the sweep
    let first = Problem::load(
        args.path,
        &point_overrides(manifest, &values_of(&manifest.grid, 0)),
    )
    .map_err(bad_input)?;
    let mut name = format!("{}-sweep", first.spec().scenario.name);
    if let Some([k, m]) = manifest.shard {
        name.push_str(&format!("-{k}of{m}"));
    }
    manifest.resolved_sha256 = sha256_hex(first.to_toml().as_bytes());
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
    let shard = args.shard.map(|s| s.0);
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
    let mut manifest = Manifest {
        format: FOLDER_FORMAT,
        scenario: args.path.to_path_buf(),
        resolved_sha256: String::new(),
        overrides: args.overrides.to_vec(),
        points,
        grid,
        shard,
    };
    let (out, _lock, done) = prepare_folder(args, &mut manifest)?;
    start_folder(&out, &manifest).map_err(Failure::run)?;

    let mine: Vec<usize> = (0..manifest.points)
        .filter(|k| shard.is_none_or(|[s, m]| k % m == s - 1))
        .collect();
    let todo: Vec<usize> = mine
        .iter()
        .copied()
        .filter(|k| !done.iter().any(|p| p.index == *k))
        .collect();
    let bar = indicatif::ProgressBar::new(mine.len() as u64)
        .with_position((mine.len() - todo.len()) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} points, ETA {eta}",
        )
        .expect("valid template"),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(Failure::run)?;
    let epoch = Instant::now();
    let written: Vec<anyhow::Result<()>> = pool.install(|| {
        todo.par_iter()
            .with_max_len(1)
            .filter_map(|&k| {
                if interrupt_flag().load(Ordering::Relaxed) {
                    return None;
                }
                let point = run_point(&manifest, k, epoch)?;
                let r = write_json(&point_path(&out, k), &point);
                bar.inc(1);
                Some(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = epoch.elapsed().as_secs_f64();
    for r in written {
        r.map_err(Failure::run)?;
    }
    let points = read_points(&out).map_err(Failure::run)?;
    let ran = points.len() - done.len().min(points.len());
    write_table(&out, &manifest, &points, args.plots).map_err(Failure::run)?;
    say!("{}", terminal_table(&manifest, &points))?;
    let busy: f64 = points
        .iter()
        .filter(|p| !done.iter().any(|d| d.index == p.index))
        .map(|p| p.wall_seconds)
        .sum();
    sayln!(
        "{ran} points run in {wall:.2} s with {jobs} job(s) ({:.2} points/s; busy {:.0} % of {jobs} job(s)); table: {}",
        ran as f64 / wall.max(1e-9),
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

/// The most points a sweep accepts.
pub const MAX_POINTS: usize = 10_000_000;

/// The most jobs `--jobs` accepts.
pub const MAX_JOBS: usize = 256;

/// The CSV header: the axes, then the outcome columns.
fn header(manifest: &Manifest) -> Vec<String> {
    let mut h = vec!["point".to_owned()];
    h.extend(manifest.grid.iter().map(|a| a.key.clone()));
    h.extend(
        [
            "stop_kind",
            "converged",
            "settling_time",
            "convergence_rate",
            "final_relative_distance",
            "steps",
            "wall_seconds",
            "message",
        ]
        .map(String::from),
    );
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
    if plots && manifest.grid.len() == 2 && points.len() == manifest.points {
        crate::plots::render_heatmap(out, &heatmap(manifest, points))?;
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
        cells: points
            .iter()
            .map(|p| (p.final_relative_distance, p.settling_time))
            .collect(),
    }
}

/// The table for the terminal.
fn terminal_table(manifest: &Manifest, points: &[Point]) -> String {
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
            if !points.iter().any(|q| q.index == p.index) {
                points.push(p);
            }
        }
        manifest.get_or_insert(m);
    }
    let Some(manifest) = manifest else {
        return Err(bad_input(anyhow!("give at least one sweep folder")));
    };
    points.sort_by_key(|p| p.index);
    let staged = folder::stage(out, force)?;
    let written = write_merged(staged.dir(), &manifest, &points, plots);
    let committed = staged
        .commit(written.is_ok() && points.len() == manifest.points)
        .with_context(|| format!("writing {}", out.display()))
        .map_err(Failure::run)?;
    written
        .with_context(|| format!("writing {}", committed.path.display()))
        .map_err(Failure::run)?;
    say!("{}", terminal_table(&manifest, &points))?;
    sayln!(
        "merged {} of {} points from {} folder(s) into {}",
        points.len(),
        manifest.points,
        dirs.len(),
        committed.path.join("sweep.csv").display()
    )?;
    if points.len() < manifest.points {
        let missing: Vec<String> = (0..manifest.points)
            .filter(|k| !points.iter().any(|p| p.index == *k))
            .take(10)
            .map(|k| (k + 1).to_string())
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
        write_json(&point_path(dir, p.index), p)?;
    }
    write_table(dir, manifest, points, plots)
}
