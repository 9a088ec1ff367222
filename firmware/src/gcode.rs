//! G-code line parser: turns one cleaned line (no spaces, no comments,
//! upper case) into its words, with GRBL 1.1h's error codes. Modal state
//! and execution live in the machine.

use crate::profile::N_AXIS;

/// GRBL status codes the firmware sends as `error:N` (their texts:
/// [`nbuv_grbl_codes::ERROR_CODES`]).
pub use nbuv_grbl_codes::error as status;

/// Non-modal commands that use the axis words (modal group 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonModal {
    /// `G10`: set coordinate data (`L2`: the offset itself, `L20`: so the
    /// current position has the given work coordinates).
    SetCoordData,
    /// `G92`: set the G92 offset so the current position has the given
    /// work coordinates.
    SetOffset,
    /// `G92.1`: clear the G92 offset.
    ResetOffset,
}

/// Motion mode (modal group 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionMode {
    /// G0 rapid.
    Rapid,
    /// G1 linear at the feed rate.
    Linear,
}

/// Spindle (LED) command (modal group 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpindleCmd {
    /// M3 (M4 is treated the same: a lamp has no direction).
    On,
    /// M5.
    Off,
}

/// The words of one parsed line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GcLine {
    /// G0 / G1 if given.
    pub motion: Option<MotionMode>,
    /// G4 dwell.
    pub dwell: bool,
    /// G53 machine coordinates (work offsets ignored for this line).
    pub machine_coords: bool,
    /// G10 / G92 / G92.1.
    pub non_modal: Option<NonModal>,
    /// L word (G10's mode).
    pub l: Option<f32>,
    /// G90 (`Some(false)`) / G91 (`Some(true)`).
    pub incremental: Option<bool>,
    /// G20 (`Some(true)`) / G21 (`Some(false)`).
    pub inches: Option<bool>,
    /// M3/M4/M5.
    pub spindle: Option<SpindleCmd>,
    /// F word, in the line's units per minute.
    pub f: Option<f32>,
    /// S word.
    pub s: Option<f32>,
    /// P word (dwell seconds).
    pub p: Option<f32>,
    /// Axis words X Y Z A B, in the line's units.
    pub axes: [Option<f32>; N_AXIS],
}

impl GcLine {
    /// Whether any axis word is present.
    pub fn has_axis_words(&self) -> bool {
        self.axes.iter().any(Option::is_some)
    }
}

/// GRBL's `read_float`: optional sign, digits with at most one point, no
/// exponent. Returns the value and the bytes used.
fn read_float(s: &[u8]) -> Option<(f32, usize)> {
    let mut i = 0;
    let mut neg = false;
    if i < s.len() && (s[i] == b'-' || s[i] == b'+') {
        neg = s[i] == b'-';
        i += 1;
    }
    let mut int: u64 = 0;
    let mut frac_digits = 0i32;
    let mut digits = 0;
    let mut point = false;
    let mut exp_adjust = 0i32;
    while i < s.len() {
        let c = s[i];
        if c.is_ascii_digit() {
            digits += 1;
            if digits <= 9 {
                int = int * 10 + (c - b'0') as u64;
                if point {
                    frac_digits += 1;
                }
            } else if !point {
                exp_adjust += 1;
            }
        } else if c == b'.' && !point {
            point = true;
        } else {
            break;
        }
        i += 1;
    }
    if digits == 0 {
        return None;
    }
    let mut v = int as f64 * libm::pow(10.0, (exp_adjust - frac_digits) as f64);
    if neg {
        v = -v;
    }
    Some((v as f32, i))
}

// long: one pass over the words in GRBL order (gc_execute_line step 1): one arm per G/M/value word, each checking its modal group
/// Parse a cleaned G-code line. `jog` restricts the words to those a
/// `$J=` line may hold (G20 G21 G90 G91 G53, axis words, F).
pub fn parse_line(line: &[u8], jog: bool) -> Result<GcLine, u8> {
    use status::*;
    let mut g = GcLine::default();
    let mut groups: u16 = 0;
    let mut words: u32 = 0;
    let mut axis_cmd = false;
    let mut i = 0;
    let mut group = |bit: u16| -> Result<(), u8> {
        if groups & (1 << bit) != 0 {
            return Err(MODAL_GROUP_VIOLATION);
        }
        groups |= 1 << bit;
        Ok(())
    };
    while i < line.len() {
        let letter = line[i];
        if !letter.is_ascii_uppercase() {
            return Err(EXPECTED_COMMAND_LETTER);
        }
        i += 1;
        let (value, used) = read_float(&line[i..]).ok_or(BAD_NUMBER_FORMAT)?;
        i += used;
        match letter {
            b'G' | b'M' => {
                let int = libm::truncf(value);
                // GRBL's mantissa: hundredths of the fractional part (G92.1 -> 10).
                let mantissa = libm::roundf((value - int) * 100.0) as i32;
                let n = int as i32;
                if mantissa != 0 && !(letter == b'G' && n == 92 && mantissa == 10 && !jog) {
                    return Err(COMMAND_VALUE_NOT_INTEGER);
                }
                if letter == b'G' {
                    match n {
                        0 | 1 if !jog => {
                            if axis_cmd {
                                return Err(AXIS_COMMAND_CONFLICT);
                            }
                            axis_cmd = true;
                            group(1)?;
                            g.motion = Some(if n == 0 {
                                MotionMode::Rapid
                            } else {
                                MotionMode::Linear
                            });
                        }
                        4 if !jog => {
                            group(0)?;
                            g.dwell = true;
                        }
                        10 | 92 if !jog => {
                            if axis_cmd {
                                return Err(AXIS_COMMAND_CONFLICT);
                            }
                            axis_cmd = true;
                            group(0)?;
                            g.non_modal = Some(match (n, mantissa) {
                                (10, _) => NonModal::SetCoordData,
                                (_, 0) => NonModal::SetOffset,
                                _ => NonModal::ResetOffset,
                            });
                        }
                        53 => {
                            group(0)?;
                            g.machine_coords = true;
                        }
                        17 if !jog => group(2)?,
                        90 | 91 => {
                            group(3)?;
                            g.incremental = Some(n == 91);
                        }
                        94 if !jog => group(5)?,
                        20 | 21 => {
                            group(6)?;
                            g.inches = Some(n == 20);
                        }
                        54 if !jog => group(12)?,
                        _ if jog => return Err(INVALID_JOG_COMMAND),
                        _ => return Err(UNSUPPORTED_COMMAND),
                    }
                } else {
                    if jog {
                        return Err(INVALID_JOG_COMMAND);
                    }
                    match n {
                        3..=5 => {
                            group(7)?;
                            g.spindle = Some(if n == 5 {
                                SpindleCmd::Off
                            } else {
                                SpindleCmd::On
                            });
                        }
                        9 => group(8)?,
                        _ => return Err(UNSUPPORTED_COMMAND),
                    }
                }
            }
            _ => {
                let bit = match letter {
                    b'F' => 0,
                    b'S' => 1,
                    b'P' => 2,
                    b'T' => 3,
                    b'N' => 4,
                    b'L' => 5,
                    b'X' => 10,
                    b'Y' => 11,
                    b'Z' => 12,
                    b'A' => 13,
                    b'B' => 14,
                    _ if jog => return Err(INVALID_JOG_COMMAND),
                    _ => return Err(UNSUPPORTED_COMMAND),
                };
                if jog && (1..=5).contains(&bit) {
                    return Err(INVALID_JOG_COMMAND);
                }
                if words & (1 << bit) != 0 {
                    return Err(WORD_REPEATED);
                }
                words |= 1 << bit;
                if bit <= 4 && value < 0.0 {
                    return Err(NEGATIVE_VALUE);
                }
                match bit {
                    0 => g.f = Some(value),
                    1 => g.s = Some(value),
                    2 => g.p = Some(value),
                    3 | 4 => {}
                    5 => g.l = Some(value),
                    _ => g.axes[(bit - 10) as usize] = Some(value),
                }
            }
        }
    }
    if g.dwell && g.p.is_none() {
        return Err(VALUE_WORD_MISSING);
    }
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::status::*;
    use super::*;

    #[test]
    fn words_and_values() {
        let g = parse_line(b"G1X10.5Y-3A.25F600", false).unwrap();
        assert_eq!(g.motion, Some(MotionMode::Linear));
        assert_eq!(g.axes, [Some(10.5), Some(-3.0), None, Some(0.25), None]);
        assert_eq!(g.f, Some(600.0));
        let g = parse_line(b"G91G0B+2", false).unwrap();
        assert_eq!(
            (g.incremental, g.motion),
            (Some(true), Some(MotionMode::Rapid))
        );
        assert_eq!(g.axes[4], Some(2.0));
        let g = parse_line(b"M3S1000", false).unwrap();
        assert_eq!((g.spindle, g.s), (Some(SpindleCmd::On), Some(1000.0)));
        let g = parse_line(b"G4P0.5", false).unwrap();
        assert!(g.dwell && g.p == Some(0.5));
    }

    #[test]
    fn grbl_error_codes() {
        assert_eq!(parse_line(b"1X", false), Err(EXPECTED_COMMAND_LETTER));
        assert_eq!(parse_line(b"X", false), Err(BAD_NUMBER_FORMAT));
        assert_eq!(parse_line(b"X1.2.3", false), Err(EXPECTED_COMMAND_LETTER));
        assert_eq!(parse_line(b"G2X1", false), Err(UNSUPPORTED_COMMAND));
        assert_eq!(parse_line(b"Q1", false), Err(UNSUPPORTED_COMMAND));
        // GRBL checks axis-command conflicts before modal groups.
        assert_eq!(parse_line(b"G0G1X1", false), Err(AXIS_COMMAND_CONFLICT));
        assert_eq!(parse_line(b"G92G0X1", false), Err(AXIS_COMMAND_CONFLICT));
        assert_eq!(parse_line(b"G4G53P1", false), Err(MODAL_GROUP_VIOLATION));
        assert_eq!(parse_line(b"G92.2", false), Err(COMMAND_VALUE_NOT_INTEGER));
        let g = parse_line(b"G92.1", false).unwrap();
        assert_eq!(g.non_modal, Some(NonModal::ResetOffset));
        let g = parse_line(b"G10L20P1X0Y0", false).unwrap();
        assert_eq!(
            (g.non_modal, g.l),
            (Some(NonModal::SetCoordData), Some(20.0))
        );
        assert_eq!(parse_line(b"X1X2", false), Err(WORD_REPEATED));
        assert_eq!(parse_line(b"F-1", false), Err(NEGATIVE_VALUE));
        assert_eq!(parse_line(b"G1.5", false), Err(COMMAND_VALUE_NOT_INTEGER));
        assert_eq!(parse_line(b"G4", false), Err(VALUE_WORD_MISSING));
        assert_eq!(parse_line(b"M3S1", true), Err(INVALID_JOG_COMMAND));
        assert_eq!(parse_line(b"G0X1", true), Err(INVALID_JOG_COMMAND));
        assert!(parse_line(b"G91X1F100", true).is_ok());
    }
}
