//! The GRBL 1.1 / grblHAL backend: the plotter over a serial port.
//!
//! - [`protocol`]: pure parsers of every line the controller sends;
//! - [`codes`]: meanings of `error:N` / `ALARM:N`;
//! - [`transport`]: the byte link ([`SerialTransport`] or a test double);
//! - [`GrblPlotter`] / [`GrblLight`]: the [`crate::Plotter`] and
//!   [`crate::Light`] on one or two controllers;
//! - [`fake`]: a scripted controller speaking exact GRBL 1.1h text, for tests.

pub mod board_limits;
pub mod codes;
pub mod fake;
pub mod homing;
mod link;
mod plotter;
pub mod protocol;
pub mod transport;

pub use link::TRANSCRIPT_TARGET;
pub use plotter::{
    AxisMap, AxisRef, GrblLight, GrblObserver, GrblOptions, GrblPlotter, LightChannel, PortSpec,
    SettingsProfile, GRBL_AXIS_ORDER,
};
pub use transport::{SerialTransport, Transport};

#[cfg(test)]
mod pty_tests;
#[cfg(test)]
mod tests;
