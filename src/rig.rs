//! The rig a [`RigConfig`] describes, assembled from real or simulated
//! backends behind the [`crate::hw`] traits.
//!
//! The simulated rig goes through the real code paths: the plotter is the
//! GRBL backend talking over a pseudo-terminal to the firmware emulator
//! (one board with axes X Y Z A B, or two 3-axis boards), the LED is that
//! controller's PWM (`M3 S` / `M5`), and the camera renders the scene at
//! the carriage positions the emulator's steppers reached, lit by the duty
//! its PWM output holds.

mod guard;

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use nbuv_emulator::{Emulator, EmulatorConfig, EmulatorHandle};
use nbuv_firmware::profile::{RigProfile, DEFAULT_PROFILE, NO_SWITCHES_PROFILE};

use crate::calibrate::medium::SheetFrame;
use crate::calibrate::ptc::FramePair;
use crate::config::{CameraBackend, Homing, PlotterBackend, RigConfig, SheetConfig, Wiring};
use crate::geometry::{Albedo, Surface};
use crate::hw::grbl::{
    AxisMap, GrblObserver, GrblOptions, GrblPlotter, LightChannel, PortSpec, SettingsProfile,
};
use crate::hw::sim::{SharedDuty, SimCamera};
use crate::hw::{
    Camera, CapturedFrame, EnvelopeLimited, ErrorKind, HwError, Light, Plotter, RigPosition, Target,
};
use crate::math::Vec3;
use crate::render::RenderSettings;
pub use guard::{clearance_model, inside, mm_of, state_at, timing, ClearanceGuard};

/// What the simulated camera sees in the tank.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TankContents {
    /// The `[sim]` scene (the relief model).
    Model,
    /// The calibration sheet of `[calibration.sheet]`.
    Sheet,
}

/// Longest sleep between two looks at the Ctrl-C flag while settling.
pub const SETTLE_STEP: Duration = Duration::from_millis(50);

/// How to open the rig.
#[derive(Debug, Clone)]
pub struct RigOptions {
    /// What the simulated camera sees.
    pub contents: TankContents,
    /// Faults armed in each simulated board at spawn (tests).
    #[cfg(feature = "fault-injection")]
    pub faults: Vec<Vec<nbuv_emulator::Fault>>,
    /// Set by a Ctrl-C handler: waits abort and the plotter stops safely.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Renderer settings of the simulated camera.
    pub render: RenderSettings,
    /// Overrides the file's emulated time scale (tests run fast).
    pub time_scale: Option<f64>,
    /// The camera times out at this capture (counted from 1; tests of a
    /// camera fault on the simulated rig).
    #[cfg(feature = "fault-injection")]
    pub camera_timeout_at_capture: Option<usize>,
}

/// A camera that times out at one capture (fault injection).
#[cfg(feature = "fault-injection")]
struct FaultyCamera {
    inner: Box<dyn Camera>,
    captures: usize,
    fail_at: usize,
}

#[cfg(feature = "fault-injection")]
impl Camera for FaultyCamera {
    fn capture(&mut self, n_average: usize) -> Result<CapturedFrame, HwError> {
        self.captures += 1;
        if self.captures == self.fail_at {
            return Err(HwError::new(
                ErrorKind::Timeout,
                format!(
                    "camera: no frame within the time-out (capture {})",
                    self.captures
                ),
            ));
        }
        self.inner.capture(n_average)
    }
    fn set_exposure_s(&mut self, exposure_s: f64) -> Result<(), HwError> {
        self.inner.set_exposure_s(exposure_s)
    }
    fn set_gain(&mut self, gain: f64) -> Result<(), HwError> {
        self.inner.set_gain(gain)
    }
    fn reseed(&mut self, seed: u64) {
        self.inner.reseed(seed)
    }
}

impl Default for RigOptions {
    fn default() -> Self {
        RigOptions {
            contents: TankContents::Model,
            #[cfg(feature = "fault-injection")]
            faults: Vec::new(),
            interrupt: None,
            render: RenderSettings::default(),
            time_scale: None,
            #[cfg(feature = "fault-injection")]
            camera_timeout_at_capture: None,
        }
    }
}

/// An open rig.
pub struct Rig {
    pub config: RigConfig,
    /// The plotter, limited to the configured envelope (the backend also
    /// checks it).
    /// Every move checked for the housings' clearance first.
    pub plotter: ClearanceGuard<EnvelopeLimited<GrblPlotter>>,
    pub light: Box<dyn Light>,
    pub camera: Box<dyn Camera>,
    /// The simulated boards (empty on a real rig), kept alive with the rig.
    pub emulators: Vec<Arc<EmulatorHandle>>,
    /// Set by Ctrl-C: the settle after a move ends early with `Interrupted`.
    pub interrupt: Option<Arc<AtomicBool>>,
}

impl std::fmt::Debug for Rig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rig")
            .field("name", &self.config.name)
            .field("emulators", &self.emulators.len())
            .finish()
    }
}

/// The firmware profile of the rig's boards: with switches, or without
/// (homing, soft and hard limits off).
fn board_profile(homing: Homing) -> RigProfile {
    match homing {
        Homing::Switches => DEFAULT_PROFILE,
        Homing::None { .. } => NO_SWITCHES_PROFILE,
    }
}

/// The motion settings (`$100`.., `$110`.., `$120`.., `$130`.., soft/hard
/// limits, homing) a board must match, from the firmware's profile.
fn expected_settings(n_axes: usize, homing: Homing) -> SettingsProfile {
    let mut expected = BTreeMap::new();
    for (n, v) in board_profile(homing).settings_for_axes(n_axes) {
        let n = n as u32;
        let motion = (100..100 + n_axes as u32).contains(&n)
            || (110..110 + n_axes as u32).contains(&n)
            || (120..120 + n_axes as u32).contains(&n)
            || (130..130 + n_axes as u32).contains(&n)
            || matches!(n, 20..=22);
        if motion {
            expected.insert(n, v as f64);
        }
    }
    SettingsProfile {
        expected,
        tolerance: 1e-3,
    }
}

/// A setting of one board that differs from the rig profile.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingDifference {
    /// Board (controller) index.
    pub board: usize,
    /// Setting number (`$N`).
    pub number: u32,
    /// What the board has (`None`: not listed).
    pub have: Option<f64>,
    /// What the rig profile needs.
    pub want: f64,
}

/// The order to write settings in: `$22` (homing) before `$20` (soft
/// limits, refused with `error:10` while homing is off), `$20` last.
pub fn write_order(mut settings: Vec<(u32, f64)>) -> Vec<(u32, f64)> {
    settings.sort_by_key(|&(n, _)| match n {
        22 => (0, n),
        20 => (2, n),
        _ => (1, n),
    });
    settings
}

impl Rig {
    /// Every board's settings that differ from the rig profile (what
    /// `check_settings` refuses), board by board.
    pub fn settings_differences(&self) -> Vec<SettingDifference> {
        let n_axes = match self.config.plotter.wiring {
            Wiring::Single => 5,
            Wiring::Two => 3,
        };
        let want = expected_settings(n_axes, self.config.plotter.homing);
        let mut out = Vec::new();
        for (board, have) in self.plotter.inner().inner().settings().iter().enumerate() {
            for (&number, &w) in &want.expected {
                let h = have.get(&number).copied();
                if h.is_none_or(|h| (h - w).abs() > want.tolerance) {
                    out.push(SettingDifference {
                        board,
                        number,
                        have: h,
                        want: w,
                    });
                }
            }
        }
        out
    }

    /// Write the rig profile's values of `differences` to the boards
    /// ([`write_order`], one line at a time, read back).
    pub fn write_settings(&mut self, differences: &[SettingDifference]) -> Result<(), HwError> {
        let boards: std::collections::BTreeSet<usize> =
            differences.iter().map(|d| d.board).collect();
        for b in boards {
            let list = write_order(
                differences
                    .iter()
                    .filter(|d| d.board == b)
                    .map(|d| (d.number, d.want))
                    .collect(),
            );
            self.plotter
                .inner_mut()
                .inner_mut()
                .write_settings(b, &list)?;
        }
        Ok(())
    }

    /// Connect to (or, for the simulated rig, start and connect to) the
    /// boards, check their settings, and open the camera. Does not home.
    pub fn open(config: &RigConfig, opts: RigOptions) -> Result<Rig, HwError> {
        let (n_boards, n_axes, axes) = match config.plotter.wiring {
            Wiring::Single => (1, 5, AxisMap::single_controller()),
            Wiring::Two => (2, 3, AxisMap::two_controllers()),
        };
        let boards = connect_boards(config, &opts, n_boards, n_axes)?;
        let grbl = open_plotter(config, &opts, &boards, axes)?;
        let light: Box<dyn Light> = Box::new(grbl.light()?);
        let observer = grbl.observer();
        let plotter = ClearanceGuard::new(
            EnvelopeLimited::new(grbl, config.plotter.envelope),
            clearance_model(config)?.map(Arc::new),
            config.geometry.clone(),
            timing(config),
            |p| p.inner().is_homed(),
        );
        let camera = open_camera(config, &opts, &boards.emulators, observer)?;
        #[cfg(feature = "fault-injection")]
        let camera: Box<dyn Camera> = match opts.camera_timeout_at_capture {
            Some(n) => Box::new(FaultyCamera {
                inner: camera,
                captures: 0,
                fail_at: n,
            }),
            None => camera,
        };
        Ok(Rig {
            config: config.clone(),
            plotter,
            light,
            camera,
            emulators: boards.emulators,
            interrupt: opts.interrupt.clone(),
        })
    }

    /// Make the carriage position known: home on the switches, or, on a
    /// rig without switches, take the current position as the configured
    /// origin (the operator has placed the carriages there).
    pub fn establish_position(&mut self) -> Result<(), HwError> {
        match self.config.plotter.homing {
            Homing::Switches => self.plotter.home(),
            Homing::None {
                origin_camera_mm,
                origin_light_mm,
            } => {
                self.plotter
                    .inner_mut()
                    .inner_mut()
                    .set_origin(&RigPosition {
                        camera_xy_mm: origin_camera_mm,
                        light_xy_mm: origin_light_mm,
                    })?;
                self.plotter.set_parked()
            }
        }
    }

    /// Move both carriages (mm) and wait until the controller reports the
    /// move done, then settle. Returns the reported position.
    pub fn move_to(
        &mut self,
        camera_mm: [f64; 2],
        light_mm: [f64; 2],
    ) -> Result<RigPosition, HwError> {
        let t = Target::both(camera_mm, light_mm).with_feed(self.config.plotter.feed_mm_per_min);
        let pos = self.plotter.move_to(&t)?;
        self.settle()?;
        Ok(pos)
    }

    /// Wait `plotter.settle_s` for the water and the carriage to calm,
    /// in steps of at most [`SETTLE_STEP`], ending early on Ctrl-C.
    pub fn settle(&self) -> Result<(), HwError> {
        let end = std::time::Instant::now() + Duration::from_secs_f64(self.config.plotter.settle_s);
        loop {
            if self
                .interrupt
                .as_ref()
                .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst))
            {
                return Err(HwError::new(
                    ErrorKind::Interrupted,
                    "interrupted while settling after a move",
                ));
            }
            let left = end.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            std::thread::sleep(left.min(SETTLE_STEP));
        }
    }

    /// Capture with the LED at the configured duty, then switch it off.
    pub fn capture_lit(&mut self) -> Result<CapturedFrame, HwError> {
        self.light.set_duty(self.config.light.duty)?;
        let frame = self.camera.capture(self.config.camera.frames_averaged);
        let off = self.light.off();
        let frame = frame?;
        off?;
        Ok(frame)
    }

    /// Capture with the LED off (a dark frame).
    pub fn capture_dark(&mut self) -> Result<CapturedFrame, HwError> {
        self.light.off()?;
        self.camera.capture(self.config.camera.frames_averaged)
    }

    /// Move through the white-sheet states and capture, at each, an LED-on
    /// and an LED-off frame; their difference, in e- (`e_per_dn` times the
    /// DN above black), is the sheet frame at the positions the controller
    /// reported. Pixels at or above `saturation_dn` in the lit frame are
    /// marked saturated.
    pub fn capture_sheet_frames(
        &mut self,
        sheet: &SheetConfig,
        e_per_dn: f64,
        saturation_dn: f64,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<Vec<SheetFrame>, HwError> {
        let geometry = self.config.geometry.clone();
        let mut frames = Vec::new();
        for (i, st) in sheet.states.iter().enumerate() {
            progress(i, sheet.states.len());
            let pos = self.move_to(st.camera_mm, st.light_mm)?;
            let lit = self.capture_lit()?;
            let dark = self.capture_dark()?;
            let image_e = lit
                .data
                .iter()
                .zip(&dark.data)
                .map(|(l, d)| ((l - d) as f64 * e_per_dn) as f32)
                .collect();
            let saturated = lit
                .data
                .iter()
                .map(|&v| v as f64 >= saturation_dn)
                .collect();
            frames.push(SheetFrame {
                camera: geometry.camera_at(pos.camera_xy_mm),
                light: geometry.light_at(pos.light_xy_mm),
                image_e,
                saturated,
                frames_averaged: lit.frames_averaged as u32,
                relative_intensity: 1.0,
                noise_var_e2: None,
            });
        }
        Ok(frames)
    }

    /// Photon-transfer frames: a dark pair (LED off) at the first exposure,
    /// then an LED-on pair at every exposure of the ladder, viewing the first
    /// white-sheet state (or wherever the carriages are).
    pub fn capture_ptc_pairs(
        &mut self,
        exposures_s: &[f64],
        mut progress: impl FnMut(usize, usize),
    ) -> Result<(Vec<FramePair>, Vec<FramePair>), HwError> {
        if let Some(s) = &self.config.calibration.sheet {
            let st = s.states[0];
            self.move_to(st.camera_mm, st.light_mm)?;
        }
        let first = *exposures_s
            .first()
            .ok_or_else(|| HwError::config("an empty exposure ladder"))?;
        let pair = |a: CapturedFrame, b: CapturedFrame| FramePair {
            width: a.width,
            a: a.data,
            b: b.data,
        };
        self.light.off()?;
        self.camera.set_exposure_s(first)?;
        let darks = vec![pair(self.camera.capture(1)?, self.camera.capture(1)?)];
        self.light.set_duty(self.config.light.duty)?;
        let mut flats = Vec::new();
        for (i, &t) in exposures_s.iter().enumerate() {
            progress(i, exposures_s.len());
            self.camera.set_exposure_s(t)?;
            flats.push(pair(self.camera.capture(1)?, self.camera.capture(1)?));
        }
        self.light.off()?;
        self.camera.set_exposure_s(self.config.camera.exposure_s)?;
        Ok((darks, flats))
    }

    /// Switch the LED off and stop the plotter safely (after a fault or on
    /// Ctrl-C). Errors are collected, not raised: this is the last resort.
    pub fn safe_shutdown(&mut self) -> Vec<HwError> {
        let mut errs = Vec::new();
        if let Err(e) = self.light.off() {
            errs.push(e);
        }
        if let Err(e) = self.plotter.safe_stop() {
            errs.push(e);
        }
        errs
    }
}

/// The boards a rig talks to: their ports, and the emulators behind them on
/// the simulated rig (empty on a real one).
struct Boards {
    ports: Vec<PortSpec>,
    emulators: Vec<Arc<EmulatorHandle>>,
    /// Emulated seconds per wall-clock second (1 for real boards).
    machine_time_scale: f64,
}

/// Start the simulated boards, or list the configured serial ports.
fn connect_boards(
    config: &RigConfig,
    opts: &RigOptions,
    n_boards: usize,
    n_axes: usize,
) -> Result<Boards, HwError> {
    let homing = config.plotter.homing;
    let port = |path: String, baud: u32| PortSpec {
        path,
        baud,
        profile: config
            .plotter
            .check_settings
            .then(|| expected_settings(n_axes, homing)),
    };
    match &config.plotter.backend {
        PlotterBackend::Sim { time_scale } => {
            let ts = opts.time_scale.unwrap_or(*time_scale);
            let mut boards = Boards {
                ports: Vec::new(),
                emulators: Vec::new(),
                machine_time_scale: ts,
            };
            for b in 0..n_boards {
                #[cfg(not(feature = "fault-injection"))]
                let _ = b; // the board's faults are armed with the feature
                let cfg = EmulatorConfig {
                    time_scale: ts,
                    #[cfg(feature = "fault-injection")]
                    faults: opts.faults.get(b).cloned().unwrap_or_default(),
                    profile: board_profile(homing),
                    ..EmulatorConfig::default()
                };
                let h = Emulator::spawn_with_axes(cfg, n_axes).map_err(|e| {
                    HwError::new(
                        ErrorKind::Io,
                        format!("cannot start the firmware emulator: {e}"),
                    )
                })?;
                boards
                    .ports
                    .push(port(h.port_path().display().to_string(), 115_200));
                boards.emulators.push(Arc::new(h));
            }
            Ok(boards)
        }
        PlotterBackend::Grbl { ports, baud } => Ok(Boards {
            ports: ports.iter().map(|p| port(p.clone(), *baud)).collect(),
            emulators: Vec::new(),
            machine_time_scale: 1.0,
        }),
    }
}

/// Open the GRBL plotter on `boards` and check the boards' limits against
/// the envelope and feed.
fn open_plotter(
    config: &RigConfig,
    opts: &RigOptions,
    boards: &Boards,
    axes: AxisMap,
) -> Result<GrblPlotter, HwError> {
    let options = GrblOptions {
        light: Some(LightChannel {
            controller: config.light.controller,
            s_max: config.light.s_max,
        }),
        interrupt: opts.interrupt.clone(),
        // an emulator at many times real time still answers at wall-clock pace
        progress_timeout: Duration::from_secs(10),
        machine_time_scale: boards.machine_time_scale,
        switches: config.plotter.homing == Homing::Switches,
        ..GrblOptions::default()
    };
    let grbl = GrblPlotter::open(&boards.ports, axes, config.plotter.envelope, options)?;
    // (Not with check_settings off: `nbuv rig settings` opens boards
    // whose settings are still wrong, to write them.)
    if config.plotter.check_settings {
        crate::hw::grbl::board_limits::check_board_limits(
            &grbl.settings(),
            &axes,
            &config.plotter.envelope,
            config.plotter.feed_mm_per_min,
        )
        .map_err(|e| HwError::config(format!("{}: {e}", config.path.display())))?;
    }
    Ok(grbl)
}

/// The configured camera: simulated (rendering at the boards' positions)
/// or V4L2.
fn open_camera(
    config: &RigConfig,
    opts: &RigOptions,
    emulators: &[Arc<EmulatorHandle>],
    observer: GrblObserver,
) -> Result<Box<dyn Camera>, HwError> {
    match &config.camera.backend {
        CameraBackend::Sim => open_sim_camera(config, opts, emulators, observer),
        CameraBackend::V4l2 {
            device,
            pixel_format,
        } => open_v4l2(
            config,
            device,
            pixel_format.as_deref(),
            opts.interrupt.clone(),
        ),
    }
}

/// The simulated camera over the tank's contents, posed where the boards'
/// carriages are and lit as their LED is.
fn open_sim_camera(
    config: &RigConfig,
    opts: &RigOptions,
    emulators: &[Arc<EmulatorHandle>],
    observer: GrblObserver,
) -> Result<Box<dyn Camera>, HwError> {
    let sim = config.sim.as_ref().ok_or_else(|| {
        HwError::config(format!(
            "{}: the simulated camera needs the [sim] section",
            config.path.display()
        ))
    })?;
    let surface = tank_surface(config, sim, opts.contents)?;
    let mut geometry = config.geometry.clone();
    geometry.light_c0_full = sim.c0;
    geometry.reference_exposure_s = config.camera.exposure_s;
    let duty = SharedDuty::new();
    let pose = sim_pose(config, emulators.to_vec(), observer, duty.clone());
    let mut cam = SimCamera::new(
        surface,
        sim.medium,
        sim.sensor,
        opts.render,
        geometry,
        pose,
        duty,
        sim.seed,
    )?
    .with_physics(sim.physics);
    cam.set_exposure_s(config.camera.exposure_s)?;
    cam.set_gain(config.camera.gain)?;
    Ok(Box::new(cam))
}

/// What the simulated tank holds: the `[sim]` scene or the calibration
/// sheet.
fn tank_surface(
    config: &RigConfig,
    sim: &crate::config::SimConfig,
    contents: TankContents,
) -> Result<Surface, HwError> {
    Ok(match contents {
        TankContents::Model => {
            crate::scenes::builtin(&sim.scene)
                .ok_or_else(|| HwError::config(format!("unknown built-in scene {:?}", sim.scene)))?
                .surface
        }
        TankContents::Sheet => {
            let s = config.calibration.sheet.as_ref().ok_or_else(|| {
                HwError::config(format!(
                    "{}: no [calibration.sheet] to put in the simulated tank",
                    config.path.display()
                ))
            })?;
            let c = s.sheet.center_m;
            Surface::new(
                crate::scenes::plane(
                    Vec3::new(c[0], c[1], c[2]),
                    2.0 * s.sheet.half_size_m[0],
                    2.0 * s.sheet.half_size_m[1],
                    4,
                    4,
                ),
                Albedo::Uniform(s.sheet.albedo),
            )
        }
    })
}

/// Where the simulated camera renders from, and the LED duty it renders
/// with (written to `duty`): the emulators' carriages (rig coordinates) and
/// PWM, or, with real boards, their last reported position and the last
/// commanded duty.
fn sim_pose(
    config: &RigConfig,
    boards: Vec<Arc<EmulatorHandle>>,
    observer: GrblObserver,
    duty: SharedDuty,
) -> impl FnMut() -> Result<RigPosition, HwError> {
    let light_board = config.light.controller;
    let wiring = config.plotter.wiring;
    move || -> Result<RigPosition, HwError> {
        if boards.is_empty() {
            // Real boards: render where they last reported
            // the carriages, lit as the LED was last commanded.
            duty.set(observer.light_duty());
            return observer.last_position().ok_or_else(|| {
                HwError::new(
                    ErrorKind::NotHomed,
                    "the simulated camera has no reported carriage position yet",
                )
            });
        }
        let snaps: Vec<_> = boards
            .iter()
            .map(|b| {
                // rig (work) coordinates: MPos minus the origin's offset
                let mut s = b.snapshot();
                for (m, w) in s.mpos_mm.iter_mut().zip(s.wco_mm) {
                    *m -= w;
                }
                s
            })
            .collect();
        if snaps.iter().any(|s| !s.connected) {
            return Err(HwError::new(
                ErrorKind::Disconnected,
                "the simulated board is disconnected",
            ));
        }
        duty.set(snaps[light_board.min(snaps.len() - 1)].led_duty);
        Ok(match wiring {
            Wiring::Single => RigPosition {
                camera_xy_mm: [snaps[0].mpos_mm[0], snaps[0].mpos_mm[1]],
                light_xy_mm: [snaps[0].mpos_mm[3], snaps[0].mpos_mm[4]],
            },
            Wiring::Two => RigPosition {
                camera_xy_mm: [snaps[0].mpos_mm[0], snaps[0].mpos_mm[1]],
                light_xy_mm: [snaps[1].mpos_mm[0], snaps[1].mpos_mm[1]],
            },
        })
    }
}

#[cfg(feature = "v4l2")]
fn open_v4l2(
    config: &RigConfig,
    device: &str,
    pixel_format: Option<&str>,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<Box<dyn Camera>, HwError> {
    use crate::hw::decode::PixelFormat;
    use crate::hw::v4l2::{V4l2Camera, V4l2Options};
    let mut options = V4l2Options {
        width: config.camera.intrinsics.width,
        height: config.camera.intrinsics.height,
        exposure_s: config.camera.exposure_s,
        gain: Some(config.camera.gain),
        interrupt,
        ..V4l2Options::default()
    };
    if let Some(f) = pixel_format {
        let mut code = [b' '; 4];
        for (c, b) in code.iter_mut().zip(f.bytes()) {
            *c = b;
        }
        let pf = PixelFormat::from_fourcc(code).ok_or_else(|| {
            HwError::config(format!(
                "{}: camera.pixel_format {f:?} is not one of GREY, Y16, YUYV, MJPG",
                config.path.display()
            ))
        })?;
        options.formats = vec![pf];
    }
    Ok(Box::new(V4l2Camera::open(device, options)?))
}

#[cfg(not(feature = "v4l2"))]
fn open_v4l2(
    _config: &RigConfig,
    device: &str,
    _pixel_format: Option<&str>,
    _interrupt: Option<Arc<AtomicBool>>,
) -> Result<Box<dyn Camera>, HwError> {
    Err(HwError::new(
        ErrorKind::Unsupported,
        format!(
            "camera {device}: this nbuv was built without V4L2 support; rebuild with `--features v4l2`"
        ),
    ))
}
