//! Operator texts for GRBL `error:N` and `ALARM:N` replies. The tables
//! themselves (GRBL 1.1h's and grblHAL's texts, which alarms keep the
//! position, the setting names) are the `nbuv-grbl-codes` crate's, shared
//! with the firmware core.

pub use nbuv_grbl_codes::{
    alarm_keeps_position, alarm_meaning, error_meaning, setting_name, ALARM_CODES, ERROR_CODES,
};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptions_quote_the_tables() {
        assert_eq!(
            describe_error(22),
            "error:22 (Undefined feed rate: Feed rate has not yet been set or is undefined.)"
        );
        assert_eq!(describe_error(18), "error:18 (Reset asserted)");
        assert!(describe_error(200).contains("unknown"));
        assert!(describe_alarm(9).contains("Could not find limit switch"));
        assert_eq!(
            describe_alarm(2),
            "ALARM:2 (Soft limit: Soft limit alarm. G-code motion target exceeds machine travel. Machine position retained. Alarm may be safely unlocked.)"
        );
        assert_eq!(describe_alarm(77), "ALARM:77 (unknown alarm code)");
    }
}
