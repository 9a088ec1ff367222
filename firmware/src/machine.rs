//! The firmware proper: GRBL 1.1h protocol, real-time commands, states,
//! alarms, homing and step generation, over embedded-hal pins.
//!
//! The board drives it with three calls: [`Firmware::receive_byte`] for each
//! received UART byte (this is the "serial interrupt": real-time bytes act at
//! once, the rest goes into the 128-byte RX buffer and is dropped when it is
//! full, as on stock GRBL), [`Firmware::tick`] with the current time in
//! microseconds (runs the protocol, the planner and the step generator; all
//! steps due up to that time are issued), and [`Firmware::pop_tx`] /
//! [`Firmware::drain_tx`] to send the replies.

use core::fmt::Write;
use embedded_hal::digital::{InputPin, OutputPin};
use embedded_hal::pwm::SetDutyCycle;

use crate::buf::{write_fixed, ByteQueue};
use crate::gcode::{self, status, GcLine, MotionMode, NonModal, SpindleCmd};
use crate::motion::{Block, Planner, Trapezoid, PLANNER_BLOCKS};
use crate::profile::{RigProfile, AXIS_LETTERS, N_AXIS};
use nbuv_grbl_codes::alarm;

/// The startup banner (after power-up and every reset), without line ends.
pub const BANNER: &str = "Grbl 1.1h ['$' for help]";
/// Pushed after the banner when the controller is in Alarm.
pub const MSG_ALARM_LOCK: &str = "[MSG:'$H'|'$X' to unlock]";
/// Reply to `$X` in Alarm.
pub const MSG_UNLOCKED: &str = "[MSG:Caution: Unlocked]";
/// Pushed after ALARM:1 / ALARM:2: nothing runs until a soft reset.
pub const MSG_RESET_TO_CONTINUE: &str = "[MSG:Reset to continue]";
/// `$` help text.
pub const HELP: &str = "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]";

/// RX buffer size, bytes (stock GRBL's 128).
pub const RX_BUFFER_SIZE: usize = 128;
/// TX buffer size, bytes.
pub const TX_BUFFER_SIZE: usize = 1024;
/// Lines are only taken from RX when this much TX space is free (the
/// longest reply, `$$`, is about 600 bytes): GRBL blocks on a full TX
/// buffer, this core waits instead.
const TX_RESERVE: usize = 768;
/// Longest accepted line is `LINE_BUFFER_SIZE - 1` characters (stock GRBL
/// 1.1h: the 80th character sets the overflow flag, `error:11`).
pub const LINE_BUFFER_SIZE: usize = 80;

/// Real-time command bytes.
pub mod rt {
    /// Status report request.
    pub const STATUS: u8 = b'?';
    /// Feed hold.
    pub const FEED_HOLD: u8 = b'!';
    /// Cycle start / resume.
    pub const CYCLE_START: u8 = b'~';
    /// Soft reset (ctrl-x).
    pub const RESET: u8 = 0x18;
    /// Safety door (accepted and ignored: no door on this rig).
    pub const SAFETY_DOOR: u8 = 0x84;
    /// Jog cancel.
    pub const JOG_CANCEL: u8 = 0x85;
}

/// Marker byte put into RX by [`Firmware::inject_reply_error`].
const FORCED_ERROR_MARKER: u8 = 0x01;

/// Machine state as GRBL reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Nothing moving (also during a G4 dwell).
    Idle,
    /// Executing G-code motion.
    Run,
    /// Feed hold complete (`Hold:0`): stopped, `~` resumes.
    Hold0,
    /// Feed hold decelerating (`Hold:1`).
    Hold1,
    /// Executing a `$J=` jog.
    Jog,
    /// Alarm: G-code locked out until `$H` / `$X` (or a reset for ALARM:1/2).
    Alarm,
    /// Homing cycle running.
    Home,
    /// Check mode (`$C`): G-code is parsed and answered, nothing moves.
    Check,
}

impl State {
    /// The state text of a status report.
    pub fn as_str(self) -> &'static str {
        match self {
            State::Idle => "Idle",
            State::Run => "Run",
            State::Hold0 => "Hold:0",
            State::Hold1 => "Hold:1",
            State::Jog => "Jog",
            State::Alarm => "Alarm",
            State::Home => "Home",
            State::Check => "Check",
        }
    }
}

/// The pins a board binds. Step and direction outputs and one limit input
/// per axis (shared by both ends, as on GRBL boards), and the LED PWM
/// channel.
///
/// Levels: a step pulse is high (`$2` bit inverts); the direction pin is
/// high for motion towards negative (`$3` bit inverts); a limit input reads
/// low when its switch is pressed (normally-open switch to ground with a
/// pull-up, stock GRBL; `$5=1` inverts).
pub struct Pins<S, D, L, P> {
    /// Step outputs, index order X Y Z A B.
    pub step: [S; N_AXIS],
    /// Direction outputs.
    pub dir: [D; N_AXIS],
    /// Limit switch inputs.
    pub limit: [L; N_AXIS],
    /// LED PWM (the spindle output).
    pub led: P,
}

#[derive(Debug, Clone, Copy)]
struct Exec {
    block: Block,
    profile: Trapezoid,
    seg_t0_us: u64,
    seg_s0_mm: f32,
    events_done: u32,
    counters: [u32; N_AXIS],
    holding: bool,
}

impl Exec {
    fn elapsed_s(&self, now_us: u64) -> f32 {
        now_us.saturating_sub(self.seg_t0_us) as f32 * 1e-6
    }
    fn segment_done(&self, now_us: u64) -> bool {
        self.elapsed_s(now_us) >= self.profile.duration_s()
    }
    fn distance_mm(&self, now_us: u64) -> f32 {
        self.seg_s0_mm + self.profile.distance_at(self.elapsed_s(now_us))
    }
    fn end_us(&self) -> u64 {
        self.seg_t0_us
            .saturating_add(libm::ceilf(self.profile.duration_s() * 1e6) as u64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HomingPhase {
    Seek,
    PullOff,
    Locate,
    FinalPullOff,
}

#[derive(Debug, Clone, Copy)]
struct Homing {
    phase: HomingPhase,
    t0_us: u64,
    axes_mask: u8,
    active_mask: u8,
    done: [u32; N_AXIS],
    max: [u32; N_AXIS],
    rate_steps_per_s: [f32; N_AXIS],
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct MotionCmd {
    target_mm: [f32; N_AXIS],
    feed_mm_per_min: Option<f32>,
    jog: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Sync,
    Dwell { until_us: u64 },
    Queue,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pending {
    Gcode {
        spindle: Option<(bool, f32)>,
        dwell_s: Option<f32>,
        motion: Option<MotionCmd>,
        stage: Stage,
    },
    Homing,
}

#[derive(Debug, Clone, Copy)]
struct Parser {
    position_mm: [f32; N_AXIS],
    motion: MotionMode,
    incremental: bool,
    inches: bool,
    feed_mm_per_min: f32,
    spindle_on: bool,
    s: f32,
    /// G92 offset, mm (volatile: cleared by every reset, as GRBL 1.1h's `gc_init`).
    g92_mm: [f32; N_AXIS],
}

impl Parser {
    fn new(position_mm: [f32; N_AXIS]) -> Self {
        Self {
            g92_mm: [0.0; N_AXIS],
            position_mm,
            motion: MotionMode::Rapid,
            incremental: false,
            inches: false,
            feed_mm_per_min: 0.0,
            spindle_on: false,
            s: 0.0,
        }
    }
}

/// The firmware: one instance per controller.
pub struct Firmware<S, D, L, P> {
    pins: Pins<S, D, L, P>,
    settings: RigProfile,
    n_axes: usize,
    state: State,
    critical_lock: bool,
    homed: bool,
    sys_steps: [i32; N_AXIS],
    pl_steps: [i32; N_AXIS],
    parser: Parser,
    /// G54 work offset, mm (GRBL keeps it in EEPROM: survives resets).
    g54_mm: [f32; N_AXIS],
    planner: Planner,
    exec: Option<Exec>,
    chain_us: Option<u64>,
    homing: Option<Homing>,
    pending: Option<Pending>,
    soft_limit_pending: bool,
    jog_cancel_pending: bool,
    owed_ok: bool,
    rx: ByteQueue<RX_BUFFER_SIZE>,
    tx: ByteQueue<TX_BUFFER_SIZE>,
    line: [u8; LINE_BUFFER_SIZE],
    line_len: usize,
    line_overflow: bool,
    paren_comment: bool,
    semicolon_comment: bool,
    forced_error: Option<u8>,
    forced_codes: ByteQueue<8>,
    req_status: bool,
    req_hold: bool,
    req_resume: bool,
    req_reset: bool,
    req_jog_cancel: bool,
    wco_counter: u8,
    ovr_counter: u8,
    spindle_report: f32,
    led_duty: f32,
    limit_prev_mask: u8,
    homing_dir: u8,
    now_us: u64,
    rx_dropped: u32,
    pin_errors: u32,
}

impl<S, D, L, P> Firmware<S, D, L, P>
where
    S: OutputPin,
    D: OutputPin,
    L: InputPin,
    P: SetDutyCycle,
{
    /// Power up with `settings` (read from the board's EEPROM or the rig's
    /// defaults). Queues the banner; starts in Alarm when homing is enabled.
    pub fn new(pins: Pins<S, D, L, P>, settings: RigProfile) -> Self {
        Self::with_axes(pins, settings, N_AXIS)
    }

    /// Like [`Firmware::new`] for a board with only the first `n_axes` axes
    /// (3 = a stock 3-axis GRBL board: X Y Z; clamped to 3..=5). The other
    /// axes' pins are never driven and their words (`A`, `B`) give
    /// `error:20`; `MPos`, `$$` and homing cover the first `n_axes` only.
    pub fn with_axes(pins: Pins<S, D, L, P>, settings: RigProfile, n_axes: usize) -> Self {
        let mut fw = Self {
            n_axes: n_axes.clamp(3, N_AXIS),
            pins,
            settings,
            state: State::Idle,
            critical_lock: false,
            homed: false,
            sys_steps: [0; N_AXIS],
            pl_steps: [0; N_AXIS],
            parser: Parser::new([0.0; N_AXIS]),
            g54_mm: [0.0; N_AXIS],
            planner: Planner::default(),
            exec: None,
            chain_us: None,
            homing: None,
            pending: None,
            soft_limit_pending: false,
            jog_cancel_pending: false,
            owed_ok: false,
            rx: ByteQueue::new(),
            tx: ByteQueue::new(),
            line: [0; LINE_BUFFER_SIZE],
            line_len: 0,
            line_overflow: false,
            paren_comment: false,
            semicolon_comment: false,
            forced_error: None,
            forced_codes: ByteQueue::new(),
            req_status: false,
            req_hold: false,
            req_resume: false,
            req_reset: false,
            req_jog_cancel: false,
            wco_counter: 0,
            ovr_counter: 0,
            spindle_report: 0.0,
            led_duty: 0.0,
            limit_prev_mask: 0,
            homing_dir: 0,
            now_us: 0,
            rx_dropped: 0,
            pin_errors: 0,
        };
        fw.power_on_reset();
        fw
    }

    // ----------------------------------------------------------------- I/O

    /// One received byte (call from the UART interrupt or its queue).
    pub fn receive_byte(&mut self, b: u8) {
        match b {
            rt::STATUS => self.req_status = true,
            rt::FEED_HOLD => self.req_hold = true,
            rt::CYCLE_START => self.req_resume = true,
            rt::RESET => self.req_reset = true,
            rt::JOG_CANCEL => self.req_jog_cancel = true,
            0x80..=0xFF => {} // other extended-ASCII real-time bytes: ignored, never buffered
            _ => {
                if !self.rx.push(b) {
                    self.rx_dropped += 1;
                }
            }
        }
    }

    /// Several received bytes.
    pub fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.receive_byte(b);
        }
    }

    /// Take one byte to transmit.
    pub fn pop_tx(&mut self) -> Option<u8> {
        self.tx.pop()
    }

    /// Move up to `out.len()` bytes to transmit into `out`; returns the count.
    pub fn drain_tx(&mut self, out: &mut [u8]) -> usize {
        let mut n = 0;
        while n < out.len() {
            match self.tx.pop() {
                Some(b) => {
                    out[n] = b;
                    n += 1;
                }
                None => break,
            }
        }
        n
    }

    // ------------------------------------------------------------ queries

    /// Axes this board has (3..=5).
    pub fn axis_count(&self) -> usize {
        self.n_axes
    }
    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }
    /// Whether a homing cycle has set the machine position and it was not lost since.
    pub fn homed(&self) -> bool {
        self.homed
    }
    /// Machine position, mm (what `MPos:` reports).
    pub fn mpos_mm(&self) -> [f32; N_AXIS] {
        let mut p = [0.0; N_AXIS];
        for (i, v) in p.iter_mut().enumerate() {
            *v = self.sys_steps[i] as f32 / self.settings.axes[i].steps_per_mm;
        }
        p
    }
    /// Work coordinate offset (G54 + G92), mm: WPos = MPos - WCO.
    pub fn wco_mm(&self) -> [f32; N_AXIS] {
        let mut w = [0.0; N_AXIS];
        for i in 0..N_AXIS {
            w[i] = self.g54_mm[i] + self.parser.g92_mm[i];
        }
        w
    }
    /// Machine position, steps.
    pub fn position_steps(&self) -> [i32; N_AXIS] {
        self.sys_steps
    }
    /// LED duty last applied, 0..1.
    pub fn led_duty(&self) -> f32 {
        self.led_duty
    }
    /// The active settings.
    pub fn settings(&self) -> &RigProfile {
        &self.settings
    }
    /// Blocks in the planner (including the executing one).
    pub fn planner_len(&self) -> usize {
        self.planner.len()
    }
    /// Bytes dropped because the RX buffer was full.
    pub fn rx_dropped(&self) -> u32 {
        self.rx_dropped
    }
    /// Pin operations that returned an error (limit reads count as pressed).
    pub fn pin_errors(&self) -> u32 {
        self.pin_errors
    }
    /// Whether nothing is moving, queued or waiting (planner empty, no
    /// pending line, no homing).
    pub fn is_quiet(&self) -> bool {
        self.exec.is_none() && self.planner.is_empty() && self.pending.is_none()
    }
    /// The pins (the emulator reads its simulated pins through this).
    pub fn pins(&self) -> &Pins<S, D, L, P> {
        &self.pins
    }

    // ----------------------------------------------------- external events

    /// Power-on reset (brown-out, watchdog, USB re-enumeration): position
    /// lost and zeroed, settings kept, banner; Alarm when homing is enabled.
    pub fn power_on_reset(&mut self) {
        self.owed_ok = false;
        self.sys_steps = [0; N_AXIS];
        self.homed = false;
        self.state = if self.settings.homing {
            State::Alarm
        } else {
            State::Idle
        };
        self.reinit();
    }

    /// Raise `ALARM:code` from outside the protocol (an E-stop input; the
    /// emulator's fault injection). Motion stops at once. Codes 1 and 2
    /// lock the controller until a soft reset (`[MSG:Reset to continue]`);
    /// the others reset it (banner, then the unlock message). Codes 1, 3 and
    /// 6-11 lose the position.
    pub fn raise_alarm(&mut self, code: u8) {
        if self.pending.is_some() {
            self.owed_ok = true;
        }
        self.stop_now();
        if matches!(code, 1 | 3 | 6..=11) {
            self.homed = false;
        }
        self.out_fmt(format_args!("ALARM:{}", code));
        self.state = State::Alarm;
        if code == 1 || code == 2 {
            self.critical_lock = true;
            self.out_line(MSG_RESET_TO_CONTINUE);
        } else {
            self.pay_owed_ok();
            self.reinit();
        }
    }

    /// Mark the firmware homed at its post-homing position (as if `$H` had
    /// just completed), for an emulator that starts homed.
    pub fn assume_homed(&mut self) {
        for i in 0..self.n_axes {
            if self.settings.axes[i].max_travel_mm > 0.0 {
                self.sys_steps[i] = self.home_position_steps(i);
            }
        }
        self.homed = true;
        if self.state == State::Alarm && !self.critical_lock {
            self.state = State::Idle;
        }
        self.sync_positions();
    }

    /// Fault injection (feature `fault-injection`, the emulator's; a board's
    /// build leaves it out): the line whose terminator arrives next is
    /// answered `error:code` instead of being executed.
    #[cfg(feature = "fault-injection")]
    pub fn inject_reply_error(&mut self, code: u8) {
        if self.rx.free() > 0 && self.forced_codes.push(code) {
            self.rx.push(FORCED_ERROR_MARKER);
        }
    }

    // ---------------------------------------------------------------- tick

    /// Run the controller up to time `now_us` (monotonic microseconds):
    /// real-time commands, step generation, line processing, reports.
    pub fn tick(&mut self, now_us: u64) {
        self.now_us = self.now_us.max(now_us);
        let now = self.now_us;
        if self.req_reset {
            self.req_reset = false;
            self.soft_reset();
        }
        self.run_motion(now);
        self.realtime(now);
        self.process_lines(now);
        self.run_motion(now);
        self.check_limits_idle();
        if self.critical_lock {
            // Stock GRBL 1.1h spins in its critical-event loop: `?` goes unanswered.
            self.req_status = false;
        }
        // GRBL 1.1h's homing cycle does not service `?`: the request stays
        // pending and is answered after the cycle's `ok` (or its alarm).
        if self.req_status && self.state != State::Home && self.tx.free() >= 200 {
            self.req_status = false;
            self.status_report(now);
        }
    }

    /// Only the motion part of [`Firmware::tick`]: issue the steps due up
    /// to `now_us` and watch the limit switches. A board may call this from
    /// a fast timer interrupt and `tick` from its main loop (both need the
    /// same `&mut`, so share the firmware through a critical-section mutex).
    pub fn step_until(&mut self, now_us: u64) {
        self.now_us = self.now_us.max(now_us);
        let now = self.now_us;
        self.run_motion(now);
        self.check_limits_idle();
    }

    // ------------------------------------------------------------- output

    fn out_line(&mut self, s: &str) {
        let _ = self.tx.write_str(s);
        let _ = self.tx.write_str("\r\n");
    }

    fn out_fmt(&mut self, args: core::fmt::Arguments<'_>) {
        let _ = self.tx.write_fmt(args);
        let _ = self.tx.write_str("\r\n");
    }

    fn reply(&mut self, code: u8) {
        if code == 0 {
            self.out_line("ok");
        } else {
            self.out_fmt(format_args!("error:{}", code));
        }
    }

    fn write_axes(&mut self, v: &[f32; N_AXIS]) {
        for (i, x) in v.iter().take(self.n_axes).enumerate() {
            if i > 0 {
                let _ = self.tx.write_str(",");
            }
            let _ = write_fixed(&mut self.tx, *x, 3);
        }
    }

    fn status_report(&mut self, now: u64) {
        let st = self.state.as_str();
        let _ = write!(self.tx, "<{}|", st);
        let mut pos = self.mpos_mm();
        let wco = self.wco_mm();
        if self.settings.status_report_mask & 1 == 0 {
            for i in 0..N_AXIS {
                pos[i] -= wco[i];
            }
        }
        let _ = self
            .tx
            .write_str(if self.settings.status_report_mask & 1 != 0 {
                "MPos:"
            } else {
                "WPos:"
            });
        self.write_axes(&pos);
        if self.settings.status_report_mask & 2 != 0 {
            let _ = write!(
                self.tx,
                "|Bf:{},{}",
                self.planner.available(),
                self.rx.free()
            );
        }
        let speed = self
            .exec
            .map(|e| e.profile.speed_at(e.elapsed_s(now)))
            .unwrap_or(0.0);
        let _ = self.tx.write_str("|FS:");
        let _ = write_fixed(&mut self.tx, speed * 60.0, 0);
        let _ = self.tx.write_str(",");
        let sp = self.spindle_report;
        let _ = write_fixed(&mut self.tx, sp, 0);
        let pressed = self.limit_mask();
        if pressed != 0 {
            let _ = self.tx.write_str("|Pn:");
            for (i, l) in AXIS_LETTERS.iter().enumerate() {
                if pressed & (1 << i) != 0 {
                    let _ = self.tx.push(*l);
                }
            }
        }
        let busy = matches!(
            self.state,
            State::Home | State::Run | State::Hold0 | State::Hold1 | State::Jog
        );
        if self.wco_counter > 0 {
            self.wco_counter -= 1;
        } else {
            self.wco_counter = if busy { 29 } else { 9 };
            if self.ovr_counter == 0 {
                self.ovr_counter = 1;
            }
            let _ = self.tx.write_str("|WCO:");
            self.write_axes(&wco);
        }
        if self.ovr_counter > 0 {
            self.ovr_counter -= 1;
        } else {
            self.ovr_counter = if busy { 19 } else { 9 };
            let _ = self.tx.write_str("|Ov:100,100,100");
            if self.parser.spindle_on {
                let _ = self.tx.write_str("|A:S");
            }
        }
        let _ = self.tx.write_str(">\r\n");
    }

    // ------------------------------------------------------------- resets

    /// Soft reset (0x18): stop, flush, banner. In motion the position is
    /// lost (`ALARM:3`; `ALARM:6` during homing).
    fn soft_reset(&mut self) {
        if self.pending.is_some() {
            self.owed_ok = true;
        }
        let moving = self.homing.is_some()
            || matches!(self.state, State::Run | State::Jog | State::Hold1) && self.exec.is_some();
        if moving {
            let code = if self.homing.is_some() {
                alarm::HOMING_FAIL_RESET
            } else {
                alarm::ABORT_CYCLE
            };
            self.stop_now();
            self.homed = false;
            self.state = State::Alarm;
            self.out_fmt(format_args!("ALARM:{}", code));
        }
        if self.state != State::Alarm {
            self.state = State::Idle;
        }
        self.pay_owed_ok();
        self.reinit();
    }

    /// Stock GRBL answers a line that was executing (waiting for planner
    /// room, a sync, a dwell or homing) with `ok` once a reset aborts it,
    /// just before the banner.
    fn pay_owed_ok(&mut self) {
        if self.owed_ok {
            self.owed_ok = false;
            self.out_line("ok");
        }
    }

    /// Common re-initialisation after any reset: flush everything, LED off,
    /// parser defaults, banner and the alarm-lock message.
    fn reinit(&mut self) {
        self.stop_now();
        self.critical_lock = false;
        self.rx.clear();
        self.line_len = 0;
        self.line_overflow = false;
        self.paren_comment = false;
        self.semicolon_comment = false;
        self.forced_error = None;
        self.forced_codes.clear();
        self.req_hold = false;
        self.req_resume = false;
        self.req_jog_cancel = false;
        self.req_status = false; // GRBL clears sys_rt_exec_state on reset
        self.wco_counter = 0;
        self.ovr_counter = 0;
        self.set_led(false, 0.0);
        self.sync_positions();
        let pos = self.parser.position_mm;
        self.parser = Parser::new(pos);
        if matches!(
            self.state,
            State::Hold0 | State::Hold1 | State::Run | State::Jog | State::Home | State::Check
        ) {
            self.state = State::Idle;
        }
        let _ = self.tx.write_str("\r\n");
        self.out_line(BANNER);
        if self.state == State::Alarm {
            self.out_line(MSG_ALARM_LOCK);
        }
        self.limit_prev_mask = self.limit_mask();
    }

    /// Stop all motion at once and forget everything queued.
    fn stop_now(&mut self) {
        self.exec = None;
        self.planner.clear();
        self.pending = None;
        self.homing = None;
        self.chain_us = None;
        self.soft_limit_pending = false;
        self.jog_cancel_pending = false;
        self.sync_positions();
    }

    fn sync_positions(&mut self) {
        self.pl_steps = self.sys_steps;
        self.parser.position_mm = self.mpos_mm();
    }

    // ------------------------------------------------------ pins and LED

    fn limit_mask(&mut self) -> u8 {
        let mut m = 0;
        for i in 0..self.n_axes {
            if self.limit_pressed(i) {
                m |= 1 << i;
            }
        }
        m
    }

    fn limit_pressed(&mut self, axis: usize) -> bool {
        match self.pins.limit[axis].is_low() {
            Ok(low) => low != self.settings.limit_invert,
            Err(_) => {
                self.pin_errors += 1;
                true
            }
        }
    }

    fn set_dirs(&mut self, negative_mask: u8) {
        for i in 0..N_AXIS {
            let level = (negative_mask >> i) & 1 != 0;
            let level = level != ((self.settings.dir_invert_mask >> i) & 1 != 0);
            let r = if level {
                self.pins.dir[i].set_high()
            } else {
                self.pins.dir[i].set_low()
            };
            if r.is_err() {
                self.pin_errors += 1;
            }
        }
    }

    /// One step pulse on every axis in `mask`, moving in `negative_mask`'s
    /// directions; updates the machine position.
    fn pulse(&mut self, mask: u8, negative_mask: u8) {
        for phase in [true, false] {
            for i in 0..N_AXIS {
                if mask & (1 << i) == 0 {
                    continue;
                }
                let active = phase != ((self.settings.step_invert_mask >> i) & 1 != 0);
                let r = if active {
                    self.pins.step[i].set_high()
                } else {
                    self.pins.step[i].set_low()
                };
                if r.is_err() {
                    self.pin_errors += 1;
                }
            }
        }
        for i in 0..N_AXIS {
            if mask & (1 << i) != 0 {
                if negative_mask & (1 << i) != 0 {
                    self.sys_steps[i] -= 1;
                } else {
                    self.sys_steps[i] += 1;
                }
            }
        }
    }

    fn set_led(&mut self, on: bool, s: f32) {
        // GRBL's spindle_set_state: the next report carries Ov and A: at once.
        self.ovr_counter = 0;
        let st = &self.settings;
        let (duty, report) = if !on || s <= 0.0 {
            (0.0, 0.0)
        } else if st.spindle_min >= st.spindle_max || s >= st.spindle_max {
            (1.0, st.spindle_max)
        } else if s <= st.spindle_min {
            (0.0, st.spindle_min)
        } else {
            ((s - st.spindle_min) / (st.spindle_max - st.spindle_min), s)
        };
        let max = self.pins.led.max_duty_cycle();
        let mut raw = libm::roundf(duty * max as f32) as u16;
        if on && s > 0.0 && raw == 0 {
            raw = 1; // GRBL's minimum PWM for S at or below $31
        }
        if self.pins.led.set_duty_cycle(raw).is_err() {
            self.pin_errors += 1;
        }
        self.led_duty = if max == 0 {
            0.0
        } else {
            raw as f32 / max as f32
        };
        self.spindle_report = report;
    }

    /// Hard limits: a switch that becomes pressed outside homing and
    /// Alarm raises ALARM:1 (edge-triggered, like GRBL's pin-change interrupt).
    /// Returns whether an alarm was raised.
    fn check_hard_limits(&mut self) -> bool {
        let m = self.limit_mask();
        let newly = m & !self.limit_prev_mask;
        self.limit_prev_mask = m;
        if newly != 0
            && self.settings.hard_limits
            && self.homing.is_none()
            && self.state != State::Alarm
        {
            self.raise_alarm(alarm::HARD_LIMIT);
            return true;
        }
        false
    }

    fn check_limits_idle(&mut self) {
        if self.homing.is_none() {
            self.check_hard_limits();
        }
    }

    // ----------------------------------------------------- motion control

    fn run_motion(&mut self, now: u64) {
        if self.homing.is_some() {
            self.run_homing(now);
            return;
        }
        loop {
            if self.exec.is_none() {
                let chain = self.chain_us.take();
                if matches!(self.state, State::Hold0 | State::Hold1 | State::Alarm) {
                    return;
                }
                let Some(b) = self.planner.front().copied() else {
                    if matches!(self.state, State::Run | State::Jog) {
                        self.state = State::Idle;
                    }
                    return;
                };
                let t0 = chain.unwrap_or(now).min(now);
                let mut counters = [0u32; N_AXIS];
                for c in counters.iter_mut() {
                    *c = b.step_event_count / 2;
                }
                self.set_dirs(b.dir_negative_mask);
                self.exec = Some(Exec {
                    block: b,
                    profile: Trapezoid::new(
                        b.millimeters,
                        0.0,
                        b.nominal_mm_per_s,
                        b.accel_mm_per_s2,
                    ),
                    seg_t0_us: t0,
                    seg_s0_mm: 0.0,
                    events_done: 0,
                    counters,
                    holding: false,
                });
                self.state = if b.jog { State::Jog } else { State::Run };
            }
            let Some(mut e) = self.exec else { return };
            let done = e.segment_done(now);
            let ec = e.block.step_event_count;
            let target = if done && !e.holding {
                ec
            } else {
                let frac = e.distance_mm(now) / e.block.millimeters;
                (libm::floorf(frac * ec as f32) as u32).min(ec)
            };
            while e.events_done < target {
                let mut mask = 0u8;
                for i in 0..N_AXIS {
                    e.counters[i] += e.block.steps[i];
                    if e.counters[i] >= ec {
                        e.counters[i] -= ec;
                        mask |= 1 << i;
                    }
                }
                e.events_done += 1;
                self.pulse(mask, e.block.dir_negative_mask);
                self.exec = Some(e);
                if self.check_hard_limits() {
                    return;
                }
            }
            self.exec = Some(e);
            if !done {
                return;
            }
            if e.holding {
                self.hold_complete();
                return;
            }
            self.planner.pop();
            self.exec = None;
            self.chain_us = Some(e.end_us());
        }
    }

    fn hold_complete(&mut self) {
        if self.jog_cancel_pending {
            self.jog_cancel_pending = false;
            self.exec = None;
            self.planner.clear();
            self.sync_positions();
            self.state = State::Idle;
        } else if self.soft_limit_pending {
            self.soft_limit_pending = false;
            self.raise_alarm(alarm::SOFT_LIMIT);
        } else {
            self.state = State::Hold0;
        }
    }

    /// Start decelerating the executing block to rest.
    fn begin_hold(&mut self, now: u64) {
        if let Some(mut e) = self.exec {
            if !e.holding {
                let t = e.elapsed_s(now);
                let v = e.profile.speed_at(t);
                let s = e.distance_mm(now);
                let mut stop = Trapezoid::stop_from(v, e.block.accel_mm_per_s2);
                if s + stop.length_mm > e.block.millimeters {
                    stop = Trapezoid::new(e.block.millimeters - s, v, v, e.block.accel_mm_per_s2);
                }
                e.profile = stop;
                e.seg_s0_mm = s;
                e.seg_t0_us = now;
                e.holding = true;
                self.exec = Some(e);
            }
            self.state = State::Hold1;
        } else {
            self.hold_complete();
        }
    }

    fn realtime(&mut self, now: u64) {
        if self.req_jog_cancel {
            self.req_jog_cancel = false;
            if self.state == State::Jog {
                self.jog_cancel_pending = true;
                self.begin_hold(now);
            }
        }
        if self.req_hold {
            self.req_hold = false;
            match self.state {
                State::Run => self.begin_hold(now),
                State::Jog => {
                    self.jog_cancel_pending = true;
                    self.begin_hold(now);
                }
                State::Idle => self.state = State::Hold0,
                _ => {}
            }
        }
        if self.req_resume {
            self.req_resume = false;
            if self.state == State::Hold0 {
                if let Some(mut e) = self.exec {
                    let s = e.seg_s0_mm + e.profile.length_mm;
                    e.profile = Trapezoid::new(
                        e.block.millimeters - s,
                        0.0,
                        e.block.nominal_mm_per_s,
                        e.block.accel_mm_per_s2,
                    );
                    e.seg_s0_mm = s;
                    e.seg_t0_us = now;
                    e.holding = false;
                    self.exec = Some(e);
                    self.state = if e.block.jog { State::Jog } else { State::Run };
                } else {
                    self.state = if self.planner.is_empty() {
                        State::Idle
                    } else {
                        State::Run
                    };
                }
            }
        }
    }

    // ------------------------------------------------------------- homing

    fn home_position_steps(&self, i: usize) -> i32 {
        let a = &self.settings.axes[i];
        let p = self.settings.homing_pulloff_mm;
        let mm = if self.settings.homing_dir_mask & (1 << i) != 0 {
            -a.max_travel_mm + p
        } else {
            -p
        };
        libm::roundf(mm * a.steps_per_mm) as i32
    }

    fn start_homing_phase(&mut self, phase: HomingPhase, now: u64) {
        let st = self.settings;
        let towards = matches!(phase, HomingPhase::Seek | HomingPhase::Locate);
        let mut h = Homing {
            phase,
            t0_us: now,
            axes_mask: 0,
            active_mask: 0,
            done: [0; N_AXIS],
            max: [0; N_AXIS],
            rate_steps_per_s: [0.0; N_AXIS],
        };
        for i in 0..self.n_axes {
            let a = &st.axes[i];
            if a.max_travel_mm <= 0.0 {
                continue;
            }
            h.axes_mask |= 1 << i;
            h.active_mask |= 1 << i;
            let (rate, dist) = match phase {
                HomingPhase::Seek => (st.homing_seek_mm_per_min, 1.5 * a.max_travel_mm),
                HomingPhase::Locate => (st.homing_feed_mm_per_min, 5.0 * st.homing_pulloff_mm),
                _ => (st.homing_seek_mm_per_min, st.homing_pulloff_mm),
            };
            h.rate_steps_per_s[i] = rate / 60.0 * a.steps_per_mm;
            h.max[i] = libm::roundf(dist * a.steps_per_mm) as u32;
        }
        let home_neg = st.homing_dir_mask;
        self.homing_dir = if towards { home_neg } else { !home_neg };
        self.set_dirs(self.homing_dir);
        self.homing = Some(h);
    }

    /// One tick of homing: the steps due by `now` in the current phase,
    /// then, once the phase is complete, the next phase or the end.
    fn run_homing(&mut self, now: u64) {
        let Some(mut h) = self.homing else { return };
        let towards = matches!(h.phase, HomingPhase::Seek | HomingPhase::Locate);
        self.homing_steps(&mut h, now, towards);
        self.homing = Some(h);
        if !self.homing_phase_complete(&h, towards) {
            return;
        }
        let next = match h.phase {
            HomingPhase::Seek => Some(HomingPhase::PullOff),
            HomingPhase::PullOff => Some(HomingPhase::Locate),
            HomingPhase::Locate => Some(HomingPhase::FinalPullOff),
            HomingPhase::FinalPullOff => None,
        };
        // The phase ended at the time of its last step, not at `now`.
        let mut t_end = h.t0_us;
        for i in 0..N_AXIS {
            if h.rate_steps_per_s[i] > 0.0 {
                let ti = (h.done[i] as f32 / h.rate_steps_per_s[i] * 1e6) as u64;
                t_end = t_end.max(h.t0_us.saturating_add(ti));
            }
        }
        // Then the switch debounce delay ($26) before the next phase.
        let t_end = t_end.min(now) + self.settings.homing_debounce_ms as u64 * 1000;
        match next {
            Some(p) => {
                self.start_homing_phase(p, t_end);
                self.run_homing(now);
            }
            None => self.homing_done(&h),
        }
    }

    /// Step each active axis of the phase up to the steps due by `now`; an
    /// axis moving towards its switch stops when the switch closes.
    fn homing_steps(&mut self, h: &mut Homing, now: u64, towards: bool) {
        let dir = self.homing_dir;
        let t = now.saturating_sub(h.t0_us) as f32 * 1e-6;
        let mut due = [0u32; N_AXIS];
        for i in 0..N_AXIS {
            due[i] = (libm::floorf(t * h.rate_steps_per_s[i]) as u32).min(h.max[i]);
        }
        loop {
            let mut progressed = false;
            for i in 0..N_AXIS {
                if h.active_mask & (1 << i) == 0 || h.done[i] >= due[i] {
                    continue;
                }
                if towards && self.limit_pressed(i) {
                    h.active_mask &= !(1 << i);
                    continue;
                }
                self.pulse(1 << i, dir);
                h.done[i] += 1;
                progressed = true;
                if towards && self.limit_pressed(i) {
                    h.active_mask &= !(1 << i);
                }
            }
            if !progressed {
                break;
            }
        }
    }

    /// Whether the phase is over: towards the switches, every axis found
    /// its switch (`ALARM:9` if one ran its whole search distance); away
    /// from them, every axis made its pull-off (`ALARM:8` if a switch is
    /// still closed). An alarm ends homing and counts as not complete.
    fn homing_phase_complete(&mut self, h: &Homing, towards: bool) -> bool {
        if towards {
            for i in 0..N_AXIS {
                if h.active_mask & (1 << i) != 0 && h.done[i] >= h.max[i] {
                    self.homing_failed(alarm::HOMING_FAIL_APPROACH);
                    return false;
                }
            }
            return h.active_mask == 0;
        }
        if (0..N_AXIS).any(|i| h.axes_mask & (1 << i) != 0 && h.done[i] < h.max[i]) {
            return false;
        }
        for i in 0..N_AXIS {
            if h.axes_mask & (1 << i) != 0 && self.limit_pressed(i) {
                self.homing_failed(alarm::HOMING_FAIL_PULLOFF);
                return false;
            }
        }
        true
    }

    /// Homing succeeded: the homed axes are at the home position, the
    /// machine is Idle and `$H` gets its `ok`.
    fn homing_done(&mut self, h: &Homing) {
        for i in 0..N_AXIS {
            if h.axes_mask & (1 << i) != 0 {
                self.sys_steps[i] = self.home_position_steps(i);
            }
        }
        self.homing = None;
        self.homed = true;
        self.state = State::Idle;
        self.pending = None;
        self.sync_positions();
        self.limit_prev_mask = self.limit_mask();
        self.reply(0);
    }

    fn homing_failed(&mut self, code: u8) {
        self.homing = None;
        self.raise_alarm(code);
    }

    // -------------------------------------------------------------- lines

    fn process_lines(&mut self, now: u64) {
        loop {
            if self.pending.is_some() {
                self.advance_pending(now);
                if self.pending.is_some() {
                    return;
                }
            }
            if self.tx.free() < TX_RESERVE {
                return;
            }
            let Some(c) = self.rx.pop() else { return };
            if self.critical_lock {
                continue; // nothing runs until a reset; GRBL flushes RX on reset
            }
            if c == FORCED_ERROR_MARKER {
                self.forced_error = self.forced_codes.pop();
                continue;
            }
            if c == b'\n' || c == b'\r' {
                let forced = self.forced_error.take();
                let overflow = self.line_overflow;
                let len = self.line_len;
                self.line_len = 0;
                self.line_overflow = false;
                self.paren_comment = false;
                self.semicolon_comment = false;
                if let Some(code) = forced {
                    self.reply(code);
                } else if overflow {
                    self.reply(status::OVERFLOW);
                } else {
                    let mut line = [0u8; LINE_BUFFER_SIZE];
                    line[..len].copy_from_slice(&self.line[..len]);
                    self.execute_line(&line[..len], now);
                }
                continue;
            }
            if self.paren_comment {
                if c == b')' {
                    self.paren_comment = false;
                }
            } else if self.semicolon_comment || c <= b' ' || c == b'/' || c == b'%' {
            } else if c == b'(' {
                self.paren_comment = true;
            } else if c == b';' {
                self.semicolon_comment = true;
            } else if self.line_len >= LINE_BUFFER_SIZE - 1 {
                self.line_overflow = true;
            } else {
                self.line[self.line_len] = c.to_ascii_uppercase();
                self.line_len += 1;
            }
        }
    }

    fn execute_line(&mut self, line: &[u8], now: u64) {
        if line.is_empty() {
            self.reply(0);
        } else if line[0] == b'$' {
            let code = self.system_command(line, now);
            if let Some(code) = code {
                self.reply(code);
            }
        } else if matches!(self.state, State::Alarm | State::Jog) {
            self.reply(status::SYSTEM_GC_LOCK);
        } else {
            match self.gcode_line(line) {
                Ok(p) if self.state == State::Check => self.check_line(p),
                Ok(p) => {
                    self.pending = Some(p);
                    self.advance_pending(now);
                }
                Err(code) => self.reply(code),
            }
        }
    }

    /// Check mode: the line was parsed and its modes committed; nothing
    /// runs, but soft limits still alarm (stock GRBL).
    fn check_line(&mut self, p: Pending) {
        if let Pending::Gcode {
            motion: Some(m), ..
        } = p
        {
            if self.settings.soft_limits && self.beyond_soft_limits(&m.target_mm) {
                self.owed_ok = true;
                self.raise_alarm(alarm::SOFT_LIMIT);
                return;
            }
        }
        self.reply(0);
    }

    fn to_mm(&self, v: f32, inches: bool) -> f32 {
        if inches {
            v * 25.4
        } else {
            v
        }
    }

    /// Validate a G-code line against the modal state; commit it and
    /// return its actions.
    fn gcode_line(&mut self, line: &[u8]) -> Result<Pending, u8> {
        let g: GcLine = gcode::parse_line(line, false)?;
        if g.axes[self.n_axes..].iter().any(Option::is_some) {
            return Err(status::UNSUPPORTED_COMMAND);
        }
        let mut p = self.parser;
        if let Some(inc) = g.incremental {
            p.incremental = inc;
        }
        if let Some(inch) = g.inches {
            p.inches = inch;
        }
        if let Some(f) = g.f {
            p.feed_mm_per_min = self.to_mm(f, p.inches);
        }
        if let Some(m) = g.motion {
            p.motion = m;
        }
        let motion_cmd = g.non_modal.is_none() && (g.motion.is_some() || g.has_axis_words());
        if motion_cmd && p.motion == MotionMode::Linear && p.feed_mm_per_min <= 0.0 {
            return Err(status::UNDEFINED_FEED_RATE);
        }
        let mut spindle = None;
        let new_on = match g.spindle {
            Some(SpindleCmd::On) => true,
            Some(SpindleCmd::Off) => false,
            None => p.spindle_on,
        };
        let new_s = g.s.unwrap_or(p.s);
        if new_on != p.spindle_on || (new_on && new_s != p.s) {
            spindle = Some((new_on, new_s));
        }
        p.spindle_on = new_on;
        p.s = new_s;
        let mut motion = None;
        if let Some(nm) = g.non_modal {
            self.offset_command(nm, &g, &mut p)?;
        } else if g.has_axis_words() {
            let target = self.target_mm(&g, &p.position_mm, p.inches, p.incremental, &p.g92_mm);
            motion = Some(MotionCmd {
                target_mm: target,
                feed_mm_per_min: match p.motion {
                    MotionMode::Rapid => None,
                    MotionMode::Linear => Some(p.feed_mm_per_min),
                },
                jog: false,
            });
            p.position_mm = target;
        }
        let dwell_s = if g.dwell { g.p } else { None };
        self.parser = p;
        let stage = if spindle.is_some() || dwell_s.is_some() {
            Stage::Sync
        } else {
            Stage::Queue
        };
        Ok(Pending::Gcode {
            spindle,
            dwell_s,
            motion,
            stage,
        })
    }

    /// The machine target of a line's axis words: incremental from
    /// `position`, absolute in work coordinates (G54 + G92) unless G53.
    fn target_mm(
        &self,
        g: &GcLine,
        position: &[f32; N_AXIS],
        inches: bool,
        incremental: bool,
        g92_mm: &[f32; N_AXIS],
    ) -> [f32; N_AXIS] {
        let mut target = *position;
        for i in 0..N_AXIS {
            if let Some(v) = g.axes[i] {
                let v = self.to_mm(v, inches);
                target[i] = if g.machine_coords {
                    v
                } else if incremental {
                    position[i] + v
                } else {
                    v + self.g54_mm[i] + g92_mm[i]
                };
            }
        }
        target
    }

    /// `G10 L2/L20 P0/P1` (G54 only) and `G92` / `G92.1`, as GRBL 1.1h
    /// computes them from the parser's position.
    fn offset_command(&mut self, nm: NonModal, g: &GcLine, p: &mut Parser) -> Result<(), u8> {
        if nm != NonModal::ResetOffset && !g.has_axis_words() {
            return Err(status::NO_AXIS_WORDS);
        }
        let given = |i: usize| g.axes[i].map(|v| self.to_mm(v, p.inches));
        match nm {
            NonModal::SetCoordData => {
                let (Some(l), Some(pw)) = (g.l, g.p) else {
                    return Err(status::VALUE_WORD_MISSING);
                };
                if libm::truncf(pw) != pw || pw > 6.0 {
                    return Err(status::UNSUPPORTED_COORD_SYS);
                }
                if pw > 1.0 {
                    return Err(status::UNSUPPORTED_COMMAND); // only G54 exists here
                }
                let l20 = match l as i32 {
                    2 => false,
                    20 => true,
                    _ => return Err(status::UNSUPPORTED_COMMAND),
                };
                let mut g54 = self.g54_mm;
                for (i, o) in g54.iter_mut().enumerate() {
                    if let Some(v) = given(i) {
                        *o = if l20 {
                            p.position_mm[i] - p.g92_mm[i] - v
                        } else {
                            v
                        };
                    }
                }
                self.g54_mm = g54;
            }
            NonModal::SetOffset => {
                for i in 0..N_AXIS {
                    if let Some(v) = given(i) {
                        p.g92_mm[i] = p.position_mm[i] - self.g54_mm[i] - v;
                    }
                }
            }
            NonModal::ResetOffset => p.g92_mm = [0.0; N_AXIS],
        }
        self.wco_counter = 0; // GRBL reports the new WCO at once
        Ok(())
    }

    fn beyond_soft_limits(&self, target: &[f32; N_AXIS]) -> bool {
        (0..self.n_axes).any(|i| {
            let t = self.settings.axes[i].max_travel_mm;
            target[i] > 0.0 || target[i] < -t
        })
    }

    fn target_steps(&self, target: &[f32; N_AXIS]) -> [i32; N_AXIS] {
        let mut s = [0i32; N_AXIS];
        for i in 0..N_AXIS {
            s[i] = libm::roundf(target[i] * self.settings.axes[i].steps_per_mm) as i32;
        }
        s
    }

    // long: one stage machine (sync, dwell, queue) of a G-code line, a few lines per stage
    fn advance_pending(&mut self, now: u64) {
        let Some(Pending::Gcode {
            spindle,
            dwell_s,
            motion,
            mut stage,
        }) = self.pending
        else {
            return; // homing runs in run_motion
        };
        loop {
            match stage {
                Stage::Sync => {
                    if self.exec.is_some()
                        || !self.planner.is_empty()
                        || matches!(self.state, State::Hold0 | State::Hold1)
                    {
                        break;
                    }
                    if let Some((on, s)) = spindle {
                        self.set_led(on, s);
                    }
                    stage = match dwell_s {
                        Some(d) => Stage::Dwell {
                            until_us: now.saturating_add(libm::roundf(d * 1e6) as u64),
                        },
                        None => Stage::Queue,
                    };
                }
                Stage::Dwell { until_us } => {
                    if now < until_us {
                        break;
                    }
                    stage = Stage::Queue;
                }
                Stage::Queue => {
                    if let Some(m) = motion {
                        if !m.jog
                            && self.settings.soft_limits
                            && self.beyond_soft_limits(&m.target_mm)
                        {
                            if self.exec.is_some() && !matches!(self.state, State::Hold0) {
                                self.pending = None;
                                self.owed_ok = true;
                                self.soft_limit_pending = true;
                                self.begin_hold(now);
                            } else {
                                self.raise_alarm(alarm::SOFT_LIMIT);
                            }
                            return;
                        }
                        if self.planner.is_full() {
                            break;
                        }
                        let target = self.target_steps(&m.target_mm);
                        if let Some(b) = Block::new(
                            &self.settings,
                            &self.pl_steps,
                            &target,
                            m.feed_mm_per_min,
                            m.jog,
                        ) {
                            self.planner.push(b);
                            if m.jog && self.state == State::Idle {
                                self.state = State::Jog;
                            }
                        }
                        self.pl_steps = target;
                    }
                    self.pending = None;
                    self.reply(0);
                    return;
                }
            }
        }
        self.pending = Some(Pending::Gcode {
            spindle,
            dwell_s,
            motion,
            stage,
        });
    }

    // long: a table of the `$` commands (GRBL system_execute_line), one short arm each
    /// `$` commands. Returns the status to reply, or `None` when the reply
    /// comes later (homing).
    fn system_command(&mut self, line: &[u8], now: u64) -> Option<u8> {
        let idle_or_alarm = matches!(self.state, State::Idle | State::Alarm);
        if line.len() == 1 {
            self.out_line(HELP);
            return Some(0);
        }
        match line[1] {
            b'J' => {
                if line.get(2) != Some(&b'=') {
                    return Some(status::INVALID_STATEMENT);
                }
                if !matches!(self.state, State::Idle | State::Jog) {
                    return Some(status::IDLE_ERROR);
                }
                self.jog_line(&line[3..], now)
            }
            b'$' | b'G' | b'C' | b'X' if line.len() == 2 => match line[1] {
                b'$' => {
                    if matches!(self.state, State::Run | State::Hold0 | State::Hold1) {
                        return Some(status::IDLE_ERROR);
                    }
                    let st = self.settings;
                    for (n, v) in st.settings_for_axes(self.n_axes) {
                        let _ = write!(self.tx, "${}=", n);
                        let dec = if RigProfile::is_integer_setting(n) {
                            0
                        } else {
                            3
                        };
                        let _ = write_fixed(&mut self.tx, v, dec);
                        let _ = self.tx.write_str("\r\n");
                    }
                    Some(0)
                }
                b'G' => {
                    let p = self.parser;
                    let _ = write!(
                        self.tx,
                        "[GC:{} G54 G17 {} {} G94 {} M9 T0 F",
                        if p.motion == MotionMode::Rapid {
                            "G0"
                        } else {
                            "G1"
                        },
                        if p.inches { "G20" } else { "G21" },
                        if p.incremental { "G91" } else { "G90" },
                        if p.spindle_on { "M3" } else { "M5" },
                    );
                    // GRBL prints the feed in mm/min unless $13=1 (not G20).
                    let f = if self.settings.report_inches {
                        p.feed_mm_per_min / 25.4
                    } else {
                        p.feed_mm_per_min
                    };
                    let _ = write_fixed(&mut self.tx, f, 0);
                    let _ = self.tx.write_str(" S");
                    let _ = write_fixed(&mut self.tx, p.s, 0);
                    let _ = self.tx.write_str("]\r\n");
                    Some(0)
                }
                b'X' => {
                    if self.state == State::Alarm {
                        self.out_line(MSG_UNLOCKED);
                        self.state = State::Idle;
                    }
                    Some(0)
                }
                b'C' => {
                    if self.state == State::Check {
                        // Leaving check mode resets (stock: message, ok, banner).
                        self.out_line("[MSG:Disabled]");
                        self.reply(0);
                        self.soft_reset();
                        None
                    } else if self.state != State::Idle {
                        Some(status::IDLE_ERROR)
                    } else {
                        self.state = State::Check;
                        self.out_line("[MSG:Enabled]");
                        Some(0)
                    }
                }
                _ => Some(status::INVALID_STATEMENT),
            },
            b'$' | b'G' | b'C' | b'X' => Some(status::INVALID_STATEMENT),
            _ if !idle_or_alarm => Some(status::IDLE_ERROR),
            b'#' if line.len() == 2 => {
                self.report_offsets();
                Some(0)
            }
            // `$RST=...` and `$SLP` are not implemented (the stock answer
            // measured in the differential test is error:3).
            b'#' | b'R' | b'S' => Some(status::INVALID_STATEMENT),
            b'H' => {
                if line.len() != 2 {
                    return Some(status::INVALID_STATEMENT);
                }
                if !self.settings.homing {
                    return Some(status::SETTING_DISABLED);
                }
                self.state = State::Home;
                self.pending = Some(Pending::Homing);
                self.start_homing_phase(HomingPhase::Seek, now);
                self.run_homing(now);
                None
            }
            b'I' => {
                if line.len() != 2 {
                    return Some(status::INVALID_STATEMENT);
                }
                self.out_line("[VER:1.1h.20190830:nbuv]");
                let _ = write!(
                    self.tx,
                    "[OPT:V,{},{}]\r\n",
                    PLANNER_BLOCKS - 1,
                    RX_BUFFER_SIZE
                );
                if self.n_axes > 3 {
                    // grblHAL's axis report; stock 3-axis GRBL has none.
                    let letters = core::str::from_utf8(&AXIS_LETTERS[..self.n_axes]).unwrap_or("");
                    let _ = write!(self.tx, "[AXS:{}:{}]\r\n", self.n_axes, letters);
                }
                Some(0)
            }
            b'N' if line.len() == 2 => {
                self.out_line("$N0=");
                self.out_line("$N1=");
                Some(0)
            }
            _ => Some(self.setting_line(&line[1..])),
        }
    }

    /// `$#`: the work offsets (G54, G92; the others are zero here).
    fn report_offsets(&mut self) {
        let zero = [0.0; N_AXIS];
        let g54 = self.g54_mm;
        let g92 = self.parser.g92_mm;
        for (name, v) in [
            ("G54", &g54),
            ("G55", &zero),
            ("G56", &zero),
            ("G57", &zero),
            ("G58", &zero),
            ("G59", &zero),
            ("G28", &zero),
            ("G30", &zero),
            ("G92", &g92),
        ] {
            let _ = write!(self.tx, "[{}:", name);
            self.write_axes(v);
            let _ = self.tx.write_str("]\r\n");
        }
        self.out_line("[TLO:0.000]");
        let _ = self.tx.write_str("[PRB:");
        self.write_axes(&zero);
        let _ = self.tx.write_str(":0]\r\n");
    }

    /// `$N=value`.
    fn setting_line(&mut self, s: &[u8]) -> u8 {
        let n_end = s
            .iter()
            .position(|c| !c.is_ascii_digit() && *c != b'.')
            .unwrap_or(s.len());
        let Some(n) = parse_number(&s[..n_end]) else {
            return status::BAD_NUMBER_FORMAT;
        };
        if s.get(n_end) != Some(&b'=') {
            return status::INVALID_STATEMENT;
        }
        let v = &s[n_end + 1..];
        let Some(value) = parse_number(v) else {
            let valid_prefix = v
                .first()
                .is_some_and(|c| c.is_ascii_digit() || b"+-.".contains(c));
            return if valid_prefix && v.iter().any(|c| c.is_ascii_digit()) {
                status::INVALID_STATEMENT
            } else {
                status::BAD_NUMBER_FORMAT
            };
        };
        if n > 255.0 || libm::truncf(n) != n {
            return status::INVALID_STATEMENT;
        }
        if n >= 100.0 && (n as u16 % 10) as usize >= self.n_axes {
            return status::INVALID_STATEMENT;
        }
        let homing_before = self.settings.homing;
        match self.settings.set(n as u16, value) {
            Ok(()) => {
                if self.settings.homing != homing_before {
                    self.limit_prev_mask = self.limit_mask();
                }
                self.sync_positions();
                0
            }
            Err(e) => e.code(),
        }
    }

    fn jog_line(&mut self, body: &[u8], now: u64) -> Option<u8> {
        let g = match gcode::parse_line(body, true) {
            Ok(g) => g,
            Err(c) => return Some(c),
        };
        if g.axes[self.n_axes..].iter().any(Option::is_some) {
            return Some(status::UNSUPPORTED_COMMAND);
        }
        let Some(f) = g.f else {
            return Some(status::UNDEFINED_FEED_RATE);
        };
        let inches = g.inches.unwrap_or(self.parser.inches);
        let incremental = g.incremental.unwrap_or(self.parser.incremental);
        let pos = self.parser.position_mm;
        let g92 = self.parser.g92_mm;
        let target = self.target_mm(&g, &pos, inches, incremental, &g92);
        if self.settings.soft_limits && self.beyond_soft_limits(&target) {
            return Some(status::TRAVEL_EXCEEDED);
        }
        self.parser.position_mm = target;
        self.pending = Some(Pending::Gcode {
            spindle: None,
            dwell_s: None,
            motion: Some(MotionCmd {
                target_mm: target,
                feed_mm_per_min: Some(self.to_mm(f, inches)),
                jog: true,
            }),
            stage: Stage::Queue,
        });
        // The reply comes from advance_pending once the block is queued.
        self.advance_pending(now);
        None
    }
}

/// A plain decimal number (digits, at most one point, optional sign).
fn parse_number(s: &[u8]) -> Option<f32> {
    let mut i = 0;
    let mut neg = false;
    if i < s.len() && (s[i] == b'-' || s[i] == b'+') {
        neg = s[i] == b'-';
        i += 1;
    }
    let mut v: f64 = 0.0;
    let mut scale = 0.0;
    let mut digits = 0;
    while i < s.len() {
        let c = s[i];
        if c.is_ascii_digit() {
            digits += 1;
            if scale > 0.0 {
                v += (c - b'0') as f64 * scale;
                scale *= 0.1;
            } else {
                v = v * 10.0 + (c - b'0') as f64;
            }
        } else if c == b'.' && scale == 0.0 {
            scale = 0.1;
        } else {
            return None;
        }
        i += 1;
    }
    if digits == 0 {
        return None;
    }
    Some(if neg { -v as f32 } else { v as f32 })
}
