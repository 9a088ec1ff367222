//! Host tests of the firmware core on simulated pins. Expected texts are
//! written out from GRBL 1.1h's sources by hand; positions and times from
//! closed-form kinematics.

use std::format;
use std::string::String;
use std::sync::Arc;
use std::vec::Vec;

use nbuv_emulator::sim::{SimFirmware, SimRig, RAIL_MARGIN_MM};
use nbuv_firmware::machine::State;
use nbuv_firmware::profile::{RigProfile, DEFAULT_PROFILE};

const BANNER_TEXT: &str = "\r\nGrbl 1.1h ['$' for help]\r\n";
const UNLOCK: &str = "[MSG:'$H'|'$X' to unlock]\r\n";

struct Bench {
    fw: SimFirmware,
    rig: Arc<SimRig>,
    t_us: u64,
    dt_us: u64,
}

impl Bench {
    fn new(profile: RigProfile) -> Self {
        let rig = SimRig::new(&profile);
        let fw = SimFirmware::new(rig.pins(), profile);
        Self {
            fw,
            rig,
            t_us: 0,
            dt_us: 1000,
        }
    }
    /// Homing, soft and hard limits off: free motion from MPos 0 in mid-rail.
    fn free() -> Self {
        let mut p = DEFAULT_PROFILE;
        p.homing = false;
        p.soft_limits = false;
        p.hard_limits = false;
        Self::new(p)
    }
    fn out(&mut self) -> String {
        let mut v = Vec::new();
        while let Some(b) = self.fw.pop_tx() {
            v.push(b);
        }
        String::from_utf8(v).unwrap()
    }
    fn send(&mut self, s: &str) {
        self.fw.feed(s.as_bytes());
        self.fw.tick(self.t_us);
    }
    fn run_s(&mut self, seconds: f64) {
        let end = self.t_us + (seconds * 1e6) as u64;
        while self.t_us < end {
            self.t_us = (self.t_us + self.dt_us).min(end);
            self.fw.tick(self.t_us);
        }
    }
    /// Send a line, run until its reply (ok / error:N) or `max_s`.
    fn cmd(&mut self, line: &str, max_s: f64) -> String {
        self.send(line);
        self.send("\n");
        let mut text = self.out();
        let end = self.t_us + (max_s * 1e6) as u64;
        while !(text.contains("ok\r\n") || text.contains("error:")) && self.t_us < end {
            self.run_s(0.001);
            text.push_str(&self.out());
        }
        text
    }
    fn status(&mut self) -> String {
        self.send("?");
        self.out()
    }
    fn rail_mm(&self, axis: usize) -> f64 {
        self.rig.rail_mm(axis)
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

const STEP: f64 = 1.0 / 80.0;

#[test]
fn banner_at_power_up_with_and_without_homing() {
    let mut b = Bench::new(DEFAULT_PROFILE);
    assert_eq!(b.out(), format!("{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.fw.state(), State::Alarm);
    let mut b = Bench::free();
    assert_eq!(b.out(), BANNER_TEXT);
    assert_eq!(b.fw.state(), State::Idle);
}

#[test]
fn line_cleaning_and_replies() {
    let mut b = Bench::free();
    b.out();
    assert_eq!(b.cmd("", 0.1), "ok\r\n");
    assert_eq!(b.cmd("(just a comment)", 0.1), "ok\r\n");
    assert_eq!(b.cmd("; semicolon comment", 0.1), "ok\r\n");
    assert_eq!(b.cmd("g90 g21 (set) ; mm", 0.1), "ok\r\n");
    // 79 characters after cleaning are accepted, 80 overflow (stock 1.1h).
    let ok79 = format!("G4P0{}", "0".repeat(75));
    assert_eq!(ok79.len(), 79);
    assert_eq!(b.cmd(&ok79, 0.1), "ok\r\n");
    let long80 = format!("G4P0{}", "0".repeat(76));
    assert_eq!(b.cmd(&long80, 0.1), "error:11\r\n");
    // Spaces do not count.
    let spaced = format!("G4 P0 {}", "0".repeat(75));
    assert_eq!(b.cmd(&spaced, 0.1), "ok\r\n");
    assert_eq!(b.cmd("G1 X", 0.1), "error:2\r\n");
    assert_eq!(b.cmd("#5", 0.1), "error:1\r\n");
    assert_eq!(b.cmd("G2 X1", 0.1), "error:20\r\n");
    assert_eq!(b.cmd("G1 X-1", 0.1), "error:22\r\n");
    // GRBL checks for two axis commands before the modal group: error:24.
    assert_eq!(b.cmd("G0 G1 X-1", 0.1), "error:24\r\n");
    assert_eq!(b.cmd("G4", 0.1), "error:28\r\n");
    // Every line gets exactly one reply.
    b.send("G90\nG21\n\nG91\n");
    assert_eq!(b.out(), "ok\r\nok\r\nok\r\nok\r\n");
    // Both \r and \n end a line (stock 1.1h), so CR LF is a line and an
    // empty line: two replies. Hosts send \n only.
    b.send("G90\r\n");
    assert_eq!(b.out(), "ok\r\nok\r\n");
}

#[test]
fn alarm_locks_gcode_until_unlock() {
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    assert_eq!(b.cmd("G0 X-1", 0.1), "error:9\r\n");
    assert_eq!(b.cmd("", 0.1), "ok\r\n");
    assert!(b
        .status()
        .starts_with("<Alarm|MPos:0.000,0.000,0.000,0.000,0.000|FS:0,0"));
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    assert_eq!(b.fw.state(), State::Idle);
    assert!(!b.fw.homed());
    assert_eq!(b.cmd("G0 X-1", 0.1), "ok\r\n");
}

#[test]
fn status_report_fields_follow_grbl_refresh_counts() {
    let mut b = Bench::free();
    b.out();
    let zeros = "0.000,0.000,0.000,0.000,0.000";
    let mut with_wco = Vec::new();
    let mut with_ov = Vec::new();
    for k in 1..=22 {
        let s = b.status();
        assert!(s.starts_with(&format!("<Idle|MPos:{zeros}|FS:0,0")), "{s}");
        assert!(s.ends_with(">\r\n"));
        if s.contains(&format!("|WCO:{zeros}")) {
            with_wco.push(k);
        }
        if s.contains("|Ov:100,100,100") {
            with_ov.push(k);
        }
    }
    // REPORT_WCO_REFRESH_IDLE_COUNT = REPORT_OVR_REFRESH_IDLE_COUNT = 10,
    // first report carries WCO, the next one Ov.
    assert_eq!(with_wco, [1, 11, 21]);
    assert_eq!(with_ov, [2, 12, 22]);
    // Exact first report after a reset.
    b.send("\x18");
    b.out();
    assert_eq!(
        b.status(),
        format!("<Idle|MPos:{zeros}|FS:0,0|WCO:{zeros}>\r\n")
    );
    assert_eq!(
        b.status(),
        format!("<Idle|MPos:{zeros}|FS:0,0|Ov:100,100,100>\r\n")
    );
    assert_eq!(b.status(), format!("<Idle|MPos:{zeros}|FS:0,0>\r\n"));
    // $10=3 adds the buffer field, $10=0 reports WPos.
    assert_eq!(b.cmd("$10=3", 0.1), "ok\r\n");
    assert_eq!(
        b.status(),
        format!("<Idle|MPos:{zeros}|Bf:15,128|FS:0,0>\r\n")
    );
    assert_eq!(b.cmd("$10=0", 0.1), "ok\r\n");
    assert!(b.status().starts_with("<Idle|WPos:"));
}

#[test]
fn step_counts_equal_distance_times_steps_per_mm() {
    let mut b = Bench::free();
    b.out();
    let start: Vec<f64> = (0..5).map(|i| b.rail_mm(i)).collect();
    assert_eq!(b.cmd("G0 X-10 Y-5 A-20.5 B-0.0125", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 30.0), "ok\r\n");
    let steps: Vec<i64> = b
        .rig
        .axes
        .iter()
        .map(|a| a.steps_total.load(std::sync::atomic::Ordering::Relaxed))
        .collect();
    assert_eq!(steps, [800, 400, 0, 1640, 1]);
    for (i, d) in [(0, -10.0), (1, -5.0), (3, -20.5), (4, -0.0125)] {
        assert!(close(b.rail_mm(i) - start[i], d, 1e-9), "axis {i}");
    }
    let st = b.status();
    assert!(
        st.starts_with("<Idle|MPos:-10.000,-5.000,0.000,-20.500,-0.013|"),
        "{st}"
    );
    // Relative moves and inches.
    assert_eq!(b.cmd("G91 G20 G1 X1 F10", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 30.0), "ok\r\n");
    assert!(close(b.rail_mm(0) - start[0], -10.0 + 25.4, 1e-9));
}

#[test]
fn diagonal_move_interpolates_linearly() {
    let mut b = Bench::free();
    b.out();
    let x0 = b.rail_mm(0);
    let y0 = b.rail_mm(1);
    assert_eq!(b.cmd("G1 X-30 Y-10 F600", 0.1), "ok\r\n");
    // Sample during the move: the carriage stays on the line y = x / 3.
    for _ in 0..20 {
        b.run_s(0.15);
        let dx = b.rail_mm(0) - x0;
        let dy = b.rail_mm(1) - y0;
        assert!(close(dy, dx / 3.0, STEP), "dx {dx} dy {dy}");
    }
}

#[test]
fn trapezoid_timing_matches_closed_form() {
    // 100 mm at F3000 (50 mm/s), 200 mm/s^2: accelerate 0.25 s over 6.25 mm,
    // cruise 87.5 mm in 1.75 s, decelerate 0.25 s: 2.25 s in all.
    let mut b = Bench::free();
    b.out();
    let x0 = b.rail_mm(0);
    b.send("G1 X-100 F3000\n");
    assert_eq!(b.out(), "ok\r\n");
    let mut samples = Vec::new();
    for t in [0.1, 0.25, 1.0, 2.0, 2.2] {
        let now = b.t_us as f64 * 1e-6;
        b.run_s(t - now);
        samples.push((t, x0 - b.rail_mm(0)));
    }
    let expect = |t: f64| -> f64 {
        if t < 0.25 {
            0.5 * 200.0 * t * t
        } else if t < 2.0 {
            6.25 + 50.0 * (t - 0.25)
        } else {
            let td = 2.25 - t;
            100.0 - 0.5 * 200.0 * td * td
        }
    };
    for (t, d) in samples {
        assert!(
            close(d, expect(t), 1.5 * STEP),
            "t {t}: {d} vs {}",
            expect(t)
        );
    }
    assert_eq!(b.fw.state(), State::Run);
    assert!(b.status().contains("|FS:"), "speed field");
    b.run_s(2.2495 - 2.2);
    assert_eq!(b.fw.state(), State::Run);
    b.run_s(0.002);
    assert_eq!(b.fw.state(), State::Idle);
    assert!(close(x0 - b.rail_mm(0), 100.0, 1e-9));
}

#[test]
fn feed_rate_shows_in_status_while_cruising() {
    let mut b = Bench::free();
    b.out();
    b.send("G1 X-100 F1200\n");
    b.run_s(1.0);
    b.out();
    let s = b.status();
    assert!(s.starts_with("<Run|MPos:"), "{s}");
    assert!(s.contains("|FS:1200,0"), "{s}");
}

#[test]
fn dwell_zero_is_answered_after_the_planner_empties() {
    let mut b = Bench::free();
    b.out();
    // 10 mm at 10 mm/s, 200 mm/s^2: 1.05 s.
    b.send("G1 X-10 F600\nG4 P0\n");
    assert_eq!(b.out(), "ok\r\n");
    b.run_s(1.0);
    assert_eq!(b.out(), "");
    b.run_s(0.06);
    assert_eq!(b.out(), "ok\r\n");
    assert_eq!(b.fw.mpos_mm()[0], -10.0);
    // A real dwell: Idle is reported meanwhile, ok after P seconds.
    b.send("G4 P0.5\n");
    b.run_s(0.4);
    assert_eq!(b.out(), "");
    assert!(b.status().starts_with("<Idle|"));
    b.run_s(0.11);
    assert_eq!(b.out(), "ok\r\n");
}

#[test]
fn led_duty_follows_s_between_min_and_max_after_motion() {
    let mut p = DEFAULT_PROFILE;
    p.homing = false;
    p.soft_limits = false;
    p.spindle_min = 200.0;
    p.spindle_max = 1000.0;
    let mut b = Bench::new(p);
    b.out();
    b.send("G1 X-10 F600\nM3 S600\n");
    assert_eq!(b.out(), "ok\r\n");
    b.run_s(0.5);
    assert_eq!(b.rig.led_duty(), 0.0, "laser mode off: M3 waits for motion");
    b.run_s(0.6);
    assert_eq!(b.out(), "ok\r\n");
    assert!(close(b.rig.led_duty(), (600.0 - 200.0) / 800.0, 1e-4));
    b.out();
    b.status();
    let s = b.status();
    assert!(s.contains("|FS:0,600"), "{s}");
    assert_eq!(b.cmd("S2000", 0.1), "ok\r\n");
    assert_eq!(b.rig.led_duty(), 1.0);
    assert_eq!(
        b.cmd("$G", 0.1),
        "[GC:G1 G54 G17 G21 G90 G94 M3 M9 T0 F600 S2000]\r\nok\r\n"
    );
    assert_eq!(b.cmd("M5", 0.1), "ok\r\n");
    assert_eq!(b.rig.led_duty(), 0.0);
}

#[test]
fn feed_hold_decelerates_then_holds_then_resumes() {
    let mut b = Bench::free();
    b.out();
    let x0 = b.rail_mm(0);
    b.send("G1 X-100 F3000\n");
    b.run_s(1.0); // at 43.75 mm, cruising at 50 mm/s
    b.send("!");
    b.out();
    assert!(b.status().starts_with("<Hold:1|"));
    b.run_s(0.2);
    assert!(b.status().starts_with("<Hold:1|"));
    b.run_s(0.06);
    let s = b.status();
    assert!(s.starts_with("<Hold:0|"), "{s}");
    assert!(s.contains("|FS:0,"));
    // Stopping distance v^2 / 2a = 6.25 mm.
    assert!(close(x0 - b.rail_mm(0), 43.75 + 6.25, 1.5 * STEP));
    b.run_s(1.0);
    assert!(close(x0 - b.rail_mm(0), 50.0, 1.5 * STEP), "held still");
    b.send("~");
    assert_eq!(b.fw.state(), State::Run);
    // Remaining 50 mm: 0.25 + 0.75 + 0.25 s.
    b.run_s(1.26);
    assert_eq!(b.fw.state(), State::Idle);
    assert!(close(x0 - b.rail_mm(0), 100.0, 1e-9));
    // A hold while idle reports Hold:0 and ~ returns to Idle.
    b.send("!");
    assert_eq!(b.fw.state(), State::Hold0);
    b.send("~");
    assert_eq!(b.fw.state(), State::Idle);
}

#[test]
fn soft_reset_in_motion_loses_position_idle_keeps_it() {
    let mut b = Bench::free();
    b.out();
    b.send("G1 X-100 F3000\n");
    b.run_s(0.5);
    b.out();
    b.send("\x18");
    assert_eq!(b.out(), format!("ALARM:3\r\n{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.fw.state(), State::Alarm);
    let x = b.rail_mm(0);
    b.run_s(1.0);
    assert_eq!(b.rail_mm(0), x, "stopped at once");
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    // Idle reset: banner only, position kept, parser modes back to defaults.
    assert_eq!(b.cmd("G91", 0.1), "ok\r\n");
    let pos = b.fw.mpos_mm();
    b.send("\x18");
    assert_eq!(b.out(), BANNER_TEXT);
    assert_eq!(b.fw.mpos_mm(), pos);
    assert_eq!(
        b.cmd("$G", 0.1),
        "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]\r\nok\r\n"
    );
    // Reset after a completed hold: no alarm.
    b.send("G1 X-20 F3000\n");
    b.run_s(0.2);
    b.send("!");
    b.run_s(0.5);
    assert_eq!(b.fw.state(), State::Hold0);
    b.out();
    let pos = b.fw.mpos_mm();
    b.send("\x18");
    assert_eq!(b.out(), BANNER_TEXT);
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.fw.mpos_mm(), pos);
    // A line waiting for motion to finish is answered ok by the reset
    // (stock GRBL: the aborted line returns STATUS_OK), after ALARM:3.
    b.send("G1 X-40 F3000\nG4 P0\n");
    assert_eq!(b.out(), "ok\r\n");
    b.run_s(0.3);
    b.send("\x18");
    assert_eq!(b.out(), format!("ALARM:3\r\nok\r\n{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    // Lines queued before a reset are flushed unanswered.
    b.fw.feed(b"G0 X-1\n");
    b.send("\x18");
    b.run_s(0.1);
    assert_eq!(b.out(), BANNER_TEXT);
}

#[test]
fn reset_turns_the_led_off() {
    let mut b = Bench::free();
    b.out();
    assert_eq!(b.cmd("M3 S1000", 0.1), "ok\r\n");
    assert_eq!(b.rig.led_duty(), 1.0);
    b.send("\x18");
    assert_eq!(b.rig.led_duty(), 0.0);
}

#[test]
fn homing_seeks_pulls_off_and_sets_machine_zero() {
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    b.dt_us = 5000;
    let r = b.cmd("$H", 60.0);
    assert_eq!(r, "ok\r\n");
    assert!(b.fw.homed());
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.fw.mpos_mm(), [-2.0; 5]);
    // Physically: pulled off 2 mm from the max-end switch at travel + margin
    // (the switch trips one step before its nominal position at most).
    for i in 0..5 {
        let sw = DEFAULT_PROFILE.axes[i].max_travel_mm as f64 + RAIL_MARGIN_MM;
        assert!(
            close(b.rail_mm(i), sw - 2.0, STEP + 1e-9),
            "axis {i}: {}",
            b.rail_mm(i)
        );
        assert!(!b.rig.switch_pressed(i));
    }
    // Soft limits now hold the machine inside [-travel, 0].
    assert_eq!(b.cmd("G0 X-600 Y-400 A-600 B-400", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 60.0), "ok\r\n");
    assert!(close(b.rail_mm(0), RAIL_MARGIN_MM, 1e-9));
    assert!(!b.rig.switch_pressed(0));
}

#[test]
fn homing_towards_negative_sets_minus_travel_plus_pulloff() {
    let mut p = DEFAULT_PROFILE;
    p.homing_dir_mask = 0b11111;
    let mut b = Bench::new(p);
    b.out();
    b.dt_us = 5000;
    assert_eq!(b.cmd("$H", 60.0), "ok\r\n");
    assert_eq!(b.fw.mpos_mm(), [-598.0, -398.0, -98.0, -598.0, -398.0]);
    assert!(close(b.rail_mm(0), 2.0, STEP + 1e-9));
}

#[test]
fn homing_errors() {
    let mut b = Bench::free();
    b.out();
    assert_eq!(b.cmd("$H", 0.1), "error:5\r\n");
    // Switch not found within 1.5 x travel: ALARM:9, reset, alarm lock.
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    b.dt_us = 5000;
    assert_eq!(b.cmd("$130=10", 0.1), "ok\r\n");
    let r = b.cmd("$H", 30.0);
    // Stock GRBL answers the aborted $H line with ok before the banner.
    assert_eq!(r, format!("ALARM:9\r\nok\r\n{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.fw.state(), State::Alarm);
    assert!(!b.fw.homed());
    // Reset during homing: ALARM:6.
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    b.send("$H\n");
    b.run_s(0.5);
    // GRBL 1.1h does not answer `?` during the homing cycle.
    assert_eq!(b.status(), "");
    b.send("\x18");
    assert_eq!(b.out(), format!("ALARM:6\r\nok\r\n{BANNER_TEXT}{UNLOCK}"));
}

fn homed_bench() -> Bench {
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    b.dt_us = 5000;
    assert_eq!(b.cmd("$H", 60.0), "ok\r\n");
    b.dt_us = 1000;
    b
}

#[test]
fn soft_limit_alarm_keeps_position_and_locks_until_reset() {
    let mut b = homed_bench();
    let r = b.cmd("G0 X1", 0.5);
    assert_eq!(r, "ALARM:2\r\n[MSG:Reset to continue]\r\n");
    assert_eq!(b.fw.state(), State::Alarm);
    assert!(b.fw.homed(), "ALARM:2 keeps the position");
    // Locked: lines get no reply at all, nor does `?` (stock 1.1h spins in
    // its critical-event loop).
    b.send("$X\nG0 X-5\n");
    b.run_s(0.2);
    assert_eq!(b.out(), "");
    assert_eq!(b.status(), "");
    // The reset answers the offending line with ok, then the banner.
    b.send("\x18");
    assert_eq!(b.out(), format!("ok\r\n{BANNER_TEXT}{UNLOCK}"));
    assert!(b.status().starts_with("<Alarm|MPos:-2.000,"));
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    assert!(b.fw.homed());
    // Beyond -travel, during motion: decelerate, then the alarm.
    b.send("G1 X-300 F3000\n");
    b.run_s(1.0);
    b.out();
    b.send("G1 X-700\n");
    assert_eq!(b.out(), "");
    assert_eq!(b.fw.state(), State::Hold1);
    b.run_s(0.3);
    assert_eq!(b.out(), "ALARM:2\r\n[MSG:Reset to continue]\r\n");
    let x = b.fw.mpos_mm()[0] as f64;
    assert!(close(x, -2.0 - 50.0, 2.0 * STEP), "{x}");
    b.send("\x18");
    assert_eq!(b.out(), format!("ok\r\n{BANNER_TEXT}{UNLOCK}"));
    assert!(b.fw.homed());
}

#[test]
fn hard_limit_alarm_loses_position() {
    let mut p = DEFAULT_PROFILE;
    p.homing = false;
    p.soft_limits = false;
    p.hard_limits = true;
    let mut b = Bench::new(p);
    b.out();
    let x0 = b.rail_mm(0);
    // Mid-rail start: the min switch is x0 mm away.
    b.send("G1 X-400 F3000\n");
    b.run_s(10.0);
    assert_eq!(b.out(), "ok\r\nALARM:1\r\n[MSG:Reset to continue]\r\n");
    assert_eq!(b.fw.state(), State::Alarm);
    assert!(!b.fw.homed());
    assert!(close(b.rail_mm(0), 0.0, 1e-9), "stopped on the switch");
    assert!(close(b.fw.mpos_mm()[0] as f64, -x0, 1e-3));
    b.send("\x18");
    assert_eq!(b.out(), format!("{BANNER_TEXT}{UNLOCK}"));
    assert!(b.status().contains("|Pn:X"));
    // Unlocked, moving off the pressed switch does not re-trigger.
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    assert_eq!(b.cmd("G91 G0 X5", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 5.0), "ok\r\n");
    assert!(close(b.rail_mm(0), 5.0, 1e-9));
}

#[test]
fn jogging_and_jog_cancel() {
    let mut b = homed_bench();
    assert_eq!(b.cmd("$J=G91 X-10 F600", 0.1), "ok\r\n");
    assert_eq!(b.fw.state(), State::Jog);
    assert_eq!(b.cmd("G0 X-5", 0.1), "error:9\r\n");
    b.run_s(1.1);
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.fw.mpos_mm()[0], -12.0);
    assert_eq!(b.cmd("$J=G91 X20 F600", 0.1), "error:15\r\n");
    assert_eq!(b.cmd("$J=G91 X-10", 0.1), "error:22\r\n");
    assert_eq!(b.cmd("$J=G91 X-10 M3 F100", 0.1), "error:16\r\n");
    // Jog modes are local: the parser stays in G90.
    assert_eq!(
        b.cmd("$G", 0.1),
        "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]\r\nok\r\n"
    );
    // Cancel mid-jog: decelerate and stop short, then Idle.
    assert_eq!(b.cmd("$J=G91 X-100 F3000", 0.1), "ok\r\n");
    b.run_s(1.0);
    b.send("\u{85}");
    b.run_s(0.3);
    assert_eq!(b.fw.state(), State::Idle);
    assert!(close(b.fw.mpos_mm()[0] as f64, -12.0 - 50.0, 2.0 * STEP));
    assert_eq!(b.fw.planner_len(), 0);
    // The next absolute move starts from where the jog stopped.
    assert_eq!(b.cmd("G0 X-70", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 5.0), "ok\r\n");
    assert_eq!(b.fw.mpos_mm()[0], -70.0);
    // Jog in alarm: error:8.
    b.fw.raise_alarm(2);
    b.send("\x18");
    b.out();
    assert_eq!(b.fw.state(), State::Alarm);
    assert_eq!(b.cmd("$J=G91 X-1 F100", 0.1), "error:8\r\n");
}

#[test]
fn settings_listing_and_writes() {
    let mut b = Bench::free();
    b.out();
    let r = b.cmd("$$", 0.1);
    let lines: Vec<&str> = r.split("\r\n").collect();
    assert_eq!(lines.len(), 44, "{r}");
    assert_eq!(
        &lines[..8],
        ["$0=10", "$1=25", "$2=0", "$3=0", "$4=0", "$5=0", "$6=0", "$10=1"]
    );
    for want in [
        "$11=0.010",
        "$12=0.002",
        "$20=0",
        "$22=0",
        "$23=0",
        "$24=100.000",
        "$25=2000.000",
        "$26=250",
        "$27=2.000",
        "$30=1000",
        "$31=0",
        "$32=0",
        "$100=80.000",
        "$104=80.000",
        "$110=3000.000",
        "$124=200.000",
        "$130=600.000",
        "$131=400.000",
        "$132=100.000",
        "$133=600.000",
        "$134=400.000",
    ] {
        assert!(lines.contains(&want), "{want} missing");
    }
    assert_eq!(lines[42], "ok");
    assert_eq!(b.cmd("$110=2000", 0.1), "ok\r\n");
    assert!(b.cmd("$$", 0.1).contains("$110=2000.000\r\n"));
    assert_eq!(b.fw.settings().axes[0].max_rate_mm_per_min, 2000.0);
    assert_eq!(b.cmd("$100=-1", 0.1), "error:4\r\n");
    assert_eq!(b.cmd("$20=1", 0.1), "error:10\r\n");
    assert_eq!(b.cmd("$999=1", 0.1), "error:3\r\n");
    assert_eq!(b.cmd("$100", 0.1), "error:3\r\n");
    assert_eq!(b.cmd("$100=", 0.1), "error:2\r\n");
    assert_eq!(b.cmd("$100=5x", 0.1), "error:3\r\n");
    assert_eq!(b.cmd("$GX", 0.1), "error:3\r\n");
    assert_eq!(
        b.cmd("$I", 0.1),
        "[VER:1.1h.20190830:nbuv]\r\n[OPT:V,15,128]\r\n[AXS:5:XYZAB]\r\nok\r\n"
    );
    assert!(b.cmd("$", 0.1).starts_with("[HLP:$$ $# $G $I $N"));
    // Settings writes are refused while moving.
    b.send("G1 X-50 F3000\n");
    b.out();
    assert_eq!(b.cmd("$$", 0.0), "error:8\r\n");
    b.send("!");
    b.run_s(0.5);
    assert_eq!(b.cmd("$110=100", 0.0), "error:8\r\n");
}

#[test]
fn full_rx_buffer_drops_bytes_but_realtime_still_acts() {
    let mut b = Bench::free();
    b.out();
    for _ in 0..200 {
        b.fw.receive_byte(b'(');
    }
    assert_eq!(b.fw.rx_dropped(), 72);
    b.fw.receive_byte(b'?');
    b.fw.tick(b.t_us);
    assert!(b.out().starts_with("<Idle|"));
}

#[test]
fn planner_full_delays_the_reply() {
    let mut b = Bench::free();
    b.out();
    // No time passes: the first block executes but stays in the planner.
    let mut oks = 0;
    for k in 1..=20 {
        b.send(&format!("G1 X-{k} F6000\n"));
        oks += b.out().matches("ok").count();
    }
    assert_eq!(oks, 15, "15 free planner blocks");
    assert_eq!(b.fw.planner_len(), 15);
    b.run_s(5.0);
    oks += b.out().matches("ok").count();
    assert_eq!(oks, 20);
    assert_eq!(b.fw.mpos_mm()[0], -20.0);
}

#[test]
fn injected_reply_error_replaces_the_line() {
    let mut b = Bench::free();
    b.out();
    b.fw.feed(b"G0 X-5");
    b.fw.inject_reply_error(2);
    b.send("\n");
    b.run_s(1.0);
    assert_eq!(b.out(), "error:2\r\n");
    assert_eq!(b.fw.mpos_mm()[0], 0.0);
    assert_eq!(b.cmd("G0 X-5", 0.1), "ok\r\n");
}

#[test]
fn injected_alarm_and_power_on_reset() {
    let mut b = homed_bench();
    b.fw.raise_alarm(3);
    assert_eq!(b.out(), format!("ALARM:3\r\n{BANNER_TEXT}{UNLOCK}"));
    assert!(!b.fw.homed());
    let mut b = homed_bench();
    b.fw.power_on_reset();
    assert_eq!(b.out(), format!("{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.fw.mpos_mm(), [0.0; 5]);
    assert!(!b.fw.homed());
}

#[test]
fn assume_homed_matches_a_real_homing_cycle() {
    let mut homed = homed_bench();
    let rig = SimRig::new(&DEFAULT_PROFILE);
    let mut fw = SimFirmware::new(rig.pins(), DEFAULT_PROFILE);
    fw.assume_homed();
    assert_eq!(fw.mpos_mm(), homed.fw.mpos_mm());
    assert!(fw.homed());
    assert_eq!(fw.state(), State::Idle);
    homed.out();
}

#[test]
fn machine_zero_is_the_home_switch_trigger_point() {
    // After homing towards positive, MPos 0 is exactly where the home switch
    // trips: soft limits allow a target of 0, but reaching it raises a hard
    // limit alarm (as on a real machine). Hosts keep their envelope inside.
    let mut b = homed_bench();
    assert_eq!(b.cmd("G0 X-0.0125", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 5.0), "ok\r\n");
    assert_eq!(b.fw.state(), State::Idle);
    b.send("G0 X0\n");
    b.run_s(0.5);
    assert_eq!(b.out(), "ok\r\nALARM:1\r\n[MSG:Reset to continue]\r\n");
    assert!(!b.fw.homed());
}

/// Deterministic pseudo-random bytes (xorshift64*).
fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 56) as u8
        })
        .collect()
}

#[test]
fn arbitrary_input_never_panics_and_output_stays_line_structured() {
    // Random bytes biased towards G-code characters, including real-time
    // bytes and huge numbers; the firmware must keep answering.
    let alphabet = b"GXYZABFSPMJH$=.-0123456789 \n\n\n?!~\x18\x85()%;";
    for seed in 1..=40u64 {
        let mut p = DEFAULT_PROFILE;
        if seed % 2 == 0 {
            p.homing = false;
            p.soft_limits = false;
        }
        let mut b = Bench::new(p);
        b.dt_us = 20_000;
        let raw = noise(seed, 3000);
        let mut out = String::new();
        for chunk in raw.chunks(37) {
            let bytes: Vec<u8> = chunk
                .iter()
                .map(|&r| {
                    if r < 8 {
                        r.wrapping_mul(37)
                    } else {
                        alphabet[r as usize % alphabet.len()]
                    }
                })
                .collect();
            b.fw.feed(&bytes);
            b.run_s(0.2);
            out.push_str(&b.out());
        }
        b.fw.feed(b"\x18");
        b.run_s(0.01);
        out.push_str(&b.out());
        assert!(
            out.ends_with("]\r\n") || out.ends_with("['$' for help]\r\n"),
            "seed {seed}: {:?}",
            &out[out.len().saturating_sub(80)..]
        );
        for line in out.split("\r\n").filter(|l| !l.is_empty()) {
            let known = line == "ok"
                || line.starts_with("error:")
                || line.starts_with("ALARM:")
                || line.starts_with('<') && line.ends_with('>')
                || line.starts_with('[') && line.ends_with(']')
                || line.starts_with('$')
                || line == "Grbl 1.1h ['$' for help]";
            assert!(known, "seed {seed}: unexpected line {line:?}");
        }
    }
}

#[test]
fn three_axis_board_reports_like_stock_grbl() {
    let rig = SimRig::new(&DEFAULT_PROFILE);
    let fw = SimFirmware::with_axes(rig.pins(), DEFAULT_PROFILE, 3);
    let mut b = Bench {
        fw,
        rig,
        t_us: 0,
        dt_us: 5000,
    };
    assert_eq!(b.out(), format!("{BANNER_TEXT}{UNLOCK}"));
    assert_eq!(b.fw.axis_count(), 3);
    let r = b.cmd("$$", 0.1);
    let lines: Vec<&str> = r.split("\r\n").filter(|l| !l.is_empty()).collect();
    assert_eq!(lines.len(), 22 + 12 + 1);
    assert!(lines.contains(&"$132=100.000"));
    assert!(!r.contains("$103="));
    assert_eq!(
        b.cmd("$I", 0.1),
        "[VER:1.1h.20190830:nbuv]\r\n[OPT:V,15,128]\r\nok\r\n"
    );
    assert_eq!(b.cmd("$103=10", 0.1), "error:3\r\n");
    assert_eq!(b.cmd("$H", 60.0), "ok\r\n");
    assert_eq!(b.fw.mpos_mm(), [-2.0, -2.0, -2.0, 0.0, 0.0]);
    assert_eq!(b.cmd("G0 A-1", 0.1), "error:20\r\n");
    assert_eq!(b.cmd("$J=G91 B-1 F100", 0.1), "error:20\r\n");
    assert_eq!(
        b.status(),
        "<Idle|MPos:-2.000,-2.000,-2.000|FS:0,0|WCO:0.000,0.000,0.000>\r\n"
    );
    // The A and B carriages never moved.
    let mid = (600.0 + RAIL_MARGIN_MM) / 2.0;
    assert!(close(b.rail_mm(3), mid, 1e-9));
}

#[test]
fn hold_with_queued_blocks_resumes_them_all() {
    let mut b = Bench::free();
    b.out();
    b.send("G1 X-20 F3000\nG1 Y-20\nG1 A-20\n");
    assert_eq!(b.out(), "ok\r\nok\r\nok\r\n");
    b.run_s(0.3);
    b.send("!");
    assert_eq!(b.fw.state(), State::Hold1);
    // Resume is ignored until the hold is complete (Hold:0).
    b.send("~");
    assert_eq!(b.fw.state(), State::Hold1);
    b.run_s(0.5);
    assert_eq!(b.fw.state(), State::Hold0);
    let held = b.fw.mpos_mm();
    b.run_s(1.0);
    assert_eq!(b.fw.mpos_mm(), held);
    assert_eq!(b.fw.planner_len(), 3);
    b.send("~");
    b.run_s(3.0);
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.fw.mpos_mm(), [-20.0, -20.0, 0.0, -20.0, 0.0]);
}

#[test]
fn check_mode_parses_without_moving() {
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    assert_eq!(b.cmd("$C", 0.1), "error:8\r\n", "not from Alarm");
    assert_eq!(b.cmd("$X", 0.1), "[MSG:Caution: Unlocked]\r\nok\r\n");
    assert_eq!(b.cmd("$C", 0.1), "[MSG:Enabled]\r\nok\r\n");
    assert!(b.status().starts_with("<Check|"));
    let x0 = b.rail_mm(0);
    assert_eq!(b.cmd("G1 X-10 F100 M3 S1000", 0.1), "ok\r\n");
    assert_eq!(b.cmd("G4 P5", 0.1), "ok\r\n", "dwell skipped");
    assert_eq!(b.cmd("G2 X1", 0.1), "error:20\r\n");
    assert_eq!(b.cmd("$H", 0.1), "error:8\r\n");
    b.run_s(1.0);
    assert_eq!(b.rail_mm(0), x0);
    assert_eq!(b.rig.led_duty(), 0.0);
    assert_eq!(
        b.cmd("$C", 0.1),
        format!("[MSG:Disabled]\r\nok\r\n{BANNER_TEXT}")
    );
    assert_eq!(b.fw.state(), State::Idle);
    assert_eq!(b.fw.mpos_mm(), [0.0; 5]);
    assert_eq!(
        b.cmd("$G", 0.1),
        "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]\r\nok\r\n"
    );
    // Soft limits still alarm in check mode.
    let mut b = homed_bench();
    assert_eq!(b.cmd("$C", 0.1), "[MSG:Enabled]\r\nok\r\n");
    assert_eq!(
        b.cmd("G0 X5", 0.1),
        "ALARM:2\r\n[MSG:Reset to continue]\r\n"
    );
    b.send("\x18");
    assert_eq!(b.out(), format!("ok\r\n{BANNER_TEXT}{UNLOCK}"));
}

#[test]
fn offsets_startup_lines_and_help_texts() {
    let mut b = Bench::free();
    b.out();
    let z = "0.000,0.000,0.000,0.000,0.000";
    let mut want = String::new();
    for n in [
        "G54", "G55", "G56", "G57", "G58", "G59", "G28", "G30", "G92",
    ] {
        want.push_str(&format!("[{n}:{z}]\r\n"));
    }
    want.push_str(&format!("[TLO:0.000]\r\n[PRB:{z}:0]\r\nok\r\n"));
    assert_eq!(b.cmd("$#", 0.1), want);
    assert_eq!(b.cmd("$N", 0.1), "$N0=\r\n$N1=\r\nok\r\n");
    assert_eq!(
        b.cmd("$", 0.1),
        "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]\r\nok\r\n"
    );
}

/// GRBL 1.1h is silent during `$H`: a `?` sent mid-cycle is answered only
/// after the cycle's `ok`.
#[test]
fn homing_is_silent_until_ok() {
    let mut b = Bench::new(DEFAULT_PROFILE);
    b.out();
    b.dt_us = 5000;
    b.send("$H\n");
    let mut text = String::new();
    for _ in 0..20 {
        b.send("?");
        b.run_s(0.5);
        text.push_str(&b.out());
    }
    assert_eq!(text, "", "nothing during the first 10 s of homing");
    let end = b.t_us + 120_000_000;
    while !text.contains("ok\r\n") && b.t_us < end {
        b.run_s(0.01);
        text.push_str(&b.out());
    }
    let ok_at = text.find("ok\r\n").expect("homing ends with ok");
    let report_at = text
        .find("<Idle|")
        .expect("the pending ? is answered after ok");
    assert!(ok_at < report_at, "{text:?}");
}

/// Work offsets as GRBL 1.1h: G10 L20 / L2 set G54 (kept through a reset),
/// G92 / G92.1 (cleared by a reset), WCO in the next report, WPos with $10=0.
#[test]
fn work_offsets_g10_g92() {
    let mut b = Bench::free();
    b.out();
    b.dt_us = 5000;
    assert_eq!(b.cmd("G0 X-10 Y-20", 10.0), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 10.0), "ok\r\n");
    assert_eq!(b.cmd("G10 L20 P1 X0 Y0 Z0", 0.1), "ok\r\n");
    let st = b.status();
    assert!(
        st.contains("|WCO:-10.000,-20.000,0.000,0.000,0.000"),
        "{st}"
    );
    // Absolute targets are now work coordinates: X5 is machine -5.
    assert_eq!(b.cmd("G0 X5", 10.0), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 10.0), "ok\r\n");
    assert!(b.status().starts_with("<Idle|MPos:-5.000,-20.000,"));
    // G53 ignores the offsets.
    assert_eq!(b.cmd("G53 G0 X-10", 10.0), "ok\r\n");
    assert_eq!(b.cmd("G4 P0", 10.0), "ok\r\n");
    // G92: the current point (machine -10, -20) gets work X1 Y2.
    assert_eq!(b.cmd("G92 X1 Y2", 0.1), "ok\r\n");
    let off = b.cmd("$#", 0.1);
    assert!(
        off.contains("[G54:-10.000,-20.000,0.000,0.000,0.000]"),
        "{off}"
    );
    assert!(
        off.contains("[G92:-1.000,-2.000,0.000,0.000,0.000]"),
        "{off}"
    );
    let st = b.status();
    assert!(st.contains("|WCO:-11.000,-22.000,"), "{st}");
    // WPos report with $10=0.
    assert_eq!(b.cmd("$10=0", 0.1), "ok\r\n");
    for _ in 0..12 {
        b.status();
    }
    assert!(b.status().starts_with("<Idle|WPos:1.000,2.000,"));
    assert_eq!(b.cmd("$10=1", 0.1), "ok\r\n");
    // G10 L2 sets the offset itself.
    assert_eq!(b.cmd("G10 L2 P1 X-3", 0.1), "ok\r\n");
    assert!(b.cmd("$#", 0.1).contains("[G54:-3.000,-20.000,"));
    // Errors: no axis words, missing L/P, unsupported L, bad P.
    assert_eq!(b.cmd("G92", 0.1), "error:26\r\n");
    assert_eq!(b.cmd("G10 P1 X0", 0.1), "error:28\r\n");
    assert_eq!(b.cmd("G10 L3 P1 X0", 0.1), "error:20\r\n");
    assert_eq!(b.cmd("G10 L2 P7 X0", 0.1), "error:29\r\n");
    assert_eq!(b.cmd("G92 G0 X1", 0.1), "error:24\r\n");
    // A soft reset clears G92 (GRBL 1.1h gc_init), keeps G54 (EEPROM).
    b.send("\x18");
    b.run_s(0.01);
    b.out();
    let off = b.cmd("$#", 0.1);
    assert!(off.contains("[G54:-3.000,-20.000,"), "{off}");
    assert!(off.contains("[G92:0.000,0.000,0.000,0.000,0.000]"), "{off}");
    assert_eq!(b.cmd("G92.1", 0.1), "ok\r\n");
}

/// Differences from the differential test against GRBL 1.1h, now fixed.
#[test]
fn stock_answers_from_the_differential_test() {
    let mut b = Bench::free();
    b.out();
    b.dt_us = 5000;
    // $G: the feed in mm/min even in G20 ($13=0).
    assert_eq!(b.cmd("G20 G1 F10", 0.1), "ok\r\n");
    let gc = b.cmd("$G", 0.1);
    assert!(gc.contains(" G20 ") && gc.contains(" F254 "), "{gc}");
    assert_eq!(b.cmd("G21", 0.1), "ok\r\n");
    // $RST and $SLP: error:3.
    assert_eq!(b.cmd("$RST=#", 0.1), "error:3\r\n");
    assert_eq!(b.cmd("$SLP", 0.1), "error:3\r\n");
    // M3: the next report carries the accessory state.
    for _ in 0..3 {
        b.status();
    }
    assert_eq!(b.cmd("M3 S500", 1.0), "ok\r\n");
    let st = b.status();
    assert!(st.contains("|A:S"), "{st}");
    assert_eq!(b.cmd("M5", 1.0), "ok\r\n");
    // $# while moving: error:8.
    b.send("G0 X-50\n");
    b.run_s(0.1);
    b.out();
    assert_eq!(b.cmd("$#", 0.1), "error:8\r\n");
}
