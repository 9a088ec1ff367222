//! `nbuv scan`: the experiment on the rig.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::shared::{read_run_record, run_config, RunRecord, StrategyChoice};
use crate::scan::{scan, ScanSettings};

/// `runs/scan`, or the first of `runs/scan-2`, `-3`, ... that holds no scan.
fn default_out() -> PathBuf {
    let base = Path::new("runs");
    (1..)
        .map(|n| match n {
            1 => base.join("scan"),
            n => base.join(format!("scan-{n}")),
        })
        .find(|d| !d.join("journal.jsonl").exists())
        .expect("an unused run directory")
}

#[derive(Debug, clap::Args)]
pub struct ScanArgs {
    /// The rig file [default: rig.toml; with --resume, the scan's own,
    /// from its run.json].
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Strategies to run: nbuv, fixed, or both (NBUV first) [default: both;
    /// with --resume, the scan's own].
    #[arg(long, value_enum)]
    pub strategy: Option<StrategyChoice>,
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
    /// Leave out of the fusion the pixels lit by the ambient term alone
    /// (outside the beam, in cast shadows): none or ambient-only [default:
    /// the rig file's scan.mask].
    #[arg(long, value_parser = super::shared::parse_mask)]
    pub mask: Option<crate::fuse::PixelMask>,
    /// Only redo the fusion from the recorded frames (see `nbuv fuse`).
    #[arg(skip)]
    pub fuse_only: bool,
    /// Rig without home switches (plotter.homing = "none"): confirm that
    /// the carriages stand at the configured origin now; the scan takes
    /// their position as the origin (G10 L20 P1). Refused without it.
    #[arg(long)]
    pub origin_here: bool,
}

pub fn scan_cmd(mut a: ScanArgs) -> Result<()> {
    let (out, resume) = run_dir(&mut a)?;
    let rig = a.rig.clone().unwrap_or_else(|| PathBuf::from("rig.toml"));
    let strategy = a.strategy.unwrap_or(StrategyChoice::Both);
    let mut config = run_config(&rig, a.width)?;
    if let (Some(m), Some(plan)) = (a.mask, config.scan.as_mut()) {
        plan.mask = m;
    }
    check_origin(&a, &rig, &config)?;
    let made_dir = !out.exists();
    if !resume && !out.join("journal.jsonl").exists() {
        write_run_record(&a, &rig, &out, strategy)?;
    }
    if out.is_dir() {
        if let Err(e) = crate::logging::log_to(&out) {
            tracing::warn!("no run log in {}: {e}", out.display());
        }
    }
    let strategies = strategy.strategies();
    let settings = ScanSettings {
        strategies,
        out: out.clone(),
        resume,
        #[cfg(feature = "fault-injection")]
        stop_after_views: None,
        views: a.views,
        time_scale: None,
        render: crate::render::RenderSettings::fast(),
        #[cfg(feature = "fault-injection")]
        faults: Vec::new(),
        fuse_only: a.fuse_only,
        #[cfg(feature = "fault-injection")]
        camera_timeout_at_capture: None,
    };
    let summary = match scan_with_progress(&config, &settings) {
        Ok(s) => s,
        Err(e) => {
            // only a scan that stopped on the rig is continued by resuming;
            // a bad configuration or calibration file is not
            // a configuration refused by the rig before any view: leave no
            // run folder behind that would suggest --resume
            if matches!(e, crate::scan::ScanError::Config { .. })
                && made_dir
                && !out.join("journal.jsonl").exists()
            {
                let _ = std::fs::remove_dir_all(&out);
            }
            if matches!(e, crate::scan::ScanError::Hardware(_)) && !a.fuse_only {
                // the resumed scan connects anew and homes (or takes the
                // confirmed origin): no `--home` of the rig commands
                let next = match config.plotter.homing {
                    crate::config::Homing::None { .. } => format!(
                        "place the carriages at the origin and continue with `nbuv scan --resume {} --origin-here` (it connects anew and takes that position as the origin)",
                        out.display()
                    ),
                    crate::config::Homing::Switches => format!(
                        "continue with `nbuv scan --resume {}` (it connects anew and homes)",
                        out.display()
                    ),
                };
                eprintln!(
                    "the scan stopped; the journal in {} is flushed: when the rig is ready again (the error below says what failed), {next}",
                    out.display()
                );
                // the hardware error's own remedy speaks of the rig
                // commands (--home, --origin): the line above replaces it
                if let crate::scan::ScanError::Hardware(h) = e {
                    return Err(crate::scan::ScanError::Hardware(h.without_remedy()).into());
                }
            }
            return Err(e.into());
        }
    };
    print_summary(&summary, &out);
    Ok(())
}

/// The run directory and whether the scan resumes it; a resumed run takes
/// the width, views and strategy it was started with from its `run.json`.
fn run_dir(a: &mut ScanArgs) -> Result<(PathBuf, bool)> {
    let (out, resume) = match &a.resume {
        Some(dir) => (dir.clone(), true),
        None => (a.out.clone().unwrap_or_else(default_out), false),
    };
    if resume && !out.join("journal.jsonl").is_file() && !out.join("run.json").is_file() {
        return Err(crate::scan::ScanError::io(format!(
            "{}: no scan recorded here (neither journal.jsonl nor run.json){}",
            out.display(),
            if out.is_dir() {
                ""
            } else {
                "; the directory does not exist"
            }
        ))
        .into());
    }
    if resume {
        if let Some(r) = read_run_record(&out)? {
            a.width = a.width.or(r.width);
            a.views = a.views.or(r.views);
            a.strategy = a.strategy.take().or(Some(r.strategy));
            a.rig = a.rig.take().or(Some(r.rig));
        }
    }
    Ok((out, resume))
}

/// A rig without home switches moves only once the operator confirms the
/// carriages stand at the origin.
fn check_origin(a: &ScanArgs, rig: &Path, config: &crate::config::RigConfig) -> Result<()> {
    if let crate::config::Homing::None {
        origin_camera_mm: c,
        origin_light_mm: l,
    } = config.plotter.homing
    {
        if !a.origin_here && !a.fuse_only {
            return Err(crate::scan::ScanError::config(format!(
                "{}: this rig has no home switches (plotter.homing = \"none\"): place the camera carriage at {c:?} mm and the light carriage at {l:?} mm, then confirm with --origin-here",
                rig.display()
            ))
            .into());
        }
    }
    Ok(())
}

/// `run.json` of a new run: what `--resume` continues it with.
fn write_run_record(a: &ScanArgs, rig: &Path, out: &Path, strategy: StrategyChoice) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let r = RunRecord {
        rig: rig.to_path_buf(),
        width: a.width,
        views: a.views,
        strategy,
    };
    let record_path = out.join("run.json");
    std::fs::write(&record_path, serde_json::to_string_pretty(&r)?)
        .with_context(|| format!("writing {}", record_path.display()))?;
    Ok(())
}

/// The scan with a progress bar (views done, the last view's gain).
fn scan_with_progress(
    config: &crate::config::RigConfig,
    settings: &ScanSettings,
) -> Result<crate::scan::ScanSummary, crate::scan::ScanError> {
    let n_strategies = settings.strategies.len() as u64;
    let path_len = config.scan.as_ref().map_or(1, |s| s.camera_path_mm.len());
    let total = n_strategies * settings.views.unwrap_or(path_len).min(path_len) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} views  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = scan(
        config,
        settings,
        Some(super::shared::interrupt_flag()),
        |name, t, n, gain| {
            bar.set_length(n_strategies * n as u64);
            bar.inc(1);
            bar.set_message(match gain {
                Some(g) => format!("{name} view {t}: gain {g:.1}"),
                None => format!("{name} view {t}"),
            });
        },
    );
    bar.finish_and_clear();
    result
}

/// U, entropy and albedo RMSE of each strategy, and where the outputs are.
fn print_summary(summary: &crate::scan::ScanSummary, out: &Path) {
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
}
