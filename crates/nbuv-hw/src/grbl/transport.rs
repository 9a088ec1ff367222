//! The byte link to a controller: a tiny trait, implemented for serial
//! ports (and pseudo-terminals) through the `serialport` crate and for the
//! scripted test double in [`super::fake`].

use std::io::{Read, Write};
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
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
    path: String,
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
            .open()
            .map_err(|e| {
                let kind = match e.kind() {
                    serialport::ErrorKind::NoDevice => ErrorKind::Disconnected,
                    serialport::ErrorKind::InvalidInput => ErrorKind::Config,
                    _ => ErrorKind::Io,
                };
                HwError::new(
                    kind,
                    format!("cannot open serial port {path}: {e} (is the controller plugged in, and is the port free? ModemManager may grab it)"),
                )
            })?;
        Ok(SerialTransport {
            port,
            path: path.to_string(),
        })
    }

    fn lost(&self, e: impl std::fmt::Display) -> HwError {
        HwError::disconnected(format!("serial port {} vanished or failed: {e}", self.path))
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), HwError> {
        Write::write_all(&mut self.port, bytes).map_err(|e| self.lost(e))?;
        Write::flush(&mut self.port).map_err(|e| self.lost(e))
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, HwError> {
        self.port
            .set_timeout(timeout.max(Duration::from_millis(1)))
            .map_err(|e| self.lost(e))?;
        match Read::read(&mut self.port, buf) {
            Ok(0) => Err(self.lost("end of file")),
            Ok(n) => Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Ok(0),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(self.lost(e)),
        }
    }

    fn name(&self) -> String {
        self.path.clone()
    }
}
