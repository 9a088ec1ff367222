//! Meanings of GRBL `error:N` and `ALARM:N` codes, in the words of GRBL
//! 1.1h's `doc/csv/error_codes_en_US.csv` and `alarm_codes_en_US.csv`
//! (codes above GRBL's range from grblHAL's tables), and the host's
//! reaction to each alarm.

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

/// Operator text for `error:code`: "error:22 (Undefined feed rate: Feed rate has not yet been set or is undefined.)".
pub fn describe_error(code: u16) -> String {
    match error_meaning(code) {
        Some((m, "")) => format!("error:{code} ({m})"),
        Some((m, d)) => format!("error:{code} ({m}: {d})"),
        None => format!("error:{code} (unknown error code)"),
    }
}

/// Operator text for `ALARM:code`.
pub fn describe_alarm(code: u16) -> String {
    match alarm_meaning(code) {
        Some((m, d)) => format!("ALARM:{code} ({m}: {d})"),
        None => format!("ALARM:{code} (unknown alarm code)"),
    }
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
    fn descriptions_and_position_rules() {
        assert_eq!(
            describe_error(22),
            "error:22 (Undefined feed rate: Feed rate has not yet been set or is undefined.)"
        );
        assert_eq!(describe_error(18), "error:18 (Reset asserted)");
        assert!(describe_error(200).contains("unknown"));
        assert!(describe_alarm(9).contains("Could not find limit switch"));
        assert!(alarm_keeps_position(2));
        for lost in [1, 3, 6, 7, 8, 9, 10, 11, 12, 99] {
            assert!(!alarm_keeps_position(lost), "{lost}");
        }
    }
}
