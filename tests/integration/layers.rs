//! The layers: the model crate and the firmware core stay free of hardware
//! and OS crates, and the arrows point one way (app -> hw -> model,
//! emulator -> firmware core). Read from `cargo tree` of this workspace.

use std::process::Command;

/// Crates that talk to devices, pseudo-terminals or signals.
const HARDWARE: [&str; 6] = ["serialport", "v4l", "v4l2-sys-mit", "libc", "nix", "ctrlc"];

/// The names of `package`'s normal (non-dev, non-build) dependencies,
/// transitively, with `features` enabled.
fn normal_deps(package: &str, features: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["tree", "--offline", "--locked", "-e", "normal"])
        .args(["--prefix", "none", "--format", "{p}", "-p", package])
        .args([
            "--manifest-path",
            concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"),
        ]);
    for f in features {
        cmd.args(["--features", f]);
    }
    let out = cmd.output().expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("utf-8 from cargo tree")
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(String::from)
        .collect()
}

fn present<'a>(deps: &[String], names: &[&'a str]) -> Vec<&'a str> {
    names
        .iter()
        .copied()
        .filter(|n| deps.iter().any(|d| d == n))
        .collect()
}

#[test]
fn the_model_has_no_hardware_dependency() {
    let deps = normal_deps("nbuv-model", &[]);
    assert!(deps.iter().any(|d| d == "nbuv-model"), "{deps:?}");
    assert!(deps.iter().any(|d| d == "rayon"), "{deps:?}");
    assert_eq!(present(&deps, &HARDWARE), Vec::<&str>::new());
    let upper = ["nbuv", "nbuv-hw", "nbuv-emulator", "nbuv-firmware"];
    assert_eq!(present(&deps, &upper), Vec::<&str>::new());
}

#[test]
fn the_firmware_core_has_no_std_dependency() {
    let deps = normal_deps("nbuv-firmware", &[]);
    let std_side = [
        "libc",
        "thiserror",
        "nbuv-emulator",
        "nbuv-model",
        "nbuv-hw",
    ];
    assert_eq!(present(&deps, &std_side), Vec::<&str>::new());
    assert!(deps.iter().any(|d| d == "embedded-hal"), "{deps:?}");
}

#[test]
fn the_check_sees_hardware_crates_where_they_are() {
    // The same query on the hardware crate finds them: the checks above
    // are not vacuous.
    let hw = normal_deps("nbuv-hw", &["nbuv-hw/v4l2"]);
    let found = present(&hw, &HARDWARE);
    for name in ["serialport", "v4l", "libc"] {
        assert!(found.contains(&name), "{name} not in {found:?}");
    }
    assert!(hw.iter().any(|d| d == "nbuv-model"));
    let emu = normal_deps("nbuv-emulator", &[]);
    assert!(
        present(&emu, &["nix", "ctrlc", "nbuv-firmware"]).len() == 3,
        "{emu:?}"
    );
}
