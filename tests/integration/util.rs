//! Helpers shared by the integration tests.

use std::path::Path;
use std::process::{Command, Output};

/// Run the built `nbuv` binary with `args` in `dir`.
pub fn nbuv(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nbuv"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run nbuv")
}

/// A fresh temporary folder.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// The process exit code the binary gives a failure `e` (the one map in
/// `nbuv::cli::exit`).
pub fn exit_code(e: &(dyn std::error::Error + 'static)) -> u8 {
    nbuv::cli::exit::exit_code_of(e)
}
