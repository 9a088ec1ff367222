//! The simulated rig end to end over a real pseudo-terminal: the GRBL
//! backend drives the firmware emulator; the camera renders where the
//! emulated carriages are. One test per injected fault shows the
//! documented behaviour: the move stops with a message naming the cause,
//! motion is refused afterwards, and nothing moves until a new home.

use std::path::Path;
use std::time::Duration;

use nbuv::config::RigConfig;
use nbuv::hw::{ErrorKind, HwError, Plotter};
use nbuv::render::RenderSettings;
use nbuv::rig::{Rig, RigOptions, TankContents};
use nbuv_emulator::{Fault, Snapshot};

fn config() -> RigConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml");
    let mut c = RigConfig::load(&path).expect("rig.toml");
    // small frames keep the rendered captures quick
    c.camera.intrinsics = nbuv::geometry::Intrinsics::from_hfov(160, 120, 60f64.to_radians());
    c.geometry.intrinsics = c.camera.intrinsics;
    // these tests drive the serial link with both carriages anywhere; the
    // housings' clearance is tested on its own (`clearance_*`)
    c.clearance = None;
    c
}

fn open(contents: TankContents) -> Rig {
    Rig::open(
        &config(),
        RigOptions {
            contents,
            time_scale: Some(40.0),
            render: RenderSettings::default(),
            ..RigOptions::default()
        },
    )
    .expect("open the simulated rig")
}

#[test]
fn connect_home_move_both_carriages_light_and_capture() {
    let mut rig = open(TankContents::Model);
    let emu = rig.emulators[0].clone();
    assert!(!emu.snapshot().homed, "a board starts unhomed");
    rig.plotter.home().unwrap();
    assert!(emu.snapshot().homed);
    let pos = rig.move_to([-250.0, -180.0], [-190.0, -220.0]).unwrap();
    let snap = emu.snapshot();
    // the reported position, the emulator's machine position and the
    // physical carriages (steppers) all agree
    for (got, want) in [
        (pos.camera_xy_mm[0], -250.0),
        (pos.camera_xy_mm[1], -180.0),
        (pos.light_xy_mm[0], -190.0),
        (pos.light_xy_mm[1], -220.0),
    ] {
        assert!(
            (got - want).abs() < 0.02,
            "reported {got}, commanded {want}"
        );
    }
    assert!((snap.mpos_mm[0] + 250.0).abs() < 0.02 && (snap.mpos_mm[4] + 220.0).abs() < 0.02);
    // LED on and off through the controller's PWM
    rig.light.set_duty(0.5).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert!((emu.snapshot().led_duty - 0.5).abs() < 0.01);
    let lit = rig.camera.capture(1).unwrap();
    rig.light.off().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(emu.snapshot().led_duty, 0.0);
    let dark = rig.camera.capture(1).unwrap();
    assert_eq!((lit.width, lit.height), (160, 120));
    let mean = |d: &[f32]| d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64;
    // lit: signal of thousands of e-; dark: read noise about zero
    assert!(mean(&lit.data) > 200.0, "lit mean {}", mean(&lit.data));
    assert!(
        mean(&dark.data).abs() < 5.0,
        "dark mean {}",
        mean(&dark.data)
    );
    // the frame depends on where the carriages are: move the light away
    rig.light.set_duty(0.5).unwrap();
    rig.move_to([-250.0, -180.0], [-120.0, -220.0]).unwrap();
    let moved = rig.camera.capture(1).unwrap();
    rig.light.off().unwrap();
    assert!((mean(&moved.data) - mean(&lit.data)).abs() > 0.05 * mean(&lit.data));
}

#[test]
fn the_envelope_refuses_before_anything_is_sent() {
    let mut rig = open(TankContents::Sheet);
    rig.plotter.home().unwrap();
    let before = rig.emulators[0].snapshot();
    let e = rig.move_to([-300.0, 10.0], [-300.0, -200.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::OutOfLimits, "{e}");
    let after = rig.emulators[0].snapshot();
    assert_eq!(
        before.lines_received, after.lines_received,
        "no line was sent"
    );
}

/// Home, inject `fault` at the next motion line, try a move; return the
/// error, and check that motion stays refused and nothing moves afterwards.
fn fault_case(fault: impl Fn(&Snapshot) -> Fault) -> HwError {
    let mut rig = open(TankContents::Sheet);
    let emu = rig.emulators[0].clone();
    rig.plotter.home().unwrap();
    rig.move_to([-100.0, -100.0], [-100.0, -100.0]).unwrap();
    emu.inject(fault(&emu.snapshot()));
    let err = rig
        .move_to([-400.0, -300.0], [-400.0, -300.0])
        .expect_err("the faulted move must fail");
    let held = emu.snapshot();
    // refused afterwards, without a new home
    let again = rig.move_to([-200.0, -200.0], [-200.0, -200.0]);
    assert!(again.is_err(), "motion after a fault must be refused");
    std::thread::sleep(Duration::from_millis(100));
    let later = emu.snapshot();
    for k in 0..5 {
        assert!(
            (later.mpos_mm[k] - held.mpos_mm[k]).abs() < 1e-6 || !later.connected,
            "axis {k} moved after the fault: {} -> {}",
            held.mpos_mm[k],
            later.mpos_mm[k]
        );
    }
    err
}

#[test]
fn fault_alarm_mid_move_stops_and_needs_rehoming() {
    let e = fault_case(|s| Fault::AlarmAtLine {
        line: s.lines_received + 1,
        code: 1,
    });
    assert_eq!(e.kind(), ErrorKind::Alarm, "{e}");
    assert!(e.to_string().to_lowercase().contains("limit"), "{e}");
}

#[test]
fn fault_spurious_error_stops_feeding() {
    let e = fault_case(|s| Fault::SpuriousErrorAtLine {
        line: s.lines_received + 1,
        code: 2,
    });
    assert_eq!(e.kind(), ErrorKind::Protocol, "{e}");
    assert!(
        e.to_string().contains("error:2") || e.to_string().contains("number"),
        "{e}"
    );
}

#[test]
fn fault_reset_mid_run_means_position_lost() {
    let e = fault_case(|s| Fault::ResetAtLine(s.lines_received + 1));
    assert!(
        matches!(e.kind(), ErrorKind::Reset | ErrorKind::NotHomed),
        "{e}"
    );
}

#[test]
fn fault_disconnect_is_detected() {
    let e = fault_case(|s| Fault::DisconnectAtLine(s.lines_received + 1));
    assert!(
        matches!(e.kind(), ErrorKind::Disconnected | ErrorKind::Io),
        "{e}"
    );
}

#[test]
fn fault_stall_trips_the_watchdog_or_status_timeout() {
    let e = fault_case(|s| Fault::StallAtLine {
        line: s.lines_received + 1,
        duration: Duration::from_secs(4),
    });
    assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
}

#[test]
fn fault_hard_limit_switch_mid_move() {
    let e = fault_case(|s| Fault::TriggerLimitAtLine {
        line: s.lines_received + 1,
        axis: 0,
    });
    assert_eq!(e.kind(), ErrorKind::Alarm, "{e}");
}

#[test]
fn fault_garbled_bytes_are_a_protocol_fault() {
    // a bit flipped in the next line's command word (G -> O, 0 -> 8)
    let e = fault_case(|s| Fault::GarbleBytes {
        after_byte: s.bytes_received + 1,
        count: 2,
    });
    assert!(
        matches!(e.kind(), ErrorKind::Protocol | ErrorKind::Timeout),
        "{e}"
    );
}

#[test]
fn fault_dropped_bytes_are_noticed() {
    let e = fault_case(|s| Fault::DropBytes {
        after_byte: s.bytes_received + 1,
        count: 3,
    });
    assert!(
        matches!(e.kind(), ErrorKind::Protocol | ErrorKind::Timeout),
        "{e}"
    );
}

#[test]
fn an_interrupt_stops_safely_with_the_led_off() {
    let mut c = config();
    c.plotter.feed_mm_per_min = 600.0;
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut rig = Rig::open(
        &c,
        RigOptions {
            contents: TankContents::Sheet,
            time_scale: Some(1.0),
            interrupt: Some(flag.clone()),
            ..RigOptions::default()
        },
    )
    .unwrap();
    let emu = rig.emulators[0].clone();
    // homing at real time takes a while; start homed instead by a fast home
    rig.plotter.home().unwrap();
    rig.light.set_duty(1.0).unwrap();
    let f2 = flag.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(700));
        f2.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    let e = rig.move_to([-300.0, -200.0], [-300.0, -200.0]).unwrap_err();
    t.join().unwrap();
    assert_eq!(e.kind(), ErrorKind::Interrupted, "{e}");
    for err in rig.safe_shutdown() {
        eprintln!("{err}");
    }
    std::thread::sleep(Duration::from_millis(300));
    let s = emu.snapshot();
    assert_eq!(s.led_duty, 0.0, "the LED is off after the stop");
    // stopped part-way: a 298 mm move at 10 mm/s cannot have finished
    assert!(s.mpos_mm[0] > -290.0, "stopped early at {}", s.mpos_mm[0]);
}

#[test]
fn two_stock_three_axis_boards_carry_camera_and_light() {
    let mut c = config();
    c.plotter.wiring = nbuv::config::Wiring::Two;
    let mut rig = Rig::open(
        &c,
        RigOptions {
            contents: TankContents::Sheet,
            time_scale: Some(40.0),
            ..RigOptions::default()
        },
    )
    .expect("two simulated boards");
    assert_eq!(rig.emulators.len(), 2);
    rig.plotter.home().unwrap();
    let p = rig.move_to([-250.0, -150.0], [-200.0, -120.0]).unwrap();
    assert!((p.camera_xy_mm[0] + 250.0).abs() < 0.02 && (p.light_xy_mm[1] + 120.0).abs() < 0.02);
    let (a, b) = (rig.emulators[0].snapshot(), rig.emulators[1].snapshot());
    assert!((a.mpos_mm[0] + 250.0).abs() < 0.02 && (a.mpos_mm[1] + 150.0).abs() < 0.02);
    assert!((b.mpos_mm[0] + 200.0).abs() < 0.02 && (b.mpos_mm[1] + 120.0).abs() < 0.02);
    // the LED is on the first board (light.controller = 0)
    rig.light.set_duty(1.0).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert!(rig.emulators[0].snapshot().led_duty > 0.99);
    rig.light.off().unwrap();
}

/// With the default rig's `[clearance]` (camera housing 58 mm across, the
/// LED's 32 mm, 5 mm clearance): a move that would take the LED through
/// the camera's housing is refused before anything is sent; a move whose
/// target is 20 mm beside the camera is refused; clear moves go through.
#[test]
fn clearance_refuses_moves_through_the_housings_with_nothing_sent() {
    let mut c = config();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml");
    c.clearance = RigConfig::load(&path).unwrap().clearance;
    assert!(c.clearance.is_some(), "rig.toml has [clearance]");
    c.plotter.wiring = nbuv::config::Wiring::Single;
    let mut rig = Rig::open(
        &c,
        RigOptions {
            contents: TankContents::Model,
            time_scale: Some(40.0),
            ..RigOptions::default()
        },
    )
    .unwrap();
    let emu = rig.emulators[0].clone();
    rig.plotter.home().unwrap();
    // out of the parking corner (both carriages on the home switches)
    rig.move_to([-300.0, -200.0], [-240.0, -200.0]).unwrap();
    let before = emu.snapshot();
    // a target 20 mm beside the camera: refused, nothing sent
    let e = rig.move_to([-300.0, -200.0], [-280.0, -200.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Collision, "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("camera and LED housings")
            && msg.contains("(-280.0, -200.0) mm")
            && msg.contains("at the target")
            && msg.contains("nothing was sent"),
        "{msg}"
    );
    let after = emu.snapshot();
    assert_eq!(after.lines_received, before.lines_received, "no line sent");
    assert_eq!(after.mpos_mm, before.mpos_mm);
    // the LED to the camera's other side: straight through its housing,
    // so it goes round in three legs and arrives
    let p = rig.move_to([-300.0, -200.0], [-360.0, -200.0]).unwrap();
    assert!((p.light_xy_mm[0] + 360.0).abs() < 0.02 && (p.light_xy_mm[1] + 200.0).abs() < 0.02);
    let legs = emu.snapshot().lines_received - after.lines_received;
    // each leg is its G1 line and a G4 P0 (a direct move would be 2 lines)
    assert!(legs >= 6, "{legs} lines");
    // the camera on to where the LED stands, which stays: no detour can
    // end there, refused with nothing sent
    let before = emu.snapshot();
    let e = rig.move_to([-360.0, -200.0], [-360.0, -200.0]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Collision, "{e}");
    assert_eq!(emu.snapshot().lines_received, before.lines_received);
    // both move 60 mm in x, the camera to where the LED was: clear
    let p = rig.move_to([-360.0, -200.0], [-420.0, -200.0]).unwrap();
    assert!((p.camera_xy_mm[0] + 360.0).abs() < 0.02);
}
