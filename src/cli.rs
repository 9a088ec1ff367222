//! Command-line interface (clap). The binary's `main` only dispatches.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use crate::geometry::Bvh;
use crate::io::frame::write_frame;
use crate::render::{render, Scene};
use crate::scene_file::SceneSpec;

/// nbuv: the next best underwater view.
#[derive(Debug, Parser)]
#[command(name = "nbuv", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render one view of a scene with the image-formation model: D, A, B,
    /// E, noise-free and noisy I, face ids and depth.
    Render(RenderArgs),
    /// Operate the rig by hand.
    Rig {
        #[command(subcommand)]
        command: RigCommand,
    },
    /// Calibrate the rig: the medium on a white sheet, the sensor, the
    /// camera intrinsics.
    Calibrate {
        #[command(subcommand)]
        command: CalibrateCommand,
    },
    /// Write a scene's ground-truth albedo over a texture atlas: textured
    /// OBJ + MTL + 16-bit PNG, EXR and NumPy maps, and a PLY with per-face
    /// albedo.
    Texture(TextureArgs),
    /// Simulate a scan of a built-in scene on noisy rendered frames:
    /// fixed baseline (plain averaging and ML fusion), greedy NBUV and,
    /// for the cube, path optimisation; prints per-view choices and per
    /// strategy U, entropy and albedo RMSE.
    Simulate(SimulateArgs),
    /// Run the experiment on the rig (default: the simulated tank): v(0),
    /// then per camera position the light chosen by information gain (and
    /// the fixed baseline), with a run journal that `--resume` continues.
    Scan(ScanArgs),
    /// Redo the fusion of a recorded scan offline (e.g. with new
    /// calibration files); writes the outputs and summary again.
    Fuse(FuseArgs),
}

#[derive(Debug, clap::Args)]
pub struct ScanArgs {
    /// The rig file.
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Strategies to run: nbuv, fixed, or both (NBUV first) [default: both;
    /// with --resume, the scan's own].
    #[arg(long, value_parser = ["nbuv", "fixed", "both"])]
    pub strategy: Option<String>,
    /// Run directory (refused if it already holds a scan, unless --resume)
    /// [default: runs/scan, or runs/scan-2, -3, ... if that holds one].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the scan recorded in this run directory.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Take only the first N views of the path [with --resume: the
    /// scan's own].
    #[arg(long)]
    pub views: Option<usize>,
    /// Camera width in pixels for a quick run (height follows at 4:3;
    /// simulated camera only) [with --resume: the scan's own].
    #[arg(long)]
    pub width: Option<u32>,
    /// Only redo the fusion from the recorded frames (see `nbuv fuse`).
    #[arg(skip)]
    pub fuse_only: bool,
}

#[derive(Debug, clap::Args)]
pub struct FuseArgs {
    /// The run directory of a complete scan.
    pub run: PathBuf,
    /// The rig file (its calibration files are used: new ones give a new
    /// fusion of the same frames).
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Strategies to fuse: nbuv, fixed, or both [default: the scan's].
    #[arg(long, value_parser = ["nbuv", "fixed", "both"])]
    pub strategy: Option<String>,
    /// Views the scan took [default: the scan's, from its run.json].
    #[arg(long)]
    pub views: Option<usize>,
    /// Camera width the scan used [default: the scan's, from its run.json].
    #[arg(long)]
    pub width: Option<u32>,
}

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Fit beta, g, C0 (and the LED cone) in situ on the white sheet of
    /// `[calibration.sheet]`; writes calibration/medium.toml.
    Medium(crate::cli_calibrate::CalibrateArgs),
    /// Photon transfer curve: gain, read noise, full well; writes
    /// calibration/sensor.toml.
    Sensor(crate::cli_calibrate::CalibrateArgs),
    /// Import intrinsics from an OpenCV or ROS YAML file.
    Intrinsics(crate::cli_calibrate::IntrinsicsArgs),
}

#[derive(Debug, Subcommand)]
pub enum RigCommand {
    /// Connect and report the controller state and carriage positions.
    Status(crate::cli_rig::RigFileArgs),
    /// Home the carriages ($H).
    Home(crate::cli_rig::RigFileArgs),
    /// Move the carriages to absolute positions (machine mm).
    Move(crate::cli_rig::MoveArgs),
    /// Move a carriage by a relative amount (mm).
    Jog(crate::cli_rig::JogArgs),
    /// Set the LED duty (0 = off).
    Light(crate::cli_rig::LightArgs),
    /// Capture a frame (EXR, .npy, PNG preview, JSON metadata).
    Capture(crate::cli_rig::CaptureArgs),
    /// Run the plotter firmware emulator on a pseudo-terminal until Ctrl-C
    /// (a stock GRBL 1.1h board with axes X Y Z A B; see firmware/README.md).
    Emulate(EmulateArgs),
}

#[derive(Debug, clap::Args)]
pub struct EmulateArgs {
    /// Symlink to create to the pseudo-terminal (removed on exit).
    #[arg(long, default_value = "/tmp/ttyNBUV")]
    pub link: PathBuf,
    /// Emulated seconds per real second.
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// Start as if `$H` had completed.
    #[arg(long)]
    pub start_homed: bool,
    /// Axes X Y Z [A [B]]: 5 (default), or 3 for a stock 3-axis GRBL board.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u8).range(3..=5))]
    pub axes: u8,
}

#[derive(Debug, clap::Args)]
pub struct TextureArgs {
    /// Scene file (TOML); see README.md for the format.
    #[arg(long, default_value = "scenes/tank-v0.toml")]
    pub scene: PathBuf,
    /// Output folder (created if needed).
    #[arg(long, default_value = "out/texture")]
    pub out: PathBuf,
    /// Texel density R_min, texels per square metre (lowered automatically
    /// if the atlas would exceed 4096 x 4096 texels).
    #[arg(long, default_value_t = 2.0e6)]
    pub texels_per_m2: f64,
    /// File name stem of the outputs.
    #[arg(long, default_value = "truth")]
    pub stem: String,
}

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Built-in scene: hills, cube or tank.
    #[arg(long)]
    pub scene: String,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the figures as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write plots (positions.png, sigma.png) to this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frame width, pixels (height follows at 4:3).
    #[arg(long)]
    pub width: Option<u32>,
    /// Run the path optimisation (default: for the cube only).
    #[arg(long)]
    pub path: bool,
    /// Use only the first N views of the scene's path.
    #[arg(long)]
    pub views: Option<usize>,
    /// Also run greedy NBUV with one-step lookahead over the K best
    /// immediate candidates (strategy nbuv_lookahead).
    #[arg(long, value_name = "K")]
    pub lookahead: Option<usize>,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Scene file (TOML); see README.md for the format.
    #[arg(long, default_value = "scenes/tank-v0.toml")]
    pub scene: PathBuf,
    /// Output folder (created if needed).
    #[arg(long, default_value = "out/render")]
    pub out: PathBuf,
    /// Also write every component as a NumPy .npy array.
    #[arg(long)]
    pub npy: bool,
    /// Seed of the sensor noise (overrides the scene file's render.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Evaluate every pixel exactly with exact shadow rays (slow reference).
    #[arg(long)]
    pub brute_force: bool,
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(a) => render_cmd(a),
        Command::Rig { command } => match command {
            RigCommand::Emulate(a) => emulate_cmd(a),
            RigCommand::Status(a) => crate::cli_rig::status(a),
            RigCommand::Home(a) => crate::cli_rig::home(a),
            RigCommand::Move(a) => crate::cli_rig::move_cmd(a),
            RigCommand::Jog(a) => crate::cli_rig::jog(a),
            RigCommand::Light(a) => crate::cli_rig::light(a),
            RigCommand::Capture(a) => crate::cli_rig::capture(a),
        },
        Command::Calibrate { command } => match command {
            CalibrateCommand::Medium(a) => crate::cli_calibrate::medium(a),
            CalibrateCommand::Sensor(a) => crate::cli_calibrate::sensor(a),
            CalibrateCommand::Intrinsics(a) => crate::cli_calibrate::intrinsics(a),
        },
        Command::Texture(a) => texture_cmd(a),
        Command::Simulate(a) => crate::cli_simulate::simulate_cmd(a),
        Command::Scan(a) => crate::cli_scan::scan_cmd(a),
        Command::Fuse(a) => crate::cli_scan::scan_cmd(ScanArgs {
            rig: a.rig,
            strategy: a.strategy,
            out: Some(a.run.clone()),
            resume: Some(a.run),
            views: a.views,
            width: a.width,
            fuse_only: true,
        }),
    }
}

fn emulate_cmd(a: EmulateArgs) -> Result<()> {
    use nbuv_firmware::emulator::{Emulator, EmulatorConfig};
    let emu = Emulator::spawn_with_axes(
        EmulatorConfig {
            link: Some(a.link.clone()),
            time_scale: a.time_scale,
            start_homed: a.start_homed,
            ..EmulatorConfig::default()
        },
        a.axes as usize,
    )
    .with_context(|| format!("starting the firmware emulator at {}", a.link.display()))?;
    println!(
        "nbuv rig emulate: GRBL 1.1h emulator on {} (pty {}), time scale {}; Ctrl-C to stop",
        emu.port_path().display(),
        emu.slave_path().display(),
        a.time_scale
    );
    emu.wait_for_interrupt();
    emu.stop();
    println!("nbuv rig emulate: stopped");
    Ok(())
}

fn render_cmd(a: RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    let mut spec = SceneSpec::load(&a.scene)?;
    if a.brute_force {
        spec.settings = crate::render::RenderSettings::reference();
    }
    let seed = a.seed.unwrap_or(spec.seed);
    let bvh = Bvh::new(&spec.surface.mesh);
    let scene = Scene {
        surface: &spec.surface,
        bvh: &bvh,
        medium: spec.medium,
    };
    let t1 = Instant::now();
    let frame = render(&scene, &spec.camera, &spec.light, &spec.settings);
    let render_s = t1.elapsed().as_secs_f64();
    let exposure = frame.expose(&spec.sensor, seed);
    let k = &spec.camera.intrinsics;
    let meta = serde_json::json!({
        "scene_file": a.scene.display().to_string(),
        "surface": spec.surface_source,
        "faces": spec.surface.mesh.face_count(),
        "camera": {
            "position_m": spec.camera.position().to_array(),
            "forward": spec.camera.pose.forward().to_array(),
            "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            "width": k.width, "height": k.height,
        },
        "light": {
            "position_m": spec.light.position.to_array(),
            "direction": spec.light.direction.to_array(),
            "half_angle_deg": spec.light.half_angle_rad.to_degrees(),
            "c0": spec.light.c0,
        },
        "medium": spec.medium,
        "sensor": spec.sensor,
        "seed": seed,
        "brute_force": spec.settings.brute_force,
        "render_seconds": render_s,
    });
    let files = write_frame(&a.out, &frame, &exposure, a.npy, meta)
        .with_context(|| format!("writing the outputs to {}", a.out.display()))?;
    let sat = exposure.saturated.iter().filter(|&&s| s).count();
    let seen = frame.face_id.iter().filter(|&&f| f >= 0).count();
    // A closed stdout (e.g. piped into `head`) is not an error of the
    // render: the outputs are on disk. Report, never panic.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "rendered {}x{} of {} ({} faces) in {:.2} s ({} exact A and {} B evaluations); {:.1}% of pixels see the surface, {} saturated",
        frame.width,
        frame.height,
        spec.surface_source,
        spec.surface.mesh.face_count(),
        render_s,
        frame.ambient_evaluations,
        frame.backscatter_evaluations,
        100.0 * seen as f64 / frame.clean.len() as f64,
        sat
    );
    let _ = writeln!(
        out,
        "wrote {} files to {} in {:.2} s total",
        files.len(),
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn texture_cmd(a: TextureArgs) -> Result<()> {
    use crate::estimate::atlas::Atlas;
    use crate::report::{write_face_ply, write_texture_maps, write_textured_obj, TextureMaps};
    let spec = SceneSpec::load(&a.scene)?;
    let surface = &spec.surface;
    let mesh = &surface.mesh;
    let atlas = Atlas::build(mesh, a.texels_per_m2)?;
    let owned: Vec<f32> = (0..atlas.texel_count())
        .map(|t| {
            atlas
                .texel_point(t)
                .map_or(0.0, |(f, p)| surface.albedo.at(p, f) as f32)
        })
        .collect();
    let albedo = atlas.fill_gutters(&owned, 0.0);
    let sigma = vec![0.0f32; albedo.len()];
    let seen: Vec<bool> = (0..albedo.len())
        .map(|t| atlas.source(t).is_some())
        .collect();
    let obj = write_textured_obj(&a.out, &a.stem, mesh, &atlas, &albedo)
        .with_context(|| format!("writing the textured mesh to {}", a.out.display()))?;
    let maps = TextureMaps {
        albedo: &albedo,
        sigma: &sigma,
        seen: &seen,
    };
    let mut files = write_texture_maps(&a.out, &a.stem, &atlas, maps)
        .with_context(|| format!("writing the texture maps to {}", a.out.display()))?;
    let face_albedo: Vec<f64> = (0..mesh.face_count())
        .map(|f| surface.face_mean_albedo(f))
        .collect();
    let ply = a.out.join(format!("{}_faces.ply", a.stem));
    write_face_ply(&ply, mesh, &face_albedo, &vec![0.0; mesh.face_count()])?;
    files.extend([obj.obj, obj.mtl, ply]);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "atlas of {} ({} faces): {} x {} texels at {:.4e} texels/m^2{}",
        spec.surface_source,
        mesh.face_count(),
        atlas.width(),
        atlas.height(),
        atlas.texels_per_m2(),
        if atlas.texels_per_m2() < atlas.requested_texels_per_m2() {
            format!(
                " (lowered from {:.4e} to fit)",
                atlas.requested_texels_per_m2()
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(out, "wrote {} files to {}", files.len(), a.out.display());
    Ok(())
}
