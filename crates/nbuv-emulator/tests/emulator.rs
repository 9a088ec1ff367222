//! The emulator over a real pseudo-terminal: what a host sees, including
//! under each injected fault. Expected texts are GRBL 1.1h's, written out.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::Path;
use std::time::{Duration, Instant};

use nbuv_emulator::pty::{wait_readable, Readiness};
use nbuv_emulator::{Emulator, EmulatorConfig, EmulatorHandle, Fault};
use nbuv_firmware::{State, DEFAULT_PROFILE};

/// Linux's errno for a read on a pty slave whose master has gone.
const EIO: i32 = nix::errno::Errno::EIO as i32;

const BANNER: &str = "\r\nGrbl 1.1h ['$' for help]\r\n";
const UNLOCK: &str = "[MSG:'$H'|'$X' to unlock]\r\n";

/// A host-side port: plain std File on the pty slave, non-blocking reads
/// with poll.
struct Port {
    f: File,
}

/// What a read ended with.
#[derive(Debug, PartialEq)]
enum ReadEnd {
    Data,
    Eof,
    Error(std::io::ErrorKind, Option<i32>),
}

impl Port {
    fn open(path: &Path) -> Port {
        let f = File::options().read(true).write(true).open(path).unwrap();
        Port { f }
    }
    fn send(&mut self, s: &str) {
        self.f.write_all(s.as_bytes()).unwrap();
    }
    /// Read for up to `timeout`, stopping early once `until` appears.
    fn read_until(&mut self, until: &str, timeout: Duration) -> (String, ReadEnd) {
        let end = Instant::now() + timeout;
        let mut got = Vec::new();
        loop {
            let now = Instant::now();
            if now >= end {
                return (String::from_utf8_lossy(&got).into_owned(), ReadEnd::Data);
            }
            let wait = (end - now).clamp(Duration::from_millis(1), Duration::from_millis(20));
            if wait_readable(self.f.as_fd(), wait).unwrap() == Readiness::Idle {
                continue;
            }
            let mut buf = [0u8; 256];
            match self.f.read(&mut buf) {
                Ok(0) => return (String::from_utf8_lossy(&got).into_owned(), ReadEnd::Eof),
                Ok(n) => {
                    got.extend_from_slice(&buf[..n]);
                    if !until.is_empty() && String::from_utf8_lossy(&got).contains(until) {
                        return (String::from_utf8_lossy(&got).into_owned(), ReadEnd::Data);
                    }
                }
                Err(e) => {
                    return (
                        String::from_utf8_lossy(&got).into_owned(),
                        ReadEnd::Error(e.kind(), e.raw_os_error()),
                    )
                }
            }
        }
    }
    fn expect(&mut self, want: &str) {
        let (got, _) = self.read_until(want, Duration::from_secs(5));
        assert!(got.ends_with(want), "wanted {want:?}, got {got:?}");
    }
    fn cmd(&mut self, line: &str) -> String {
        self.send(line);
        self.send("\n");
        let (got, _) = self.read_until_reply(Duration::from_secs(5));
        got
    }
    fn read_until_reply(&mut self, timeout: Duration) -> (String, ReadEnd) {
        let end = Instant::now() + timeout;
        let mut all = String::new();
        while Instant::now() < end {
            let (s, e) = self.read_until("\r\n", end - Instant::now());
            all.push_str(&s);
            if e != ReadEnd::Data || all.contains("ok\r\n") || all.contains("error:") {
                return (all, e);
            }
        }
        (all, ReadEnd::Data)
    }
}

fn spawn(start_homed: bool, faults: Vec<Fault>) -> (EmulatorHandle, Port) {
    let emu = Emulator::spawn(EmulatorConfig {
        profile: DEFAULT_PROFILE,
        time_scale: 50.0,
        link: None,
        faults,
        start_homed,
        transcript: None,
    })
    .unwrap();
    let mut port = Port::open(emu.port_path());
    if start_homed {
        port.expect(BANNER);
    } else {
        port.expect(&format!("{BANNER}{UNLOCK}"));
    }
    (emu, port)
}

fn wait_for(emu: &EmulatorHandle, what: impl Fn(&nbuv_emulator::Snapshot) -> bool) {
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        if what(&emu.snapshot()) {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("condition not reached: {:?}", emu.snapshot());
}

#[test]
fn home_move_light_and_status_over_the_pty() {
    let (emu, mut port) = spawn(false, vec![]);
    assert_eq!(port.cmd("G0 X-10"), "error:9\r\n");
    assert_eq!(port.cmd("$H"), "ok\r\n");
    let s = emu.snapshot();
    assert!(s.homed);
    assert_eq!(s.mpos_mm, [-2.0; 5]);
    assert_eq!(port.cmd("G0 X-100 Y-50 A-300 B-20"), "ok\r\n");
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    assert_eq!(port.cmd("M3 S250"), "ok\r\n");
    port.send("?");
    let (st, _) = port.read_until(">\r\n", Duration::from_secs(2));
    assert!(
        st.starts_with("<Idle|MPos:-100.000,-50.000,-2.000,-300.000,-20.000|FS:0,250"),
        "{st}"
    );
    let s = emu.snapshot();
    assert_eq!(s.state, State::Idle);
    assert_eq!(s.mpos_mm, [-100.0, -50.0, -2.0, -300.0, -20.0]);
    assert!((s.led_duty - 0.25).abs() < 1e-4);
    // Physical carriage: machine 0 is the max switch at travel + 1 mm.
    assert!((s.rail_mm[0] - (600.0 + 1.0 - 100.0)).abs() < 1.0 / 80.0 + 1e-9);
    assert_eq!(s.lines_received, 5);
    assert_eq!(port.cmd("$J=G91 X10 F6000"), "ok\r\n");
    wait_for(&emu, |s| s.state == State::Idle && s.mpos_mm[0] == -90.0);
    assert_eq!(port.cmd("$$").lines().count(), 43);
    emu.stop();
}

#[test]
fn link_is_created_and_removed() {
    let link = std::env::temp_dir().join(format!("nbuv-emu-test-{}", std::process::id()));
    let emu = Emulator::spawn(EmulatorConfig {
        link: Some(link.clone()),
        time_scale: 50.0,
        ..EmulatorConfig::default()
    })
    .unwrap();
    assert_eq!(emu.port_path(), link.as_path());
    assert!(std::fs::read_link(&link).unwrap().starts_with("/dev/pts"));
    let mut port = Port::open(&link);
    port.expect(&format!("{BANNER}{UNLOCK}"));
    emu.stop();
    assert!(std::fs::symlink_metadata(&link).is_err(), "link removed");
    // A regular file in the link's place is not clobbered.
    std::fs::write(&link, b"keep").unwrap();
    let err = Emulator::spawn(EmulatorConfig {
        link: Some(link.clone()),
        ..EmulatorConfig::default()
    })
    .unwrap_err();
    assert!(err.to_string().contains("not a symlink"), "{err}");
    assert_eq!(std::fs::read(&link).unwrap(), b"keep");
    std::fs::remove_file(&link).unwrap();
    assert!(Emulator::spawn(EmulatorConfig {
        time_scale: 0.0,
        ..EmulatorConfig::default()
    })
    .is_err());
}

#[test]
fn reset_at_line_shows_a_banner_mid_stream_and_loses_position() {
    let (emu, mut port) = spawn(true, vec![Fault::ResetAtLine(3)]);
    assert_eq!(port.cmd("G0 X-10"), "ok\r\n");
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    port.send("G0 X-20\n");
    let (got, _) = port.read_until(UNLOCK, Duration::from_secs(2));
    assert_eq!(got, format!("{BANNER}{UNLOCK}"), "no ok for line 3");
    let s = emu.snapshot();
    assert!(!s.homed);
    assert_eq!(s.state, State::Alarm);
    assert_eq!(s.mpos_mm[0], 0.0);
    assert!(
        (s.rail_mm[0] - (601.0 - 10.0)).abs() < 1e-6,
        "carriage stays"
    );
}

#[test]
fn reset_after_a_time() {
    let (_emu, mut port) = spawn(true, vec![Fault::ResetAfter(Duration::from_millis(300))]);
    let t0 = Instant::now();
    let (got, _) = port.read_until(UNLOCK, Duration::from_secs(3));
    assert_eq!(got, format!("{BANNER}{UNLOCK}"));
    assert!(t0.elapsed() >= Duration::from_millis(200));
}

#[test]
fn dropped_bytes_give_an_error_or_a_missing_reply() {
    // "G0 X-10\n": dropping byte 3 ('X') leaves "G0-10": error:1.
    let (emu, mut port) = spawn(
        true,
        vec![Fault::DropBytes {
            after_byte: 3,
            count: 1,
        }],
    );
    assert_eq!(port.cmd("G0 X-10"), "error:1\r\n");
    assert_eq!(emu.snapshot().mpos_mm[0], -2.0);
    // Dropping a line end merges two lines: one reply for two lines.
    let (emu, mut port) = spawn(
        true,
        vec![Fault::DropBytes {
            after_byte: 7,
            count: 1,
        }],
    );
    port.send("G0 X-10\n");
    let (got, _) = port.read_until("ok", Duration::from_millis(300));
    assert_eq!(got, "", "no reply for the first line");
    port.send("G4 P0\n");
    let (got, _) = port.read_until_reply(Duration::from_secs(2));
    assert_eq!(got, "ok\r\n");
    let (more, _) = port.read_until("ok", Duration::from_millis(300));
    assert_eq!(more, "", "only one ok for two lines");
    assert_eq!(emu.snapshot().lines_received, 1);
}

#[test]
fn garbled_bytes_give_errors() {
    // Byte 0 'G' ^ 0x08 = 'O': unsupported word, error:20.
    let (emu, mut port) = spawn(
        true,
        vec![Fault::GarbleBytes {
            after_byte: 0,
            count: 1,
        }],
    );
    assert_eq!(port.cmd("G0 X-10"), "error:20\r\n");
    assert_eq!(emu.snapshot().mpos_mm[0], -2.0);
    // Byte 2 of "G0 X-5": ' ' ^ 0x08 = '(' opens a comment: ok and no motion!
    let (emu, mut port) = spawn(
        true,
        vec![Fault::GarbleBytes {
            after_byte: 2,
            count: 1,
        }],
    );
    assert_eq!(port.cmd("G0 X-5"), "ok\r\n");
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    assert_eq!(emu.snapshot().mpos_mm[0], -2.0);
    // Byte 4 of "G0 X.5": '.' ^ 0x08 = '&': error:2 (X without a number).
    let (_emu, mut port) = spawn(
        true,
        vec![Fault::GarbleBytes {
            after_byte: 4,
            count: 1,
        }],
    );
    assert_eq!(port.cmd("G0 X.5"), "error:2\r\n");
}

#[test]
fn injected_alarm_stops_and_locks() {
    let (emu, mut port) = spawn(true, vec![Fault::AlarmAtLine { line: 2, code: 1 }]);
    assert_eq!(port.cmd("G1 X-200 F3000"), "ok\r\n");
    port.send("G0 X-10\n");
    let want = "ALARM:1\r\n[MSG:Reset to continue]\r\n";
    let (got, _) = port.read_until(want, Duration::from_secs(2));
    assert_eq!(got, want);
    let s = emu.snapshot();
    assert_eq!(s.state, State::Alarm);
    assert!(!s.homed);
    let x = s.mpos_mm[0];
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(emu.snapshot().mpos_mm[0], x, "nothing moves");
    // Locked: no reply to lines; a reset gives the banner and the unlock message.
    port.send("$X\n");
    let (got, _) = port.read_until("ok", Duration::from_millis(200));
    assert_eq!(got, "");
    port.send("\x18");
    port.expect(&format!("{BANNER}{UNLOCK}"));
    assert_eq!(port.cmd("$X"), "[MSG:Caution: Unlocked]\r\nok\r\n");
}

#[test]
fn spurious_error_replaces_the_reply() {
    let (emu, mut port) = spawn(true, vec![Fault::SpuriousErrorAtLine { line: 2, code: 2 }]);
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    assert_eq!(port.cmd("G0 X-10"), "error:2\r\n");
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    assert_eq!(emu.snapshot().mpos_mm[0], -2.0, "line 2 not executed");
    // Injected at run time.
    emu.inject(Fault::SpuriousErrorAtLine { line: 4, code: 33 });
    assert_eq!(port.cmd("G0 X-10"), "error:33\r\n");
}

#[test]
fn stall_withholds_every_reply_for_its_duration() {
    let stall = Duration::from_millis(400);
    let (emu, mut port) = spawn(
        true,
        vec![Fault::StallAtLine {
            line: 2,
            duration: stall,
        }],
    );
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    let t0 = Instant::now();
    port.send("G0 X-10\n?");
    let (got, _) = port.read_until("ok", Duration::from_millis(300));
    assert_eq!(got, "", "silent while stalled, not even a status report");
    let (got, _) = port.read_until(">\r\n", Duration::from_secs(2));
    assert!(t0.elapsed() >= stall);
    assert!(got.starts_with("ok\r\n<"), "{got}");
    wait_for(&emu, |s| s.mpos_mm[0] == -10.0);
}

#[test]
fn disconnect_closes_the_port() {
    let (emu, mut port) = spawn(true, vec![Fault::DisconnectAtLine(2)]);
    assert_eq!(port.cmd("G4 P0"), "ok\r\n");
    port.send("G0 X-10\n");
    let (got, end) = port.read_until("ok", Duration::from_secs(2));
    assert_eq!(got, "");
    // Linux reports EIO on a pty slave whose master has gone.
    assert!(
        matches!(end, ReadEnd::Eof | ReadEnd::Error(_, Some(EIO))),
        "{end:?}"
    );
    wait_for(&emu, |s| !s.connected);
}

#[test]
fn limit_trigger_raises_a_hard_limit_alarm() {
    let (emu, mut port) = spawn(true, vec![Fault::TriggerLimitAtLine { line: 2, axis: 3 }]);
    assert_eq!(port.cmd("G1 A-500 F3000"), "ok\r\n");
    port.send("G4 P0\n");
    let want = "ALARM:1\r\n[MSG:Reset to continue]\r\n";
    let (got, _) = port.read_until(want, Duration::from_secs(2));
    assert_eq!(got, want);
    let s = emu.snapshot();
    assert_eq!(s.state, State::Alarm);
    assert!(!s.homed);
    assert!(s.mpos_mm[3] > -500.0, "stopped before the target");
    // Stock 1.1h does not answer `?` in the critical-event lock.
    port.send("?");
    let (st, _) = port.read_until(">\r\n", Duration::from_millis(200));
    assert_eq!(st, "");
    port.send("\x18");
    port.expect(&format!("{BANNER}{UNLOCK}"));
    port.send("?");
    let (st, _) = port.read_until(">\r\n", Duration::from_secs(2));
    assert!(st.starts_with("<Alarm|"), "{st}");
}

#[test]
fn three_axis_emulator_looks_like_a_stock_board() {
    let emu = Emulator::spawn_with_axes(
        EmulatorConfig {
            time_scale: 50.0,
            start_homed: true,
            ..EmulatorConfig::default()
        },
        3,
    )
    .unwrap();
    let mut port = Port::open(emu.port_path());
    port.expect(BANNER);
    port.send("?");
    let (st, _) = port.read_until(">\r\n", Duration::from_secs(2));
    assert_eq!(
        st,
        "<Idle|MPos:-2.000,-2.000,-2.000|FS:0,0|WCO:0.000,0.000,0.000>\r\n"
    );
    assert_eq!(port.cmd("G0 A-5"), "error:20\r\n");
    assert!(Emulator::spawn_with_axes(EmulatorConfig::default(), 6).is_err());
}
