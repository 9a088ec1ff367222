use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nbuv::cli::Cli::parse();
    match nbuv::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // a scan says why it stopped in its exit code (see ScanError)
            match e.downcast_ref::<nbuv::scan::ScanError>() {
                Some(s) => ExitCode::from(s.exit_code()),
                None => ExitCode::FAILURE,
            }
        }
    }
}
