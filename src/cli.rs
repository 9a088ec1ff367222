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
    /// Simulate a scan of a built-in scene on noisy rendered frames:
    /// fixed baseline (plain averaging and ML fusion), greedy NBUV and,
    /// for the cube, path optimisation; prints per-view choices and per
    /// strategy U, entropy and albedo RMSE.
    Simulate(SimulateArgs),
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
    #[arg(long, default_value = "rig.toml")]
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
        Command::Simulate(a) => crate::cli_simulate::simulate_cmd(a),
    }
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
