//! `nbuv render --physics full`: the path tracer on a scene file.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::RenderArgs;
use crate::geometry::Bvh;
use crate::io::pathtraced::write_pathtraced;
use crate::render::pathtrace::{render_full, PathTraceSettings};
use crate::render::Scene;
use crate::scene_file::SceneSpec;

/// The path tracer's settings from the command line.
pub(crate) fn settings(a: &RenderArgs, seed: u64) -> Result<PathTraceSettings> {
    let spp = a.spp.unwrap_or(256);
    let passes = match a.passes {
        Some(p) => p,
        None => PathTraceSettings::default_passes(spp).with_context(|| {
            format!("--spp {spp}: give a sample count with a divisor from 2 to 16 (e.g. a multiple of 16), or --passes")
        })?,
    };
    let s = PathTraceSettings {
        spp,
        passes,
        seed,
        filter: a.pixel_filter,
        ..PathTraceSettings::default()
    };
    s.validate().context("nbuv render --physics full")?;
    Ok(s)
}

/// Render `spec` with the path tracer and write the outputs to `a.out`.
pub(crate) fn render_full_cmd(a: &RenderArgs, scene_file: &Path, spec: SceneSpec) -> Result<()> {
    let t0 = Instant::now();
    if a.brute_force {
        bail!("--brute-force applies to the model (--physics model); the path tracer has no fast path");
    }
    let seed = a.seed.unwrap_or(spec.seed);
    let settings = settings(a, seed)?;
    let bvh = Bvh::new(&spec.surface.mesh);
    let scene = Scene {
        surface: &spec.surface,
        bvh: &bvh,
        medium: spec.medium,
    };
    let frame = render_full(&scene, &spec.camera, &spec.light, &settings)
        .with_context(|| format!("path tracing {}", scene_file.display()))?;
    let exposure = spec.sensor.expose(&frame.image, frame.width, seed);
    let k = &spec.camera.intrinsics;
    let meta = serde_json::json!({
        "scene_file": scene_file.display().to_string(),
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
        "spp": settings.spp,
        "passes": settings.passes,
        "pixel_filter": settings.filter,
        "render_seconds": frame.seconds,
    });
    let files = write_pathtraced(&a.out, &frame, &exposure, a.npy, meta)
        .with_context(|| format!("writing the outputs to {}", a.out.display()))?;
    let n = frame.image.len() as f64;
    let lit: Vec<f64> = frame
        .image
        .iter()
        .zip(&frame.std_error)
        .filter(|(v, _)| **v > 0.0)
        .map(|(v, s)| s / v)
        .collect();
    let rms = (lit.iter().map(|r| r * r).sum::<f64>() / lit.len().max(1) as f64).sqrt();
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "path traced {}x{} of {} ({} faces), {} samples per pixel in {} passes, in {:.2} s; image mean {:.6e} e- (single scatter {:.6e}), per-pixel relative standard error rms {:.2}%",
        frame.width,
        frame.height,
        spec.surface_source,
        spec.surface.mesh.face_count(),
        settings.spp,
        settings.passes,
        frame.seconds,
        frame.image.iter().sum::<f64>() / n,
        frame.single.iter().sum::<f64>() / n,
        100.0 * rms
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
