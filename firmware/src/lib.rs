//! Motion-controller firmware for the nbuv plotter rig.
//!
//! The core ([`machine::Firmware`]) is `#![no_std]` without allocation: all
//! pin access goes through embedded-hal 1.0 traits ([`machine::Pins`]), so a
//! board crate only binds pins, feeds received bytes, calls `tick` with the
//! time and sends what `drain_tx` returns. It speaks the GRBL 1.1h line
//! protocol with grblHAL's axis conventions (X Y Z A B), so the host works
//! the same with a stock GRBL / grblHAL board. See `firmware/README.md`.
//!
//! With the `std` feature, [`sim`] has simulated pins (steppers on rails
//! with limit switches, the LED); with `emulator`, [`emulator`] runs the core
//! on a pseudo-terminal.
#![no_std]
// Per-axis state lives in parallel fixed arrays indexed by axis.
#![allow(clippy::needless_range_loop)]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod buf;
pub mod gcode;
pub mod machine;
pub mod motion;
pub mod profile;

#[cfg(any(test, feature = "std"))]
pub mod sim;

#[cfg(feature = "emulator")]
pub mod emulator;

pub use machine::{Firmware, Pins, State, BANNER};
pub use profile::{AxisProfile, RigProfile, DEFAULT_AXES, DEFAULT_PROFILE, N_AXIS};

#[cfg(test)]
mod tests;
