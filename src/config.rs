//! `rig.toml`: what the rig is. Each section has its raw serde struct
//! (unknown fields refused) and is checked into its part of a [`RigConfig`]
//! by its own `TryFrom` (one module per section, below); every error names
//! the file and the field. Relative paths resolve against the file's
//! folder.
//!
//! A name from a fixed list (`plotter.backend` `sim` | `grbl`,
//! `plotter.wiring` `single` | `two`, `plotter.homing` `switches` | `none`,
//! `camera.backend` `sim` | `v4l2`, `sim.physics` `model` | `full`,
//! `scan.mask` `none` | `ambient-only`, `medium.model` `single` |
//! `multiple`) is an enum in the raw struct, read
//! through its `FromStr` ([`named`]): an unknown one is refused while the
//! file is read, with the valid ones listed, the field's dotted key and its
//! line. The validated enums carry what each choice needs
//! ([`PlotterBackend::Grbl`] its ports, [`Homing::None`] its origin). The
//! raw sections stay flat, as the file is written (`backend = "grbl"` beside
//! `ports`), rather than serde's internally tagged enums: those cannot
//! refuse unknown fields next to shared ones, and they buffer the table, so
//! errors would lose the key and the line.
//!
//! The file describes the plotter (backend, ports, axis wiring, travel
//! envelope), how carriage positions map to world poses, the camera
//! (backend, intrinsics, exposure), the LED, the calibration files and the
//! white-sheet states, the scan, the housings' clearance, and the simulated
//! rig's true medium and sensor (`[sim]`). See the commented `rig.toml`.
//! A new section is a module with its raw struct, its checked struct and
//! the `TryFrom` between them (as `[medium]`, the image model, in
//! `medium.rs`), and one line in [`RigConfig::check`].

mod calibration;
mod camera;
mod clearance;
mod geometry;
mod medium;
mod plotter;
mod scan;
mod sim;

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use calibration::{CalibrationConfig, SheetConfig, SheetState};
pub use camera::{
    load_intrinsics_any, CameraBackend, CameraConfig, IntrinsicsFileError, LightConfig,
};
pub use clearance::ClearanceConfig;
pub use medium::{MediumConfig, DEFAULT_MODEL_SPP, DEFAULT_STRIDE_PX};
pub use plotter::{
    Homing, PlotterBackend, PlotterConfig, Wiring, FEED_MAX_MM_PER_MIN, SETTLE_MAX_S,
};
pub use scan::{ScanConfig, ScanSurface, CAMERA_STOPS_MAX, CANDIDATE_AZIMUTHS_MAX};
pub use sim::{SimConfig, DEFAULT_SIM_SPP};

use crate::hw::sim::SimRigGeometry;

/// A `rig.toml` that could not be used. Every kind names the file; the
/// error underneath (I/O, TOML) is the [`source`](std::error::Error::source)
/// and its text ends the message.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not a rig file: a syntax error, an unknown key, a value
    /// of the wrong type or a name that is not one of the valid ones (the
    /// message lists them). `field` is the dotted key, `line` where it is;
    /// the source, the TOML error, shows the line.
    #[error("{path}{}{}: {}", line.map(|l| format!(": line {l}")).unwrap_or_default(), field.as_ref().map(|f| format!(": field `{f}`")).unwrap_or_default(), source.message())]
    Parse {
        path: PathBuf,
        line: Option<usize>,
        field: Option<String>,
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A value that does not fit (out of range, missing, inconsistent with
    /// another); the message says what would.
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
}

impl ConfigError {
    /// A TOML or serde error at the dotted key `e.path()`, with its line.
    fn parse(path: &Path, text: &str, e: serde_path_to_error::Error<toml::de::Error>) -> Self {
        let field = e.path().to_string();
        let source = e.into_inner();
        let line = source
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        ConfigError::Parse {
            path: path.to_path_buf(),
            line,
            field: (!field.is_empty() && field != "." && field != "?").then_some(field),
            source: Box::new(source),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRig {
    rig: RawMeta,
    plotter: plotter::RawPlotter,
    geometry: geometry::RawGeometry,
    camera: camera::RawCamera,
    light: camera::RawLight,
    #[serde(default)]
    calibration: calibration::RawCalibration,
    scan: Option<scan::RawScan>,
    sim: Option<sim::RawSim>,
    clearance: Option<clearance::RawClearance>,
    #[serde(default)]
    medium: medium::RawMedium,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeta {
    name: String,
}

/// A value of a section that does not fit: the dotted field and why
/// (the file is added by [`RigConfig::parse`]).
#[derive(Debug)]
pub(crate) struct FieldError {
    field: String,
    message: String,
}

impl FieldError {
    fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            message: message.into(),
        }
    }

    fn in_file(self, path: &Path) -> ConfigError {
        ConfigError::Field {
            path: path.to_path_buf(),
            field: self.field,
            message: self.message,
        }
    }
}

/// A name from a fixed list, read through its `FromStr` (whose message
/// lists the valid names).
pub(crate) fn named<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: std::str::FromStr<Err = String>,
{
    let s = String::deserialize(d)?;
    s.parse().map_err(serde::de::Error::custom)
}

/// The rig file's folder: relative paths resolve against it.
struct Base(PathBuf);

impl Base {
    fn resolve(&self, p: &str) -> PathBuf {
        let p = PathBuf::from(p);
        if p.is_absolute() {
            p
        } else {
            self.0.join(p)
        }
    }
}

// ---------------------------------------------------------- validated ----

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
    /// The image model that descatters the frames (`[medium]`).
    pub medium: MediumConfig,
}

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
        let raw: RawRig = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| ConfigError::parse(path, text, e))?;
        Self::check(raw, path).map_err(|e| e.in_file(path))
    }

    /// Each section in turn; a later one may depend on an earlier one (the
    /// light's controller on the wiring, the scan's stops on the envelope).
    fn check(raw: RawRig, path: &Path) -> Result<RigConfig, FieldError> {
        let base = Base(path.parent().unwrap_or(Path::new(".")).to_path_buf());
        let plotter = PlotterConfig::try_from(&raw.plotter)?;
        let camera = CameraConfig::try_from((&raw.camera, &base))?;
        let light = LightConfig::try_from((&raw.light, plotter.wiring))?;
        let c0_full = raw.sim.as_ref().map_or(1.0, |s| s.c0);
        let geometry = geometry::check(&raw.geometry, &camera, c0_full)?;
        let calibration =
            CalibrationConfig::try_from((&raw.calibration, &plotter.envelope, &base))?;
        let sim = raw.sim.as_ref().map(SimConfig::try_from).transpose()?;
        let scan = raw
            .scan
            .as_ref()
            .map(|s| ScanConfig::try_from((s, &plotter.envelope, &geometry, &base)))
            .transpose()?;
        let needs_sim = matches!(plotter.backend, PlotterBackend::Sim { .. })
            || matches!(camera.backend, CameraBackend::Sim);
        if needs_sim && sim.is_none() {
            return Err(FieldError::new(
                "sim",
                "a simulated plotter or camera needs the [sim] section (scene, medium, c0, sensor)",
            ));
        }
        let clearance = raw
            .clearance
            .as_ref()
            .map(|c| clearance::check(c).map_err(|(f, m)| FieldError::new(f, m)))
            .transpose()?;
        let medium = MediumConfig::try_from(&raw.medium)?;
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
            medium,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuse::PixelMask;
    use crate::hw::sim::SimPhysics;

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

    // long: one table of broken rig files, each checked the same way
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
        let chain = format!("{:#}", anyhow::Error::from(e));
        assert!(chain.contains("bogus"), "{chain}");
    }

    #[test]
    fn unknown_names_are_refused_with_the_valid_ones_the_field_and_the_line() {
        let rig = repo_rig();
        let line_of =
            |text: &str, needle: &str| text[..text.find(needle).unwrap()].matches('\n').count() + 1;
        for (from, to, field, valid) in [
            (
                "[plotter]\nbackend = \"sim\"",
                "[plotter]\nbackend = \"usb\"",
                "plotter.backend",
                "\"sim\" or \"grbl\"",
            ),
            (
                "wiring = \"single\"",
                "wiring = \"three\"",
                "plotter.wiring",
                "\"single\" (X Y A B on one board) or \"two\"",
            ),
            (
                "homing = \"switches\"",
                "homing = \"manual\"",
                "plotter.homing",
                "\"switches\"",
            ),
            (
                "[camera]\nbackend = \"sim\"",
                "[camera]\nbackend = \"usb\"",
                "camera.backend",
                "\"sim\" or \"v4l2\"",
            ),
            (
                "candidate_azimuths = 8",
                "candidate_azimuths = 8\nmask = \"shadows\"",
                "scan.mask",
                "\"none\" or \"ambient-only\"",
            ),
            (
                "\nseed = 1\n",
                "\nseed = 1\nphysics = \"fuul\"\n",
                "sim.physics",
                "\"model\" or \"full\"",
            ),
            (
                "[clearance.camera_housing]\nshape = \"cylinder\"",
                "[clearance.camera_housing]\nshape = \"sphere\"",
                "clearance.camera_housing.shape",
                "\"cylinder\" or \"box\"",
            ),
            (
                "[medium]\nmodel = \"single\"",
                "[medium]\nmodel = \"double\"",
                "medium.model",
                "\"single\" or \"multiple\"",
            ),
        ] {
            assert!(rig.contains(from), "{from}");
            let text = rig.replacen(from, to, 1);
            let e = RigConfig::parse(&text, Path::new("my/rig.toml")).unwrap_err();
            let needle = to.lines().last().unwrap();
            let want = format!(
                "my/rig.toml: line {}: field `{field}`",
                line_of(&text, needle)
            );
            let s = e.to_string();
            assert!(
                s.starts_with(&want) && s.contains(valid),
                "{want} / {valid}: {s}"
            );
            assert!(
                std::error::Error::source(&e).is_some(),
                "the TOML error is kept"
            );
            // the binary prints the TOML error's text once
            let printed = crate::cli::exit::message(&anyhow::Error::from(e));
            assert_eq!(printed.matches(valid).count(), 1, "{printed}");
        }
    }

    #[test]
    fn the_image_model_is_multiple_unless_the_file_says_single() {
        use crate::render::multiple::ImageModel;
        let rig = repo_rig();
        let c = RigConfig::parse(&rig, Path::new("rig.toml")).unwrap();
        assert_eq!(
            c.medium.model,
            ImageModel::Single,
            "rig.toml's water scatters once"
        );
        // without the section: the multiple model at the default settings
        let start = rig.find("[medium]").unwrap();
        let end = start + rig[start..].find("\n\n").unwrap();
        let without = format!("{}{}", &rig[..start], &rig[end..]);
        let c = RigConfig::parse(&without, Path::new("rig.toml")).unwrap();
        match c.medium.model {
            ImageModel::Multiple(m) => {
                assert_eq!((m.stride_px, m.spp), (DEFAULT_STRIDE_PX, DEFAULT_MODEL_SPP));
                assert!(m.spp.is_multiple_of(m.passes) && m.passes >= 2);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(c.medium, MediumConfig::default());
        let multiple = rig.replacen(
            "model = \"single\"",
            "model = \"multiple\"\nstride_px = 8\nspp = 64\nmodel_rel_error = 0.02",
            1,
        );
        let c = RigConfig::parse(&multiple, Path::new("rig.toml")).unwrap();
        assert_eq!(c.medium.model_rel_error, Some(0.02));
        assert!(
            matches!(c.medium.model, ImageModel::Multiple(m) if m.stride_px == 8 && m.spp == 64)
        );
        for (from, to, field) in [
            (
                "model = \"single\"",
                "model = \"single\"\nspp = 64",
                "medium.spp",
            ),
            (
                "model = \"single\"",
                "model = \"multiple\"\nstride_px = 1",
                "medium.stride_px",
            ),
            (
                "model = \"single\"",
                "model = \"multiple\"\nspp = 97",
                "medium.spp",
            ),
            (
                "model = \"single\"",
                "model_rel_error = 1.5",
                "medium.model_rel_error",
            ),
        ] {
            let e = RigConfig::parse(&rig.replacen(from, to, 1), Path::new("rig.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("field `{field}`")), "{to}: {e}");
        }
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
