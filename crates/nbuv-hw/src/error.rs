//! The one error type of the hardware layer.
//!
//! Every backend (GRBL plotter, V4L2 camera, simulated devices) reports
//! failures as a [`HwError`]: a machine-readable [`ErrorKind`] for the code
//! that decides what to do next, and a message in operator language for the
//! person at the rig (what happened, what it means, what to do), and the
//! error underneath (an `io::Error`, a decode error) as its
//! [`source`](std::error::Error::source). Its text ends with the source's
//! (as every error of nbuv quotes its cause; the binary prints each text of
//! a chain once).

use std::fmt;
use std::sync::Arc;

/// What class of failure a [`HwError`] is; callers branch on this (new
/// kinds may be added: match with a wildcard arm).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// An operating-system I/O error (open, read, write, ioctl).
    Io,
    /// A device did not answer within the allowed time.
    Timeout,
    /// The device answered something that does not fit the protocol
    /// (garbled line, unexpected reply, `error:N` from the controller).
    Protocol,
    /// The motion controller is in an alarm state (`ALARM:N`).
    Alarm,
    /// A target outside the configured travel envelope was refused before
    /// anything was sent.
    OutOfLimits,
    /// Motion was refused because the machine position is not known
    /// (not homed since connect, or lost by a reset or an alarm).
    NotHomed,
    /// The device vanished (port closed, read/write error, end of file).
    Disconnected,
    /// The controller reset itself (a banner arrived mid-run).
    Reset,
    /// The device's configuration does not match the rig's profile, or a
    /// configuration value is invalid.
    Config,
    /// The device cannot do what was asked (format, control, command).
    Unsupported,
    /// The operation was interrupted on purpose (safe stop, Ctrl-C).
    Interrupted,
    /// A move refused on the host because the housings would collide (or
    /// come closer than the configured clearance); nothing was sent.
    Collision,
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            ErrorKind::Io => "I/O error",
            ErrorKind::Timeout => "time-out",
            ErrorKind::Protocol => "protocol error",
            ErrorKind::Alarm => "alarm",
            ErrorKind::OutOfLimits => "outside the travel envelope",
            ErrorKind::NotHomed => "not homed",
            ErrorKind::Disconnected => "disconnected",
            ErrorKind::Reset => "controller reset",
            ErrorKind::Config => "configuration error",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::Interrupted => "interrupted",
            ErrorKind::Collision => "collision",
        };
        f.write_str(s)
    }
}

/// The error underneath a [`HwError`], shared so that the error stays
/// `Clone` (a fault is recorded and reported again).
pub type Cause = Arc<dyn std::error::Error + Send + Sync + 'static>;

/// A hardware failure: its [`ErrorKind`], a message for the operator, the
/// error underneath, if any, and optionally what to do next in terms of the
/// rig commands (the [`HwError::remedy`], printed after the message).
#[derive(Debug, Clone)]
pub struct HwError {
    kind: ErrorKind,
    message: String,
    source: Option<Cause>,
    remedy: Option<String>,
}

impl fmt::Display for HwError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind, self.detail())?;
        if let Some(r) = &self.remedy {
            write!(f, "; {r}")?;
        }
        Ok(())
    }
}

/// The source is the error underneath itself (an `io::Error` downcasts as
/// one), not the shared pointer holding it.
impl std::error::Error for HwError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

/// Equal kind and message (the sources are compared by their text).
impl PartialEq for HwError {
    fn eq(&self, other: &Self) -> bool {
        self.kind == other.kind
            && self.message == other.message
            && self.remedy == other.remedy
            && self.source.as_ref().map(|s| s.to_string())
                == other.source.as_ref().map(|s| s.to_string())
    }
}

impl Eq for HwError {}

impl HwError {
    /// A new error of `kind` with an operator-language `message`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        HwError {
            kind,
            message: message.into(),
            source: None,
            remedy: None,
        }
    }

    /// The same error with what to do next (phrased for the rig commands,
    /// e.g. "home again (--home)").
    pub fn with_remedy(self, remedy: impl Into<String>) -> Self {
        HwError {
            remedy: Some(remedy.into()),
            ..self
        }
    }

    /// What to do next, if the error says (not part of [`HwError::message`]).
    pub fn remedy(&self) -> Option<&str> {
        self.remedy.as_deref()
    }

    /// The same error without its remedy: for a caller that says what to
    /// do next in its own terms (a stopped scan says how to resume it).
    pub fn without_remedy(self) -> Self {
        HwError {
            remedy: None,
            ..self
        }
    }

    /// The same error with `source` as the error underneath.
    pub fn with_source(mut self, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        self.source = Some(Arc::new(source));
        self
    }

    /// An error of `kind` and `message` caused by `source`, e.g. the same
    /// fault rephrased for the operator: keeps `source`'s own cause.
    pub fn with_cause_of(mut self, source: &HwError) -> Self {
        self.source = source.source.clone();
        self
    }

    /// What class of failure this is.
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// What happened, in operator language (without the kind prefix and
    /// without the error underneath, see [`HwError::detail`]).
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The message and the error underneath, if any (without the kind
    /// prefix).
    pub fn detail(&self) -> String {
        match (&self.source, self.message.is_empty()) {
            (None, _) => self.message.clone(),
            (Some(s), true) => s.to_string(),
            (Some(s), false) => format!("{}: {s}", self.message),
        }
    }

    /// Shorthand for an [`ErrorKind::Protocol`] error.
    pub fn protocol(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Protocol, message)
    }

    /// Shorthand for an [`ErrorKind::Timeout`] error.
    pub fn timeout(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Timeout, message)
    }

    /// Shorthand for an [`ErrorKind::Config`] error.
    pub fn config(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Config, message)
    }

    /// Shorthand for an [`ErrorKind::Disconnected`] error.
    pub fn disconnected(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Disconnected, message)
    }

    /// Prefix the message with context (e.g. the device path), keeping the
    /// kind and the source.
    pub fn context(self, ctx: impl fmt::Display) -> Self {
        let message = if self.message.is_empty() {
            ctx.to_string()
        } else {
            format!("{ctx}: {}", self.message)
        };
        HwError { message, ..self }
    }
}

/// The kind from the `io::Error`'s kind; the `io::Error` is the source.
impl From<std::io::Error> for HwError {
    fn from(e: std::io::Error) -> Self {
        use std::io::ErrorKind as K;
        let kind = match e.kind() {
            K::TimedOut | K::WouldBlock => ErrorKind::Timeout,
            K::BrokenPipe | K::ConnectionAborted | K::ConnectionReset | K::NotConnected => {
                ErrorKind::Disconnected
            }
            K::UnexpectedEof => ErrorKind::Disconnected,
            K::Interrupted => ErrorKind::Interrupted,
            K::Unsupported => ErrorKind::Unsupported,
            _ => ErrorKind::Io,
        };
        HwError::new(kind, "").with_source(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn io_errors_map_to_kinds() {
        let e: HwError = std::io::Error::new(std::io::ErrorKind::BrokenPipe, "gone").into();
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        let e: HwError = std::io::Error::new(std::io::ErrorKind::TimedOut, "slow").into();
        assert_eq!(e.kind(), ErrorKind::Timeout);
        let e: HwError = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "no").into();
        assert_eq!(e.kind(), ErrorKind::Io);
    }

    #[test]
    fn an_io_error_is_kept_as_the_source_and_quoted() {
        let io = std::io::Error::new(std::io::ErrorKind::BrokenPipe, "gone");
        let e = HwError::from(io).context("/dev/ttyUSB0");
        let src = std::error::Error::source(&e).expect("the io::Error is the source");
        let io = src.downcast_ref::<std::io::Error>().expect("an io::Error");
        assert_eq!(io.kind(), std::io::ErrorKind::BrokenPipe);
        assert_eq!(e.message(), "/dev/ttyUSB0");
        assert_eq!(e.to_string(), "disconnected: /dev/ttyUSB0: gone");
        let bare = HwError::from(std::io::Error::new(std::io::ErrorKind::TimedOut, "slow"));
        assert_eq!(bare.message(), "");
        assert_eq!(bare.to_string(), "time-out: slow");
    }

    #[test]
    fn display_has_kind_and_message_and_context() {
        let e = HwError::new(ErrorKind::Alarm, "hard limit").context("/dev/ttyUSB0");
        assert_eq!(e.kind(), ErrorKind::Alarm);
        assert_eq!(e.message(), "/dev/ttyUSB0: hard limit");
        assert_eq!(e.to_string(), "alarm: /dev/ttyUSB0: hard limit");
    }
}
