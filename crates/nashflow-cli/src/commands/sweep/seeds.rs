//! `sweep --seeds K`: every grid point repeated over K seeds (repetition r re-draws every
//! seeded draw of the scenario from `seed + r`), summarised per point by the median and the
//! 5–95 % range of the settling time and of the final relative distance (`seeds.csv`), and by
//! the same quantiles of the relative distance at every sample (`bands.csv`, `band.png`).
//!
//! A run that never settled counts as settling at +∞, and a run that stopped early (diverged,
//! failed) as +∞ from its last sample on, so a quantile is +∞ when that share of the runs is.
//! Quantiles interpolate linearly between order statistics (the usual "type 7" definition):
//! written here because it is three lines and no statistics crate is otherwise needed.

use super::{Manifest, Point};
use crate::output;
use anyhow::anyhow;
use std::path::Path;

/// The median and the 5 % and 95 % quantiles of some runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// 5 %.
    pub p05: f64,
    /// 50 %.
    pub median: f64,
    /// 95 %.
    pub p95: f64,
}

impl Spread {
    /// Of `values` (NaN counts as +∞); `None` when empty.
    pub fn of(values: impl Iterator<Item = f64>) -> Option<Spread> {
        let mut sorted: Vec<f64> = values
            .map(|v| if v.is_nan() { f64::INFINITY } else { v })
            .collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        Some(Spread {
            p05: quantile(&sorted, 0.05),
            median: quantile(&sorted, 0.5),
            p95: quantile(&sorted, 0.95),
        })
    }
}

/// The q-quantile of non-empty ascending `sorted`, linear between order statistics.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (sorted[h.floor() as usize], sorted[h.ceil() as usize]);
    if lo == hi {
        lo // also ∞ = ∞, where the interpolation would give NaN
    } else {
        lo + (h - h.floor()) * (hi - lo)
    }
}

/// One grid point over its seeds.
pub struct Summary<'p> {
    /// The point's runs (one per seed finished so far).
    pub runs: Vec<&'p Point>,
    /// Settling time.
    pub settling: Spread,
    /// Final relative distance.
    pub distance: Spread,
}

/// The points of `points` (every run of a `--seeds` sweep) grouped by grid point, in grid
/// order.
pub fn summarise(points: &[Point]) -> Vec<Summary<'_>> {
    let mut groups: Vec<Vec<&Point>> = Vec::new();
    for p in points {
        match groups.last_mut() {
            Some(g) if g[0].index == p.index => g.push(p),
            _ => groups.push(vec![p]),
        }
    }
    groups
        .into_iter()
        .map(|runs| Summary {
            settling: Spread::of(
                runs.iter()
                    .map(|p| p.settling_time.unwrap_or(f64::INFINITY)),
            )
            .expect("a group has runs"),
            distance: Spread::of(
                runs.iter()
                    .map(|p| p.final_relative_distance.unwrap_or(f64::INFINITY)),
            )
            .expect("a group has runs"),
            runs,
        })
        .collect()
}

/// The quantiles of the relative distance over `runs` at each sample of the longest run.
pub fn band(runs: &[&Point]) -> (Vec<f64>, Vec<Spread>) {
    let times = runs
        .iter()
        .map(|p| &p.times)
        .max_by_key(|t| t.len())
        .cloned()
        .unwrap_or_default();
    let spreads = (0..times.len())
        .map(|k| {
            let at = runs
                .iter()
                .map(|p| p.relative_distance.get(k).copied().unwrap_or(f64::INFINITY));
            Spread::of(at).expect("a group has runs")
        })
        .collect();
    (times, spreads)
}

fn number(v: f64) -> String {
    if v.is_finite() {
        format!("{v:e}")
    } else {
        "inf".into()
    }
}

/// `seeds.csv` and `bands.csv` (and `band.png`/`.svg` with `plots`) into `out`.
pub fn write(out: &Path, manifest: &Manifest, points: &[Point], plots: bool) -> anyhow::Result<()> {
    let summaries = summarise(points);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head = vec!["point".to_owned()];
    head.extend(manifest.grid.iter().map(|a| a.key.clone()));
    head.extend(
        [
            "runs",
            "converged",
            "settling_time_median",
            "settling_time_p05",
            "settling_time_p95",
            "final_relative_distance_median",
            "final_relative_distance_p05",
            "final_relative_distance_p95",
        ]
        .map(String::from),
    );
    w.write_record(&head)?;
    for s in &summaries {
        let first = s.runs[0];
        let mut row = vec![first.point.to_string()];
        row.extend(first.values.iter().cloned());
        row.push(s.runs.len().to_string());
        row.push(s.runs.iter().filter(|p| p.converged).count().to_string());
        for spread in [s.settling, s.distance] {
            row.extend([spread.median, spread.p05, spread.p95].map(number));
        }
        w.write_record(row)?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow!("{e}"))?;
    output::write_atomic(&out.join("seeds.csv"), &bytes)?;

    let bands: Vec<(usize, Vec<f64>, Vec<Spread>)> = summaries
        .iter()
        .map(|s| {
            let (t, spread) = band(&s.runs);
            (s.runs[0].point, t, spread)
        })
        .collect();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["point", "t", "median", "p05", "p95"])?;
    for (point, times, spreads) in &bands {
        for (t, s) in times.iter().zip(spreads) {
            w.write_record([
                point.to_string(),
                number(*t),
                number(s.median),
                number(s.p05),
                number(s.p95),
            ])?;
        }
    }
    let bytes = w.into_inner().map_err(|e| anyhow!("{e}"))?;
    output::write_atomic(&out.join("bands.csv"), &bytes)?;
    if plots {
        draw(out, manifest, &summaries, &bands)?;
    }
    Ok(())
}

/// The per-point table for the terminal.
pub fn terminal(manifest: &Manifest, points: &[Point]) -> String {
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.3e}")
        } else {
            "never".into()
        }
    };
    let keys: Vec<String> = manifest
        .grid
        .iter()
        .map(|a| format!("{:>16}", a.key))
        .collect();
    let mut s = format!(
        "{:>5}  {}  {:>9}  {:>31}  {:>31}\n",
        "point",
        keys.join(" "),
        "converged",
        "settling: median [5 %, 95 %]",
        "final dist: median [5 %, 95 %]"
    );
    for g in summarise(points) {
        let first = g.runs[0];
        let values: Vec<String> = first.values.iter().map(|v| format!("{v:>16}")).collect();
        let spread = |s: Spread| format!("{} [{}, {}]", f(s.median), f(s.p05), f(s.p95));
        s.push_str(&format!(
            "{:>5}  {}  {:>9}  {:>31}  {:>31}\n",
            first.point,
            values.join(" "),
            format!(
                "{}/{}",
                g.runs.iter().filter(|p| p.converged).count(),
                g.runs.len()
            ),
            spread(g.settling),
            spread(g.distance)
        ));
    }
    s
}

/// The most points the band figure draws (more would be unreadable; `bands.csv` has them all).
const MAX_BANDS: usize = 10;

fn draw(
    out: &Path,
    manifest: &Manifest,
    summaries: &[Summary<'_>],
    bands: &[(usize, Vec<f64>, Vec<Spread>)],
) -> anyhow::Result<()> {
    let columns: Vec<[Vec<f64>; 3]> = bands
        .iter()
        .take(MAX_BANDS)
        .map(|(_, _, s)| {
            [
                s.iter().map(|v| v.median).collect(),
                s.iter().map(|v| v.p05).collect(),
                s.iter().map(|v| v.p95).collect(),
            ]
        })
        .collect();
    let curves: Vec<crate::plots::Curve<'_>> = bands
        .iter()
        .zip(&columns)
        .zip(summaries)
        .map(|(((_, times, _), [median, lo, hi]), s)| {
            let axes: Vec<String> = manifest
                .grid
                .iter()
                .zip(&s.runs[0].values)
                .map(|(a, v)| format!("{}={v}", a.key))
                .collect();
            crate::plots::Curve {
                label: format!(
                    "point {}: {} ({} seeds)",
                    s.runs[0].point,
                    axes.join(", "),
                    s.runs.len()
                ),
                times,
                values: median,
                band: Some((lo, hi)),
            }
        })
        .collect();
    let name = manifest
        .scenario
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("sweep");
    let title = if bands.len() > MAX_BANDS {
        format!(
            "{name}: relative distance over seeds (points 1–{MAX_BANDS} of {}; all in bands.csv)",
            bands.len()
        )
    } else {
        format!("{name}: relative distance over seeds")
    };
    crate::plots::render_band(out, &title, &curves)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_and_infinity_propagates() {
        let s = Spread::of([3.0, 1.0, 2.0, 4.0, 5.0].into_iter()).unwrap();
        assert_eq!(s.median, 3.0);
        assert!(
            (s.p05 - 1.2).abs() < 1e-12 && (s.p95 - 4.8).abs() < 1e-12,
            "{s:?}"
        );
        // two of five never settled: the median is finite, the 95 % is not
        let s = Spread::of([1.0, f64::INFINITY, 2.0, f64::NAN, 3.0].into_iter()).unwrap();
        assert_eq!(s.median, 3.0);
        assert_eq!(s.p95, f64::INFINITY);
        assert_eq!(Spread::of(std::iter::empty()), None);
    }
}
