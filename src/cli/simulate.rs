//! `nbuv simulate`: the binary edge of [`crate::plan::simulate`].

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::plan::path::PathSearchSettings;
use crate::plan::{simulate, SimConfig, SimReport};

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

pub fn simulate_cmd(a: SimulateArgs) -> Result<()> {
    let cfg = sim_config(&a)?;
    let report = simulate(&cfg).with_context(|| format!("simulating scene {:?}", a.scene))?;
    let mut out = std::io::stdout().lock();
    print_report(&mut out, &report);
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        let _ = writeln!(out, "wrote {}", p.display());
    }
    if let Some(dir) = &a.out {
        write_outputs(&mut out, dir, &a.scene, &cfg, &report)?;
    }
    Ok(())
}

/// The scene's simulation with the command's overrides, checked.
fn sim_config(a: &SimulateArgs) -> Result<SimConfig> {
    let mut cfg = SimConfig::for_scene(&a.scene)?;
    cfg.seed = a.seed;
    if let Some(w) = a.width {
        if !(16..=4096).contains(&w) {
            bail!("--width must be 16..=4096 pixels, got {w}");
        }
        cfg.width = w;
        cfg.height = (w * 3 / 4).max(12);
    }
    if let Some(n) = a.views {
        if n == 0 {
            bail!("--views must be at least 1");
        }
        cfg.views = Some(n);
    }
    if let Some(k) = a.lookahead {
        if k < 2 {
            bail!("--lookahead must be at least 2 candidates, got {k}");
        }
        cfg.lookahead_top_k = k;
    }
    if a.path && cfg.path.is_none() {
        let alt = crate::scenes::builtin(&a.scene)
            .map(|s| s.setup.altitude_m)
            .unwrap_or(0.4);
        cfg.path = Some(PathSearchSettings::for_altitude(alt));
    }
    Ok(cfg)
}

/// The views of each strategy and the figures of merit, as a table.
fn print_report(out: &mut impl Write, report: &SimReport) {
    let _ = writeln!(
        out,
        "scene {} ({}x{} frames, R_min {:.0} px/m^2, seed {}): {} faces scanned; planning {:.1} s, rendering {:.1} s",
        report.scene,
        report.width,
        report.height,
        report.r_min_px_per_m2,
        report.seed,
        report.scanned_faces,
        report.planning_seconds,
        report.render_seconds
    );
    for s in &report.strategies {
        let _ = writeln!(out, "\n{}:", s.name);
        let _ = writeln!(
            out,
            "  view  camera x,y,z (m)         light x,y,z (m)          light dir               cand   pred IG   real IG"
        );
        for v in &s.views {
            let c = v.camera_position_m;
            let l = v.light_position_m;
            let d = v.light_direction;
            let cand = v
                .candidate
                .zip(v.candidates)
                .map_or("-".to_string(), |(i, n)| format!("{i}/{n}"));
            let pred = v
                .predicted_gain
                .map_or("-".to_string(), |g| format!("{g:.1}"));
            let _ = writeln!(
                out,
                "  {:>4}  {:>6.3} {:>6.3} {:>6.3}   {:>6.3} {:>6.3} {:>6.3}   {:>6.3} {:>6.3} {:>6.3}  {:>7} {:>9} {:>9.1}",
                v.index, c[0], c[1], c[2], l[0], l[1], l[2], d[0], d[1], d[2], cand, pred, v.realised_gain
            );
        }
    }
    let _ = writeln!(
        out,
        "\nstrategy          total_uncertainty      entropy   albedo_rmse"
    );
    for s in &report.strategies {
        let _ = writeln!(
            out,
            "{:<16} {:>18.2} {:>12.1} {:>13.4}",
            s.name, s.total_uncertainty, s.entropy, s.albedo_rmse
        );
    }
}

/// Plots, and the fused textures and meshes of each strategy: the frames
/// fused per texel over an atlas at R_min, and the per-face scalar fusion.
fn write_outputs(
    out: &mut impl Write,
    dir: &Path,
    scene_name: &str,
    cfg: &SimConfig,
    report: &SimReport,
) -> Result<()> {
    let scene = crate::scenes::builtin(scene_name).context("scene vanished")?;
    let files = crate::report::top_view::write_plots(dir, report, &scene.surface)
        .with_context(|| format!("writing plots to {}", dir.display()))?;
    for f in files {
        let _ = writeln!(out, "wrote {}", f.display());
    }
    let mesh = &scene.surface.mesh;
    let bvh = crate::geometry::Bvh::new(mesh);
    let atlas = std::sync::Arc::new(
        crate::estimate::atlas::Atlas::build(mesh, report.r_min_px_per_m2)
            .context("building the texture atlas")?,
    );
    let k = cfg.intrinsics();
    for s in &report.strategies {
        let mut fusion = crate::estimate::atlas::TexelFusion::new(atlas.clone());
        for fr in &s.frames {
            let d = &fr.descattered;
            fusion
                .add_view(
                    &fr.view.camera(k),
                    &bvh,
                    crate::estimate::atlas::FrameView {
                        width: d.width as u32,
                        height: d.height as u32,
                        rho_hat: &d.rho_hat,
                        variance: &d.variance,
                        valid: &d.valid,
                    },
                )
                .with_context(|| format!("fusing the frames of {}", s.name))?;
        }
        let files =
            crate::report::write_fusion_outputs(dir, &s.name, mesh, &fusion, &s.rho, &s.sigma)
                .with_context(|| format!("writing the textures of {}", s.name))?;
        let _ = writeln!(
            out,
            "wrote {} files of {} (textured OBJ/MTL/PNG, PLY, EXR, npy)",
            files.len(),
            s.name
        );
    }
    Ok(())
}
