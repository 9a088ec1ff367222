//! `[sim]`: the truth of the simulated rig (scene, medium, LED intensity,
//! sensor, seed) and what its camera renders with.

use serde::Deserialize;

use super::{named, FieldError};
use crate::hw::sim::SimPhysics;
use crate::limits;
use crate::optics::{Medium, Sensor};
use crate::render::pathtrace::{PathTraceSettings, Physics};

/// Path tracer samples per pixel of the simulated camera when `[sim] spp`
/// is not given.
pub const DEFAULT_SIM_SPP: usize = 64;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    scene: String,
    beta_per_m: f64,
    g: f64,
    #[serde(default = "one")]
    omega: f64,
    pub(super) c0: f64,
    #[serde(default)]
    sensor: Sensor,
    #[serde(default = "one_u64")]
    seed: u64,
    /// "model" (default) or "full" (the path tracer).
    #[serde(default, deserialize_with = "named")]
    physics: Physics,
    /// Path tracer samples per pixel (with `physics = "full"`).
    spp: Option<usize>,
}

fn one() -> f64 {
    1.0
}
fn one_u64() -> u64 {
    1
}

/// The truth of the simulated rig.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Built-in scene in the tank (`hills`, `cube`, `tank`).
    pub scene: String,
    pub medium: Medium,
    /// True LED intensity at full duty and the configured exposure,
    /// e- m^2/sr (see [`crate::geometry::SpotLight::c0`]).
    pub c0: f64,
    pub sensor: Sensor,
    pub seed: u64,
    /// What the simulated camera renders with.
    pub physics: SimPhysics,
}

impl TryFrom<&RawSim> for SimConfig {
    type Error = FieldError;

    fn try_from(s: &RawSim) -> Result<Self, FieldError> {
        if !crate::scenes::BUILTIN_NAMES.contains(&s.scene.as_str()) {
            return Err(FieldError::new(
                "sim.scene",
                format!(
                    "unknown scene {:?}: use one of {:?}",
                    s.scene,
                    crate::scenes::BUILTIN_NAMES
                ),
            ));
        }
        let medium = Medium {
            beta_per_m: s.beta_per_m,
            g: s.g,
            omega: s.omega,
        };
        medium.validate().map_err(|m| FieldError::new("sim", m))?;
        s.sensor
            .validate()
            .map_err(|m| FieldError::new("sim.sensor", m))?;
        Ok(SimConfig {
            scene: s.scene.clone(),
            medium,
            c0: limits::positive(s.c0, limits::C0_MAX).map_err(|m| FieldError::new("sim.c0", m))?,
            sensor: s.sensor,
            seed: s.seed,
            physics: sim_physics(s.physics, s.spp, s.seed)?,
        })
    }
}

/// `[sim] physics` and `spp`, checked.
fn sim_physics(kind: Physics, spp: Option<usize>, seed: u64) -> Result<SimPhysics, FieldError> {
    match kind {
        Physics::Model => match spp {
            Some(_) => Err(FieldError::new(
                "sim.spp",
                "applies to the path tracer: set physics = \"full\" or drop spp",
            )),
            None => Ok(SimPhysics::Model),
        },
        Physics::Full => {
            let spp = spp.unwrap_or(DEFAULT_SIM_SPP);
            if !(2..=65_536).contains(&spp) {
                return Err(FieldError::new(
                    "sim.spp",
                    format!("must be in 2..=65536, got {spp}"),
                ));
            }
            let passes = PathTraceSettings::default_passes(spp).ok_or_else(|| FieldError::new(
                "sim.spp",
                format!("{spp} has no divisor from 2 to 16 to split it into passes (use e.g. a multiple of 16)"),
            ))?;
            let settings = PathTraceSettings {
                spp,
                passes,
                seed,
                ..PathTraceSettings::default()
            };
            settings
                .validate()
                .map_err(|e| FieldError::new("sim.spp", e.to_string()))?;
            Ok(SimPhysics::Full(settings))
        }
    }
}
