//! `nbuv fuse`: re-fuse a recorded scan (the dispatcher hands that to
//! `nbuv scan`'s code), or `nbuv fuse --frames MANIFEST --out DIR`: frames
//! from disk fused over a mesh (see [`crate::frames::fuse_frames`]).

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::frames::{fuse_frames, FuseFramesOptions};

#[derive(Debug, clap::Args)]
pub struct FuseArgs {
    /// The run directory of a complete scan (or --frames instead).
    #[arg(required_unless_present = "frames", conflicts_with = "frames")]
    pub run: Option<PathBuf>,
    /// The rig file (its calibration files are used: new ones give a new
    /// fusion of the same frames).
    #[arg(long, default_value = "rig.toml")]
    pub rig: PathBuf,
    /// Strategies to fuse: nbuv, fixed, or both [default: the scan's].
    #[arg(long, value_enum)]
    pub strategy: Option<super::shared::StrategyChoice>,
    /// Views the scan took [default: the scan's, from its run.json].
    #[arg(long)]
    pub views: Option<usize>,
    /// Camera width the scan used [default: the scan's, from its run.json].
    #[arg(long)]
    pub width: Option<u32>,
    /// Fuse the frames of this frame-set manifest (docs/frames.md) instead
    /// of a recorded scan; needs --out.
    #[arg(long, value_name = "MANIFEST", requires = "out")]
    pub frames: Option<PathBuf>,
    /// With --frames: the relief's mesh (OBJ, PLY, STL) [default: the
    /// manifest's `mesh`].
    #[arg(long, requires = "frames")]
    pub mesh: Option<PathBuf>,
    /// With --frames: the true albedo as a texture over the mesh's UVs
    /// (16-bit PNG or TIFF, EXR, .npy): the summary gives the albedo RMSE,
    /// bias and z-scores [default: the manifest's `truth_texture`].
    #[arg(long, requires = "frames")]
    pub truth_texture: Option<PathBuf>,
    /// With --frames: the medium calibration [default: the manifest's
    /// `medium`].
    #[arg(long, requires = "frames")]
    pub medium: Option<PathBuf>,
    /// With --frames: the run directory to write.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --frames: the stem of the outputs [default: the manifest's
    /// file stem].
    #[arg(long, requires = "frames")]
    pub name: Option<String>,
    /// Leave out the pixels lit by the ambient term alone: none or
    /// ambient-only [default: the rig file's scan.mask, or the manifest's
    /// fusion.mask].
    #[arg(long, value_parser = super::shared::parse_mask)]
    pub mask: Option<crate::fuse::PixelMask>,
    /// With --frames: the image model that descatters the frames
    /// [default: the manifest's fusion.model, else the one the medium file
    /// was fitted with, else multiple].
    #[arg(long, value_enum, requires = "frames")]
    pub model: Option<super::calibrate::MediumModel>,
}

pub fn fuse_frames_cmd(a: FuseArgs) -> Result<()> {
    let (Some(manifest), Some(out)) = (a.frames, a.out) else {
        anyhow::bail!("nbuv fuse --frames needs the manifest and --out DIR");
    };
    let opts = FuseFramesOptions {
        manifest,
        mesh: a.mesh,
        truth_texture: a.truth_texture,
        medium: a.medium,
        out: out.clone(),
        name: a.name,
        mask: a.mask,
        render: crate::render::RenderSettings::fast(),
        model: a.model.map(|m| m.kind()),
    };
    if let Err(e) = crate::logging::log_to(&out) {
        tracing::warn!("no run log in {}: {e}", out.display());
    }
    let summary = fuse_frames(&opts)
        .with_context(|| format!("fusing the frames of {}", opts.manifest.display()))?;
    println!("name      total_uncertainty      entropy  albedo_rmse  albedo_bias  z_mean  z_std");
    let f = |v: Option<f64>, d: usize| v.map_or("-".into(), |x| format!("{x:.d$}"));
    for (name, s) in &summary.strategies {
        println!(
            "{name:<8}  {:>17.3}  {:>11.1}  {:>11}  {:>11}  {:>6}  {:>5}",
            s.total_uncertainty,
            s.entropy,
            f(s.albedo_rmse, 4),
            f(s.albedo_bias, 4),
            f(s.z_mean, 2),
            f(s.z_std, 2)
        );
    }
    println!(
        "{} views fused, {} faces seen; outputs in {}: report.html, summary.json, textured mesh, PLY, maps",
        summary.strategies.values().map(|s| s.views.len()).sum::<usize>(),
        summary.scanned_faces,
        out.display()
    );
    Ok(())
}
