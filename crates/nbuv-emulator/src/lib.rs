//! nbuv-emulator: the `no_std` firmware core ([`nbuv_firmware`]) on a
//! pseudo-terminal ([`pty`]), with the simulated pins in [`sim`]. Std and the
//! OS crates live here, never in the core.
//!
//! The firmware emulator: the same core on a pseudo-terminal, with simulated
//! steppers, limit switches and LED, in real or scaled time, in its own
//! thread, with fault injection for host tests.
//!
//! Any GRBL sender can open the pty's slave device (or the symlink given in
//! [`EmulatorConfig::link`]); the emulator puts it in raw mode.
//!
//! Faults fire on received bytes and lines: "line n" is the n-th line
//! terminator (`\n` or `\r`, after dropped/garbled bytes) received since
//! spawn, counting from 1. Fault durations are wall-clock time (what a host's
//! timeouts see), independent of `time_scale`.

pub mod pty;
pub mod sim;
mod transcript;

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use std::vec::Vec;

use crate::sim::{SimFirmware, SimRig, RAIL_MARGIN_MM};
use crate::transcript::Transcript;
use nbuv_firmware::machine::State;
use nbuv_firmware::profile::{RigProfile, DEFAULT_PROFILE, N_AXIS};

/// How long an injected limit-switch trigger holds the switch pressed.
pub const LIMIT_PULSE: Duration = Duration::from_millis(50);

/// How the emulator runs.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Settings at power-up (the board's EEPROM).
    pub profile: RigProfile,
    /// Emulated seconds per wall-clock second (1 = real time; tests use
    /// large values). Must be finite and positive.
    pub time_scale: f64,
    /// A symlink to create to the pty slave (replaced if it is a symlink,
    /// refused if another file is there); removed on stop.
    pub link: Option<PathBuf>,
    /// Faults armed at spawn (time-based ones count from spawn).
    pub faults: Vec<Fault>,
    /// Start as if `$H` had just completed (carriages at the home position).
    pub start_homed: bool,
    /// Write the board's own transcript here (created or truncated): every
    /// line and real-time byte received and every line sent, time-stamped
    /// (see the `transcript` module's format).
    pub transcript: Option<PathBuf>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            profile: DEFAULT_PROFILE,
            time_scale: 1.0,
            link: None,
            faults: Vec::new(),
            start_homed: false,
            transcript: None,
        }
    }
}

/// A fault to inject.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// Power-on reset when line n arrives (the line is lost): position
    /// zeroed and lost, banner, Alarm when homing is enabled.
    ResetAtLine(u32),
    /// Power-on reset this long after spawn (or after `inject`).
    ResetAfter(Duration),
    /// Drop `count` received bytes after the first `after_byte` bytes
    /// (0-based byte indices `after_byte .. after_byte + count`).
    DropBytes {
        /// Bytes received intact before the drop.
        after_byte: u64,
        /// Bytes dropped.
        count: u32,
    },
    /// Garble `count` received bytes after the first `after_byte`: each is
    /// XORed with 0x08 (one flipped bit: `G`->`O`, `X`->`P`, `1`->`9`,
    /// `\n`->0x02, ...).
    GarbleBytes {
        /// Bytes received intact before the garbling.
        after_byte: u64,
        /// Bytes garbled.
        count: u32,
    },
    /// Raise `ALARM:code` when line n arrives, before it is executed
    /// (codes 1, 2: locked until reset; others: alarm then banner).
    AlarmAtLine {
        /// Line number (from 1).
        line: u32,
        /// GRBL alarm code.
        code: u8,
    },
    /// Answer line n with `error:code` instead of executing it.
    SpuriousErrorAtLine {
        /// Line number (from 1).
        line: u32,
        /// GRBL error code.
        code: u8,
    },
    /// Freeze (no reading, no motion, no replies, not even to `?`) for
    /// `duration` when line n arrives; line n then runs normally.
    StallAtLine {
        /// Line number (from 1).
        line: u32,
        /// Wall-clock freeze.
        duration: Duration,
    },
    /// Close the pty when line n arrives (the host's next read fails or
    /// returns end of file); the emulator thread ends.
    DisconnectAtLine(u32),
    /// Press the limit switch of `axis` for [`LIMIT_PULSE`] when line n
    /// arrives (ALARM:1 if hard limits are on).
    TriggerLimitAtLine {
        /// Line number (from 1).
        line: u32,
        /// Axis index 0..4 (X Y Z A B).
        axis: usize,
    },
}

/// The emulator's state as a test or the simulated camera sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Machine position as the firmware reports it, mm.
    pub mpos_mm: [f64; N_AXIS],
    /// Physical carriage position on each rail, mm from the min-end switch.
    pub rail_mm: [f64; N_AXIS],
    /// Firmware state.
    pub state: State,
    /// LED PWM duty, 0..1.
    pub led_duty: f64,
    /// Whether the firmware is homed.
    pub homed: bool,
    /// Lines received since spawn.
    pub lines_received: u32,
    /// Bytes received since spawn (before drop/garble faults).
    pub bytes_received: u64,
    /// Emulated time since spawn, s.
    pub emulated_s: f64,
    /// False after a disconnect fault or stop.
    pub connected: bool,
    /// Feed-hold bytes (`!`) received since spawn.
    pub holds_received: u32,
    /// Soft-reset bytes (0x18) received since spawn.
    pub resets_received: u32,
    /// Status requests (`?`) received since spawn.
    pub status_requests_received: u32,
    /// Work coordinate offset (G54 + G92), mm: work = `mpos_mm` - this.
    pub wco_mm: [f64; N_AXIS],
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The pseudo-terminal could not be created or configured.
    #[error("pseudo-terminal: {0}")]
    Pty(std::io::Error),
    /// The symlink could not be created.
    #[error("symlink {path}: {source}")]
    Link {
        /// The link path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The transcript file could not be created.
    #[error("transcript {path}: {source}")]
    Transcript {
        /// The transcript's path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file that is not a symlink is in the link's place.
    #[error("symlink {0}: a file that is not a symlink exists there; refusing to replace it")]
    LinkOccupied(PathBuf),
    /// `time_scale` is not a finite positive number.
    #[error("time_scale must be finite and > 0, got {0}")]
    TimeScale(f64),
    /// The axis count is not 3..=5.
    #[error("axis count must be 3..=5, got {0}")]
    AxisCount(usize),
    /// A fault names an axis that does not exist.
    #[error("fault {0:?}: axis must be 0..4")]
    BadAxis(Fault),
    /// The SIGINT / SIGTERM handler could not be installed.
    #[error("signal handler: {0}")]
    Signal(#[source] ctrlc::Error),
    /// The emulator thread could not be started.
    #[error("thread: {0}")]
    Thread(std::io::Error),
}

struct Shared {
    snapshot: Mutex<Snapshot>,
    injected: Mutex<Vec<Fault>>,
    /// Set after a push to `injected`; checked before every received byte,
    /// so a fault injected before the host writes applies to those bytes.
    has_injected: AtomicBool,
    stop: AtomicBool,
}

/// Starts emulators.
#[derive(Debug)]
pub struct Emulator;

/// A running emulator. Dropping it stops it.
pub struct EmulatorHandle {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    slave_path: PathBuf,
    link: Option<PathBuf>,
}

impl std::fmt::Debug for EmulatorHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmulatorHandle")
            .field("slave_path", &self.slave_path)
            .field("link", &self.link)
            .finish()
    }
}

/// Open a pty pair in raw mode with a non-blocking master.
fn open_pty() -> Result<pty::Pty, EmulatorError> {
    let p = pty::Pty::open().map_err(EmulatorError::Pty)?;
    p.set_master_nonblocking().map_err(EmulatorError::Pty)?;
    Ok(p)
}

fn make_link(link: &Path, target: &Path) -> Result<(), EmulatorError> {
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::remove_file(link).map_err(|source| EmulatorError::Link {
                path: link.to_path_buf(),
                source,
            })?;
        }
        Ok(_) => return Err(EmulatorError::LinkOccupied(link.to_path_buf())),
        Err(_) => {}
    }
    std::os::unix::fs::symlink(target, link).map_err(|source| EmulatorError::Link {
        path: link.to_path_buf(),
        source,
    })
}

impl Emulator {
    /// Create the pty, start the firmware in its own thread and return a
    /// handle.
    pub fn spawn(cfg: EmulatorConfig) -> Result<EmulatorHandle, EmulatorError> {
        Self::spawn_with_axes(cfg, N_AXIS)
    }

    /// Like [`Emulator::spawn`] for a board with only the first `n_axes`
    /// axes (3..=5; 3 emulates a stock 3-axis GRBL board: `MPos:x,y,z`,
    /// `$100`-`$132`, no `[AXS:..]`).
    pub fn spawn_with_axes(
        cfg: EmulatorConfig,
        n_axes: usize,
    ) -> Result<EmulatorHandle, EmulatorError> {
        check_config(&cfg, n_axes)?;
        let mut transcript = match &cfg.transcript {
            None => None,
            Some(p) => Some(
                Transcript::create(p).map_err(|source| EmulatorError::Transcript {
                    path: p.clone(),
                    source,
                })?,
            ),
        };
        let pty::Pty {
            master,
            slave,
            path: slave_path,
        } = open_pty()?;
        if let Some(link) = &cfg.link {
            make_link(link, &slave_path)?;
        }
        let rig = SimRig::new(&cfg.profile);
        let mut fw = SimFirmware::with_axes(rig.pins(), cfg.profile, n_axes);
        let tx_backlog = if cfg.start_homed {
            start_homed(&mut fw, &rig, &cfg.profile)
        } else {
            Vec::new()
        };
        if let Some(t) = transcript.as_mut() {
            t.sent(&tx_backlog);
        }
        let shared = Arc::new(Shared {
            snapshot: Mutex::new(snapshot_of(&fw, &rig, 0, 0, 0.0, true, [0, 0, 0])),
            injected: Mutex::new(Vec::new()),
            has_injected: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let runner = Runner {
            fw,
            rig,
            master: Some(master),
            slave: Some(slave),
            shared: shared.clone(),
            time_scale: cfg.time_scale,
            faults: cfg
                .faults
                .into_iter()
                .map(|f| (f, Instant::now()))
                .collect(),
            lines: 0,
            holds_resets: [0, 0, 0],
            bytes: 0,
            tx_backlog,
            rx_backlog: Vec::new(),
            stalled_until: None,
            limit_release: Vec::new(),
            sim_us: 0.0,
            transcript,
        };
        let thread = std::thread::Builder::new()
            .name("nbuv-emulator".into())
            .spawn(move || runner.run())
            .map_err(EmulatorError::Thread)?;
        Ok(EmulatorHandle {
            shared,
            thread: Some(thread),
            slave_path,
            link: cfg.link,
        })
    }
}

/// Refuse an axis count outside 3..=5, a time scale that is not finite and
/// positive, and faults on axes that do not exist.
fn check_config(cfg: &EmulatorConfig, n_axes: usize) -> Result<(), EmulatorError> {
    if !(3..=N_AXIS).contains(&n_axes) {
        return Err(EmulatorError::AxisCount(n_axes));
    }
    if !(cfg.time_scale.is_finite() && cfg.time_scale > 0.0) {
        return Err(EmulatorError::TimeScale(cfg.time_scale));
    }
    cfg.faults.iter().try_for_each(check_fault)
}

/// Put `fw` in the state of a board that was homed before the host
/// connected; returns what it sends first: its last power-up text, the
/// banner alone.
fn start_homed(fw: &mut SimFirmware, rig: &SimRig, profile: &RigProfile) -> Vec<u8> {
    place_at_home(rig, profile);
    fw.assume_homed();
    let mut sink = [0u8; 256];
    while fw.drain_tx(&mut sink) > 0 {}
    let mut tx = Vec::new();
    tx.extend_from_slice(b"\r\n");
    tx.extend_from_slice(nbuv_firmware::machine::BANNER.as_bytes());
    tx.extend_from_slice(b"\r\n");
    tx
}

fn check_fault(f: &Fault) -> Result<(), EmulatorError> {
    if let Fault::TriggerLimitAtLine { axis, .. } = f {
        if *axis >= N_AXIS {
            return Err(EmulatorError::BadAxis(f.clone()));
        }
    }
    Ok(())
}

/// Put the carriages where a homing cycle leaves them.
fn place_at_home(rig: &SimRig, p: &RigProfile) {
    for i in 0..N_AXIS {
        let t = p.axes[i].max_travel_mm as f64;
        if t <= 0.0 {
            continue;
        }
        let pull = p.homing_pulloff_mm as f64;
        let u = if p.homing_dir_mask & (1 << i) != 0 {
            pull
        } else {
            t + RAIL_MARGIN_MM - pull
        };
        rig.place(i, u);
    }
}

fn snapshot_of(
    fw: &SimFirmware,
    rig: &SimRig,
    lines: u32,
    bytes: u64,
    emulated_s: f64,
    connected: bool,
    holds_resets: [u32; 3],
) -> Snapshot {
    Snapshot {
        mpos_mm: core::array::from_fn(|i| {
            fw.position_steps()[i] as f64 / fw.settings().axes[i].steps_per_mm as f64
        }),
        rail_mm: core::array::from_fn(|i| rig.rail_mm(i)),
        state: fw.state(),
        led_duty: rig.led_duty(),
        homed: fw.homed(),
        lines_received: lines,
        bytes_received: bytes,
        emulated_s,
        connected,
        holds_received: holds_resets[0],
        resets_received: holds_resets[1],
        status_requests_received: holds_resets[2],
        wco_mm: fw.wco_mm().map(f64::from),
    }
}

impl EmulatorHandle {
    /// The path a host opens: the symlink if one was asked for, else the
    /// pty slave device.
    pub fn port_path(&self) -> &Path {
        self.link.as_deref().unwrap_or(&self.slave_path)
    }
    /// The pty slave device (`/dev/pts/N`).
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }
    /// The current state.
    pub fn snapshot(&self) -> Snapshot {
        self.shared
            .snapshot
            .lock()
            .map(|s| s.clone())
            .unwrap_or_else(|e| e.into_inner().clone())
    }
    /// Arm a fault now (time-based faults count from now; line numbers are
    /// absolute since spawn). A fault naming a bad axis is ignored.
    pub fn inject(&self, f: Fault) {
        if check_fault(&f).is_err() {
            return;
        }
        if let Ok(mut v) = self.shared.injected.lock() {
            v.push(f);
            self.shared.has_injected.store(true, Ordering::SeqCst);
        }
    }
    /// Stop the thread, close the pty and remove the symlink.
    pub fn stop(mut self) {
        self.shutdown();
    }
    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(link) = &self.link {
            if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

/// Set by the process-wide Ctrl-C / SIGTERM handler.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// Whether this crate installed that handler.
static HANDLER_INSTALLED: Mutex<bool> = Mutex::new(false);

/// Install the SIGINT / SIGTERM handler (`ctrlc`) once per process.
fn install_interrupt_handler() -> Result<(), EmulatorError> {
    let mut installed = HANDLER_INSTALLED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if !*installed {
        ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::Relaxed))
            .map_err(EmulatorError::Signal)?;
        *installed = true;
    }
    Ok(())
}

impl EmulatorHandle {
    /// Block until SIGINT (Ctrl-C) or SIGTERM arrives or the emulator
    /// disconnects (a `DisconnectAtLine` fault); for command-line use.
    /// Installs a process-wide signal handler (`ctrlc`); fails without
    /// waiting if another handler was installed through `ctrlc` first.
    pub fn wait_for_interrupt(&self) -> Result<(), EmulatorError> {
        install_interrupt_handler()?;
        while !INTERRUPTED.load(Ordering::Relaxed) && self.snapshot().connected {
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(())
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct Runner {
    fw: SimFirmware,
    rig: Arc<SimRig>,
    master: Option<File>,
    slave: Option<File>,
    shared: Arc<Shared>,
    time_scale: f64,
    faults: Vec<(Fault, Instant)>,
    lines: u32,
    holds_resets: [u32; 3],
    bytes: u64,
    tx_backlog: Vec<u8>,
    rx_backlog: Vec<u8>,
    stalled_until: Option<Instant>,
    limit_release: Vec<(usize, Instant)>,
    sim_us: f64,
    transcript: Option<Transcript>,
}

/// Cap on output kept for a host that does not read, bytes.
const TX_BACKLOG_MAX: usize = 1 << 16;

impl Runner {
    fn run(mut self) {
        let mut last = Instant::now();
        self.fw.tick(0);
        while !self.shared.stop.load(Ordering::Relaxed) && self.master.is_some() {
            self.take_injected();
            let now = Instant::now();
            if let Some(until) = self.stalled_until {
                if now < until {
                    std::thread::sleep((until - now).min(Duration::from_millis(2)));
                    last = Instant::now();
                    continue;
                }
                self.stalled_until = None;
            }
            self.sim_us += (now - last).as_secs_f64() * 1e6 * self.time_scale;
            last = now;
            self.timed_faults(now);
            // Bytes held back by a stall first, then fresh ones.
            let mut input = std::mem::take(&mut self.rx_backlog);
            let mut buf = [0u8; 512];
            if input.is_empty() {
                if let Some(m) = self.master.as_mut() {
                    match m.read(&mut buf) {
                        Ok(n) => input.extend_from_slice(&buf[..n]),
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                        Err(_) => {}
                    }
                }
            }
            self.feed(&input, self.sim_us as u64);
            if self.master.is_none() {
                break;
            }
            if self.stalled_until.is_some() {
                continue;
            }
            self.fw.tick(self.sim_us as u64);
            self.flush_tx();
            self.wait_input(Duration::from_millis(1));
        }
        self.publish(false);
        self.master = None;
        self.slave = None;
    }

    /// Update the snapshot. Called before any output reaches the host, so
    /// a host that has read a reply sees a snapshot at least that recent.
    fn take_injected(&mut self) {
        if self.shared.has_injected.swap(false, Ordering::SeqCst) {
            if let Ok(mut v) = self.shared.injected.lock() {
                let now = Instant::now();
                self.faults.extend(v.drain(..).map(|f| (f, now)));
            }
        }
    }

    fn publish(&self, connected: bool) {
        let sim_us = self.sim_us;
        let s = snapshot_of(
            &self.fw,
            &self.rig,
            self.lines,
            self.bytes,
            sim_us * 1e-6,
            connected && self.master.is_some(),
            self.holds_resets,
        );
        if let Ok(mut g) = self.shared.snapshot.lock() {
            *g = s;
        }
    }

    fn wait_input(&self, timeout: Duration) {
        let Some(m) = self.master.as_ref() else {
            return;
        };
        if !self.rx_backlog.is_empty() {
            return;
        }
        let ready = pty::wait_readable(m.as_fd(), timeout);
        if matches!(ready, Ok(pty::Readiness::HungUp) | Err(_)) {
            // No slave open right now: avoid a busy loop.
            std::thread::sleep(timeout);
        }
    }

    fn timed_faults(&mut self, now: Instant) {
        let mut reset = false;
        self.faults.retain(|(f, armed)| match f {
            Fault::ResetAfter(d) if now >= *armed + *d => {
                reset = true;
                false
            }
            _ => true,
        });
        if reset {
            self.fw.power_on_reset();
        }
        let rig = self.rig.clone();
        self.limit_release.retain(|(axis, at)| {
            if now >= *at {
                rig.axes[*axis].forced_limit.store(false, Ordering::Relaxed);
                false
            } else {
                true
            }
        });
    }

    /// Take a line-triggered fault for `line`, if any.
    fn take_line_fault(&mut self, line: u32) -> Option<Fault> {
        let pos = self.faults.iter().position(|(f, _)| match f {
            Fault::ResetAtLine(n) | Fault::DisconnectAtLine(n) => *n == line,
            Fault::AlarmAtLine { line: n, .. }
            | Fault::SpuriousErrorAtLine { line: n, .. }
            | Fault::StallAtLine { line: n, .. }
            | Fault::TriggerLimitAtLine { line: n, .. } => *n == line,
            _ => false,
        })?;
        Some(self.faults.remove(pos).0)
    }

    fn byte_fault(&self, index: u64) -> (bool, bool) {
        let mut drop = false;
        let mut garble = false;
        for (f, _) in &self.faults {
            match f {
                Fault::DropBytes { after_byte, count }
                    if index >= *after_byte && index < after_byte + *count as u64 =>
                {
                    drop = true
                }
                Fault::GarbleBytes { after_byte, count }
                    if index >= *after_byte && index < after_byte + *count as u64 =>
                {
                    garble = true
                }
                _ => {}
            }
        }
        (drop, garble)
    }

    fn feed(&mut self, input: &[u8], now_us: u64) {
        let mut i = 0;
        while i < input.len() {
            let raw = input[i];
            i += 1;
            self.take_injected();
            let (drop, garble) = self.byte_fault(self.bytes);
            self.bytes += 1;
            if drop {
                continue;
            }
            let b = if garble { raw ^ 0x08 } else { raw };
            if let Some(t) = self.transcript.as_mut() {
                t.received(b);
            }
            match b {
                b'!' => self.holds_resets[0] += 1,
                0x18 => self.holds_resets[1] += 1,
                b'?' => self.holds_resets[2] += 1,
                _ => {}
            }
            if b != b'\n' && b != b'\r' {
                self.fw.receive_byte(b);
                continue;
            }
            self.lines += 1;
            // Let the firmware take the lines before this one first.
            self.fw.tick(now_us);
            match self.take_line_fault(self.lines) {
                Some(Fault::ResetAtLine(_)) => {
                    self.fw.power_on_reset();
                    continue;
                }
                Some(Fault::DisconnectAtLine(_)) => {
                    self.master = None;
                    self.slave = None;
                    return;
                }
                Some(Fault::AlarmAtLine { code, .. }) => self.fw.raise_alarm(code),
                Some(Fault::SpuriousErrorAtLine { code, .. }) => self.fw.inject_reply_error(code),
                Some(Fault::StallAtLine { duration, .. }) => {
                    self.flush_tx();
                    self.stalled_until = Some(Instant::now() + duration);
                    // The terminator (counted) reaches RX now; the firmware
                    // only takes it when ticking again after the stall. The
                    // rest of the input is fed (and counted) after the stall.
                    self.fw.receive_byte(b);
                    self.rx_backlog = input[i..].to_vec();
                    return;
                }
                Some(Fault::TriggerLimitAtLine { axis, .. }) => {
                    self.rig.axes[axis]
                        .forced_limit
                        .store(true, Ordering::Relaxed);
                    self.limit_release
                        .push((axis, Instant::now() + LIMIT_PULSE));
                    self.fw.tick(now_us);
                }
                _ => {}
            }
            self.fw.receive_byte(b);
            self.fw.tick(now_us);
        }
    }

    fn flush_tx(&mut self) {
        self.publish(true);
        let mut buf = [0u8; 256];
        loop {
            let n = self.fw.drain_tx(&mut buf);
            if n == 0 {
                break;
            }
            if let Some(t) = self.transcript.as_mut() {
                t.sent(&buf[..n]);
            }
            self.tx_backlog.extend_from_slice(&buf[..n]);
        }
        if self.tx_backlog.len() > TX_BACKLOG_MAX {
            let excess = self.tx_backlog.len() - TX_BACKLOG_MAX;
            self.tx_backlog.drain(..excess);
        }
        let Some(m) = self.master.as_mut() else {
            return;
        };
        while !self.tx_backlog.is_empty() {
            match m.write(&self.tx_backlog) {
                Ok(0) => break,
                Ok(n) => {
                    self.tx_backlog.drain(..n);
                }
                Err(_) => break,
            }
        }
    }
}
