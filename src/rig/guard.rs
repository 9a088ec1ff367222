//! The housings' clearance in front of the plotter: every move the host
//! would send is checked against `[clearance]` of `rig.toml` (the camera's
//! and the LED's housings, the scene's mesh, the tank's walls) from the
//! last known position, split into one-carriage legs where the direct
//! move is not clear, and refused with nothing sent where no leg order is
//! clear ([`ErrorKind::Collision`]). The model is `nbuv-model`'s
//! [`crate::clearance`]; this layer only turns carriage millimetres into
//! poses and knows where the carriages were.

use std::sync::Arc;

use crate::clearance::{route, ClearanceModel, DeviceState, RigState, Timing};
use crate::config::{RigConfig, ScanSurface, Wiring};
use crate::geometry::Mesh;
use crate::hw::sim::SimRigGeometry;
use crate::hw::{
    Envelope, ErrorKind, HwError, LogicalAxis, Plotter, PlotterStatus, RigPosition, Target,
};

/// A plotter whose moves keep the housings clear.
pub struct ClearanceGuard<P> {
    inner: P,
    model: Option<Arc<ClearanceModel>>,
    geometry: SimRigGeometry,
    timing: Timing,
    /// Where the carriages are, as last reported (`None`: ask the board).
    last: Option<RigPosition>,
    /// Not moved since homing or setting the origin: the housings may
    /// stand closer than the clearance (both carriages on one corner).
    parked: bool,
    /// Whether the plotter knows its position (asked without talking to
    /// the boards).
    homed: fn(&P) -> bool,
}

/// The scene's mesh the housings must clear: `[scan]`'s built-in scene or
/// mesh file (`None` without a `[scan]` section).
pub fn clearance_mesh(config: &RigConfig) -> Result<Option<Mesh>, HwError> {
    let Some(scan) = &config.scan else {
        return Ok(None);
    };
    match &scan.surface {
        ScanSurface::Builtin(name) => crate::scenes::builtin(name)
            .map(|s| Some(s.surface.mesh))
            .ok_or_else(|| HwError::config(format!("unknown built-in scene {name:?}"))),
        ScanSurface::File { path, .. } => crate::geometry::load_mesh(path)
            .map(Some)
            .map_err(|e| HwError::config(format!("{}: scan.mesh: {e}", config.path.display()))),
    }
}

/// The clearance model of `config` (`None` without `[clearance]`).
pub fn clearance_model(config: &RigConfig) -> Result<Option<ClearanceModel>, HwError> {
    let Some(c) = &config.clearance else {
        return Ok(None);
    };
    let mesh = clearance_mesh(config)?;
    c.model(mesh.as_ref())
        .map(Some)
        .map_err(|e| HwError::config(format!("{}: [clearance]: {e}", config.path.display())))
}

/// How the rig's carriages move together: one board interpolates all four
/// axes; two boards each their own, at any relative timing.
pub fn timing(config: &RigConfig) -> Timing {
    match config.plotter.wiring {
        Wiring::Single => Timing::Together,
        Wiring::Two => Timing::Independent,
    }
}

/// The pose of the rig with the carriages at these millimetres.
pub fn state_at(geometry: &SimRigGeometry, camera_mm: [f64; 2], light_mm: [f64; 2]) -> RigState {
    RigState {
        camera: DeviceState {
            position_m: geometry.camera_at(camera_mm).position(),
            direction: geometry.camera_direction,
        },
        light: DeviceState {
            position_m: geometry.light_at(light_mm).position,
            direction: geometry.light_direction,
        },
    }
}

/// The carriage millimetres of a pose (inverse of [`state_at`]).
pub fn mm_of(geometry: &SimRigGeometry, s: &RigState) -> ([f64; 2], [f64; 2]) {
    let c = s.camera.position_m - geometry.camera_origin_m;
    let l = s.light.position_m - geometry.light_origin_m;
    ([c.x * 1e3, c.y * 1e3], [l.x * 1e3, l.y * 1e3])
}

/// Whether both carriages of a pose are inside the travel envelope.
pub fn inside(geometry: &SimRigGeometry, envelope: &Envelope, s: &RigState) -> bool {
    let (c, l) = mm_of(geometry, s);
    [
        (LogicalAxis::CameraX, c[0]),
        (LogicalAxis::CameraY, c[1]),
        (LogicalAxis::LightX, l[0]),
        (LogicalAxis::LightY, l[1]),
    ]
    .iter()
    .all(|&(a, v)| envelope.contains(a, v))
}

fn mm(p: [f64; 2]) -> String {
    format!("({:.1}, {:.1}) mm", p[0], p[1])
}

impl<P: Plotter> ClearanceGuard<P> {
    pub fn new(
        inner: P,
        model: Option<Arc<ClearanceModel>>,
        geometry: SimRigGeometry,
        timing: Timing,
        homed: fn(&P) -> bool,
    ) -> Self {
        ClearanceGuard {
            inner,
            model,
            geometry,
            timing,
            last: None,
            parked: false,
            homed,
        }
    }

    pub fn inner(&self) -> &P {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut P {
        &mut self.inner
    }

    /// The clearance model, if `[clearance]` is configured.
    pub fn model(&self) -> Option<&ClearanceModel> {
        self.model.as_deref()
    }

    /// The carriages were just placed by homing or at the origin.
    pub fn set_parked(&mut self) -> Result<(), HwError> {
        if self.model.is_none() {
            // nothing to check: no extra status query
            return Ok(());
        }
        self.last = Some(self.inner.position()?);
        self.parked = true;
        Ok(())
    }

    /// The legs of a move to `target` from where the carriages are, each a
    /// target of both carriages; refused (nothing sent) if no leg order
    /// keeps the housings clear.
    pub fn legs(&mut self, target: &Target) -> Result<Vec<Target>, HwError> {
        let Some(model) = self.model.clone() else {
            return Ok(vec![*target]);
        };
        let from = match self.last {
            Some(p) => p,
            None => {
                // unknown position (not homed): let the plotter refuse
                if !(self.homed)(&self.inner) {
                    return Ok(vec![*target]);
                }
                let p = self.inner.position()?;
                self.last = Some(p);
                p
            }
        };
        let camera_mm = target.camera_xy_mm.unwrap_or(from.camera_xy_mm);
        let light_mm = target.light_xy_mm.unwrap_or(from.light_xy_mm);
        let a = state_at(&self.geometry, from.camera_xy_mm, from.light_xy_mm);
        let b = state_at(&self.geometry, camera_mm, light_mm);
        let envelope = *self.inner.envelope();
        let geometry = &self.geometry;
        let allowed = |s: &RigState| inside(geometry, &envelope, s);
        let r = route(&model, &a, &b, self.timing, self.parked, &allowed).map_err(|e| {
            HwError::new(
                ErrorKind::Collision,
                format!(
                    "refused: moving the camera from {} to {} and the LED from {} to {}: {e}; nothing was sent",
                    mm(from.camera_xy_mm),
                    mm(camera_mm),
                    mm(from.light_xy_mm),
                    mm(light_mm)
                ),
            )
        })?;
        // a direct move goes as asked (a carriage not named stays, even
        // outside the envelope, as on the home switches)
        if r.waypoints.len() == 1 {
            return Ok(vec![*target]);
        }
        let n = r.waypoints.len();
        Ok(r.waypoints
            .iter()
            .enumerate()
            .map(|(k, w)| {
                let (c, l) = if k + 1 == n {
                    (camera_mm, light_mm)
                } else {
                    mm_of(&self.geometry, w)
                };
                Target {
                    camera_xy_mm: Some(c),
                    light_xy_mm: Some(l),
                    feed_mm_per_min: target.feed_mm_per_min,
                }
            })
            .collect())
    }
}

impl<P: Plotter> Plotter for ClearanceGuard<P> {
    fn home(&mut self) -> Result<(), HwError> {
        self.last = None;
        self.inner.home()?;
        self.set_parked()
    }

    fn move_to(&mut self, target: &Target) -> Result<RigPosition, HwError> {
        let legs = self.legs(target)?;
        let mut pos = None;
        for leg in &legs {
            let r = self.inner.move_to(leg);
            // a failed move leaves the position to be asked again
            self.last = r.as_ref().ok().copied();
            let p = r?;
            self.parked = false;
            pos = Some(p);
        }
        pos.ok_or_else(|| HwError::protocol("a move without legs"))
    }

    fn position(&mut self) -> Result<RigPosition, HwError> {
        let p = self.inner.position()?;
        self.last = Some(p);
        Ok(p)
    }

    fn status(&mut self) -> Result<PlotterStatus, HwError> {
        self.inner.status()
    }

    fn safe_stop(&mut self) -> Result<(), HwError> {
        self.last = None;
        self.inner.safe_stop()
    }

    fn clear_alarm(&mut self) -> Result<(), HwError> {
        self.last = None;
        self.inner.clear_alarm()
    }

    fn envelope(&self) -> &Envelope {
        self.inner.envelope()
    }
}
