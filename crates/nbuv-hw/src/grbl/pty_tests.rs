//! The serial path over a real pseudo-terminal: the scripted fake
//! controller answers on the master side of a `libc::openpty` pair, and
//! [`GrblPlotter::open`] opens the slave by its path like any tty.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use super::fake::{FakeFaults, FakeGrbl, FakeHandle};
use super::*;
use crate::{Envelope, ErrorKind, Light, Plotter, Target};

struct Pty {
    master: Option<OwnedFd>,
    _slave: OwnedFd,
    path: String,
}

fn openpty() -> Pty {
    let mut master = -1;
    let mut slave = -1;
    // SAFETY: plain libc calls on local out-parameters; a zeroed termios is
    // a valid argument for cfmakeraw to fill in.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::cfmakeraw(&mut t);
        let r = libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            &t,
            std::ptr::null(),
        );
        assert_eq!(r, 0, "openpty failed");
        let mut name = [0 as libc::c_char; 128];
        assert_eq!(libc::ttyname_r(slave, name.as_mut_ptr(), name.len()), 0);
        let path = std::ffi::CStr::from_ptr(name.as_ptr())
            .to_string_lossy()
            .into_owned();
        Pty {
            master: Some(OwnedFd::from_raw_fd(master)),
            _slave: OwnedFd::from_raw_fd(slave),
            path,
        }
    }
}

/// Serve the fake on `master` until `stop` is set or the pty fails.
fn serve(master: OwnedFd, mut fake: FakeGrbl, stop: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let fd = master.as_raw_fd();
        let mut buf = [0u8; 256];
        while !stop.load(Ordering::SeqCst) {
            let mut p = libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd.
            let r = unsafe { libc::poll(&mut p, 1, 2) };
            if r > 0 && (p.revents & libc::POLLIN) != 0 {
                // SAFETY: reading into a local buffer of the given length.
                let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
                if n <= 0 {
                    break;
                }
                if Transport::write_all(&mut fake, &buf[..n as usize]).is_err() {
                    break;
                }
            }
            loop {
                match Transport::read(&mut fake, &mut buf, Duration::ZERO) {
                    Ok(0) => break,
                    Ok(n) => {
                        // SAFETY: writing from a local buffer of length n.
                        let w = unsafe { libc::write(fd, buf.as_ptr().cast(), n) };
                        if w < 0 {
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
