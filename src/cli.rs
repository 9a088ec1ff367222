//! Command-line interface (clap). The binary's `main` only dispatches.
//!
//! One module per command; each depends on the application's library and on
//! [`shared`] only, never on another command or on this module.

mod calibrate;
mod emulate;
pub mod exit;
mod export;
mod fuse;
mod render;
mod rig;
mod scan;
mod shared;
mod simulate;
mod texture;

use anyhow::Result;
use clap::{Parser, Subcommand};

use self::fuse::FuseArgs;

/// Whether `text` is a valid `run.json` (the fuzz targets' entry point).
pub fn parse_run_record(text: &str) -> Result<(), String> {
    shared::parse_run_record(text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}
use self::scan::ScanArgs;

/// nbuv: the next best underwater view.
#[derive(Debug, Parser)]
#[command(name = "nbuv", version, about)]
pub struct Cli {
    /// More log output on stderr: -v info, -vv debug (RUST_LOG, e.g.
    /// `RUST_LOG=nbuv=debug`, overrides). The run directory's nbuv.log
    /// keeps info and above.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render one view of a scene with the image-formation model: D, A, B,
    /// E, noise-free and noisy I, face ids and depth (`--physics full`: the
    /// path tracer, every order of scattering).
    Render(render::RenderArgs),
    /// Operate the rig by hand.
    Rig {
        #[command(subcommand)]
        command: RigCommand,
    },
    /// Calibrate the rig: the medium on a white sheet, the sensor, the
    /// camera intrinsics.
    Calibrate {
        #[command(subcommand)]
        command: CalibrateCommand,
    },
    /// Write a scene's ground-truth albedo over a texture atlas: textured
    /// OBJ + MTL + 16-bit PNG, EXR and NumPy maps, and a PLY with per-face
    /// albedo.
    Texture(texture::TextureArgs),
    /// Simulate a scan of a built-in scene on noisy rendered frames:
    /// fixed baseline (plain averaging and ML fusion), greedy NBUV and,
    /// for the cube, path optimisation; prints per-view choices and per
    /// strategy U, entropy and albedo RMSE.
    Simulate(simulate::SimulateArgs),
    /// Run the experiment on the rig (default: the simulated tank): v(0),
    /// then per camera position the light chosen by information gain (and
    /// the fixed baseline), with a run journal that `--resume` continues.
    Scan(ScanArgs),
    /// Redo the fusion of a recorded scan offline (e.g. with new
    /// calibration files), or fuse frames from disk described by a
    /// frame-set manifest (--frames); writes the outputs and summary.
    Fuse(FuseArgs),
    /// Write a recorded scan as frame-set manifests with its frames in e-,
    /// its calibration and mesh, to re-fuse it elsewhere with `nbuv fuse
    /// --frames`.
    Export(export::ExportArgs),
}

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Fit beta, g, C0 (and the LED cone) in situ on the white sheet of
    /// `[calibration.sheet]`; writes calibration/medium.toml.
    Medium(calibrate::CalibrateArgs),
    /// Photon transfer curve: gain, read noise, full well; writes
    /// calibration/sensor.toml.
    Sensor(calibrate::CalibrateArgs),
    /// Import intrinsics from an OpenCV or ROS YAML file.
    Intrinsics(calibrate::IntrinsicsArgs),
}

#[derive(Debug, Subcommand)]
pub enum RigCommand {
    /// Connect and report the controller state and carriage positions.
    Status(rig::RigFileArgs),
    /// Compare every board's settings with the rig profile; --write writes
    /// the profile's values ($22 before $20) and reads them back.
    Settings(rig::SettingsArgs),
    /// Rig without home switches (plotter.homing = "none"): take the
    /// carriages' current position as the configured origin (G10 L20 P1).
    /// Place them there first; every later command needs --origin again.
    Origin(rig::RigFileArgs),
    /// Home the carriages ($H).
    Home(rig::RigFileArgs),
    /// Move the carriages to absolute positions (machine mm).
    Move(rig::MoveArgs),
    /// Move a carriage by a relative amount (mm).
    Jog(rig::JogArgs),
    /// Set the LED duty (0 = off).
    Light(rig::LightArgs),
    /// Capture a frame (EXR, .npy, PNG preview, JSON metadata).
    Capture(rig::CaptureArgs),
    /// Run the plotter firmware emulator on a pseudo-terminal until Ctrl-C
    /// (a stock GRBL 1.1h board with axes X Y Z A B; see firmware/README.md).
    Emulate(emulate::EmulateArgs),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    crate::logging::init(cli.verbose);
    match cli.command {
        Command::Render(a) => render::render_cmd(a),
        Command::Rig { command } => match command {
            RigCommand::Emulate(a) => emulate::emulate_cmd(a),
            RigCommand::Status(a) => rig::status(a),
            RigCommand::Settings(a) => rig::settings(a),
            RigCommand::Home(a) => rig::home(a),
            RigCommand::Origin(a) => rig::origin(a),
            RigCommand::Move(a) => rig::move_cmd(a),
            RigCommand::Jog(a) => rig::jog(a),
            RigCommand::Light(a) => rig::light(a),
            RigCommand::Capture(a) => rig::capture(a),
        },
        Command::Calibrate { command } => match command {
            CalibrateCommand::Medium(a) => calibrate::medium(a),
            CalibrateCommand::Sensor(a) => calibrate::sensor(a),
            CalibrateCommand::Intrinsics(a) => calibrate::intrinsics(a),
        },
        Command::Texture(a) => texture::texture_cmd(a),
        Command::Simulate(a) => simulate::simulate_cmd(a),
        Command::Scan(a) => scan::scan_cmd(a),
        Command::Fuse(a) => match (a.frames.is_some(), a.run.clone()) {
            (true, _) => fuse::fuse_frames_cmd(a),
            (false, Some(run)) => scan::scan_cmd(ScanArgs {
                rig: Some(a.rig),
                strategy: a.strategy,
                out: Some(run.clone()),
                resume: Some(run),
                views: a.views,
                width: a.width,
                mask: a.mask,
                fuse_only: true,
                origin_here: false,
            }),
            (false, None) => {
                anyhow::bail!("give the run directory of a scan, or --frames MANIFEST")
            }
        },
        Command::Export(a) => export::export_cmd(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_strategy_is_refused_with_the_valid_ones() {
        for cmd in ["scan", "fuse"] {
            let e = Cli::try_parse_from(["nbuv", cmd, "--strategy", "greedy"]).unwrap_err();
            let s = e.to_string();
            assert!(
                s.contains("'greedy'")
                    && s.contains("--strategy")
                    && s.contains("nbuv, fixed, both"),
                "{cmd}: {s}"
            );
        }
        let Command::Scan(a) = Cli::try_parse_from(["nbuv", "scan", "--strategy", "fixed"])
            .unwrap()
            .command
        else {
            panic!("not a scan");
        };
        assert_eq!(a.strategy, Some(shared::StrategyChoice::Fixed));
    }

    #[test]
    fn the_run_record_keeps_the_strategy_and_refuses_an_unknown_one() {
        let r = shared::parse_run_record(
            r#"{"rig": "rig.toml", "width": null, "views": 3, "strategy": "nbuv"}"#,
        )
        .unwrap();
        assert_eq!(r.strategy, shared::StrategyChoice::Nbuv);
        let e = shared::parse_run_record(
            r#"{"rig": "rig.toml", "width": null, "views": 3, "strategy": "greedy"}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("greedy") && e.contains("`both`"), "{e}");
    }
}
