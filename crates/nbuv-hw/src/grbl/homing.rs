//! How long a `$H` cycle may take, from the board's own settings.
//!
//! GRBL 1.1h sends nothing during homing (not even status reports) until
//! its `ok` or an alarm, so the host cannot watch progress: it can only
//! wait, bounded by the longest cycle the settings allow. GRBL's
//! `limits_go_home` runs, per homing cycle, four moves: the seek towards
//! the switches over 1.5 × `$13x` at `$25`, a pull-off of `$27` at `$25`,
//! the locate over 5 × `$27` at `$24`, and the final pull-off of `$27` at
//! `$25`, each followed by the `$26` debounce delay. The bound below adds
//! those moves for every axis as if each were homed in its own cycle (the
//! stock cycles home Z, then X and Y together, which is shorter), each move
//! with the time to accelerate and decelerate at `$12x`.

use std::collections::BTreeMap;
use std::time::Duration;

/// GRBL's `HOMING_AXIS_SEARCH_SCALAR`.
const SEARCH_SCALAR: f64 = 1.5;
/// GRBL's `HOMING_AXIS_LOCATE_SCALAR`.
const LOCATE_SCALAR: f64 = 5.0;
/// Stock GRBL 1.1h defaults for a setting the board did not list.
const DEFAULT_FEED_MM_PER_MIN: f64 = 25.0;
const DEFAULT_SEEK_MM_PER_MIN: f64 = 500.0;
const DEFAULT_DEBOUNCE_MS: f64 = 250.0;
const DEFAULT_PULLOFF_MM: f64 = 1.0;
const DEFAULT_TRAVEL_MM: f64 = 200.0;
const DEFAULT_ACCEL_MM_PER_S2: f64 = 10.0;

/// Relative margin on the computed cycle time.
pub const HOMING_MARGIN_FACTOR: f64 = 1.25;
/// Fixed margin added (serial latency, the host's own scheduling).
pub const HOMING_MARGIN: Duration = Duration::from_secs(3);

fn setting(s: &BTreeMap<u32, f64>, n: u32, default: f64) -> f64 {
    match s.get(&n) {
        Some(v) if v.is_finite() && *v > 0.0 => *v,
        _ => default,
    }
}

/// Time of a straight move of `dist_mm` at `rate_mm_per_min` with
/// acceleration `accel_mm_per_s2` (a trapezoid; a triangle if too short),
/// seconds.
pub fn move_time_s(dist_mm: f64, rate_mm_per_min: f64, accel_mm_per_s2: f64) -> f64 {
    let v = rate_mm_per_min / 60.0;
    let a = accel_mm_per_s2;
    if dist_mm <= 0.0 {
        return 0.0;
    }
    if dist_mm >= v * v / a {
        dist_mm / v + v / a
    } else {
        2.0 * (dist_mm / a).sqrt()
    }
}

/// The longest homing cycle the settings allow, seconds of machine time
/// (without margin). Axes are the `$130`, `$131`, ... entries listed.
pub fn homing_cycle_bound_s(settings: &BTreeMap<u32, f64>) -> f64 {
    let feed = setting(settings, 24, DEFAULT_FEED_MM_PER_MIN);
    let seek = setting(settings, 25, DEFAULT_SEEK_MM_PER_MIN);
    let debounce_s = setting(settings, 26, DEFAULT_DEBOUNCE_MS) / 1000.0;
    let pulloff = setting(settings, 27, DEFAULT_PULLOFF_MM);
    let mut axes: Vec<u32> = (0..6)
        .filter(|i| settings.contains_key(&(130 + i)))
        .collect();
    if axes.is_empty() {
        axes = vec![0, 1, 2];
    }
    axes.iter()
        .map(|&i| {
            let travel = setting(settings, 130 + i, DEFAULT_TRAVEL_MM);
            let accel = setting(settings, 120 + i, DEFAULT_ACCEL_MM_PER_S2);
            move_time_s(SEARCH_SCALAR * travel, seek, accel)
                + move_time_s(pulloff, seek, accel)
                + move_time_s(LOCATE_SCALAR * pulloff, feed, accel)
                + move_time_s(pulloff, seek, accel)
                + 4.0 * debounce_s
        })
        .sum()
}

/// The deadline of a `$H` on a board with these settings: the longest
/// cycle divided by `time_scale` (machine seconds per wall-clock second:
/// 1 for a real board, more for an emulator running fast), times
/// [`HOMING_MARGIN_FACTOR`], plus [`HOMING_MARGIN`].
pub fn homing_deadline(settings: &BTreeMap<u32, f64>, time_scale: f64) -> Duration {
    let scale = if time_scale.is_finite() && time_scale > 0.0 {
        time_scale
    } else {
        1.0
    };
    let s = homing_cycle_bound_s(settings) / scale * HOMING_MARGIN_FACTOR;
    Duration::from_secs_f64(s.min(3600.0)) + HOMING_MARGIN
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stock() -> BTreeMap<u32, f64> {
        [
            (24, 25.0),
            (25, 500.0),
            (26, 250.0),
            (27, 1.0),
            (120, 10.0),
            (121, 10.0),
            (122, 10.0),
            (130, 200.0),
            (131, 200.0),
            (132, 200.0),
        ]
        .into_iter()
        .collect()
    }

    #[test]
    fn move_time_is_a_trapezoid_or_a_triangle() {
        // 300 mm at 500 mm/min (8.333 mm/s), 10 mm/s²: cruise 36 s + 0.8333 s.
        assert!((move_time_s(300.0, 500.0, 10.0) - (36.0 + 0.833_333)).abs() < 1e-5);
        // 1 mm at 500 mm/min, 10 mm/s²: v²/a = 6.94 mm > 1 mm, triangle 2*sqrt(0.1).
        assert!((move_time_s(1.0, 500.0, 10.0) - 0.632_456).abs() < 1e-5);
        assert_eq!(move_time_s(0.0, 500.0, 10.0), 0.0);
    }

    #[test]
    fn stock_board_bound_by_hand() {
        // Per axis: seek 300 mm at 500 mm/min = 36.833 s; two pull-offs of
        // 1 mm = 0.632 s each; locate 5 mm at 25 mm/min (0.4167 mm/s,
        // v²/a = 0.017 mm): 12 s + 0.0417 s; debounce 4 x 0.25 s.
        let per_axis = 36.833_333 + 2.0 * 0.632_456 + 12.041_667 + 1.0;
        let b = homing_cycle_bound_s(&stock());
        assert!((b - 3.0 * per_axis).abs() < 1e-4, "{b}");
        let d = homing_deadline(&stock(), 1.0).as_secs_f64();
        assert!((d - (3.0 * per_axis * 1.25 + 3.0)).abs() < 1e-3, "{d}");
        // An emulator at 20x real time: the cycle part shrinks, not the margin.
        let d20 = homing_deadline(&stock(), 20.0).as_secs_f64();
        assert!(
            (d20 - (3.0 * per_axis * 1.25 / 20.0 + 3.0)).abs() < 1e-3,
            "{d20}"
        );
    }

    #[test]
    fn longer_travel_or_slower_seek_gives_a_longer_deadline() {
        let base = homing_deadline(&stock(), 1.0);
        let mut s = stock();
        s.insert(130, 600.0);
        assert!(homing_deadline(&s, 1.0) > base);
        let mut s = stock();
        s.insert(25, 250.0);
        assert!(homing_deadline(&s, 1.0) > base);
        // Missing or nonsense settings fall back to stock defaults.
        let mut s = stock();
        s.insert(25, f64::NAN);
        s.remove(&24);
        assert_eq!(homing_deadline(&s, 1.0), base);
        assert_eq!(homing_deadline(&stock(), 0.0), base);
    }
}
