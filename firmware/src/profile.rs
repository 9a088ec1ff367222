//! The rig's settings profile: every GRBL `$N` setting the firmware knows,
//! with the rig's defaults. The host compares this profile against what a
//! connected controller reports for `$$`.
//!
//! Axes follow grblHAL's numbering: X Y Z A B have indices 0..4 and the
//! per-axis settings are `$100+i` (steps/mm), `$110+i` (max rate),
//! `$120+i` (acceleration), `$130+i` (max travel). The rig's camera carriage
//! is X Y, the light carriage A B; Z exists (stock boards have it) but the
//! rig does not use it.

/// Number of axes the firmware drives (X Y Z A B).
pub const N_AXIS: usize = 5;

/// Axis letters in index order.
pub const AXIS_LETTERS: [u8; N_AXIS] = *b"XYZAB";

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
    /// Maximum travel, mm (`$130`..). Machine space is `[-max_travel, 0]`
    /// (stock GRBL convention).
    pub max_travel_mm: f32,
}

const CARRIAGE: AxisProfile = AxisProfile {
    steps_per_mm: 80.0,
    max_rate_mm_per_min: 3000.0,
    accel_mm_per_s2: 200.0,
    max_travel_mm: 600.0,
};

/// The default plotter axes in grblHAL order X Y Z A B: camera carriage
/// X (600 mm) Y (400 mm), unused Z (100 mm), light carriage A (600 mm)
/// B (400 mm).
pub const DEFAULT_AXES: [AxisProfile; N_AXIS] = [
    CARRIAGE,
    AxisProfile {
        max_travel_mm: 400.0,
        ..CARRIAGE
    },
    AxisProfile {
        max_travel_mm: 100.0,
        ..CARRIAGE
    },
    CARRIAGE,
    AxisProfile {
        max_travel_mm: 400.0,
        ..CARRIAGE
    },
];

/// All settings of the firmware (what `$$` lists), with their GRBL numbers
/// in the field docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigProfile {
    /// `$0` step pulse, microseconds.
    pub step_pulse_us: u8,
    /// `$1` step idle delay, milliseconds.
    pub step_idle_delay_ms: u8,
    /// `$2` step port invert mask (bit i = axis i).
    pub step_invert_mask: u8,
    /// `$3` direction port invert mask.
    pub dir_invert_mask: u8,
    /// `$4` step enable invert (boolean).
    pub step_enable_invert: bool,
    /// `$5` limit pins invert (boolean).
    pub limit_invert: bool,
    /// `$6` probe pin invert (boolean).
    pub probe_invert: bool,
    /// `$10` status report mask (bit 0: MPos instead of WPos, bit 1: buffer state).
    pub status_report_mask: u8,
    /// `$11` junction deviation, mm (reported; blocks stop at junctions here).
    pub junction_deviation_mm: f32,
    /// `$12` arc tolerance, mm (reported; arcs are not supported).
    pub arc_tolerance_mm: f32,
    /// `$13` report in inches (boolean; only 0 is supported).
    pub report_inches: bool,
    /// `$20` soft limits (boolean; needs `$22=1`).
    pub soft_limits: bool,
    /// `$21` hard limits (boolean).
    pub hard_limits: bool,
    /// `$22` homing cycle enabled (boolean).
    pub homing: bool,
    /// `$23` homing direction invert mask: bit i set = axis i homes towards negative.
    pub homing_dir_mask: u8,
    /// `$24` homing locate feed rate, mm/min.
    pub homing_feed_mm_per_min: f32,
    /// `$25` homing seek rate, mm/min.
    pub homing_seek_mm_per_min: f32,
    /// `$26` homing switch debounce, milliseconds.
    pub homing_debounce_ms: u16,
    /// `$27` homing pull-off distance, mm.
    pub homing_pulloff_mm: f32,
    /// `$30` maximum spindle speed (S value for 100 % LED duty).
    pub spindle_max: f32,
    /// `$31` minimum spindle speed (S value for the lowest non-zero duty).
    pub spindle_min: f32,
    /// `$32` laser mode (boolean; keep 0 for a lamp).
    pub laser_mode: bool,
    /// Per-axis settings, index order X Y Z A B.
    pub axes: [AxisProfile; N_AXIS],
}

/// The rig's default profile: homing, soft and hard limits on, homing towards
/// positive (machine zero at the home switch, travel `[-max_travel, 0]`),
/// LED duty 0..100 % for `S0`..`S1000`.
pub const DEFAULT_PROFILE: RigProfile = RigProfile {
    step_pulse_us: 10,
    step_idle_delay_ms: 25,
    step_invert_mask: 0,
    dir_invert_mask: 0,
    step_enable_invert: false,
    limit_invert: false,
    probe_invert: false,
    status_report_mask: 1,
    junction_deviation_mm: 0.010,
    arc_tolerance_mm: 0.002,
    report_inches: false,
    soft_limits: true,
    hard_limits: true,
    homing: true,
    homing_dir_mask: 0,
    homing_feed_mm_per_min: 100.0,
    homing_seek_mm_per_min: 2000.0,
    homing_debounce_ms: 250,
    homing_pulloff_mm: 2.0,
    spindle_max: 1000.0,
    spindle_min: 0.0,
    laser_mode: false,
    axes: DEFAULT_AXES,
};

/// The rig's profile on boards without limit switches (`homing = "none"`):
/// homing, soft and hard limits off (GRBL needs `$22=1` for `$20=1`); the
/// host enforces the envelope and sets the origin with `G10 L20 P1`.
pub const NO_SWITCHES_PROFILE: RigProfile = RigProfile {
    soft_limits: false,
    hard_limits: false,
    homing: false,
    ..DEFAULT_PROFILE
};

const STOCK_AXIS: AxisProfile = AxisProfile {
    steps_per_mm: 250.0,
    max_rate_mm_per_min: 500.0,
    accel_mm_per_s2: 10.0,
    max_travel_mm: 200.0,
};

/// A fresh stock GRBL 1.1h board (`defaults.h`, `DEFAULTS_GENERIC`, what
/// `$RST=$` restores): homing, soft and hard limits off, 250 steps/mm,
/// 500 mm/min, 10 mm/s², 200 mm travel on every axis. The rig refuses it
/// until `nbuv rig settings --write` has written [`DEFAULT_PROFILE`].
pub const STOCK_GRBL_1_1H_PROFILE: RigProfile = RigProfile {
    step_pulse_us: 10,
    step_idle_delay_ms: 25,
    step_invert_mask: 0,
    dir_invert_mask: 0,
    step_enable_invert: false,
    limit_invert: false,
    probe_invert: false,
    status_report_mask: 1,
    junction_deviation_mm: 0.010,
    arc_tolerance_mm: 0.002,
    report_inches: false,
    soft_limits: false,
    hard_limits: false,
    homing: false,
    homing_dir_mask: 0,
    homing_feed_mm_per_min: 25.0,
    homing_seek_mm_per_min: 500.0,
    homing_debounce_ms: 250,
    homing_pulloff_mm: 1.0,
    spindle_max: 1000.0,
    spindle_min: 0.0,
    laser_mode: false,
    axes: [STOCK_AXIS; N_AXIS],
};

impl Default for RigProfile {
    fn default() -> Self {
        DEFAULT_PROFILE
    }
}

/// The setting numbers in the order `$$` lists them (GRBL 1.1h order,
/// per-axis groups extended to five axes as grblHAL does).
pub const SETTING_NUMBERS: [u16; 42] = [
    0, 1, 2, 3, 4, 5, 6, 10, 11, 12, 13, 20, 21, 22, 23, 24, 25, 26, 27, 30, 31, 32, 100, 101, 102,
    103, 104, 110, 111, 112, 113, 114, 120, 121, 122, 123, 124, 130, 131, 132, 133, 134,
];

/// Why a `$N=value` write was refused; maps onto a GRBL `error:N` code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SettingError {
    /// No such setting (`error:3`).
    Unknown,
    /// Negative value (`error:4`).
    Negative,
    /// Step pulse below 3 microseconds (`error:6`).
    StepPulseMin,
    /// Soft limits need homing enabled (`error:10`).
    SoftLimitsWithoutHoming,
    /// steps/mm times max rate exceeds the step rate limit (`error:12`).
    MaxStepRateExceeded,
    /// A value the firmware cannot use (zero steps/mm, rate or
    /// acceleration, an unsupported `$13=1`, out of range for the field) (`error:3`).
    Invalid,
}

impl SettingError {
    /// The GRBL status code sent as `error:N`.
    pub fn code(self) -> u8 {
        match self {
            SettingError::Unknown | SettingError::Invalid => 3,
            SettingError::Negative => 4,
            SettingError::StepPulseMin => 6,
            SettingError::SoftLimitsWithoutHoming => 10,
            SettingError::MaxStepRateExceeded => 12,
        }
    }
}

/// The highest step rate the step generator is specified for, Hz.
pub const MAX_STEP_RATE_HZ: f32 = 30_000.0;

impl RigProfile {
    /// Whether setting `number` is printed as an integer by `$$`.
    pub fn is_integer_setting(number: u16) -> bool {
        matches!(number, 0..=10 | 13 | 20..=23 | 26 | 30..=32)
    }

    /// The value of setting `number`, or `None` when there is no such setting.
    pub fn get(&self, number: u16) -> Option<f32> {
        let b = |v: bool| if v { 1.0 } else { 0.0 };
        Some(match number {
            0 => self.step_pulse_us as f32,
            1 => self.step_idle_delay_ms as f32,
            2 => self.step_invert_mask as f32,
            3 => self.dir_invert_mask as f32,
            4 => b(self.step_enable_invert),
            5 => b(self.limit_invert),
            6 => b(self.probe_invert),
            10 => self.status_report_mask as f32,
            11 => self.junction_deviation_mm,
            12 => self.arc_tolerance_mm,
            13 => b(self.report_inches),
            20 => b(self.soft_limits),
            21 => b(self.hard_limits),
            22 => b(self.homing),
            23 => self.homing_dir_mask as f32,
            24 => self.homing_feed_mm_per_min,
            25 => self.homing_seek_mm_per_min,
            26 => self.homing_debounce_ms as f32,
            27 => self.homing_pulloff_mm,
            30 => self.spindle_max,
            31 => self.spindle_min,
            32 => b(self.laser_mode),
            100..=134 => {
                let i = (number % 10) as usize;
                if i >= N_AXIS {
                    return None;
                }
                let a = &self.axes[i];
                match number / 10 {
                    10 => a.steps_per_mm,
                    11 => a.max_rate_mm_per_min,
                    12 => a.accel_mm_per_s2,
                    13 => a.max_travel_mm,
                    _ => return None,
                }
            }
            _ => return None,
        })
    }

    /// All settings as `(number, value)` in `$$` order.
    pub fn settings(&self) -> impl Iterator<Item = (u16, f32)> + '_ {
        SETTING_NUMBERS
            .iter()
            .filter_map(move |&n| self.get(n).map(|v| (n, v)))
    }

    /// The settings a board with the first `n_axes` axes lists for `$$`
    /// (3 = stock 3-axis GRBL: no `$103`, `$104`, ...).
    pub fn settings_for_axes(&self, n_axes: usize) -> impl Iterator<Item = (u16, f32)> + '_ {
        self.settings()
            .filter(move |&(n, _)| n < 100 || ((n % 10) as usize) < n_axes)
    }

    // long: a table of the settings ($0..$132), one arm with its range check each
    /// Set setting `number` to `value` with GRBL 1.1h's checks.
    pub fn set(&mut self, number: u16, value: f32) -> Result<(), SettingError> {
        if self.get(number).is_none() {
            return Err(SettingError::Unknown);
        }
        if !value.is_finite() {
            return Err(SettingError::Invalid);
        }
        if value < 0.0 {
            return Err(SettingError::Negative);
        }
        let int = libm::truncf(value);
        let as_u8 = || -> Result<u8, SettingError> {
            if int > 255.0 {
                Err(SettingError::Invalid)
            } else {
                Ok(int as u8)
            }
        };
        let as_bool = || int != 0.0;
        match number {
            0 => {
                if value < 3.0 {
                    return Err(SettingError::StepPulseMin);
                }
                self.step_pulse_us = as_u8()?;
            }
            1 => self.step_idle_delay_ms = as_u8()?,
            2 => self.step_invert_mask = as_u8()?,
            3 => self.dir_invert_mask = as_u8()?,
            4 => self.step_enable_invert = as_bool(),
            5 => self.limit_invert = as_bool(),
            6 => self.probe_invert = as_bool(),
            10 => self.status_report_mask = as_u8()?,
            11 => self.junction_deviation_mm = value,
            12 => self.arc_tolerance_mm = value,
            13 => {
                if as_bool() {
                    return Err(SettingError::Invalid);
                }
                self.report_inches = false;
            }
            20 => {
                if as_bool() && !self.homing {
                    return Err(SettingError::SoftLimitsWithoutHoming);
                }
                self.soft_limits = as_bool();
            }
            21 => self.hard_limits = as_bool(),
            22 => {
                self.homing = as_bool();
                if !self.homing {
                    // GRBL 1.1h: disabling homing also disables soft limits.
                    self.soft_limits = false;
                }
            }
            23 => self.homing_dir_mask = as_u8()?,
            24 | 25 if value == 0.0 => return Err(SettingError::Invalid),
            24 => self.homing_feed_mm_per_min = value,
            25 => self.homing_seek_mm_per_min = value,
            26 => {
                if int > 65535.0 {
                    return Err(SettingError::Invalid);
                }
                self.homing_debounce_ms = int as u16;
            }
            27 => self.homing_pulloff_mm = value,
            30 => self.spindle_max = value,
            31 => self.spindle_min = value,
            32 => self.laser_mode = as_bool(),
            _ => {
                let i = (number % 10) as usize;
                let a = &mut self.axes[i];
                match number / 10 {
                    10 => {
                        if value == 0.0 {
                            return Err(SettingError::Invalid);
                        }
                        if value * a.max_rate_mm_per_min > MAX_STEP_RATE_HZ * 60.0 {
                            return Err(SettingError::MaxStepRateExceeded);
                        }
                        a.steps_per_mm = value;
                    }
                    11 => {
                        if value == 0.0 {
                            return Err(SettingError::Invalid);
                        }
                        if value * a.steps_per_mm > MAX_STEP_RATE_HZ * 60.0 {
                            return Err(SettingError::MaxStepRateExceeded);
                        }
                        a.max_rate_mm_per_min = value;
                    }
                    12 => {
                        if value == 0.0 {
                            return Err(SettingError::Invalid);
                        }
                        a.accel_mm_per_s2 = value;
                    }
                    _ => a.max_travel_mm = value,
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_physical() {
        for a in DEFAULT_AXES {
            assert!(a.steps_per_mm > 0.0 && a.max_rate_mm_per_min > 0.0);
            assert!(a.accel_mm_per_s2 > 0.0 && a.max_travel_mm > 0.0);
            assert!(a.steps_per_mm * a.max_rate_mm_per_min / 60.0 <= MAX_STEP_RATE_HZ);
        }
    }

    #[test]
    fn settings_cover_every_number_once_in_order() {
        let p = DEFAULT_PROFILE;
        let list: std::vec::Vec<(u16, f32)> = p.settings().collect();
        assert_eq!(list.len(), 42);
        assert_eq!(list[0], (0, 10.0));
        assert!(list.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(list.contains(&(103, 80.0)));
        assert!(list.contains(&(131, 400.0)));
        assert!(list.contains(&(134, 400.0)));
        assert!(list.contains(&(132, 100.0)));
    }

    #[test]
    fn set_checks_like_grbl() {
        let mut p = DEFAULT_PROFILE;
        assert_eq!(p.set(7, 1.0), Err(SettingError::Unknown));
        assert_eq!(p.set(105, 1.0), Err(SettingError::Unknown));
        assert_eq!(p.set(100, -1.0), Err(SettingError::Negative));
        assert_eq!(p.set(0, 2.0), Err(SettingError::StepPulseMin));
        assert_eq!(p.set(100, 1000.0), Err(SettingError::MaxStepRateExceeded));
        assert_eq!(p.set(103, 0.0), Err(SettingError::Invalid));
        p.set(133, 550.5).unwrap();
        assert_eq!(p.axes[3].max_travel_mm, 550.5);
        p.set(22, 0.0).unwrap();
        assert!(!p.soft_limits);
        assert_eq!(p.set(20, 1.0), Err(SettingError::SoftLimitsWithoutHoming));
        assert_eq!(SettingError::SoftLimitsWithoutHoming.code(), 10);
    }
}
