//! nbuv: The Next Best Underwater View.
//!
//! Plans camera and light poses that maximise the information gained about a
//! submerged surface's albedo, descatters frames with a single-scattering
//! image model and fuses the albedo over a mesh. See `README.md` and
//! `../shared/DESIGN.md`.
//!
//! This crate is the application: the rig file ([`config`]), the rig
//! assembled from it ([`rig`]), the scan ([`scan`]), calibration
//! ([`calibrate`]), reports ([`report`]), the scene file ([`scene_file`]) and
//! the command line ([`cli`], for the binary). The layers below are their
//! own crates, re-exported here under the names the application uses: the
//! model (`nbuv-model`: geometry, optics, render, estimate, plan, scenes,
//! file formats) and the hardware (`nbuv-hw`, as [`hw`]).

pub mod calibrate;
pub mod cli;
pub mod config;
pub mod export;
pub mod frames;
pub mod fuse;
pub mod journal;
pub mod logging;
pub mod report;
pub mod rig;
pub mod scan;
pub mod scene_file;
pub mod warnings;

pub use nbuv_hw as hw;
pub use nbuv_model::{
    clearance, estimate, geometry, io, limits, math, optics, plan, render, scenes,
};
