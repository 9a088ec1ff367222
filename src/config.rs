//! `rig.toml`: what the rig is. Raw serde structs (unknown fields refused)
//! are checked into a [`RigConfig`]; every error names the file and the
//! field. Relative paths are resolved against the file's folder.
//!
//! The file describes the plotter (backend `sim` or `grbl`, ports, axis
//! wiring, travel envelope), how carriage positions map to world poses,
//! the camera (backend `sim` or `v4l2`, intrinsics, exposure), the LED,
//! the calibration files and the white-sheet states, and the simulated
//! rig's true medium and sensor (`[sim]`). See the commented `rig.toml`.

mod clearance;

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use clearance::ClearanceConfig;

use crate::calibrate::medium::Sheet;
use crate::fuse::PixelMask;
use crate::geometry::{Intrinsics, SpotLight};
use crate::hw::envelope::Envelope;
use crate::hw::sim::{SimPhysics, SimRigGeometry};
use crate::limits;
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};

/// A `rig.toml` that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
}

// ---------------------------------------------------------------- raw ----

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRig {
    rig: RawMeta,
    plotter: RawPlotter,
    geometry: RawGeometry,
    camera: RawCamera,
    light: RawLight,
    #[serde(default)]
    calibration: RawCalibration,
    scan: Option<RawScan>,
    sim: Option<RawSim>,
    clearance: Option<clearance::RawClearance>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScan {
    surface: Option<String>,
    mesh: Option<String>,
    #[serde(default = "default_mesh_albedo")]
    mesh_albedo: f64,
    altitude_m: f64,
    camera_path_mm: Vec<[f64; 2]>,
    initial_light_offset_mm: [f64; 2],
    fixed_light_offset_mm: [f64; 2],
    candidate_radii_mm: Vec<f64>,
    #[serde(default = "default_azimuths")]
    candidate_azimuths: usize,
    /// Pixels left out of the fusion: "none" or "ambient-only".
    mask: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeta {
    name: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlotter {
    backend: String,
    #[serde(default)]
    ports: Vec<String>,
    #[serde(default = "default_baud")]
    baud: u32,
    /// "single" (one board: X Y camera, A B light) or "two" (two boards).
    #[serde(default = "default_wiring")]
    wiring: String,
    #[serde(default = "default_feed")]
    feed_mm_per_min: f64,
    #[serde(default = "default_true")]
    check_settings: bool,
    #[serde(default)]
    settle_s: f64,
    envelope: RawEnvelope,
    #[serde(default = "default_time_scale")]
    sim_time_scale: f64,
    /// "switches" ($H on limit switches) or "none" (the origin is declared).
    #[serde(default = "default_homing")]
    homing: String,
    /// homing = "none": the rig coordinates of the camera and light
    /// carriages at the declared origin [default: the envelope's max corner].
    #[serde(default)]
    origin_camera_mm: Option<[f64; 2]>,
    #[serde(default)]
    origin_light_mm: Option<[f64; 2]>,
}

fn default_homing() -> String {
    "switches".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvelope {
    camera_x_mm: [f64; 2],
    camera_y_mm: [f64; 2],
    light_x_mm: [f64; 2],
    light_y_mm: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGeometry {
    camera_origin_m: [f64; 3],
    light_origin_m: [f64; 3],
    #[serde(default = "down")]
    camera_direction: [f64; 3],
    #[serde(default = "north")]
    camera_up: [f64; 3],
    #[serde(default = "down")]
    light_direction: [f64; 3],
    light_half_angle_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    backend: String,
    device: Option<String>,
    pixel_format: Option<String>,
    intrinsics: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    hfov_deg: Option<f64>,
    exposure_s: f64,
    #[serde(default = "one")]
    gain: f64,
    #[serde(default = "one_u")]
    frames_averaged: usize,
    #[serde(default = "default_stale")]
    drop_stale_frames: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLight {
    #[serde(default = "one")]
    duty: f64,
    s_max: Option<f64>,
    #[serde(default)]
    controller: usize,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCalibration {
    sensor: Option<String>,
    medium: Option<String>,
    sheet: Option<RawSheet>,
    #[serde(default)]
    ptc_exposures_s: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSheet {
    center_m: [f64; 3],
    half_size_m: [f64; 2],
    albedo: f64,
    #[serde(default = "one_u")]
    frames_averaged: usize,
    states: Vec<RawState>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawState {
    camera_mm: [f64; 2],
    light_mm: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSim {
    scene: String,
    beta_per_m: f64,
    g: f64,
    #[serde(default = "one")]
    omega: f64,
    c0: f64,
    #[serde(default)]
    sensor: Sensor,
    #[serde(default = "one_u64")]
    seed: u64,
    /// "model" (default) or "full" (the path tracer).
    physics: Option<String>,
    /// Path tracer samples per pixel (with `physics = "full"`).
    spp: Option<usize>,
}

fn default_mesh_albedo() -> f64 {
    0.5
}
fn default_azimuths() -> usize {
    8
}
fn default_baud() -> u32 {
    115_200
}
fn default_wiring() -> String {
    "single".into()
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
fn down() -> [f64; 3] {
    [0.0, 0.0, -1.0]
}
fn north() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}
fn one() -> f64 {
    1.0
}
fn one_u() -> usize {
    1
}
fn one_u64() -> u64 {
    1
}
fn default_stale() -> usize {
    2
}

/// Intrinsics from `calibration/intrinsics.toml` (written by `nbuv
/// calibrate intrinsics`) or an OpenCV / ROS YAML file.
pub fn load_intrinsics_any(path: &Path) -> Result<Intrinsics, String> {
    if path.extension().is_some_and(|e| e == "toml") {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        #[derive(Deserialize)]
        struct File {
            intrinsics: Intrinsics,
        }
        toml::from_str::<File>(&text)
            .map(|f| f.intrinsics)
            .map_err(|e| format!("{}: {e}", path.display()))
    } else {
        crate::geometry::load_intrinsics(path).map_err(|e| e.to_string())
    }
}

// ---------------------------------------------------------- validated ----

/// Which plotter backend drives the carriages.
#[derive(Debug, Clone, PartialEq)]
pub enum PlotterBackend {
    /// The firmware emulator behind a pseudo-terminal (the real GRBL
    /// backend talks to it), `time_scale` emulated seconds per second.
    Sim { time_scale: f64 },
    /// Real GRBL / grblHAL boards on serial ports.
    Grbl { ports: Vec<String>, baud: u32 },
}

/// How the carriages are wired to controllers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wiring {
    /// One board: camera on X Y, light on A B.
    Single,
    /// Two stock 3-axis boards: camera on X Y of the first, light on X Y
    /// of the second.
    Two,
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

/// Which camera captures frames.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraBackend {
    /// Renders the scene at the reported carriage positions.
    Sim,
    /// A V4L2 device (cargo feature `v4l2`).
    V4l2 {
        device: String,
        pixel_format: Option<String>,
    },
}

/// The camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    pub backend: CameraBackend,
    pub intrinsics: Intrinsics,
    /// Exposure time, s.
    pub exposure_s: f64,
    /// Analogue gain (1 = the sensor's base gain).
    pub gain: f64,
    /// Frames averaged per capture.
    pub frames_averaged: usize,
    /// Frames dropped after a move (stale buffers).
    pub drop_stale_frames: usize,
}

/// The LED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightConfig {
    /// Duty used for captures, 0..=1.
    pub duty: f64,
    /// `S` value of full duty (`None`: the controller's `$30`).
    pub s_max: Option<f64>,
    /// Controller whose PWM drives the LED.
    pub controller: usize,
}

/// One white-sheet calibration state: carriage positions, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SheetState {
    pub camera_mm: [f64; 2],
    pub light_mm: [f64; 2],
}

/// The white sheet and where to look at it.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetConfig {
    pub sheet: Sheet,
    pub states: Vec<SheetState>,
    pub frames_averaged: usize,
}

/// Calibration files and procedures.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    /// Sensor calibration (photon transfer), read and written.
    pub sensor: PathBuf,
    /// Medium calibration (white sheet), read and written.
    pub medium: PathBuf,
    pub sheet: Option<SheetConfig>,
    /// Exposure ladder of the photon transfer curve, s.
    pub ptc_exposures_s: Vec<f64>,
}

/// What the scan models the tank's contents with.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanSurface {
    /// A built-in scene (`hills`, `cube`, `tank`), with its ground-truth
    /// albedo.
    Builtin(String),
    /// A mesh file (OBJ, PLY or STL; world frame, metres). Its albedo is
    /// unknown: `albedo` is only the value stored with it.
    File { path: PathBuf, albedo: f64 },
}

/// The scan (`[scan]`): the mesh, the camera's path and the light states.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanConfig {
    pub surface: ScanSurface,
    /// Camera height above the surface's base level, m: sets the texture
    /// resolution R_min (the nadir pixel footprint at this range).
    pub altitude_m: f64,
    /// Camera carriage stops, machine mm (GRBL MPos); the first is v(0).
    pub camera_path_mm: Vec<[f64; 2]>,
    /// Light minus camera position (world x, y) at v(0), mm.
    pub initial_light_offset_mm: [f64; 2],
    /// Light minus camera position (world x, y) of the fixed baseline, mm.
    pub fixed_light_offset_mm: [f64; 2],
    /// Radii of the rings of candidate light positions around the camera,
    /// mm; `candidate_azimuths` positions per ring (default 8: 5 radii give
    /// the rig's 40 states). Candidates outside the envelope are dropped.
    pub candidate_radii_mm: Vec<f64>,
    pub candidate_azimuths: usize,
    /// Pixels left out of the fusion besides saturated ones.
    pub mask: PixelMask,
}

impl ScanConfig {
    /// Machine position (mm) of the light carriage for the camera at
    /// `camera_mm` and the light `offset_mm` beside it (world x, y).
    pub fn light_mm_for(
        geometry: &SimRigGeometry,
        camera_mm: [f64; 2],
        offset_mm: [f64; 2],
    ) -> [f64; 2] {
        let d = (geometry.camera_origin_m - geometry.light_origin_m) * 1e3;
        [
            camera_mm[0] + offset_mm[0] + d.x,
            camera_mm[1] + offset_mm[1] + d.y,
        ]
    }
}

/// The truth of the simulated rig.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Built-in scene in the tank (`hills`, `cube`, `tank`).
    pub scene: String,
    pub medium: Medium,
    /// True LED intensity at full duty and the configured exposure,
    /// e- m^2/sr (see [`SpotLight::c0`]).
    pub c0: f64,
    pub sensor: Sensor,
    pub seed: u64,
    /// What the simulated camera renders with.
    pub physics: SimPhysics,
}

/// A validated `rig.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    /// The file it came from.
    pub path: PathBuf,
    pub name: String,
    pub plotter: PlotterConfig,
    pub camera: CameraConfig,
    pub light: LightConfig,
    /// Carriage positions to world poses.
    pub geometry: SimRigGeometry,
    pub calibration: CalibrationConfig,
    /// The scan; `None` if the file has no `[scan]` section.
    pub scan: Option<ScanConfig>,
    pub sim: Option<SimConfig>,
    /// The housings and the clearance their moves keep; `None` if the
    /// file has no `[clearance]` section (nothing is checked).
    pub clearance: Option<ClearanceConfig>,
}

/// Fastest feed a rig file may ask for, mm/min (the boards' own `$110`-
/// `$113` limit it further when the rig connects).
pub const FEED_MAX_MM_PER_MIN: f64 = 1.0e5;
/// Longest settle after a move, s.
pub const SETTLE_MAX_S: f64 = 600.0;
/// Most camera stops in a scan path.
pub const CAMERA_STOPS_MAX: usize = 10_000;
/// Most candidate azimuths per ring (one per degree).
pub const CANDIDATE_AZIMUTHS_MAX: usize = 360;

impl RigConfig {
    /// Read and check `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<RigConfig, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Check the text of a rig file; `path` names it in errors and anchors
    /// relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<RigConfig, ConfigError> {
        let raw: RawRig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let resolve = |p: &str| -> PathBuf {
            let p = PathBuf::from(p);
            if p.is_absolute() {
                p
            } else {
                base.join(p)
            }
        };
        let field = |f: &str, m: String| ConfigError::Field {
            path: path.to_path_buf(),
            field: f.to_string(),
            message: m,
        };
        // a positive number up to `max` (a sensible physical range)
        let pos_max = |f: &str, v: f64, max: f64| -> Result<f64, ConfigError> {
            limits::positive(v, max).map_err(|m| field(f, m))
        };

        // plotter
        let p = &raw.plotter;
        let backend = match p.backend.as_str() {
            "sim" => PlotterBackend::Sim {
                time_scale: pos_max("plotter.sim_time_scale", p.sim_time_scale, 1.0e4)?,
            },
            "grbl" => {
                if p.ports.is_empty() {
                    return Err(field(
                        "plotter.ports",
                        "the grbl backend needs the serial port(s), e.g. [\"/dev/ttyUSB0\"]".into(),
                    ));
                }
                PlotterBackend::Grbl {
                    ports: p.ports.clone(),
                    baud: p.baud,
                }
            }
            other => {
                return Err(field(
                    "plotter.backend",
                    format!("unknown backend {other:?}: use \"sim\" or \"grbl\""),
                ))
            }
        };
        let wiring = match p.wiring.as_str() {
            "single" => Wiring::Single,
            "two" => Wiring::Two,
            other => {
                return Err(field(
                    "plotter.wiring",
                    format!("unknown wiring {other:?}: use \"single\" (X Y A B on one board) or \"two\" (two boards)"),
                ))
            }
        };
        if let PlotterBackend::Grbl { ports, .. } = &backend {
            let want = if wiring == Wiring::Single { 1 } else { 2 };
            if ports.len() != want {
                return Err(field(
                    "plotter.ports",
                    format!(
                        "wiring {:?} needs {want} port(s), {} given",
                        p.wiring,
                        ports.len()
                    ),
                ));
            }
        }
        let e = &p.envelope;
        let envelope = Envelope::new(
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
        .map_err(|err| field("plotter.envelope", err.to_string()))?;
        let homing = match p.homing.as_str() {
            "switches" => {
                if p.origin_camera_mm.is_some() || p.origin_light_mm.is_some() {
                    return Err(field(
                        "plotter.origin_camera_mm",
                        "an origin is declared only with homing = \"none\"".into(),
                    ));
                }
                Homing::Switches
            }
            "none" => {
                let corner = |i: usize| [envelope.max_mm[i], envelope.max_mm[i + 1]];
                let origin_camera_mm = p.origin_camera_mm.unwrap_or(corner(0));
                let origin_light_mm = p.origin_light_mm.unwrap_or(corner(2));
                for (name, o, i) in [
                    ("plotter.origin_camera_mm", origin_camera_mm, 0),
                    ("plotter.origin_light_mm", origin_light_mm, 2),
                ] {
                    let inside = (0..2).all(|k| {
                        o[k] >= envelope.min_mm[i + k] && o[k] <= envelope.max_mm[i + k]
                    });
                    if !inside {
                        return Err(field(
                            name,
                            format!("{o:?} is outside the envelope"),
                        ));
                    }
                }
                Homing::None {
                    origin_camera_mm,
                    origin_light_mm,
                }
            }
            other => {
                return Err(field(
                    "plotter.homing",
                    format!("unknown homing {other:?}: use \"switches\" ($H on limit switches) or \"none\" (no switches: the origin is declared where the carriages stand)"),
                ))
            }
        };
        let plotter = PlotterConfig {
            backend,
            wiring,
            homing,
            envelope,
            feed_mm_per_min: pos_max(
                "plotter.feed_mm_per_min",
                p.feed_mm_per_min,
                FEED_MAX_MM_PER_MIN,
            )?,
            check_settings: p.check_settings,
            settle_s: limits::within(p.settle_s, 0.0, SETTLE_MAX_S)
                .map_err(|m| field("plotter.settle_s", m))?,
        };

        // camera
        let c = &raw.camera;
        let intrinsics = match (&c.intrinsics, c.width, c.height, c.hfov_deg) {
            (Some(file), ..) => {
                let f = resolve(file);
                let k = load_intrinsics_any(&f).map_err(|m| field("camera.intrinsics", m))?;
                k.validate().map_err(|m| {
                    field("camera.intrinsics", format!("{}: {m}", f.display()))
                })?;
                k
            }
            (None, Some(w), Some(h), Some(fov)) => {
                if !(fov > 1.0 && fov < 179.0) {
                    return Err(field(
                        "camera.hfov_deg",
                        format!("must be in (1, 179), got {fov}"),
                    ));
                }
                Intrinsics::from_hfov(w, h, fov.to_radians())
            }
            _ => {
                return Err(field(
                    "camera",
                    "give either `intrinsics` (an OpenCV or ROS YAML file) or `width`, `height` and `hfov_deg`".into(),
                ))
            }
        };
        intrinsics
            .validate()
            .map_err(|m| field("camera.intrinsics", m))?;
        let cam_backend = match c.backend.as_str() {
            "sim" => CameraBackend::Sim,
            "v4l2" => CameraBackend::V4l2 {
                device: c.device.clone().ok_or_else(|| {
                    field(
                        "camera.device",
                        "the v4l2 backend needs a device, e.g. \"/dev/video0\"".into(),
                    )
                })?,
                pixel_format: c.pixel_format.clone(),
            },
            other => {
                return Err(field(
                    "camera.backend",
                    format!("unknown backend {other:?}: use \"sim\" or \"v4l2\""),
                ))
            }
        };
        if !(1..=limits::FRAMES_AVERAGED_MAX).contains(&c.frames_averaged) {
            return Err(field(
                "camera.frames_averaged",
                format!(
                    "must be 1 to {}, got {}",
                    limits::FRAMES_AVERAGED_MAX,
                    c.frames_averaged
                ),
            ));
        }
        let camera = CameraConfig {
            backend: cam_backend,
            intrinsics,
            exposure_s: pos_max("camera.exposure_s", c.exposure_s, limits::EXPOSURE_MAX_S)?,
            gain: pos_max("camera.gain", c.gain, 1.0e6)?,
            frames_averaged: c.frames_averaged,
            drop_stale_frames: c.drop_stale_frames,
        };

        // light
        let l = &raw.light;
        if !(l.duty.is_finite() && l.duty > 0.0 && l.duty <= 1.0) {
            return Err(field(
                "light.duty",
                format!("must be in (0, 1], got {}", l.duty),
            ));
        }
        let n_boards = if plotter.wiring == Wiring::Single {
            1
        } else {
            2
        };
        if l.controller >= n_boards {
            return Err(field(
                "light.controller",
                format!(
                    "controller {} does not exist ({n_boards} board(s))",
                    l.controller
                ),
            ));
        }
        if let Some(s) = l.s_max {
            pos_max("light.s_max", s, 1.0e6)?;
        }
        let light = LightConfig {
            duty: l.duty,
            s_max: l.s_max,
            controller: l.controller,
        };

        // geometry
        let g = &raw.geometry;
        let unit = |f: &str, v: [f64; 3]| -> Result<Vec3, ConfigError> {
            let v = Vec3::from_array(v);
            let n = v.norm();
            if n.is_finite() && n > 0.0 {
                Ok(v / n)
            } else {
                Err(field(f, "must be a non-zero direction".into()))
            }
        };
        let point = |f: &str, v: [f64; 3]| -> Result<Vec3, ConfigError> {
            limits::point_m(v)
                .map(Vec3::from_array)
                .map_err(|m| field(f, m))
        };
        let half = g.light_half_angle_deg;
        if !(half > 0.0 && half.to_radians() <= SpotLight::MAX_HALF_ANGLE_RAD) {
            return Err(field(
                "geometry.light_half_angle_deg",
                format!("must be in (0, 80], got {half}"),
            ));
        }
        let geometry = SimRigGeometry {
            camera_origin_m: point("geometry.camera_origin_m", g.camera_origin_m)?,
            light_origin_m: point("geometry.light_origin_m", g.light_origin_m)?,
            camera_direction: unit("geometry.camera_direction", g.camera_direction)?,
            camera_up: unit("geometry.camera_up", g.camera_up)?,
            light_direction: unit("geometry.light_direction", g.light_direction)?,
            intrinsics,
            light_half_angle_rad: half.to_radians(),
            light_c0_full: raw.sim.as_ref().map_or(1.0, |s| s.c0),
            reference_exposure_s: camera.exposure_s,
        };
        if geometry.camera_direction.cross(geometry.camera_up).norm() < 1e-6 {
            return Err(field(
                "geometry.camera_up",
                "must not be parallel to camera_direction".into(),
            ));
        }

        // calibration
        let cal = &raw.calibration;
        let sheet = match &cal.sheet {
            None => None,
            Some(s) => {
                if !(s.albedo > 0.0 && s.albedo <= 1.5) {
                    return Err(field(
                        "calibration.sheet.albedo",
                        format!("must be in (0, 1.5], got {}", s.albedo),
                    ));
                }
                for v in s.half_size_m {
                    limits::size_m(v).map_err(|m| field("calibration.sheet.half_size_m", m))?;
                }
                limits::point_m(s.center_m).map_err(|m| field("calibration.sheet.center_m", m))?;
                if s.frames_averaged > limits::FRAMES_AVERAGED_MAX {
                    return Err(field(
                        "calibration.sheet.frames_averaged",
                        format!(
                            "must be at most {}, got {}",
                            limits::FRAMES_AVERAGED_MAX,
                            s.frames_averaged
                        ),
                    ));
                }
                if s.states.is_empty() {
                    return Err(field(
                        "calibration.sheet.states",
                        "list at least one camera/light state (several baselines condition the fit)".into(),
                    ));
                }
                let mut states = Vec::new();
                for (k, st) in s.states.iter().enumerate() {
                    let t = crate::hw::Target::both(st.camera_mm, st.light_mm);
                    envelope.check(&t).map_err(|err| {
                        field(&format!("calibration.sheet.states[{k}]"), err.to_string())
                    })?;
                    states.push(SheetState {
                        camera_mm: st.camera_mm,
                        light_mm: st.light_mm,
                    });
                }
                Some(SheetConfig {
                    sheet: Sheet {
                        center_m: s.center_m,
                        half_size_m: s.half_size_m,
                        albedo: s.albedo,
                    },
                    states,
                    frames_averaged: s.frames_averaged.max(1),
                })
            }
        };
        for (k, &t) in cal.ptc_exposures_s.iter().enumerate() {
            pos_max(
                &format!("calibration.ptc_exposures_s[{k}]"),
                t,
                limits::EXPOSURE_MAX_S,
            )?;
        }
        let calibration = CalibrationConfig {
            sensor: resolve(cal.sensor.as_deref().unwrap_or("calibration/sensor.toml")),
            medium: resolve(cal.medium.as_deref().unwrap_or("calibration/medium.toml")),
            sheet,
            ptc_exposures_s: cal.ptc_exposures_s.clone(),
        };

        // sim
        let sim = match &raw.sim {
            None => None,
            Some(s) => {
                if !crate::scenes::BUILTIN_NAMES.contains(&s.scene.as_str()) {
                    return Err(field(
                        "sim.scene",
                        format!(
                            "unknown scene {:?}: use one of {:?}",
                            s.scene,
                            crate::scenes::BUILTIN_NAMES
                        ),
                    ));
                }
                let medium = Medium {
                    beta_per_m: s.beta_per_m,
                    g: s.g,
                    omega: s.omega,
                };
                medium.validate().map_err(|m| field("sim", m))?;
                s.sensor.validate().map_err(|m| field("sim.sensor", m))?;
                Some(SimConfig {
                    scene: s.scene.clone(),
                    medium,
                    c0: pos_max("sim.c0", s.c0, limits::C0_MAX)?,
                    sensor: s.sensor,
                    seed: s.seed,
                    physics: sim_physics(s.physics.as_deref(), s.spp, s.seed)
                        .map_err(|(f, m)| field(f, m))?,
                })
            }
        };
        // scan
        let scan = match &raw.scan {
            None => None,
            Some(s) => {
                let surface = match (&s.surface, &s.mesh) {
                    (Some(name), None) => {
                        if !crate::scenes::BUILTIN_NAMES.contains(&name.as_str()) {
                            return Err(field(
                                "scan.surface",
                                format!(
                                    "unknown scene {name:?}: use one of {:?}, or give `mesh` (a file)",
                                    crate::scenes::BUILTIN_NAMES
                                ),
                            ));
                        }
                        ScanSurface::Builtin(name.clone())
                    }
                    (None, Some(file)) => {
                        if !(s.mesh_albedo > 0.0 && s.mesh_albedo <= 1.0) {
                            return Err(field(
                                "scan.mesh_albedo",
                                format!("must be in (0, 1], got {}", s.mesh_albedo),
                            ));
                        }
                        ScanSurface::File {
                            path: resolve(file),
                            albedo: s.mesh_albedo,
                        }
                    }
                    _ => return Err(field(
                        "scan",
                        "give exactly one of `surface` (a built-in scene) and `mesh` (a mesh file)"
                            .into(),
                    )),
                };
                let altitude_m = pos_max("scan.altitude_m", s.altitude_m, limits::LENGTH_MAX_M)?;
                if s.camera_path_mm.len() > CAMERA_STOPS_MAX {
                    return Err(field(
                        "scan.camera_path_mm",
                        format!(
                            "{} stops: at most {CAMERA_STOPS_MAX}",
                            s.camera_path_mm.len()
                        ),
                    ));
                }
                if s.camera_path_mm.is_empty() {
                    return Err(field(
                        "scan.camera_path_mm",
                        "list at least one camera stop (the first is v(0))".into(),
                    ));
                }
                for (k, &c) in s.camera_path_mm.iter().enumerate() {
                    let f = format!("scan.camera_path_mm[{k}]");
                    envelope
                        .check(&crate::hw::Target::camera(c))
                        .map_err(|err| field(&f, err.to_string()))?;
                    for (name, off) in [
                        ("initial_light_offset_mm", s.initial_light_offset_mm),
                        ("fixed_light_offset_mm", s.fixed_light_offset_mm),
                    ] {
                        if name == "initial_light_offset_mm" && k > 0 {
                            continue;
                        }
                        let l = ScanConfig::light_mm_for(&geometry, c, off);
                        envelope
                            .check(&crate::hw::Target::both(c, l))
                            .map_err(|err| {
                                field(
                                    &format!("scan.{name}"),
                                    format!("with the camera at stop {k} {c:?} mm: {err}"),
                                )
                            })?;
                    }
                }
                if s.candidate_radii_mm.is_empty()
                    || s.candidate_radii_mm
                        .iter()
                        .any(|r| !(r.is_finite() && *r > 0.0 && *r <= 1.0e6))
                    || s.candidate_radii_mm.len() > 1000
                {
                    return Err(field(
                        "scan.candidate_radii_mm",
                        "list 1 to 1000 positive radii, each at most 1e6 mm".into(),
                    ));
                }
                if !(1..=CANDIDATE_AZIMUTHS_MAX).contains(&s.candidate_azimuths) {
                    return Err(field(
                        "scan.candidate_azimuths",
                        format!(
                            "must be 1 to {CANDIDATE_AZIMUTHS_MAX}, got {}",
                            s.candidate_azimuths
                        ),
                    ));
                }
                Some(ScanConfig {
                    surface,
                    altitude_m,
                    camera_path_mm: s.camera_path_mm.clone(),
                    initial_light_offset_mm: s.initial_light_offset_mm,
                    fixed_light_offset_mm: s.fixed_light_offset_mm,
                    candidate_radii_mm: s.candidate_radii_mm.clone(),
                    candidate_azimuths: s.candidate_azimuths,
                    mask: match s.mask.as_deref() {
                        None => PixelMask::None,
                        Some(m) => m.parse().map_err(|e: String| field("scan.mask", e))?,
                    },
                })
            }
        };
        let needs_sim = matches!(plotter.backend, PlotterBackend::Sim { .. })
            || matches!(camera.backend, CameraBackend::Sim);
        if needs_sim && sim.is_none() {
            return Err(field(
                "sim",
                "a simulated plotter or camera needs the [sim] section (scene, medium, c0, sensor)"
                    .into(),
            ));
        }
        let clearance = match &raw.clearance {
            None => None,
            Some(c) => Some(clearance::check(c).map_err(|(f, m)| field(&f, m))?),
        };
        Ok(RigConfig {
            path: path.to_path_buf(),
            name: raw.rig.name,
            plotter,
            camera,
            light,
            geometry,
            calibration,
            scan,
            sim,
            clearance,
        })
    }
}

/// Path tracer samples per pixel of the simulated camera when `[sim] spp`
/// is not given.
pub const DEFAULT_SIM_SPP: usize = 64;

/// `[sim] physics` and `spp`, checked; the error names the field.
fn sim_physics(
    physics: Option<&str>,
    spp: Option<usize>,
    seed: u64,
) -> Result<SimPhysics, (&'static str, String)> {
    use crate::render::pathtrace::{PathTraceSettings, Physics};
    let kind: Physics = physics
        .unwrap_or("model")
        .parse()
        .map_err(|m| ("sim.physics", m))?;
    match kind {
        Physics::Model => match spp {
            Some(_) => Err((
                "sim.spp",
                "applies to the path tracer: set physics = \"full\" or drop spp".into(),
            )),
            None => Ok(SimPhysics::Model),
        },
        Physics::Full => {
            let spp = spp.unwrap_or(DEFAULT_SIM_SPP);
            if !(2..=65_536).contains(&spp) {
                return Err(("sim.spp", format!("must be in 2..=65536, got {spp}")));
            }
            let passes = PathTraceSettings::default_passes(spp).ok_or((
                "sim.spp",
                format!("{spp} has no divisor from 2 to 16 to split it into passes (use e.g. a multiple of 16)"),
            ))?;
            let settings = PathTraceSettings {
                spp,
                passes,
                seed,
                ..PathTraceSettings::default()
            };
            settings
                .validate()
                .map_err(|e| ("sim.spp", e.to_string()))?;
            Ok(SimPhysics::Full(settings))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_physics_is_checked_by_field() {
        let rig = repo_rig();
        let c = RigConfig::parse(&rig, Path::new("rig.toml")).unwrap();
        assert_eq!(c.sim.unwrap().physics, SimPhysics::Model);
        let with = |extra: &str| rig.replacen("\nseed = 1\n", &format!("\nseed = 1\n{extra}\n"), 1);
        let c =
            RigConfig::parse(&with("physics = \"full\"\nspp = 32"), Path::new("rig.toml")).unwrap();
        match c.sim.unwrap().physics {
            SimPhysics::Full(s) => assert_eq!((s.spp, s.passes, s.seed), (32, 16, 1)),
            other => panic!("{other:?}"),
        }
        for (extra, name, what) in [
            ("physics = \"fuul\"", "sim.physics", "unknown physics"),
            ("physics = \"full\"\nspp = 0", "sim.spp", "2..=65536"),
            ("physics = \"full\"\nspp = 17", "sim.spp", "divisor"),
            ("spp = 64", "sim.spp", "physics = \"full\""),
        ] {
            let e = RigConfig::parse(&with(extra), Path::new("r.toml"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("r.toml") && e.contains(name) && e.contains(what),
                "{e}"
            );
        }
    }

    fn repo_rig() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml")).unwrap()
    }

    #[test]
    fn homing_and_the_declared_origin_are_checked_by_field() {
        let c = RigConfig::parse(&repo_rig(), Path::new("rig.toml")).unwrap();
        assert_eq!(c.plotter.homing, Homing::Switches);
        let none = repo_rig().replacen("homing = \"switches\"", "homing = \"none\"", 1);
        let c = RigConfig::parse(&none, Path::new("rig.toml")).unwrap();
        // default origin: the envelope's max corner
        assert_eq!(
            c.plotter.homing,
            Homing::None {
                origin_camera_mm: [-5.0, -5.0],
                origin_light_mm: [-5.0, -5.0],
            }
        );
        let set = none.replacen(
            "# origin_camera_mm = [-5.0, -5.0]",
            "origin_camera_mm = [-10.0, -20.0]",
            1,
        );
        let c = RigConfig::parse(&set, Path::new("rig.toml")).unwrap();
        assert!(matches!(
            c.plotter.homing,
            Homing::None {
                origin_camera_mm: [-10.0, -20.0],
                ..
            }
        ));
        for (text, name) in [
            (
                repo_rig().replacen("homing = \"switches\"", "homing = \"manual\"", 1),
                "plotter.homing",
            ),
            (
                none.replacen(
                    "# origin_light_mm = [-5.0, -5.0]",
                    "origin_light_mm = [0.0, -5.0]",
                    1,
                ),
                "plotter.origin_light_mm",
            ),
            (
                repo_rig().replacen(
                    "# origin_camera_mm = [-5.0, -5.0]",
                    "origin_camera_mm = [-10.0, -20.0]",
                    1,
                ),
                "plotter.origin_camera_mm",
            ),
        ] {
            let e = RigConfig::parse(&text, Path::new("r.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("r.toml") && e.contains(name), "{e}");
        }
    }

    #[test]
    fn the_default_rig_file_is_valid() {
        let c = RigConfig::parse(&repo_rig(), Path::new("rig.toml")).unwrap();
        assert!(matches!(c.plotter.backend, PlotterBackend::Sim { .. }));
        assert_eq!(c.camera.backend, CameraBackend::Sim);
        let sheet = c.calibration.sheet.as_ref().unwrap();
        assert!(sheet.states.len() >= 3);
        assert!(c.sim.is_some());
    }

    #[test]
    fn the_scan_mask_is_read() {
        let c = RigConfig::parse(&repo_rig(), Path::new("rig.toml")).unwrap();
        assert_eq!(c.scan.unwrap().mask, PixelMask::None);
        let text = repo_rig().replacen(
            "candidate_azimuths = 8",
            "candidate_azimuths = 8\nmask = \"ambient-only\"",
            1,
        );
        let c = RigConfig::parse(&text, Path::new("rig.toml")).unwrap();
        assert_eq!(c.scan.unwrap().mask, PixelMask::AmbientOnly);
    }

    #[test]
    fn errors_name_the_file_and_field() {
        let text = repo_rig().replacen(
            "[plotter]\nbackend = \"sim\"",
            "[plotter]\nbackend = \"usb\"",
            1,
        );
        let cases = [
            (
                repo_rig().replacen("feed_mm_per_min = 3000.0", "feed_mm_per_min = -1.0", 1),
                "plotter.feed_mm_per_min",
            ),
            (
                repo_rig().replacen(
                    "camera_x_mm = [-595.0, -5.0]",
                    "camera_x_mm = [-5.0, -595.0]",
                    1,
                ),
                "plotter.envelope",
            ),
            (
                repo_rig().replacen(
                    "light_half_angle_deg = 30.0",
                    "light_half_angle_deg = 95.0",
                    1,
                ),
                "geometry.light_half_angle_deg",
            ),
            (
                repo_rig().replacen("scene = \"tank\"", "scene = \"moon\"", 1),
                "sim.scene",
            ),
            (
                repo_rig().replacen(
                    "camera_mm = [-300.0, -200.0]",
                    "camera_mm = [-300.0, 20.0]",
                    1,
                ),
                "calibration.sheet.states[0]",
            ),
            (text, "plotter.backend"),
            (
                repo_rig().replacen(
                    "[-150.0, -200.0],\n]",
                    "[-150.0, -200.0], [-700.0, -200.0],\n]",
                    1,
                ),
                "scan.camera_path_mm[11]",
            ),
            (
                repo_rig().replacen(
                    "fixed_light_offset_mm = [60.0, 0.0]",
                    "fixed_light_offset_mm = [200.0, 0.0]",
                    1,
                ),
                "scan.fixed_light_offset_mm",
            ),
            (
                repo_rig().replacen(
                    "surface = \"tank\"",
                    "surface = \"tank\"\nmesh = \"relief.ply\"",
                    1,
                ),
                "scan",
            ),
            (
                repo_rig().replacen("surface = \"tank\"", "surface = \"moon\"", 1),
                "scan.surface",
            ),
            (
                repo_rig().replacen(
                    "candidate_radii_mm = [20.0, 40.0, 60.0, 80.0, 100.0]",
                    "candidate_radii_mm = []",
                    1,
                ),
                "scan.candidate_radii_mm",
            ),
            (
                repo_rig().replacen(
                    "candidate_azimuths = 8",
                    "candidate_azimuths = 8\nmask = \"shadows\"",
                    1,
                ),
                "scan.mask",
            ),
        ];
        for (text, fieldname) in cases {
            assert_ne!(text, repo_rig(), "the case for {fieldname} changed nothing");
            let e = RigConfig::parse(&text, Path::new("my/rig.toml"))
                .map(|_| ())
                .expect_err(fieldname);
            let s = e.to_string();
            assert!(
                s.contains("my/rig.toml") && s.contains(fieldname),
                "{fieldname}: {s}"
            );
        }
        let e = RigConfig::parse(&format!("{}\nbogus = 1\n", repo_rig()), Path::new("r.toml"))
            .unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
    }

    /// The default file with the backends switched to the real rig, no
    /// `[sim]`, and the relief's mesh from a file.
    fn real_rig() -> String {
        let t = repo_rig();
        let t = t[..t.find("# The simulated rig's truth").unwrap()].to_string();
        let t = t
            .replacen("\nbackend = \"sim\"", "\nbackend = \"grbl\"", 1)
            .replacen("ports = []", "ports = [\"/dev/ttyUSB0\"]", 1)
            .replacen(
                "\nbackend = \"sim\"",
                "\nbackend = \"v4l2\"\ndevice = \"/dev/video0\"",
                1,
            )
            .replacen("surface = \"tank\"", "mesh = \"models/relief.ply\"", 1);
        assert!(!t.contains("\nbackend = \"sim\""), "{t}");
        t
    }

    #[test]
    fn the_real_rig_scans_a_mesh_file_without_sim() {
        let c = RigConfig::parse(&real_rig(), Path::new("/lab/rig.toml")).unwrap();
        assert!(matches!(c.plotter.backend, PlotterBackend::Grbl { .. }));
        assert!(matches!(c.camera.backend, CameraBackend::V4l2 { .. }));
        assert!(c.sim.is_none());
        let scan = c.scan.unwrap();
        assert_eq!(
            scan.surface,
            ScanSurface::File {
                path: PathBuf::from("/lab/models/relief.ply"),
                albedo: 0.5
            }
        );
        assert_eq!(scan.camera_path_mm.len(), 11);
        assert_eq!(scan.candidate_radii_mm.len() * scan.candidate_azimuths, 40);
        // the light beside the camera, with the carriage origins apart
        let mut g = c.geometry.clone();
        g.light_origin_m.x -= 0.1;
        assert_eq!(
            ScanConfig::light_mm_for(&g, [-300.0, -200.0], [60.0, 0.0]),
            [-140.0, -200.0]
        );
    }

    #[test]
    fn relative_paths_resolve_against_the_file() {
        let c = RigConfig::parse(&repo_rig(), Path::new("/some/where/rig.toml")).unwrap();
        assert!(c.calibration.medium.starts_with("/some/where"));
    }
}
