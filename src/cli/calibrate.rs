//! `nbuv calibrate medium|sensor|intrinsics`: run the calibrations on the
//! rig (real or simulated) and write `calibration/*.toml`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::calibrate::cone::fit_cone;
use crate::calibrate::files::read_sensor_file;
use crate::calibrate::medium::{
    fit_medium, model_image, multiple::fit_medium_multiple, multiple::MultipleOptions, MediumFit,
    MediumFitOptions, OmegaFit, Sheet, SheetFrame,
};
use crate::calibrate::ptc::{photon_transfer, PtcOptions, SensorCalibration};
use crate::calibrate::Estimate;
use crate::config::RigConfig;
use crate::hw::Plotter;
use crate::rig::{Rig, RigOptions, TankContents};

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The rig file.
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Where to write the result (default: the path `rig.toml` names).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Medium fit: also fit the single-scattering albedo omega (bounded
    /// to [0, 1]).
    #[arg(long)]
    pub fit_omega: bool,
    /// Medium fit: hold omega at this value in [0, 1] [default: 1].
    #[arg(long, conflicts_with = "fit_omega")]
    pub omega: Option<f64>,
    /// Medium fit: also fit a constant offset (residual black level), e-.
    #[arg(long)]
    pub fit_offset: bool,
    /// Medium fit: the white sheet's frames from disk, a frame-set manifest
    /// with a [sheet] section, instead of the rig [default output: the
    /// manifest's `medium`, else calibration/medium.toml].
    #[arg(long, value_name = "MANIFEST")]
    pub frames: Option<PathBuf>,
    /// Medium fit: the sheet's albedo (instead of the manifest's or the
    /// rig's).
    #[arg(long)]
    pub sheet_albedo: Option<f64>,
    /// Medium fit: the image model. `single`: single scattering (fast; what
    /// descattering uses today). `multiple`: every order of scattering,
    /// path traced at the fitted pixels and reweighted (minutes; needed in
    /// turbid water, where the single-scatter fit is far off and says so).
    #[arg(long, value_enum, default_value_t = MediumModel::Single)]
    pub model: MediumModel,
    /// Medium fit with `--model multiple`: paths traced per fitted pixel.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(2..=1 << 20))]
    pub spp: u64,
}

/// The image model a medium fit uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MediumModel {
    /// Single scattering.
    Single,
    /// Every order of scattering.
    Multiple,
}

impl MediumModel {
    /// The model's name in files.
    pub fn kind(self) -> crate::render::multiple::ImageModelKind {
        match self {
            MediumModel::Single => crate::render::multiple::ImageModelKind::Single,
            MediumModel::Multiple => crate::render::multiple::ImageModelKind::Multiple,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct IntrinsicsArgs {
    /// The rig file (its camera size is checked against the import).
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// OpenCV FileStorage or ROS camera_info YAML to import.
    #[arg(long)]
    pub import: PathBuf,
    /// Output file.
    #[arg(long, default_value = "calibration/intrinsics.toml")]
    pub out: PathBuf,
}

/// The sensor numbers the medium fit needs, from `sensor.toml` if present.
#[derive(Debug, Clone, Copy)]
struct SensorUse {
    gain_e_per_dn: f64,
    read_noise_e: f64,
    full_well_e: f64,
    from_file: bool,
}

fn load_sensor(path: &Path) -> Result<Option<SensorUse>> {
    Ok(read_sensor_file(path)?.map(|s| SensorUse {
        gain_e_per_dn: s.gain_e_per_dn,
        read_noise_e: s.read_noise_e,
        full_well_e: s.full_well_e,
        from_file: true,
    }))
}

fn est(e: &Estimate) -> toml::Value {
    toml::Value::Table(toml::map::Map::from_iter([
        ("value".to_string(), toml::Value::Float(e.value)),
        ("std_error".to_string(), toml::Value::Float(e.std_error)),
    ]))
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    if let Some(d) = path.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn open_sheet_rig(config: &RigConfig) -> Result<Rig> {
    let mut rig = Rig::open(
        config,
        RigOptions {
            contents: TankContents::Sheet,
            interrupt: Some(super::shared::interrupt_flag()),
            ..RigOptions::default()
        },
    )
    .with_context(|| format!("opening the rig of {}", config.path.display()))?;
    eprintln!("homing ...");
    rig.plotter.home().context("homing")?;
    Ok(rig)
}

/// The white sheet's frames and what the fit needs to know of them.
struct SheetInput {
    sheet: Sheet,
    frames: Vec<SheetFrame>,
    read_noise_e: f64,
    sensor_from_file: bool,
    /// Exposure at which the fitted C0 holds (the frames' reference), s.
    exposure_s: f64,
    /// Where the frames came from: `("rig", file)` or `("frames", manifest)`.
    source: (&'static str, String),
    /// Where the result goes without --out.
    default_out: PathBuf,
    /// The simulated truth, to print beside the fit.
    truth: Option<String>,
}

pub fn medium(a: CalibrateArgs) -> Result<()> {
    let omega = match (a.fit_omega, a.omega) {
        (true, _) => OmegaFit::Fitted,
        (false, Some(w)) if (0.0..=1.0).contains(&w) => OmegaFit::Held(w),
        (false, Some(w)) => bail!("--omega must be in [0, 1], got {w}"),
        (false, None) => OmegaFit::Held(1.0),
    };
    let mut input = match &a.frames {
        Some(manifest) => sheet_from_frames(manifest)?,
        None => sheet_from_rig(&a.rig)?,
    };
    if let Some(albedo) = a.sheet_albedo {
        if !(albedo > 0.0 && albedo <= 1.5) {
            bail!("--sheet-albedo must be in (0, 1.5], got {albedo}");
        }
        input.sheet.albedo = albedo;
    }
    let opts = MediumFitOptions {
        read_noise_e: input.read_noise_e,
        omega,
        fit_offset: a.fit_offset,
        ..MediumFitOptions::default()
    };
    let out = a.out.clone().unwrap_or_else(|| input.default_out.clone());
    let model = match a.model {
        MediumModel::Single => None,
        MediumModel::Multiple => {
            let spp = a.spp as usize;
            Some(MultipleOptions {
                spp,
                first_spp: spp.min(MultipleOptions::default().first_spp),
                ..MultipleOptions::default()
            })
        }
    };
    fit_and_write(input, &opts, model.as_ref(), &out)
}

/// The sheet frames captured on the rig of `rig_file`.
fn sheet_from_rig(rig_file: &Path) -> Result<SheetInput> {
    let config = RigConfig::load(rig_file)?;
    let Some(sheet_cfg) = config.calibration.sheet.clone() else {
        bail!(
            "{}: no [calibration.sheet] (the white sheet and the states to view it from)",
            rig_file.display()
        );
    };
    let sensor = match load_sensor(&config.calibration.sensor)? {
        Some(s) => s,
        None => {
            // The simulated rig knows its sensor; a real one must be measured.
            let s = config.sim.as_ref().map(|s| s.sensor);
            eprintln!(
                "warning: {} not found: {}; run `nbuv calibrate sensor` first for a real camera",
                config.calibration.sensor.display(),
                if s.is_some() {
                    "using the simulated sensor's values"
                } else {
                    "assuming 1 e-/DN and 13.1 e- read noise"
                }
            );
            let s = s.unwrap_or_default();
            SensorUse {
                gain_e_per_dn: s.gain_e_per_dn,
                read_noise_e: s.read_noise_e,
                full_well_e: s.full_well_e,
                from_file: false,
            }
        }
    };
    let mut rig = open_sheet_rig(&config)?;
    let k_e = sensor.gain_e_per_dn / config.camera.gain;
    let sat_dn = crate::fuse::SATURATION_FRACTION * sensor.full_well_e / k_e;
    let result = rig.capture_sheet_frames(&sheet_cfg, k_e, sat_dn, |i, n| {
        let st = sheet_cfg.states[i];
        eprintln!(
            "state {}/{n}: camera {:?} mm, light {:?} mm",
            i + 1,
            st.camera_mm,
            st.light_mm
        )
    });
    let stop_errors = rig.safe_shutdown();
    let frames = result?;
    for e in stop_errors {
        eprintln!("while stopping: {e}");
    }
    Ok(SheetInput {
        sheet: sheet_cfg.sheet,
        frames,
        read_noise_e: sensor.read_noise_e,
        sensor_from_file: sensor.from_file,
        exposure_s: config.camera.exposure_s,
        source: ("rig", config.path.display().to_string()),
        default_out: config.calibration.medium.clone(),
        truth: config.sim.as_ref().map(|sim| {
            format!(
                "beta {} /m, g {}, omega {}, C0 {} at duty {}",
                sim.medium.beta_per_m, sim.medium.g, sim.medium.omega, sim.c0, 1.0
            )
        }),
    })
}

/// The sheet frames of the manifest `path` (with a [sheet] section). The
/// fitted C0 holds at the first frame's exposure; the other frames' light
/// is scaled by their exposure and `relative_power`.
fn sheet_from_frames(path: &Path) -> Result<SheetInput> {
    let set = crate::frames::FrameSet::load(path)?;
    let Some(sheet) = set.sheet else {
        bail!(
            "{}: no [sheet]: the medium fit needs the sheet's centre_m, half_size_m and albedo",
            path.display()
        );
    };
    let images = set.read_all()?;
    let t0 = set.frames[0].exposure_s;
    let mut frames = Vec::with_capacity(images.len());
    for (k, (spec, img)) in set.frames.iter().zip(images).enumerate() {
        if spec.light.c0.is_some() {
            bail!(
                "{}: not used by the medium fit (it fits C0); give relative_power for a dimmer or brighter LED",
                set.place(Some(k), "light.c0")
            );
        }
        let half = spec.light.half_angle_rad.ok_or_else(|| {
            anyhow::anyhow!(
                "{}: missing: the medium fit needs the LED cone's half-angle (here or in [light]) to start from",
                set.place(Some(k), "light.half_angle_deg")
            )
        })?;
        frames.push(SheetFrame {
            camera: set.camera(k),
            light: crate::geometry::SpotLight::new(
                spec.light.position_m,
                spec.light.direction,
                half,
                1.0,
            ),
            image_e: img.image_e,
            saturated: img.saturated,
            frames_averaged: spec.frames_averaged,
            relative_intensity: spec.exposure_s / t0 * spec.light.relative_power,
            noise_var_e2: None,
        });
    }
    Ok(SheetInput {
        sheet,
        frames,
        read_noise_e: set.read_noise_e,
        sensor_from_file: set.sensor_file.is_some(),
        exposure_s: t0,
        source: ("frames", path.display().to_string()),
        default_out: set
            .medium_file
            .clone()
            .unwrap_or_else(|| PathBuf::from("calibration/medium.toml")),
        truth: None,
    })
}

/// Fit the LED cone and the medium to the sheet frames; write `out`
/// (medium.toml), `medium_residual.exr`, `medium_profile.csv` and `.png`
/// beside it, and print the result.
/// Fit the medium (single-scatter model, or with `multiple` every order of
/// scattering) and write `medium.toml`, the residual and the profile.
fn fit_and_write(
    mut input: SheetInput,
    opts: &MediumFitOptions,
    multiple: Option<&MultipleOptions>,
    out: &Path,
) -> Result<()> {
    let cone = fit_cone(&input.sheet, &input.frames, 6f64.to_radians());
    let half_angle = match &cone {
        Ok(c) => {
            for f in &mut input.frames {
                f.light.half_angle_rad = c.half_angle_rad.value;
            }
            Some(c.half_angle_rad)
        }
        Err(e) => {
            crate::warnings::warn(format!(
                "LED cone not fitted ({e}); using the configured half-angle"
            ));
            None
        }
    };
    let fit = match multiple {
        None => fit_medium(&input.sheet, &input.frames, opts)?,
        Some(m) => {
            println!(
                "fitting with every order of scattering: {} paths at each of up to {} pixels per state, traced again as the fit moves",
                m.spp, opts.pixels_per_frame
            );
            fit_medium_multiple(&input.sheet, &input.frames, opts, m)?
        }
    };
    let model_name = if multiple.is_some() {
        "multiple"
    } else {
        "single"
    };
    write_text(out, &medium_toml(&input, &fit, half_angle, model_name)?)?;
    let dir = out.parent().unwrap_or(Path::new(".")).to_path_buf();
    if multiple.is_none() {
        write_residual_and_profile(&dir, &input, &fit, opts)?;
    } else {
        println!("(no residual image: it is drawn from the single-scatter model only)");
    }
    print_fit(&input, &fit, half_angle);
    println!("wrote {}", out.display());
    Ok(())
}

/// The text of `medium.toml`.
fn medium_toml(
    input: &SheetInput,
    fit: &MediumFit,
    half_angle: Option<Estimate>,
    model: &str,
) -> Result<String> {
    let medium_values = fit.medium();
    let mut medium = toml::map::Map::new();
    medium.insert(
        "beta_per_m".into(),
        toml::Value::Float(fit.beta_per_m.value),
    );
    medium.insert("g".into(), toml::Value::Float(fit.g.value));
    medium.insert("omega".into(), toml::Value::Float(medium_values.omega));
    medium.insert("c0".into(), toml::Value::Float(fit.c0.value));
    medium.insert("exposure_s".into(), toml::Value::Float(input.exposure_s));
    let mut errors = toml::map::Map::new();
    errors.insert("beta_per_m".into(), est(&fit.beta_per_m));
    errors.insert("g".into(), est(&fit.g));
    errors.insert("c0".into(), est(&fit.c0));
    if let Some(o) = &fit.omega {
        errors.insert("omega".into(), est(o));
    }
    let mut doc = toml::map::Map::new();
    doc.insert("medium".into(), toml::Value::Table(medium));
    doc.insert("standard_errors".into(), toml::Value::Table(errors));
    if let Some(h) = half_angle {
        let mut c = toml::map::Map::new();
        c.insert(
            "half_angle_deg".into(),
            toml::Value::Float(h.value.to_degrees()),
        );
        c.insert(
            "std_error_deg".into(),
            toml::Value::Float(h.std_error.to_degrees()),
        );
        doc.insert("cone".into(), toml::Value::Table(c));
    }
    let fit_table = toml::Value::try_from(fit).context("serialising the fit")?;
    doc.insert("fit".into(), fit_table);
    let mut inputs = toml::map::Map::new();
    inputs.insert(
        "date".into(),
        toml::Value::String(crate::io::time::now_utc()),
    );
    inputs.insert(
        input.source.0.into(),
        toml::Value::String(input.source.1.clone()),
    );
    inputs.insert("model".into(), toml::Value::String(model.into()));
    inputs.insert(
        "states".into(),
        toml::Value::Integer(input.frames.len() as i64),
    );
    inputs.insert(
        "sheet_albedo".into(),
        toml::Value::Float(input.sheet.albedo),
    );
    inputs.insert(
        "sensor_from_file".into(),
        toml::Value::Boolean(input.sensor_from_file),
    );
    doc.insert("inputs".into(), toml::Value::Table(inputs));
    let header = "# Medium fitted in situ on the white sheet by `nbuv calibrate medium`.\n\
                  # c0 holds at [medium].exposure_s and the calibration's LED power.\n";
    Ok(format!("{header}{}", toml::to_string(&doc)?))
}

/// The residual image of the first frame and the profile through its spot.
fn write_residual_and_profile(
    dir: &Path,
    input: &SheetInput,
    fit: &MediumFit,
    opts: &MediumFitOptions,
) -> Result<()> {
    let f0 = &input.frames[0];
    let model = model_image(&input.sheet, f0, fit, opts);
    let (w, h) = (
        f0.camera.intrinsics.width as usize,
        f0.camera.intrinsics.height as usize,
    );
    let resid: Vec<f32> = f0
        .image_e
        .iter()
        .zip(&model)
        .map(|(m, p)| if p.is_finite() { m - p } else { f32::NAN })
        .collect();
    crate::io::exr::write_exr_f32(dir.join("medium_residual.exr"), w, h, &resid)?;
    // the row through the spot: where the light's axis meets the sheet
    let z = input.sheet.center_m[2];
    let t_axis = (z - f0.light.position.z) / f0.light.direction.z;
    let row = f0
        .camera
        .project(f0.light.position + f0.light.direction * t_axis)
        .map_or(h / 2, |(_, v)| (v.round().max(0.0) as usize).min(h - 1));
    let mut csv =
        String::from("# column, measured_e, model_e (image row through the spot, state 1)\n");
    let (mut meas, mut pred) = (Vec::new(), Vec::new());
    for i in 0..w {
        let (m, p) = (f0.image_e[row * w + i] as f64, model[row * w + i] as f64);
        csv += &format!("{i},{m:.3},{p:.3}\n");
        meas.push((i as f64, m));
        pred.push((i as f64, p));
    }
    write_text(&dir.join("medium_profile.csv"), &csv)?;
    let title = format!("STATE 1, ROW {row}: MEASURED VS MODEL");
    crate::io::plot::xy_plot(
        dir.join("medium_profile.png"),
        &crate::io::plot::PlotSpec {
            title: &title,
            x_label: "IMAGE COLUMN",
            y_label: "SIGNAL E-",
            log_x: false,
            log_y: false,
            width: 640,
            height: 400,
        },
        &[
            crate::io::plot::Series {
                name: "MEASURED",
                points: &meas,
                color: [40, 90, 200],
                line: false,
            },
            crate::io::plot::Series {
                name: "MODEL",
                points: &pred,
                color: [220, 40, 30],
                line: true,
            },
        ],
    )?;
    Ok(())
}

fn print_fit(input: &SheetInput, fit: &MediumFit, half_angle: Option<Estimate>) {
    println!(
        "medium fitted on {} states, {} pixels:",
        input.frames.len(),
        fit.pixels_used
    );
    println!(
        "  beta = {:.4} ± {:.4} /m",
        fit.beta_per_m.value, fit.beta_per_m.std_error
    );
    println!("  g    = {:.4} ± {:.4}", fit.g.value, fit.g.std_error);
    println!(
        "  C0   = {:.1} ± {:.1} e- m^2/sr (at {} s)",
        fit.c0.value, fit.c0.std_error, input.exposure_s
    );
    match (&fit.omega, fit.held_omega) {
        (Some(o), _) => println!("  omega = {:.4} ± {:.4}", o.value, o.std_error),
        (None, Some(w)) => println!("  omega = {w} (held)"),
        (None, None) => {}
    }
    if let Some(h) = half_angle {
        println!(
            "  cone half-angle = {:.3} ± {:.3} deg",
            h.value.to_degrees(),
            h.std_error.to_degrees()
        );
    }
    println!(
        "  residual RMS {:.1} e- ({:.2}%), reduced chi-square {:.2}, model error beyond the \
         noise {:.2}%",
        fit.residual_rms_e,
        100.0 * fit.residual_rms_relative,
        fit.reduced_chi2,
        100.0 * fit.model_rel_error
    );
    if let Some(t) = &input.truth {
        println!("  (simulated truth: {t})");
    }
    for w in &fit.warnings {
        crate::warnings::warn(w.to_string());
    }
}

pub fn sensor(a: CalibrateArgs) -> Result<()> {
    let config = RigConfig::load(&a.rig)?;
    let exposures = config.calibration.ptc_exposures_s.clone();
    if exposures.len() < 3 {
        bail!(
            "{}: calibration.ptc_exposures_s needs at least 3 exposures (a ladder up to saturation)",
            a.rig.display()
        );
    }
    let mut rig = open_sheet_rig(&config)?;
    let result = rig.capture_ptc_pairs(&exposures, |i, n| {
        eprintln!("exposure {}/{n}: {} s", i + 1, exposures[i])
    });
    let stop_errors = rig.safe_shutdown();
    let (darks, flats) = result?;
    for e in stop_errors {
        eprintln!("while stopping: {e}");
    }
    let cal: SensorCalibration = photon_transfer(&darks, &flats, &PtcOptions::default())?;
    let out = a.out.unwrap_or_else(|| config.calibration.sensor.clone());
    let doc = sensor_document(&cal, &config, &exposures);
    let header = "# Sensor measured by photon transfer (`nbuv calibrate sensor`).\n";
    write_text(&out, &format!("{header}{}", toml::to_string(&doc)?))?;
    let dir = out.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut csv =
        String::from("# mean_dn, variance_dn2, pixels (one photon-transfer point per tile)\n");
    for p in &cal.points {
        csv += &format!("{:.4},{:.4},{}\n", p.mean_dn, p.variance_dn2, p.pixels);
    }
    write_text(&dir.join("ptc.csv"), &csv)?;
    ptc_plot(&cal, &dir)?;
    print_sensor(&cal, &config, flats.len());
    println!("wrote {}", out.display());
    Ok(())
}

/// The sensor file: the values, their standard errors, what they came from.
fn sensor_document(
    cal: &SensorCalibration,
    config: &RigConfig,
    exposures: &[f64],
) -> toml::map::Map<String, toml::Value> {
    let mut body = toml::map::Map::new();
    body.insert(
        "gain_e_per_dn".into(),
        toml::Value::Float(cal.gain_e_per_dn.value),
    );
    body.insert(
        "read_noise_e".into(),
        toml::Value::Float(cal.read_noise_e.value),
    );
    body.insert("full_well_e".into(), toml::Value::Float(cal.full_well_e));
    body.insert(
        "black_level_residual_dn".into(),
        toml::Value::Float(cal.black_level_dn.value),
    );
    let mut errs = toml::map::Map::new();
    errs.insert("gain_e_per_dn".into(), est(&cal.gain_e_per_dn));
    errs.insert("read_noise_e".into(), est(&cal.read_noise_e));
    errs.insert("black_level_residual_dn".into(), est(&cal.black_level_dn));
    let mut doc = toml::map::Map::new();
    doc.insert("sensor".into(), toml::Value::Table(body));
    doc.insert("standard_errors".into(), toml::Value::Table(errs));
    let mut inputs = toml::map::Map::new();
    inputs.insert(
        "date".into(),
        toml::Value::String(crate::io::time::now_utc()),
    );
    inputs.insert(
        "rig".into(),
        toml::Value::String(config.path.display().to_string()),
    );
    inputs.insert(
        "exposures_s".into(),
        toml::Value::Array(exposures.iter().map(|&t| toml::Value::Float(t)).collect()),
    );
    inputs.insert(
        "points_fitted".into(),
        toml::Value::Integer(cal.points_fitted as i64),
    );
    inputs.insert(
        "warnings".into(),
        toml::Value::Array(
            cal.warnings
                .iter()
                .map(|w| toml::Value::String(w.clone()))
                .collect(),
        ),
    );
    doc.insert("inputs".into(), toml::Value::Table(inputs));
    doc
}

/// `ptc.png`: the tiles' variance against their mean, and the fitted line.
fn ptc_plot(cal: &SensorCalibration, dir: &Path) -> Result<()> {
    let pts: Vec<(f64, f64)> = cal
        .points
        .iter()
        .map(|p| (p.mean_dn, p.variance_dn2))
        .collect();
    let k = cal.gain_e_per_dn.value;
    let rn_dn2 = (cal.read_noise_e.value / k).powi(2) + 1.0 / 12.0;
    let top = pts.iter().fold(1.0f64, |m, p| m.max(p.0));
    let line: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let m = 10f64.powf(i as f64 / 60.0 * top.log10());
            (m, m / k + rn_dn2)
        })
        .collect();
    crate::io::plot::xy_plot(
        dir.join("ptc.png"),
        &crate::io::plot::PlotSpec {
            title: "PHOTON TRANSFER CURVE",
            x_label: "MEAN SIGNAL DN",
            y_label: "VARIANCE DN^2",
            log_x: true,
            log_y: true,
            width: 640,
            height: 440,
        },
        &[
            crate::io::plot::Series {
                name: "TILES",
                points: &pts,
                color: [40, 90, 200],
                line: false,
            },
            crate::io::plot::Series {
                name: "FIT",
                points: &line,
                color: [220, 40, 30],
                line: true,
            },
        ],
    )?;
    Ok(())
}

/// The figures and their errors (beside the simulated truth), and the
/// warnings.
fn print_sensor(cal: &SensorCalibration, config: &RigConfig, flat_pairs: usize) {
    println!("sensor from {flat_pairs} flat pairs:");
    println!(
        "  gain K = {:.4} ± {:.4} e-/DN",
        cal.gain_e_per_dn.value, cal.gain_e_per_dn.std_error
    );
    println!(
        "  read noise = {:.2} ± {:.2} e-",
        cal.read_noise_e.value, cal.read_noise_e.std_error
    );
    println!("  full well ~ {:.0} e-", cal.full_well_e);
    if let Some(sim) = &config.sim {
        println!(
            "  (simulated truth: K {} e-/DN, read noise {} e-, full well {} e-)",
            sim.sensor.gain_e_per_dn / config.camera.gain,
            sim.sensor.read_noise_e,
            sim.sensor.full_well_e
        );
    }
    for w in &cal.warnings {
        crate::warnings::warn(w.to_string());
    }
}

pub fn intrinsics(a: IntrinsicsArgs) -> Result<()> {
    let config = RigConfig::load(&a.rig)?;
    let k = crate::geometry::load_intrinsics(&a.import)?;
    k.validate()
        .map_err(|m| anyhow::anyhow!("{}: {m}", a.import.display()))?;
    let want = &config.camera.intrinsics;
    if (k.width, k.height) != (want.width, want.height) {
        bail!(
            "{}: calibrated for {} x {} pixels, but the rig's camera ({}) is {} x {}",
            a.import.display(),
            k.width,
            k.height,
            a.rig.display(),
            want.width,
            want.height
        );
    }
    #[derive(serde::Serialize)]
    struct File<'a> {
        intrinsics: &'a crate::geometry::Intrinsics,
    }
    let header = format!(
        "# Camera intrinsics imported from {} by `nbuv calibrate intrinsics` ({}).\n",
        a.import.display(),
        crate::io::time::now_utc()
    );
    write_text(
        &a.out,
        &format!("{header}{}", toml::to_string(&File { intrinsics: &k })?),
    )?;
    println!(
        "fx {:.2} fy {:.2} cx {:.2} cy {:.2} ({} x {}); wrote {}",
        k.fx,
        k.fy,
        k.cx,
        k.cy,
        k.width,
        k.height,
        a.out.display()
    );
    Ok(())
}
