//! Pure parsers of the lines a GRBL 1.1h or grblHAL controller sends.
//!
//! [`parse_line`] turns one received line (without its line ending) into a
//! [`Reply`]; anything that does not fit the protocol is a [`ParseError`],
//! never a panic. [`LineBuffer`] splits the received byte stream into lines.

use std::fmt;

/// Which firmware sent a banner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    /// Stock GRBL (`Grbl 1.1h ['$' for help]`).
    Grbl,
    /// grblHAL (`GrblHAL 1.1f ['$' or '$HELP' for help]`).
    GrblHal,
}

/// The controller's state as named in a status report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GrblState {
    /// `Idle` (also reported during a dwell).
    Idle,
    /// `Run`.
    Run,
    /// `Hold:0` (complete) or `Hold:1` (decelerating).
    Hold(u8),
    /// `Jog`.
    Jog,
    /// `Alarm`.
    Alarm,
    /// `Door:0`..`Door:3`.
    Door(u8),
    /// `Check`.
    Check,
    /// `Home`.
    Home,
    /// `Sleep`.
    Sleep,
    /// grblHAL `Tool` (tool change pending).
    Tool,
}

impl GrblState {
    fn parse(s: &str) -> Option<GrblState> {
        let (name, sub) = match s.split_once(':') {
            Some((n, v)) => (n, Some(v.parse::<u8>().ok()?)),
            None => (s, None),
        };
        Some(match (name, sub) {
            ("Idle", None) => GrblState::Idle,
            ("Run", None) => GrblState::Run,
            ("Hold", Some(v)) if v <= 1 => GrblState::Hold(v),
            // GRBL 1.0 and some clones send a bare `Hold`.
            ("Hold", None) => GrblState::Hold(1),
            ("Jog", None) => GrblState::Jog,
            ("Alarm", None) => GrblState::Alarm,
            ("Door", Some(v)) if v <= 3 => GrblState::Door(v),
            ("Door", None) => GrblState::Door(0),
            ("Check", None) => GrblState::Check,
            ("Home", None) => GrblState::Home,
            ("Sleep", None) => GrblState::Sleep,
            ("Tool", None) => GrblState::Tool,
            _ => return None,
        })
    }

    /// The backend-independent state.
    pub fn machine_state(self) -> crate::MachineState {
        use crate::MachineState as M;
        match self {
            GrblState::Idle => M::Idle,
            GrblState::Run => M::Run,
            GrblState::Hold(s) => M::Hold { complete: s == 0 },
            GrblState::Jog => M::Jog,
            GrblState::Alarm => M::Alarm,
            GrblState::Door(_) => M::Door,
            GrblState::Check => M::Check,
            GrblState::Home => M::Home,
            GrblState::Sleep => M::Sleep,
            GrblState::Tool => M::Hold { complete: true },
        }
    }
}

/// A parsed status report `<State|MPos:..|FS:..|...>`. Optional fields are
/// `None` when absent; unknown fields (grblHAL extensions) are ignored.
#[derive(Debug, Clone, PartialEq)]
pub struct StatusReport {
    /// Machine state.
    pub state: GrblState,
    /// Machine position, one value per axis in X Y Z A B C order, mm.
    pub mpos_mm: Option<Vec<f64>>,
    /// Work position (sent instead of MPos when `$10` says so), mm.
    pub wpos_mm: Option<Vec<f64>>,
    /// Work coordinate offset (WPos = MPos - WCO), mm; sent every so often.
    pub wco_mm: Option<Vec<f64>>,
    /// Current feed rate, mm/min (`FS:` or `F:`).
    pub feed_mm_per_min: Option<f64>,
    /// Current spindle speed (the LED's PWM value), `S` units.
    pub spindle: Option<f64>,
    /// Planner blocks and RX bytes available (`Bf:`).
    pub buffer: Option<(u32, u32)>,
    /// Line number being executed (`Ln:`).
    pub line_number: Option<u32>,
    /// Input pins triggered (`Pn:`), e.g. "XZP".
    pub pins: Option<String>,
    /// Overrides, percent: feed, rapid, spindle (`Ov:`).
    pub overrides: Option<[u32; 3]>,
    /// Accessory state (`A:`), e.g. "SFM".
    pub accessories: Option<String>,
}

impl StatusReport {
    /// Machine position, mm: MPos if reported, else WPos + `wco_mm` (this
    /// report's WCO if present, else the remembered one). `None` when
    /// neither is available.
    pub fn machine_position_mm(&self, remembered_wco_mm: Option<&[f64]>) -> Option<Vec<f64>> {
        if let Some(m) = &self.mpos_mm {
            return Some(m.clone());
        }
        let w = self.wpos_mm.as_ref()?;
        let wco = self.wco_mm.as_deref().or(remembered_wco_mm)?;
        if wco.len() < w.len() {
            return None;
        }
        Some(w.iter().zip(wco).map(|(w, o)| w + o).collect())
    }
}

/// The startup banner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Banner {
    /// Stock GRBL or grblHAL.
    pub flavour: Flavour,
    /// Version text, e.g. "1.1h".
    pub version: String,
}

/// One line received from the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// `ok`: the oldest unanswered line was accepted.
    Ok,
    /// `error:N`: the oldest unanswered line was rejected.
    Error(u16),
    /// `ALARM:N` (push message).
    Alarm(u16),
    /// The startup banner: the controller has (re)started.
    Banner(Banner),
    /// A status report.
    Status(StatusReport),
    /// `[MSG:...]`.
    Message(String),
    /// `[GC:...]` parser state.
    ParserState(String),
    /// `[VER:...]` build version.
    Version(String),
    /// `[OPT:...]` build options.
    Options(String),
    /// Any other `[TAG:...]` feedback (`[PRB:..]`, `[G54:..]`, `[HLP:..]`,
    /// `[echo:..]`, ...): tag and text.
    Feedback(String, String),
    /// A `$n=value` setting line.
    Setting {
        /// Setting number.
        number: u32,
        /// Raw value text.
        value: String,
    },
    /// An empty line (GRBL sends `\r\n`; stray line endings are harmless).
    Empty,
}

impl Reply {
    /// The numeric value of a setting line, if it is one and numeric.
    pub fn setting_value(&self) -> Option<(u32, f64)> {
        match self {
            Reply::Setting { number, value } => value.parse().ok().map(|v| (*number, v)),
            _ => None,
        }
    }
}

/// A received line that is not valid GRBL 1.1 text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    /// The line has bytes outside printable ASCII.
    #[error("line has non-ASCII or control bytes: {0:?}")]
    NotAscii(String),
    /// The line fits no known reply.
    #[error("unrecognised line: {0:?}")]
    Unrecognised(String),
    /// A known reply with a malformed part.
    #[error("malformed {what} in {line:?}")]
    Malformed {
        /// Which part.
        what: &'static str,
        /// The whole line.
        line: String,
    },
}

fn malformed(what: &'static str, line: &str) -> ParseError {
    ParseError::Malformed {
        what,
        line: line.to_string(),
    }
}

fn parse_code(s: &str) -> Option<u16> {
    if s.is_empty() || s.len() > 5 || !s.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

fn parse_floats(s: &str) -> Option<Vec<f64>> {
    let v: Option<Vec<f64>> = s
        .split(',')
        .map(|p| {
            let p = p.trim();
            // Only plain decimal numbers: no "inf", "nan", exponents.
            if p.is_empty()
                || !p
                    .bytes()
                    .all(|b| b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'+')
            {
                return None;
            }
            p.parse::<f64>().ok().filter(|x| x.is_finite())
        })
        .collect();
    v.filter(|v| !v.is_empty() && v.len() <= 9)
}

fn parse_status(line: &str) -> Result<StatusReport, ParseError> {
    let inner = line
        .strip_prefix('<')
        .and_then(|s| s.strip_suffix('>'))
        .ok_or_else(|| malformed("status report brackets", line))?;
    let mut parts = inner.split('|');
    let state_s = parts.next().unwrap_or("");
    let state = GrblState::parse(state_s).ok_or_else(|| malformed("state", line))?;
    let mut r = StatusReport {
        state,
        mpos_mm: None,
        wpos_mm: None,
        wco_mm: None,
        feed_mm_per_min: None,
        spindle: None,
        buffer: None,
        line_number: None,
        pins: None,
        overrides: None,
        accessories: None,
    };
    for field in parts {
        let (key, val) = field
            .split_once(':')
            .ok_or_else(|| malformed("status field", line))?;
        match key {
            "MPos" => r.mpos_mm = Some(parse_floats(val).ok_or_else(|| malformed("MPos", line))?),
            "WPos" => r.wpos_mm = Some(parse_floats(val).ok_or_else(|| malformed("WPos", line))?),
            "WCO" => r.wco_mm = Some(parse_floats(val).ok_or_else(|| malformed("WCO", line))?),
            "FS" => {
                let v = parse_floats(val).ok_or_else(|| malformed("FS", line))?;
                if v.len() != 2 {
                    return Err(malformed("FS", line));
                }
                r.feed_mm_per_min = Some(v[0]);
                r.spindle = Some(v[1]);
            }
            "F" => {
                let v = parse_floats(val).ok_or_else(|| malformed("F", line))?;
                if v.len() != 1 {
                    return Err(malformed("F", line));
                }
                r.feed_mm_per_min = Some(v[0]);
            }
            "Bf" => {
                let v: Option<Vec<u32>> = val.split(',').map(|p| p.parse().ok()).collect();
                match v.as_deref() {
                    Some([a, b]) => r.buffer = Some((*a, *b)),
                    _ => return Err(malformed("Bf", line)),
                }
            }
            "Ln" => r.line_number = Some(val.parse().map_err(|_| malformed("Ln", line))?),
            "Pn" => {
                if !val.bytes().all(|b| b.is_ascii_uppercase()) {
                    return Err(malformed("Pn", line));
                }
                r.pins = Some(val.to_string());
            }
            "Ov" => {
                let v: Option<Vec<u32>> = val.split(',').map(|p| p.parse().ok()).collect();
                match v.as_deref() {
                    Some([a, b, c]) => r.overrides = Some([*a, *b, *c]),
                    _ => return Err(malformed("Ov", line)),
                }
            }
            "A" => {
                if !val.bytes().all(|b| b.is_ascii_alphabetic()) {
                    return Err(malformed("A", line));
                }
                r.accessories = Some(val.to_string());
            }
            k if !k.is_empty() && k.bytes().all(|b| b.is_ascii_alphanumeric()) => {}
            _ => return Err(malformed("status field name", line)),
        }
    }
    if r.mpos_mm.is_none() && r.wpos_mm.is_none() {
        return Err(malformed("status report without MPos or WPos", line));
    }
    Ok(r)
}

fn parse_banner(line: &str) -> Option<Banner> {
    let (flavour, rest) = if let Some(r) = line.strip_prefix("GrblHAL ") {
        (Flavour::GrblHal, r)
    } else if let Some(r) = line.strip_prefix("Grbl ") {
        (Flavour::Grbl, r)
    } else {
        return None;
    };
    let (version, help) = rest.split_once(' ')?;
    if !help.starts_with('[') || !help.ends_with("for help]") {
        return None;
    }
    if version.is_empty()
        || !version
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'.')
    {
        return None;
    }
    Some(Banner {
        flavour,
        version: version.to_string(),
    })
}

/// Parse one received line (without `\r`/`\n`).
pub fn parse_line(line: &str) -> Result<Reply, ParseError> {
    if !line.bytes().all(|b| (0x20..0x7f).contains(&b)) {
        return Err(ParseError::NotAscii(line.to_string()));
    }
    let line = line.trim();
    if line.is_empty() {
        return Ok(Reply::Empty);
    }
    if line == "ok" {
        return Ok(Reply::Ok);
    }
    if let Some(c) = line.strip_prefix("error:") {
        return parse_code(c)
            .map(Reply::Error)
            .ok_or_else(|| malformed("error code", line));
    }
    if let Some(c) = line.strip_prefix("ALARM:") {
        return parse_code(c)
            .map(Reply::Alarm)
            .ok_or_else(|| malformed("alarm code", line));
    }
    if line.starts_with('<') {
        return parse_status(line).map(Reply::Status);
    }
    if let Some(inner) = line.strip_prefix('[') {
        let inner = inner
            .strip_suffix(']')
            .ok_or_else(|| malformed("feedback brackets", line))?;
        let (tag, text) = inner
            .split_once(':')
            .ok_or_else(|| malformed("feedback tag", line))?;
        if tag.is_empty() || !tag.bytes().all(|b| b.is_ascii_alphanumeric()) {
            return Err(malformed("feedback tag", line));
        }
        let text = text.to_string();
        return Ok(match tag {
            "MSG" => Reply::Message(text),
            "GC" => Reply::ParserState(text),
            "VER" => Reply::Version(text),
            "OPT" => Reply::Options(text),
            _ => Reply::Feedback(tag.to_string(), text),
        });
    }
    if let Some(rest) = line.strip_prefix('$') {
        let (n, v) = rest
            .split_once('=')
            .ok_or_else(|| ParseError::Unrecognised(line.to_string()))?;
        if n.is_empty() || n.len() > 5 || !n.bytes().all(|b| b.is_ascii_digit()) {
            return Err(malformed("setting number", line));
        }
        // Stock GRBL appends a comment in verbose builds: `$0=10 (step pulse, usec)`.
        let v = v.split(" (").next().unwrap_or("").trim();
        return Ok(Reply::Setting {
            number: n.parse().map_err(|_| malformed("setting number", line))?,
            value: v.to_string(),
        });
    }
    if let Some(b) = parse_banner(line) {
        return Ok(Reply::Banner(b));
    }
    Err(ParseError::Unrecognised(line.to_string()))
}

/// Splits a received byte stream into lines (`\n` or `\r` terminated).
///
/// A line longer than [`LineBuffer::MAX_LINE`] without a terminator is
/// returned as an over-long line error (its bytes are dropped), so a stream
/// of garbage cannot grow memory without bound.
#[derive(Debug, Default, Clone)]
pub struct LineBuffer {
    buf: Vec<u8>,
    overflowed: bool,
}

/// What [`LineBuffer::next_line`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RawLine {
    /// A complete line (lossily decoded: invalid UTF-8 becomes U+FFFD,
    /// which [`parse_line`] rejects).
    Line(String),
    /// More than [`LineBuffer::MAX_LINE`] bytes without a line ending.
    TooLong,
}

impl LineBuffer {
    /// Longest line accepted, bytes (grblHAL's `$$` help lines stay below).
    pub const MAX_LINE: usize = 1024;

    /// An empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Drop everything buffered (after a reset).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.overflowed = false;
    }

    /// The next complete line, if any; empty lines are skipped.
    pub fn next_line(&mut self) -> Option<RawLine> {
        loop {
            match self.buf.iter().position(|&b| b == b'\n' || b == b'\r') {
                Some(i) => {
                    let line: Vec<u8> = self.buf.drain(..=i).take(i).collect();
                    if std::mem::take(&mut self.overflowed) {
                        // Tail of an over-long line: already reported.
                        continue;
                    }
                    if line.is_empty() {
                        continue;
                    }
                    return Some(RawLine::Line(String::from_utf8_lossy(&line).into_owned()));
                }
                None => {
                    if self.buf.len() > Self::MAX_LINE {
                        self.buf.clear();
                        if !self.overflowed {
                            self.overflowed = true;
                            return Some(RawLine::TooLong);
                        }
                    }
                    return None;
                }
            }
        }
    }
}

impl fmt::Display for Flavour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Flavour::Grbl => "GRBL",
            Flavour::GrblHal => "grblHAL",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn status(line: &str) -> StatusReport {
        match parse_line(line) {
            Ok(Reply::Status(s)) => s,
            other => panic!("{line}: {other:?}"),
        }
    }

    #[test]
    fn ok_error_alarm() {
        assert_eq!(parse_line("ok"), Ok(Reply::Ok));
        assert_eq!(parse_line("error:22"), Ok(Reply::Error(22)));
        assert_eq!(parse_line("ALARM:1"), Ok(Reply::Alarm(1)));
        assert_eq!(parse_line(""), Ok(Reply::Empty));
        assert!(parse_line("error:").is_err());
        assert!(parse_line("error:x2").is_err());
        assert!(parse_line("ALARM:-1").is_err());
        assert!(parse_line("ok!").is_err());
        assert!(parse_line("OK").is_err());
    }

    #[test]
    fn banners_of_grbl_and_grblhal() {
        assert_eq!(
            parse_line("Grbl 1.1h ['$' for help]"),
            Ok(Reply::Banner(Banner {
                flavour: Flavour::Grbl,
                version: "1.1h".into()
            }))
        );
        assert_eq!(
            parse_line("GrblHAL 1.1f ['$' or '$HELP' for help]"),
            Ok(Reply::Banner(Banner {
                flavour: Flavour::GrblHal,
                version: "1.1f".into()
            }))
        );
        assert!(parse_line("Grbl 1.1h").is_err());
        assert!(parse_line("Grbl").is_err());
    }

    #[test]
    fn status_minimal_grbl_1_1h_default() {
        // $10=1 default report of stock GRBL 1.1h.
        let s = status("<Idle|MPos:0.000,0.000,0.000|FS:0,0>");
        assert_eq!(s.state, GrblState::Idle);
        assert_eq!(s.mpos_mm, Some(vec![0.0, 0.0, 0.0]));
        assert_eq!(s.feed_mm_per_min, Some(0.0));
        assert_eq!(s.spindle, Some(0.0));
        assert_eq!(s.wco_mm, None);
        assert_eq!(s.overrides, None);
    }

    #[test]
    fn status_with_wco_ov_pins_accessories_buffer_line() {
        let s = status("<Run|MPos:12.500,-3.250,0.000|Bf:15,128|Ln:99|FS:500,8000|Pn:XZP|WCO:1.000,2.000,0.000>");
        assert_eq!(s.state, GrblState::Run);
        assert_eq!(s.mpos_mm, Some(vec![12.5, -3.25, 0.0]));
        assert_eq!(s.buffer, Some((15, 128)));
        assert_eq!(s.line_number, Some(99));
        assert_eq!(s.feed_mm_per_min, Some(500.0));
        assert_eq!(s.spindle, Some(8000.0));
        assert_eq!(s.pins.as_deref(), Some("XZP"));
        assert_eq!(s.wco_mm, Some(vec![1.0, 2.0, 0.0]));
        let s = status("<Hold:0|MPos:1.000,2.000,3.000|FS:0,250|Ov:100,100,100|A:SF>");
        assert_eq!(s.state, GrblState::Hold(0));
        assert_eq!(s.overrides, Some([100, 100, 100]));
        assert_eq!(s.accessories.as_deref(), Some("SF"));
        assert_eq!(
            status("<Hold:1|MPos:0,0,0|FS:0,0>").state,
            GrblState::Hold(1)
        );
        assert_eq!(
            status("<Door:2|MPos:0,0,0|FS:0,0>").state,
            GrblState::Door(2)
        );
        for (t, st) in [
            ("Alarm", GrblState::Alarm),
            ("Jog", GrblState::Jog),
            ("Home", GrblState::Home),
            ("Check", GrblState::Check),
            ("Sleep", GrblState::Sleep),
        ] {
            assert_eq!(
                status(&format!("<{t}|MPos:0.000,0.000,0.000|FS:0,0>")).state,
                st
            );
        }
    }

    #[test]
    fn status_grblhal_five_axes_and_unknown_fields() {
        let s = status("<Idle|MPos:10.000,20.000,0.000,30.000,40.000|Bf:100,1023|FS:0,0|H:1,7|WCO:0.000,0.000,0.000,0.000,0.000>");
        assert_eq!(s.mpos_mm, Some(vec![10.0, 20.0, 0.0, 30.0, 40.0]));
        assert_eq!(s.buffer, Some((100, 1023)));
    }

    #[test]
    fn wpos_converts_with_remembered_wco() {
        // WPos = MPos - WCO, so MPos = WPos + WCO.
        let s = status("<Idle|WPos:5.000,-1.000,2.000|FS:0,0>");
        assert_eq!(s.machine_position_mm(None), None);
        assert_eq!(
            s.machine_position_mm(Some(&[10.0, 1.0, -2.0])),
            Some(vec![15.0, 0.0, 0.0])
        );
        // A WCO in the same report wins over the remembered one.
        let s = status("<Idle|WPos:5.000,-1.000,2.000|FS:0,0|WCO:1.000,1.000,1.000>");
        assert_eq!(
            s.machine_position_mm(Some(&[10.0, 1.0, -2.0])),
            Some(vec![6.0, 0.0, 3.0])
        );
        // GRBL 1.1 `F:` field when the spindle is compiled out.
        let s = status("<Run|WPos:0.000,0.000,0.000|F:300.0|WCO:0,0,0>");
        assert_eq!(s.feed_mm_per_min, Some(300.0));
    }

    #[test]
    fn bracketed_messages_and_settings() {
        assert_eq!(
            parse_line("[MSG:'$H'|'$X' to unlock]"),
            Ok(Reply::Message("'$H'|'$X' to unlock".into()))
        );
        assert_eq!(
            parse_line("[MSG:Caution: Unlocked]"),
            Ok(Reply::Message("Caution: Unlocked".into()))
        );
        assert_eq!(
            parse_line("[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"),
            Ok(Reply::ParserState(
                "G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0".into()
            ))
        );
        assert_eq!(
            parse_line("[VER:1.1h.20190830:]"),
            Ok(Reply::Version("1.1h.20190830:".into()))
        );
        assert_eq!(
            parse_line("[OPT:V,15,128]"),
            Ok(Reply::Options("V,15,128".into()))
        );
        assert_eq!(
            parse_line("[PRB:0.000,0.000,1.492:1]"),
            Ok(Reply::Feedback("PRB".into(), "0.000,0.000,1.492:1".into()))
        );
        assert_eq!(
            parse_line("$100=250.000"),
            Ok(Reply::Setting {
                number: 100,
                value: "250.000".into()
            })
        );
        assert_eq!(
            parse_line("$100=250.000").unwrap().setting_value(),
            Some((100, 250.0))
        );
        assert_eq!(
            parse_line("$0=10 (step pulse, usec)")
                .unwrap()
                .setting_value(),
            Some((0, 10.0))
        );
        assert!(parse_line("$=1").is_err());
        assert!(parse_line("$N0=").is_err());
        assert!(parse_line("[MSG:unterminated").is_err());
    }

    #[test]
    fn garbled_status_reports_are_errors() {
        for l in [
            "<Idle|MPos:0.000,0.0|0,0.000|FS:0,0>",
            "<Idle|MPos:0.000,abc,0.000|FS:0,0>",
            "<Idel|MPos:0.000,0.000,0.000|FS:0,0>",
            "<Idle|MPos:0.000,0.000,0.000|FS:0,0",
            "<Idle|FS:0,0>",
            "<Idle|MPos:nan,0,0|FS:0,0>",
            "<Idle|MPos:inf,0,0|FS:0,0>",
            "<Idle|MPos:1e5,0,0|FS:0,0>",
            "<Hold:7|MPos:0,0,0|FS:0,0>",
            "<Idle|MPos:0,0,0|FS:0>",
            "<Idle|MPos:0,0,0|Ov:100,100>",
            "<>",
            "<|>",
        ] {
            assert!(parse_line(l).is_err(), "{l}");
        }
        assert!(matches!(
            parse_line("ok\u{7}"),
            Err(ParseError::NotAscii(_))
        ));
    }

    #[test]
    fn line_buffer_splits_crlf_and_bounds_garbage() {
        let mut b = LineBuffer::new();
        b.push(b"o");
        assert_eq!(b.next_line(), None);
        b.push(b"k\r\nerror:2\r\n<Idle|MPos:0,0,0|FS:0,0>\n");
        assert_eq!(b.next_line(), Some(RawLine::Line("ok".into())));
        assert_eq!(b.next_line(), Some(RawLine::Line("error:2".into())));
        assert!(matches!(b.next_line(), Some(RawLine::Line(l)) if l.starts_with("<Idle")));
        assert_eq!(b.next_line(), None);
        b.push(&vec![b'x'; LineBuffer::MAX_LINE + 1]);
        assert_eq!(b.next_line(), Some(RawLine::TooLong));
        b.push(b"yyy\nok\n");
        assert_eq!(b.next_line(), Some(RawLine::Line("ok".into())));
        b.push(&[0xff, 0xfe, b'\n']);
        let Some(RawLine::Line(l)) = b.next_line() else {
            panic!()
        };
        assert!(parse_line(&l).is_err());
    }

    #[test]
    fn fuzz_random_bytes_never_panic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let seeds = [
            "<Run|MPos:12.500,-3.250,0.000|Bf:15,128|FS:500,8000|Pn:XZP|WCO:1.000,2.000,0.000>",
            "Grbl 1.1h ['$' for help]",
            "[MSG:'$H'|'$X' to unlock]",
            "$130=300.000",
            "error:22",
            "ALARM:3",
        ];
        let alphabet = b"<>|:,.-0123456789[]$=MPosWCOFSBfPnXYZokerrorALARMGrbl \r\n\x00\xff";
        let mut lines = 0;
        for i in 0..20_000 {
            let bytes: Vec<u8> = if i % 2 == 0 {
                let n = rng.gen_range(0..120);
                (0..n)
                    .map(|_| {
                        if rng.gen_bool(0.5) {
                            alphabet[rng.gen_range(0..alphabet.len())]
                        } else {
                            rng.gen()
                        }
                    })
                    .collect()
            } else {
                // Mutate a valid line: flip, drop or insert bytes.
                let mut b = seeds[rng.gen_range(0..seeds.len())].as_bytes().to_vec();
                for _ in 0..rng.gen_range(1..4) {
                    let at = rng.gen_range(0..b.len().max(1));
                    match rng.gen_range(0..3) {
                        0 if !b.is_empty() => b[at] = alphabet[rng.gen_range(0..alphabet.len())],
                        1 if !b.is_empty() => {
                            b.remove(at);
                        }
                        _ => b.insert(at.min(b.len()), rng.gen()),
                    }
                }
                b
            };
            let mut buf = LineBuffer::new();
            buf.push(&bytes);
            buf.push(b"\n");
            while let Some(l) = buf.next_line() {
                lines += 1;
                if let RawLine::Line(l) = l {
                    if let Ok(Reply::Status(s)) = parse_line(&l) {
                        // Whatever parses must be finite.
                        for v in s.mpos_mm.iter().chain(s.wpos_mm.iter()).flatten() {
                            assert!(v.is_finite());
                        }
                    }
                }
            }
        }
        assert!(lines > 10_000);
    }
}
