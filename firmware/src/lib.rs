//! Motion-controller firmware core for the nbuv plotter rig.
//!
//! `#![no_std]`: everything here runs on the controller board; pin and timer
//! access will go through embedded-hal traits. The hardware issue fills this
//! crate with the GRBL 1.1 line protocol, the planner and the emulator. What
//! lives here now is the rig's settings profile, which the host compares
//! against what a connected controller reports (`$$`).
#![no_std]

/// One axis of the rig's profile: the GRBL `$10x`, `$11x`, `$12x`, `$13x`
/// settings for that axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisProfile {
    /// Steps per millimetre (`$100`..).
    pub steps_per_mm: f32,
    /// Maximum rate, mm/min (`$110`..).
    pub max_rate_mm_per_min: f32,
    /// Acceleration, mm/s^2 (`$120`..).
    pub accel_mm_per_s2: f32,
    /// Maximum travel, mm (`$130`..).
    pub max_travel_mm: f32,
}

/// The default plotter profile: camera carriage X Y, light carriage A B.
pub const DEFAULT_AXES: [AxisProfile; 4] = [
    AxisProfile {
        steps_per_mm: 80.0,
        max_rate_mm_per_min: 3000.0,
        accel_mm_per_s2: 200.0,
        max_travel_mm: 600.0,
    },
    AxisProfile {
        steps_per_mm: 80.0,
        max_rate_mm_per_min: 3000.0,
        accel_mm_per_s2: 200.0,
        max_travel_mm: 400.0,
    },
    AxisProfile {
        steps_per_mm: 80.0,
        max_rate_mm_per_min: 3000.0,
        accel_mm_per_s2: 200.0,
        max_travel_mm: 600.0,
    },
    AxisProfile {
        steps_per_mm: 80.0,
        max_rate_mm_per_min: 3000.0,
        accel_mm_per_s2: 200.0,
        max_travel_mm: 400.0,
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_physical() {
        for a in DEFAULT_AXES {
            assert!(a.steps_per_mm > 0.0 && a.max_rate_mm_per_min > 0.0);
            assert!(a.accel_mm_per_s2 > 0.0 && a.max_travel_mm > 0.0);
        }
    }
}
