//! [`GrblPlotter`]: the rig's plotter on one or two GRBL / grblHAL
//! controllers, and [`GrblLight`]: the LED on a controller's spindle PWM.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

mod origin;

use super::codes::setting_name;
use super::homing::homing_deadline;
use super::link::{Link, Timing, Wait};
use super::protocol::{GrblState, Reply};
use super::transport::{SerialTransport, Transport};
use crate::{
    check_duty, Envelope, ErrorKind, HwError, Light, LogicalAxis, Plotter, PlotterStatus,
    RigPosition, Target,
};

/// Axis letters in the order GRBL and grblHAL list them in `MPos`.
pub const GRBL_AXIS_ORDER: &str = "XYZABC";

/// Where one logical axis lives: which controller, which G-code letter, and
/// which entry of that controller's `MPos` list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisRef {
    /// Index of the controller (port) in the list given to the plotter.
    pub controller: usize,
    /// G-code axis letter (`X`, `Y`, `Z`, `A`, `B`, `C`).
    pub letter: char,
    /// Index into the controller's reported `MPos` values.
    pub mpos_index: usize,
}

impl AxisRef {
    /// An axis on `controller` named `letter`, with the `MPos` index of
    /// grblHAL's numbering (X Y Z A B C: all axes listed in that order).
    pub fn grbl(controller: usize, letter: char) -> Result<AxisRef, HwError> {
        let letter = letter.to_ascii_uppercase();
        let mpos_index = GRBL_AXIS_ORDER.find(letter).ok_or_else(|| {
            HwError::config(format!(
                "axis letter {letter:?} is not one of {GRBL_AXIS_ORDER}"
            ))
        })?;
        Ok(AxisRef {
            controller,
            letter,
            mpos_index,
        })
    }
}

/// The mapping of the rig's four logical axes to controller axes (data,
/// so that `rig.toml` can describe any wiring), indexed by
/// [`LogicalAxis::index`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisMap {
    /// Camera x, camera y, light x, light y.
    pub axes: [AxisRef; 4],
}

impl AxisMap {
    /// Both carriages on one controller: camera on X Y, light on A B
    /// (grblHAL numbering: MPos is X, Y, Z, A, B).
    pub fn single_controller() -> AxisMap {
        AxisMap {
            axes: [
                AxisRef {
                    controller: 0,
                    letter: 'X',
                    mpos_index: 0,
                },
                AxisRef {
                    controller: 0,
                    letter: 'Y',
                    mpos_index: 1,
                },
                AxisRef {
                    controller: 0,
                    letter: 'A',
                    mpos_index: 3,
                },
                AxisRef {
                    controller: 0,
                    letter: 'B',
                    mpos_index: 4,
                },
            ],
        }
    }

    /// Two stock 3-axis controllers: camera on X Y of controller 0, light
    /// on X Y of controller 1.
    pub fn two_controllers() -> AxisMap {
        AxisMap {
            axes: [
                AxisRef {
                    controller: 0,
                    letter: 'X',
                    mpos_index: 0,
                },
                AxisRef {
                    controller: 0,
                    letter: 'Y',
                    mpos_index: 1,
                },
                AxisRef {
                    controller: 1,
                    letter: 'X',
                    mpos_index: 0,
                },
                AxisRef {
                    controller: 1,
                    letter: 'Y',
                    mpos_index: 1,
                },
            ],
        }
    }

    /// Where `axis` lives.
    pub fn get(&self, axis: LogicalAxis) -> AxisRef {
        self.axes[axis.index()]
    }

    /// Check the map against `n_controllers`: every controller index
    /// exists, letters valid, no controller axis used twice.
    pub fn validate(&self, n_controllers: usize) -> Result<(), HwError> {
        for (i, a) in self.axes.iter().enumerate() {
            let name = LogicalAxis::ALL[i].name();
            if a.controller >= n_controllers {
                return Err(HwError::config(format!(
                    "axis map: {name} is on controller {} but only {n_controllers} port(s) are configured",
                    a.controller
                )));
            }
            if !GRBL_AXIS_ORDER.contains(a.letter) {
                return Err(HwError::config(format!(
                    "axis map: {name} has letter {:?}, not one of {GRBL_AXIS_ORDER}",
                    a.letter
                )));
            }
            for (j, b) in self.axes.iter().enumerate().take(i) {
                if a.controller == b.controller
                    && (a.letter == b.letter || a.mpos_index == b.mpos_index)
                {
                    return Err(HwError::config(format!(
                        "axis map: {name} and {} both use axis {} of controller {}",
                        LogicalAxis::ALL[j].name(),
                        a.letter,
                        a.controller
                    )));
                }
            }
        }
        Ok(())
    }
}

/// The `$N` settings a controller must have (e.g. from the rig's firmware
/// profile), compared after connecting.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SettingsProfile {
    /// Expected value of each setting number.
    pub expected: BTreeMap<u32, f64>,
    /// Largest accepted absolute difference.
    pub tolerance: f64,
}

impl SettingsProfile {
    /// A profile from `($N, value)` pairs (e.g. the firmware's
    /// `RigProfile::settings()`, converted) and an absolute tolerance.
    pub fn new(expected: impl IntoIterator<Item = (u32, f64)>, tolerance: f64) -> Self {
        SettingsProfile {
            expected: expected.into_iter().collect(),
            tolerance,
        }
    }

    /// Compare `actual` (from `$$`) with the profile; the error lists every
    /// mismatch with the setting's name.
    pub fn check(&self, actual: &BTreeMap<u32, f64>, port: &str) -> Result<(), HwError> {
        let mut bad = Vec::new();
        for (&n, &want) in &self.expected {
            let name = setting_name(n)
                .map(|s| format!(" ({s})"))
                .unwrap_or_default();
            match actual.get(&n) {
                None => bad.push(format!("${n}{name} is missing (expected {want})")),
                Some(&got) if (got - want).abs() > self.tolerance || !got.is_finite() => bad.push(
                    format!("${n}{name} is {got}, the rig profile expects {want}"),
                ),
                Some(_) => {}
            }
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(HwError::config(format!(
                "controller on {port} does not match the rig profile: {}; fix the settings with $N=value (or update the profile) before moving",
                bad.join("; ")
            )))
        }
    }
}

/// Where the LED's PWM is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightChannel {
    /// Controller whose spindle PWM drives the LED.
    pub controller: usize,
    /// `S` value for full duty; `None`: the controller's `$30`.
    pub s_max: Option<f64>,
}

/// Timing and behaviour of the GRBL backend.
#[derive(Debug, Clone)]
pub struct GrblOptions {
    /// Wait for the startup banner after opening, before a soft reset
    /// (a USB board resets on open and takes about 2 s). Default 2.5 s.
    pub banner_timeout: Duration,
    /// Wait for the banner after a soft reset (0x18). Default 2 s.
    pub reset_banner_timeout: Duration,
    /// Reply time-out of non-motion lines (`$I`, `$$`, `$X`). Default 3 s.
    pub reply_timeout: Duration,
    /// Interval between status polls; GRBL recommends 5 Hz or less, and
    /// [`GrblPlotter::open`] refuses less than 200 ms. Default 200 ms.
    pub status_interval: Duration,
    /// A `?` unanswered for this long is a dead link. Default 1 s.
    pub status_timeout: Duration,
    /// Progress watchdog: no change of state or position while waiting for
    /// motion for this long is a fault. Default 10 s.
    pub progress_timeout: Duration,
    /// Bound of the wait for `Hold:0` in a safe stop. Default 5 s.
    pub hold_timeout: Duration,
    /// Largest accepted difference between a target and the reported
    /// position after the move, mm. Default 0.01.
    pub position_tolerance_mm: f64,
    /// The LED's PWM channel, if the LED is on a controller.
    pub light: Option<LightChannel>,
    /// Set by a Ctrl-C handler: every wait aborts with
    /// [`ErrorKind::Interrupted`] and the plotter does a safe stop.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Machine seconds per wall-clock second of the boards: 1 for real
    /// boards, the emulator's time scale for emulated ones. Divides the
    /// homing deadline computed from each board's settings.
    pub machine_time_scale: f64,
    /// The boards home on limit switches (`$H`). False: no switches;
    /// [`GrblPlotter::set_origin`] declares the position instead, and the
    /// envelope, checked on the host, is in those work coordinates.
    pub switches: bool,
}

impl Default for GrblOptions {
    fn default() -> Self {
        GrblOptions {
            banner_timeout: Duration::from_millis(2500),
            reset_banner_timeout: Duration::from_secs(2),
            reply_timeout: Duration::from_secs(3),
            status_interval: Duration::from_millis(200),
            status_timeout: Duration::from_secs(1),
            progress_timeout: Duration::from_secs(10),
            hold_timeout: Duration::from_secs(5),
            position_tolerance_mm: 0.01,
            light: None,
            interrupt: None,
            machine_time_scale: 1.0,
            switches: true,
        }
    }
}

impl GrblOptions {
    fn timing(&self) -> Timing {
        Timing {
            banner_timeout: self.banner_timeout,
            reset_banner_timeout: self.reset_banner_timeout,
            reply_timeout: self.reply_timeout,
            status_interval: self.status_interval,
            status_timeout: self.status_timeout,
            progress_timeout: self.progress_timeout,
            hold_timeout: self.hold_timeout,
            interrupt: self.interrupt.clone(),
        }
    }
}

/// One controller to open: port path, baud rate, expected settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PortSpec {
    /// Device path, e.g. `/dev/ttyUSB0` or a pseudo-terminal.
    pub path: String,
    /// Baud rate (GRBL 1.1: 115200).
    pub baud: u32,
    /// Settings to verify after connecting.
    pub profile: Option<SettingsProfile>,
}

#[derive(Debug, Clone)]
struct Fault {
    kind: ErrorKind,
    message: String,
    position_kept: bool,
}

struct Controller {
    links: Vec<Link>,
    axes: AxisMap,
    envelope: Envelope,
    options: GrblOptions,
    homed: bool,
    fault: Option<Fault>,
    light_duty: f64,
    /// Per controller: machine = rig coordinate + offset (the G54 offset
    /// of a board without switches; empty = none), by `MPos` index.
    offsets_mm: Vec<Vec<f64>>,
    /// The position of the last status read (rig coordinates).
    last_position: Option<RigPosition>,
}

fn fmt_mm(v: f64) -> String {
    let s = format!("{v:.3}");
    if s == "-0.000" {
        "0.000".into()
    } else {
        s
    }
}

/// Format a coordinate to the 3 decimals sent, rounding toward the inside
/// of `[lo, hi]` if plain rounding would leave it.
fn coord_inside(v: f64, lo: f64, hi: f64) -> Option<String> {
    let s = fmt_mm(v);
    let p: f64 = s.parse().ok()?;
    if p >= lo && p <= hi {
        return Some(s);
    }
    let q = if p > hi {
        (hi * 1000.0).floor() / 1000.0
    } else {
        (lo * 1000.0).ceil() / 1000.0
    };
    let s = fmt_mm(q);
    let p: f64 = s.parse().ok()?;
    (p >= lo && p <= hi).then_some(s)
}

impl Controller {
    /// Machine minus rig coordinate of `MPos` entry `i` of controller `c`.
    fn offset_mm(&self, c: usize, i: usize) -> f64 {
        self.offsets_mm
            .get(c)
            .and_then(|o| o.get(i))
            .copied()
            .unwrap_or(0.0)
    }

    /// What to do to know the position again.
    fn establish_hint(&self) -> &'static str {
        if self.options.switches {
            "home first (add --home to the nbuv command: every command connects anew and homes only when asked)"
        } else {
            "set the origin first: place the carriages at the origin and add --origin to the nbuv command (or run nbuv rig origin in the same command)"
        }
    }

    fn link_err(&mut self, e: HwError) -> HwError {
        self.fail(e)
    }

    /// Record a fault (locking motion), stop every live controller, and
    /// return the error with what to do next.
    fn fail(&mut self, e: HwError) -> HwError {
        let kind = e.kind();
        let mut kept = match kind {
            ErrorKind::Protocol | ErrorKind::Interrupted | ErrorKind::Config => true,
            ErrorKind::Alarm => {
                self.links
                    .iter()
                    .filter_map(|l| l.last_alarm)
                    .all(super::codes::alarm_keeps_position)
                    && self.links.iter().any(|l| l.last_alarm.is_some())
            }
            _ => false,
        };
        let mut notes = Vec::new();
        // After an earlier fault every board was stopped already: a second
        // error (e.g. a status query of a dead board) stops nothing again.
        let already_stopped = self.fault.is_some();
        if already_stopped {
            kept &= self.fault.as_ref().is_some_and(|f| f.position_kept);
        }
        for l in self
            .links
            .iter_mut()
            .filter(|l| l.alive && !already_stopped)
        {
            match l.safe_stop() {
                Ok(o) => kept &= o.position_kept,
                Err(se) => {
                    kept = false;
                    notes.push(format!("stopping {} failed: {}", l.name, se.detail()));
                }
            }
        }
        self.light_duty = 0.0;
        if !kept {
            self.homed = false;
        }
        let disconnected = self.links.iter().any(|l| !l.alive);
        let again = if self.options.switches {
            "home again (--home)"
        } else {
            "set the origin again (--origin, with the carriages placed at it)"
        };
        let remedy = if disconnected {
            format!("motion is locked: reconnect the board, then {again} before moving")
        } else if kept {
            format!("motion is locked: the position was kept (clear_alarm unlocks within this session; a new nbuv command must {again})")
        } else {
            format!("motion is locked: the position is lost; {again} before moving")
        };
        let mut message = if e.message().is_empty() {
            e.kind().to_string()
        } else {
            e.message().to_string()
        };
        for n in notes {
            message.push_str("; ");
            message.push_str(&n);
        }
        self.fault = Some(Fault {
            kind,
            message: format!("{message}; {remedy}"),
            position_kept: kept,
        });
        HwError::new(kind, message)
            .with_remedy(remedy)
            .with_cause_of(&e)
    }

    fn refuse_if_faulted(&self) -> Result<(), HwError> {
        if let Some(f) = &self.fault {
            return Err(HwError::new(
                f.kind,
                format!("refused: an earlier fault locks motion: {}", f.message),
            ));
        }
        Ok(())
    }

    fn drain_all(&mut self) -> Result<(), HwError> {
        for i in 0..self.links.len() {
            if let Err(e) = self.links[i].drain() {
                return Err(self.link_err(e));
            }
        }
        Ok(())
    }

    /// The G-code line for controller `c`, or `None` if it does not move.
    fn line_for(&self, c: usize, target: &Target) -> Result<Option<String>, HwError> {
        let mut words = String::new();
        for a in LogicalAxis::ALL {
            let r = self.axes.get(a);
            if r.controller != c {
                continue;
            }
            if let Some(v) = target.axis_mm(a) {
                let i = a.index();
                let s = coord_inside(v, self.envelope.min_mm[i], self.envelope.max_mm[i])
                    .ok_or_else(|| {
                        HwError::new(
                            ErrorKind::OutOfLimits,
                            format!(
                                "refused: {} target {v} mm cannot be written to 0.001 mm inside the envelope; nothing was sent",
                                a.name()
                            ),
                        )
                    })?;
                let off = self.offset_mm(c, r.mpos_index);
                let s = if off == 0.0 {
                    s
                } else {
                    fmt_mm(s.parse::<f64>().unwrap_or(v) + off)
                };
                words.push_str(&format!(" {}{s}", r.letter));
            }
        }
        if words.is_empty() {
            return Ok(None);
        }
        // G53: machine coordinates, so a work offset can never move the
        // target outside the envelope (which is in machine coordinates).
        Ok(Some(match target.feed_mm_per_min {
            None => format!("G21 G90 G53 G0{words}"),
            Some(f) => format!("G21 G90 G53 G1{words} F{:.1}", f),
        }))
    }

    fn read_position(&mut self) -> Result<(RigPosition, Vec<GrblState>), HwError> {
        let mut per_link = Vec::new();
        let mut states = Vec::new();
        for i in 0..self.links.len() {
            let s = match self.links[i].fresh_status() {
                Ok(s) => s,
                Err(e) => return Err(self.link_err(e)),
            };
            states.push(s.state);
            match self.links[i].machine_position(&s) {
                Ok(p) => per_link.push(p),
                Err(e) => return Err(self.link_err(e)),
            }
        }
        let mut v = [0.0; 4];
        for a in LogicalAxis::ALL {
            let r = self.axes.get(a);
            let off = self.offset_mm(r.controller, r.mpos_index);
            v[a.index()] = -off
                + *per_link[r.controller].get(r.mpos_index).ok_or_else(|| {
                    HwError::protocol(format!(
                    "controller on {} reports {} axes, but {} is mapped to axis {} (MPos entry {})",
                    self.links[r.controller].name,
                    per_link[r.controller].len(),
                    a.name(),
                    r.letter,
                    r.mpos_index + 1
                ))
                })?;
        }
        let pos = RigPosition {
            camera_xy_mm: [v[0], v[1]],
            light_xy_mm: [v[2], v[3]],
        };
        self.last_position = Some(pos);
        Ok((pos, states))
    }

    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError> {
        self.refuse_if_faulted()?;
        if self.links.iter().any(|l| !l.alive) {
            return Err(HwError::disconnected(
                "refused: a controller is disconnected",
            ));
        }
        if !self.homed {
            return Err(HwError::new(
                ErrorKind::NotHomed,
                format!(
                    "refused: the machine position is unknown; {}; nothing was sent",
                    self.establish_hint()
                ),
            ));
        }
        self.envelope.check(target)?;
        let mut lines = Vec::new();
        for c in 0..self.links.len() {
            if let Some(l) = self.line_for(c, target)? {
                lines.push((c, l));
            }
        }
        self.drain_all()?;
        for (c, line) in &lines {
            if let Err(e) = self.links[*c].command(line, Wait::Motion) {
                return Err(self.link_err(e));
            }
        }
        // `G4 P0` is answered only when the planner is empty: all motion
        // done. Every board is watched while any is waited on, so a fault
        // on one is seen within its status period, not after the other's move.
        for (c, _) in &lines {
            if let Err(e) = self.links[*c].start("G4 P0", Wait::Motion) {
                return Err(self.link_err(e));
            }
        }
        if let Err(e) = self.wait_all() {
            return Err(self.link_err(e));
        }
        // And the controller must then report Idle.
        let deadline = std::time::Instant::now() + self.options.progress_timeout;
        loop {
            let (pos, states) = self.read_position()?;
            if states.iter().all(|s| *s == GrblState::Idle) {
                for a in LogicalAxis::ALL {
                    if let Some(want) = target.axis_mm(a) {
                        let got = pos.axis_mm(a);
                        if (got - want).abs() > self.options.position_tolerance_mm + 5e-4 {
                            let e = HwError::protocol(format!(
                                "after the move {} is at {got} mm, not at the target {want} mm",
                                a.name()
                            ));
                            return Err(self.fail(e));
                        }
                    }
                }
                return Ok(pos);
            }
            if std::time::Instant::now() > deadline {
                let e = HwError::timeout(format!(
                    "the controller did not report Idle after the move finished (states {states:?})"
                ));
                return Err(self.fail(e));
            }
        }
    }

    /// Step every link with a line outstanding and watch the others until
    /// no line is outstanding.
    fn wait_all(&mut self) -> Result<(), HwError> {
        while self.links.iter().any(|l| l.has_outstanding()) {
            for l in &mut self.links {
                if l.has_outstanding() {
                    l.step(Duration::from_millis(2))?;
                } else {
                    l.watch(true, Duration::ZERO)?;
                }
            }
        }
        Ok(())
    }

    fn home(&mut self) -> Result<(), HwError> {
        if !self.options.switches {
            return Err(HwError::config(
                "this rig has no home switches (plotter.homing = \"none\"): place the carriages at the origin and set it (nbuv rig origin, or --origin)",
            ));
        }
        if self.links.iter().any(|l| !l.alive) {
            return Err(HwError::disconnected(
                "cannot home: a controller is disconnected; reconnect first",
            ));
        }
        self.fault = None;
        self.homed = false;
        // Pushes from before (an old alarm, a banner) are history now.
        for l in &mut self.links {
            let _ = l.drain();
            l.last_alarm = None;
        }
        // One board after the other, in port order (controller 0 first),
        // so two carriages never seek their switches at the same time;
        // the boards not homing are watched meanwhile.
        for i in 0..self.links.len() {
            let deadline =
                homing_deadline(&self.links[i].settings, self.options.machine_time_scale);
            if let Err(e) = self.links[i].start("$H", Wait::Homing { deadline }) {
                return Err(self.link_err(e));
            }
            loop {
                match self.links[i].step(Duration::from_millis(5)) {
                    Ok(Some(_)) => break,
                    Ok(None) => {}
                    Err(e) => return Err(self.link_err(e)),
                }
                for j in (0..self.links.len()).filter(|&j| j != i) {
                    if let Err(e) = self.links[j].watch(false, Duration::ZERO) {
                        return Err(self.link_err(e));
                    }
                }
            }
        }
        let (_, states) = self.read_position()?;
        if let Some(s) = states.iter().find(|s| **s != GrblState::Idle) {
            let e = HwError::protocol(format!(
                "after homing the controller reports {s:?}, not Idle"
            ));
            return Err(self.fail(e));
        }
        self.homed = true;
        Ok(())
    }

    fn clear(&mut self) -> Result<(), HwError> {
        if let Some(f) = self.fault.clone() {
            if self.links.iter().any(|l| !l.alive) {
                return Err(HwError::disconnected(format!(
                    "cannot clear: a controller is disconnected ({}); reconnect, then {}",
                    f.message,
                    self.establish_hint()
                )));
            }
            if !f.position_kept {
                return Err(HwError::new(
                    ErrorKind::NotHomed,
                    format!(
                        "cannot clear by unlocking: the position was lost ({}); home the machine",
                        f.message
                    ),
                ));
            }
        }
        for i in 0..self.links.len() {
            let _ = self.links[i].drain();
            let s = match self.links[i].fresh_status() {
                Ok(s) => s,
                Err(e) => return Err(self.link_err(e)),
            };
            if s.state == GrblState::Alarm {
                if !self.homed {
                    return Err(HwError::new(
                        ErrorKind::NotHomed,
                        "the controller is in Alarm and the position is unknown: home instead of unlocking",
                    ));
                }
                if let Err(e) = self.links[i].command("$X", Wait::Query) {
                    return Err(self.link_err(e));
                }
            }
            self.links[i].last_alarm = None;
        }
        self.fault = None;
        Ok(())
    }

    fn status(&mut self) -> Result<PlotterStatus, HwError> {
        self.drain_all()?;
        let (position, states) = self.read_position()?;
        Ok(PlotterStatus {
            states: states.iter().map(|s| s.machine_state()).collect(),
            position,
            homed: self.homed,
            fault: self.fault.as_ref().map(|f| f.message.clone()),
            last_acknowledged: self.links.iter().map(|l| l.last_ack.clone()).collect(),
        })
    }

    fn safe_stop(&mut self) -> Result<(), HwError> {
        // After a fault every live board was stopped (held, then reset) and
        // motion has been locked since: stopping again (e.g. the scan's
        // shutdown after the error) would hold and reset the boards a
        // second time. The reset switched the LED's PWM off.
        if self.fault.is_some() {
            self.light_duty = 0.0;
            return Ok(());
        }
        let mut kept = true;
        let mut errors = Vec::new();
        for l in self.links.iter_mut().filter(|l| l.alive) {
            match l.safe_stop() {
                Ok(o) => kept &= o.position_kept,
                Err(e) => {
                    kept = false;
                    errors.push(e.detail());
                }
            }
        }
        self.light_duty = 0.0;
        if !kept {
            self.homed = false;
        }
        let mut message =
            "stopped by a safe stop (feed hold, then reset); the light is off".to_string();
        if !errors.is_empty() {
            message.push_str("; ");
            message.push_str(&errors.join("; "));
        }
        self.fault = Some(Fault {
            kind: ErrorKind::Interrupted,
            message: message.clone(),
            position_kept: kept,
        });
        if errors.is_empty() {
            Ok(())
        } else {
            Err(HwError::new(ErrorKind::Io, message))
        }
    }

    fn set_light(&mut self, c: usize, s_max: Option<f64>, duty: f64) -> Result<(), HwError> {
        let duty = check_duty(duty)?;
        if duty > 0.0 {
            self.refuse_if_faulted()?;
        }
        if !self.links[c].alive {
            return Err(HwError::disconnected(
                "the light's controller is disconnected",
            ));
        }
        if let Err(e) = self.links[c].drain() {
            return Err(self.link_err(e));
        }
        let state = match self.links[c].fresh_status() {
            Ok(s) => s.state,
            Err(e) => return Err(self.link_err(e)),
        };
        if state == GrblState::Alarm {
            // Every GRBL alarm is entered through a reset, which stops the
            // spindle PWM: the light is already off.
            if duty == 0.0 {
                self.light_duty = 0.0;
                return Ok(());
            }
            return Err(HwError::new(
                ErrorKind::Alarm,
                "the light's controller is locked in Alarm: home (or unlock) before switching the light on",
            ));
        }
        let line = if duty == 0.0 {
            "M5".to_string()
        } else {
            let s_max = s_max
                .or_else(|| self.links[c].settings.get(&30).copied())
                .unwrap_or(1000.0);
            format!("M3 S{:.0}", (duty * s_max).round())
        };
        match self.links[c].command(&line, Wait::Motion) {
            Ok(_) => {
                self.light_duty = duty;
                Ok(())
            }
            // After a reset in Alarm the PWM is already off; M5 gets error:9.
            Err(e) if duty == 0.0 && self.fault.is_some() && e.kind() == ErrorKind::Protocol => {
                self.light_duty = 0.0;
                Ok(())
            }
            Err(e) => Err(self.link_err(e)),
        }
    }
}

/// The rig's plotter on one or two GRBL 1.1 / grblHAL controllers.
///
/// The constructor connects (banner, soft reset if none, `$I`, `$$`,
/// profile check). Motion is refused until [`Plotter::home`] succeeded;
/// every target is checked against the envelope before anything is sent;
/// lines go one at a time, each waiting for its `ok`; a move is finished
/// when `G4 P0` is acknowledged and every controller reports Idle. Any
/// `error:N`, `ALARM:N`, unexpected banner, garbled reply, stale status,
/// stalled progress or vanished port stops all controllers (feed hold, then
/// reset) and locks motion until cleared; nothing resumes by itself.
pub struct GrblPlotter {
    inner: Rc<RefCell<Controller>>,
    envelope: Envelope,
}

impl std::fmt::Debug for GrblPlotter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = self.inner.borrow();
        f.debug_struct("GrblPlotter")
            .field(
                "ports",
                &c.links.iter().map(|l| l.name.clone()).collect::<Vec<_>>(),
            )
            .field("homed", &c.homed)
            .finish()
    }
}

impl GrblPlotter {
    /// Open the serial ports (any tty path, including pseudo-terminals) and
    /// connect. `ports[i]` is controller `i` of the axis map.
    pub fn open(
        ports: &[PortSpec],
        axes: AxisMap,
        envelope: Envelope,
        options: GrblOptions,
    ) -> Result<GrblPlotter, HwError> {
        if options.status_interval < Duration::from_millis(200) {
            return Err(HwError::config(format!(
                "status interval {} ms polls faster than the 5 Hz GRBL allows",
                options.status_interval.as_millis()
            )));
        }
        let mut links: Vec<(Box<dyn Transport>, Option<SettingsProfile>)> = Vec::new();
        for p in ports {
            let t = SerialTransport::open(&p.path, p.baud)?;
            links.push((Box::new(t), p.profile.clone()));
        }
        Self::connect(links, axes, envelope, options)
    }

    /// Connect over already-open transports (serial ports or test doubles).
    pub fn connect(
        transports: Vec<(Box<dyn Transport>, Option<SettingsProfile>)>,
        axes: AxisMap,
        envelope: Envelope,
        options: GrblOptions,
    ) -> Result<GrblPlotter, HwError> {
        if transports.is_empty() {
            return Err(HwError::config("no controller port configured"));
        }
        axes.validate(transports.len())?;
        if let Some(l) = &options.light {
            if l.controller >= transports.len() {
                return Err(HwError::config(format!(
                    "the light is on controller {} but only {} port(s) are configured",
                    l.controller,
                    transports.len()
                )));
            }
        }
        let timing = options.timing();
        let mut links = Vec::new();
        for (i, (t, profile)) in transports.into_iter().enumerate() {
            let mut link = Link::new(t, timing.clone());
            Self::handshake(&mut link)?;
            if let Some(p) = profile {
                p.check(&link.settings, &link.name)?;
            }
            if options.light.is_some_and(|l| l.controller == i)
                && link.settings.get(&32).copied().unwrap_or(0.0) != 0.0
            {
                return Err(HwError::config(format!(
                    "controller on {}: laser mode is on ($32=1): the LED would switch off during rapid moves and not wait for motion; set $32=0",
                    link.name
                )));
            }
            links.push(link);
        }
        // Every mapped axis must exist in its controller's MPos list.
        for a in LogicalAxis::ALL {
            let r = axes.get(a);
            let link = &links[r.controller];
            let n = link
                .last_status
                .as_ref()
                .and_then(|s| s.machine_position_mm(link.wco_mm.as_deref()))
                .map_or(0, |p| p.len());
            if r.mpos_index >= n {
                return Err(HwError::config(format!(
                    "axis map: {} is axis {} (MPos entry {}), but the controller on {} reports {n} axes",
                    a.name(),
                    r.letter,
                    r.mpos_index + 1,
                    link.name
                )));
            }
        }
        let n_links = links.len();
        Ok(GrblPlotter {
            envelope,
            inner: Rc::new(RefCell::new(Controller {
                links,
                axes,
                envelope,
                options,
                homed: false,
                fault: None,
                light_duty: 0.0,
                offsets_mm: vec![Vec::new(); n_links],
                last_position: None,
            })),
        })
    }

    fn handshake(link: &mut Link) -> Result<(), HwError> {
        let t = link.timing.clone();
        if link.wait_banner(t.banner_timeout)?.is_none() {
            link.write(&[0x18])?;
            if link.wait_banner(t.reset_banner_timeout)?.is_none() {
                return Err(HwError::timeout(format!(
                    "no GRBL startup banner from {} (waited {:.1} s, then soft-reset and waited {:.1} s): wrong port or baud rate, or not a GRBL controller",
                    link.name,
                    t.banner_timeout.as_secs_f64(),
                    t.reset_banner_timeout.as_secs_f64()
                )));
            }
        }
        for r in link.command("$I", Wait::Query)? {
            match r {
                Reply::Version(v) => link.version = Some(v),
                Reply::Options(o) => link.build_options = Some(o),
                _ => {}
            }
        }
        let mut settings = BTreeMap::new();
        for r in link.command("$$", Wait::Query)? {
            if let Some((n, v)) = r.setting_value() {
                settings.insert(n, v);
            }
        }
        link.settings = settings;
        let s = link.fresh_status()?;
        link.machine_position(&s)?;
        Ok(())
    }

    /// A handle to the LED on the controller named in
    /// [`GrblOptions::light`], sharing this plotter's link.
    pub fn light(&self) -> Result<GrblLight, HwError> {
        let ch =
            self.inner.borrow().options.light.ok_or_else(|| {
                HwError::config("no light channel is configured on the controllers")
            })?;
        Ok(GrblLight {
            inner: Rc::clone(&self.inner),
            channel: ch,
        })
    }

    /// Settings each controller reported at connect (`$$`).
    pub fn settings(&self) -> Vec<BTreeMap<u32, f64>> {
        self.inner
            .borrow()
            .links
            .iter()
            .map(|l| l.settings.clone())
            .collect()
    }

    /// Write `$N=value` settings to controller `c`, one line at a time
    /// (never streamed: GRBL pauses its serial interrupt for the EEPROM
    /// write), in the order given, then re-read `$$` and check every value.
    /// A rejected line (`error:N`) stops the writing with that error.
    pub fn write_settings(&mut self, c: usize, settings: &[(u32, f64)]) -> Result<(), HwError> {
        let mut inner = self.inner.borrow_mut();
        let link = inner
            .links
            .get_mut(c)
            .ok_or_else(|| HwError::config(format!("no controller {c}")))?;
        for (n, v) in settings {
            let value = if v.fract() == 0.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.3}")
            };
            link.command(&format!("${n}={value}"), Wait::Query)?;
        }
        let mut now = BTreeMap::new();
        for r in link.command("$$", Wait::Query)? {
            if let Some((n, v)) = r.setting_value() {
                now.insert(n, v);
            }
        }
        for (n, v) in settings {
            if now.get(n).is_none_or(|got| (got - v).abs() > 1e-3) {
                return Err(HwError::protocol(format!(
                    "controller on {}: ${n} reads {:?} after writing {v}",
                    link.name,
                    now.get(n)
                )));
            }
        }
        link.settings = now;
        Ok(())
    }

    /// Banner version and `[VER:]` text of each controller.
    pub fn versions(&self) -> Vec<(Option<String>, Option<String>)> {
        self.inner
            .borrow()
            .links
            .iter()
            .map(|l| {
                (
                    l.banner
                        .as_ref()
                        .map(|b| format!("{} {}", b.flavour, b.version)),
                    l.version.clone(),
                )
            })
            .collect()
    }

    /// `[MSG:...]` texts received so far, per controller.
    pub fn messages(&self) -> Vec<Vec<String>> {
        self.inner
            .borrow()
            .links
            .iter()
            .map(|l| l.messages.clone())
            .collect()
    }

    /// Boards without switches: take the carriages' current position as
    /// `origin` (rig coordinates, mm, inside the envelope) with `G10 L20 P1`;
    /// afterwards motion is allowed as after homing.
    pub fn set_origin(&mut self, origin: &RigPosition) -> Result<(), HwError> {
        self.inner.borrow_mut().set_origin(origin)
    }

    /// A read-only view of what this plotter last reported (for a
    /// simulated camera rendering at a real plotter's positions).
    pub fn observer(&self) -> GrblObserver {
        GrblObserver {
            inner: Rc::clone(&self.inner),
        }
    }

    /// Whether the machine position is known.
    pub fn is_homed(&self) -> bool {
        self.inner.borrow().homed
    }

    /// The PWM duty last commanded to the LED (0 after any stop).
    pub fn light_duty(&self) -> f64 {
        self.inner.borrow().light_duty
    }
}

impl Plotter for GrblPlotter {
    fn home(&mut self) -> Result<(), HwError> {
        self.inner.borrow_mut().home()
    }
    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError> {
        self.inner.borrow_mut().move_to(target)
    }
    fn position(&mut self) -> Result<RigPosition, HwError> {
        let mut c = self.inner.borrow_mut();
        c.drain_all()?;
        c.read_position().map(|p| p.0)
    }
    fn status(&mut self) -> Result<PlotterStatus, HwError> {
        self.inner.borrow_mut().status()
    }
    fn safe_stop(&mut self) -> Result<(), HwError> {
        self.inner.borrow_mut().safe_stop()
    }
    fn clear_alarm(&mut self) -> Result<(), HwError> {
        self.inner.borrow_mut().clear()
    }
    fn envelope(&self) -> &Envelope {
        &self.envelope
    }
}

/// What a [`GrblPlotter`] last reported, without talking to the boards.
#[derive(Clone)]
pub struct GrblObserver {
    inner: Rc<RefCell<Controller>>,
}

impl std::fmt::Debug for GrblObserver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GrblObserver").finish()
    }
}

impl GrblObserver {
    /// The carriage position of the last status read (rig coordinates,
    /// mm); `None` before the first.
    pub fn last_position(&self) -> Option<RigPosition> {
        self.inner.borrow().last_position
    }
    /// The LED duty last commanded (0 after any stop).
    pub fn light_duty(&self) -> f64 {
        self.inner.borrow().light_duty
    }
}

/// The LED on a GRBL controller's spindle PWM (`M3 S<n>` / `M5`), sharing
/// the plotter's link. With `$32=0` the switch waits for motion to finish.
pub struct GrblLight {
    inner: Rc<RefCell<Controller>>,
    channel: LightChannel,
}

impl std::fmt::Debug for GrblLight {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GrblLight")
            .field("channel", &self.channel)
            .finish()
    }
}

impl Light for GrblLight {
    fn set_duty(&mut self, duty: f64) -> Result<(), HwError> {
        self.inner
            .borrow_mut()
            .set_light(self.channel.controller, self.channel.s_max, duty)
    }
    fn off(&mut self) -> Result<(), HwError> {
        self.set_duty(0.0)
    }
}
