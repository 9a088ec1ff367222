//! Boards without limit switches (`homing = "none"`): the operator
//! declares where the carriages stand, and that point becomes the origin
//! of the work coordinates, as GRBL senders do it: `G92.1` (no volatile
//! offset left, a reset would clear it), `G10 L20 P1` (the G54 offset, kept
//! in EEPROM through resets), then `$#` read back to know the offset
//! exactly. Targets stay sent with `G53` in machine coordinates (target +
//! offset), so a `G92` set by anyone else cannot shift a move.

use super::{Controller, GrblState, Reply, Wait};
use crate::{ErrorKind, HwError, LogicalAxis, RigPosition};

/// Parse `[G54:x,y,z]` text into numbers.
fn parse_axes(text: &str) -> Option<Vec<f64>> {
    text.split(',').map(|v| v.trim().parse().ok()).collect()
}

impl Controller {
    /// Take the carriages' current position as `origin` (rig coordinates,
    /// mm) on every board.
    pub(super) fn set_origin(&mut self, origin: &RigPosition) -> Result<(), HwError> {
        if self.options.switches {
            return Err(HwError::config(
                "this rig homes on its switches (homing = \"switches\"): home instead of setting an origin",
            ));
        }
        if self.links.iter().any(|l| !l.alive) {
            return Err(HwError::disconnected(
                "cannot set the origin: a controller is disconnected; reconnect first",
            ));
        }
        for a in LogicalAxis::ALL {
            let v = origin.axis_mm(a);
            let i = a.index();
            if !(v >= self.envelope.min_mm[i] && v <= self.envelope.max_mm[i]) {
                return Err(HwError::new(
                    ErrorKind::OutOfLimits,
                    format!(
                        "the origin's {} coordinate {v} mm is outside the envelope [{}, {}] mm",
                        a.name(),
                        self.envelope.min_mm[i],
                        self.envelope.max_mm[i]
                    ),
                ));
            }
        }
        self.fault = None;
        self.homed = false;
        for l in &mut self.links {
            let _ = l.drain();
            l.last_alarm = None;
        }
        for c in 0..self.links.len() {
            if let Err(e) = self.origin_of(c, origin) {
                return Err(self.fail(e));
            }
        }
        self.homed = true;
        // The reported position must now be the origin.
        let (pos, _) = self.read_position()?;
        for a in LogicalAxis::ALL {
            let (got, want) = (pos.axis_mm(a), origin.axis_mm(a));
            if (got - want).abs() > self.options.position_tolerance_mm + 5e-4 {
                let e = HwError::protocol(format!(
                    "after setting the origin {} reads {got} mm, not {want} mm",
                    a.name()
                ));
                return Err(self.fail(e));
            }
        }
        Ok(())
    }

    fn origin_of(&mut self, c: usize, origin: &RigPosition) -> Result<(), HwError> {
        let link = &mut self.links[c];
        let s = link.fresh_status()?;
        match s.state {
            GrblState::Idle => {}
            // After a reset in motion GRBL locks in Alarm even without
            // homing; the origin is being declared anew, so unlock.
            GrblState::Alarm => {
                link.command("$X", Wait::Query)?;
            }
            other => {
                return Err(HwError::new(
                    ErrorKind::Protocol,
                    format!(
                        "controller on {}: cannot set the origin while it reports {other:?} (wait until it is Idle)",
                        link.name
                    ),
                ))
            }
        }
        let mut words = String::new();
        for a in LogicalAxis::ALL {
            let r = self.axes.get(a);
            if r.controller == c {
                words.push_str(&format!(" {}{:.3}", r.letter, origin.axis_mm(a)));
            }
        }
        let link = &mut self.links[c];
        link.command("G92.1", Wait::Query)?;
        link.command(&format!("G10 L20 P1{words}"), Wait::Query)?;
        let mut g54 = None;
        let mut g92 = None;
        for r in link.command("$#", Wait::Query)? {
            if let Reply::Feedback(tag, text) = r {
                match tag.as_str() {
                    "G54" => g54 = parse_axes(&text),
                    "G92" => g92 = parse_axes(&text),
                    _ => {}
                }
            }
        }
        let (Some(g54), Some(g92)) = (g54, g92) else {
            return Err(HwError::protocol(format!(
                "controller on {}: no [G54:..] and [G92:..] in the reply to $#",
                link.name
            )));
        };
        if g92.iter().any(|v| *v != 0.0) || g54.len() != g92.len() {
            return Err(HwError::protocol(format!(
                "controller on {}: the G92 offset is not zero after G92.1 ($# says {g92:?})",
                link.name
            )));
        }
        self.offsets_mm[c] = g54;
        Ok(())
    }
}
