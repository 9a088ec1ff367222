//! One controller on one port: line-by-line sending, reply matching,
//! status polling (at most one `?` outstanding, bounded rate, staleness
//! timeout), the progress watchdog, banner waits and the safe stop.
//!
//! Every method returns a typed [`HwError`]; the caller
//! ([`super::GrblPlotter`]) turns an error into a fault that locks motion.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::codes::{describe_alarm, describe_error};
use super::protocol::{parse_line, Banner, GrblState, LineBuffer, RawLine, Reply, StatusReport};
use super::transport::Transport;
use crate::{ErrorKind, HwError};

/// `tracing` target of the serial transcript: one debug event per line
/// (or real-time byte) sent (`> ...`) and per line received (`< ...`).
pub const TRANSCRIPT_TARGET: &str = "nbuv_serial";

/// Bytes as a transcript shows them: text as is without its line end,
/// control bytes as `<0xNN>`.
fn printable(bytes: &[u8]) -> String {
    let text = bytes.strip_suffix(b"\n").unwrap_or(bytes);
    let text = text.strip_suffix(b"\r").unwrap_or(text);
    text.iter()
        .map(|&b| match b {
            0x20..=0x7e => (b as char).to_string(),
            _ => format!("<0x{b:02X}>"),
        })
        .collect()
}

/// Timing of the link (see [`super::GrblOptions`]).
#[derive(Debug, Clone)]
pub(crate) struct Timing {
    pub banner_timeout: Duration,
    pub reset_banner_timeout: Duration,
    pub reply_timeout: Duration,
    pub status_interval: Duration,
    pub status_timeout: Duration,
    pub progress_timeout: Duration,
    pub hold_timeout: Duration,
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// How to wait for the reply of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Wait {
    /// A query or setting: a fixed reply time-out.
    Query,
    /// Motion (or anything that waits for motion): poll status, use the
    /// progress watchdog, and treat an `Alarm` status as a fault.
    Motion,
    /// `$H`: GRBL 1.1h sends nothing during the cycle, not even status
    /// reports, until its `ok` (or an alarm): no polls, no progress
    /// watchdog, only this deadline (from the board's homing settings).
    Homing {
        /// Longest the cycle may take before the board counts as dead.
        deadline: Duration,
    },
}

/// The line a link waits on.
struct Outstanding {
    line: String,
    wait: Wait,
    start: Instant,
    last_progress: Instant,
    last_seen: Option<(GrblState, Option<Vec<f64>>)>,
    out: Vec<Reply>,
}

/// Outcome of a safe stop of one controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct StopOutcome {
    /// No `ALARM:3` (reset in motion) was seen and the hold completed.
    pub position_kept: bool,
}

pub(crate) struct Link {
    t: Box<dyn Transport>,
    pub name: String,
    rx: LineBuffer,
    queue: VecDeque<Reply>,
    pub alive: bool,
    pub banner: Option<Banner>,
    pub version: Option<String>,
    pub build_options: Option<String>,
    pub settings: BTreeMap<u32, f64>,
    pub wco_mm: Option<Vec<f64>>,
    pub last_status: Option<StatusReport>,
    /// Time the last status report arrived.
    last_status_at: Option<Instant>,
    /// Time the outstanding `?` was sent (at most one).
    poll_sent_at: Option<Instant>,
    /// Consecutive `?` that went unanswered (a lost byte is re-asked).
    unanswered_polls: u32,
    /// Time the last `?` was sent (for the rate limit).
    last_poll_at: Option<Instant>,
    pub last_ack: Option<String>,
    pub last_alarm: Option<u16>,
    pub messages: Vec<String>,
    pub timing: Timing,
    outstanding: Option<Outstanding>,
    /// During a safe stop: replies to lines sent before it are ignored.
    stopping: bool,
    /// A `$H` was sent and neither its `ok` nor a stop followed (the board
    /// may still be in its silent cycle, even after the wait failed).
    in_homing_cycle: bool,
    /// The board stopped answering (a reply, homing or status time-out):
    /// its safe stop waits only [`Link::DEAD_BANNER_WAIT`] for the banner.
    unresponsive: bool,
}

impl Link {
    /// Unanswered `?` in a row that make the status stale.
    pub const MAX_UNANSWERED_POLLS: u32 = 3;

    /// Longest wait for the banner after soft-resetting a board already
    /// known not to answer (a live GRBL answers 0x18 within milliseconds):
    /// the margin between a dead board's deadline and the user's error.
    pub const DEAD_BANNER_WAIT: Duration = Duration::from_millis(300);

    pub fn new(t: Box<dyn Transport>, timing: Timing) -> Link {
        let name = t.name();
        Link {
            t,
            name,
            rx: LineBuffer::new(),
            queue: VecDeque::new(),
            alive: true,
            banner: None,
            version: None,
            build_options: None,
            settings: BTreeMap::new(),
            wco_mm: None,
            last_status: None,
            last_status_at: None,
            poll_sent_at: None,
            unanswered_polls: 0,
            last_poll_at: None,
            last_ack: None,
            last_alarm: None,
            messages: Vec::new(),
            timing,
            outstanding: None,
            stopping: false,
            in_homing_cycle: false,
            unresponsive: false,
        }
    }

    fn err(&self, kind: ErrorKind, msg: impl std::fmt::Display) -> HwError {
        HwError::new(kind, format!("controller on {}: {msg}", self.name))
    }

    fn dead(&mut self, e: HwError) -> HwError {
        self.alive = false;
        let last = match &self.last_ack {
            Some(l) => format!("last acknowledged line: {l:?}"),
            None => "no line was acknowledged".to_string(),
        };
        HwError::new(ErrorKind::Disconnected, format!("{}; {last}", e.message())).with_cause_of(&e)
    }

    pub fn write(&mut self, bytes: &[u8]) -> Result<(), HwError> {
        if !self.alive {
            return Err(self.err(ErrorKind::Disconnected, "port is closed"));
        }
        // the serial transcript (the application writes it to the run
        // directory): every line and real-time byte sent
        tracing::debug!(target: TRANSCRIPT_TARGET, port = %self.name, "> {}", printable(bytes));
        self.t.write_all(bytes).map_err(|e| self.dead(e))
    }

    fn check_interrupt(&self) -> Result<(), HwError> {
        if let Some(f) = &self.timing.interrupt {
            if f.load(Ordering::SeqCst) {
                return Err(self.err(ErrorKind::Interrupted, "interrupted by the operator"));
            }
        }
        Ok(())
    }

    /// Read once (waiting up to `wait`) and queue every complete line.
    /// Garbled lines are errors, except garbled status reports, which are
    /// dropped (the poll is re-sent; staleness catches a dead link).
    fn pump(&mut self, wait: Duration) -> Result<(), HwError> {
        if !self.alive {
            return Err(self.err(ErrorKind::Disconnected, "port is closed"));
        }
        let mut buf = [0u8; 512];
        let n = self.t.read(&mut buf, wait).map_err(|e| self.dead(e))?;
        self.rx.push(&buf[..n]);
        while let Some(raw) = self.rx.next_line() {
            let line = match raw {
                RawLine::TooLong => {
                    return Err(self.err(
                        ErrorKind::Protocol,
                        "received more than 1024 bytes without a line end (wrong baud rate or noise on the line)",
                    ))
                }
                RawLine::Line(l) => l,
            };
            tracing::debug!(target: TRANSCRIPT_TARGET, port = %self.name, "< {}", printable(line.as_bytes()));
            match parse_line(&line) {
                Ok(Reply::Empty) => {}
                Ok(Reply::Status(s)) => {
                    self.poll_sent_at = None;
                    self.unanswered_polls = 0;
                    self.last_status_at = Some(Instant::now());
                    if let Some(w) = &s.wco_mm {
                        self.wco_mm = Some(w.clone());
                    }
                    self.queue.push_back(Reply::Status(s));
                }
                Ok(r) => self.queue.push_back(r),
                Err(e) if line.trim_start().starts_with('<') => {
                    // A corrupted status report: forget the poll, ask again.
                    self.poll_sent_at = None;
                    self.messages.push(format!("dropped garbled status: {e}"));
                }
                Err(e) => {
                    return Err(self.err(
                        ErrorKind::Protocol,
                        format!(
                            "garbled reply ({e}); cannot tell whether the last line was accepted"
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Send `?` if none is outstanding and the rate limit allows; fail if
    /// the outstanding one is stale.
    fn service_poll(&mut self) -> Result<(), HwError> {
        let now = Instant::now();
        if let Some(sent) = self.poll_sent_at {
            if now.duration_since(sent) > self.timing.status_timeout {
                self.unanswered_polls += 1;
                if self.unanswered_polls >= Self::MAX_UNANSWERED_POLLS {
                    return Err(self.err(
                        ErrorKind::Timeout,
                        format!(
                            "no status report to {} requests, {:.1} s each: the controller stopped answering",
                            self.unanswered_polls,
                            self.timing.status_timeout.as_secs_f64()
                        ),
                    ));
                }
                // The `?` or its report may have been lost on the line:
                // count that one as gone and ask again.
                self.write(b"?")?;
                self.poll_sent_at = Some(now);
                self.last_poll_at = Some(now);
            }
            return Ok(());
        }
        let due = self
            .last_poll_at
            .is_none_or(|t| now.duration_since(t) >= self.timing.status_interval);
        if due {
            self.write(b"?")?;
            self.poll_sent_at = Some(now);
            self.last_poll_at = Some(now);
        }
        Ok(())
    }

    /// Handle a push message that is not a reply; errors for alarms and
    /// banners (a reset we did not ask for).
    fn absorb_push(&mut self, r: Reply, wait: Wait) -> Result<Option<Reply>, HwError> {
        match r {
            Reply::Alarm(n) => {
                self.last_alarm = Some(n);
                Err(self.err(ErrorKind::Alarm, describe_alarm(n)))
            }
            Reply::Banner(b) => {
                self.banner = Some(b);
                Err(self.err(
                    ErrorKind::Reset,
                    "the controller reset itself (startup banner mid-run): position lost, home before moving",
                ))
            }
            Reply::Status(s) => {
                if s.state == GrblState::Alarm && wait == Wait::Motion && !self.stopping {
                    self.last_status = Some(s);
                    return Err(self.err(
                        ErrorKind::Alarm,
                        "the controller reports the Alarm state during motion",
                    ));
                }
                self.last_status = Some(s.clone());
                Ok(Some(Reply::Status(s)))
            }
            Reply::Message(m) => {
                self.messages.push(m);
                Ok(None)
            }
            other => Ok(Some(other)),
        }
    }

    /// Discard stale input and process pushes that arrived while idle
    /// (an alarm or a banner between moves is a fault).
    pub fn drain(&mut self) -> Result<(), HwError> {
        self.pump(Duration::ZERO)?;
        while let Some(r) = self.queue.pop_front() {
            match r {
                Reply::Ok | Reply::Error(_) => {
                    return Err(self.err(
                        ErrorKind::Protocol,
                        "an unexpected reply arrived while no line was outstanding",
                    ))
                }
                other => {
                    self.absorb_push(other, Wait::Query)?;
                }
            }
        }
        Ok(())
    }

    /// Send one line and wait for its `ok`. Other output (settings, `[VER]`
    /// ...) arriving meanwhile is returned.
    pub fn command(&mut self, line: &str, wait: Wait) -> Result<Vec<Reply>, HwError> {
        self.start(line, wait)?;
        loop {
            if let Some(out) = self.step(Duration::from_millis(5))? {
                return Ok(out);
            }
        }
    }

    /// Whether a line waits for its reply.
    pub fn has_outstanding(&self) -> bool {
        self.outstanding.is_some()
    }

    /// Send one line; its reply is collected by [`Link::step`].
    pub fn start(&mut self, line: &str, wait: Wait) -> Result<(), HwError> {
        self.check_interrupt()?;
        let mut bytes = line.as_bytes().to_vec();
        bytes.push(b'\n');
        self.write(&bytes)?;
        let now = Instant::now();
        self.in_homing_cycle = matches!(wait, Wait::Homing { .. });
        self.outstanding = Some(Outstanding {
            line: line.to_string(),
            wait,
            start: now,
            last_progress: now,
            last_seen: None,
            out: Vec::new(),
        });
        Ok(())
    }

    /// One round of waiting (reading up to `read_wait`) for the
    /// outstanding line: `Some(output)` once its `ok` arrived.
    pub fn step(&mut self, read_wait: Duration) -> Result<Option<Vec<Reply>>, HwError> {
        let r = self.step_inner(read_wait);
        if let Err(e) = &r {
            self.outstanding = None;
            self.note_timeout(e);
        }
        r
    }

    /// Remember that the board stopped answering (see `unresponsive`).
    fn note_timeout(&mut self, e: &HwError) {
        if e.kind() == ErrorKind::Timeout {
            self.unresponsive = true;
        }
    }

    fn check_deadlines(&mut self, o: (&str, Wait, Instant, Instant)) -> Result<(), HwError> {
        let (line, wait, start, last_progress) = o;
        let now = Instant::now();
        match wait {
            Wait::Query if now.duration_since(start) > self.timing.reply_timeout => Err(self.err(
                ErrorKind::Timeout,
                format!(
                    "no reply to {line:?} within {:.1} s",
                    self.timing.reply_timeout.as_secs_f64()
                ),
            )),
            Wait::Query => Ok(()),
            Wait::Motion => {
                self.service_poll()?;
                if now.duration_since(last_progress) > self.timing.progress_timeout {
                    return Err(self.err(
                        ErrorKind::Timeout,
                        format!(
                            "no progress for {:.1} s while waiting for {line:?} (motor stalled or controller hung?)",
                            self.timing.progress_timeout.as_secs_f64()
                        ),
                    ));
                }
                Ok(())
            }
            Wait::Homing { deadline } if now.duration_since(start) > deadline => Err(self.err(
                ErrorKind::Timeout,
                format!(
                    "no reply to {line:?} within {:.1} s (the longest homing cycle its $24, $25, $26, $27 and $130.. allow, plus a margin): the controller is dead, or a carriage never reached its switch",
                    deadline.as_secs_f64()
                ),
            )),
            Wait::Homing { .. } => Ok(()),
        }
    }

    fn step_inner(&mut self, read_wait: Duration) -> Result<Option<Vec<Reply>>, HwError> {
        self.check_interrupt()?;
        let Some(o) = self.outstanding.as_ref() else {
            return Ok(Some(Vec::new()));
        };
        let (line, wait) = (o.line.clone(), o.wait);
        self.check_deadlines((&line, wait, o.start, o.last_progress))?;
        if self.queue.is_empty() {
            self.pump(read_wait)?;
        }
        while let Some(r) = self.queue.pop_front() {
            match r {
                Reply::Ok => {
                    self.in_homing_cycle = false;
                    let o = self.outstanding.take();
                    self.last_ack = Some(line);
                    return Ok(Some(o.map(|o| o.out).unwrap_or_default()));
                }
                Reply::Error(n) => {
                    return Err(self.err(
                        ErrorKind::Protocol,
                        format!("{} in reply to {line:?}", describe_error(n)),
                    ))
                }
                other => {
                    let Some(r) = self.absorb_push(other, wait)? else {
                        continue;
                    };
                    let Some(o) = self.outstanding.as_mut() else {
                        continue;
                    };
                    if let Reply::Status(s) = &r {
                        let seen = (s.state, s.machine_position_mm(self.wco_mm.as_deref()));
                        if o.last_seen.as_ref() != Some(&seen) {
                            o.last_progress = Instant::now();
                            o.last_seen = Some(seen);
                        }
                    } else {
                        o.out.push(r);
                    }
                }
            }
        }
        Ok(None)
    }

    /// Watch a controller with no line outstanding while another one is
    /// waited on: poll its status (rate-limited) and read what it sends;
    /// an alarm, a banner, a stale status or a vanished port is an error.
    /// With `motion`, an `Alarm` state is an error too.
    pub fn watch(&mut self, motion: bool, read_wait: Duration) -> Result<(), HwError> {
        let r = self.watch_inner(motion, read_wait);
        if let Err(e) = &r {
            self.note_timeout(e);
        }
        r
    }

    fn watch_inner(&mut self, motion: bool, read_wait: Duration) -> Result<(), HwError> {
        self.check_interrupt()?;
        self.service_poll()?;
        self.pump(read_wait)?;
        let wait = if motion { Wait::Motion } else { Wait::Query };
        while let Some(r) = self.queue.pop_front() {
            match r {
                Reply::Ok | Reply::Error(_) => {
                    return Err(self.err(
                        ErrorKind::Protocol,
                        "an unexpected reply arrived while no line was outstanding",
                    ))
                }
                other => {
                    self.absorb_push(other, wait)?;
                }
            }
        }
        Ok(())
    }

    /// A status report requested after this call started (respecting the
    /// rate limit and the one-outstanding rule).
    pub fn fresh_status(&mut self) -> Result<StatusReport, HwError> {
        let r = self.fresh_status_inner();
        if let Err(e) = &r {
            self.note_timeout(e);
        }
        r
    }

    fn fresh_status_inner(&mut self) -> Result<StatusReport, HwError> {
        self.check_interrupt()?;
        let asked_after = Instant::now();
        loop {
            self.service_poll()?;
            self.pump(Duration::from_millis(5))?;
            while let Some(r) = self.queue.pop_front() {
                match r {
                    // A line sent before a safe stop may still be answered.
                    Reply::Ok | Reply::Error(_) if self.stopping => {}
                    Reply::Ok | Reply::Error(_) => {
                        return Err(self.err(
                            ErrorKind::Protocol,
                            "an unexpected reply arrived while no line was outstanding",
                        ))
                    }
                    other => {
                        if let Some(Reply::Status(s)) = self.absorb_push(other, Wait::Query)? {
                            let asked = self.last_poll_at.is_some_and(|t| t >= asked_after);
                            if asked && self.poll_sent_at.is_none() {
                                return Ok(s);
                            }
                        }
                    }
                }
            }
            self.check_interrupt()?;
        }
    }

    /// Machine position of the last status, mm (WPos converted with the
    /// remembered WCO).
    pub fn machine_position(&self, s: &StatusReport) -> Result<Vec<f64>, HwError> {
        s.machine_position_mm(self.wco_mm.as_deref())
            .ok_or_else(|| {
                self.err(
                ErrorKind::Protocol,
                "status reports WPos but no WCO has been received yet; set $10=1 to report MPos",
            )
            })
    }

    /// Wait for a banner for up to `timeout`; garbage before it is ignored
    /// (boot loaders and line noise on connect).
    pub fn wait_banner(&mut self, timeout: Duration) -> Result<Option<Banner>, HwError> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            match self.pump(Duration::from_millis(10)) {
                Ok(()) => {}
                Err(e) if e.kind() == ErrorKind::Protocol => {
                    self.rx.clear();
                    continue;
                }
                Err(e) => return Err(e),
            }
            while let Some(r) = self.queue.pop_front() {
                match r {
                    Reply::Banner(b) => {
                        self.banner = Some(b.clone());
                        self.unresponsive = false;
                        // Messages right after the banner belong to it.
                        return Ok(Some(b));
                    }
                    Reply::Alarm(n) => self.last_alarm = Some(n),
                    _ => {}
                }
            }
        }
        Ok(None)
    }

    /// Feed hold, wait (bounded) for the hold to complete, then soft reset
    /// and wait for the banner. Reports whether the position was kept.
    pub fn safe_stop(&mut self) -> Result<StopOutcome, HwError> {
        // A board in its homing cycle answers nothing and ignores a feed
        // hold: reset at once (the position is lost either way).
        let homing = self.in_homing_cycle;
        self.in_homing_cycle = false;
        self.outstanding = None;
        self.stopping = true;
        let r = self.safe_stop_inner(homing);
        self.stopping = false;
        r
    }

    fn safe_stop_inner(&mut self, homing: bool) -> Result<StopOutcome, HwError> {
        if !homing {
            self.write(b"!")?;
        }
        // A board that stopped answering gets no hold wait (the hold is
        // sent all the same) and a short banner wait: the user hears of it
        // within its deadline plus [`Link::DEAD_BANNER_WAIT`].
        let mut dead = std::mem::take(&mut self.unresponsive);
        let start = Instant::now();
        let mut held = false;
        self.last_alarm = None;
        let saved_interrupt = self.timing.interrupt.take();
        let result = (|| {
            while !homing && !dead && start.elapsed() < self.timing.hold_timeout {
                let s = match self.fresh_status() {
                    Ok(s) => s,
                    Err(e) if matches!(e.kind(), ErrorKind::Alarm | ErrorKind::Reset) => continue,
                    // Not answering: reset anyway (position counted as lost).
                    Err(e) if e.kind() == ErrorKind::Timeout => {
                        dead = true;
                        break;
                    }
                    Err(e) => return Err(e),
                };
                if matches!(
                    s.state,
                    GrblState::Hold(0)
                        | GrblState::Idle
                        | GrblState::Alarm
                        | GrblState::Sleep
                        | GrblState::Door(_)
                ) {
                    held = true;
                    break;
                }
            }
            self.write(&[0x18])?;
            self.queue.clear();
            self.poll_sent_at = None;
            self.last_poll_at = None;
            let wait = if dead {
                self.timing.reset_banner_timeout.min(Self::DEAD_BANNER_WAIT)
            } else {
                self.timing.reset_banner_timeout
            };
            let banner = self.wait_banner(wait)?;
            if banner.is_none() {
                let why = if dead {
                    format!(
                        "it did not answer the soft reset either (waited {:.1} s for its banner)",
                        wait.as_secs_f64()
                    )
                } else {
                    format!(
                        "no startup banner within {:.1} s of the soft reset",
                        wait.as_secs_f64()
                    )
                };
                return Err(self.err(ErrorKind::Timeout, why));
            }
            self.queue.clear();
            Ok(StopOutcome {
                position_kept: held
                    && self
                        .last_alarm
                        .is_none_or(super::codes::alarm_keeps_position),
            })
        })();
        self.timing.interrupt = saved_interrupt;
        result
    }
}

#[cfg(test)]
mod transcript_tests {
    #[test]
    fn transcript_lines_show_control_bytes_and_drop_line_ends() {
        assert_eq!(super::printable(b"G1 X10\n"), "G1 X10");
        assert_eq!(super::printable(b"ok\r\n"), "ok");
        assert_eq!(super::printable(b"?"), "?");
        assert_eq!(super::printable(&[0x18]), "<0x18>");
        assert_eq!(super::printable(&[0x85]), "<0x85>");
    }
}
