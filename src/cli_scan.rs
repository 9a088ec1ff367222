//! `nbuv scan`: the experiment on the rig.

use anyhow::Result;

use crate::cli::ScanArgs;
use crate::config::RigConfig;
use crate::scan::{scan, ScanSettings, Strategy};

pub fn scan_cmd(a: ScanArgs) -> Result<()> {
    let mut config = RigConfig::load(&a.rig)?;
    if let Some(w) = a.width {
        if !(32..=4096).contains(&w) {
            anyhow::bail!("--width must be 32..=4096 pixels, got {w}");
        }
        let k = &config.camera.intrinsics;
        let hfov = 2.0 * (0.5 * k.width as f64 / k.fx).atan();
        config.camera.intrinsics = crate::geometry::Intrinsics::from_hfov(w, w * 3 / 4, hfov);
        config.geometry.intrinsics = config.camera.intrinsics;
    }
    let strategies = match a.strategy.as_str() {
        "nbuv" => vec![Strategy::Nbuv],
        "fixed" => vec![Strategy::Fixed],
        _ => vec![Strategy::Nbuv, Strategy::Fixed],
    };
    let (out, resume) = match &a.resume {
        Some(dir) => (dir.clone(), true),
        None => (a.out.clone(), false),
    };
    let settings = ScanSettings {
        strategies: strategies.clone(),
        out: out.clone(),
        resume,
        stop_after_views: None,
        views: a.views,
        time_scale: None,
        render: crate::render::RenderSettings::fast(),
        faults: Vec::new(),
        fuse_only: a.fuse_only,
        camera_timeout_at_capture: None,
    };
    let total = strategies.len() as u64 * a.views.unwrap_or(11) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} views  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = scan(
        &config,
        &settings,
        Some(crate::cli_rig::interrupt_flag()),
        |name, t, n, gain| {
            bar.set_length(strategies.len() as u64 * n as u64);
            bar.inc(1);
            bar.set_message(match gain {
                Some(g) => format!("{name} view {t}: gain {g:.1}"),
                None => format!("{name} view {t}"),
            });
        },
    );
    bar.finish_and_clear();
    let summary = match result {
        Ok(s) => s,
        Err(e) => {
            eprintln!(
                "the scan stopped; the journal in {} is flushed: continue with `nbuv scan --resume {}`",
                out.display(),
                out.display()
            );
            return Err(e.into());
        }
    };
    println!("strategy  total_uncertainty      entropy  albedo_rmse");
    for (name, s) in &summary.strategies {
        println!(
            "{name:<8}  {:>17.3}  {:>11.1}  {:>11}",
            s.total_uncertainty,
            s.entropy,
            s.albedo_rmse.map_or("-".into(), |r| format!("{r:.4}"))
        );
    }
    println!(
        "outputs in {}: report.html, summary.json, journal.jsonl, textured meshes (*.obj), PLY, albedo/sigma maps",
        out.display()
    );
    Ok(())
}
