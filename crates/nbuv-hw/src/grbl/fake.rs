//! A scripted GRBL controller behind the [`Transport`] trait, for tests
//! of the host side without a serial port.
//!
//! It answers in the exact text of stock GRBL 1.1h (banner, `ok`,
//! `error:N`, `ALARM:N`, `[MSG:...]`, `[VER:...]`, `$n=v`, status reports)
//! and keeps a simple machine model: moves take a configurable number of
//! status polls, `G4 P0` is answered only when motion has finished, `!`
//! holds, 0x18 resets (with `ALARM:3` if in motion). Faults are injected
//! through [`FakeFaults`]. Everything written is logged in [`FakeState`],
//! which the test keeps through [`FakeHandle`].

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::transport::Transport;
use crate::HwError;

/// Faults to inject, counted in motion lines (G0/G1 lines) from 1.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FakeFaults {
    /// No banner on open; only after a soft reset.
    pub no_banner_until_reset: bool,
    /// Never send a banner, even after a reset.
    pub silent: bool,
    /// Answer the n-th motion line with `error:code` (not executed).
    pub error_on_motion: Option<(usize, u16)>,
    /// Accept the n-th motion line, then push `ALARM:code` at the next poll
    /// and stop there (state Alarm, position kept where it stopped).
    pub alarm_on_motion: Option<(usize, u16)>,
    /// Accept the n-th motion line, then reset spontaneously at the next
    /// poll (banner, Alarm state as after power-up).
    pub banner_on_motion: Option<usize>,
    /// Stop answering `?` after the n-th motion line was accepted.
    pub stop_status_on_motion: Option<usize>,
    /// The n-th motion never progresses (stalled: `Run` at the same place).
    pub stall_on_motion: Option<usize>,
    /// Answer the n-th motion line with a garbled `ok` (`oj`).
    pub garble_ok_on_motion: Option<usize>,
    /// Drop the `ok` of the n-th motion line (lost on the line).
    pub drop_ok_on_motion: Option<usize>,
    /// Drop this many status reports (as if `?` bytes were lost), once.
    pub drop_status_reports: u32,
    /// Vanish (every read and write fails) once this many lines were received.
    pub disconnect_after_lines: Option<usize>,
}

/// The fake controller's state, shared between the transport and the test.
#[derive(Debug)]
pub struct FakeState {
    /// Axis letters, in MPos order (e.g. "XYZAB").
    pub axes: Vec<char>,
    /// Current machine position, mm.
    pub pos: Vec<f64>,
    target: Vec<f64>,
    start: Vec<f64>,
    /// Status polls a move takes.
    pub polls_per_move: u32,
    polls_left: u32,
    moving: bool,
    stalled: bool,
    /// State name as in a status report ("Idle", "Run", "Hold:0", "Alarm", ...).
    pub state: String,
    /// `$N` settings.
    pub settings: BTreeMap<u32, String>,
    /// Bytes waiting to be read by the host.
    pub output: VecDeque<u8>,
    rx: Vec<u8>,
    /// Every line received (real-time bytes excluded), as sent.
    pub lines: Vec<String>,
    /// Every real-time byte received, with its time.
    pub realtime: Vec<(u8, Instant)>,
    /// Time of each `?` received.
    pub status_queries: Vec<Instant>,
    pending_dwell: bool,
    absolute: bool,
    /// Spindle (LED) S value, 0 when off.
    pub spindle: f64,
    motion_lines: usize,
    /// The faults to inject.
    pub faults: FakeFaults,
    pending_alarm: Option<u16>,
    pending_banner: bool,
    status_dead: bool,
    /// Whether the fake has vanished.
    pub disconnected: bool,
    reports: u32,
    /// Times the fake was reset (0x18 or spontaneous).
    pub resets: u32,
}

/// Shared handle to a fake's state.
#[derive(Debug, Clone)]
pub struct FakeHandle(Arc<Mutex<FakeState>>);

impl FakeHandle {
    /// Lock the state.
    pub fn state(&self) -> MutexGuard<'_, FakeState> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The fake controller as a [`Transport`].
#[derive(Debug)]
pub struct FakeGrbl {
    state: Arc<Mutex<FakeState>>,
    name: String,
}

/// Settings of a plotter-like stock GRBL 1.1h (homing on, soft limits on).
pub fn default_settings() -> BTreeMap<u32, String> {
    let mut s = BTreeMap::new();
    for (n, v) in [
        (0, "10"),
        (1, "25"),
        (10, "1"),
        (20, "1"),
        (21, "1"),
        (22, "1"),
        (23, "0"),
        (24, "25.000"),
        (25, "500.000"),
        (27, "1.000"),
        (30, "1000"),
        (31, "0"),
        (32, "0"),
        (100, "80.000"),
        (101, "80.000"),
        (102, "80.000"),
        (110, "3000.000"),
        (111, "3000.000"),
        (112, "3000.000"),
        (120, "200.000"),
        (121, "200.000"),
        (122, "200.000"),
        (130, "400.000"),
        (131, "300.000"),
        (132, "100.000"),
    ] {
        s.insert(n, v.to_string());
    }
    s
}

const BANNER: &str = "\r\nGrbl 1.1h ['$' for help]\r\n";

impl FakeGrbl {
    /// A fake with the given axis letters (MPos order), settings and faults.
    pub fn new(axes: &str, faults: FakeFaults) -> (FakeGrbl, FakeHandle) {
        let n = axes.len();
        let mut st = FakeState {
            axes: axes.chars().collect(),
            pos: vec![0.0; n],
            target: vec![0.0; n],
            start: vec![0.0; n],
            polls_per_move: 0,
            polls_left: 0,
            moving: false,
            stalled: false,
            state: "Alarm".into(),
            settings: default_settings(),
            output: VecDeque::new(),
            rx: Vec::new(),
            lines: Vec::new(),
            realtime: Vec::new(),
            status_queries: Vec::new(),
            pending_dwell: false,
            absolute: true,
            spindle: 0.0,
            motion_lines: 0,
            faults,
            pending_alarm: None,
            pending_banner: false,
            status_dead: false,
            disconnected: false,
            reports: 0,
            resets: 0,
        };
        if !st.faults.no_banner_until_reset && !st.faults.silent {
            st.push(BANNER);
            st.push("[MSG:'$H'|'$X' to unlock]\r\n");
        }
        let state = Arc::new(Mutex::new(st));
        (
            FakeGrbl {
                state: Arc::clone(&state),
                name: format!("fake-grbl-{axes}"),
            },
            FakeHandle(state),
        )
    }
}

fn fmt_list(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(",")
}

impl FakeState {
    fn push(&mut self, s: &str) {
        self.output.extend(s.as_bytes());
    }

    fn status(&mut self) {
        if self.status_dead {
            return;
        }
        if self.faults.drop_status_reports > 0 {
            self.faults.drop_status_reports -= 1;
            return;
        }
        if let Some(code) = self.pending_alarm.take() {
            self.moving = false;
            self.pending_dwell = false;
            self.state = "Alarm".into();
            self.push(&format!("ALARM:{code}\r\n"));
        }
        if std::mem::take(&mut self.pending_banner) {
            self.reset_state(false);
            self.state = "Alarm".into();
            self.push(BANNER);
            self.push("[MSG:'$H'|'$X' to unlock]\r\n");
        }
        if self.moving && self.state == "Run" && !self.stalled {
            if self.polls_left == 0 {
                self.pos = self.target.clone();
                self.moving = false;
                self.state = "Idle".into();
                if std::mem::take(&mut self.pending_dwell) {
                    self.push("ok\r\n");
                }
            } else {
                let k = self.polls_left as f64 / (self.polls_left as f64 + 1.0);
                self.pos = self
                    .start
                    .iter()
                    .zip(&self.target)
                    .map(|(s, t)| t + (s - t) * k)
                    .collect();
                self.polls_left -= 1;
            }
        }
        self.reports += 1;
        let mut s = format!(
            "<{}|MPos:{}|FS:{},{:.0}",
            self.state,
            fmt_list(&self.pos),
            if self.moving { 500 } else { 0 },
            self.spindle
        );
        if self.reports % 10 == 1 {
            s.push_str(&format!("|WCO:{}", fmt_list(&vec![0.0; self.pos.len()])));
        } else if self.reports % 10 == 2 {
            s.push_str("|Ov:100,100,100");
        }
        s.push_str(">\r\n");
        self.push(&s);
    }

    fn reset_state(&mut self, by_host: bool) {
        let moving_now = self.moving && self.state == "Run";
        self.moving = false;
        self.pending_dwell = false;
        self.spindle = 0.0;
        self.rx.clear();
        self.resets += 1;
        if by_host {
            if moving_now {
                self.push("ALARM:3\r\n");
                self.state = "Alarm".into();
            } else if self.state.starts_with("Hold") {
                self.state = "Idle".into();
            }
        }
    }

    fn realtime(&mut self, b: u8) {
        self.realtime.push((b, Instant::now()));
        match b {
            b'?' => {
                self.status_queries.push(Instant::now());
                self.status();
            }
            b'!' if self.state == "Run" || self.state == "Idle" => {
                self.state = "Hold:0".into();
            }
            b'~' if self.state == "Hold:0" => {
                self.state = if self.moving { "Run" } else { "Idle" }.into();
            }
            0x18 => {
                self.reset_state(true);
                if !self.faults.silent {
                    self.push(BANNER);
                    if self.state == "Alarm" {
                        self.push("[MSG:'$H'|'$X' to unlock]\r\n");
                    }
                }
            }
            _ => {}
        }
    }

    fn line(&mut self, raw: &str) {
        self.lines.push(raw.to_string());
        if let Some(n) = self.faults.disconnect_after_lines {
            if self.lines.len() >= n {
                self.disconnected = true;
                return;
            }
        }
        let l: String = raw
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect::<String>()
            .to_ascii_uppercase();
        let reply = self.execute(&l);
        if let Some(r) = reply {
            self.push(&r);
        }
    }

    // long: the scripted controller's command table: one arm per line a host sends
    fn execute(&mut self, l: &str) -> Option<String> {
        let alarm = self.state == "Alarm";
        match l {
            "" => return Some("ok\r\n".into()),
            "$I" => return Some("[VER:1.1h.20190830:]\r\n[OPT:V,15,128]\r\nok\r\n".into()),
            "$$" => {
                let mut s = String::new();
                for (n, v) in &self.settings {
                    s.push_str(&format!("${n}={v}\r\n"));
                }
                s.push_str("ok\r\n");
                return Some(s);
            }
            "$H" => {
                if self.settings.get(&22).map(String::as_str) != Some("1") {
                    return Some("error:5\r\n".into());
                }
                self.pos = vec![0.0; self.pos.len()];
                self.state = "Idle".into();
                return Some("ok\r\n".into());
            }
            "$X" => {
                if alarm {
                    self.state = "Idle".into();
                    return Some("[MSG:Caution: Unlocked]\r\nok\r\n".into());
                }
                return Some("ok\r\n".into());
            }
            _ => {}
        }
        if let Some(rest) = l.strip_prefix('$') {
            if let Some((n, v)) = rest.split_once('=') {
                if let Ok(n) = n.parse::<u32>() {
                    self.settings.insert(n, v.to_string());
                    return Some("ok\r\n".into());
                }
            }
            return Some("error:3\r\n".into());
        }
        if alarm {
            return Some("error:9\r\n".into());
        }
        // G-code: letter + number words.
        let mut words = Vec::new();
        let b = l.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let c = b[i] as char;
            if !c.is_ascii_alphabetic() {
                return Some("error:1\r\n".into());
            }
            let j = b[i + 1..]
                .iter()
                .position(|x| x.is_ascii_alphabetic())
                .map_or(b.len(), |p| i + 1 + p);
            let Ok(v) = l[i + 1..j].parse::<f64>() else {
                return Some("error:2\r\n".into());
            };
            words.push((c, v));
            i = j;
        }
        let mut motion = false;
        let mut dwell = false;
        let mut g53 = false;
        let mut target = self.pos.clone();
        for &(c, v) in &words {
            match (c, v) {
                ('G', v) if v == 0.0 || v == 1.0 => motion = true,
                ('G', 4.0) => dwell = true,
                ('G', 21.0) => {}
                ('G', 90.0) => self.absolute = true,
                ('G', 91.0) => self.absolute = false,
                ('G', 53.0) => g53 = true,
                ('M', v) if v == 3.0 || v == 5.0 => {}
                ('S', v) => self.spindle = v,
                ('F', _) | ('P', _) => {}
                (a, v) if self.axes.contains(&a) => {
                    let k = self.axes.iter().position(|x| *x == a).unwrap_or(0);
                    target[k] = if self.absolute || g53 {
                        v
                    } else {
                        self.pos[k] + v
                    };
                }
                _ => return Some("error:20\r\n".into()),
            }
        }
        if words.contains(&('M', 5.0)) {
            self.spindle = 0.0;
        }
        if dwell {
            if self.moving {
                self.pending_dwell = true;
                return None;
            }
            return Some("ok\r\n".into());
        }
        if motion {
            self.motion_lines += 1;
            let k = self.motion_lines;
            if let Some((n, code)) = self.faults.error_on_motion {
                if n == k {
                    return Some(format!("error:{code}\r\n"));
                }
            }
            self.start = self.pos.clone();
            self.target = target;
            self.moving = true;
            self.state = "Run".into();
            self.polls_left = self.polls_per_move;
            self.stalled = self.faults.stall_on_motion == Some(k);
            if let Some((n, code)) = self.faults.alarm_on_motion {
                if n == k {
                    self.pending_alarm = Some(code);
                }
            }
            if self.faults.banner_on_motion == Some(k) {
                self.pending_banner = true;
            }
            if self.faults.stop_status_on_motion == Some(k) {
                self.status_dead = true;
            }
            if self.faults.garble_ok_on_motion == Some(k) {
                return Some("oj\r\n".into());
            }
            if self.faults.drop_ok_on_motion == Some(k) {
                return None;
            }
        }
        Some("ok\r\n".into())
    }
}

impl Transport for FakeGrbl {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), HwError> {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if st.disconnected {
            return Err(HwError::disconnected(format!(
                "{}: write failed: device vanished",
                self.name
            )));
        }
        for &b in bytes {
            match b {
                b'?' | b'!' | b'~' | 0x18 | 0x84 | 0x85 | 0x90..=0xa1 => st.realtime(b),
                b'\n' | b'\r' => {
                    let line = String::from_utf8_lossy(&std::mem::take(&mut st.rx)).into_owned();
                    st.line(&line);
                    if st.disconnected {
                        return Err(HwError::disconnected(format!(
                            "{}: write failed: device vanished",
                            self.name
                        )));
                    }
                }
                b => st.rx.push(b),
            }
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, HwError> {
        {
            let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
            if st.disconnected {
                return Err(HwError::disconnected(format!(
                    "{}: read failed: device vanished",
                    self.name
                )));
            }
            if !st.output.is_empty() {
                let n = buf.len().min(st.output.len());
                for (i, b) in st.output.drain(..n).enumerate() {
                    buf[i] = b;
                }
                return Ok(n);
            }
        }
        std::thread::sleep(timeout.min(Duration::from_millis(1)));
        Ok(0)
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}
