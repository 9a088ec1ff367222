//! Candidate light states around a camera: rings of positions at the
//! camera's altitude, straight down or tilted, kept inside the rig's travel
//! envelope.

use crate::clearance::{route, ClearanceModel, DeviceState, RigState, Timing};
use crate::geometry::SpotLight;
use crate::math::{Mat3, Vec3};

/// The box the carriages may move in, world metres (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TravelEnvelope {
    pub min_m: Vec3,
    pub max_m: Vec3,
}

impl TravelEnvelope {
    /// No limit.
    pub fn unbounded() -> Self {
        TravelEnvelope {
            min_m: Vec3::splat(f64::NEG_INFINITY),
            max_m: Vec3::splat(f64::INFINITY),
        }
    }

    /// Whether `p` lies inside.
    pub fn contains(&self, p: Vec3) -> bool {
        p.x >= self.min_m.x
            && p.y >= self.min_m.y
            && p.z >= self.min_m.z
            && p.x <= self.max_m.x
            && p.y <= self.max_m.y
            && p.z <= self.max_m.z
    }

    /// `p` clamped into the envelope.
    pub fn clamp(&self, p: Vec3) -> Vec3 {
        p.max(self.min_m).min(self.max_m)
    }
}

/// The light's cone and intensity, shared by all candidates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightTemplate {
    /// Cone half-angle, radians.
    pub half_angle_rad: f64,
    /// Intensity c0, e- m^2/sr (camera constant folded in).
    pub c0: f64,
}

impl LightTemplate {
    /// A light of this template at `position` aimed along `direction`.
    pub fn at(&self, position: Vec3, direction: Vec3) -> SpotLight {
        SpotLight::new(position, direction, self.half_angle_rad, self.c0)
    }
}

/// Straight down (-z) tilted by `tilt_rad` toward the horizontal unit
/// direction `toward`.
pub fn tilted_down(toward: Vec3, tilt_rad: f64) -> Vec3 {
    let axis = Vec3::Z.cross(toward);
    if axis.norm() < 1e-12 || tilt_rad == 0.0 {
        return -Vec3::Z;
    }
    // rotating -z about (z x t) by +tilt moves it toward +t
    Mat3::rotation(axis.normalized(), -tilt_rad).mul_vec(-Vec3::Z)
}

/// Ring positions around `center` (same altitude): every radius at every
/// azimuth `2 pi i / azimuths`, radius-major.
pub fn ring_positions(center: Vec3, radii_m: &[f64], azimuths: usize) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(radii_m.len() * azimuths);
    for &r in radii_m {
        for i in 0..azimuths {
            let a = 2.0 * std::f64::consts::PI * i as f64 / azimuths as f64;
            out.push(center + Vec3::new(r * a.cos(), r * a.sin(), 0.0));
        }
    }
    out
}

/// The nine orientations of the paper's simulation: nadir, and 10 and 20
/// degrees off nadir toward each of +x, -x, +y, -y.
pub fn paper_orientations() -> Vec<Vec3> {
    let mut dirs = vec![-Vec3::Z];
    for deg in [10.0f64, 20.0] {
        for t in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y] {
            dirs.push(tilted_down(t, deg.to_radians()));
        }
    }
    dirs
}

/// The paper's simulation-1 candidate set: 32 positions (4 radii x 8
/// azimuths) x 9 orientations = 288 lights, minus those outside `env`.
pub fn paper_288(
    camera_m: Vec3,
    radii_m: [f64; 4],
    template: LightTemplate,
    env: &TravelEnvelope,
) -> Vec<SpotLight> {
    let mut out = Vec::with_capacity(288);
    for p in ring_positions(camera_m, &radii_m, 8) {
        if !env.contains(p) {
            continue;
        }
        for d in paper_orientations() {
            out.push(template.at(p, d));
        }
    }
    out
}

/// Lights on rings around `center_m` (`azimuths` per radius), all aimed
/// along `direction`, minus those outside `env`.
pub fn rings(
    center_m: Vec3,
    radii_m: &[f64],
    azimuths: usize,
    direction: Vec3,
    template: LightTemplate,
    env: &TravelEnvelope,
) -> Vec<SpotLight> {
    ring_positions(center_m, radii_m, azimuths)
        .into_iter()
        .filter(|p| env.contains(*p))
        .map(|p| template.at(p, direction))
        .collect()
}

/// The rig's 40 states: 5 radii x 8 azimuths around the camera, facing
/// straight down (horizontal moves only), minus those outside `env`.
pub fn rig_40(
    camera_m: Vec3,
    radii_m: [f64; 5],
    template: LightTemplate,
    env: &TravelEnvelope,
) -> Vec<SpotLight> {
    rings(camera_m, &radii_m, 8, -Vec3::Z, template, env)
}

/// The candidate lights that neither collide beside `camera` nor on the
/// way from `from` (the rig's pose before the move; `parked`: the housings
/// may stand closer than the clearance there, see
/// [`crate::clearance::route`]): each as the state `camera` + light, its
/// move checked with `timing` (legs and detours through `allowed`
/// waypoints permitted).
pub fn clear_of_collisions(
    lights: Vec<SpotLight>,
    camera: DeviceState,
    model: &ClearanceModel,
    from: Option<(&RigState, bool)>,
    timing: Timing,
    allowed: &dyn Fn(&RigState) -> bool,
) -> Vec<SpotLight> {
    lights
        .into_iter()
        .filter(|l| {
            let to = RigState {
                camera,
                light: DeviceState {
                    position_m: l.position,
                    direction: l.direction,
                },
            };
            match from {
                None => model.check_pose(&to).is_ok(),
                Some((from, parked)) => route(model, from, &to, timing, parked, allowed).is_ok(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_that_would_hit_the_camera_housing_are_dropped() {
        // the default rig's housings: camera 58 mm across, LED 32 mm
        // across, clearance 5 mm: centres at least 50 mm apart
        let (cam_h, led_h) = crate::clearance::tests_support::default_housings();
        let model = ClearanceModel::new(cam_h, led_h, None, None, 0.005).unwrap();
        let t = LightTemplate {
            half_angle_rad: 0.5,
            c0: 1.0,
        };
        let c = Vec3::new(0.0, 0.0, 0.2);
        let all = rig_40(
            c,
            [0.02, 0.04, 0.06, 0.08, 0.1],
            t,
            &TravelEnvelope::unbounded(),
        );
        let camera = DeviceState {
            position_m: c,
            direction: -Vec3::Z,
        };
        let anywhere = |_: &RigState| true;
        let kept = clear_of_collisions(
            all.clone(),
            camera,
            &model,
            None,
            Timing::Together,
            &anywhere,
        );
        assert_eq!(kept.len(), 24, "the 20 mm and 40 mm rings are dropped");
        assert!(kept.iter().all(|l| (l.position - c).norm() > 0.05));
        // the light 2 cm beside the camera is among the dropped
        let beside = all
            .iter()
            .find(|l| (l.position - (c + Vec3::new(0.02, 0.0, 0.0))).norm() < 1e-12)
            .unwrap();
        assert!(!kept.iter().any(|l| l.position == beside.position));
        // from the light at +6 cm, the -6 cm candidate is straight through
        // the camera, which stays: kept with a detour, dropped where the
        // carriages may not leave the line y = 0
        let from = RigState {
            camera,
            light: DeviceState {
                position_m: c + Vec3::new(0.06, 0.0, 0.0),
                direction: -Vec3::Z,
            },
        };
        let behind = |ls: &[SpotLight]| {
            ls.iter()
                .any(|l| (l.position - (c - Vec3::new(0.06, 0.0, 0.0))).norm() < 1e-9)
        };
        let t = Timing::Together;
        let reach = clear_of_collisions(
            all.clone(),
            camera,
            &model,
            Some((&from, false)),
            t,
            &anywhere,
        );
        assert_eq!(reach.len(), kept.len());
        assert!(behind(&reach));
        let on_line =
            |s: &RigState| s.light.position_m.y.abs() + s.camera.position_m.y.abs() < 1e-9;
        let reach = clear_of_collisions(all, camera, &model, Some((&from, false)), t, &on_line);
        assert!(!behind(&reach));
    }

    #[test]
    fn candidate_sets_have_the_papers_sizes_and_stay_inside() {
        let t = LightTemplate {
            half_angle_rad: 0.5,
            c0: 1.0,
        };
        let c = Vec3::new(0.0, 0.0, 0.4);
        let all = paper_288(c, [0.04, 0.08, 0.12, 0.16], t, &TravelEnvelope::unbounded());
        assert_eq!(all.len(), 288);
        assert_eq!(
            rig_40(
                c,
                [0.02, 0.04, 0.06, 0.08, 0.1],
                t,
                &TravelEnvelope::unbounded()
            )
            .len(),
            40
        );
        let env = TravelEnvelope {
            min_m: Vec3::new(-0.05, -1.0, 0.0),
            max_m: Vec3::new(1.0, 1.0, 1.0),
        };
        let some = paper_288(c, [0.04, 0.08, 0.12, 0.16], t, &env);
        assert!(some.len() < 288 && !some.is_empty());
        assert!(some.iter().all(|l| env.contains(l.position)));
        // orientations: 10 deg toward +x has a +x component sin(10 deg)
        let d = tilted_down(Vec3::X, 10f64.to_radians());
        assert!((d.x - 10f64.to_radians().sin()).abs() < 1e-12 && d.z < 0.0);
        assert_eq!(paper_orientations().len(), 9);
    }
}
