//! `[plotter]`: the backend, the wiring of the carriages to boards, the
//! travel envelope, homing, feed and settle.

use serde::Deserialize;

use super::{named, FieldError};
use crate::hw::envelope::Envelope;
use crate::limits;

/// Fastest feed a rig file may ask for, mm/min (the boards' own `$110`-
/// `$113` limit it further when the rig connects).
pub const FEED_MAX_MM_PER_MIN: f64 = 1.0e5;
/// Longest settle after a move, s.
pub const SETTLE_MAX_S: f64 = 600.0;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlotter {
    #[serde(deserialize_with = "named")]
    backend: PlotterKind,
    #[serde(default)]
    ports: Vec<String>,
    #[serde(default = "default_baud")]
    baud: u32,
    #[serde(default, deserialize_with = "named")]
    wiring: Wiring,
    #[serde(default = "default_feed")]
    feed_mm_per_min: f64,
    #[serde(default = "default_true")]
    check_settings: bool,
    #[serde(default)]
    settle_s: f64,
    envelope: RawEnvelope,
    #[serde(default = "default_time_scale")]
    sim_time_scale: f64,
    #[serde(default, deserialize_with = "named")]
    homing: HomingKind,
    /// homing = "none": the rig coordinates of the camera and light
    /// carriages at the declared origin [default: the envelope's max corner].
    #[serde(default)]
    origin_camera_mm: Option<[f64; 2]>,
    #[serde(default)]
    origin_light_mm: Option<[f64; 2]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvelope {
    camera_x_mm: [f64; 2],
    camera_y_mm: [f64; 2],
    light_x_mm: [f64; 2],
    light_y_mm: [f64; 2],
}

fn default_baud() -> u32 {
    115_200
}
fn default_feed() -> f64 {
    3000.0
}
fn default_true() -> bool {
    true
}
fn default_time_scale() -> f64 {
    20.0
}

/// `plotter.backend` as written: which [`PlotterBackend`] it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PlotterKind {
    Sim,
    Grbl,
}

impl std::str::FromStr for PlotterKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sim" => Ok(PlotterKind::Sim),
            "grbl" => Ok(PlotterKind::Grbl),
            other => Err(format!(
                "unknown backend {other:?}: use \"sim\" or \"grbl\""
            )),
        }
    }
}

/// `plotter.homing` as written: which [`Homing`] it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum HomingKind {
    #[default]
    Switches,
    None,
}

impl std::str::FromStr for HomingKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "switches" => Ok(HomingKind::Switches),
            "none" => Ok(HomingKind::None),
            other => Err(format!("unknown homing {other:?}: use \"switches\" ($H on limit switches) or \"none\" (no switches: the origin is declared where the carriages stand)")),
        }
    }
}

/// Which plotter backend drives the carriages.
#[derive(Debug, Clone, PartialEq)]
pub enum PlotterBackend {
    /// The firmware emulator behind a pseudo-terminal (the real GRBL
    /// backend talks to it), `time_scale` emulated seconds per second.
    Sim { time_scale: f64 },
    /// Real GRBL / grblHAL boards on serial ports.
    Grbl { ports: Vec<String>, baud: u32 },
}

/// How the carriages are wired to controllers (`plotter.wiring`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wiring {
    /// One board: camera on X Y, light on A B.
    #[default]
    Single,
    /// Two stock 3-axis boards: camera on X Y of the first, light on X Y
    /// of the second.
    Two,
}

impl Wiring {
    /// Boards the wiring needs.
    pub fn boards(self) -> usize {
        match self {
            Wiring::Single => 1,
            Wiring::Two => 2,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Wiring::Single => "single",
            Wiring::Two => "two",
        }
    }
}

impl std::str::FromStr for Wiring {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "single" => Ok(Wiring::Single),
            "two" => Ok(Wiring::Two),
            other => Err(format!("unknown wiring {other:?}: use \"single\" (X Y A B on one board) or \"two\" (two boards)")),
        }
    }
}

/// How the position becomes known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Homing {
    /// `$H` on the boards' limit switches.
    Switches,
    /// No switches: the operator places the carriages at the origin and
    /// nbuv declares it there (`G10 L20 P1`); carriage mm at the origin.
    None {
        origin_camera_mm: [f64; 2],
        origin_light_mm: [f64; 2],
    },
}

/// The plotter.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotterConfig {
    pub backend: PlotterBackend,
    pub wiring: Wiring,
    /// Homing on switches, or a declared origin.
    pub homing: Homing,
    /// Travel envelope, machine coordinates (GRBL MPos), mm.
    pub envelope: Envelope,
    /// Feed of every move, mm/min.
    pub feed_mm_per_min: f64,
    /// Compare the boards' `$$` with the firmware profile after connecting.
    pub check_settings: bool,
    /// Wait after a move before capturing, s.
    pub settle_s: f64,
}

impl TryFrom<&RawPlotter> for PlotterConfig {
    type Error = FieldError;

    fn try_from(p: &RawPlotter) -> Result<Self, FieldError> {
        let backend = backend(p)?;
        let envelope = envelope(&p.envelope)?;
        Ok(PlotterConfig {
            backend,
            wiring: p.wiring,
            homing: homing(p, &envelope)?,
            envelope,
            feed_mm_per_min: limits::positive(p.feed_mm_per_min, FEED_MAX_MM_PER_MIN)
                .map_err(|m| FieldError::new("plotter.feed_mm_per_min", m))?,
            check_settings: p.check_settings,
            settle_s: limits::within(p.settle_s, 0.0, SETTLE_MAX_S)
                .map_err(|m| FieldError::new("plotter.settle_s", m))?,
        })
    }
}

/// The backend with its ports (one per board of the wiring) or time scale.
fn backend(p: &RawPlotter) -> Result<PlotterBackend, FieldError> {
    match p.backend {
        PlotterKind::Sim => Ok(PlotterBackend::Sim {
            time_scale: limits::positive(p.sim_time_scale, 1.0e4)
                .map_err(|m| FieldError::new("plotter.sim_time_scale", m))?,
        }),
        PlotterKind::Grbl => {
            if p.ports.is_empty() {
                return Err(FieldError::new(
                    "plotter.ports",
                    "the grbl backend needs the serial port(s), e.g. [\"/dev/ttyUSB0\"]",
                ));
            }
            let want = p.wiring.boards();
            if p.ports.len() != want {
                return Err(FieldError::new(
                    "plotter.ports",
                    format!(
                        "wiring {:?} needs {want} port(s), {} given",
                        p.wiring.name(),
                        p.ports.len()
                    ),
                ));
            }
            Ok(PlotterBackend::Grbl {
                ports: p.ports.clone(),
                baud: p.baud,
            })
        }
    }
}

fn envelope(e: &RawEnvelope) -> Result<Envelope, FieldError> {
    Envelope::new(
        [
            e.camera_x_mm[0],
            e.camera_y_mm[0],
            e.light_x_mm[0],
            e.light_y_mm[0],
        ],
        [
            e.camera_x_mm[1],
            e.camera_y_mm[1],
            e.light_x_mm[1],
            e.light_y_mm[1],
        ],
    )
    .map_err(|err| FieldError::new("plotter.envelope", err.to_string()))
}

/// Homing on switches, or the declared origin (inside the envelope).
fn homing(p: &RawPlotter, envelope: &Envelope) -> Result<Homing, FieldError> {
    match p.homing {
        HomingKind::Switches => {
            if p.origin_camera_mm.is_some() || p.origin_light_mm.is_some() {
                return Err(FieldError::new(
                    "plotter.origin_camera_mm",
                    "an origin is declared only with homing = \"none\"",
                ));
            }
            Ok(Homing::Switches)
        }
        HomingKind::None => {
            let corner = |i: usize| [envelope.max_mm[i], envelope.max_mm[i + 1]];
            let origin_camera_mm = p.origin_camera_mm.unwrap_or(corner(0));
            let origin_light_mm = p.origin_light_mm.unwrap_or(corner(2));
            for (name, o, i) in [
                ("plotter.origin_camera_mm", origin_camera_mm, 0),
                ("plotter.origin_light_mm", origin_light_mm, 2),
            ] {
                let inside = (0..2)
                    .all(|k| o[k] >= envelope.min_mm[i + k] && o[k] <= envelope.max_mm[i + k]);
                if !inside {
                    return Err(FieldError::new(
                        name,
                        format!("{o:?} is outside the envelope"),
                    ));
                }
            }
            Ok(Homing::None {
                origin_camera_mm,
                origin_light_mm,
            })
        }
    }
}
