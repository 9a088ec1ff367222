//! The board's own transcript ([`crate::EmulatorConfig::transcript`]):
//! every line and real-time byte the firmware received and every line it
//! sent, one entry a line, time-stamped with the wall clock, written
//! unbuffered so that a process killed with SIGKILL leaves a complete file.
//!
//! ```text
//! 1766624552.415728 rx !
//! 1766624552.417001 rx ?
//! 1766624552.417420 tx <Hold:0|MPos:-402.113,-200.000,0.000|FS:0,0>
//! 1766624552.619062 rx <0x18>
//! 1766624552.619132 tx Grbl 1.1h ['$' for help]
//! ```
//!
//! Seconds since the Unix epoch, `rx` (received) or `tx` (sent), then the
//! text without its line end; real-time bytes (`?`, `!`, `~`, 0x18 and
//! bytes >= 0x80) are entries of their own, other control bytes show as
//! `<0xNN>`. A write error stops the transcript (the emulator runs on).

use std::fs::File;
use std::io::Write;
use std::path::Path;
use std::time::SystemTime;

/// An open transcript file and the partial lines in each direction.
pub(crate) struct Transcript {
    file: Option<File>,
    rx_line: Vec<u8>,
    tx_line: Vec<u8>,
}

fn is_realtime(b: u8) -> bool {
    matches!(b, b'?' | b'!' | b'~' | 0x18) || b >= 0x80
}

fn printable(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|&b| match b {
            0x20..=0x7e => (b as char).to_string(),
            _ => format!("<0x{b:02X}>"),
        })
        .collect()
}

impl Transcript {
    /// Create (truncate) the file.
    pub(crate) fn create(path: &Path) -> std::io::Result<Transcript> {
        Ok(Transcript {
            file: Some(File::create(path)?),
            rx_line: Vec::new(),
            tx_line: Vec::new(),
        })
    }

    fn entry(&mut self, dir: &str, bytes: &[u8]) {
        let Some(f) = self.file.as_mut() else {
            return;
        };
        let t = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let line = format!("{t:.6} {dir} {}\n", printable(bytes));
        if f.write_all(line.as_bytes()).is_err() {
            self.file = None;
        }
    }

    /// A byte the firmware received.
    pub(crate) fn received(&mut self, b: u8) {
        if is_realtime(b) {
            self.entry("rx", &[b]);
        } else if b == b'\n' || b == b'\r' {
            let line = std::mem::take(&mut self.rx_line);
            self.entry("rx", &line);
        } else {
            self.rx_line.push(b);
        }
    }

    /// Bytes the firmware sent; complete lines become entries (an empty
    /// line, e.g. the one before the banner, is left out).
    pub(crate) fn sent(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if b == b'\n' {
                let mut line = std::mem::take(&mut self.tx_line);
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                if !line.is_empty() {
                    self.entry("tx", &line);
                }
            } else {
                self.tx_line.push(b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_split_lines_and_realtime_bytes() {
        let dir = std::env::temp_dir().join(format!("nbuv-transcript-{}", std::process::id()));
        let mut t = Transcript::create(&dir).unwrap();
        for &b in b"G0 X?1\n!\x18\x01\n" {
            t.received(b);
        }
        t.sent(b"ok\r\n\r\nGrbl 1.1h\r\n<Hold:0|MP");
        let text = std::fs::read_to_string(&dir).unwrap();
        let _ = std::fs::remove_file(&dir);
        let entries: Vec<&str> = text.lines().map(|l| l.split_once(' ').unwrap().1).collect();
        assert_eq!(
            entries,
            [
                "rx ?",
                "rx G0 X1",
                "rx !",
                "rx <0x18>",
                "rx <0x01>",
                "tx ok",
                "tx Grbl 1.1h"
            ]
        );
        assert!(text.lines().all(|l| l
            .split_once(' ')
            .is_some_and(|(s, _)| s.parse::<f64>().is_ok_and(|v| v > 1.5e9))));
    }
}
