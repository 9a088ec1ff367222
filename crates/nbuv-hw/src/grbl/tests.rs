//! Behaviour of [`GrblPlotter`] against the scripted fake controller.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use proptest::prelude::*;

use super::fake::{FakeFaults, FakeGrbl, FakeHandle};
use super::*;
use crate::{Envelope, ErrorKind, HwError, Light, Plotter, Target};

fn fast_options() -> GrblOptions {
    GrblOptions {
        banner_timeout: Duration::from_millis(60),
        reset_banner_timeout: Duration::from_millis(300),
        reply_timeout: Duration::from_millis(500),
        status_interval: Duration::from_millis(2),
        status_timeout: Duration::from_millis(60),
        progress_timeout: Duration::from_millis(300),
        hold_timeout: Duration::from_millis(300),
        position_tolerance_mm: 0.01,
        light: Some(LightChannel {
            controller: 0,
            s_max: None,
        }),
        interrupt: None,
        machine_time_scale: 1.0,
        switches: true,
    }
}

fn envelope() -> Envelope {
    Envelope::new([0.0, 0.0, 0.0, 0.0], [300.0, 200.0, 300.0, 200.0]).unwrap()
}

fn connect_with(
    faults: FakeFaults,
    profile: Option<SettingsProfile>,
    options: GrblOptions,
) -> Result<(GrblPlotter, FakeHandle), HwError> {
    let (fake, h) = FakeGrbl::new("XYZAB", faults);
    let p = GrblPlotter::connect(
        vec![(Box::new(fake), profile)],
        AxisMap::single_controller(),
        envelope(),
        options,
    )?;
    Ok((p, h))
}

fn connect(faults: FakeFaults) -> (GrblPlotter, FakeHandle) {
    connect_with(faults, None, fast_options()).expect("connect")
}

fn homed(faults: FakeFaults) -> (GrblPlotter, FakeHandle) {
    let (mut p, h) = connect(faults);
    p.home().expect("home");
    (p, h)
}

fn motion_lines(h: &FakeHandle) -> Vec<String> {
    h.state()
        .lines
        .iter()
        .filter(|l| l.contains("G0") || l.contains("G1"))
        .cloned()
        .collect()
}

fn realtime(h: &FakeHandle) -> Vec<u8> {
    h.state()
        .realtime
        .iter()
        .map(|r| r.0)
        .filter(|b| *b != b'?')
        .collect()
}

#[test]
fn connect_waits_for_banner_then_reads_build_info_and_settings() {
    let (p, h) = connect(FakeFaults::default());
    let st = h.state();
    assert_eq!(st.lines, vec!["$I".to_string(), "$$".to_string()]);
    assert!(!st.realtime.iter().any(|r| r.0 == 0x18), "no reset needed");
    drop(st);
    assert_eq!(p.settings()[0][&100], 80.0);
    assert_eq!(p.settings()[0][&130], 400.0);
    let v = p.versions();
    assert_eq!(v[0].0.as_deref(), Some("GRBL 1.1h"));
    assert_eq!(v[0].1.as_deref(), Some("1.1h.20190830:"));
    assert!(!p.is_homed());
}

#[test]
fn no_banner_soft_resets_and_connects() {
    let (p, h) = connect(FakeFaults {
        no_banner_until_reset: true,
        ..Default::default()
    });
    assert_eq!(realtime(&h), vec![0x18]);
    assert_eq!(h.state().resets, 1);
    assert!(p.versions()[0].0.is_some());
}

#[test]
fn silent_port_is_a_timeout_naming_the_port() {
    let e = connect_with(
        FakeFaults {
            silent: true,
            ..Default::default()
        },
        None,
        fast_options(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.message().contains("no GRBL startup banner"), "{e}");
    assert!(e.message().contains("fake-grbl"), "{e}");
}

#[test]
fn settings_mismatch_is_a_config_error_listing_each_setting() {
    let mut expected = BTreeMap::new();
    expected.insert(100, 250.0);
    expected.insert(130, 400.0);
    expected.insert(133, 300.0);
    let profile = SettingsProfile {
        expected,
        tolerance: 1e-3,
    };
    let e = connect_with(FakeFaults::default(), Some(profile.clone()), fast_options()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    let m = e.message();
    assert!(
        m.contains("$100 (x steps/mm) is 80, the rig profile expects 250"),
        "{m}"
    );
    assert!(m.contains("$133 (a max travel, mm) is missing"), "{m}");
    assert!(!m.contains("$130"), "{m}");
    // Within tolerance: accepted.
    connect_with(
        FakeFaults::default(),
        Some(SettingsProfile::new([(100, 80.0005), (22, 1.0)], 1e-3)),
        fast_options(),
    )
    .unwrap();
}

#[test]
fn laser_mode_on_the_light_controller_is_refused() {
    let (fake, h) = FakeGrbl::new("XYZAB", FakeFaults::default());
    h.state().settings.insert(32, "1".into());
    let e = GrblPlotter::connect(
        vec![(Box::new(fake), None)],
        AxisMap::single_controller(),
        envelope(),
        fast_options(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.message().contains("$32"), "{e}");
}

#[test]
fn moves_are_refused_before_homing_and_nothing_is_sent() {
    let (mut p, h) = connect(FakeFaults::default());
    let e = p.move_to(&Target::camera([10.0, 10.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotHomed);
    assert!(motion_lines(&h).is_empty());
    assert_eq!(h.state().lines.len(), 2);
}

#[test]
fn out_of_envelope_targets_are_refused_before_anything_is_written() {
    let (mut p, h) = homed(FakeFaults::default());
    let before = h.state().lines.len();
    for t in [
        Target::camera([300.001, 10.0]),
        Target::light([10.0, -0.5]),
        Target::both([10.0, 10.0], [10.0, 200.5]),
        Target::camera([f64::NAN, 1.0]),
    ] {
        let e = p.move_to(&t).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::OutOfLimits, "{t:?}");
    }
    assert_eq!(h.state().lines.len(), before);
    // Not a fault: the next valid move goes.
    p.move_to(&Target::camera([300.0, 200.0])).unwrap();
}

#[test]
fn a_move_is_done_after_g4_p0_ok_and_idle() {
    let (mut p, h) = homed(FakeFaults::default());
    h.state().polls_per_move = 4;
    let pos = p
        .move_to(&Target::both([10.0, 20.0], [30.5, 40.25]))
        .unwrap();
    assert_eq!(pos.camera_xy_mm, [10.0, 20.0]);
    assert_eq!(pos.light_xy_mm, [30.5, 40.25]);
    let st = h.state();
    let n = st.lines.len();
    assert_eq!(
        st.lines[n - 2],
        "G21 G90 G53 G0 X10.000 Y20.000 A30.500 B40.250"
    );
    assert_eq!(st.lines[n - 1], "G4 P0");
    assert_eq!(st.pos, vec![10.0, 20.0, 0.0, 30.5, 40.25]);
    assert_eq!(st.state, "Idle");
    drop(st);
    let s = p.status().unwrap();
    assert!(s.homed && s.fault.is_none());
    assert_eq!(s.last_acknowledged[0].as_deref(), Some("G4 P0"));
    // Feed moves use G1 with F.
    p.move_to(&Target::camera([1.0, 2.0]).with_feed(600.0))
        .unwrap();
    assert!(motion_lines(&h)
        .last()
        .unwrap()
        .ends_with("G1 X1.000 Y2.000 F600.0"));
}

#[test]
fn status_polls_are_at_most_5_hz_with_default_interval() {
    let mut o = fast_options();
    o.status_interval = Duration::from_millis(200);
    o.progress_timeout = Duration::from_secs(3);
    o.status_timeout = Duration::from_secs(1);
    let (mut p, h) = connect_with(FakeFaults::default(), None, o).unwrap();
    p.home().unwrap();
    h.state().polls_per_move = 3;
    p.move_to(&Target::camera([5.0, 5.0])).unwrap();
    let q = h.state().status_queries.clone();
    assert!(q.len() >= 4, "{}", q.len());
    for w in q.windows(2) {
        let dt = w[1].duration_since(w[0]);
        assert!(dt >= Duration::from_millis(199), "polls {dt:?} apart");
    }
}

#[test]
fn error_mid_move_stops_locks_and_unlocks_with_clear() {
    let (mut p, h) = homed(FakeFaults {
        error_on_motion: Some((2, 33)),
        ..Default::default()
    });
    p.move_to(&Target::camera([5.0, 5.0])).unwrap();
    let e = p.move_to(&Target::camera([6.0, 6.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Protocol);
    assert!(
        e.message()
            .contains("error:33 (Invalid gcode ID:33: Motion command target is invalid.)"),
        "{e}"
    );
    // Stopped: feed hold then soft reset.
    assert_eq!(realtime(&h), vec![b'!', 0x18]);
    let n = motion_lines(&h).len();
    let e = p.move_to(&Target::camera([7.0, 7.0])).unwrap_err();
    assert!(e.message().starts_with("refused"), "{e}");
    assert_eq!(motion_lines(&h).len(), n, "nothing moved after the fault");
    assert!(p.status().unwrap().fault.is_some());
    // Position kept by an error: clearing is enough.
    p.clear_alarm().unwrap();
    assert!(p.is_homed());
    p.move_to(&Target::camera([7.0, 7.0])).unwrap();
}

#[test]
fn hard_limit_alarm_mid_move_needs_rehoming() {
    let (mut p, h) = homed(FakeFaults {
        alarm_on_motion: Some((1, 1)),
        ..Default::default()
    });
    h.state().polls_per_move = 5;
    let e = p.move_to(&Target::camera([50.0, 50.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Alarm);
    assert!(e.message().contains("ALARM:1 (Hard limit"), "{e}");
    assert!(
        e.to_string()
            .contains("the position is lost; home again (--home)"),
        "{e}"
    );
    assert!(!p.is_homed());
    let n = motion_lines(&h).len();
    assert_eq!(
        p.move_to(&Target::camera([1.0, 1.0])).unwrap_err().kind(),
        ErrorKind::Alarm
    );
    let e = p.clear_alarm().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::NotHomed);
    assert!(
        !h.state().lines.iter().any(|l| l == "$X"),
        "no unlock of a lost position"
    );
    assert_eq!(motion_lines(&h).len(), n);
    p.home().unwrap();
    p.move_to(&Target::camera([1.0, 1.0])).unwrap();
}

#[test]
fn soft_limit_alarm_is_cleared_by_unlocking() {
    let (mut p, h) = homed(FakeFaults {
        alarm_on_motion: Some((1, 2)),
        ..Default::default()
    });
    let e = p.move_to(&Target::camera([50.0, 50.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Alarm);
    assert!(e.message().contains("Soft limit"), "{e}");
    assert!(p.is_homed(), "soft limit keeps the position");
    p.clear_alarm().unwrap();
    assert!(h.state().lines.iter().any(|l| l == "$X"));
    p.move_to(&Target::camera([1.0, 1.0])).unwrap();
}

#[test]
fn banner_mid_run_is_a_reset_and_needs_rehoming() {
    let (mut p, h) = homed(FakeFaults {
        banner_on_motion: Some(1),
        ..Default::default()
    });
    h.state().polls_per_move = 3;
    let e = p.move_to(&Target::camera([50.0, 50.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Reset);
    assert!(!p.is_homed());
    let e = p.move_to(&Target::camera([1.0, 1.0])).unwrap_err();
    assert!(e.message().starts_with("refused"), "{e}");
    assert_eq!(p.clear_alarm().unwrap_err().kind(), ErrorKind::NotHomed);
    p.home().unwrap();
    p.move_to(&Target::camera([1.0, 1.0])).unwrap();
}

#[test]
fn banner_between_moves_is_caught_before_the_next_line() {
    let (mut p, h) = homed(FakeFaults::default());
    {
        let mut st = h.state();
        st.output.extend(b"\r\nGrbl 1.1h ['$' for help]\r\n".iter());
        st.state = "Alarm".into();
    }
    let n = motion_lines(&h).len();
    let e = p.move_to(&Target::camera([1.0, 1.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Reset);
    assert_eq!(motion_lines(&h).len(), n);
    assert_eq!(
        p.move_to(&Target::camera([1.0, 1.0])).unwrap_err().kind(),
        ErrorKind::Reset
    );
}

#[test]
fn vanished_port_is_disconnected_with_the_last_acknowledged_line() {
    let (mut p, h) = homed(FakeFaults {
        // $I, $$, $H, then the motion line is the 4th.
        disconnect_after_lines: Some(4),
        ..Default::default()
    });
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert!(
        e.message().contains("last acknowledged line: \"$H\""),
        "{e}"
    );
    assert_eq!(
        p.move_to(&Target::camera([5.0, 5.0])).unwrap_err().kind(),
        ErrorKind::Disconnected
    );
    assert_eq!(p.home().unwrap_err().kind(), ErrorKind::Disconnected);
    assert_eq!(p.clear_alarm().unwrap_err().kind(), ErrorKind::Disconnected);
    assert!(p.status().is_err());
    assert_eq!(h.state().lines.len(), 4);
}

#[test]
fn stale_status_is_a_timeout_fault() {
    let (mut p, h) = homed(FakeFaults {
        stop_status_on_motion: Some(1),
        ..Default::default()
    });
    h.state().polls_per_move = 2;
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.message().contains("stopped answering"), "{e}");
    assert!(!p.is_homed());
    let n = motion_lines(&h).len();
    assert!(p.move_to(&Target::camera([5.0, 5.0])).is_err());
    assert_eq!(motion_lines(&h).len(), n);
}

#[test]
fn a_lost_status_report_is_asked_again_not_a_fault() {
    let (mut p, h) = homed(FakeFaults::default());
    h.state().faults.drop_status_reports = 2;
    p.move_to(&Target::camera([5.0, 5.0])).unwrap();
    assert!(p.status().unwrap().fault.is_none());
}

#[test]
fn garbled_ok_is_a_protocol_fault() {
    let (mut p, h) = homed(FakeFaults {
        garble_ok_on_motion: Some(1),
        ..Default::default()
    });
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Protocol);
    assert!(e.message().contains("garbled reply"), "{e}");
    assert!(e.message().contains("\"oj\""), "{e}");
    assert_eq!(realtime(&h), vec![b'!', 0x18]);
    let n = motion_lines(&h).len();
    assert!(p.move_to(&Target::camera([5.0, 5.0])).is_err());
    assert_eq!(motion_lines(&h).len(), n);
}

#[test]
fn a_lost_ok_trips_the_watchdog() {
    let (mut p, h) = homed(FakeFaults {
        drop_ok_on_motion: Some(1),
        ..Default::default()
    });
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.message().contains("no progress"), "{e}");
    // The G4 P0 was never sent: the host waits for each line's reply.
    assert!(!h.state().lines.iter().any(|l| l == "G4 P0"));
    assert!(p.move_to(&Target::camera([5.0, 5.0])).is_err());
}

#[test]
fn stalled_motion_trips_the_progress_watchdog() {
    let (mut p, h) = homed(FakeFaults {
        stall_on_motion: Some(1),
        ..Default::default()
    });
    h.state().polls_per_move = 2;
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.message().contains("no progress"), "{e}");
    // Held, then reset; a stall makes the position untrustworthy anyway.
    assert_eq!(realtime(&h), vec![b'!', 0x18]);
    assert!(!p.is_homed());
    // A safe stop after the fault (the scan's shutdown) stops nothing
    // again: the board was held and reset once.
    p.safe_stop().unwrap();
    assert_eq!(realtime(&h), vec![b'!', 0x18]);
    assert_eq!(p.clear_alarm().unwrap_err().kind(), ErrorKind::NotHomed);
}

#[test]
fn safe_stop_holds_resets_and_switches_the_light_off() {
    let (mut p, h) = homed(FakeFaults::default());
    let mut light = p.light().unwrap();
    light.set_duty(0.5).unwrap();
    assert_eq!(h.state().spindle, 500.0);
    p.safe_stop().unwrap();
    assert_eq!(realtime(&h), vec![b'!', 0x18]);
    assert_eq!(h.state().spindle, 0.0);
    assert_eq!(p.light_duty(), 0.0);
    let e = p.move_to(&Target::camera([1.0, 1.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Interrupted);
    assert!(light.set_duty(0.3).is_err(), "no light while faulted");
    light.off().unwrap();
    p.clear_alarm().unwrap();
    assert!(p.is_homed(), "a hold before the reset keeps the position");
    p.move_to(&Target::camera([1.0, 1.0])).unwrap();
}

#[test]
fn light_duty_maps_to_spindle_pwm() {
    let (mut p, h) = connect(FakeFaults::default());
    let mut light = p.light().unwrap();
    // Locked in Alarm until homed: refused without sending; off is a no-op
    // (every GRBL alarm stops the spindle).
    let e = light.set_duty(0.5).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Alarm);
    assert!(e.message().contains("home"), "{e}");
    light.off().unwrap();
    assert!(!h.state().lines.iter().any(|l| l.starts_with('M')));
    p.home().unwrap();
    light.set_duty(0.25).unwrap();
    assert_eq!(h.state().lines.last().unwrap(), "M3 S250");
    assert_eq!(h.state().spindle, 250.0);
    light.off().unwrap();
    assert_eq!(h.state().lines.last().unwrap(), "M5");
    assert_eq!(h.state().spindle, 0.0);
    let n = h.state().lines.len();
    for d in [-0.1, 1.01, f64::NAN] {
        assert_eq!(
            light.set_duty(d).unwrap_err().kind(),
            ErrorKind::OutOfLimits
        );
    }
    assert_eq!(h.state().lines.len(), n);
}

#[test]
fn interrupt_flag_aborts_a_move_with_a_safe_stop() {
    let flag = Arc::new(AtomicBool::new(false));
    let mut o = fast_options();
    o.interrupt = Some(Arc::clone(&flag));
    let (mut p, h) = connect_with(FakeFaults::default(), None, o).unwrap();
    p.home().unwrap();
    flag.store(true, Ordering::SeqCst);
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Interrupted);
    assert!(realtime(&h).ends_with(&[b'!', 0x18]));
    flag.store(false, Ordering::SeqCst);
    assert_eq!(
        p.move_to(&Target::camera([5.0, 5.0])).unwrap_err().kind(),
        ErrorKind::Interrupted
    );
    p.clear_alarm().unwrap();
    p.move_to(&Target::camera([5.0, 5.0])).unwrap();
}

#[test]
fn two_controllers_each_get_their_carriage_on_x_y() {
    let (f0, h0) = FakeGrbl::new("XYZ", FakeFaults::default());
    let (f1, h1) = FakeGrbl::new("XYZ", FakeFaults::default());
    let mut p = GrblPlotter::connect(
        vec![(Box::new(f0), None), (Box::new(f1), None)],
        AxisMap::two_controllers(),
        envelope(),
        fast_options(),
    )
    .unwrap();
    p.home().unwrap();
    let pos = p
        .move_to(&Target::both([10.0, 20.0], [30.0, 40.0]))
        .unwrap();
    assert_eq!(pos.camera_xy_mm, [10.0, 20.0]);
    assert_eq!(pos.light_xy_mm, [30.0, 40.0]);
    assert_eq!(h0.state().pos, vec![10.0, 20.0, 0.0]);
    assert_eq!(h1.state().pos, vec![30.0, 40.0, 0.0]);
    // Only the light moves: controller 0 gets no line.
    let n0 = h0.state().lines.len();
    p.move_to(&Target::light([1.0, 2.0])).unwrap();
    assert_eq!(h0.state().lines.len(), n0);
    assert_eq!(
        motion_lines(&h1).last().unwrap(),
        "G21 G90 G53 G0 X1.000 Y2.000"
    );
}

#[test]
fn axis_map_beyond_the_reported_axes_is_refused_at_connect() {
    // A stock 3-axis GRBL cannot carry the light on A B.
    let (fake, _h) = FakeGrbl::new("XYZ", FakeFaults::default());
    let e = GrblPlotter::connect(
        vec![(Box::new(fake), None)],
        AxisMap::single_controller(),
        envelope(),
        fast_options(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.message().contains("light x is axis A"), "{e}");
    assert!(e.message().contains("reports 3 axes"), "{e}");
}

#[test]
fn axis_map_is_validated() {
    assert!(AxisMap::single_controller().validate(1).is_ok());
    assert_eq!(
        AxisMap::two_controllers().validate(1).unwrap_err().kind(),
        ErrorKind::Config
    );
    let mut m = AxisMap::single_controller();
    m.axes[2] = AxisRef::grbl(0, 'x').unwrap();
    assert!(m
        .validate(1)
        .unwrap_err()
        .message()
        .contains("both use axis X"));
    assert!(AxisRef::grbl(0, 'Q').is_err());
    assert_eq!(AxisRef::grbl(1, 'b').unwrap().mpos_index, 4);
}

#[test]
fn open_refuses_polling_faster_than_5_hz() {
    let e = GrblPlotter::open(
        &[],
        AxisMap::single_controller(),
        envelope(),
        fast_options(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(e.message().contains("5 Hz"), "{e}");
}

/// An independent G-code interpreter: every axis target of every motion
/// line, in machine coordinates, tracking G90/G91 and G53.
fn targets_of(lines: &[String], letters: &str) -> Vec<(char, f64)> {
    let mut absolute = true;
    let mut pos: BTreeMap<char, f64> = letters.chars().map(|c| (c, 0.0)).collect();
    let mut out = Vec::new();
    for l in lines {
        let up = l.to_ascii_uppercase();
        let toks: Vec<&str> = up.split_whitespace().collect();
        let g: Vec<f64> = toks
            .iter()
            .filter_map(|t| t.strip_prefix('G').and_then(|v| v.parse().ok()))
            .collect();
        if g.contains(&90.0) {
            absolute = true;
        }
        if g.contains(&91.0) {
            absolute = false;
        }
        let motion = g.contains(&0.0) || g.contains(&1.0);
        let g53 = g.contains(&53.0);
        // Any axis word on any line counts, motion or not.
        for t in &toks {
            let c = t.chars().next().unwrap_or(' ');
            if letters.contains(c) {
                let v: f64 = t[1..].parse().expect("axis word value");
                let p = pos.get_mut(&c).unwrap();
                *p = if absolute || g53 { v } else { *p + v };
                out.push((c, *p));
            }
        }
        let _ = motion;
    }
    out
}

#[test]
fn interpreter_tracks_relative_moves() {
    let lines = vec![
        "G90 G0 X10 Y5".to_string(),
        "G91 G0 X2.5".to_string(),
        "G0 X-1 Y1".to_string(),
        "G53 G0 X3".to_string(),
    ];
    assert_eq!(
        targets_of(&lines, "XY"),
        vec![
            ('X', 10.0),
            ('Y', 5.0),
            ('X', 12.5),
            ('X', 11.5),
            ('Y', 6.0),
            ('X', 3.0)
        ]
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// For random envelopes and random plans (inside, outside and right at
    /// the bounds), no line written to the transport targets a point
    /// outside the envelope, and every target inside it is sent.
    #[test]
    fn no_written_line_leaves_the_envelope(
        lo in prop::array::uniform4(-100.0f64..100.0),
        span in prop::array::uniform4(0.0005f64..150.0),
        plan in prop::collection::vec(
            (prop::array::uniform4(-0.3f64..1.3), 0u8..4, any::<bool>(), prop::option::of(10.0f64..3000.0)),
            1..12),
    ) {
        let hi: [f64; 4] = std::array::from_fn(|i| lo[i] + span[i]);
        let env = Envelope::new(lo, hi).unwrap();
        let (fake, h) = FakeGrbl::new("XYZAB", FakeFaults::default());
        // The fake homes to 0; put that inside by homing to where it says.
        let mut p = GrblPlotter::connect(
            vec![(Box::new(fake), None)],
            AxisMap::single_controller(),
            env,
            fast_options(),
        ).unwrap();
        p.home().unwrap();
        let mut inside_sent = 0;
        let mut inside_planned = 0;
        for (u, which, at_bound, feed) in plan {
            // u in [-0.3, 1.3] of the span: about 40% outside; at_bound
            // snaps to a bound exactly (the rounding edge).
            let v: [f64; 4] = std::array::from_fn(|i| {
                if at_bound { if u[i] < 0.5 { lo[i] } else { hi[i] } } else { lo[i] + u[i] * span[i] }
            });
            let mut t = match which {
                0 => Target::camera([v[0], v[1]]),
                1 => Target::light([v[2], v[3]]),
                _ => Target::both([v[0], v[1]], [v[2], v[3]]),
            };
            t.feed_mm_per_min = feed;
            let inside = crate::LogicalAxis::ALL.iter().all(|a| t.axis_mm(*a).is_none_or(|x| env.contains(*a, x)));
            let r = p.move_to(&t);
            if inside {
                inside_planned += 1;
                // Grid points of 0.001 mm may not exist in a tiny span.
                match r {
                    Ok(_) => inside_sent += 1,
                    Err(e) => prop_assert_eq!(e.kind(), ErrorKind::OutOfLimits),
                }
            } else {
                prop_assert_eq!(r.unwrap_err().kind(), ErrorKind::OutOfLimits);
            }
        }
        let lines = h.state().lines.clone();
        let map = [('X', 0usize), ('Y', 1), ('A', 2), ('B', 3)];
        for (c, v) in targets_of(&lines, "XYAB") {
            let i = map.iter().find(|m| m.0 == c).unwrap().1;
            prop_assert!(v >= lo[i] && v <= hi[i], "{c}{v} outside [{}, {}]", lo[i], hi[i]);
        }
        prop_assert!(!lines.iter().any(|l| l.contains('Z')), "Z never commanded");
        // Spans of at least 0.001 mm always have a grid point.
        if span.iter().all(|s| *s >= 0.001) {
            prop_assert_eq!(inside_sent, inside_planned);
        }
    }
}
