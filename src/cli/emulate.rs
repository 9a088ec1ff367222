//! `nbuv rig emulate`: the plotter firmware emulator on a pseudo-terminal.

use std::path::PathBuf;

use anyhow::{Context, Result};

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
    /// Settings at power-up: "rig" (the rig profile), "no-switches" (the
    /// rig profile with homing and limits off, for `homing = "none"`) or
    /// "stock" (a fresh GRBL 1.1h board: homing and limits off, 250
    /// steps/mm, 200 mm travel).
    #[arg(long, default_value = "rig", value_parser = ["rig", "no-switches", "stock"])]
    pub profile: String,
    /// Write the board's transcript to this file (created or truncated):
    /// every line and real-time byte received and every line sent, one a
    /// line, time-stamped with the wall clock (s since 1970), unbuffered.
    #[arg(long)]
    pub transcript: Option<PathBuf>,
}

pub fn emulate_cmd(a: EmulateArgs) -> Result<()> {
    use nbuv_emulator::{Emulator, EmulatorConfig};
    let emu = Emulator::spawn_with_axes(
        EmulatorConfig {
            link: Some(a.link.clone()),
            time_scale: a.time_scale,
            start_homed: a.start_homed,
            transcript: a.transcript.clone(),
            profile: match a.profile.as_str() {
                "stock" => nbuv_firmware::STOCK_GRBL_1_1H_PROFILE,
                "no-switches" => nbuv_firmware::NO_SWITCHES_PROFILE,
                _ => nbuv_firmware::DEFAULT_PROFILE,
            },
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
    let waited = emu.wait_for_interrupt();
    emu.stop();
    println!("nbuv rig emulate: stopped");
    waited.context("waiting for Ctrl-C")?;
    Ok(())
}
