//! A real plotter with the simulated camera: `backend = "grbl"` pointed at
//! two stand-alone emulated boards (`nbuv rig emulate --axes 3`, separate
//! processes on pseudo-terminals, as two stock 3-axis GRBL boards), frames
//! rendered at the positions the boards report. `rig status`, `move`,
//! `jog`, `light` and `scan` run, with switches and without (a declared
//! origin), and the scan's summary equals the fully simulated rig's.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{nbuv, tempdir};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");

/// A stand-alone emulated board, killed when dropped.
struct Board(Child);

impl Drop for Board {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn board(link: &Path, profile: &str) -> Board {
    let child = Command::new(env!("CARGO_BIN_EXE_nbuv"))
        .args(["rig", "emulate", "--axes", "3", "--time-scale", "20"])
        .args(["--profile", profile, "--link"])
        .arg(link)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start nbuv rig emulate");
    let t0 = Instant::now();
    while !link.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no {}",
            link.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Board(child)
}

/// The default rig file with two boards; the plotter on `ports` if given.
pub(crate) fn rig_file(
    d: &Path,
    name: &str,
    ports: Option<[&Path; 2]>,
    homing_none: bool,
) -> PathBuf {
    let mut t = std::fs::read_to_string(RIG).unwrap();
    t = t.replacen("wiring = \"single\"", "wiring = \"two\"", 1);
    if let Some([a, b]) = ports {
        t = t.replacen("\nbackend = \"sim\"", "\nbackend = \"grbl\"", 1);
        t = t.replacen(
            "ports = []",
            &format!(
                "ports = [{:?}, {:?}]",
                a.display().to_string(),
                b.display().to_string()
            ),
            1,
        );
    }
    if homing_none {
        t = t.replacen("homing = \"switches\"", "homing = \"none\"", 1);
    }
    let p = d.join(name);
    std::fs::write(&p, t).unwrap();
    p
}

pub(crate) fn ok(o: &std::process::Output) -> String {
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    );
    assert!(
        o.status.success(),
        "exit {:?}\n{out}\n{err}",
        o.status.code()
    );
    out
}

fn scan(d: &Path, rig: &Path, out: &str, extra: &[&str]) -> String {
    let rig = rig.display().to_string();
    let mut args = vec![
        "scan", "--rig", &rig, "--out", out, "--width", "160", "--views", "3",
    ];
    args.extend_from_slice(extra);
    ok(&nbuv(d, &args));
    std::fs::read_to_string(d.join(out).join("summary.json")).unwrap()
}

fn run_on_boards(homing_none: bool) {
    let dir = tempdir();
    let d = dir.path();
    let (la, lb) = (d.join("ttyA"), d.join("ttyB"));
    let profile = if homing_none { "no-switches" } else { "rig" };
    let (_a, _b) = (board(&la, profile), board(&lb, profile));
    let rig = rig_file(d, "grbl.toml", Some([&la, &lb]), homing_none);
    let r = rig.display().to_string();
    let establish = if homing_none { "--origin" } else { "--home" };

    let s = ok(&nbuv(d, &["rig", "status", "--rig", &r]));
    assert!(s.contains("homed: false"), "{s}");
    let s = ok(&nbuv(
        d,
        &[
            "rig",
            "move",
            "--rig",
            &r,
            establish,
            "--camera=-250,-150",
            "--light=-200,-120",
        ],
    ));
    assert!(
        s.contains("at: camera -250.000, -150.000 mm; light -200.000, -120.000 mm"),
        "{s}"
    );
    let s = ok(&nbuv(
        d,
        &[
            "rig",
            "jog",
            "--rig",
            &r,
            establish,
            "--carriage",
            "light",
            "--by=-60,-20",
        ],
    ));
    assert!(s.contains("light"), "{s}");
    let s = ok(&nbuv(
        d,
        &["rig", "light", "--rig", &r, establish, "--duty", "0.5"],
    ));
    assert!(s.contains("LED at duty 0.5"), "{s}");
    // Without --home/--origin a move is refused, naming what to add.
    let o = nbuv(d, &["rig", "move", "--rig", &r, "--camera=-100,-100"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(establish), "{err}");

    let extra: &[&str] = if homing_none { &["--origin-here"] } else { &[] };
    let on_boards = scan(d, &rig, "grbl", extra);
    let sim = rig_file(d, "sim.toml", None, false);
    let simulated = scan(d, &sim, "sim", &[]);
    // Everything but the rig file's name agrees.
    let parse = |t: &str| {
        let mut v: serde_json::Value = serde_json::from_str(t).unwrap();
        v.as_object_mut().unwrap().remove("rig");
        v
    };
    let (b, s) = (parse(&on_boards), parse(&simulated));
    assert!(
        b == s,
        "the scan on the boards differs from the simulated rig's: U {} vs {}",
        b["strategies"]["nbuv"]["total_uncertainty"],
        s["strategies"]["nbuv"]["total_uncertainty"]
    );
}

#[test]
fn real_plotter_with_the_simulated_camera_on_switches() {
    run_on_boards(false);
}

#[test]
fn real_plotter_with_the_simulated_camera_without_switches() {
    run_on_boards(true);
}

#[test]
fn a_rig_without_switches_needs_the_origin_confirmed_and_exits_2() {
    let dir = tempdir();
    let d = dir.path();
    let rig = rig_file(d, "none.toml", None, true);
    let r = rig.display().to_string();
    let o = nbuv(d, &["scan", "--rig", &r, "--out", "run", "--views", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--origin-here"), "{err}");
    assert_eq!(
        err.matches("no home switches").count(),
        1,
        "printed once: {err}"
    );
    assert!(!d.join("run").exists());
}

#[test]
fn fresh_stock_boards_are_refused_then_set_up_with_rig_settings_write() {
    let dir = tempdir();
    let d = dir.path();
    let (la, lb) = (d.join("ttyA"), d.join("ttyB"));
    let (_a, _b) = (board(&la, "stock"), board(&lb, "stock"));
    let rig = rig_file(d, "grbl.toml", Some([&la, &lb]), false);
    let r = rig.display().to_string();
    // Refused with the list of differing settings, exit 2.
    let o = nbuv(d, &["rig", "status", "--rig", &r]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("$22") && err.contains("$100"), "{err}");
    // The difference, then the write ($22 before $20), read back.
    let s = ok(&nbuv(d, &["rig", "settings", "--rig", &r]));
    assert!(s.contains("board 1: $22") && s.contains("differ"), "{s}");
    let s = ok(&nbuv(d, &["rig", "settings", "--rig", &r, "--write"]));
    assert!(s.contains("match the rig profile"), "{s}");
    let s = ok(&nbuv(d, &["rig", "settings", "--rig", &r]));
    assert!(s.contains("every board matches"), "{s}");
    ok(&nbuv(d, &["rig", "status", "--rig", &r]));
    // (No move: the emulator's rails keep the stock board's mechanics,
    // 250 steps/mm, which the rig profile's steps/mm do not describe.)
}
