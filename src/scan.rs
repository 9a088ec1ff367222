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

use std::fs::OpenOptions;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::calibrate::files::{read_medium_file, read_sensor_file};
use crate::config::{RigConfig, ScanConfig, ScanSurface};
use crate::estimate::atlas::{Atlas, FrameView, TexelFusion};
use crate::estimate::{
    descatter, entropy_sum, total_uncertainty, DescatterOptions, FaceFusion, QualityParams,
    ViewQuality,
};
use crate::geometry::{Albedo, Bvh, SpotLight, Surface};
use crate::hw::{HwError, Plotter};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};
use crate::plan::candidates::{rings, LightTemplate, TravelEnvelope};
use crate::plan::frames::render_view;
use crate::plan::model::r_min_from_nadir;
use crate::plan::{choose_light, CameraGeometry, PredictorSettings, ScanModel, View};
use crate::render::RenderSettings;
use crate::report::top_view::{positions_png, sigma_png, PathPanel};
use crate::rig::{Rig, RigOptions, TankContents};

/// Why a scan stopped.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// The rig failed (alarm, reset, vanished port, time-out, Ctrl-C).
    #[error("rig: {0}")]
    Hardware(#[from] HwError),
    /// Bad configuration or run directory.
    #[error("{0}")]
    Config(String),
    /// Reading or writing the run directory failed.
    #[error("run directory: {0}")]
    Io(String),
    /// Estimation or planning rejected its input.
    #[error("{0}")]
    Compute(String),
}

impl ScanError {
    /// Process exit code: 2 configuration, 3 hardware fault, 4 run
    /// directory, 5 computation, 130 interrupted (Ctrl-C).
    pub fn exit_code(&self) -> u8 {
        match self {
            ScanError::Hardware(e) if e.kind() == crate::hw::ErrorKind::Interrupted => 130,
            ScanError::Hardware(_) => 3,
            ScanError::Config(_) => 2,
            ScanError::Io(_) => 4,
            ScanError::Compute(_) => 5,
        }
    }
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ScanError {
    ScanError::Io(format!("{}: {e}", path.display()))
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
    pub stop_after_views: Option<usize>,
    /// Views of the path to take (default: all).
    pub views: Option<usize>,
    /// Emulated time scale of the simulated plotter (tests).
    pub time_scale: Option<f64>,
    /// Renderer settings for the model's E and B (and the simulated camera).
    pub render: RenderSettings,
    /// Faults armed in the simulated boards (tests).
    pub faults: Vec<Vec<nbuv_emulator::Fault>>,
    /// Only re-fuse the recorded frames (`nbuv fuse`): never open the rig;
    /// a view missing from the journal is an error.
    pub fuse_only: bool,
    /// The simulated camera times out at this capture (tests).
    pub camera_timeout_at_capture: Option<usize>,
}

/// More than this fraction of saturated pixels in a lit frame: retake at
/// half the exposure.
const SATURATED_FRACTION_MAX: f64 = 0.002;
/// Retakes at most.
const RETAKES_MAX: usize = 4;

/// One journal line: a captured view, written before it is fused.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JournalEntry {
    pub strategy: String,
    pub view: usize,
    pub camera_mm_commanded: [f64; 2],
    pub light_mm_commanded: [f64; 2],
    pub camera_mm_reported: [f64; 2],
    pub light_mm_reported: [f64; 2],
    pub led_duty: f64,
    pub exposure_s: f64,
    pub gain: f64,
    pub frames_averaged: usize,
    pub lit_file: String,
    pub dark_file: String,
    /// Candidate light positions (mm) and their predicted gains (NBUV).
    pub candidates_mm: Vec<[f64; 2]>,
    pub gains: Vec<f64>,
    pub predicted_gain: Option<f64>,
    pub time: String,
}

/// The result of one strategy.
#[derive(Debug, Clone, Serialize)]
pub struct StrategySummary {
    pub total_uncertainty: f64,
    pub entropy: f64,
    /// lambda-weighted RMSE of the per-face albedo against the simulated
    /// truth, over the scanned faces (None on a real rig).
    pub albedo_rmse: Option<f64>,
    /// The views as journalled, without their time stamps (so that a
    /// resumed run's summary equals an uninterrupted one's).
    pub views: Vec<serde_json::Value>,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct ScanSummary {
    pub rig: String,
    pub scanned_faces: usize,
    pub strategies: std::collections::BTreeMap<String, StrategySummary>,
}

/// What the estimator needs to know of the rig.
struct Inputs {
    surface: Surface,
    /// Whether `surface.albedo` is the truth (the simulated rig's scene).
    albedo_is_truth: bool,
    medium: Medium,
    c0: f64,
    sensor: Sensor,
    e_per_dn: f64,
}

/// The model's surface (`[scan]`: a built-in scene or a mesh file) and
/// what the calibration files say; on the simulated rig a missing file
/// falls back on the simulated truth, on a real rig it is an error.
fn inputs(config: &RigConfig, scan: &ScanConfig) -> Result<Inputs, ScanError> {
    let sim = config.sim.as_ref();
    let (surface, albedo_is_truth) = match &scan.surface {
        ScanSurface::Builtin(name) => {
            let scene = crate::scenes::builtin(name)
                .ok_or_else(|| ScanError::Config(format!("unknown scene {name:?}")))?;
            (scene.surface, sim.is_some_and(|s| &s.scene == name))
        }
        ScanSurface::File { path, albedo } => {
            let mesh = crate::geometry::load_mesh(path).map_err(|e| {
                ScanError::Config(format!("{}: scan.mesh: {e}", config.path.display()))
            })?;
            (Surface::new(mesh, Albedo::Uniform(*albedo)), false)
        }
    };
    let bad = |e: crate::calibrate::CalibrationError| ScanError::Config(e.to_string());
    let (medium, c0) = match (read_medium_file(&config.calibration.medium).map_err(bad)?, sim) {
        (Some(m), _) => (m.medium, m.c0),
        (None, Some(sim)) => {
            eprintln!(
                "warning: {} not found: descattering with the simulated truth; run `nbuv calibrate medium` first",
                config.calibration.medium.display()
            );
            (sim.medium, sim.c0)
        }
        (None, None) => {
            return Err(ScanError::Config(format!(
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
        (None, Some(sim)) => sim.sensor,
        (None, None) => {
            return Err(ScanError::Config(format!(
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
    })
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

fn scan_with(
    config: &RigConfig,
    settings: &ScanSettings,
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
    mut progress: impl FnMut(&str, usize, usize, Option<f64>),
    rig: &mut Option<Rig>,
) -> Result<ScanSummary, ScanError> {
    let plan = config.scan.as_ref().ok_or_else(|| {
        ScanError::Config(format!(
            "{}: no [scan] section: the scan needs the mesh (`surface` or `mesh`), `altitude_m`, `camera_path_mm`, the light offsets and `candidate_radii_mm` (see the default rig.toml)",
            config.path.display()
        ))
    })?;
    let seed = config.sim.as_ref().map_or(0, |s| s.seed);
    let inp = inputs(config, plan)?;
    let out = &settings.out;
    let journal_path = out.join("journal.jsonl");
    if journal_path.exists() && !settings.resume {
        return Err(ScanError::Config(format!(
            "{} already holds a scan; pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    std::fs::create_dir_all(out.join("frames")).map_err(|e| io_err(out, e))?;
    let recorded: Vec<JournalEntry> = match std::fs::File::open(&journal_path) {
        Ok(f) => std::io::BufReader::new(f)
            .lines()
            .enumerate()
            .map(|(n, l)| {
                let l = l.map_err(|e| io_err(&journal_path, e))?;
                serde_json::from_str(&l)
                    .map_err(|e| io_err(&journal_path, format!("line {}: {e}", n + 1)))
            })
            // a line torn by a power cut is the only one that can be partial: the last
            .take_while(|r| r.is_ok())
            .collect::<Result<_, _>>()?,
        Err(_) => Vec::new(),
    };

    let bvh = Bvh::new(&inp.surface.mesh);
    let k = config.camera.intrinsics;
    let r_min = r_min_from_nadir(&k, plan.altitude_m, 0.25);
    let model = ScanModel::new(
        &inp.surface,
        &bvh,
        inp.medium,
        inp.sensor,
        k,
        0.5,
        QualityParams::new(r_min),
    );
    let geometry = &config.geometry;
    let template = LightTemplate {
        half_angle_rad: geometry.light_half_angle_rad,
        c0: inp.c0,
    };
    let env = config.plotter.envelope;
    let light_env = TravelEnvelope {
        min_m: geometry.light_origin_m
            + Vec3::new(env.min_mm[2] * 1e-3, env.min_mm[3] * 1e-3, -1.0),
        max_m: geometry.light_origin_m + Vec3::new(env.max_mm[2] * 1e-3, env.max_mm[3] * 1e-3, 1.0),
    };
    let n_views = settings
        .views
        .unwrap_or(plan.camera_path_mm.len())
        .min(plan.camera_path_mm.len());
    let cams: Vec<[f64; 2]> = plan.camera_path_mm[..n_views].to_vec();
    let radii_m: Vec<f64> = plan.candidate_radii_mm.iter().map(|r| r * 1e-3).collect();
    let predictor = PredictorSettings::default();
    let atlas = Arc::new(
        Atlas::build(&inp.surface.mesh, r_min)
            .map_err(|e| ScanError::Compute(format!("texture atlas: {e}")))?,
    );
    let opts = DescatterOptions::new(model.rho_bar, inp.sensor.read_noise_e);
    let sat_dn = 0.98 * inp.sensor.full_well_e / inp.e_per_dn;

    let mut captured_now = 0usize;
    let mut summary = ScanSummary {
        rig: config.path.display().to_string(),
        scanned_faces: 0,
        strategies: Default::default(),
    };
    let mut q_sums: Vec<Vec<f64>> = Vec::new();
    let mut results = Vec::new();
    let mut journal = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&journal_path)
        .map_err(|e| io_err(&journal_path, e))?;

    for (si, &strategy) in settings.strategies.iter().enumerate() {
        let name = strategy.name();
        let mut fusion = FaceFusion::new(model.lambda.clone());
        let mut texels = TexelFusion::new(atlas.clone());
        let mut entries = Vec::new();
        for (t, &cam_mm) in cams.iter().enumerate() {
            let c = geometry.camera_at(cam_mm).position();
            let done = recorded
                .iter()
                .find(|e| e.strategy == name && e.view == t)
                .cloned();
            let entry = match done {
                Some(e) => e,
                None => {
                    if settings.fuse_only {
                        return Err(ScanError::Config(format!(
                            "{}: view {t} of {name} is not in the journal; `nbuv fuse` needs a complete scan (continue it with `nbuv scan --resume`)",
                            journal_path.display()
                        )));
                    }
                    if settings.stop_after_views.is_some_and(|n| captured_now >= n) {
                        return Err(ScanError::Hardware(HwError::new(
                            crate::hw::ErrorKind::Interrupted,
                            format!("stopped after {captured_now} new views (as asked)"),
                        )));
                    }
                    // choose the light
                    let beside = |off| ScanConfig::light_mm_for(geometry, cam_mm, off);
                    let (light_mm, cands, gains, predicted) = if t == 0 {
                        (beside(plan.initial_light_offset_mm), vec![], vec![], None)
                    } else if strategy == Strategy::Fixed {
                        (beside(plan.fixed_light_offset_mm), vec![], vec![], None)
                    } else {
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
                        if lights.is_empty() {
                            return Err(ScanError::Compute(format!(
                                "no candidate light inside the envelope at view {t}"
                            )));
                        }
                        let cam = View {
                            camera_position_m: c,
                            camera_forward: geometry.camera_direction,
                            light: lights[0],
                        }
                        .camera(k);
                        let geom = CameraGeometry::compute(&model, &cam, &predictor);
                        let choice =
                            choose_light(&model, &geom, &lights, &fusion.q_ml(), &predictor)
                                .ok_or_else(|| ScanError::Compute("no candidate".into()))?;
                        (
                            to_mm(geometry.light_origin_m, lights[choice.index].position),
                            lights
                                .iter()
                                .map(|l| to_mm(geometry.light_origin_m, l.position))
                                .collect(),
                            choice.gains.clone(),
                            Some(choice.gain),
                        )
                    };
                    if rig.is_none() {
                        let r = Rig::open(
                            config,
                            RigOptions {
                                contents: TankContents::Model,
                                interrupt: interrupt.clone(),
                                render: settings.render,
                                time_scale: settings.time_scale,
                                faults: settings.faults.clone(),
                                camera_timeout_at_capture: settings.camera_timeout_at_capture,
                            },
                        )?;
                        *rig = Some(r);
                        rig.as_mut().expect("just set").plotter.home()?;
                    }
                    let r = rig.as_mut().expect("opened above");
                    let pos = r.move_to(cam_mm, light_mm)?;
                    let base = seed
                        .wrapping_mul(1_000_003)
                        .wrapping_add((si * 1000 + t) as u64 * 2);
                    // lower the exposure and retake while pixels saturate
                    let mut exposure = config.camera.exposure_s;
                    r.camera.set_exposure_s(exposure)?;
                    let mut retake = 0;
                    let lit = loop {
                        r.camera.reseed(base + 100 * retake as u64);
                        let lit = r.capture_lit()?;
                        let n_sat = lit.data.iter().filter(|&&v| v as f64 >= sat_dn).count();
                        if (n_sat as f64) <= SATURATED_FRACTION_MAX * lit.data.len() as f64
                            || retake >= RETAKES_MAX
                        {
                            break lit;
                        }
                        retake += 1;
                        exposure *= 0.5;
                        r.camera.set_exposure_s(exposure)?;
                    };
                    r.camera.reseed(base + 1);
                    let dark = r.capture_dark()?;
                    r.camera.set_exposure_s(config.camera.exposure_s)?;
                    let stem = format!("{name}_{t:03}");
                    let lit_file = format!("frames/{stem}_lit.npy");
                    let dark_file = format!("frames/{stem}_dark.npy");
                    for (f, frame) in [(&lit_file, &lit), (&dark_file, &dark)] {
                        crate::io::npy::write_npy(
                            out.join(f),
                            frame.width,
                            frame.height,
                            &frame.data,
                        )
                        .map_err(|e| ScanError::Io(e.to_string()))?;
                    }
                    let e = JournalEntry {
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
                    };
                    let line =
                        serde_json::to_string(&e).map_err(|x| ScanError::Io(x.to_string()))?;
                    writeln!(journal, "{line}").map_err(|x| io_err(&journal_path, x))?;
                    journal.sync_all().map_err(|x| io_err(&journal_path, x))?;
                    captured_now += 1;
                    e
                }
            };
            // fuse the recorded frames at the reported positions
            let (w, h, lit) = crate::io::npy::read_npy::<f32>(out.join(&entry.lit_file))
                .map_err(|e| ScanError::Io(e.to_string()))?;
            let (_, _, dark) = crate::io::npy::read_npy::<f32>(out.join(&entry.dark_file))
                .map_err(|e| ScanError::Io(e.to_string()))?;
            let view = View {
                camera_position_m: geometry.camera_at(entry.camera_mm_reported).position(),
                camera_forward: geometry.camera_direction,
                // C0 was calibrated at the configured exposure and duty
                light: SpotLight {
                    c0: inp.c0
                        * (entry.exposure_s / config.camera.exposure_s)
                        * (entry.led_duty / config.light.duty),
                    ..geometry.light_at(entry.light_mm_reported)
                },
            };
            let predicted = render_view(&model, &view, &settings.render);
            if (predicted.width, predicted.height) != (w, h) {
                return Err(ScanError::Io(format!(
                    "{}: {w} x {h} frame, the camera is {} x {}",
                    entry.lit_file, predicted.width, predicted.height
                )));
            }
            let electrons: Vec<f32> = lit
                .iter()
                .zip(&dark)
                .map(|(l, d)| ((l - d) as f64 * inp.e_per_dn) as f32)
                .collect();
            let saturated: Vec<bool> = lit.iter().map(|&v| v as f64 >= sat_dn).collect();
            let d = descatter(
                w,
                h,
                &electrons,
                &predicted.backscatter,
                &predicted.signal,
                &saturated,
                &opts,
            )
            .map_err(|e| ScanError::Compute(e.to_string()))?;
            let stem = entry.lit_file.trim_end_matches("_lit.npy");
            let sigma_img: Vec<f32> = d
                .variance
                .iter()
                .zip(&d.valid)
                .map(|(v, &ok)| if ok { v.sqrt() } else { f32::NAN })
                .collect();
            let rho_img: Vec<f32> = d
                .rho_hat
                .iter()
                .zip(&d.valid)
                .map(|(r, &ok)| if ok { *r } else { f32::NAN })
                .collect();
            crate::io::exr::write_exr_f32(out.join(format!("{stem}_rho_hat.exr")), w, h, &rho_img)
                .and_then(|_| {
                    crate::io::exr::write_exr_f32(
                        out.join(format!("{stem}_sigma.exr")),
                        w,
                        h,
                        &sigma_img,
                    )
                })
                .map_err(|e| ScanError::Io(e.to_string()))?;
            let q = ViewQuality::from_frame(
                &predicted.face_id,
                &d,
                inp.surface.mesh.areas_m2(),
                &model.quality,
            )
            .map_err(|e| ScanError::Compute(e.to_string()))?;
            fusion
                .add_view(&q)
                .map_err(|e| ScanError::Compute(e.to_string()))?;
            texels
                .add_view(
                    &view.camera(k),
                    &bvh,
                    FrameView {
                        width: w as u32,
                        height: h as u32,
                        rho_hat: &d.rho_hat,
                        variance: &d.variance,
                        valid: &d.valid,
                    },
                )
                .map_err(|e| ScanError::Compute(e.to_string()))?;
            progress(name, t, cams.len(), entry.predicted_gain);
            entries.push(entry);
        }
        q_sums.push(fusion.q_ml());
        results.push((name, fusion, texels, entries));
    }
    // the scanned surface: faces some strategy saw
    let nf = model.faces();
    let prior = crate::estimate::Q_PRIOR;
    let scanned: Vec<bool> = (0..nf)
        .map(|f| q_sums.iter().any(|q| q[f] > prior * (1.0 + 1e-12)))
        .collect();
    summary.scanned_faces = scanned.iter().filter(|&&s| s).count();
    let truth: Option<Vec<f64>> = inp
        .albedo_is_truth
        .then(|| (0..nf).map(|f| inp.surface.face_mean_albedo(f)).collect());
    let mut sigmas: Vec<(String, Vec<f64>)> = Vec::new();
    let mut paths: Vec<(String, Vec<JournalEntry>)> = Vec::new();
    for (name, fusion, texels, entries) in results {
        let sigma = fusion.sigma_ml();
        sigmas.push((name.to_string(), sigma.clone()));
        paths.push((name.to_string(), entries.clone()));
        let rho = fusion.rho_ml();
        let q = fusion.q_ml();
        let pick = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&scanned)
                .map(|(x, &s)| if s { *x } else { 0.0 })
                .collect()
        };
        let lam = pick(&model.lambda);
        let (mut se, mut wsum) = (0.0, 0.0);
        if let Some(truth) = &truth {
            for f in 0..nf {
                if scanned[f] {
                    se += model.lambda[f] * (rho[f] - truth[f]).powi(2);
                    wsum += model.lambda[f];
                }
            }
        }
        crate::report::write_fusion_outputs(out, name, &inp.surface.mesh, &texels, &rho, &sigma)
            .map_err(|e| ScanError::Io(e.to_string()))?;
        summary.strategies.insert(
            name.to_string(),
            StrategySummary {
                total_uncertainty: total_uncertainty(&lam, &sigma),
                entropy: entropy_sum(&lam, &q),
                albedo_rmse: (wsum > 0.0).then(|| (se / wsum).sqrt()),
                views: entries
                    .iter()
                    .map(|e| {
                        let mut v = serde_json::to_value(e).unwrap_or_default();
                        if let Some(m) = v.as_object_mut() {
                            m.remove("time");
                        }
                        v
                    })
                    .collect(),
            },
        );
    }
    let text = serde_json::to_string_pretty(&summary).map_err(|e| ScanError::Io(e.to_string()))?;
    std::fs::write(out.join("summary.json"), text).map_err(|e| io_err(out, e))?;
    // the plan that was carried out: per strategy and view, the commanded
    // positions, the candidates and their predicted gains
    let plan: serde_json::Value = paths
        .iter()
        .map(|(name, entries)| {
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
            (name.clone(), serde_json::Value::Array(views))
        })
        .collect::<serde_json::Map<_, _>>()
        .into();
    std::fs::write(
        out.join("plan.json"),
        serde_json::to_string_pretty(&plan).map_err(|e| ScanError::Io(e.to_string()))?,
    )
    .map_err(|e| io_err(out, e))?;
    write_plots(out, geometry, &inp.surface.mesh, &scanned, &sigmas, &paths)
        .map_err(|e| ScanError::Io(e.to_string()))?;
    write_report(out, &summary).map_err(|e| io_err(out, e))?;
    Ok(summary)
}

/// The run's PNG plots: the camera and light path of each strategy,
/// the predicted gain per view, a histogram of the per-face sigma, and the
/// per-face sigma of every strategy side by side (top view).
fn write_plots(
    out: &Path,
    geometry: &crate::hw::sim::SimRigGeometry,
    mesh: &crate::geometry::Mesh,
    scanned: &[bool],
    sigmas: &[(String, Vec<f64>)],
    paths: &[(String, Vec<JournalEntry>)],
) -> Result<(), crate::io::OutputError> {
    use crate::io::plot::{xy_plot, PlotSpec, Series};
    const COLORS: [[u8; 3]; 4] = [[220, 40, 30], [40, 90, 200], [30, 160, 60], [200, 140, 0]];
    let spec = |title, x, y, log_y| PlotSpec {
        title,
        x_label: x,
        y_label: y,
        log_x: false,
        log_y,
        width: 640,
        height: 420,
    };
    // path: cameras and lights over the mesh, at the reported positions
    let panels: Vec<PathPanel> = paths
        .iter()
        .map(|(name, entries)| PathPanel {
            name: name.clone(),
            stops: entries
                .iter()
                .map(|e| {
                    let c = geometry.camera_at(e.camera_mm_reported).position();
                    let l = geometry.light_at(e.light_mm_reported).position;
                    ([c.x, c.y], [l.x, l.y])
                })
                .collect(),
        })
        .collect();
    positions_png(&out.join("path.png"), mesh, &panels)?;
    // predicted gain per view
    let gains: Vec<(String, Vec<(f64, f64)>)> = paths
        .iter()
        .map(|(n, e)| {
            (
                n.to_uppercase(),
                e.iter()
                    .filter_map(|v| v.predicted_gain.map(|g| (v.view as f64, g)))
                    .collect(),
            )
        })
        .collect();
    let series: Vec<Series> = gains
        .iter()
        .enumerate()
        .map(|(i, (n, p))| Series {
            name: n,
            points: p,
            color: COLORS[i % 4],
            line: true,
        })
        .collect();
    xy_plot(
        out.join("gain.png"),
        &spec(
            "PREDICTED GAIN OF THE CHOSEN LIGHT",
            "VIEW",
            "GAIN NATS",
            false,
        ),
        &series,
    )?;
    // sigma histogram over the scanned faces (log bins)
    let bins: Vec<f64> = (0..=40)
        .map(|i| 10f64.powf(-3.0 + 2.5 * i as f64 / 40.0))
        .collect();
    let hist: Vec<(String, Vec<(f64, f64)>)> = sigmas
        .iter()
        .map(|(n, sg)| {
            let mut c = vec![0.0f64; bins.len() - 1];
            for (f, &v) in sg.iter().enumerate() {
                if scanned[f] {
                    if let Some(b) = bins.windows(2).position(|w| v >= w[0] && v < w[1]) {
                        c[b] += 1.0;
                    }
                }
            }
            let pts = c
                .iter()
                .enumerate()
                .map(|(b, &k)| ((bins[b] * bins[b + 1]).sqrt(), k.max(0.5)))
                .collect();
            (n.to_uppercase(), pts)
        })
        .collect();
    let series: Vec<Series> = hist
        .iter()
        .enumerate()
        .map(|(i, (n, p))| Series {
            name: n,
            points: p,
            color: COLORS[i % 4],
            line: true,
        })
        .collect();
    let mut hs = spec(
        "PER-FACE SIGMA OVER THE SCANNED FACES",
        "SIGMA",
        "FACES",
        true,
    );
    hs.log_x = true;
    xy_plot(out.join("sigma_histogram.png"), &hs, &series)?;
    // per-face sigma side by side, top view
    let sg: Vec<(&str, &[f64])> = sigmas
        .iter()
        .map(|(n, v)| (n.as_str(), v.as_slice()))
        .collect();
    sigma_png(&out.join("sigma_maps.png"), mesh, &sg)
}

/// The fields of a journalled view the report shows.
#[derive(Deserialize)]
struct ViewRow {
    view: usize,
    camera_mm_reported: [f64; 2],
    light_mm_reported: [f64; 2],
    predicted_gain: Option<f64>,
    lit_file: String,
}

/// A self-contained `report.html` linking the run's outputs.
fn write_report(out: &Path, s: &ScanSummary) -> std::io::Result<()> {
    let mut html = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>nbuv scan</title>\
         <style>body{font-family:sans-serif;margin:2em}td,th{padding:4px 10px;border-bottom:1px solid #ddd}</style>\
         </head><body><h1>nbuv scan</h1>",
    );
    html += &format!(
        "<p>rig: {} &middot; scanned faces: {}</p>",
        s.rig, s.scanned_faces
    );
    html += "<table><tr><th>strategy</th><th>total uncertainty U</th><th>entropy</th><th>albedo RMSE</th><th>outputs</th></tr>";
    for (name, st) in &s.strategies {
        html += &format!(
            "<tr><td>{name}</td><td>{:.3}</td><td>{:.1}</td><td>{}</td><td>\
             <a href=\"{name}.obj\">textured mesh (OBJ)</a> &middot; <a href=\"{name}_albedo.png\">albedo</a> &middot; \
             <a href=\"{name}_sigma.png\">sigma</a> &middot; <a href=\"{name}_faces.ply\">PLY</a></td></tr>",
            st.total_uncertainty,
            st.entropy,
            st.albedo_rmse.map_or("-".into(), |r| format!("{r:.4}"))
        );
    }
    html += "</table><h2>Plots</h2><p><img src=\"path.png\" alt=\"path\"> <img src=\"gain.png\" alt=\"gain per view\"></p>\
             <p><img src=\"sigma_maps.png\" alt=\"per-face sigma\"> <img src=\"sigma_histogram.png\" alt=\"sigma histogram\"></p>\
             <p><a href=\"path.png\">path.png</a> &middot; <a href=\"gain.png\">gain.png</a> &middot; \
             <a href=\"sigma_maps.png\">sigma_maps.png</a> &middot; <a href=\"sigma_histogram.png\">sigma_histogram.png</a></p>";
    html += "<h2>Views</h2><p><a href=\"summary.json\">summary.json</a> &middot; <a href=\"plan.json\">plan.json</a> &middot; <a href=\"journal.jsonl\">journal</a></p>";
    for (name, st) in &s.strategies {
        html += &format!("<h3>{name}</h3><table><tr><th>view</th><th>camera mm</th><th>light mm</th><th>predicted gain</th><th>frame</th></tr>");
        for v in &st.views {
            let Ok(e) = serde_json::from_value::<ViewRow>(v.clone()) else {
                continue;
            };
            let stem = e.lit_file.trim_end_matches("_lit.npy");
            html += &format!(
                "<tr><td>{}</td><td>{:.1}, {:.1}</td><td>{:.1}, {:.1}</td><td>{}</td><td><a href=\"{}\">lit</a> &middot; <a href=\"{stem}_rho_hat.exr\">rho_hat</a> &middot; <a href=\"{stem}_sigma.exr\">sigma</a></td></tr>",
                e.view,
                e.camera_mm_reported[0],
                e.camera_mm_reported[1],
                e.light_mm_reported[0],
                e.light_mm_reported[1],
                e.predicted_gain.map_or("-".into(), |g| format!("{g:.1}")),
                e.lit_file
            );
        }
        html += "</table>";
    }
    html += "</body></html>\n";
    std::fs::write(out.join("report.html"), html)
}
