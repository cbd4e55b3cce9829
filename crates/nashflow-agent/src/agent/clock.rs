//! What a wall clock can be asked for: the speed, the run's length in real time and its
//! start, checked before an agent or a launch starts, so that no time given on the command
//! line overflows a `Duration` or an `Instant`, or makes an agent wait without end.

use super::Clock;
use crate::error::AgentError;
use nashflow::scenario::Problem;
use std::time::{Duration, Instant};

/// The largest `--speed`: beyond it a sample period of real time is below what a process
/// can be scheduled to.
pub const MAX_SPEED: f64 = 1e4;

/// The longest real time a wall-clock run may take, `simulation.t_end / --speed` (about 116
/// days): a longer one is a mistake in the speed, and its instants would not fit the clock.
pub const MAX_WALL_SECONDS: f64 = 1e7;

/// The furthest in the future a wall-clock run may start (`--start-at-ms`): a day.
pub const MAX_START_AHEAD_MS: u64 = 86_400_000;

/// Refuses a clock agents cannot keep for `problem`: a speed that is not positive or above
/// [`MAX_SPEED`], a run (or a controller period) longer than [`MAX_WALL_SECONDS`] of real
/// time, a start more than [`MAX_START_AHEAD_MS`] ahead or so far back that the run would be
/// over. Lockstep needs nothing.
///
/// # Errors
/// The flag and what is wrong with it.
pub fn check_clock(problem: &Problem, clock: Clock) -> Result<(), AgentError> {
    let Clock::Wall { start_ms, speed } = clock else {
        return Ok(());
    };
    let refuse = |key, why| Err(AgentError::Scenario { key, why });
    if !(speed.is_finite() && speed > 0.0 && speed <= MAX_SPEED) {
        return refuse(
            "--speed",
            format!("{speed}: must be positive and at most {MAX_SPEED}"),
        );
    }
    // the run, and its longest interval (a controller period may exceed a short run)
    let config = problem.sim();
    let period = config.sampling.controller.map_or(0.0, |c| c.period);
    let wall = config.t_end.max(period) / speed;
    if wall > MAX_WALL_SECONDS {
        return refuse(
            "--speed",
            format!(
                "{speed}: the run would take max(simulation.t_end, controller.period) / --speed = {wall:.3e} s of real time; at most {MAX_WALL_SECONDS:e} s"
            ),
        );
    }
    let (now, start) = (now_ms(), start_ms);
    let ahead = start.saturating_sub(now);
    if ahead > MAX_START_AHEAD_MS {
        return refuse(
            "--start-at-ms",
            format!("{start}: {ahead} ms from now; at most {MAX_START_AHEAD_MS} ms ahead"),
        );
    }
    // a start so far back that the run is over would take every sample at once; one a run
    // ago is a restarted agent's (plus a second for the start-up); 0 is not known yet
    let behind = now.saturating_sub(start);
    if start != 0 && behind as f64 > wall * 1e3 + 1e3 {
        return refuse(
            "--start-at-ms",
            format!(
                "{start}: {behind} ms ago, longer ago than the run lasts ({wall:.3} s of real time): it would be over"
            ),
        );
    }
    Ok(())
}

/// The real time from a wall-clock run's start to its logical time `t` at `speed`, for a
/// clock [`check_clock`] accepted and 0 ≤ t ≤ max(`simulation.t_end`, `controller.period`).
pub fn real_time(t: f64, speed: f64) -> Duration {
    Duration::from_secs_f64(t / speed)
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The instant of `ms` milliseconds since the Unix epoch (in the past, or at most
/// [`MAX_START_AHEAD_MS`] ahead as [`check_clock`] ensures; further ahead, that far).
pub fn instant_of(ms: u64) -> Instant {
    let now_ms = now_ms();
    let now = Instant::now();
    if ms >= now_ms {
        now + Duration::from_millis((ms - now_ms).min(MAX_START_AHEAD_MS))
    } else {
        now.checked_sub(Duration::from_millis(now_ms - ms))
            .unwrap_or(now)
    }
}
