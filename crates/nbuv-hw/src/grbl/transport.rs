//! The byte link to a controller: a tiny trait, implemented for serial
//! ports (and pseudo-terminals) through the `serialport` crate and for the
//! scripted test double in [`super::fake`].

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::time::Duration;

use crate::{ErrorKind, HwError};

/// A bidirectional byte link that can fail at any byte.
pub trait Transport {
    /// Write all of `bytes` (and flush them to the device).
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), HwError>;
    /// Read whatever arrives within `timeout` into `buf`: `Ok(0)` when
    /// nothing arrived in time. A closed or vanished link is an
    /// [`ErrorKind::Disconnected`] error, never `Ok(0)`.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, HwError>;
    /// A name for messages (the port path).
    fn name(&self) -> String;
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), HwError> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, HwError> {
        (**self).read(buf, timeout)
    }
    fn name(&self) -> String {
        (**self).name()
    }
}

/// A serial port (USB CDC, FTDI, CH340, or a pseudo-terminal) via `serialport`.
///
/// The port is non-blocking: `serialport` polls before it reads, and
/// another process reading the same port (ModemManager probes fresh USB
/// serial devices) can take the bytes between the poll and the read; a
/// blocking read would then wait forever. Non-blocking, it returns at once
/// and the caller's deadline holds.
pub struct SerialTransport {
    port: serialport::TTYPort,
    path: String,
}

/// Longest a write may wait for room in the port's output buffer.
const WRITE_DEADLINE: Duration = Duration::from_secs(2);

/// Set `O_NONBLOCK` on `fd`, keeping its other status flags.
fn set_nonblocking(fd: std::os::fd::BorrowedFd<'_>) -> std::io::Result<()> {
    use nix::fcntl::{fcntl, FcntlArg, OFlag};
    let flags = fcntl(fd, FcntlArg::F_GETFL)?;
    fcntl(
        fd,
        FcntlArg::F_SETFL(OFlag::from_bits_retain(flags) | OFlag::O_NONBLOCK),
    )?;
    Ok(())
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("path", &self.path)
            .finish()
    }
}

impl SerialTransport {
    /// Open `path` at `baud` (115200 for GRBL 1.1), 8N1, no flow control.
    /// Works on any tty path, including pseudo-terminals.
    pub fn open(path: &str, baud: u32) -> Result<Self, HwError> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(50))
            .open_native()
            .map_err(|e| {
                let kind = match e.kind() {
                    serialport::ErrorKind::NoDevice => ErrorKind::Disconnected,
                    serialport::ErrorKind::InvalidInput => ErrorKind::Config,
                    _ => ErrorKind::Io,
                };
                HwError::new(
                    kind,
                    format!("cannot open serial port {path} (is the controller plugged in, and is the port free? ModemManager may grab it)"),
                )
                .with_source(e)
            })?;
        // SAFETY: the fd belongs to `port`, which outlives this borrow
        // (`TTYPort` has `AsRawFd` but no `AsFd`).
        let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(port.as_raw_fd()) };
        set_nonblocking(fd).map_err(|e| {
            HwError::new(
                ErrorKind::Io,
                format!("serial port {path}: cannot make it non-blocking"),
            )
            .with_source(e)
        })?;
        Ok(SerialTransport {
            port,
            path: path.to_string(),
        })
    }

    fn lost(&self, what: &str) -> HwError {
        HwError::disconnected(format!(
            "serial port {} vanished or failed: {what}",
            self.path
        ))
    }

    /// The port failed with `e` (kept as the source).
    fn lost_with(&self, e: impl std::error::Error + Send + Sync + 'static) -> HwError {
        HwError::disconnected(format!("serial port {} vanished or failed", self.path))
            .with_source(e)
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), HwError> {
        let end = std::time::Instant::now() + WRITE_DEADLINE;
        let mut rest = bytes;
        while !rest.is_empty() {
            match Write::write(&mut self.port, rest) {
                Ok(0) => return Err(self.lost("write returned 0 bytes")),
                Ok(n) => rest = &rest[n..],
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    if std::time::Instant::now() > end {
                        return Err(HwError::timeout(format!(
                            "serial port {}: no room to write {} bytes within {:.0} s (the controller does not read)",
                            self.path,
                            rest.len(),
                            WRITE_DEADLINE.as_secs_f64()
                        )));
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(self.lost_with(e)),
            }
        }
        // no flush: `TTYPort::flush` is tcdrain, which waits without a
        // deadline for the other end to take the bytes; the kernel's
        // buffer holds them, and the reply's deadline says if they arrived
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, HwError> {
        use serialport::SerialPort;
        self.port
            .set_timeout(timeout.max(Duration::from_millis(1)))
            .map_err(|e| self.lost_with(e))?;
        match Read::read(&mut self.port, buf) {
            Ok(0) => Err(self.lost("end of file")),
            Ok(n) => Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Ok(0),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(self.lost_with(e)),
        }
    }

    fn name(&self) -> String {
        self.path.clone()
    }
}
