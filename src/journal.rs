//! The scan's journal, `journal.jsonl`: one JSON line per captured view,
//! written and synced before the view is fused, so that a scan stopped by
//! a fault, a kill, Ctrl-C or a power cut resumes without losing a frame.
//!
//! Every line ends with its own CRC-32 (`"crc32":"xxxxxxxx"`, over the
//! line's bytes before that field), so a line torn by a power cut or
//! overwritten by garbage is told from a good one. On resume the damaged
//! lines are set aside in `journal.jsonl.damaged-N` (nothing is deleted),
//! the journal is rewritten with the good lines only, and appending goes
//! on after a complete line. Lines written before checksums existed (no
//! `crc32` field) are accepted if they parse. Every entry is checked when
//! read (finite positions, a positive exposure, frame paths inside the run
//! directory), so a hand-edited journal cannot pass nonsense to the fusion.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

/// One journal line: a captured view, written before it is fused.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JournalEntry {
    pub strategy: String,
    pub view: usize,
    pub camera_mm_commanded: [f64; 2],
    pub light_mm_commanded: [f64; 2],
    pub camera_mm_reported: [f64; 2],
    pub light_mm_reported: [f64; 2],
    pub led_duty: f64,
    pub exposure_s: f64,
    pub gain: f64,
    pub frames_averaged: usize,
    pub lit_file: String,
    pub dark_file: String,
    /// Candidate light positions (mm) and their predicted gains (NBUV).
    pub candidates_mm: Vec<[f64; 2]>,
    pub gains: Vec<f64>,
    pub predicted_gain: Option<f64>,
    pub time: String,
}

/// Why the journal could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JournalError {
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A complete, checksummed line whose content is not a possible view.
    #[error("{}: line {line}: {field}: {reason}", .path.display())]
    Entry {
        path: PathBuf,
        line: usize,
        field: &'static str,
        reason: String,
    },
}

/// A line that could not be taken as a record.
#[derive(Debug, Clone, PartialEq)]
pub struct DamagedLine {
    /// 1-based line number in the journal as found.
    pub line: usize,
    /// Why: torn (no end of line), checksum mismatch, not a record.
    pub why: String,
    /// The view it seems to name, if that much can be read.
    pub view: Option<(String, usize)>,
    pub text: String,
}

/// What a journal holds.
#[derive(Debug, Default)]
pub struct Replay {
    pub entries: Vec<JournalEntry>,
    pub damaged: Vec<DamagedLine>,
}

impl Replay {
    /// The first entry of `strategy`'s view `view`.
    pub fn find(&self, strategy: &str, view: usize) -> Option<&JournalEntry> {
        self.entries
            .iter()
            .find(|e| e.strategy == strategy && e.view == view)
    }

    /// One warning per damaged line, naming it and what it seems to hold.
    pub fn warnings(&self, path: &Path, set_aside: Option<&Path>) -> Vec<String> {
        self.damaged
            .iter()
            .map(|d| {
                let what = match &d.view {
                    Some((s, v)) => format!("view {v} of {s} (to be taken again)"),
                    None => "a line naming no view".into(),
                };
                let kept = set_aside.map_or(String::new(), |p| {
                    format!("; the line is kept in {}", p.display())
                });
                format!(
                    "{}: line {} dropped ({}): {what}{kept}",
                    path.display(),
                    d.line,
                    d.why
                )
            })
            .collect()
    }
}

/// The line of `entry`, with its checksum and the end of line.
pub fn encode(entry: &JournalEntry) -> String {
    let body = serde_json::to_string(entry).expect("a journal entry serialises");
    let head = &body[..body.len() - 1]; // without the closing brace
    let crc = crc32fast::hash(head.as_bytes());
    format!("{head},\"crc32\":\"{crc:08x}\"}}\n")
}

const CRC_TAIL: &str = ",\"crc32\":\"";

/// The entry of one line (without its end of line), or why it is damaged.
fn decode(line: &str) -> Result<JournalEntry, String> {
    let body = match line.rfind(CRC_TAIL) {
        Some(i) => {
            let tail = &line[i + CRC_TAIL.len()..];
            let hex = tail
                .strip_suffix("\"}")
                .filter(|h| h.len() == 8)
                .ok_or_else(|| "malformed checksum field".to_string())?;
            let want =
                u32::from_str_radix(hex, 16).map_err(|_| "malformed checksum".to_string())?;
            let head = &line[..i];
            if crc32fast::hash(head.as_bytes()) != want {
                return Err("checksum mismatch".into());
            }
            format!("{head}}}")
        }
        None => line.to_string(), // a line from before checksums
    };
    serde_json::from_str(&body).map_err(|e| format!("not a journal record: {e}"))
}

/// `"strategy":"NAME","view":N` as far as it can be read from a damaged line.
fn guess_view(text: &str) -> Option<(String, usize)> {
    let s = text.find("\"strategy\":\"")? + 12;
    let name: String = text[s..].chars().take_while(|&c| c != '"').collect();
    let v = text.find("\"view\":")? + 7;
    let digits: String = text[v..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    Some((name, digits.parse().ok()?))
}

/// Parse a journal's text: good entries in order, damaged lines aside.
/// A last line without an end of line is torn (a power cut mid-write)
/// unless it is a complete record.
pub fn parse(text: &str) -> Replay {
    let mut r = Replay::default();
    let n_pieces = text.split('\n').count();
    for (i, piece) in text.split('\n').enumerate() {
        let last = i + 1 == n_pieces;
        if piece.trim().is_empty() {
            continue;
        }
        match decode(piece.trim_end_matches('\r')) {
            Ok(e) => r.entries.push(e),
            Err(why) => r.damaged.push(DamagedLine {
                line: i + 1,
                why: if last {
                    format!("torn: {} bytes without an end of line; {why}", piece.len())
                } else {
                    why
                },
                view: guess_view(piece),
                text: piece.to_string(),
            }),
        }
    }
    r
}

/// What a journal's entries are checked against.
#[derive(Debug, Clone, Copy)]
pub struct EntryLimits {
    /// Carriage positions must lie in [min, max] mm (the envelope with a
    /// margin), per axis: camera x y, light x y.
    pub min_mm: [f64; 4],
    pub max_mm: [f64; 4],
}

impl JournalEntry {
    /// Whether the entry describes a possible view: finite positions
    /// inside `limits`, a positive exposure, a duty in (0, 1], frame paths
    /// inside the run directory's `frames/`.
    pub fn check(&self, limits: &EntryLimits) -> Result<(), (&'static str, String)> {
        let pos = [
            ("camera_mm_commanded", self.camera_mm_commanded, 0),
            ("light_mm_commanded", self.light_mm_commanded, 2),
            ("camera_mm_reported", self.camera_mm_reported, 0),
            ("light_mm_reported", self.light_mm_reported, 2),
        ];
        for (field, p, axis) in pos {
            for (k, v) in p.iter().enumerate() {
                let (lo, hi) = (limits.min_mm[axis + k], limits.max_mm[axis + k]);
                if !v.is_finite() || *v < lo || *v > hi {
                    return Err((
                        field,
                        format!("{v} mm is outside the travel envelope [{lo}, {hi}] mm"),
                    ));
                }
            }
        }
        let positive = |field: &'static str, v: f64, max: f64| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err((field, format!("{v}: must be > 0 and at most {max}")))
            }
        };
        positive("exposure_s", self.exposure_s, 3600.0)?;
        positive("led_duty", self.led_duty, 1.0)?;
        positive("gain", self.gain, 1e6)?;
        if !(1..=1_000_000).contains(&self.frames_averaged) {
            return Err((
                "frames_averaged",
                format!("{}: must be 1 to 1000000", self.frames_averaged),
            ));
        }
        for (field, f) in [("lit_file", &self.lit_file), ("dark_file", &self.dark_file)] {
            inside_frames(f).map_err(|why| (field, format!("{f:?}: {why}")))?;
        }
        if self
            .gains
            .iter()
            .chain(&self.predicted_gain)
            .any(|g| !g.is_finite())
            || self.candidates_mm.iter().flatten().any(|v| !v.is_finite())
        {
            return Err(("gains", "a candidate or gain is not finite".into()));
        }
        Ok(())
    }
}

/// A frame path of the journal: relative, under `frames/`, no `..`.
fn inside_frames(f: &str) -> Result<(), &'static str> {
    let p = Path::new(f);
    let mut comps = p.components();
    if comps.next() != Some(Component::Normal("frames".as_ref())) {
        return Err("frame files must lie under the run directory's frames/");
    }
    if !comps.all(|c| matches!(c, Component::Normal(_))) || p.components().count() < 2 {
        return Err("frame paths may not leave the run directory");
    }
    Ok(())
}

/// Read the journal at `path` (empty if there is none) and check each
/// entry against `limits`. Damaged lines are reported in the replay, not
/// as errors; a checksummed line whose content is impossible is an error.
pub fn read(path: &Path, limits: &EntryLimits) -> Result<Replay, JournalError> {
    let text = match std::fs::read(path) {
        Ok(b) => String::from_utf8_lossy(&b).into_owned(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Replay::default()),
        Err(source) => {
            return Err(JournalError::Io {
                path: path.into(),
                source,
            })
        }
    };
    let replay = parse(&text);
    check_entries(path, &text, &replay, limits)?;
    Ok(replay)
}

fn check_entries(
    path: &Path,
    text: &str,
    replay: &Replay,
    limits: &EntryLimits,
) -> Result<(), JournalError> {
    // line numbers of the good entries, in order
    let good_lines = text
        .split('\n')
        .enumerate()
        .filter(|(i, l)| !l.trim().is_empty() && !replay.damaged.iter().any(|d| d.line == i + 1))
        .map(|(i, _)| i + 1);
    for (e, line) in replay.entries.iter().zip(good_lines) {
        e.check(limits)
            .map_err(|(field, reason)| JournalError::Entry {
                path: path.into(),
                line,
                field,
                reason,
            })?;
    }
    Ok(())
}

/// The journal open for appending, after any damaged lines were set aside.
pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Open (or create) the journal at `path` for a scan: read and check it;
    /// if lines are damaged, move them to `journal.jsonl.damaged-N` and
    /// rewrite the journal with the good lines (atomically, by rename), so
    /// the next line starts after a complete one. Returns the replay and
    /// where the damaged lines went.
    pub fn open(
        path: &Path,
        limits: &EntryLimits,
    ) -> Result<(Journal, Replay, Option<PathBuf>), JournalError> {
        let replay = read(path, limits)?;
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| JournalError::Io { path: p, source }
        };
        let set_aside = if replay.damaged.is_empty() {
            None
        } else {
            let aside = (1..)
                .map(|n| PathBuf::from(format!("{}.damaged-{n}", path.display())))
                .find(|p| !p.exists())
                .expect("an unused name");
            let text: String = replay
                .damaged
                .iter()
                .map(|d| format!("{}\n", d.text))
                .collect();
            write_synced(&aside, &text).map_err(io(&aside))?;
            let good: String = replay.entries.iter().map(encode).collect();
            let tmp = PathBuf::from(format!("{}.tmp", path.display()));
            write_synced(&tmp, &good).map_err(io(&tmp))?;
            std::fs::rename(&tmp, path).map_err(io(path))?;
            Some(aside)
        };
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io(path))?;
        Ok((
            Journal {
                path: path.into(),
                file,
            },
            replay,
            set_aside,
        ))
    }

    /// Append `entry` as one complete line and sync it to disk.
    pub fn append(&mut self, entry: &JournalEntry) -> Result<(), JournalError> {
        let line = encode(entry);
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_all())
            .map_err(|source| JournalError::Io {
                path: self.path.clone(),
                source,
            })
    }
}

fn write_synced(path: &Path, text: &str) -> std::io::Result<()> {
    let mut f = File::create(path)?;
    f.write_all(text.as_bytes())?;
    f.sync_all()
}

/// Move an unjournalled frame file out of the way before a view is taken
/// again (its record was torn or damaged): `NAME.orphan-N`, never deleted.
pub fn set_aside_orphan(frame: &Path) -> std::io::Result<Option<PathBuf>> {
    if !frame.exists() {
        return Ok(None);
    }
    let aside = (1..)
        .map(|n| PathBuf::from(format!("{}.orphan-{n}", frame.display())))
        .find(|p| !p.exists())
        .expect("an unused name");
    std::fs::rename(frame, &aside)?;
    Ok(Some(aside))
}

#[cfg(test)]
mod tests;
