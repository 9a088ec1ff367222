//! What the rig file asks of the boards, checked against the settings they
//! reported at connect (`$$`): the feed against each axis's maximum rate
//! (`$110`..), and, with homing on (`$22`), the travel envelope against the
//! machine space homing leaves (GRBL 1.1: MPos in `[-$13x, 0]`, the switch
//! at 0). A rig file that reaches past a home switch would otherwise end in
//! `ALARM:1` (or a crash into the frame) when the carriage gets there.

use std::collections::BTreeMap;

use super::AxisMap;
use crate::{Envelope, HwError, LogicalAxis};

/// Check `feed_mm_per_min` and `envelope` against `settings` (one map per
/// board, as [`super::GrblPlotter::settings`] returns them). Settings a
/// board did not report are not checked.
pub fn check_board_limits(
    settings: &[BTreeMap<u32, f64>],
    axes: &AxisMap,
    envelope: &Envelope,
    feed_mm_per_min: f64,
) -> Result<(), HwError> {
    for a in LogicalAxis::ALL {
        let r = axes.get(a);
        let Some(board) = settings.get(r.controller) else {
            continue;
        };
        let k = r.mpos_index as u32;
        if let Some(&rate) = board.get(&(110 + k)) {
            if feed_mm_per_min > rate * (1.0 + 1e-9) {
                return Err(HwError::config(format!(
                    "plotter.feed_mm_per_min = {feed_mm_per_min} is faster than board {}'s ${} = {rate} mm/min ({} max rate, the {a:?} axis): lower the feed or raise ${}",
                    r.controller,
                    110 + k,
                    r.letter,
                    110 + k
                )));
            }
        }
        let homing = board.get(&22).is_some_and(|&v| (v as u32) & 1 == 1);
        if let (true, Some(&travel)) = (homing, board.get(&(130 + k))) {
            let (lo, hi) = (envelope.min_mm[a.index()], envelope.max_mm[a.index()]);
            if lo < -travel || hi > 0.0 {
                return Err(HwError::config(format!(
                    "plotter.envelope: the {a:?} axis [{lo}, {hi}] mm reaches past what homing leaves on board {} ({} axis: MPos in [-{travel}, 0] mm, the home switch at 0, ${} = {travel} mm max travel): keep the envelope inside it",
                    r.controller,
                    r.letter,
                    130 + k
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board(rate: f64, travel: f64, homing: bool) -> BTreeMap<u32, f64> {
        let mut m = BTreeMap::new();
        m.insert(22, if homing { 1.0 } else { 0.0 });
        for k in 0..5 {
            m.insert(110 + k, rate);
            m.insert(130 + k, travel);
        }
        m
    }

    fn env(lo: f64, hi: f64) -> Envelope {
        Envelope::new([lo; 4], [hi; 4]).unwrap()
    }

    #[test]
    fn a_feed_above_a_max_rate_is_refused_naming_the_setting() {
        let axes = AxisMap::single_controller();
        let s = [board(3000.0, 600.0, true)];
        assert!(check_board_limits(&s, &axes, &env(-590.0, -5.0), 3000.0).is_ok());
        let e = check_board_limits(&s, &axes, &env(-590.0, -5.0), 3001.0).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Config);
        assert!(e.to_string().contains("$110 = 3000"), "{e}");
    }

    #[test]
    fn an_envelope_past_the_home_switch_is_refused_with_homing_on() {
        let axes = AxisMap::two_controllers();
        let s = [board(3000.0, 600.0, true), board(3000.0, 400.0, true)];
        // the light board travels 400 mm only
        let e = check_board_limits(&s, &axes, &env(-500.0, -5.0), 1000.0).unwrap_err();
        assert!(
            e.to_string().contains("board 1") && e.to_string().contains("$130"),
            "{e}"
        );
        // positive machine coordinates are past the switch
        let e = check_board_limits(&s, &axes, &env(-100.0, 5.0), 1000.0).unwrap_err();
        assert!(e.to_string().contains("home switch"), "{e}");
        // without homing the origin is the user's: not checked
        let s = [board(3000.0, 600.0, false), board(3000.0, 400.0, false)];
        assert!(check_board_limits(&s, &axes, &env(-100.0, 5.0), 1000.0).is_ok());
        // settings not reported: not checked
        assert!(check_board_limits(&[], &axes, &env(-1e4, 1e4), 1e9).is_ok());
    }
}
