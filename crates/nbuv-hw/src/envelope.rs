//! The travel envelope: per-axis limits every target is checked against
//! before anything is sent, and a [`Plotter`] wrapper that enforces it.

use super::{ErrorKind, HwError, Plotter, PlotterStatus, RigPosition, Target};

/// The four logical axes of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum LogicalAxis {
    /// Camera carriage x.
    CameraX,
    /// Camera carriage y.
    CameraY,
    /// Light carriage x.
    LightX,
    /// Light carriage y.
    LightY,
}

impl LogicalAxis {
    /// All four, in index order.
    pub const ALL: [LogicalAxis; 4] = [
        LogicalAxis::CameraX,
        LogicalAxis::CameraY,
        LogicalAxis::LightX,
        LogicalAxis::LightY,
    ];

    /// Index into per-axis arrays (0..4).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Operator name, e.g. "camera x".
    pub fn name(self) -> &'static str {
        match self {
            LogicalAxis::CameraX => "camera x",
            LogicalAxis::CameraY => "camera y",
            LogicalAxis::LightX => "light x",
            LogicalAxis::LightY => "light y",
        }
    }
}

/// Allowed travel of each logical axis, mm in machine coordinates
/// (inclusive bounds), indexed by [`LogicalAxis::index`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Lower bound per axis, mm.
    pub min_mm: [f64; 4],
    /// Upper bound per axis, mm.
    pub max_mm: [f64; 4],
}

impl Envelope {
    /// A validated envelope: every bound finite and `min <= max`.
    pub fn new(min_mm: [f64; 4], max_mm: [f64; 4]) -> Result<Self, HwError> {
        for a in LogicalAxis::ALL {
            let (lo, hi) = (min_mm[a.index()], max_mm[a.index()]);
            if !lo.is_finite() || !hi.is_finite() || lo > hi {
                return Err(HwError::config(format!(
                    "travel envelope of {} is invalid: min {lo} mm, max {hi} mm (need finite, min <= max)",
                    a.name()
                )));
            }
        }
        Ok(Envelope { min_mm, max_mm })
    }

    /// Whether `value_mm` lies inside the envelope of `axis`.
    pub fn contains(&self, axis: LogicalAxis, value_mm: f64) -> bool {
        let i = axis.index();
        value_mm.is_finite() && value_mm >= self.min_mm[i] && value_mm <= self.max_mm[i]
    }

    /// Check a coordinate; the error names the axis and the limits.
    pub fn check_axis(&self, axis: LogicalAxis, value_mm: f64) -> Result<(), HwError> {
        if self.contains(axis, value_mm) {
            Ok(())
        } else {
            let i = axis.index();
            Err(HwError::new(
                ErrorKind::OutOfLimits,
                format!(
                    "refused: {} target {value_mm} mm is outside the travel envelope [{}, {}] mm; nothing was sent",
                    axis.name(),
                    self.min_mm[i],
                    self.max_mm[i]
                ),
            ))
        }
    }

    /// Check every coordinate of `target` (and its feed rate: finite, > 0).
    pub fn check(&self, target: &Target) -> Result<(), HwError> {
        for a in LogicalAxis::ALL {
            if let Some(v) = target.axis_mm(a) {
                self.check_axis(a, v)?;
            }
        }
        if let Some(f) = target.feed_mm_per_min {
            if !(f.is_finite() && f > 0.0) {
                return Err(HwError::new(
                    ErrorKind::OutOfLimits,
                    format!("refused: feed rate {f} mm/min must be finite and > 0"),
                ));
            }
        }
        Ok(())
    }
}

/// A [`Plotter`] that refuses any target outside `envelope` before the
/// inner plotter sees it (a second line of defence in front of the
/// backend's own check; the tighter of the two wins).
#[derive(Debug)]
pub struct EnvelopeLimited<P: Plotter> {
    inner: P,
    envelope: Envelope,
}

impl<P: Plotter> EnvelopeLimited<P> {
    /// Wrap `inner`, limiting it to `envelope`.
    pub fn new(inner: P, envelope: Envelope) -> Self {
        EnvelopeLimited { inner, envelope }
    }

    /// The wrapped plotter.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The wrapped plotter, mutably.
    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }

    /// Unwrap.
    pub fn into_inner(self) -> P {
        self.inner
    }
}

impl<P: Plotter> Plotter for EnvelopeLimited<P> {
    fn home(&mut self) -> Result<(), HwError> {
        self.inner.home()
    }
    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError> {
        self.envelope.check(target)?;
        self.inner.move_to(target)
    }
    fn position(&mut self) -> Result<RigPosition, HwError> {
        self.inner.position()
    }
    fn status(&mut self) -> Result<PlotterStatus, HwError> {
        self.inner.status()
    }
    fn safe_stop(&mut self) -> Result<(), HwError> {
        self.inner.safe_stop()
    }
    fn clear_alarm(&mut self) -> Result<(), HwError> {
        self.inner.clear_alarm()
    }
    fn envelope(&self) -> &Envelope {
        &self.envelope
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plotter that records every target it is asked to move to.
    struct Recorder {
        moves: Vec<Target>,
        env: Envelope,
    }

    impl Plotter for Recorder {
        fn home(&mut self) -> Result<(), HwError> {
            Ok(())
        }
        fn move_to(&mut self, t: &Target) -> Result<RigPosition, HwError> {
            self.moves.push(*t);
            Ok(RigPosition {
                camera_xy_mm: [0.0; 2],
                light_xy_mm: [0.0; 2],
            })
        }
        fn position(&mut self) -> Result<RigPosition, HwError> {
            Ok(RigPosition {
                camera_xy_mm: [0.0; 2],
                light_xy_mm: [0.0; 2],
            })
        }
        fn status(&mut self) -> Result<PlotterStatus, HwError> {
            Err(HwError::new(ErrorKind::Unsupported, "test"))
        }
        fn safe_stop(&mut self) -> Result<(), HwError> {
            Ok(())
        }
        fn clear_alarm(&mut self) -> Result<(), HwError> {
            Ok(())
        }
        fn envelope(&self) -> &Envelope {
            &self.env
        }
    }

    fn env() -> Envelope {
        Envelope::new([0.0, 0.0, 10.0, 10.0], [100.0, 50.0, 90.0, 40.0]).unwrap()
    }

    #[test]
    fn invalid_envelopes_are_config_errors() {
        let e = Envelope::new([0.0, 5.0, 0.0, 0.0], [1.0, 4.0, 1.0, 1.0]).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Config);
        assert!(e.message().contains("camera y"), "{e}");
        assert!(Envelope::new([f64::NAN, 0.0, 0.0, 0.0], [1.0; 4]).is_err());
    }

    #[test]
    fn limiter_refuses_before_the_inner_plotter_sees_the_target() {
        let wide = Envelope::new([-1e3; 4], [1e3; 4]).unwrap();
        let mut p = EnvelopeLimited::new(
            Recorder {
                moves: vec![],
                env: wide,
            },
            env(),
        );
        // Inside: passes through.
        p.move_to(&Target::both([100.0, 0.0], [10.0, 40.0]))
            .unwrap();
        // Light x below 10 mm, camera y above 50 mm, NaN, bad feed.
        for t in [
            Target::light([9.999, 20.0]),
            Target::camera([50.0, 50.001]),
            Target::camera([f64::NAN, 1.0]),
            Target::camera([1.0, 1.0]).with_feed(0.0),
            Target::camera([1.0, 1.0]).with_feed(f64::INFINITY),
        ] {
            let e = p.move_to(&t).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::OutOfLimits, "{t:?}");
        }
        let e = p.move_to(&Target::light([9.0, 20.0])).unwrap_err();
        assert!(e.message().contains("light x"), "{e}");
        assert!(e.message().contains("[10, 90]"), "{e}");
        assert_eq!(p.inner().moves.len(), 1);
        assert_eq!(p.envelope(), &env());
    }

    #[test]
    fn blanket_impl_for_mut_ref_forwards() {
        fn drive(mut p: impl Plotter) -> Result<RigPosition, HwError> {
            p.move_to(&Target::camera([1.0, 2.0]))
        }
        let mut r = Recorder {
            moves: vec![],
            env: env(),
        };
        drive(&mut r).unwrap();
        drive(&mut r).unwrap();
        assert_eq!(r.moves.len(), 2);
    }
}
