//! What more than one command needs: the Ctrl-C flag, the run record and
//! the rig as a scan ran it, the pixel-mask option.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::config::RigConfig;

/// The Ctrl-C flag: set by the first Ctrl-C, which makes every wait of the
/// plotter abort and stop safely (feed hold, then reset; LED off).
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let f = Arc::new(AtomicBool::new(false));
        let g = f.clone();
        if let Err(e) = ctrlc::set_handler(move || {
            eprintln!("\ninterrupted: stopping safely ...");
            g.store(true, Ordering::SeqCst);
        }) {
            crate::warnings::warn(format!("no Ctrl-C handler ({e})"));
        }
        f
    })
    .clone()
}

/// `--strategy`: which strategies a scan runs (or `nbuv fuse` fuses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StrategyChoice {
    /// The light with the largest predicted information gain at each stop.
    Nbuv,
    /// The fixed baseline light beside the camera.
    Fixed,
    /// NBUV, then the baseline.
    Both,
}

impl StrategyChoice {
    /// The strategies to run, in order.
    pub(crate) fn strategies(self) -> Vec<crate::scan::Strategy> {
        use crate::scan::Strategy;
        match self {
            StrategyChoice::Nbuv => vec![Strategy::Nbuv],
            StrategyChoice::Fixed => vec![Strategy::Fixed],
            StrategyChoice::Both => vec![Strategy::Nbuv, Strategy::Fixed],
        }
    }
}

/// `run.json`: how the scan was started, so that `--resume` and `nbuv
/// fuse` go on with the same camera size, views and strategies.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct RunRecord {
    pub(crate) rig: PathBuf,
    pub(crate) width: Option<u32>,
    pub(crate) views: Option<usize>,
    pub(crate) strategy: StrategyChoice,
}

/// Parse the text of a `run.json`.
pub(crate) fn parse_run_record(text: &str) -> serde_json::Result<RunRecord> {
    serde_json::from_str(text)
}

/// The `run.json` of run directory `dir`, if there is one.
pub(crate) fn read_run_record(dir: &Path) -> Result<Option<RunRecord>> {
    let record_path = dir.join("run.json");
    let file = record_path.display();
    match std::fs::read_to_string(&record_path) {
        Ok(text) => match parse_run_record(&text) {
            Ok(r) => Ok(Some(r)),
            Err(e) => Err(crate::scan::ScanError::io_from(format!("{file}: not a run record (it names the rig file, width, views and strategy the scan was started with)"), e).into()),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(crate::scan::ScanError::io_from(file.to_string(), e).into()),
    }
}

/// The rig file `rig` as a scan runs it: with `--width`, the simulated
/// camera at that width (height at 4:3, the same field of view).
pub(crate) fn run_config(rig: &Path, width: Option<u32>) -> Result<RigConfig> {
    let mut config = RigConfig::load(rig)?;
    if let Some(w) = width {
        if !(32..=4096).contains(&w) {
            anyhow::bail!("--width must be 32..=4096 pixels, got {w}");
        }
        let k = &config.camera.intrinsics;
        let hfov = 2.0 * (0.5 * k.width as f64 / k.fx).atan();
        config.camera.intrinsics = crate::geometry::Intrinsics::from_hfov(w, w * 3 / 4, hfov);
        config.geometry.intrinsics = config.camera.intrinsics;
    }
    Ok(config)
}

/// `--mask none|ambient-only`.
pub fn parse_mask(s: &str) -> Result<crate::fuse::PixelMask, String> {
    s.parse()
}
