//! `nbuv calibrate medium|sensor|intrinsics`: run the calibrations on the
//! rig (real or simulated) and write `calibration/*.toml`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::calibrate::cone::fit_cone;
use crate::calibrate::files::read_sensor_file;
use crate::calibrate::medium::{fit_medium, model_image, MediumFitOptions};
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
    /// Medium fit: also fit the single-scattering albedo omega.
    #[arg(long)]
    pub fit_omega: bool,
    /// Medium fit: also fit a constant offset (residual black level), e-.
    #[arg(long)]
    pub fit_offset: bool,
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

pub fn medium(a: CalibrateArgs) -> Result<()> {
    let config = RigConfig::load(&a.rig)?;
    let Some(sheet_cfg) = config.calibration.sheet.clone() else {
        bail!(
            "{}: no [calibration.sheet] (the white sheet and the states to view it from)",
            a.rig.display()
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
    let sat_dn = 0.98 * sensor.full_well_e / k_e;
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
    let mut frames = result?;
    for e in stop_errors {
        eprintln!("while stopping: {e}");
    }
    let cone = fit_cone(&sheet_cfg.sheet, &frames, 6f64.to_radians());
    let half_angle = match &cone {
        Ok(c) => {
            for f in &mut frames {
                f.light.half_angle_rad = c.half_angle_rad.value;
            }
            Some(c.half_angle_rad)
        }
        Err(e) => {
            eprintln!("warning: LED cone not fitted ({e}); using the configured half-angle");
            None
        }
    };
    let opts = MediumFitOptions {
        read_noise_e: sensor.read_noise_e,
        fit_omega: a.fit_omega,
        fit_offset: a.fit_offset,
        ..MediumFitOptions::default()
    };
    let fit = fit_medium(&sheet_cfg.sheet, &frames, &opts)?;
    let out = a.out.unwrap_or_else(|| config.calibration.medium.clone());

    let mut medium = toml::map::Map::new();
    medium.insert(
        "beta_per_m".into(),
        toml::Value::Float(fit.beta_per_m.value),
    );
    medium.insert("g".into(), toml::Value::Float(fit.g.value));
    medium.insert("omega".into(), toml::Value::Float(fit.medium().omega));
    medium.insert("c0".into(), toml::Value::Float(fit.c0.value));
    let mut errors = toml::map::Map::new();
    errors.insert("beta_per_m".into(), est(&fit.beta_per_m));
    errors.insert("g".into(), est(&fit.g));
    errors.insert("c0".into(), est(&fit.c0));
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
    let fit_table = toml::Value::try_from(&fit).context("serialising the fit")?;
    doc.insert("fit".into(), fit_table);
    let mut inputs = toml::map::Map::new();
    inputs.insert(
        "date".into(),
        toml::Value::String(crate::io::time::now_utc()),
    );
    inputs.insert(
        "rig".into(),
        toml::Value::String(config.path.display().to_string()),
    );
    inputs.insert("states".into(), toml::Value::Integer(frames.len() as i64));
    inputs.insert(
        "sensor_from_file".into(),
        toml::Value::Boolean(sensor.from_file),
    );
    doc.insert("inputs".into(), toml::Value::Table(inputs));
    let header = "# Medium fitted in situ on the white sheet by `nbuv calibrate medium`.\n";
    write_text(&out, &format!("{header}{}", toml::to_string(&doc)?))?;

    // Residual image of the first state, and the profile through its spot.
    let dir = out.parent().unwrap_or(Path::new(".")).to_path_buf();
    let model = model_image(&sheet_cfg.sheet, &frames[0], &fit, &opts);
    let (w, h) = (
        frames[0].camera.intrinsics.width as usize,
        frames[0].camera.intrinsics.height as usize,
    );
    let resid: Vec<f32> = frames[0]
        .image_e
        .iter()
        .zip(&model)
        .map(|(m, p)| if p.is_finite() { m - p } else { f32::NAN })
        .collect();
    crate::io::exr::write_exr_f32(dir.join("medium_residual.exr"), w, h, &resid)?;
    // the row through the spot: where the light's axis meets the sheet
    let f0 = &frames[0];
    let z = sheet_cfg.sheet.center_m[2];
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

    println!(
        "medium fitted on {} states, {} pixels:",
        frames.len(),
        fit.pixels_used
    );
    println!(
        "  beta = {:.4} ± {:.4} /m",
        fit.beta_per_m.value, fit.beta_per_m.std_error
    );
    println!("  g    = {:.4} ± {:.4}", fit.g.value, fit.g.std_error);
    println!(
        "  C0   = {:.1} ± {:.1} e- m^2/sr",
        fit.c0.value, fit.c0.std_error
    );
    if let Some(h) = half_angle {
        println!(
            "  cone half-angle = {:.3} ± {:.3} deg",
            h.value.to_degrees(),
            h.std_error.to_degrees()
        );
    }
    println!(
        "  residual RMS {:.1} e- ({:.2}%), reduced chi-square {:.2}",
        fit.residual_rms_e,
        100.0 * fit.residual_rms_relative,
        fit.reduced_chi2
    );
    if let Some(sim) = &config.sim {
        println!(
            "  (simulated truth: beta {} /m, g {}, C0 {} at duty {})",
            sim.medium.beta_per_m, sim.medium.g, sim.c0, 1.0
        );
    }
    for w in &fit.warnings {
        eprintln!("WARNING: {w}");
    }
    println!("wrote {}", out.display());
    Ok(())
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
    let header = "# Sensor measured by photon transfer (`nbuv calibrate sensor`).\n";
    write_text(&out, &format!("{header}{}", toml::to_string(&doc)?))?;
    let dir = out.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut csv =
        String::from("# mean_dn, variance_dn2, pixels (one photon-transfer point per tile)\n");
    for p in &cal.points {
        csv += &format!("{:.4},{:.4},{}\n", p.mean_dn, p.variance_dn2, p.pixels);
    }
    write_text(&dir.join("ptc.csv"), &csv)?;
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
    println!("sensor from {} flat pairs:", flats.len());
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
        eprintln!("WARNING: {w}");
    }
    println!("wrote {}", out.display());
    Ok(())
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
