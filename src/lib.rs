//! nbuv: The Next Best Underwater View.
//!
//! Plans camera and light poses that maximise the information gained about a
//! submerged surface's albedo, descatters frames with a single-scattering
//! image model and fuses the albedo over a mesh. See `README.md` and
//! `../shared/DESIGN.md`.

pub mod calibrate;
pub mod cli;
pub mod cli_calibrate;
pub mod cli_rig;
mod cli_scan;
mod cli_simulate;
pub mod config;
pub mod estimate;
pub mod geometry;
pub mod hw;
pub mod io;
pub mod math;
pub mod optics;
pub mod plan;
pub mod render;
pub mod report;
pub mod rig;
pub mod scan;
pub mod scene_file;
pub mod scenes;
