//! The experiment on the rig (paper, "Experiment"; DESIGN section 5
//! `tank`): take v(0), then at each camera position of the path choose
//! the light state (NBUV: the candidate with the largest predicted
//! information gain; fixed: the fixed baseline), move, capture lit and dark
//! frames, descatter against the positions the controller reported, fuse.
//!
//! Every frame and its metadata reach the run directory (`journal.jsonl`,
//! `frames/*.npy`) before they are fused, so a scan stopped by a fault, a
//! kill or Ctrl-C resumes (`resume`) by re-fusing the recorded frames and
//! going on; on the simulated rig the camera's noise is seeded per view,
//! so a resumed run ends exactly like an uninterrupted one.
//!
//! This module joins the hardware and the estimation/planning sides; they
//! do not know each other.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::calibrate::files::{read_medium_file, read_sensor_file};
use crate::config::{RigConfig, ScanConfig, ScanSurface};
use crate::estimate::QualityParams;
pub use crate::fuse::StrategySummary;
use crate::fuse::{scanned_faces, FuseError, FuseSetup, Fusion, ViewFrame, SATURATION_FRACTION};
use crate::geometry::{Albedo, Bvh, SpotLight, Surface};
use crate::hw::{CapturedFrame, HwError};
pub use crate::journal::JournalEntry;
use crate::journal::{EntryLimits, Journal, JournalError};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};
use crate::plan::candidates::{rings, LightTemplate, TravelEnvelope};
use crate::plan::model::r_min_from_nadir;
use crate::plan::{choose_light, CameraGeometry, PredictorSettings, ScanModel, View};
use crate::render::RenderSettings;
use crate::report::run::{write_run_plots, write_run_report, RunHeader, RunStrategy, RunView};
use crate::rig::{Rig, RigOptions, TankContents};

/// The error underneath a [`ScanError`] (a mesh, calibration, output or
/// estimation error), kept as its [`source`](std::error::Error::source).
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why a scan stopped. Each kind says what to do (and which exit code the
/// binary returns); `what` names the file, field or view, `source` is the
/// error underneath, if any (its text ends the message).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScanError {
    /// The rig failed (alarm, reset, vanished port, time-out, Ctrl-C).
    #[error("rig: {0}")]
    Hardware(#[source] HwError),
    /// Bad configuration, input file or run directory for this command.
    #[error("{what}{}", quote(source))]
    Config {
        what: String,
        #[source]
        source: Option<Cause>,
    },
    /// Reading or writing the run directory failed.
    #[error("run directory: {what}{}", quote(source))]
    Io {
        what: String,
        #[source]
        source: Option<Cause>,
    },
    /// Estimation or planning rejected its input.
    #[error("{what}{}", quote(source))]
    Compute {
        what: String,
        #[source]
        source: Option<Cause>,
    },
    /// The journal could not be read or written, or holds an impossible
    /// view.
    #[error("journal: {0}")]
    Journal(#[from] JournalError),
    /// The run finished but has nothing to report: no face was seen, or a
    /// figure of merit is not finite.
    #[error("no result: {0}")]
    NoResult(String),
}

/// `": cause"`, or nothing.
fn quote(source: &Option<Cause>) -> String {
    source
        .as_ref()
        .map(|s| format!(": {s}"))
        .unwrap_or_default()
}

impl ScanError {
    /// A configuration error with nothing underneath.
    pub fn config(what: impl Into<String>) -> Self {
        ScanError::Config {
            what: what.into(),
            source: None,
        }
    }

    /// A configuration error caused by `source`.
    pub fn config_from(what: impl Into<String>, source: impl Into<Cause>) -> Self {
        ScanError::Config {
            what: what.into(),
            source: Some(source.into()),
        }
    }

    /// A run-directory error with nothing underneath.
    pub fn io(what: impl Into<String>) -> Self {
        ScanError::Io {
            what: what.into(),
            source: None,
        }
    }

    /// A run-directory error caused by `source` (`what`: the file).
    pub fn io_from(what: impl Into<String>, source: impl Into<Cause>) -> Self {
        ScanError::Io {
            what: what.into(),
            source: Some(source.into()),
        }
    }

    /// A computation error with nothing underneath.
    pub fn compute(what: impl Into<String>) -> Self {
        ScanError::Compute {
            what: what.into(),
            source: None,
        }
    }

    /// A computation error caused by `source`.
    pub fn compute_from(what: impl Into<String>, source: impl Into<Cause>) -> Self {
        ScanError::Compute {
            what: what.into(),
            source: Some(source.into()),
        }
    }
}

/// A configuration error of the rig (a refused combination, boards whose
/// settings do not match) is a configuration error of the scan (exit 2).
impl From<HwError> for ScanError {
    fn from(e: HwError) -> Self {
        if e.kind() == crate::hw::ErrorKind::Config {
            ScanError::config_from("rig configuration", e)
        } else {
            ScanError::Hardware(e)
        }
    }
}

fn io_err(path: &Path, e: impl std::error::Error + Send + Sync + 'static) -> ScanError {
    ScanError::io_from(path.display().to_string(), e)
}

impl From<FuseError> for ScanError {
    fn from(e: FuseError) -> Self {
        match e {
            FuseError::Output(_) | FuseError::Report(_) | FuseError::FrameSize { .. } => {
                ScanError::io_from("fusion output", e)
            }
            e => ScanError::compute_from("fusion", e),
        }
    }
}

/// A scan strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// The light state with the largest predicted information gain.
    Nbuv,
    /// The fixed light-camera baseline.
    Fixed,
}

impl Strategy {
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Nbuv => "nbuv",
            Strategy::Fixed => "fixed",
        }
    }
}

/// How to scan.
#[derive(Debug, Clone)]
pub struct ScanSettings {
    pub strategies: Vec<Strategy>,
    /// Run directory.
    pub out: PathBuf,
    /// Continue the run in `out` (its journal) instead of starting anew.
    pub resume: bool,
    /// Stop after this many newly captured views (tests of resume).
    #[cfg(feature = "fault-injection")]
    pub stop_after_views: Option<usize>,
    /// Views of the path to take (default: all).
    pub views: Option<usize>,
    /// Emulated time scale of the simulated plotter (tests).
    pub time_scale: Option<f64>,
    /// Renderer settings for the model's E and B (and the simulated camera).
    pub render: RenderSettings,
    /// Faults armed in the simulated boards (tests).
    #[cfg(feature = "fault-injection")]
    pub faults: Vec<Vec<nbuv_emulator::Fault>>,
    /// Only re-fuse the recorded frames (`nbuv fuse`): never open the rig;
    /// a view missing from the journal is an error.
    pub fuse_only: bool,
    /// The simulated camera times out at this capture (tests).
    #[cfg(feature = "fault-injection")]
    pub camera_timeout_at_capture: Option<usize>,
}

/// More than this fraction of saturated pixels in a lit frame: retake at
/// half the exposure.
const SATURATED_FRACTION_MAX: f64 = 0.002;
/// Retakes at most.
const RETAKES_MAX: usize = 4;

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct ScanSummary {
    pub rig: String,
    pub scanned_faces: usize,
    pub strategies: std::collections::BTreeMap<String, StrategySummary>,
}

/// What the estimator needs to know of the rig.
pub(crate) struct Inputs {
    pub(crate) surface: Surface,
    /// Whether `surface.albedo` is the truth (the simulated rig's scene).
    pub(crate) albedo_is_truth: bool,
    pub(crate) medium: Medium,
    /// C0 at the configured exposure and duty, e- m^2/sr.
    pub(crate) c0: f64,
    pub(crate) sensor: Sensor,
    /// e- per DN of the recorded frames.
    pub(crate) e_per_dn: f64,
    /// The image model's relative error: the medium file's, else
    /// `[medium] model_rel_error`, else 0.
    pub(crate) model_rel_error: f64,
}

/// The model's surface (`[scan]`: a built-in scene or a mesh file) and
/// what the calibration files say; on the simulated rig a missing file
/// falls back on the simulated truth, on a real rig it is an error.
pub(crate) fn inputs(config: &RigConfig, scan: &ScanConfig) -> Result<Inputs, ScanError> {
    let sim = config.sim.as_ref();
    let (surface, albedo_is_truth) = match &scan.surface {
        ScanSurface::Builtin(name) => {
            let scene = crate::scenes::builtin(name)
                .ok_or_else(|| ScanError::config(format!("unknown scene {name:?}")))?;
            (scene.surface, sim.is_some_and(|s| &s.scene == name))
        }
        ScanSurface::File { path, albedo } => {
            let mesh = crate::geometry::load_mesh(path).map_err(|e| {
                ScanError::config_from(format!("{}: scan.mesh", config.path.display()), e)
            })?;
            (Surface::new(mesh, Albedo::Uniform(*albedo)), false)
        }
    };
    let bad = |e: crate::calibrate::CalibrationError| ScanError::config_from("calibration", e);
    if let (Some(sim), crate::render::multiple::ImageModel::Multiple(_)) =
        (sim, config.medium.model)
    {
        if sim.physics == crate::hw::sim::SimPhysics::Model {
            crate::warnings::warn(format!(
                "{}: the simulated water ([sim] physics = \"model\") scatters once, but [medium] model = \"multiple\" descatters for every order: the albedo will come out low; set physics = \"full\" or model = \"single\"",
                config.path.display()
            ));
        }
    }
    let medium_file = read_medium_file(&config.calibration.medium).map_err(bad)?;
    let model_rel_error = medium_rel_error(config, medium_file.as_ref());
    let (medium, c0) = match (medium_file, sim) {
        (Some(m), _) => (m.medium, m.c0),
        (None, Some(sim)) => {
            crate::warnings::warn(format!(
                "{} not found: descattering with the simulated truth; run `nbuv calibrate medium` first",
                config.calibration.medium.display()
            ));
            (sim.medium, sim.c0)
        }
        (None, None) => {
            return Err(ScanError::config(format!(
                "{} not found: the scan needs the water's beta and g and the LED's C0; run `nbuv calibrate medium` first",
                config.calibration.medium.display()
            )))
        }
    };
    let sensor = match (read_sensor_file(&config.calibration.sensor).map_err(bad)?, sim) {
        (Some(f), s) => {
            let mut sensor = s.map(|s| s.sensor).unwrap_or_default();
            sensor.read_noise_e = f.read_noise_e;
            sensor.full_well_e = f.full_well_e;
            sensor.gain_e_per_dn = f.gain_e_per_dn;
            sensor
        }
        (None, Some(sim)) => {
            crate::warnings::warn(format!(
                "{} not found: the sensor's gain, read noise and full well are the simulated truth; run `nbuv calibrate sensor` first",
                config.calibration.sensor.display()
            ));
            sim.sensor
        }
        (None, None) => {
            return Err(ScanError::config(format!(
                "{} not found: the scan needs the sensor's gain, read noise and full well; run `nbuv calibrate sensor` first",
                config.calibration.sensor.display()
            )))
        }
    };
    Ok(Inputs {
        surface,
        albedo_is_truth,
        medium,
        c0,
        sensor,
        e_per_dn: sensor.gain_e_per_dn / config.camera.gain,
        model_rel_error,
    })
}

/// The image model's relative error for the scan: the medium file's
/// (`[fit] model_rel_error`), else the rig's `[medium] model_rel_error`,
/// else 0. Warns when the file's medium was fitted with another image
/// model than the one that will descatter.
fn medium_rel_error(
    config: &RigConfig,
    file: Option<&crate::calibrate::files::MediumValues>,
) -> f64 {
    let model = config.medium.model.name();
    if let Some(fitted) = file.and_then(|m| m.fitted_with) {
        if fitted != config.medium.model.kind() {
            let fitted = fitted.name();
            crate::warnings::warn(format!(
                "{}: the medium was fitted with the {fitted} image model, the frames are descattered with the {model} one ([medium] model in {}); calibrate again with `nbuv calibrate medium --model {model}`",
                config.calibration.medium.display(),
                config.path.display()
            ));
        }
    }
    file.and_then(|m| m.model_rel_error)
        .or(config.medium.model_rel_error)
        .unwrap_or(0.0)
}

/// Margin around the travel envelope within which a journalled position
/// is believed (a reported position may overshoot a bound by a step).
const JOURNAL_MARGIN_MM: f64 = 5.0;

/// What the journal's entries are checked against: the rig's envelope
/// with [`JOURNAL_MARGIN_MM`].
pub(crate) fn journal_limits(config: &RigConfig) -> EntryLimits {
    let env = config.plotter.envelope;
    EntryLimits {
        min_mm: env.min_mm.map(|v| v - JOURNAL_MARGIN_MM),
        max_mm: env.max_mm.map(|v| v + JOURNAL_MARGIN_MM),
    }
}

/// World position of a carriage at machine `mm`, and back.
fn to_mm(origin: Vec3, p: Vec3) -> [f64; 2] {
    [(p.x - origin.x) * 1e3, (p.y - origin.y) * 1e3]
}

/// Run (or resume) the scan. On any failure the LED is switched off and
/// the plotter stopped safely before the error is returned; the journal
/// holds every frame captured so far.
pub fn scan(
    config: &RigConfig,
    settings: &ScanSettings,
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
    progress: impl FnMut(&str, usize, usize, Option<f64>),
) -> Result<ScanSummary, ScanError> {
    let _warnings = crate::warnings::collect();
    let mut rig: Option<Rig> = None;
    let result = scan_with(config, settings, interrupt, progress, &mut rig);
    if let Some(r) = rig.as_mut() {
        for e in r.safe_shutdown() {
            if result.is_ok() {
                eprintln!("while stopping: {e}");
            }
        }
    }
    result
}

/// The scan in named steps: open the run directory and replay its journal,
/// build the model, then for each strategy and view either take the view
/// from the journal or plan, move, capture and journal it; fuse it; write
/// the outputs.
fn scan_with(
    config: &RigConfig,
    settings: &ScanSettings,
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
    mut progress: impl FnMut(&str, usize, usize, Option<f64>),
    rig: &mut Option<Rig>,
) -> Result<ScanSummary, ScanError> {
    let plan = scan_section(config)?;
    let inp = inputs(config, plan)?;
    let mut run = open_run(config, settings)?;
    let bvh = Bvh::new(&inp.surface.mesh);
    let setup = fuse_setup(config, settings, plan, &inp, &bvh)?;
    let clearance = clearance_model(config, &inp)?;
    let n_views = settings
        .views
        .unwrap_or(plan.camera_path_mm.len())
        .min(plan.camera_path_mm.len());
    let cams = &plan.camera_path_mm[..n_views];
    let mut capture = Capture {
        config,
        settings,
        plan,
        inp: &inp,
        clearance: clearance.as_ref(),
        interrupt,
        rig,
        seed: config.sim.as_ref().map_or(0, |s| s.seed),
        captured_now: 0,
    };
    let mut results: Vec<(&str, Fusion, Vec<JournalEntry>)> = Vec::new();
    for (si, &strategy) in settings.strategies.iter().enumerate() {
        let name = strategy.name();
        let mut fusion = Fusion::new(&setup);
        let mut entries: Vec<JournalEntry> = Vec::new();
        for (t, &cam_mm) in cams.iter().enumerate() {
            let prev = entries
                .last()
                .map(|e| (e.camera_mm_commanded, e.light_mm_commanded));
            let entry = run.view(
                &mut capture,
                &setup.model,
                &fusion,
                (strategy, si),
                (t, prev),
                cam_mm,
            )?;
            fuse_entry(config, &inp, &setup, &mut fusion, &entry, &settings.out)?;
            progress(name, t, cams.len(), entry.predicted_gain);
            entries.push(entry);
        }
        results.push((name, fusion, entries));
    }
    finish(config, &inp, &setup, &settings.out, results)
}

/// The `[scan]` section the scan needs.
fn scan_section(config: &RigConfig) -> Result<&ScanConfig, ScanError> {
    config.scan.as_ref().ok_or_else(|| {
        ScanError::config(format!(
            "{}: no [scan] section: the scan needs the mesh (`surface` or `mesh`), `altitude_m`, `camera_path_mm`, the light offsets and `candidate_radii_mm` (see the default rig.toml)",
            config.path.display()
        ))
    })
}

/// The run directory: its journal (`None` when only re-fusing) and the
/// views it already holds.
struct Run {
    journal_path: PathBuf,
    journal: Option<Journal>,
    recorded: crate::journal::Replay,
}

/// Open the run directory and replay its journal: a new run must not
/// overwrite a scan, a re-fusion needs one.
fn open_run(config: &RigConfig, settings: &ScanSettings) -> Result<Run, ScanError> {
    let out = &settings.out;
    let journal_path = out.join("journal.jsonl");
    if journal_path.exists() && !settings.resume {
        return Err(ScanError::config(format!(
            "{} already holds a scan; pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    let limits = journal_limits(config);
    let (journal, recorded) = if settings.fuse_only {
        if !journal_path.is_file() {
            return Err(ScanError::io(format!(
                "{}: no scan recorded here (no journal.jsonl)",
                out.display()
            )));
        }
        let replay = crate::journal::read(&journal_path, &limits)?;
        for w in replay.warnings(&journal_path, None) {
            crate::warnings::warn(w.to_string());
        }
        (None, replay)
    } else {
        std::fs::create_dir_all(out.join("frames")).map_err(|e| io_err(out, e))?;
        let (journal, replay, aside) = Journal::open(&journal_path, &limits)?;
        for w in replay.warnings(&journal_path, aside.as_deref()) {
            crate::warnings::warn(w.to_string());
        }
        (Some(journal), replay)
    };
    Ok(Run {
        journal_path,
        journal,
        recorded,
    })
}

impl Run {
    /// View `t` of `strategy`: from the journal if it holds it, else
    /// planned, moved to, captured and journalled (before it is fused).
    #[allow(clippy::type_complexity)]
    fn view(
        &mut self,
        capture: &mut Capture<'_, '_>,
        model: &ScanModel,
        fusion: &Fusion,
        (strategy, si): (Strategy, usize),
        (t, prev): (usize, Option<([f64; 2], [f64; 2])>),
        cam_mm: [f64; 2],
    ) -> Result<JournalEntry, ScanError> {
        let name = strategy.name();
        match (self.recorded.find(name, t), self.journal.as_mut()) {
            (Some(e), _) => Ok(e.clone()),
            (None, None) => Err(ScanError::config(format!(
                "{}: view {t} of {name} is not in the journal; `nbuv fuse` needs a complete scan (continue it with `nbuv scan --resume`)",
                self.journal_path.display()
            ))),
            (None, Some(journal)) => {
                let e = capture.view(model, fusion, strategy, si, (t, prev), cam_mm)?;
                journal.append(&e)?;
                Ok(e)
            }
        }
    }
}

/// The model of the scan (mesh, medium, sensor, camera; texture
/// resolution from the altitude) and what fusing a view needs.
fn fuse_setup<'a>(
    config: &RigConfig,
    settings: &ScanSettings,
    plan: &ScanConfig,
    inp: &'a Inputs,
    bvh: &'a Bvh,
) -> Result<FuseSetup<'a>, ScanError> {
    let k = config.camera.intrinsics;
    let r_min = r_min_from_nadir(&k, plan.altitude_m, 0.25);
    let model = ScanModel::new(
        &inp.surface,
        bvh,
        inp.medium,
        inp.sensor,
        k,
        0.5,
        QualityParams::new(r_min),
    );
    Ok(FuseSetup::new(model, settings.render, plan.mask)
        .map_err(|e| ScanError::compute_from("texture atlas", e))?
        .with_image_model(config.medium.model, inp.model_rel_error))
}

/// The housings' clearance model with the scan's mesh, if configured.
fn clearance_model(
    config: &RigConfig,
    inp: &Inputs,
) -> Result<Option<crate::clearance::ClearanceModel>, ScanError> {
    config
        .clearance
        .as_ref()
        .map(|c| c.model(Some(&inp.surface.mesh)))
        .transpose()
        .map_err(|e| ScanError::config_from(format!("{}: [clearance]", config.path.display()), e))
}

/// Fuse the journalled view `entry` (its frames on disk, the positions the
/// controller reported).
fn fuse_entry(
    config: &RigConfig,
    inp: &Inputs,
    setup: &FuseSetup,
    fusion: &mut Fusion,
    entry: &JournalEntry,
    out: &Path,
) -> Result<(), ScanError> {
    let geometry = &config.geometry;
    let (w, h, lit) = crate::io::npy::read_npy::<f32>(out.join(&entry.lit_file))
        .map_err(|e| ScanError::io_from("lit frame", e))?;
    let (dw, dh, dark) = crate::io::npy::read_npy::<f32>(out.join(&entry.dark_file))
        .map_err(|e| ScanError::io_from("dark frame", e))?;
    if (dw, dh) != (w, h) {
        return Err(ScanError::io(format!(
            "{}: {dw} x {dh} pixels, the lit frame {} is {w} x {h}",
            entry.dark_file, entry.lit_file
        )));
    }
    check_frame_values(&entry.lit_file, &lit, inp)?;
    check_frame_values(&entry.dark_file, &dark, inp)?;
    if dark.len() != lit.len() {
        return Err(ScanError::io(format!(
            "{}: {} values, the lit frame {} has {}",
            entry.dark_file,
            dark.len(),
            entry.lit_file,
            lit.len()
        )));
    }
    let view = View {
        camera_position_m: geometry.camera_at(entry.camera_mm_reported).position(),
        camera_forward: geometry.camera_direction,
        camera_up: geometry.camera_up,
        light: entry_light(config, inp.c0, entry),
    };
    let sat_dn = SATURATION_FRACTION * inp.sensor.full_well_e / inp.e_per_dn;
    let electrons: Vec<f32> = lit
        .iter()
        .zip(&dark)
        .map(|(l, d)| ((l - d) as f64 * inp.e_per_dn) as f32)
        .collect();
    let saturated: Vec<bool> = lit.iter().map(|&v| v as f64 >= sat_dn).collect();
    fusion.add_view(
        setup,
        &ViewFrame {
            name: &entry.lit_file,
            camera: view.camera(setup.model.intrinsics),
            light: view.light,
            width: w,
            height: h,
            image_e: &electrons,
            saturated: &saturated,
            frames_averaged: entry.frames_averaged,
            stem: entry.lit_file.trim_end_matches("_lit.npy"),
        },
        out,
    )?;
    Ok(())
}

/// A recorded frame (DN) must hold finite values no camera could exceed
/// by far: |v| at most 10 full wells plus 10 000 DN.
fn check_frame_values(file: &str, frame: &[f32], inp: &Inputs) -> Result<(), ScanError> {
    let max_dn = 10.0 * inp.sensor.full_well_e / inp.e_per_dn + 1e4;
    match frame
        .iter()
        .position(|v| !v.is_finite() || (*v as f64).abs() > max_dn)
    {
        None => Ok(()),
        Some(k) => Err(ScanError::io(format!(
            "{file}: value {} at index {k} is not a possible reading (finite, |v| <= {max_dn:.0} DN)",
            frame[k]
        ))),
    }
}

/// The light of a journalled view: at the reported position, C0 scaled
/// from the calibration's exposure and duty to the view's.
pub(crate) fn entry_light(config: &RigConfig, c0: f64, entry: &JournalEntry) -> SpotLight {
    SpotLight {
        c0: c0
            * (entry.exposure_s / config.camera.exposure_s)
            * entry_relative_power(config, entry),
        ..config.geometry.light_at(entry.light_mm_reported)
    }
}

/// The LED power of a journalled view relative to the calibration's.
pub(crate) fn entry_relative_power(config: &RigConfig, entry: &JournalEntry) -> f64 {
    entry.led_duty / config.light.duty
}

/// A lit frame, retaken at half the exposure (up to [`RETAKES_MAX`] times)
/// while more than [`SATURATED_FRACTION_MAX`] of its pixels reach `sat_dn`;
/// the camera's noise seeded from `base` per take.
fn capture_unsaturated(
    r: &mut Rig,
    exposure_s: f64,
    sat_dn: f64,
    base: u64,
) -> Result<crate::hw::CapturedFrame, ScanError> {
    let mut exposure = exposure_s;
    r.camera.set_exposure_s(exposure)?;
    let mut retake = 0;
    loop {
        r.camera.reseed(base + 100 * retake as u64);
        let lit = r.capture_lit()?;
        let n_sat = lit.data.iter().filter(|&&v| v as f64 >= sat_dn).count();
        if (n_sat as f64) <= SATURATED_FRACTION_MAX * lit.data.len() as f64 || retake >= RETAKES_MAX
        {
            return Ok(lit);
        }
        retake += 1;
        exposure *= 0.5;
        r.camera.set_exposure_s(exposure)?;
    }
}

/// Capturing new views on the rig (opened on first use).
struct Capture<'a, 'r> {
    config: &'a RigConfig,
    settings: &'a ScanSettings,
    plan: &'a ScanConfig,
    inp: &'a Inputs,
    /// The housings' clearance: candidates that collide are dropped.
    clearance: Option<&'a crate::clearance::ClearanceModel>,
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
    rig: &'r mut Option<Rig>,
    seed: u64,
    captured_now: usize,
}

impl Capture<'_, '_> {
    /// Choose the light of view `t` of `strategy` (NBUV: by predicted gain
    /// for the current `fusion`, among the candidates clear of collisions
    /// in their pose and on the way from the previous view's commanded
    /// `prev`), move, capture lit and dark frames (lower exposure while
    /// saturated), write them; the journal entry.
    #[allow(clippy::type_complexity)]
    fn view(
        &mut self,
        model: &ScanModel,
        fusion: &Fusion,
        strategy: Strategy,
        si: usize,
        (t, prev): (usize, Option<([f64; 2], [f64; 2])>),
        cam_mm: [f64; 2],
    ) -> Result<JournalEntry, ScanError> {
        #[cfg(feature = "fault-injection")]
        self.stop_if_asked()?;
        let (light_mm, cands, gains, predicted) =
            self.choose(model, fusion, strategy, (t, prev), cam_mm)?;
        let config = self.config;
        let seed = self
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add((si * 1000 + t) as u64 * 2);
        let sat_dn = SATURATION_FRACTION * self.inp.sensor.full_well_e / self.inp.e_per_dn;
        let r = self.open_rig()?;
        let pos = r.move_to(cam_mm, light_mm)?;
        let lit = capture_unsaturated(r, config.camera.exposure_s, sat_dn, seed)?;
        r.camera.reseed(seed + 1);
        let dark = r.capture_dark()?;
        r.camera.set_exposure_s(config.camera.exposure_s)?;
        let name = strategy.name();
        let stem = format!("{name}_{t:03}");
        let lit_file = format!("frames/{stem}_lit.npy");
        let dark_file = format!("frames/{stem}_dark.npy");
        for (f, frame) in [(&lit_file, &lit), (&dark_file, &dark)] {
            self.write_frame(f, frame, (name, t), sat_dn)?;
        }
        self.captured_now += 1;
        Ok(JournalEntry {
            strategy: name.into(),
            view: t,
            camera_mm_commanded: cam_mm,
            light_mm_commanded: light_mm,
            camera_mm_reported: pos.camera_xy_mm,
            light_mm_reported: pos.light_xy_mm,
            led_duty: config.light.duty,
            exposure_s: lit.exposure_s,
            gain: lit.gain,
            frames_averaged: lit.frames_averaged,
            lit_file,
            dark_file,
            candidates_mm: cands,
            gains,
            predicted_gain: predicted,
            time: crate::io::time::now_utc(),
        })
    }

    /// A scan asked to stop after some new views (tests of resume) stops
    /// as if interrupted.
    #[cfg(feature = "fault-injection")]
    fn stop_if_asked(&self) -> Result<(), ScanError> {
        if self
            .settings
            .stop_after_views
            .is_some_and(|n| self.captured_now >= n)
        {
            return Err(ScanError::Hardware(HwError::new(
                crate::hw::ErrorKind::Interrupted,
                format!("stopped after {} new views (as asked)", self.captured_now),
            )));
        }
        Ok(())
    }

    /// The rig, opened (and its position established) at the first view
    /// captured.
    fn open_rig(&mut self) -> Result<&mut Rig, ScanError> {
        if self.rig.is_none() {
            let settings = self.settings;
            let r = Rig::open(
                self.config,
                RigOptions {
                    contents: TankContents::Model,
                    interrupt: self.interrupt.clone(),
                    render: settings.render,
                    time_scale: settings.time_scale,
                    #[cfg(feature = "fault-injection")]
                    faults: settings.faults.clone(),
                    #[cfg(feature = "fault-injection")]
                    camera_timeout_at_capture: settings.camera_timeout_at_capture,
                },
            )?;
            *self.rig = Some(r);
            self.rig.as_mut().expect("just set").establish_position()?;
        }
        Ok(self.rig.as_mut().expect("opened above"))
    }

    /// Write frame `f` of view `t` of strategy `name` into the run
    /// directory (a frame left there without a journal line is kept
    /// aside) and log it.
    fn write_frame(
        &self,
        f: &str,
        frame: &CapturedFrame,
        (name, t): (&str, usize),
        sat_dn: f64,
    ) -> Result<(), ScanError> {
        let path = self.settings.out.join(f);
        if let Some(aside) =
            crate::journal::set_aside_orphan(&path).map_err(|e| io_err(&path, e))?
        {
            crate::warnings::warn(format!(
                "{} had no journal line; kept as {}",
                path.display(),
                aside.display()
            ));
        }
        crate::io::npy::write_npy(&path, frame.width, frame.height, &frame.data)
            .map_err(|e| ScanError::io_from("frame", e))?;
        let max_dn = frame
            .data
            .iter()
            .fold(f64::MIN, |m, &v| m.max(f64::from(v)));
        tracing::info!(
            target: crate::logging::CAPTURE_TARGET,
            "{name} view {t}: {f} {}x{} px, exposure {} s, gain {}, {} frames averaged, max {max_dn} DN (saturation {sat_dn:.0} DN)",
            frame.width,
            frame.height,
            frame.exposure_s,
            frame.gain,
            frame.frames_averaged
        );
        Ok(())
    }

    /// The light of view `t`: v(0) and the fixed baseline beside the
    /// camera; NBUV the candidate with the largest predicted gain. Returns
    /// its position (mm), the candidates (mm), their gains and the chosen
    /// gain.
    #[allow(clippy::type_complexity)]
    // long: one view's light in order: v(0) and the fixed baseline at once, else the candidates, their clearance, the predictor's model and the choice
    fn choose(
        &self,
        model: &ScanModel,
        fusion: &Fusion,
        strategy: Strategy,
        (t, prev): (usize, Option<([f64; 2], [f64; 2])>),
        cam_mm: [f64; 2],
    ) -> Result<([f64; 2], Vec<[f64; 2]>, Vec<f64>, Option<f64>), ScanError> {
        let (geometry, plan) = (&self.config.geometry, self.plan);
        let beside = |off| ScanConfig::light_mm_for(geometry, cam_mm, off);
        if t == 0 {
            return Ok((beside(plan.initial_light_offset_mm), vec![], vec![], None));
        }
        if strategy == Strategy::Fixed {
            return Ok((beside(plan.fixed_light_offset_mm), vec![], vec![], None));
        }
        let template = LightTemplate {
            half_angle_rad: geometry.light_half_angle_rad,
            c0: self.inp.c0,
        };
        let env = self.config.plotter.envelope;
        let light_env = TravelEnvelope {
            min_m: geometry.light_origin_m
                + Vec3::new(env.min_mm[2] * 1e-3, env.min_mm[3] * 1e-3, -1.0),
            max_m: geometry.light_origin_m
                + Vec3::new(env.max_mm[2] * 1e-3, env.max_mm[3] * 1e-3, 1.0),
        };
        let radii_m: Vec<f64> = plan.candidate_radii_mm.iter().map(|r| r * 1e-3).collect();
        // rings around the light's position right beside the camera
        let centre = geometry.light_at(beside([0.0, 0.0])).position;
        let lights: Vec<SpotLight> = rings(
            centre,
            &radii_m,
            plan.candidate_azimuths,
            geometry.light_direction,
            template,
            &light_env,
        );
        let lights = match self.clearance {
            None => lights,
            Some(m) => {
                let state = crate::rig::state_at(geometry, cam_mm, cam_mm);
                let from = prev.map(|(c, l)| crate::rig::state_at(geometry, c, l));
                crate::plan::candidates::clear_of_collisions(
                    lights,
                    state.camera,
                    m,
                    from.as_ref().map(|f| (f, false)),
                    crate::rig::timing(self.config),
                    &|s| crate::rig::inside(geometry, &self.config.plotter.envelope, s),
                )
            }
        };
        if lights.is_empty() {
            return Err(ScanError::compute(format!(
                "no candidate light inside the envelope and clear of collisions at view {t}"
            )));
        }
        let cam = View {
            camera_position_m: geometry.camera_at(cam_mm).position(),
            camera_forward: geometry.camera_direction,
            camera_up: geometry.camera_up,
            light: lights[0],
        }
        .camera(model.intrinsics);
        // the predictor stands in for the frames' image model
        let scattering = fusion.scattering();
        tracing::info!(
            "view {t}: predictor's scattering gains: ambient {:.3}, backscatter {:.3}, blur {:.3}, model error {:.4}",
            scattering.ambient,
            scattering.backscatter,
            scattering.blur,
            scattering.model_rel_error
        );
        let scoped;
        let model = if scattering == model.scattering {
            model
        } else {
            scoped = model.with_scattering(scattering);
            &scoped
        };
        let predictor = PredictorSettings::default();
        let geom = CameraGeometry::compute(model, &cam, &predictor);
        let choice = choose_light(model, &geom, &lights, &fusion.faces.q_ml(), &predictor)
            .ok_or_else(|| ScanError::compute("no candidate"))?;
        Ok((
            to_mm(geometry.light_origin_m, lights[choice.index].position),
            lights
                .iter()
                .map(|l| to_mm(geometry.light_origin_m, l.position))
                .collect(),
            choice.gains.clone(),
            Some(choice.gain),
        ))
    }
}

/// The run's outputs: per strategy the fused mesh, maps and figures,
/// `summary.json`, `plan.json`, the plots and `report.html`.
fn finish(
    config: &RigConfig,
    inp: &Inputs,
    setup: &FuseSetup,
    out: &Path,
    results: Vec<(&str, Fusion, Vec<JournalEntry>)>,
) -> Result<ScanSummary, ScanError> {
    let faces: Vec<&crate::estimate::FaceFusion> =
        results.iter().map(|(_, f, _)| &f.faces).collect();
    let scanned = scanned_faces(&faces);
    let nf = setup.model.faces();
    let truth: Option<Vec<f64>> = inp
        .albedo_is_truth
        .then(|| (0..nf).map(|f| inp.surface.face_mean_albedo(f)).collect());
    let mut summary = ScanSummary {
        rig: config.path.display().to_string(),
        scanned_faces: scanned.iter().filter(|&&s| s).count(),
        strategies: Default::default(),
    };
    if summary.scanned_faces == 0 {
        return Err(ScanError::NoResult(format!(
            "no face of the mesh was seen in any view: check the mesh's placement, the camera path and [scan] altitude_m in {}",
            config.path.display()
        )));
    }
    for (name, fusion, entries) in &results {
        fusion.write_outputs(out, name, &inp.surface.mesh)?;
        let views = entries
            .iter()
            .map(|e| {
                let mut v = serde_json::to_value(e).unwrap_or_default();
                if let Some(m) = v.as_object_mut() {
                    m.remove("time");
                }
                v
            })
            .collect();
        summary.strategies.insert(
            name.to_string(),
            StrategySummary::new(&fusion.faces, &scanned, truth.as_deref(), views),
        );
    }
    check_figures(&summary)?;
    let text = serde_json::to_string_pretty(&summary)
        .map_err(|e| ScanError::io_from("summary.json", e))?;
    std::fs::write(out.join("summary.json"), text).map_err(|e| io_err(out, e))?;
    write_plan(out, &results)?;
    write_report(
        config,
        inp,
        out,
        &results,
        &summary,
        (&scanned, truth.as_deref()),
    )?;
    Ok(summary)
}

/// The run's charts and `report.html`.
fn write_report(
    config: &RigConfig,
    inp: &Inputs,
    out: &Path,
    results: &[(&str, Fusion, Vec<JournalEntry>)],
    summary: &ScanSummary,
    (scanned, truth): (&[bool], Option<&[f64]>),
) -> Result<(), ScanError> {
    let geometry = &config.geometry;
    let sigmas: Vec<Vec<f64>> = results.iter().map(|(_, f, _)| f.faces.sigma_ml()).collect();
    let albedos: Vec<Vec<f64>> = results.iter().map(|(_, f, _)| f.faces.rho_ml()).collect();
    let views: Vec<Vec<RunView>> = results
        .iter()
        .map(|(_, _, entries)| entries.iter().map(|e| run_view(geometry, e)).collect())
        .collect();
    let strategies: Vec<RunStrategy> = results
        .iter()
        .zip(&sigmas)
        .zip(&albedos)
        .zip(&views)
        .map(|((((name, _, _), sigma), albedo), views)| RunStrategy {
            name,
            summary: &summary.strategies[*name],
            albedo,
            sigma,
            views,
        })
        .collect();
    let plots = write_run_plots(out, &inp.surface.mesh, scanned, &strategies, truth)
        .map_err(|e| ScanError::io_from("run charts", e))?;
    let header = RunHeader {
        title: "nbuv scan",
        subtitle: format!(
            "rig: {} &middot; scanned faces: {}",
            crate::report::run::esc(&summary.rig),
            summary.scanned_faces
        ),
        camera_column: "camera mm",
        light_column: "light mm",
        links: vec![
            ("summary.json", "summary.json"),
            ("plan.json", "plan.json"),
            ("journal.jsonl", "journal"),
        ],
        context: crate::report::context::scan_context(config),
    };
    write_run_report(out, &header, &strategies, &plots).map_err(|e| io_err(out, e))
}

/// Every figure of merit of the run must be finite (a NaN is a result of
/// nonsense, never reported as a figure).
fn check_figures(summary: &ScanSummary) -> Result<(), ScanError> {
    for (name, s) in &summary.strategies {
        if let Some((field, v)) = s.non_finite() {
            return Err(ScanError::NoResult(format!(
                "{name}: {field} is {v}: the frames or the calibration hold values the estimator cannot use"
            )));
        }
    }
    Ok(())
}

/// A journalled view as the plots and the report show it.
fn run_view(geometry: &crate::hw::sim::SimRigGeometry, e: &JournalEntry) -> RunView {
    let c = geometry.camera_at(e.camera_mm_reported).position();
    let l = geometry.light_at(e.light_mm_reported).position;
    RunView {
        view: e.view,
        camera_xy_m: [c.x, c.y],
        light_xy_m: [l.x, l.y],
        camera_label: format!(
            "{:.1}, {:.1}",
            e.camera_mm_reported[0], e.camera_mm_reported[1]
        ),
        light_label: format!(
            "{:.1}, {:.1}",
            e.light_mm_reported[0], e.light_mm_reported[1]
        ),
        predicted_gain: e.predicted_gain,
        candidates: e
            .candidates_mm
            .iter()
            .zip(&e.gains)
            .map(|(mm, &g)| {
                let p = geometry.light_at(*mm).position;
                ([p.x, p.y], g)
            })
            .collect(),
        frame_href: e.lit_file.clone(),
        stem: e.lit_file.trim_end_matches("_lit.npy").to_string(),
    }
}

/// `plan.json`: the plan carried out, per strategy and view the commanded
/// positions, the candidates and their predicted gains.
fn write_plan(out: &Path, results: &[(&str, Fusion, Vec<JournalEntry>)]) -> Result<(), ScanError> {
    let plan: serde_json::Value = results
        .iter()
        .map(|(name, _, entries)| {
            let views: Vec<serde_json::Value> = entries
                .iter()
                .map(|e| {
                    serde_json::json!({
                        "view": e.view,
                        "camera_mm": e.camera_mm_commanded,
                        "light_mm": e.light_mm_commanded,
                        "candidates_mm": e.candidates_mm,
                        "predicted_gains": e.gains,
                        "chosen_gain": e.predicted_gain,
                    })
                })
                .collect();
            (name.to_string(), serde_json::Value::Array(views))
        })
        .collect::<serde_json::Map<_, _>>()
        .into();
    std::fs::write(
        out.join("plan.json"),
        serde_json::to_string_pretty(&plan).map_err(|e| ScanError::io_from("plan.json", e))?,
    )
    .map_err(|e| io_err(out, e))
}
