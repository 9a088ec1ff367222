//! GRBL's `error:N`, `ALARM:N` and `$N` setting codes, in one place for
//! the nbuv firmware core (which sends them) and the host (which explains
//! them to the operator). `no_std`, no dependencies, no allocation.
//!
//! The texts are GRBL 1.1h's `doc/csv/error_codes_en_US.csv` and
//! `alarm_codes_en_US.csv` (codes above GRBL's range from grblHAL's tables).
#![no_std]

/// Names of the `error:N` codes the nbuv firmware sends (GRBL's
/// `STATUS_*`); their texts are in [`ERROR_CODES`].
pub mod error {
    /// Letter expected (`error:1`).
    pub const EXPECTED_COMMAND_LETTER: u8 = 1;
    /// Bad number format (`error:2`).
    pub const BAD_NUMBER_FORMAT: u8 = 2;
    /// Invalid `$` statement (`error:3`).
    pub const INVALID_STATEMENT: u8 = 3;
    /// Negative value where only positive ones are valid (`error:4`).
    pub const NEGATIVE_VALUE: u8 = 4;
    /// Homing not enabled (`error:5`).
    pub const SETTING_DISABLED: u8 = 5;
    /// `$` command only valid when Idle (`error:8`).
    pub const IDLE_ERROR: u8 = 8;
    /// G-code locked out during alarm or jog (`error:9`).
    pub const SYSTEM_GC_LOCK: u8 = 9;
    /// Line longer than the line buffer (`error:11`).
    pub const OVERFLOW: u8 = 11;
    /// Jog target beyond soft limits (`error:15`).
    pub const TRAVEL_EXCEEDED: u8 = 15;
    /// Invalid jog command (`error:16`).
    pub const INVALID_JOG_COMMAND: u8 = 16;
    /// Unsupported command (`error:20`).
    pub const UNSUPPORTED_COMMAND: u8 = 20;
    /// Two commands of one modal group (`error:21`).
    pub const MODAL_GROUP_VIOLATION: u8 = 21;
    /// Feed rate not set (`error:22`).
    pub const UNDEFINED_FEED_RATE: u8 = 22;
    /// Command value not an integer (`error:23`).
    pub const COMMAND_VALUE_NOT_INTEGER: u8 = 23;
    /// Two commands that both use the axis words (`error:24`, e.g. `G0 G1 X1`, `G92 G0 X1`).
    pub const AXIS_COMMAND_CONFLICT: u8 = 24;
    /// A word repeated in the block (`error:25`).
    pub const WORD_REPEATED: u8 = 25;
    /// A command that needs axis words has none (`error:26`).
    pub const NO_AXIS_WORDS: u8 = 26;
    /// A required value word is missing (`error:28`).
    pub const VALUE_WORD_MISSING: u8 = 28;
    /// `G10 P` names a coordinate system that does not exist (`error:29`).
    pub const UNSUPPORTED_COORD_SYS: u8 = 29;
}

/// Names of the `ALARM:N` codes the nbuv firmware raises; their texts are
/// in [`ALARM_CODES`].
pub mod alarm {
    /// A limit switch was hit outside homing (`ALARM:1`).
    pub const HARD_LIMIT: u8 = 1;
    /// A motion target beyond the soft limits (`ALARM:2`).
    pub const SOFT_LIMIT: u8 = 2;
    /// Reset while in motion (`ALARM:3`).
    pub const ABORT_CYCLE: u8 = 3;
    /// Reset during homing (`ALARM:6`).
    pub const HOMING_FAIL_RESET: u8 = 6;
    /// Homing's pull-off did not clear the switch (`ALARM:8`).
    pub const HOMING_FAIL_PULLOFF: u8 = 8;
    /// Homing did not find the switch within the search distance (`ALARM:9`).
    pub const HOMING_FAIL_APPROACH: u8 = 9;
}

/// `(code, short message, description)` of every `error:N` code.
pub const ERROR_CODES: &[(u16, &str, &str)] = &[
    (1, "Expected command letter", "G-code words consist of a letter and a value. Letter was not found."),
    (2, "Bad number format", "Missing the expected G-code word value or numeric value format is not valid."),
    (3, "Invalid statement", "Grbl '$' system command was not recognized or supported."),
    (4, "Value < 0", "Negative value received for an expected positive value."),
    (5, "Setting disabled", "Homing cycle failure. Homing is not enabled via settings."),
    (6, "Value < 3 usec", "Minimum step pulse time must be greater than 3usec."),
    (7, "EEPROM read fail. Using defaults", "An EEPROM read failed. Auto-restoring affected EEPROM to default values."),
    (8, "Not idle", "Grbl '$' command cannot be used unless Grbl is IDLE. Ensures smooth operation during a job."),
    (9, "G-code lock", "G-code commands are locked out during alarm or jog state."),
    (10, "Homing not enabled", "Soft limits cannot be enabled without homing also enabled."),
    (11, "Line overflow", "Max characters per line exceeded. Received command line was not executed."),
    (12, "Step rate > 30kHz", "Grbl '$' setting value cause the step rate to exceed the maximum supported."),
    (13, "Check Door", "Safety door detected as opened and door state initiated."),
    (14, "Line length exceeded", "Build info or startup line exceeded EEPROM line length limit. Line not stored."),
    (15, "Travel exceeded", "Jog target exceeds machine travel. Jog command has been ignored."),
    (16, "Invalid jog command", "Jog command has no '=' or contains prohibited g-code."),
    (17, "Setting disabled", "Laser mode requires PWM output."),
    (18, "Reset asserted", ""),
    (19, "Non positive value", ""),
    (20, "Unsupported command", "Unsupported or invalid g-code command found in block."),
    (21, "Modal group violation", "More than one g-code command from same modal group found in block."),
    (22, "Undefined feed rate", "Feed rate has not yet been set or is undefined."),
    (23, "Invalid gcode ID:23", "G-code command in block requires an integer value."),
    (24, "Invalid gcode ID:24", "More than one g-code command that requires axis words found in block."),
    (25, "Invalid gcode ID:25", "Repeated g-code word found in block."),
    (26, "Invalid gcode ID:26", "No axis words found in block for g-code command or current modal state which requires them."),
    (27, "Invalid gcode ID:27", "Line number value is invalid."),
    (28, "Invalid gcode ID:28", "G-code command is missing a required value word."),
    (29, "Invalid gcode ID:29", "G59.x work coordinate systems are not supported."),
    (30, "Invalid gcode ID:30", "G53 only allowed with G0 and G1 motion modes."),
    (31, "Invalid gcode ID:31", "Axis words found in block when no command or current modal state uses them."),
    (32, "Invalid gcode ID:32", "G2 and G3 arcs require at least one in-plane axis word."),
    (33, "Invalid gcode ID:33", "Motion command target is invalid."),
    (34, "Invalid gcode ID:34", "Arc radius value is invalid."),
    (35, "Invalid gcode ID:35", "G2 and G3 arcs require at least one in-plane offset word."),
    (36, "Invalid gcode ID:36", "Unused value words found in block."),
    (37, "Invalid gcode ID:37", "G43.1 dynamic tool length offset is not assigned to configured tool length axis."),
    (38, "Invalid gcode ID:38", "Tool number greater than max supported value."),
    (39, "Invalid gcode ID:39", "Value out of range."),
    (40, "Invalid gcode ID:40", "G-code command not allowed when tool change is pending."),
    (41, "Invalid gcode ID:41", "Spindle not running when motion commanded in CSS or spindle sync mode."),
    (42, "Invalid gcode ID:42", "Plane must be ZX for threading."),
    (43, "Invalid gcode ID:43", "Max. feed rate exceeded."),
    (44, "Invalid gcode ID:44", "RPM out of range."),
    (45, "Limit switch engaged", "Only homing is allowed when a limit switch is engaged."),
    (46, "Homing required", "Home machine to continue."),
    (47, "Invalid gcode ID:47", "ATC: current tool is not set. Set current tool with M61."),
    (48, "Invalid gcode ID:48", "Value word conflict."),
    (50, "E-stop", "Emergency stop active."),
    (60, "SD Card", "SD Card mount failed."),
    (61, "SD Card", "SD Card file open/read failed."),
    (62, "SD Card", "SD Card directory listing failed."),
    (63, "SD Card", "SD Card directory not found."),
    (64, "SD Card", "SD Card file empty."),
    (70, "Bluetooth", "Bluetooth initalisation failed."),
];

/// `(code, short message, description)` of every `ALARM:N` code.
pub const ALARM_CODES: &[(u16, &str, &str)] = &[
    (1, "Hard limit", "Hard limit has been triggered. Machine position is likely lost due to sudden halt. Re-homing is highly recommended."),
    (2, "Soft limit", "Soft limit alarm. G-code motion target exceeds machine travel. Machine position retained. Alarm may be safely unlocked."),
    (3, "Abort during cycle", "Reset while in motion. Machine position is likely lost due to sudden halt. Re-homing is highly recommended."),
    (4, "Probe fail", "Probe fail. Probe is not in the expected initial state before starting probe cycle when G38.2 and G38.3 is not triggered and G38.4 and G38.5 is triggered."),
    (5, "Probe fail", "Probe fail. Probe did not contact the workpiece within the programmed travel for G38.2 and G38.4."),
    (6, "Homing fail", "Homing fail. The active homing cycle was reset."),
    (7, "Homing fail", "Homing fail. Safety door was opened during homing cycle."),
    (8, "Homing fail", "Homing fail. Pull off travel failed to clear limit switch. Try increasing pull-off setting or check wiring."),
    (9, "Homing fail", "Homing fail. Could not find limit switch within search distances. Try increasing max travel, decreasing pull-off distance, or check wiring."),
    (10, "EStop", "EStop asserted. Clear and reset"),
    (11, "Homing required", "Homing required. Execute homing command ($H) to continue."),
    (12, "Limit switch engaged", "Limit switch engaged. Clear before continuing."),
    (13, "Probe protection triggered", "Probe protection triggered. Clear before continuing."),
];

fn lookup(
    table: &'static [(u16, &'static str, &'static str)],
    code: u16,
) -> Option<(&'static str, &'static str)> {
    table.iter().find(|e| e.0 == code).map(|e| (e.1, e.2))
}

/// Short message and description of `error:code`, if known.
pub fn error_meaning(code: u16) -> Option<(&'static str, &'static str)> {
    lookup(ERROR_CODES, code)
}

/// Short message and description of `ALARM:code`, if known.
pub fn alarm_meaning(code: u16) -> Option<(&'static str, &'static str)> {
    lookup(ALARM_CODES, code)
}

/// Whether `ALARM:code` keeps the machine position (so `$X` is enough to
/// continue). Hard limit, reset in motion, homing failures, E-stop and
/// unknown codes lose it: the machine must be re-homed.
pub fn alarm_keeps_position(code: u16) -> bool {
    matches!(code, 2 | 4 | 5 | 13)
}

/// Names of the settings a plotter uses, for messages (`$100` -> "x steps/mm").
pub fn setting_name(n: u32) -> Option<&'static str> {
    Some(match n {
        0 => "step pulse, us",
        1 => "step idle delay, ms",
        2 => "step port invert mask",
        3 => "direction port invert mask",
        4 => "step enable invert",
        5 => "limit pins invert",
        6 => "probe pin invert",
        10 => "status report mask",
        11 => "junction deviation, mm",
        12 => "arc tolerance, mm",
        13 => "report inches",
        20 => "soft limits",
        21 => "hard limits",
        22 => "homing cycle",
        23 => "homing direction invert mask",
        24 => "homing feed, mm/min",
        25 => "homing seek, mm/min",
        26 => "homing debounce, ms",
        27 => "homing pull-off, mm",
        30 => "max spindle speed (PWM full scale)",
        31 => "min spindle speed",
        32 => "laser mode",
        100 => "x steps/mm",
        101 => "y steps/mm",
        102 => "z steps/mm",
        103 => "a steps/mm",
        104 => "b steps/mm",
        110 => "x max rate, mm/min",
        111 => "y max rate, mm/min",
        112 => "z max rate, mm/min",
        113 => "a max rate, mm/min",
        114 => "b max rate, mm/min",
        120 => "x acceleration, mm/s^2",
        121 => "y acceleration, mm/s^2",
        122 => "z acceleration, mm/s^2",
        123 => "a acceleration, mm/s^2",
        124 => "b acceleration, mm/s^2",
        130 => "x max travel, mm",
        131 => "y max travel, mm",
        132 => "z max travel, mm",
        133 => "a max travel, mm",
        134 => "b max travel, mm",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_hold_grbl_texts_and_are_sorted_unique() {
        assert_eq!(error_meaning(22).unwrap().0, "Undefined feed rate");
        assert_eq!(
            error_meaning(9).unwrap().1,
            "G-code commands are locked out during alarm or jog state."
        );
        assert_eq!(alarm_meaning(1).unwrap().0, "Hard limit");
        assert!(alarm_meaning(2)
            .unwrap()
            .1
            .contains("Machine position retained"));
        assert!(error_meaning(49).is_none());
        for t in [ERROR_CODES, ALARM_CODES] {
            assert!(t.windows(2).all(|w| w[0].0 < w[1].0));
        }
        assert_eq!(
            ERROR_CODES.iter().filter(|e| e.0 <= 38).count(),
            38 - 20 + 1 + 17 + 2
        );
    }

    #[test]
    fn every_named_code_has_its_text_in_the_tables() {
        use super::error::*;
        let named_errors = [
            (EXPECTED_COMMAND_LETTER, "Expected command letter"),
            (BAD_NUMBER_FORMAT, "Bad number format"),
            (INVALID_STATEMENT, "Invalid statement"),
            (NEGATIVE_VALUE, "Value < 0"),
            (SETTING_DISABLED, "Setting disabled"),
            (IDLE_ERROR, "Not idle"),
            (SYSTEM_GC_LOCK, "G-code lock"),
            (OVERFLOW, "Line overflow"),
            (TRAVEL_EXCEEDED, "Travel exceeded"),
            (INVALID_JOG_COMMAND, "Invalid jog command"),
            (UNSUPPORTED_COMMAND, "Unsupported command"),
            (MODAL_GROUP_VIOLATION, "Modal group violation"),
            (UNDEFINED_FEED_RATE, "Undefined feed rate"),
            (COMMAND_VALUE_NOT_INTEGER, "Invalid gcode ID:23"),
            (AXIS_COMMAND_CONFLICT, "Invalid gcode ID:24"),
            (WORD_REPEATED, "Invalid gcode ID:25"),
            (NO_AXIS_WORDS, "Invalid gcode ID:26"),
            (VALUE_WORD_MISSING, "Invalid gcode ID:28"),
            (UNSUPPORTED_COORD_SYS, "Invalid gcode ID:29"),
        ];
        for (code, text) in named_errors {
            assert_eq!(
                error_meaning(code.into()).map(|m| m.0),
                Some(text),
                "{code}"
            );
        }
        use super::alarm::*;
        let named_alarms = [
            (HARD_LIMIT, "Hard limit"),
            (SOFT_LIMIT, "Soft limit"),
            (ABORT_CYCLE, "Abort during cycle"),
            (HOMING_FAIL_RESET, "Homing fail"),
            (HOMING_FAIL_PULLOFF, "Homing fail"),
            (HOMING_FAIL_APPROACH, "Homing fail"),
        ];
        for (code, text) in named_alarms {
            assert_eq!(
                alarm_meaning(code.into()).map(|m| m.0),
                Some(text),
                "{code}"
            );
        }
        assert!(alarm_meaning(HOMING_FAIL_APPROACH.into())
            .unwrap()
            .1
            .contains("Could not find limit switch"));
    }

    #[test]
    fn position_rules_and_setting_names() {
        assert!(alarm_keeps_position(2));
        for lost in [1, 3, 6, 7, 8, 9, 10, 11, 12, 99] {
            assert!(!alarm_keeps_position(lost), "{lost}");
        }
        assert_eq!(setting_name(100), Some("x steps/mm"));
        assert_eq!(setting_name(7), None);
    }
}
