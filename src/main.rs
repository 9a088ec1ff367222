use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = nbuv::cli::Cli::parse();
    match nbuv::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", nbuv::cli::exit::message(&e));
            ExitCode::from(nbuv::cli::exit::exit_code(&e))
        }
    }
}
