//! Two stand-alone emulated 3-axis boards behind the GRBL backend, as two
//! stock GRBL 1.1h boards: homing is silent (no `?` is sent while a board
//! runs `$H`, and none is answered), a board that never finishes homing is
//! reported within the deadline its settings give, a board that dies while
//! the other moves is seen at once, and a rig without switches takes a
//! declared origin (G10 L20 P1).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use nbuv::config::{Homing, RigConfig, Wiring};
use nbuv::hw::grbl::homing::homing_deadline;
use nbuv::hw::{ErrorKind, Plotter};
use nbuv::rig::{Rig, RigOptions, TankContents};
use nbuv_emulator::{EmulatorHandle, Fault};
use nbuv_firmware::State;

fn config(homing: Homing) -> RigConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml");
    let mut c = RigConfig::load(&path).expect("rig.toml");
    c.camera.intrinsics = nbuv::geometry::Intrinsics::from_hfov(160, 120, 60f64.to_radians());
    c.geometry.intrinsics = c.camera.intrinsics;
    c.plotter.wiring = Wiring::Two;
    c.plotter.homing = homing;
    // these tests drive the serial link with both carriages anywhere; the
    // housings' clearance is tested on its own (`clearance_*`)
    c.clearance = None;
    c
}

fn open(homing: Homing, time_scale: f64, faults: Vec<Vec<Fault>>) -> Rig {
    Rig::open(
        &config(homing),
        RigOptions {
            contents: TankContents::Sheet,
            time_scale: Some(time_scale),
            faults,
            ..RigOptions::default()
        },
    )
    .expect("two simulated boards")
}

/// Per board: (first and last time seen in Home, `?` count then).
type HomeLog = Vec<Option<(Instant, u32, Instant, u32)>>;

/// Sample both boards every 2 ms until `stop`.
fn watch(
    boards: Vec<Arc<EmulatorHandle>>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<HomeLog> {
    std::thread::spawn(move || {
        let mut log: HomeLog = vec![None; boards.len()];
        while !stop.load(Ordering::SeqCst) {
            for (b, l) in boards.iter().zip(log.iter_mut()) {
                let s = b.snapshot();
                if s.state == State::Home {
                    let now = Instant::now();
                    let q = s.status_requests_received;
                    *l = Some(match *l {
                        None => (now, q, now, q),
                        Some((t0, q0, _, _)) => (t0, q0, now, q),
                    });
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        log
    })
}

#[test]
fn two_boards_home_silently_one_after_the_other() {
    let mut rig = open(Homing::Switches, 10.0, Vec::new());
    let stop = Arc::new(AtomicBool::new(false));
    let w = watch(rig.emulators.clone(), Arc::clone(&stop));
    let t0 = Instant::now();
    rig.plotter.home().expect("both boards home");
    let took = t0.elapsed();
    stop.store(true, Ordering::SeqCst);
    let log = w.join().unwrap();
    let (a, b) = (
        log[0].expect("board 0 homed"),
        log[1].expect("board 1 homed"),
    );
    eprintln!(
        "homing: board 0 {:.2} s, board 1 {:.2} s, total {:.2} s (time scale 10)",
        (a.2 - a.0).as_secs_f64(),
        (b.2 - b.0).as_secs_f64(),
        took.as_secs_f64()
    );
    // No status request reached a board during its homing cycle.
    assert_eq!(a.1, a.3, "board 0 was polled while homing");
    assert_eq!(b.1, b.3, "board 1 was polled while homing");
    // One after the other: board 1 starts after board 0 ended.
    assert!(b.0 > a.2, "the boards homed at the same time");
    assert!(rig.emulators.iter().all(|e| e.snapshot().homed));
    let p = rig.move_to([-250.0, -150.0], [-200.0, -120.0]).unwrap();
    assert!((p.camera_xy_mm[0] + 250.0).abs() < 0.02 && (p.light_xy_mm[1] + 120.0).abs() < 0.02);
}

#[test]
fn a_board_that_never_finishes_homing_is_reported_within_its_deadline() {
    // Board 0 freezes when its $H (line 3, after $I and $$) arrives.
    let stall = Fault::StallAtLine {
        line: 3,
        duration: Duration::from_secs(60),
    };
    let mut rig = open(Homing::Switches, 20.0, vec![vec![stall], Vec::new()]);
    let deadline = homing_deadline(&rig.plotter.inner().inner().settings()[0], 20.0);
    let t0 = Instant::now();
    let e = rig.plotter.home().expect_err("a frozen board cannot home");
    let took = t0.elapsed();
    eprintln!(
        "dead board reported after {:.2} s (deadline {:.2} s): {e}",
        took.as_secs_f64(),
        deadline.as_secs_f64()
    );
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
    assert!(e.message().contains("\"$H\""), "{e}");
    assert!(took >= deadline, "{took:?} < {deadline:?}");
    // Detected at the deadline; the frozen board, known not to answer,
    // gets its reset and only DEAD_BANNER_WAIT (0.3 s) to answer it, the
    // live board its hold and reset: reported within 0.5 s of the deadline.
    assert!(
        took < deadline + Duration::from_millis(500),
        "{took:?} (deadline {deadline:?})"
    );
    assert!(e.message().contains("did not answer the soft reset"), "{e}");
    // Board 1 was never asked to home, and was stopped once.
    let b = rig.emulators[1].snapshot();
    assert!(!b.homed);
    assert_eq!((b.holds_received, b.resets_received), (1, 1));
}

#[test]
fn a_board_dying_while_the_other_moves_is_seen_at_once_and_stopped_once() {
    // Board 1's lines: $I, $$, $H, its move, then G4 P0 (5): it vanishes there.
    let mut rig = open(
        Homing::Switches,
        4.0,
        vec![Vec::new(), vec![Fault::DisconnectAtLine(5)]],
    );
    rig.plotter.home().unwrap();
    let t0 = Instant::now();
    // The camera's move takes about 14 s emulated, 3.5 s here.
    let e = rig
        .move_to([-590.0, -390.0], [-20.0, -20.0])
        .expect_err("board 1 vanished");
    let took = t0.elapsed();
    eprintln!(
        "board 1's loss noticed after {:.2} s: {e}",
        took.as_secs_f64()
    );
    assert_eq!(e.kind(), ErrorKind::Disconnected, "{e}");
    assert!(took < Duration::from_millis(1200), "{took:?}");
    let a = rig.emulators[0].snapshot();
    assert!(
        a.mpos_mm[0] > -500.0,
        "the camera stopped mid-move: {:?}",
        a.mpos_mm
    );
    assert_eq!((a.holds_received, a.resets_received), (1, 1));
    // Asking for the status afterwards stops nothing again.
    let _ = rig.plotter.status();
    let _ = rig.move_to([-100.0, -100.0], [-100.0, -100.0]);
    let a = rig.emulators[0].snapshot();
    assert_eq!((a.holds_received, a.resets_received), (1, 1));
}

#[test]
fn boards_without_switches_take_the_declared_origin() {
    let origin = Homing::None {
        origin_camera_mm: [-5.0, -5.0],
        origin_light_mm: [-10.0, -20.0],
    };
    let mut rig = open(origin, 40.0, Vec::new());
    let e = rig.plotter.home().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config, "{e}");
    let e = rig.move_to([-100.0, -100.0], [-100.0, -100.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotHomed, "{e}");
    assert!(e.message().contains("--origin"), "{e}");
    let before: Vec<_> = rig.emulators.iter().map(|e| e.snapshot().mpos_mm).collect();
    rig.establish_position().expect("origin");
    let p = rig.plotter.position().unwrap();
    assert_eq!(p.camera_xy_mm, [-5.0, -5.0]);
    assert_eq!(p.light_xy_mm, [-10.0, -20.0]);
    // The boards' G54 offset: machine minus declared coordinates.
    let (a, b) = (rig.emulators[0].snapshot(), rig.emulators[1].snapshot());
    for (k, want) in [(0, -5.0), (1, -5.0)] {
        assert!(
            (a.wco_mm[k] - (before[0][k] - want)).abs() < 1e-3,
            "{:?}",
            a.wco_mm
        );
    }
    for (k, want) in [(0, -10.0), (1, -20.0)] {
        assert!(
            (b.wco_mm[k] - (before[1][k] - want)).abs() < 1e-3,
            "{:?}",
            b.wco_mm
        );
    }
    let p = rig.move_to([-250.0, -150.0], [-200.0, -120.0]).unwrap();
    assert!((p.camera_xy_mm[0] + 250.0).abs() < 0.02 && (p.light_xy_mm[1] + 120.0).abs() < 0.02);
    let a = rig.emulators[0].snapshot();
    assert!((a.mpos_mm[0] - a.wco_mm[0] + 250.0).abs() < 0.02);
    // The host enforces the envelope (the boards' soft limits are off).
    let n = rig.emulators[0].snapshot().lines_received;
    let e = rig.move_to([10.0, -150.0], [-200.0, -120.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::OutOfLimits, "{e}");
    assert_eq!(rig.emulators[0].snapshot().lines_received, n);
    // The frame is rendered where the carriages are in rig coordinates.
    rig.capture_lit().unwrap();
}
