//! Convergence metrics of a sampled run.
//!
//! - Settling time: the first sample time after which the relative distance
//!   ‖x − x*‖/‖x(0) − x*‖ stays ≤ a tolerance (1e-3 in summaries) until the end.
//! - Convergence rate: the asymptotic exponential rate, −slope of a least-squares line through
//!   ln‖x − x*‖ against t over the samples whose relative distance lies in [1e-9, 1e-5] after
//!   it first drops below 1e-1: the tail of the exponential phase, where the slowest mode that
//!   the decisions see dominates, above the integration-error floor. (Over [1e-9, 1e-1] the fit
//!   would average the slowest modes: 0.0234/s instead of 0.0204/s for Example 2, whose two
//!   slowest modes enter the decisions with weights 0.03 and 0.5.) Falls back to [1e-9, 1e-1],
//!   then to every sample above the round-off floor (1e-12 relative), when a window has fewer
//!   than 3 points.

/// The settling time of `relative` (sampled at `times`) for `tolerance`; `None` if the last
/// sample is above it.
pub fn settling_time(times: &[f64], relative: &[f64], tolerance: f64) -> Option<f64> {
    match relative.iter().rposition(|&r| r > tolerance || r.is_nan()) {
        None => times.first().copied(),
        Some(k) if k + 1 < times.len() => Some(times[k + 1]),
        Some(_) => None,
    }
}

/// The fitted exponential convergence rate (1/s) of `distance`; `None` when fewer than 3
/// usable samples exist.
pub fn convergence_rate(times: &[f64], distance: &[f64]) -> Option<f64> {
    let d0 = distance.first().copied().filter(|d| *d > 0.0)?;
    let start = distance.iter().position(|d| d / d0 <= 1e-1).unwrap_or(0);
    let window = |lo: f64, hi: f64| -> Vec<(f64, f64)> {
        times
            .iter()
            .zip(distance)
            .skip(start)
            .filter(|(_, d)| (lo..=hi).contains(&(*d / d0)))
            .map(|(t, d)| (*t, d.ln()))
            .collect()
    };
    let mut points = window(1e-9, 1e-5);
    if points.len() < 3 {
        points = window(1e-9, 1e-1);
    }
    if points.len() < 3 {
        // above the round-off floor: a run that decays within a few samples ends flat there
        points = times
            .iter()
            .zip(distance)
            .filter(|(_, d)| **d > ROUND_OFF_FLOOR * d0)
            .map(|(t, d)| (*t, d.ln()))
            .collect();
    }
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let (mt, ml) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (t, l)| (a + t / n, b + l / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(sxy, sxx), (t, l)| {
        (sxy + (t - mt) * (l - ml), sxx + (t - mt).powi(2))
    });
    (sxx > 0.0).then(|| -sxy / sxx)
}

/// Relative distance below which a distance is round-off, not decay.
const ROUND_OFF_FLOOR: f64 = 1e-12;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_of_an_exact_exponential() {
        let times: Vec<f64> = (0..200).map(|k| k as f64 * 0.1).collect();
        let d: Vec<f64> = times.iter().map(|t| 3.0 * (-0.7 * t).exp()).collect();
        let rate = convergence_rate(&times, &d).unwrap();
        assert!((rate - 0.7).abs() < 1e-10, "{rate}");
        let rel: Vec<f64> = d.iter().map(|v| v / 3.0).collect();
        let ts = settling_time(&times, &rel, 1e-3).unwrap();
        // e^{-0.7 t} <= 1e-3  <=>  t >= 9.868
        assert!((ts - 9.9).abs() < 1e-9, "{ts}");
    }

    #[test]
    fn a_decay_faster_than_the_samples_is_fitted_above_the_round_off_floor() {
        // e^{-20 t} sampled every 0.5 s: 1, 4.5e-5, 2.1e-9, then the floor for good
        let times: Vec<f64> = (0..100).map(|k| k as f64 * 0.5).collect();
        let d: Vec<f64> = times.iter().map(|t| (-20.0 * t).exp().max(1e-15)).collect();
        let rate = convergence_rate(&times, &d).unwrap();
        assert!((rate - 20.0).abs() < 1e-9, "{rate}");
    }

    #[test]
    fn never_settles() {
        assert_eq!(settling_time(&[0.0, 1.0], &[1.0, 0.5], 1e-3), None);
        assert_eq!(settling_time(&[0.0, 1.0], &[1e-4, 1e-5], 1e-3), Some(0.0));
    }
}
