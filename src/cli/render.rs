//! `nbuv render`: one view of a scene file with the image-formation model
//! (or, with `--physics full`, the path tracer: [`full`]).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};

use crate::geometry::Bvh;
use crate::io::frame::write_frame;
use crate::render::{render, Scene};
use crate::scene_file::SceneSpec;

mod full;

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
    /// Which physics: `model` (the single-scattering image model, fast) or
    /// `full` (the path tracer: every order of scattering, with standard
    /// errors and the single-scatter part).
    #[arg(long, default_value = "model")]
    pub physics: crate::render::pathtrace::Physics,
    /// Path tracer: samples per pixel (default 256).
    #[arg(long)]
    pub spp: Option<usize>,
    /// Path tracer: independent passes for the standard error (default:
    /// the largest divisor of spp from 2 to 16).
    #[arg(long)]
    pub passes: Option<usize>,
    /// Path tracer: `center` (the ray through the pixel centre, as the
    /// model) or `box` (the mean over the pixel's square).
    #[arg(long, default_value = "center")]
    pub pixel_filter: crate::render::pathtrace::PixelFilter,
}

pub fn render_cmd(a: RenderArgs) -> Result<()> {
    let t0 = Instant::now();
    let mut spec = SceneSpec::load(&a.scene)?;
    if a.physics == crate::render::pathtrace::Physics::Full {
        return full::render_full_cmd(&a, &a.scene, spec);
    }
    if a.spp.is_some() || a.passes.is_some() || a.pixel_filter != Default::default() {
        anyhow::bail!(
            "--spp, --passes and --pixel-filter apply to the path tracer (--physics full)"
        );
    }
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
    check_finite(&a.scene, &frame)?;
    let exposure = frame.expose(&spec.sensor, seed);
    let meta = metadata(&a.scene, &spec, seed, render_s);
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

/// A component that is not finite is no result: nothing is written.
fn check_finite(scene: &Path, frame: &crate::render::Frame) -> Result<()> {
    for (name, v) in [
        ("D", &frame.direct),
        ("A", &frame.ambient),
        ("B", &frame.backscatter),
        ("I", &frame.clean),
    ] {
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(super::exit::NoResult(format!(
                "{}: the rendered {name} is {} at pixel ({}, {}): the scene's values overflow the model; nothing written",
                scene.display(),
                v[k],
                k % frame.width,
                k / frame.width
            ))
            .into());
        }
    }
    Ok(())
}

/// `meta.json`: the scene as rendered.
fn metadata(scene: &Path, spec: &SceneSpec, seed: u64, render_s: f64) -> serde_json::Value {
    let k = &spec.camera.intrinsics;
    serde_json::json!({
        "scene_file": scene.display().to_string(),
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
    })
}
