//! `nbuv-emulator`: run the firmware emulator on a pseudo-terminal until
//! Ctrl-C, so that any GRBL sender (UGS, cncjs, pyserial) can talk to it.
//!
//! ```text
//! nbuv-emulator [--link PATH] [--time-scale F] [--start-homed] [--axes 3|4|5] [--profile rig|no-switches|stock] [--transcript FILE]
//! ```

use std::path::PathBuf;

use nbuv_emulator::{Emulator, EmulatorConfig};

const USAGE: &str =
    "usage: nbuv-emulator [--link PATH] [--time-scale F] [--start-homed] [--axes N]\n\
  --link PATH      create a symlink PATH to the pseudo-terminal (e.g. /tmp/ttyNBUV)\n\
  --time-scale F   emulated seconds per real second (default 1)\n\
  --start-homed    start as if $H had completed\n\
  --axes N         axes X Y Z [A [B]] (default 5; 3 = a stock 3-axis GRBL board)\n\
  --profile P      settings at power-up: rig (default), no-switches (rig without\n\
                   homing and limits) or stock (a fresh GRBL 1.1h board)\n\
  --transcript F   write what the board received and sent to F, time-stamped";

fn parse_args(args: &[String]) -> Result<(EmulatorConfig, usize), String> {
    let mut cfg = EmulatorConfig::default();
    let mut axes = 5;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--link" => {
                let v = args.get(i + 1).ok_or("--link needs a path")?;
                cfg.link = Some(PathBuf::from(v));
                i += 1;
            }
            "--time-scale" => {
                let v = args.get(i + 1).ok_or("--time-scale needs a number")?;
                cfg.time_scale = v
                    .parse()
                    .map_err(|_| format!("--time-scale: '{v}' is not a number"))?;
                i += 1;
            }
            "--start-homed" => cfg.start_homed = true,
            "--transcript" => {
                let v = args.get(i + 1).ok_or("--transcript needs a path")?;
                cfg.transcript = Some(PathBuf::from(v));
                i += 1;
            }
            "--profile" => {
                let v = args.get(i + 1).ok_or("--profile needs rig or stock")?;
                cfg.profile = match v.as_str() {
                    "rig" => nbuv_firmware::DEFAULT_PROFILE,
                    "no-switches" => nbuv_firmware::NO_SWITCHES_PROFILE,
                    "stock" => nbuv_firmware::STOCK_GRBL_1_1H_PROFILE,
                    _ => return Err(format!("--profile: '{v}' is not rig, no-switches or stock")),
                };
                i += 1;
            }
            "--axes" => {
                let v = args.get(i + 1).ok_or("--axes needs 3, 4 or 5")?;
                axes = match v.parse() {
                    Ok(n @ 3..=5) => n,
                    _ => return Err(format!("--axes: '{v}' is not 3, 4 or 5")),
                };
                i += 1;
            }
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown argument '{other}'")),
        }
        i += 1;
    }
    Ok((cfg, axes))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (cfg, axes) = match parse_args(&args) {
        Ok(c) => c,
        Err(msg) => {
            if !msg.is_empty() {
                eprintln!("nbuv-emulator: {msg}");
            }
            eprintln!("{USAGE}");
            std::process::exit(if msg.is_empty() { 0 } else { 2 });
        }
    };
    let scale = cfg.time_scale;
    let emu = match Emulator::spawn_with_axes(cfg, axes) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("nbuv-emulator: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "nbuv-emulator: GRBL 1.1h emulator on {} (pty {}), time scale {scale}; Ctrl-C to stop",
        emu.port_path().display(),
        emu.slave_path().display()
    );
    if let Err(e) = emu.wait_for_interrupt() {
        eprintln!("nbuv-emulator: {e}");
    }
    emu.stop();
    println!("nbuv-emulator: stopped");
}
