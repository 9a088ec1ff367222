//! nbuv-hw: the rig's hardware (plotter, camera and light) behind small
//! traits, with the real backends and simulated ones.
//!
//! Each capability is one trait with `&mut self` methods and a blanket
//! implementation for `&mut T`, so a driver can be lent to code that takes
//! `impl Plotter` without giving it away:
//!
//! - [`Plotter`]: the XY plotter carrying the camera carriage and the light
//!   carriage (real: [`grbl::GrblPlotter`] over a serial port);
//! - [`Camera`]: frames as linear, black-subtracted `f32` (real: the V4L2
//!   backend behind the `v4l2` feature; simulated: [`sim::SimCamera`]);
//! - [`Light`]: the LED's PWM duty (real: the GRBL controller's spindle PWM,
//!   [`grbl::GrblLight`]; simulated: [`sim::SimLight`]).
//!
//! All failures are [`HwError`]s with an [`ErrorKind`]. No backend ever sends
//! a move outside its [`Envelope`]; [`EnvelopeLimited`] adds the same check
//! in front of any plotter. Physics, estimation and planning (`nbuv-model`)
//! never depend on this crate; it depends on the model only for the
//! simulated camera, which renders. The application's scan loop and CLI
//! join the two sides.

pub mod decode;
pub mod envelope;
pub mod error;
pub mod grbl;
pub mod sim;
#[cfg(feature = "v4l2")]
pub mod v4l2;

use std::time::SystemTime;

pub use envelope::{Envelope, EnvelopeLimited, LogicalAxis};
pub use error::{ErrorKind, HwError};

/// A requested position of the rig's carriages, mm in machine coordinates.
///
/// A carriage given as `None` stays where it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Camera carriage (x, y), mm.
    pub camera_xy_mm: Option<[f64; 2]>,
    /// Light carriage (x, y), mm.
    pub light_xy_mm: Option<[f64; 2]>,
    /// Feed rate of the move, mm/min; `None` moves at the rapid rate (G0).
    pub feed_mm_per_min: Option<f64>,
}

impl Target {
    /// Move both carriages at the rapid rate.
    pub fn both(camera_xy_mm: [f64; 2], light_xy_mm: [f64; 2]) -> Self {
        Target {
            camera_xy_mm: Some(camera_xy_mm),
            light_xy_mm: Some(light_xy_mm),
            feed_mm_per_min: None,
        }
    }

    /// Move the camera carriage only.
    pub fn camera(camera_xy_mm: [f64; 2]) -> Self {
        Target {
            camera_xy_mm: Some(camera_xy_mm),
            light_xy_mm: None,
            feed_mm_per_min: None,
        }
    }

    /// Move the light carriage only.
    pub fn light(light_xy_mm: [f64; 2]) -> Self {
        Target {
            camera_xy_mm: None,
            light_xy_mm: Some(light_xy_mm),
            feed_mm_per_min: None,
        }
    }

    /// The same target at a feed rate, mm/min.
    pub fn with_feed(mut self, feed_mm_per_min: f64) -> Self {
        self.feed_mm_per_min = Some(feed_mm_per_min);
        self
    }

    /// The requested coordinate of a logical axis, mm (`None`: not moved).
    pub fn axis_mm(&self, axis: LogicalAxis) -> Option<f64> {
        match axis {
            LogicalAxis::CameraX => self.camera_xy_mm.map(|p| p[0]),
            LogicalAxis::CameraY => self.camera_xy_mm.map(|p| p[1]),
            LogicalAxis::LightX => self.light_xy_mm.map(|p| p[0]),
            LogicalAxis::LightY => self.light_xy_mm.map(|p| p[1]),
        }
    }
}

/// Where the carriages are, as the controller reports it (machine
/// coordinates, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigPosition {
    /// Camera carriage (x, y), mm.
    pub camera_xy_mm: [f64; 2],
    /// Light carriage (x, y), mm.
    pub light_xy_mm: [f64; 2],
}

impl RigPosition {
    /// The coordinate of a logical axis, mm.
    pub fn axis_mm(&self, axis: LogicalAxis) -> f64 {
        match axis {
            LogicalAxis::CameraX => self.camera_xy_mm[0],
            LogicalAxis::CameraY => self.camera_xy_mm[1],
            LogicalAxis::LightX => self.light_xy_mm[0],
            LogicalAxis::LightY => self.light_xy_mm[1],
        }
    }
}

/// The motion controller's state, backend-independent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MachineState {
    /// Ready, not moving (also reported during a dwell).
    Idle,
    /// Executing motion.
    Run,
    /// Feed hold: `complete` once decelerated to a stop (`Hold:0`).
    Hold {
        /// `true` for `Hold:0` (stopped), `false` for `Hold:1` (decelerating).
        complete: bool,
    },
    /// Jogging.
    Jog,
    /// Alarm: motion locked until cleared.
    Alarm,
    /// Safety door open.
    Door,
    /// G-code check mode.
    Check,
    /// Homing cycle running.
    Home,
    /// Sleeping.
    Sleep,
}

/// A snapshot of the plotter for the operator.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotterStatus {
    /// State of each controller, in controller order.
    pub states: Vec<MachineState>,
    /// Reported position of the carriages, mm.
    pub position: RigPosition,
    /// Whether the machine position is known (homed since connect and not
    /// lost since).
    pub homed: bool,
    /// The fault that currently locks motion, if any (operator text).
    pub fault: Option<String>,
    /// The last line the controller acknowledged with `ok`, per controller.
    pub last_acknowledged: Vec<Option<String>>,
}

/// The XY plotter carrying the camera and light carriages.
///
/// Connecting and checking the controller is the constructor's job. Every
/// method is blocking and returns only when the controller has confirmed the
/// result. After any fault the plotter refuses motion until the fault is
/// cleared ([`Plotter::clear_alarm`] or [`Plotter::home`]); it never resumes
/// motion by itself.
pub trait Plotter {
    /// Run the homing cycle; afterwards the machine position is known.
    fn home(&mut self) -> Result<(), HwError>;
    /// Move to `target` and return once the move has finished and the
    /// controller is idle; returns the reported position.
    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError>;
    /// The reported machine position, mm.
    fn position(&mut self) -> Result<RigPosition, HwError>;
    /// State, position, homed flag and fault, freshly queried.
    fn status(&mut self) -> Result<PlotterStatus, HwError>;
    /// Stop now, keeping the position if the controller allows it (feed
    /// hold, then reset), and switch the light off. Motion is refused
    /// afterwards until cleared.
    fn safe_stop(&mut self) -> Result<(), HwError>;
    /// Clear a fault whose position is retained (e.g. a soft-limit alarm,
    /// an `error:N`). Faults that lose the position need [`Plotter::home`].
    fn clear_alarm(&mut self) -> Result<(), HwError>;
    /// The travel envelope every target is checked against.
    fn envelope(&self) -> &Envelope;
}

impl<T: Plotter + ?Sized> Plotter for &mut T {
    fn home(&mut self) -> Result<(), HwError> {
        T::home(self)
    }
    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError> {
        T::move_to(self, target)
    }
    fn position(&mut self) -> Result<RigPosition, HwError> {
        T::position(self)
    }
    fn status(&mut self) -> Result<PlotterStatus, HwError> {
        T::status(self)
    }
    fn safe_stop(&mut self) -> Result<(), HwError> {
        T::safe_stop(self)
    }
    fn clear_alarm(&mut self) -> Result<(), HwError> {
        T::clear_alarm(self)
    }
    fn envelope(&self) -> &Envelope {
        T::envelope(self)
    }
}

/// One captured (possibly averaged) frame in linear units.
#[derive(Debug, Clone, PartialEq)]
pub struct CapturedFrame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row-major pixel values, row 0 at the top: linear, black-level
    /// subtracted, in DN of the sensor's native scale (or e- where the
    /// backend knows the gain, as the simulated camera does).
    pub data: Vec<f32>,
    /// Exposure time of each frame, s.
    pub exposure_s: f64,
    /// Analogue gain in the device's units.
    pub gain: f64,
    /// Number of frames averaged into `data`.
    pub frames_averaged: usize,
    /// Wall-clock time of the capture.
    pub timestamp: SystemTime,
}

/// A camera delivering linear frames.
pub trait Camera {
    /// Capture `n_average` (at least 1) fresh frames, taken after this call
    /// started, and return their mean.
    fn capture(&mut self, n_average: usize) -> Result<CapturedFrame, HwError>;
    /// Set the exposure time, s (manual exposure).
    fn set_exposure_s(&mut self, exposure_s: f64) -> Result<(), HwError>;
    /// Set the analogue gain in the device's units (manual gain).
    fn set_gain(&mut self, gain: f64) -> Result<(), HwError>;
    /// Restart the noise of a simulated camera from `seed`, so that a run
    /// resumed after an interruption sees the same frames as an
    /// uninterrupted one. Real cameras ignore it.
    fn reseed(&mut self, _seed: u64) {}
}

impl<T: Camera + ?Sized> Camera for &mut T {
    fn capture(&mut self, n_average: usize) -> Result<CapturedFrame, HwError> {
        T::capture(self, n_average)
    }
    fn set_exposure_s(&mut self, exposure_s: f64) -> Result<(), HwError> {
        T::set_exposure_s(self, exposure_s)
    }
    fn set_gain(&mut self, gain: f64) -> Result<(), HwError> {
        T::set_gain(self, gain)
    }
    fn reseed(&mut self, seed: u64) {
        T::reseed(self, seed)
    }
}

/// The dimmable light (LED).
pub trait Light {
    /// Set the PWM duty, 0 (off) ..= 1 (full). Values outside are refused.
    fn set_duty(&mut self, duty: f64) -> Result<(), HwError>;
    /// Switch the light off.
    fn off(&mut self) -> Result<(), HwError>;
}

impl<T: Light + ?Sized> Light for &mut T {
    fn set_duty(&mut self, duty: f64) -> Result<(), HwError> {
        T::set_duty(self, duty)
    }
    fn off(&mut self) -> Result<(), HwError> {
        T::off(self)
    }
}

/// Check a duty value for [`Light::set_duty`]: finite and in 0..=1.
pub fn check_duty(duty: f64) -> Result<f64, HwError> {
    if duty.is_finite() && (0.0..=1.0).contains(&duty) {
        Ok(duty)
    } else {
        Err(HwError::new(
            ErrorKind::OutOfLimits,
            format!("light duty {duty} is outside 0..=1"),
        ))
    }
}
