//! `nbuv rig ...`: operating the rig by hand.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::shared::interrupt_flag;
use crate::config::{Homing, PlotterBackend, RigConfig};
use crate::hw::{CapturedFrame, Plotter, Target};
use crate::rig::{Rig, RigOptions};

/// Arguments shared by the rig commands.
#[derive(Debug, Clone, clap::Args)]
pub struct RigFileArgs {
    /// The rig file.
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Home before doing anything (a simulated rig starts unhomed at every
    /// command, like a board after power-up).
    #[arg(long)]
    pub home: bool,
    /// Rig without home switches (plotter.homing = "none"): take the
    /// carriages' current position as the configured origin before doing
    /// anything (the carriages must stand at the origin).
    #[arg(long, conflicts_with = "home")]
    pub origin: bool,
}

/// A carriage position "X,Y" in mm.
pub fn parse_xy(s: &str) -> std::result::Result<[f64; 2], String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err(format!("expected X,Y in mm, got {s:?}"));
    }
    let p = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{t:?} is not a number of mm"))
    };
    Ok([p(v[0])?, p(v[1])?])
}

#[derive(Debug, clap::Args)]
pub struct MoveArgs {
    #[command(flatten)]
    pub rig: RigFileArgs,
    /// Camera carriage target X,Y (machine mm).
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    pub camera: Option<[f64; 2]>,
    /// Light carriage target X,Y (machine mm).
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    pub light: Option<[f64; 2]>,
}

#[derive(Debug, clap::Args)]
pub struct JogArgs {
    #[command(flatten)]
    pub rig: RigFileArgs,
    /// Which carriage.
    #[arg(long, value_parser = ["camera", "light"])]
    pub carriage: String,
    /// Relative move dX,dY, mm.
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    pub by: [f64; 2],
}

#[derive(Debug, clap::Args)]
pub struct LightArgs {
    #[command(flatten)]
    pub rig: RigFileArgs,
    /// Duty 0..1 (0 switches the LED off).
    #[arg(long)]
    pub duty: f64,
}

#[derive(Debug, clap::Args)]
pub struct CaptureArgs {
    #[command(flatten)]
    pub rig: RigFileArgs,
    /// Camera carriage position X,Y before capturing (machine mm).
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    pub camera: Option<[f64; 2]>,
    /// Light carriage position X,Y before capturing (machine mm).
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    pub light: Option<[f64; 2]>,
    /// Capture with the LED off (a dark frame).
    #[arg(long)]
    pub dark: bool,
    /// Output folder.
    #[arg(long, default_value = "out/capture")]
    pub out: PathBuf,
}

fn open(args: &RigFileArgs) -> Result<Rig> {
    let config = RigConfig::load(&args.rig)?;
    if let PlotterBackend::Sim { .. } = config.plotter.backend {
        eprintln!(
            "{}: simulated rig (firmware emulator on a pseudo-terminal, rendered camera)",
            config.name
        );
    }
    let mut rig = Rig::open(
        &config,
        RigOptions {
            interrupt: Some(interrupt_flag()),
            ..RigOptions::default()
        },
    )
    .with_context(|| format!("opening the rig of {}", args.rig.display()))?;
    if args.home {
        eprintln!("homing ...");
        rig.plotter.home().context("homing")?;
    }
    if args.origin {
        set_origin(&mut rig)?;
    }
    Ok(rig)
}

/// With the rig open, run `f`; on failure switch the LED off and stop safely.
fn guarded<T>(rig: &mut Rig, f: impl FnOnce(&mut Rig) -> Result<T>) -> Result<T> {
    match f(rig) {
        Ok(v) => Ok(v),
        Err(e) => {
            for err in rig.safe_shutdown() {
                eprintln!("while stopping: {err}");
            }
            Err(e)
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct SettingsArgs {
    /// The rig file.
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Write the rig profile's values to each board.
    #[arg(long)]
    pub write: bool,
}

pub fn settings(a: SettingsArgs) -> Result<()> {
    let mut config = RigConfig::load(&a.rig)?;
    config.plotter.check_settings = false;
    let mut rig = Rig::open(
        &config,
        RigOptions {
            interrupt: Some(interrupt_flag()),
            ..RigOptions::default()
        },
    )
    .with_context(|| format!("opening the rig of {}", a.rig.display()))?;
    let diff = rig.settings_differences();
    if diff.is_empty() {
        println!("every board matches the rig profile");
        return Ok(());
    }
    for d in &diff {
        let name = crate::hw::grbl::codes::setting_name(d.number).unwrap_or("");
        println!(
            "board {}: ${} ({name}) is {}, the rig profile needs {}",
            d.board,
            d.number,
            d.have.map_or("missing".to_string(), |v| v.to_string()),
            d.want
        );
    }
    if !a.write {
        println!(
            "{} setting(s) differ; `nbuv rig settings --write` writes the profile",
            diff.len()
        );
        return Ok(());
    }
    rig.write_settings(&diff).context("writing the settings")?;
    println!(
        "wrote {} setting(s); read back, they match the rig profile",
        diff.len()
    );
    Ok(())
}

pub fn status(args: RigFileArgs) -> Result<()> {
    let mut rig = open(&args)?;
    let s = rig.plotter.status()?;
    println!("rig: {}", rig.config.name);
    println!("state: {:?}", s.states);
    println!(
        "camera carriage: {:.3}, {:.3} mm; light carriage: {:.3}, {:.3} mm",
        s.position.camera_xy_mm[0],
        s.position.camera_xy_mm[1],
        s.position.light_xy_mm[0],
        s.position.light_xy_mm[1]
    );
    println!("homed: {}", s.homed);
    if let Some(f) = &s.fault {
        println!("fault: {f}");
    }
    let e = rig.plotter.envelope();
    println!(
        "envelope: camera x [{}, {}] y [{}, {}], light x [{}, {}] y [{}, {}] mm",
        e.min_mm[0],
        e.max_mm[0],
        e.min_mm[1],
        e.max_mm[1],
        e.min_mm[2],
        e.max_mm[2],
        e.min_mm[3],
        e.max_mm[3]
    );
    Ok(())
}

fn set_origin(rig: &mut Rig) -> Result<()> {
    let Homing::None {
        origin_camera_mm: c,
        origin_light_mm: l,
    } = rig.config.plotter.homing
    else {
        bail!(
            "{}: this rig homes on its switches (plotter.homing = \"switches\"): use --home",
            rig.config.path.display()
        );
    };
    eprintln!(
        "taking the current position as the origin: camera {:.3}, {:.3} mm, light {:.3}, {:.3} mm",
        c[0], c[1], l[0], l[1]
    );
    rig.establish_position().context("setting the origin")?;
    Ok(())
}

pub fn origin(args: RigFileArgs) -> Result<()> {
    let mut rig = open(&RigFileArgs {
        home: false,
        origin: false,
        ..args
    })?;
    guarded(&mut rig, |r| {
        set_origin(r)?;
        let p = r.plotter.position()?;
        println!(
            "origin set: camera {:.3}, {:.3} mm; light {:.3}, {:.3} mm",
            p.camera_xy_mm[0], p.camera_xy_mm[1], p.light_xy_mm[0], p.light_xy_mm[1]
        );
        Ok(())
    })
}

pub fn home(args: RigFileArgs) -> Result<()> {
    let mut rig = open(&RigFileArgs {
        home: false,
        origin: false,
        ..args
    })?;
    guarded(&mut rig, |r| {
        r.plotter.home().context("homing")?;
        let p = r.plotter.position()?;
        println!(
            "homed: camera {:.3}, {:.3} mm; light {:.3}, {:.3} mm",
            p.camera_xy_mm[0], p.camera_xy_mm[1], p.light_xy_mm[0], p.light_xy_mm[1]
        );
        Ok(())
    })
}

pub fn move_cmd(a: MoveArgs) -> Result<()> {
    if a.camera.is_none() && a.light.is_none() {
        bail!("nothing to move: give --camera X,Y and/or --light X,Y (machine mm)");
    }
    let mut rig = open(&a.rig)?;
    guarded(&mut rig, |r| {
        let t = Target {
            camera_xy_mm: a.camera,
            light_xy_mm: a.light,
            feed_mm_per_min: Some(r.config.plotter.feed_mm_per_min),
        };
        let p = r.plotter.move_to(&t)?;
        println!(
            "at: camera {:.3}, {:.3} mm; light {:.3}, {:.3} mm",
            p.camera_xy_mm[0], p.camera_xy_mm[1], p.light_xy_mm[0], p.light_xy_mm[1]
        );
        Ok(())
    })
}

pub fn jog(a: JogArgs) -> Result<()> {
    let mut rig = open(&a.rig)?;
    guarded(&mut rig, |r| {
        let now = r.plotter.position()?;
        let t = if a.carriage == "camera" {
            Target::camera([now.camera_xy_mm[0] + a.by[0], now.camera_xy_mm[1] + a.by[1]])
        } else {
            Target::light([now.light_xy_mm[0] + a.by[0], now.light_xy_mm[1] + a.by[1]])
        }
        .with_feed(r.config.plotter.feed_mm_per_min);
        let p = r.plotter.move_to(&t)?;
        println!(
            "at: camera {:.3}, {:.3} mm; light {:.3}, {:.3} mm",
            p.camera_xy_mm[0], p.camera_xy_mm[1], p.light_xy_mm[0], p.light_xy_mm[1]
        );
        Ok(())
    })
}

pub fn light(a: LightArgs) -> Result<()> {
    let mut rig = open(&a.rig)?;
    guarded(&mut rig, |r| {
        if a.duty == 0.0 {
            r.light.off()?;
            println!("LED off");
        } else {
            r.light.set_duty(a.duty)?;
            println!("LED at duty {}", a.duty);
        }
        Ok(())
    })
}

/// Write a captured frame: float32 EXR, NumPy .npy, a PNG preview and a
/// JSON side file with its metadata.
pub fn write_capture(
    dir: &Path,
    stem: &str,
    f: &CapturedFrame,
    meta: serde_json::Value,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    crate::io::exr::write_exr_f32(dir.join(format!("{stem}.exr")), f.width, f.height, &f.data)?;
    crate::io::npy::write_npy(dir.join(format!("{stem}.npy")), f.width, f.height, &f.data)?;
    let preview = crate::io::png::preview_gray8(&f.data, f.width, f.height);
    crate::io::png::write_png_gray8(dir.join(format!("{stem}.png")), f.width, f.height, &preview)?;
    let path = dir.join(format!("{stem}.json"));
    std::fs::write(&path, serde_json::to_string_pretty(&meta)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

pub fn capture(a: CaptureArgs) -> Result<()> {
    let mut rig = open(&a.rig)?;
    guarded(&mut rig, |r| {
        if a.camera.is_some() || a.light.is_some() {
            let t = Target {
                camera_xy_mm: a.camera,
                light_xy_mm: a.light,
                feed_mm_per_min: Some(r.config.plotter.feed_mm_per_min),
            };
            r.plotter.move_to(&t)?;
        }
        let pos = r.plotter.position()?;
        let f = if a.dark {
            r.capture_dark()?
        } else {
            r.capture_lit()?
        };
        let meta = serde_json::json!({
            "rig": r.config.path.display().to_string(),
            "camera_mm": pos.camera_xy_mm,
            "light_mm": pos.light_xy_mm,
            "led_duty": if a.dark { 0.0 } else { r.config.light.duty },
            "exposure_s": f.exposure_s,
            "gain": f.gain,
            "frames_averaged": f.frames_averaged,
            "units": "DN above black level",
        });
        write_capture(&a.out, "frame", &f, meta)?;
        let mean = f.data.iter().map(|&v| v as f64).sum::<f64>() / f.data.len().max(1) as f64;
        println!(
            "captured {} x {} (mean {:.1} DN) at camera {:.1}, {:.1} mm, light {:.1}, {:.1} mm -> {}",
            f.width,
            f.height,
            mean,
            pos.camera_xy_mm[0],
            pos.camera_xy_mm[1],
            pos.light_xy_mm[0],
            pos.light_xy_mm[1],
            a.out.display()
        );
        Ok(())
    })
}
