//! `nbuv export RUN [--out DIR]`: a recorded scan as frame sets on disk
//! (see [`crate::export`]).

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::shared::{read_run_record, run_config};

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The run directory of a recorded scan.
    pub run: PathBuf,
    /// Where to write [default: RUN/export].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The rig file the scan ran with [default: the scan's, from its
    /// run.json].
    #[arg(long)]
    pub rig: Option<PathBuf>,
}

pub fn export_cmd(a: ExportArgs) -> Result<()> {
    let record = read_run_record(&a.run)?;
    let rig = a
        .rig
        .clone()
        .or_else(|| record.as_ref().map(|r| r.rig.clone()))
        .unwrap_or_else(|| PathBuf::from("rig.toml"));
    let config = run_config(&rig, record.as_ref().and_then(|r| r.width))?;
    let out = a.out.clone().unwrap_or_else(|| a.run.join("export"));
    let manifests = crate::export::export_run(&config, &a.run, &out)
        .with_context(|| format!("exporting the scan in {}", a.run.display()))?;
    for m in &manifests {
        println!("wrote {}", m.display());
    }
    println!(
        "re-fuse with e.g. `nbuv fuse --frames {} --out DIR`",
        manifests[0].display()
    );
    Ok(())
}
