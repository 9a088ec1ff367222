//! `nbuv-emulator`: run the firmware emulator on a pseudo-terminal until
//! Ctrl-C, so that any GRBL sender (UGS, cncjs, pyserial) can talk to it.
//!
//! ```text
//! nbuv-emulator [--link PATH] [--time-scale F] [--start-homed]
//! ```

use std::path::PathBuf;

use nbuv_firmware::emulator::{Emulator, EmulatorConfig};

const USAGE: &str = "usage: nbuv-emulator [--link PATH] [--time-scale F] [--start-homed]\n\
  --link PATH      create a symlink PATH to the pseudo-terminal (e.g. /tmp/ttyNBUV)\n\
  --time-scale F   emulated seconds per real second (default 1)\n\
  --start-homed    start as if $H had completed";

fn parse_args(args: &[String]) -> Result<EmulatorConfig, String> {
    let mut cfg = EmulatorConfig::default();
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
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown argument '{other}'")),
        }
        i += 1;
    }
    Ok(cfg)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cfg = match parse_args(&args) {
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
    let emu = match Emulator::spawn(cfg) {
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
    emu.wait_for_interrupt();
    emu.stop();
    println!("nbuv-emulator: stopped");
}
