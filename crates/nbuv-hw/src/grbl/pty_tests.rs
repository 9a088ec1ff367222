//! The serial path over a real pseudo-terminal: the scripted fake
//! controller answers on the master side of a raw pty pair
//! ([`nbuv_emulator::pty`]), and
//! [`GrblPlotter::open`] opens the slave by its path like any tty.

use std::fs::File;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use nbuv_emulator::pty::{wait_readable, Readiness};

use super::fake::{FakeFaults, FakeGrbl, FakeHandle};
use super::*;
use crate::{Envelope, ErrorKind, Light, Plotter, Target};

/// A raw pty pair (the emulator crate's opener) whose master the test
/// takes; the slave is held open.
struct Pty {
    master: Option<File>,
    _slave: File,
    path: String,
}

fn openpty() -> Pty {
    let p = nbuv_emulator::pty::Pty::open().expect("openpty");
    let path = p.path_str();
    Pty {
        master: Some(p.master),
        _slave: p.slave,
        path,
    }
}

/// Serve the fake on `master` until `stop` is set or the pty fails.
fn serve(mut master: File, mut fake: FakeGrbl, stop: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while !stop.load(Ordering::SeqCst) {
            let ready = wait_readable(std::os::fd::AsFd::as_fd(&master), Duration::from_millis(2));
            if matches!(ready, Ok(Readiness::Readable)) {
                let n = match master.read(&mut buf) {
                    Ok(n) if n > 0 => n,
                    _ => break,
                };
                if Transport::write_all(&mut fake, &buf[..n]).is_err() {
                    break;
                }
            }
            loop {
                match Transport::read(&mut fake, &mut buf, Duration::ZERO) {
                    Ok(0) => break,
                    Ok(n) => {
                        if master.write_all(&buf[..n]).is_err() {
                            return;
                        }
                    }
                    Err(_) => return,
                }
            }
        }
        drop(master);
    })
}

fn options() -> GrblOptions {
    GrblOptions {
        banner_timeout: Duration::from_millis(300),
        reset_banner_timeout: Duration::from_millis(500),
        status_timeout: Duration::from_millis(500),
        progress_timeout: Duration::from_secs(2),
        hold_timeout: Duration::from_millis(500),
        light: Some(LightChannel {
            controller: 0,
            s_max: None,
        }),
        ..GrblOptions::default()
    }
}

fn start(faults: FakeFaults) -> (Pty, FakeHandle, Arc<AtomicBool>, JoinHandle<()>) {
    let mut pty = openpty();
    let (fake, h) = FakeGrbl::new("XYZAB", faults);
    let stop = Arc::new(AtomicBool::new(false));
    let j = serve(pty.master.take().unwrap(), fake, Arc::clone(&stop));
    (pty, h, stop, j)
}

#[test]
fn grbl_plotter_opens_a_pty_path_homes_moves_and_lights() {
    let (pty, h, stop, j) = start(FakeFaults {
        no_banner_until_reset: true,
        ..Default::default()
    });
    let env = Envelope::new([0.0; 4], [300.0, 200.0, 300.0, 200.0]).unwrap();
    let port = PortSpec {
        path: pty.path.clone(),
        baud: 115_200,
        profile: None,
    };
    let mut p = GrblPlotter::open(&[port], AxisMap::single_controller(), env, options()).unwrap();
    assert_eq!(h.state().resets, 1, "soft reset after no banner");
    assert_eq!(
        p.move_to(&Target::camera([1.0, 1.0])).unwrap_err().kind(),
        ErrorKind::NotHomed
    );
    p.home().unwrap();
    h.state().polls_per_move = 2;
    let pos = p
        .move_to(&Target::both([12.0, 34.0], [56.0, 78.0]))
        .unwrap();
    assert_eq!(pos.camera_xy_mm, [12.0, 34.0]);
    assert_eq!(pos.light_xy_mm, [56.0, 78.0]);
    let mut light = p.light().unwrap();
    light.set_duty(1.0).unwrap();
    assert_eq!(h.state().spindle, 1000.0);
    light.off().unwrap();
    assert_eq!(h.state().spindle, 0.0);
    stop.store(true, Ordering::SeqCst);
    j.join().unwrap();
}

#[test]
fn closing_the_pty_master_is_a_disconnect() {
    let (pty, _h, stop, j) = start(FakeFaults::default());
    let env = Envelope::new([0.0; 4], [300.0; 4]).unwrap();
    let port = PortSpec {
        path: pty.path.clone(),
        baud: 115_200,
        profile: None,
    };
    let mut p = GrblPlotter::open(&[port], AxisMap::single_controller(), env, options()).unwrap();
    p.home().unwrap();
    // The controller vanishes: the responder thread closes the master.
    stop.store(true, Ordering::SeqCst);
    j.join().unwrap();
    let e = p.move_to(&Target::camera([5.0, 5.0])).unwrap_err();
    assert!(e.kind() == ErrorKind::Disconnected, "{e}");
    assert!(p.move_to(&Target::camera([5.0, 5.0])).is_err());
}

/// Another process reading the same port takes the bytes between
/// `serialport`'s poll and its read: the read must still return within its
/// deadline (a blocking read would wait for the next byte, or forever).
#[test]
fn a_second_reader_on_the_port_cannot_block_a_read_past_its_deadline() {
    let pty = openpty();
    let mut master = pty.master.as_ref().unwrap().try_clone().unwrap();
    let mut last_byte = master.try_clone().unwrap();
    let mut t = SerialTransport::open(&pty.path, 115_200).expect("open the pty");
    // the thief: the same tty opened again, reading as fast as it can
    let thief = std::fs::OpenOptions::new()
        .read(true)
        .open(&pty.path)
        .expect("open the pty again");
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let thief_thread = std::thread::spawn(move || {
        let mut thief = thief;
        let mut b = [0u8; 64];
        while !s2.load(Ordering::SeqCst) {
            let _ = thief.read(&mut b);
        }
    });
    // the controller sends one byte every 100 ms
    let s3 = Arc::clone(&stop);
    let writer = std::thread::spawn(move || {
        while !s3.load(Ordering::SeqCst) {
            let _ = master.write_all(b"x");
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    let mut buf = [0u8; 64];
    let mut worst = Duration::ZERO;
    let t0 = std::time::Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        let s = std::time::Instant::now();
        t.read(&mut buf, Duration::from_millis(20)).expect("read");
        worst = worst.max(s.elapsed());
    }
    stop.store(true, Ordering::SeqCst);
    // wake the thief's blocked read with a last byte
    let _ = last_byte.write_all(b"x");
    writer.join().unwrap();
    thief_thread.join().unwrap();
    assert!(
        worst < Duration::from_millis(70),
        "a 20 ms read took {worst:?}"
    );
}

/// A controller that never answers and never reads: opening it fails with
/// a time-out within the banner deadline, and writes never hang.
#[test]
fn a_board_that_holds_every_byte_times_out_on_open() {
    let pty = openpty(); // the master is kept and never read or written
    let t0 = std::time::Instant::now();
    let port = PortSpec {
        path: pty.path.clone(),
        baud: 115_200,
        profile: None,
    };
    let e = GrblPlotter::open(
        &[port],
        AxisMap::single_controller(),
        Envelope::new([-1000.0; 4], [1000.0; 4]).unwrap(),
        options(),
    )
    .expect_err("no controller answers");
    let took = t0.elapsed();
    assert!(
        matches!(e.kind(), ErrorKind::Timeout | ErrorKind::Protocol),
        "{e}"
    );
    assert!(took < Duration::from_secs(5), "open took {took:?}: {e}");
    drop(pty);
}
