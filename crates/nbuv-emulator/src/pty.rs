//! Pseudo-terminals in raw mode, through `nix` (no `unsafe` here): the one
//! opener the emulator, the host's pty tests and the integration tests use.

use std::fs::File;
use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::path::PathBuf;
use std::time::Duration;

use nix::fcntl::{fcntl, FcntlArg, FdFlag, OFlag};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{self, BaudRate, SetArg};

/// A pseudo-terminal pair: the master (the board's side) and the slave (the
/// tty a host opens by [`Pty::path`]).
#[derive(Debug)]
pub struct Pty {
    /// The master end; blocking unless [`Pty::set_master_nonblocking`].
    pub master: File,
    /// The slave end, held open so that the master does not see a hang-up
    /// while no host has the tty open. Drop it to leave the tty to others.
    pub slave: File,
    /// The slave's device path (`/dev/pts/N`).
    pub path: PathBuf,
}

/// What [`wait_readable`] saw on a file descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readiness {
    /// Bytes can be read.
    Readable,
    /// The other end hung up or the descriptor is in error (for a master: no
    /// slave open right now).
    HungUp,
    /// Nothing within the time-out.
    Idle,
}

fn io_error(e: nix::Error) -> io::Error {
    io::Error::from(e)
}

impl Pty {
    /// Open a pair with the slave in raw mode at 115200 baud, both ends
    /// close-on-exec: a child process started meanwhile (another test, a
    /// shell-out) must not inherit the master, or closing it here would not
    /// hang up the slave and a disconnect would look like a silent board.
    pub fn open() -> io::Result<Pty> {
        let pair = nix::pty::openpty(None, None).map_err(io_error)?;
        for fd in [pair.master.as_fd(), pair.slave.as_fd()] {
            fcntl(fd, FcntlArg::F_SETFD(FdFlag::FD_CLOEXEC)).map_err(io_error)?;
        }
        let mut t = termios::tcgetattr(&pair.slave).map_err(io_error)?;
        termios::cfmakeraw(&mut t);
        termios::cfsetspeed(&mut t, BaudRate::B115200).map_err(io_error)?;
        termios::tcsetattr(&pair.slave, SetArg::TCSANOW, &t).map_err(io_error)?;
        let path = nix::unistd::ttyname(&pair.slave).map_err(io_error)?;
        Ok(Pty {
            master: File::from(pair.master),
            slave: File::from(pair.slave),
            path,
        })
    }

    /// Make reads and writes on the master return at once (`WouldBlock`)
    /// instead of waiting.
    pub fn set_master_nonblocking(&self) -> io::Result<()> {
        set_nonblocking(self.master.as_fd())
    }

    /// The slave's path as a string (pty paths are ASCII).
    pub fn path_str(&self) -> String {
        self.path.to_string_lossy().into_owned()
    }
}

/// Set `O_NONBLOCK` on `fd`, keeping its other status flags.
pub fn set_nonblocking(fd: BorrowedFd<'_>) -> io::Result<()> {
    let flags = fcntl(fd, FcntlArg::F_GETFL).map_err(io_error)?;
    let flags = OFlag::from_bits_retain(flags) | OFlag::O_NONBLOCK;
    fcntl(fd, FcntlArg::F_SETFL(flags)).map_err(io_error)?;
    Ok(())
}

/// Wait up to `timeout` (whole milliseconds, at most `i32::MAX`) for `fd`
/// to become readable.
pub fn wait_readable(fd: BorrowedFd<'_>, timeout: Duration) -> io::Result<Readiness> {
    let ms = i32::try_from(timeout.as_millis()).unwrap_or(i32::MAX);
    let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
    match poll(
        &mut fds,
        PollTimeout::try_from(ms).unwrap_or(PollTimeout::MAX),
    ) {
        Ok(_) => {}
        Err(nix::Error::EINTR) => return Ok(Readiness::Idle),
        Err(e) => return Err(io_error(e)),
    }
    let revents = fds[0].revents().unwrap_or(PollFlags::empty());
    Ok(if revents.contains(PollFlags::POLLIN) {
        Readiness::Readable
    } else if revents.intersects(PollFlags::POLLHUP | PollFlags::POLLERR) {
        Readiness::HungUp
    } else {
        Readiness::Idle
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    #[test]
    fn bytes_pass_raw_both_ways() {
        let mut pty = Pty::open().unwrap();
        assert!(pty.path.starts_with("/dev/pts"), "{:?}", pty.path);
        // raw mode: `\n` is not turned into `\r\n`, nothing is echoed
        pty.slave.write_all(b"a\nb").unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 16];
        while got.len() < 3 {
            assert_eq!(
                wait_readable(pty.master.as_fd(), Duration::from_secs(2)).unwrap(),
                Readiness::Readable
            );
            let n = pty.master.read(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"a\nb");
        pty.master.write_all(b"\r").unwrap();
        let n = pty.slave.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"\r");
        assert_eq!(
            wait_readable(pty.master.as_fd(), Duration::from_millis(20)).unwrap(),
            Readiness::Idle,
            "no echo in raw mode"
        );
    }

    #[test]
    fn a_nonblocking_master_returns_at_once_and_sees_a_hang_up() {
        let mut pty = Pty::open().unwrap();
        pty.set_master_nonblocking().unwrap();
        let mut buf = [0u8; 8];
        let e = pty.master.read(&mut buf).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::WouldBlock);
        let Pty { master, slave, .. } = pty;
        drop(slave);
        assert_eq!(
            wait_readable(master.as_fd(), Duration::from_millis(200)).unwrap(),
            Readiness::HungUp
        );
    }
}
