//! Issue 16's examples, each one value changed in the default `rig.toml`,
//! `scenes/box-on-floor.toml` or a calibration file: every one gets a clean
//! error naming the file and the field (never a panic, a hang, or exit 0
//! with a figure computed from nonsense).

use std::path::Path;
use std::time::{Duration, Instant};

use nbuv::config::RigConfig;
use nbuv::scene_file::SceneSpec;

use crate::util::{nbuv, tempdir};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn rig_text() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("rig.toml")).unwrap()
}

/// The default rig file with `from` replaced by `to` (which must occur).
fn rig_with(from: &str, to: &str) -> String {
    let t = rig_text();
    assert!(t.contains(from), "rig.toml has no {from:?}");
    t.replacen(from, to, 1)
}

/// The rig file's error for `text`: it must name the file and `field`.
fn rig_error(text: &str, field: &str) -> String {
    let path = Path::new(ROOT).join("rig.toml");
    let e = RigConfig::parse(text, &path)
        .expect_err("refused")
        .to_string();
    assert!(e.contains("rig.toml") && e.contains(field), "{e}");
    e
}

#[test]
fn absurd_rig_values_are_refused_by_field() {
    for (from, to, field) in [
        ("settle_s = 0.0", "settle_s = 1e30", "plotter.settle_s"),
        ("settle_s = 0.0", "settle_s = 100000", "plotter.settle_s"),
        ("settle_s = 0.0", "settle_s = nan", "plotter.settle_s"),
        (
            "feed_mm_per_min = 3000.0",
            "feed_mm_per_min = 1e30",
            "plotter.feed_mm_per_min",
        ),
        (
            "candidate_azimuths = 8",
            "candidate_azimuths = 9223372036854775807",
            "scan.candidate_azimuths",
        ),
        (
            "candidate_azimuths = 8",
            "candidate_azimuths = 1000000000",
            "scan.candidate_azimuths",
        ),
        (
            "center_m = [0.0, 0.0, 0.0]",
            "center_m = [nan, 0.0, 0.0]",
            "calibration.sheet.center_m",
        ),
        (
            "center_m = [0.0, 0.0, 0.0]",
            "center_m = [0.0, 1e300, 0.0]",
            "calibration.sheet.center_m",
        ),
        ("exposure_s = 0.05", "exposure_s = inf", "camera.exposure_s"),
        ("c0 = 5000.0", "c0 = 1e300", "sim.c0"),
    ] {
        rig_error(&rig_with(from, to), field);
    }
    // frames_averaged of a million: refused (a Ctrl-C could not end it)
    let t = rig_text();
    let i = t
        .find("frames_averaged = 1")
        .expect("camera.frames_averaged");
    let text = format!("{}frames_averaged = 1000000{}", &t[..i], &t[i + 19..]);
    rig_error(&text, "frames_averaged");
}

fn scene_text() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("scenes/box-on-floor.toml")).unwrap()
}

#[test]
fn absurd_scene_values_are_refused_by_field() {
    let path = Path::new(ROOT).join("scenes/box-on-floor.toml");
    let base = scene_text();
    for (from, to, field) in [
        (
            "center_m = [-0.04, 0.0, 0.02]",
            "center_m = [nan, 0.0, 0.02]",
            "surface.box.center_m",
        ),
        (
            "center_m = [-0.04, 0.0, 0.02]",
            "center_m = [inf, 0.0, 0.02]",
            "surface.box.center_m",
        ),
        (
            "center_m = [-0.04, 0.0, 0.02]",
            "center_m = [1e300, 0.0, 0.02]",
            "surface.box.center_m",
        ),
        (
            "size_m = [0.04, 0.04, 0.04]",
            "size_m = [0.04, 1e300, 0.04]",
            "surface.box.size_m",
        ),
        (
            "size_m = [0.04, 0.04, 0.04]",
            "size_m = [0.04, nan, 0.04]",
            "surface.box.size_m",
        ),
        (
            "subdivisions = 2",
            "subdivisions = 100000000",
            "subdivisions",
        ),
        ("c0 = 8000.0", "c0 = 1e300", "light"),
    ] {
        assert!(base.contains(from), "{from}");
        let e = SceneSpec::parse(&base.replacen(from, to, 1), &path)
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("box-on-floor.toml") && e.contains(field),
            "{to}: {e}"
        );
    }
    // a plane with NaN or huge sizes and cells
    let plane = |p: &str| {
        base.replacen(
            "box = { center_m = [-0.04, 0.0, 0.02], size_m = [0.04, 0.04, 0.04], subdivisions = 2, floor_size_m = 0.5 }",
            &format!("plane = {{ {p} }}"),
            1,
        )
    };
    for (p, field) in [
        (
            "center_m = [0.0, nan, 0.0], size_m = [0.5, 0.4]",
            "surface.plane.center_m",
        ),
        ("size_m = [inf, 0.4]", "surface.plane.size_m"),
        (
            "size_m = [0.5, 0.4], cells = [100000, 100000]",
            "surface.plane.cells",
        ),
    ] {
        let text = plane(p);
        assert_ne!(text, base);
        let e = SceneSpec::parse(&text, &path)
            .expect_err("refused")
            .to_string();
        assert!(e.contains(field), "{p}: {e}");
    }
}

#[test]
fn a_light_of_1e300_does_not_render_to_exit_0() {
    let dir = tempdir();
    let text = scene_text().replacen("c0 = 8000.0", "c0 = 1e300", 1);
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let o = nbuv(dir.path(), &["render", "--scene", "s.toml", "--out", "out"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("s.toml") && err.contains("c0"), "{err}");
}

#[test]
fn absurd_calibration_files_are_refused_by_field() {
    use nbuv::calibrate::files::{read_medium_file, read_sensor_file};
    let dir = tempdir();
    let sensor = dir.path().join("sensor.toml");
    let good_sensor =
        "[sensor]\ngain_e_per_dn = 2.0\nread_noise_e = 3.0\nfull_well_e = 20000.0\nblack_level_dn = 0.0\n";
    std::fs::write(&sensor, good_sensor).unwrap();
    assert!(read_sensor_file(&sensor).unwrap().is_some());
    for (from, to, field) in [
        (
            "gain_e_per_dn = 2.0",
            "gain_e_per_dn = inf",
            "gain_e_per_dn",
        ),
        ("read_noise_e = 3.0", "read_noise_e = 1e300", "read_noise_e"),
        ("full_well_e = 20000.0", "full_well_e = nan", "full_well_e"),
    ] {
        std::fs::write(&sensor, good_sensor.replace(from, to)).unwrap();
        let e = read_sensor_file(&sensor).expect_err(to).to_string();
        assert!(e.contains("sensor.toml") && e.contains(field), "{e}");
    }
    let medium = dir.path().join("medium.toml");
    let good = "[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 0.9\nc0 = 5000.0\n";
    std::fs::write(&medium, good).unwrap();
    assert!(read_medium_file(&medium).unwrap().is_some());
    for (from, to, field) in [
        ("c0 = 5000.0", "c0 = 1e300", "c0"),
        ("beta_per_m = 5.0", "beta_per_m = 1e300", "beta_per_m"),
    ] {
        std::fs::write(&medium, good.replace(from, to)).unwrap();
        let e = read_medium_file(&medium).expect_err(to).to_string();
        assert!(e.contains("medium.toml") && e.contains(field), "{e}");
    }
}

#[test]
fn an_imported_focal_length_of_1e300_is_refused_and_not_written() {
    let dir = tempdir();
    let yaml = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1e300, 0, 320, 0, 600, 240, 0, 0, 1]\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n";
    std::fs::write(dir.path().join("cam.yaml"), yaml).unwrap();
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");
    let o = nbuv(
        dir.path(),
        &[
            "calibrate",
            "intrinsics",
            "--rig",
            rig,
            "--import",
            "cam.yaml",
            "--out",
            "k.toml",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("cam.yaml") && err.contains("fx"), "{err}");
    assert!(!dir.path().join("k.toml").exists());
    // a rig file whose intrinsics file is bad names that file
    let bad_k = "[intrinsics]\nfx = 1e300\nfy = 600.0\ncx = 320.0\ncy = 240.0\nwidth = 640\nheight = 480\n[intrinsics.distortion]\nk1 = 0.0\nk2 = 0.0\np1 = 0.0\np2 = 0.0\nk3 = 0.0\n";
    std::fs::write(dir.path().join("bad_k.toml"), bad_k).unwrap();
    let t = rig_text();
    let i = t.find("[camera]").unwrap();
    let text = format!(
        "{}[camera]\nintrinsics = \"bad_k.toml\"\n{}",
        &t[..i],
        strip_camera_size(&t[i + 8..])
    );
    let e = RigConfig::parse(&text, &dir.path().join("rig.toml"))
        .expect_err("refused")
        .to_string();
    assert!(e.contains("bad_k.toml") && e.contains("fx"), "{e}");
}

/// The `[camera]` body without its inline width, height and hfov_deg.
fn strip_camera_size(body: &str) -> String {
    body.lines()
        .filter(|l| {
            let k = l.split('=').next().unwrap_or("").trim();
            !matches!(k, "width" | "height" | "hfov_deg")
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
fn ctrl_c_during_a_100_s_settle_stops_the_scan_within_a_second() {
    use nbuv::scan::scan;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let dir = tempdir();
    let (c, settings) = small_scan(
        &rig_with("settle_s = 0.0", "settle_s = 100.0"),
        &dir.path().join("run"),
        Some(40.0),
    );
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let pressed = Arc::new(std::sync::Mutex::new(None::<Instant>));
    let p = pressed.clone();
    // Ctrl-C 4 s in: homing and the first move are done, the settle runs
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(4));
        *p.lock().unwrap() = Some(Instant::now());
        f.store(true, Ordering::SeqCst);
    });
    let t0 = Instant::now();
    let e = scan(&c, &settings, Some(flag), |_, _, _, _| {}).expect_err("interrupted");
    let stopped = Instant::now();
    assert_eq!(crate::util::exit_code(&e), 130, "{e}");
    let at = pressed.lock().unwrap().expect("Ctrl-C was pressed");
    let after = stopped.duration_since(at);
    assert!(
        after < Duration::from_secs(1),
        "stopped {after:?} after Ctrl-C (scan ran {:?})",
        stopped.duration_since(t0)
    );
}

/// `text` as a small quick rig (64 x 48 camera, simulated truth for the
/// calibration) and two views of the fixed strategy into `out`.
fn small_scan(
    text: &str,
    out: &Path,
    time_scale: Option<f64>,
) -> (RigConfig, nbuv::scan::ScanSettings) {
    let mut c = RigConfig::parse(text, &Path::new(ROOT).join("rig.toml")).unwrap();
    c.camera.intrinsics = nbuv::geometry::Intrinsics::from_hfov(64, 48, 60f64.to_radians());
    c.geometry.intrinsics = c.camera.intrinsics;
    c.calibration.medium = "/nonexistent/medium.toml".into();
    c.calibration.sensor = "/nonexistent/sensor.toml".into();
    let settings = nbuv::scan::ScanSettings {
        strategies: vec![nbuv::scan::Strategy::Fixed],
        out: out.to_path_buf(),
        resume: false,
        stop_after_views: None,
        views: Some(2),
        time_scale,
        render: nbuv::render::RenderSettings::fast(),
        faults: Vec::new(),
        fuse_only: false,
        camera_timeout_at_capture: None,
    };
    (c, settings)
}

/// A pseudo-terminal whose master end is held and never read or written:
/// a board that takes every byte and answers nothing. Returns the master
/// (keep it alive) and the slave's path.
fn silent_pty() -> (std::fs::File, String) {
    let pty = nbuv_emulator::pty::Pty::open().expect("openpty");
    let path = pty.path_str();
    (pty.master, path)
}

#[test]
fn a_scan_whose_board_never_answers_stops_in_time_with_exit_3() {
    use nbuv::scan::scan;
    let (_master, port) = silent_pty();
    let text = rig_with(
        "backend = \"sim\"                # \"sim\" (emulator",
        "backend = \"grbl\" # (emulator",
    )
    .replacen("ports = []", &format!("ports = [\"{port}\"]"), 1);
    let dir = tempdir();
    let (c, settings) = small_scan(&text, &dir.path().join("run"), None);
    assert!(
        matches!(c.plotter.backend, nbuv::config::PlotterBackend::Grbl { .. }),
        "{:?}",
        c.plotter.backend
    );
    let t0 = Instant::now();
    let e = scan(&c, &settings, None, |_, _, _, _| {}).expect_err("no board answers");
    let took = t0.elapsed();
    assert_eq!(crate::util::exit_code(&e), 3, "{e}");
    assert!(e.to_string().contains(&port), "{e}");
    // the banner wait (2.5 s), a soft reset and its banner wait (2 s)
    assert!(took < Duration::from_secs(8), "stopped after {took:?}: {e}");
}
