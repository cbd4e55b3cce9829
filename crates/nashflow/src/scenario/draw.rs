//! Seeded per-player draws, `{ uniform = [lo, hi], seed = s }`, resolved into explicit lists
//! before anything else reads the scenario (so `scenario.resolved.toml` lists the values and
//! any other tool can rebuild the same problem without our generator).

use super::ScenarioError;
use super::spec::{Draw, NormalDraw, ParamSpec, Rows, Values};
use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
use std::collections::BTreeMap;
use std::path::Path;

/// `count` values of `draw`, or an error naming `key` if the range is not finite and ordered.
pub(super) fn sample(
    file: &Path,
    key: &str,
    draw: &Draw,
    count: usize,
) -> Result<Vec<f64>, ScenarioError> {
    let [lo, hi] = draw.uniform;
    if !(lo.is_finite() && hi.is_finite() && lo <= hi && (hi - lo).is_finite()) {
        return Err(super::context::Ctx { file }.err(
            format!("{key}.uniform"),
            format!("[{lo:?}, {hi:?}] must be finite with lo ≤ hi, and hi − lo finite"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(draw.seed);
    Ok((0..count)
        .map(|_| {
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        })
        .collect())
}

/// `count` normal values of `draw`, or an error naming `key` if the mean or the standard
/// deviation is not usable.
pub(super) fn sample_normal(
    file: &Path,
    key: &str,
    draw: &NormalDraw,
    count: usize,
) -> Result<Vec<f64>, ScenarioError> {
    let [mean, std] = draw.normal;
    if !(std >= 0.0 && (mean.abs() + 8.0 * std).is_finite()) {
        return Err(super::context::Ctx { file }.err(
            format!("{key}.normal"),
            format!("[{mean:?}, {std:?}] must be a finite mean and a standard deviation ≥ 0"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(draw.seed);
    Ok((0..count)
        .map(|_| mean + std * rng.sample::<f64, _>(rand_distr::StandardNormal))
        .collect())
}

/// Replaces a drawn [`Values`] by its `count` values and returns them.
pub(super) fn values(
    file: &Path,
    key: &str,
    spec: &mut Values,
    count: usize,
) -> Result<Vec<f64>, ScenarioError> {
    if let Values::Drawn(d) = spec {
        *spec = Values::List(sample(file, key, d, count)?);
    }
    match spec {
        Values::List(v) => Ok(v.clone()),
        Values::Drawn(_) => unreachable!("replaced just above"),
    }
}

/// Replaces drawn [`Rows`] by `players` rows of `dim` values (player-major).
pub(super) fn rows(
    file: &Path,
    key: &str,
    spec: &mut Rows,
    players: usize,
    dim: usize,
) -> Result<(), ScenarioError> {
    if let Rows::Drawn(d) = spec {
        let flat = sample(file, key, d, players * dim)?;
        *spec = Rows::Table(flat.chunks(dim).map(<[f64]>::to_vec).collect());
    }
    Ok(())
}

/// Replaces every drawn parameter of a formula's `params` table by its per-player values.
pub(super) fn params(
    file: &Path,
    key: &str,
    spec: Option<&mut BTreeMap<String, ParamSpec>>,
    players: usize,
) -> Result<(), ScenarioError> {
    for (name, p) in spec.into_iter().flatten() {
        let key = format!("{key}.{name}");
        match p {
            ParamSpec::Drawn(d) => *p = ParamSpec::PerPlayer(sample(file, &key, d, players)?),
            ParamSpec::Normal(d) => {
                *p = ParamSpec::PerPlayer(sample_normal(file, &key, d, players)?);
            }
            ParamSpec::Scalar(_) | ParamSpec::PerPlayer(_) => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_draws_have_their_moments_and_are_checked() {
        let f = Path::new("s.toml");
        let d = NormalDraw {
            normal: [2.0, 0.5],
            seed: 4,
        };
        let a = sample_normal(f, "k", &d, 20_000).unwrap();
        assert_eq!(a, sample_normal(f, "k", &d, 20_000).unwrap());
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (a.len() - 1) as f64;
        // standard errors: 0.5/√20000 ≈ 0.0035 for the mean, ≈ 0.0025 for the std
        assert!((mean - 2.0).abs() < 0.015, "{mean}");
        assert!((var.sqrt() - 0.5).abs() < 0.012, "{var}");
        let bad = NormalDraw {
            normal: [0.0, -1.0],
            seed: 1,
        };
        let e = sample_normal(f, "dynamics.unknown.w", &bad, 3)
            .unwrap_err()
            .to_string();
        assert!(e.contains("dynamics.unknown.w.normal"), "{e}");
    }

    #[test]
    fn draws_are_seeded_uniform_and_checked() {
        let f = Path::new("s.toml");
        let d = Draw {
            uniform: [2.0, 3.0],
            seed: 9,
        };
        let a = sample(f, "k", &d, 1000).unwrap();
        assert_eq!(a, sample(f, "k", &d, 1000).unwrap());
        assert!(a.iter().all(|v| (2.0..=3.0).contains(v)));
        let mean = a.iter().sum::<f64>() / 1000.0;
        assert!((mean - 2.5).abs() < 0.03, "{mean}"); // sd of the mean ≈ 0.009
        let other = sample(
            f,
            "k",
            &Draw {
                seed: 10,
                ..d.clone()
            },
            1000,
        )
        .unwrap();
        assert_ne!(a, other);
        let bad = Draw {
            uniform: [3.0, 2.0],
            seed: 1,
        };
        let e = sample(f, "game.cost.a", &bad, 3).unwrap_err().to_string();
        assert!(
            e.contains("game.cost.a.uniform") && e.contains("lo ≤ hi"),
            "{e}"
        );
    }
}
