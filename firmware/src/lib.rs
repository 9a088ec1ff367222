//! Motion-controller firmware for the nbuv plotter rig.
//!
//! The core ([`machine::Firmware`]) is `#![no_std]` without allocation: all
//! pin access goes through embedded-hal 1.0 traits ([`machine::Pins`]), so a
//! board crate only binds pins, feeds received bytes, calls `tick` with the
//! time and sends what `drain_tx` returns. It speaks the GRBL 1.1h line
//! protocol with grblHAL's axis conventions (X Y Z A B), so the host works
//! the same with a stock GRBL / grblHAL board. See `firmware/README.md`.
//!
//! The simulated pins (steppers on rails with limit switches, the LED) and
//! the pseudo-terminal emulator live in the `nbuv-emulator` crate
//! (`crates/nbuv-emulator`), which depends on this one; this crate has no
//! std feature.
#![no_std]
// Per-axis state lives in parallel fixed arrays indexed by axis.
#![allow(clippy::needless_range_loop)]

#[cfg(test)]
extern crate std;

pub mod buf;
pub mod gcode;
pub mod machine;
pub mod motion;
pub mod profile;

pub use machine::{Firmware, Pins, State, BANNER};
pub use profile::{
    AxisProfile, RigProfile, DEFAULT_AXES, DEFAULT_PROFILE, NO_SWITCHES_PROFILE, N_AXIS,
    STOCK_GRBL_1_1H_PROFILE,
};
