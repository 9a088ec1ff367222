//! The scan on the simulated rig: NBUV against the fixed baseline, the
//! outputs, kill-and-resume, and faults injected through the emulator.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nbuv::config::RigConfig;
use nbuv::render::RenderSettings;
use nbuv::scan::{scan, ScanError, ScanSettings, Strategy};
use nbuv_emulator::Fault;

fn config() -> RigConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml");
    let mut c = RigConfig::load(&path).expect("rig.toml");
    c.camera.intrinsics = nbuv::geometry::Intrinsics::from_hfov(160, 120, 60f64.to_radians());
    c.geometry.intrinsics = c.camera.intrinsics;
    // no calibration files from a local run: descatter with the truth
    c.calibration.medium = PathBuf::from("/nonexistent/medium.toml");
    c.calibration.sensor = PathBuf::from("/nonexistent/sensor.toml");
    c
}

fn settings(out: &Path) -> ScanSettings {
    ScanSettings {
        strategies: vec![Strategy::Nbuv, Strategy::Fixed],
        out: out.to_path_buf(),
        resume: false,
        stop_after_views: None,
        views: Some(4),
        time_scale: Some(40.0),
        render: RenderSettings::default(),
        faults: Vec::new(),
        fuse_only: false,
        camera_timeout_at_capture: None,
    }
}

/// The uninterrupted run, shared by the tests: its directory and summary.
fn reference() -> &'static (tempfile::TempDir, String) {
    static R: OnceLock<(tempfile::TempDir, String)> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        scan(&config(), &settings(dir.path()), None, |_, _, _, _| {}).expect("scan");
        let s = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
        (dir, s)
    })
}

#[test]
fn nbuv_beats_the_fixed_baseline_and_all_outputs_load() {
    // the full path of the default rig (11 views), at 160 x 120
    let dir = tempfile::tempdir().unwrap();
    let mut full = settings(dir.path());
    full.views = None;
    // the paper's 40 candidates: with rig.toml's housings (24 remain) NBUV
    // at 160 x 120 ends 0.6% above the fixed baseline (U 68.80 vs 68.39),
    // at the default 640 x 480 16% below it (README)
    let mut c = config();
    c.clearance = None;
    scan(&c, &full, None, |_, _, _, _| {}).expect("scan");
    let text = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        s["strategies"]["nbuv"]["views"].as_array().unwrap().len(),
        11
    );
    let u = |n: &str| s["strategies"][n]["total_uncertainty"].as_f64().unwrap();
    assert!(
        u("nbuv") < u("fixed"),
        "U nbuv {} vs fixed {}",
        u("nbuv"),
        u("fixed")
    );
    assert!(s["strategies"]["nbuv"]["albedo_rmse"].as_f64().unwrap() < 0.2);
    let d = dir.path();
    for name in ["nbuv", "fixed"] {
        let obj = nbuv::geometry::load_mesh(&d.join(format!("{name}.obj"))).unwrap();
        let ply = nbuv::geometry::load_mesh(&d.join(format!("{name}_faces.ply"))).unwrap();
        assert_eq!(obj.face_count(), ply.face_count());
        let png = nbuv::io::png::read_png(d.join(format!("{name}_albedo.png"))).unwrap();
        assert_eq!(png.bit_depth, 16);
        assert!(nbuv::io::read_exr_f32(d.join(format!("{name}_sigma.exr"))).is_ok());
    }
    // every link of the report resolves
    let html = std::fs::read_to_string(d.join("report.html")).unwrap();
    let mut links = 0;
    for key in ["href=\"", "src=\""] {
        for part in html.split(key).skip(1) {
            let target = &part[..part.find('"').unwrap()];
            assert!(d.join(target).exists(), "report links to missing {target}");
            links += 1;
        }
    }
    for plot in [
        "path.png",
        "gain.png",
        "sigma_maps.png",
        "sigma_histogram.png",
    ] {
        let png = nbuv::io::png::read_png(d.join(plot)).unwrap();
        assert!(png.width >= 200 && png.height >= 60, "{plot}");
    }
    assert!(links >= 10, "{links} links");
    // the journal holds every view, and every frame it names exists
    let journal = std::fs::read_to_string(d.join("journal.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 22);
    for l in journal.lines() {
        let e: nbuv::scan::JournalEntry = serde_json::from_str(l).unwrap();
        assert!(d.join(&e.lit_file).exists() && d.join(&e.dark_file).exists());
    }
}

/// Stop a scan with `stop` (an injected fault or a stop after n views),
/// check how it ended, resume it and compare with the reference.
fn stop_and_resume(faults: Vec<Fault>, stop_after: Option<usize>, want_code: u8) {
    stop_and_resume_with(faults, stop_after, None, want_code)
}

fn stop_and_resume_with(
    faults: Vec<Fault>,
    stop_after: Option<usize>,
    camera_timeout: Option<usize>,
    want_code: u8,
) {
    let dir = tempfile::tempdir().unwrap();
    let mut s = settings(dir.path());
    s.faults = vec![faults];
    s.stop_after_views = stop_after;
    s.camera_timeout_at_capture = camera_timeout;
    let err: ScanError = scan(&config(), &s, None, |_, _, _, _| {}).expect_err("must stop");
    assert_eq!(crate::util::exit_code(&err), want_code, "{err}");
    let journal = std::fs::read_to_string(dir.path().join("journal.jsonl")).unwrap_or_default();
    let kept = journal.lines().count();
    assert!(kept < 8, "stopped before the end ({kept} views journalled)");
    // starting anew over a recorded run is refused
    let again = scan(&config(), &settings(dir.path()), None, |_, _, _, _| {});
    assert!(matches!(again, Err(ScanError::Config { .. })));
    let mut r = settings(dir.path());
    r.resume = true;
    scan(&config(), &r, None, |_, _, _, _| {}).expect("resumed scan completes");
    let resumed = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    if resumed != reference().1 {
        let first = resumed
            .lines()
            .zip(reference().1.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b);
        panic!("resumed summary differs from the uninterrupted one: {first:?}");
    }
}

#[test]
fn killed_after_some_views_and_resumed_gives_the_same_summary() {
    stop_and_resume(Vec::new(), Some(3), 130);
}

#[test]
fn plotter_alarm_mid_scan_stops_and_resumes() {
    stop_and_resume(vec![Fault::AlarmAtLine { line: 40, code: 1 }], None, 3);
}

#[test]
fn controller_reset_mid_scan_stops_and_resumes() {
    stop_and_resume(vec![Fault::ResetAtLine(40)], None, 3);
}

#[test]
fn vanished_port_mid_scan_stops_and_resumes() {
    stop_and_resume(vec![Fault::DisconnectAtLine(40)], None, 3);
}

#[test]
fn camera_timeout_mid_scan_stops_and_resumes() {
    // capture 7: the lit frame of the fourth view
    stop_and_resume_with(Vec::new(), None, Some(7), 3);
}

#[test]
fn saturated_frames_are_retaken_at_a_lower_exposure() {
    let mut c = config();
    c.sim.as_mut().unwrap().c0 *= 6.0; // the brightest pixels pass the full well
    let dir = tempfile::tempdir().unwrap();
    let mut s = settings(dir.path());
    s.strategies = vec![Strategy::Fixed];
    s.views = Some(2);
    scan(&c, &s, None, |_, _, _, _| {}).expect("scan");
    let journal = std::fs::read_to_string(dir.path().join("journal.jsonl")).unwrap();
    for l in journal.lines() {
        let e: nbuv::scan::JournalEntry = serde_json::from_str(l).unwrap();
        assert!(
            e.exposure_s < c.camera.exposure_s,
            "view {} kept {} s",
            e.view,
            e.exposure_s
        );
        let (_, _, lit) = nbuv::io::read_npy::<f32>(dir.path().join(&e.lit_file)).unwrap();
        let full = 0.98 * c.sim.as_ref().unwrap().sensor.full_well_e;
        let sat = lit.iter().filter(|&&v| v as f64 >= full).count();
        assert!(
            sat as f64 <= 0.002 * lit.len() as f64,
            "{sat} saturated pixels"
        );
    }
    // the retaken frames are descattered with C0 scaled to their exposure
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    let rmse = sum["strategies"]["fixed"]["albedo_rmse"].as_f64().unwrap();
    assert!(rmse < 0.1, "albedo RMSE {rmse}");
}

#[test]
fn the_scan_models_the_camera_turned_by_camera_up() {
    // the camera turned by 90 degrees on its carriage: image top toward
    // world +x. The model's E and B must be rendered the same way, or the
    // frames are descattered against a rotated model.
    let rmse = |up: nbuv::math::Vec3| {
        let mut c = config();
        c.geometry.camera_up = up;
        let dir = tempfile::tempdir().unwrap();
        let mut s = settings(dir.path());
        s.strategies = vec![Strategy::Fixed];
        s.views = Some(2);
        let summary = scan(&c, &s, None, |_, _, _, _| {}).expect("scan");
        summary.strategies["fixed"].albedo_rmse.unwrap()
    };
    let (turned, upright) = (rmse(nbuv::math::Vec3::X), rmse(nbuv::math::Vec3::Y));
    eprintln!("albedo RMSE: camera turned {turned}, upright {upright}");
    assert!(
        turned < 0.1 && turned < 1.5 * upright + 0.01,
        "albedo RMSE {turned} with the camera turned, {upright} upright"
    );
}

#[test]
fn a_mesh_file_and_a_configured_path_drive_the_scan() {
    // the relief's mesh from a file (as on a real rig: no ground truth),
    // and a path of our own off the tank's centre line
    let dir = tempfile::tempdir().unwrap();
    let mesh_path = dir.path().join("relief.ply");
    let tank = nbuv::scenes::builtin("tank").unwrap().surface.mesh;
    nbuv::geometry::save_mesh(&tank, &mesh_path).unwrap();
    let mut c = config();
    let plan = c.scan.as_mut().unwrap();
    plan.surface = nbuv::config::ScanSurface::File {
        path: mesh_path,
        albedo: 0.5,
    };
    plan.camera_path_mm = vec![[-320.0, -180.0], [-290.0, -180.0]];
    let out = dir.path().join("run");
    let mut s = settings(&out);
    s.views = None;
    let summary = scan(&c, &s, None, |_, _, _, _| {}).expect("scan");
    for (name, st) in &summary.strategies {
        assert!(st.albedo_rmse.is_none(), "{name}: no truth, no RMSE");
    }
    let u = |n: &str| summary.strategies[n].total_uncertainty;
    assert!(
        u("nbuv") < u("fixed"),
        "U nbuv {} fixed {}",
        u("nbuv"),
        u("fixed")
    );
    let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap();
    let entries: Vec<nbuv::scan::JournalEntry> = journal
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(entries.len(), 4);
    for e in &entries {
        assert_eq!(
            e.camera_mm_commanded,
            c.scan.as_ref().unwrap().camera_path_mm[e.view]
        );
        if e.strategy == "fixed" || e.view == 0 {
            let want = [e.camera_mm_commanded[0] + 60.0, e.camera_mm_commanded[1]];
            assert!((e.light_mm_commanded[0] - want[0]).abs() < 1e-9, "{e:?}");
            assert!((e.light_mm_commanded[1] - want[1]).abs() < 1e-9, "{e:?}");
        } else {
            // of the 40, the 20 mm and 40 mm rings would hit the camera's
            // housing (rig.toml's [clearance]: centres 50 mm apart at
            // least), and a few more on the way from the previous view
            let n = e.candidates_mm.len();
            assert!((16..=24).contains(&n), "{n} candidates");
            for l in &e.candidates_mm {
                let d = (l[0] - e.camera_mm_commanded[0]).hypot(l[1] - e.camera_mm_commanded[1]);
                assert!(d > 50.0, "candidate {l:?} {d} mm from the camera");
            }
        }
    }
    let obj = nbuv::geometry::load_mesh(&out.join("nbuv.obj")).unwrap();
    assert_eq!(obj.face_count(), tank.face_count());
}

#[test]
fn a_real_rig_without_calibration_files_is_refused_before_anything_moves() {
    let mut c = config();
    c.sim = None;
    c.plotter.backend = nbuv::config::PlotterBackend::Grbl {
        ports: vec!["/nonexistent/ttyUSB0".into()],
        baud: 115_200,
    };
    let dir = tempfile::tempdir().unwrap();
    let e = scan(&c, &settings(dir.path()), None, |_, _, _, _| {}).expect_err("refused");
    assert_eq!(crate::util::exit_code(&e), 2, "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("/nonexistent/medium.toml") && msg.contains("nbuv calibrate medium"),
        "{msg}"
    );
    assert!(!dir.path().join("journal.jsonl").exists());
    // no [scan] section: a clear error too
    let mut c = config();
    c.scan = None;
    let e = scan(&c, &settings(dir.path()), None, |_, _, _, _| {}).expect_err("refused");
    assert!(e.to_string().contains("[scan]"), "{e}");
}

/// A scan stopped after `n` new views: its directory.
fn stopped_after(n: usize) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut s = settings(dir.path());
    s.stop_after_views = Some(n);
    let e = scan(&config(), &s, None, |_, _, _, _| {}).expect_err("stops");
    assert_eq!(crate::util::exit_code(&e), 130, "{e}");
    dir
}

fn resume(dir: &Path) -> Result<String, ScanError> {
    let mut r = settings(dir);
    r.resume = true;
    scan(&config(), &r, None, |_, _, _, _| {})?;
    Ok(std::fs::read_to_string(dir.join("summary.json")).unwrap())
}

#[test]
fn a_torn_last_line_is_set_aside_and_the_view_taken_again() {
    let dir = stopped_after(3);
    let d = dir.path();
    let journal = d.join("journal.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.lines().count(), 3);
    // a power cut while the 4th line was written: half a line, no newline,
    // and its lit frame on disk already
    let third = text.lines().nth(2).unwrap();
    let torn = third.replace("\"view\":2", "\"view\":3");
    let torn = &torn[..torn.len() / 2];
    std::fs::write(&journal, format!("{text}{torn}")).unwrap();
    let orphan = d.join("frames/nbuv_003_lit.npy");
    std::fs::write(&orphan, b"not yet journalled").unwrap();
    let summary = resume(d).expect("resumes");
    assert_eq!(
        summary,
        reference().1,
        "the same summary as an uninterrupted run"
    );
    // nothing lost: the torn text and the unjournalled frame are kept aside
    let aside = std::fs::read_to_string(d.join("journal.jsonl.damaged-1")).unwrap();
    assert!(aside.contains(torn), "{aside}");
    let kept = std::fs::read(d.join("frames/nbuv_003_lit.npy.orphan-1")).unwrap();
    assert_eq!(kept, b"not yet journalled");
    // the journal is whole again: every line parses, one per view
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.lines().count(), 8);
    assert!(text.ends_with('\n'));
    let replay = nbuv::journal::parse(&text);
    assert!(replay.damaged.is_empty(), "{:?}", replay.damaged);
}

#[test]
fn a_line_damaged_in_the_middle_is_retaken_and_the_rest_kept() {
    let dir = stopped_after(4);
    let d = dir.path();
    let journal = d.join("journal.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    // one byte of the second line changed (a digit of a position)
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[1] = lines[1].replacen("\"exposure_s\":0.", "\"exposure_s\":9.", 1);
    assert_ne!(
        lines[1],
        text.lines().nth(1).unwrap(),
        "the line was changed"
    );
    std::fs::write(&journal, lines.join("\n") + "\n").unwrap();
    let summary = resume(d).expect("resumes");
    assert_eq!(summary, reference().1);
    let aside = std::fs::read_to_string(d.join("journal.jsonl.damaged-1")).unwrap();
    assert_eq!(aside.trim_end(), lines[1]);
}

#[test]
fn an_impossible_but_checksummed_entry_is_refused_by_line_and_field() {
    let dir = stopped_after(2);
    let d = dir.path();
    let journal = d.join("journal.jsonl");
    let text = std::fs::read_to_string(&journal).unwrap();
    let replay = nbuv::journal::parse(&text);
    let mut e = replay.entries[1].clone();
    e.light_mm_reported = [1.0e6, 0.0];
    let first = nbuv::journal::encode(&replay.entries[0]);
    std::fs::write(&journal, first + &nbuv::journal::encode(&e)).unwrap();
    let err = resume(d).expect_err("refused");
    assert_eq!(crate::util::exit_code(&err), 4, "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("line 2") && msg.contains("light_mm_reported") && msg.contains("envelope"),
        "{msg}"
    );
    // nothing was rewritten
    assert_eq!(
        std::fs::read_to_string(&journal).unwrap().lines().count(),
        2
    );
}

#[test]
fn a_recorded_frame_holding_nan_is_named_not_fused() {
    let dir = stopped_after(1);
    let d = dir.path();
    let lit = d.join("frames/nbuv_000_lit.npy");
    let (w, h, mut v) = nbuv::io::npy::read_npy::<f32>(&lit).unwrap();
    let good = v.clone();
    v[w + 3] = f32::NAN;
    nbuv::io::npy::write_npy(&lit, w, h, &v).unwrap();
    let err = resume(d).expect_err("refused");
    assert_eq!(crate::util::exit_code(&err), 4, "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("nbuv_000_lit.npy") && msg.contains("NaN"),
        "{msg}"
    );
    assert!(!d.join("summary.json").exists());
    // a reading of -1e30: finite, but no camera gives it
    let mut v = good;
    v[2 * w + 5] = -1e30;
    nbuv::io::npy::write_npy(&lit, w, h, &v).unwrap();
    let err = resume(d).expect_err("refused");
    assert_eq!(crate::util::exit_code(&err), 4, "{err}");
    assert!(err.to_string().contains("index"), "{err}");
    assert!(!d.join("summary.json").exists());
}

#[test]
fn refusing_a_run_directory_without_a_scan_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-run");
    let mut s = settings(&missing);
    s.fuse_only = true;
    s.resume = true;
    let err = scan(&config(), &s, None, |_, _, _, _| {}).expect_err("refused");
    assert_eq!(crate::util::exit_code(&err), 4, "{err}");
    assert!(err.to_string().contains("no scan recorded"), "{err}");
    assert!(!missing.exists(), "fuse must not create the directory");
}

#[test]
fn a_mesh_no_view_sees_gives_no_result_not_a_figure() {
    // a triangle 50 m away from the tank
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("far.obj");
    std::fs::write(&obj, "v 50 50 0\nv 51 50 0\nv 50 51 0\nf 1 2 3\n").unwrap();
    let mut c = config();
    let plan = c.scan.as_mut().unwrap();
    plan.surface = nbuv::config::ScanSurface::File {
        path: obj,
        albedo: 0.5,
    };
    let out = dir.path().join("run");
    let mut s = settings(&out);
    s.views = Some(2);
    s.strategies = vec![Strategy::Fixed];
    let err = scan(&c, &s, None, |_, _, _, _| {}).expect_err("no result");
    assert_eq!(crate::util::exit_code(&err), 6, "{err}");
    assert!(err.to_string().contains("no face"), "{err}");
    assert!(!out.join("summary.json").exists());
}

#[test]
fn a_dark_frame_of_another_size_is_named_not_used() {
    let dir = stopped_after(1);
    let d = dir.path();
    let dark = d.join("frames/nbuv_000_dark.npy");
    let (w, h, v) = nbuv::io::npy::read_npy::<f32>(&dark).unwrap();
    // the same number of values, transposed shape
    nbuv::io::npy::write_npy(&dark, h, w, &v).unwrap();
    let err = resume(d).expect_err("refused");
    assert_eq!(crate::util::exit_code(&err), 4, "{err}");
    assert!(err.to_string().contains("nbuv_000_dark.npy"), "{err}");
}

#[test]
fn a_board_vanishing_mid_scan_on_two_boards_stops_and_resumes() {
    // Two 3-axis boards; the light board's port closes at its 12th line
    // ($I, $$, $H, then a move and a G4 P0 per view: the fifth view).
    let mut c = config();
    c.plotter.wiring = nbuv::config::Wiring::Two;
    let dir = tempfile::tempdir().unwrap();
    let mut s = settings(dir.path());
    s.faults = vec![Vec::new(), vec![Fault::DisconnectAtLine(12)]];
    let t0 = std::time::Instant::now();
    let err = scan(&c, &s, None, |_, _, _, _| {}).expect_err("must stop");
    eprintln!("stopped after {:.2} s: {err}", t0.elapsed().as_secs_f64());
    assert_eq!(crate::util::exit_code(&err), 3, "{err}");
    // (On a loaded machine a stale status may be seen first; either way
    // the scan stops on the rig.)
    assert!(matches!(err, ScanError::Hardware(_)), "{err}");
    let kept = std::fs::read_to_string(dir.path().join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .count();
    assert!((1..8).contains(&kept), "{kept} views journalled");
    // The board is back (a new emulator): the resumed scan completes with
    // the single-board rig's summary (same poses, same frames).
    let mut r = settings(dir.path());
    r.resume = true;
    scan(&c, &r, None, |_, _, _, _| {}).expect("resumed scan completes");
    let resumed = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    assert!(
        resumed == reference().1,
        "resumed two-board summary differs"
    );
}

#[test]
fn a_feed_faster_than_the_boards_allow_is_refused_before_anything_moves() {
    let mut c = config();
    c.plotter.feed_mm_per_min = 50_000.0; // the simulated boards' $110 is lower
    let dir = tempfile::tempdir().unwrap();
    let e = scan(&c, &settings(dir.path()), None, |_, _, _, _| {}).expect_err("refused");
    assert_eq!(crate::util::exit_code(&e), 2, "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("feed_mm_per_min") && msg.contains("$110"),
        "{msg}"
    );
    assert!(
        !dir.path().join("journal.jsonl").exists() || {
            std::fs::read_to_string(dir.path().join("journal.jsonl"))
                .unwrap()
                .is_empty()
        }
    );
}
