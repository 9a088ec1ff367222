use std::process::ExitCode;

fn main() -> ExitCode {
    println!("nbuv {}", env!("CARGO_PKG_VERSION"));
    ExitCode::SUCCESS
}
