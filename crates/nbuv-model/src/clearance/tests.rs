//! Property tests of the clearance checks against independent distances:
//! the two housings by point samples of one housing's surface in the
//! other's closed-form signed distance (nbuv's own rotation matrices, no
//! parry), the walls by each housing's closed-form extent along the wall's
//! normal, the mesh by parry's distance at fine uniform samples of the
//! move (not the conservative advancement that accepted it).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::math::Mat3;
use crate::plan::path::{direction_from_tilts, tilts_from_direction};

fn cylinder(radius_m: f64, length_m: f64, offset_z: f64) -> Housing {
    Housing {
        shape: HousingShape::Cylinder { radius_m, length_m },
        offset_m: Vec3::new(0.0, 0.0, offset_z),
        tilt_rad: [0.0, 0.0],
    }
}

/// The default rig's housings (rig.toml).
pub(crate) fn default_housings() -> (Housing, Housing) {
    (cylinder(0.029, 0.15, 0.06), cylinder(0.016, 0.08, 0.03))
}

fn relief() -> Mesh {
    crate::scenes::heightfield(
        -0.25,
        -0.15,
        0.5,
        0.3,
        20,
        12,
        |x, y| 0.12 * (-((x - 0.05).powi(2) + y.powi(2)) / 0.006).exp(),
        "relief",
    )
}

fn tank() -> Tank {
    Tank {
        min_m: Vec3::new(-0.35, -0.25, -0.05),
        max_m: [0.35, 0.25],
    }
}

/// A second model: an LED in a box on a tilted mount, offset sideways.
fn boxed_model(mesh: &Mesh) -> ClearanceModel {
    let light = Housing {
        shape: HousingShape::Box {
            size_m: [0.04, 0.03, 0.06],
        },
        offset_m: Vec3::new(0.01, 0.0, 0.025),
        tilt_rad: [0.2, -0.3],
    };
    ClearanceModel::new(default_housings().0, light, Some(mesh), Some(tank()), 0.008).unwrap()
}

fn default_model(mesh: &Mesh) -> ClearanceModel {
    let (c, l) = default_housings();
    ClearanceModel::new(c, l, Some(mesh), Some(tank()), 0.005).unwrap()
}

/// Device rotation by nbuv's matrices: tilt about x, then about y.
fn rot(tilts: (f64, f64)) -> Mat3 {
    Mat3::rotation(Vec3::Y, tilts.1).mul_mat(&Mat3::rotation(Vec3::X, tilts.0))
}

/// A housing placed in the world: centre and rotation (columns: its x, y,
/// z axes).
struct Placed {
    centre: Vec3,
    r: Mat3,
    shape: HousingShape,
}

fn place(h: &Housing, d: &DeviceState) -> Placed {
    let rd = rot(tilts_from_direction(d.direction));
    let rm = rot((h.tilt_rad[0], h.tilt_rad[1]));
    Placed {
        centre: d.position_m + rd.mul_vec(h.offset_m),
        r: rd.mul_mat(&rm),
        shape: h.shape,
    }
}

impl Placed {
    fn to_world(&self, local: Vec3) -> Vec3 {
        self.centre + self.r.mul_vec(local)
    }

    /// Closed-form signed distance of a world point.
    fn sdf(&self, p: Vec3) -> f64 {
        let q = self.r.transpose_mul_vec(p - self.centre);
        match self.shape {
            HousingShape::Cylinder { radius_m, length_m } => {
                let a = q.x.hypot(q.y) - radius_m;
                let b = q.z.abs() - 0.5 * length_m;
                a.max(0.0).hypot(b.max(0.0)) + a.max(b).min(0.0)
            }
            HousingShape::Box { size_m } => {
                let d = [
                    q.x.abs() - 0.5 * size_m[0],
                    q.y.abs() - 0.5 * size_m[1],
                    q.z.abs() - 0.5 * size_m[2],
                ];
                let out = d.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
                out + d[0].max(d[1]).max(d[2]).min(0.0)
            }
        }
    }

    /// How far the solid reaches along the unit world direction `n` from
    /// its centre.
    fn extent(&self, n: Vec3) -> f64 {
        let m = self.r.transpose_mul_vec(n);
        match self.shape {
            HousingShape::Cylinder { radius_m, length_m } => {
                0.5 * length_m * m.z.abs() + radius_m * m.x.hypot(m.y)
            }
            HousingShape::Box { size_m } => {
                0.5 * (size_m[0] * m.x.abs() + size_m[1] * m.y.abs() + size_m[2] * m.z.abs())
            }
        }
    }

    fn radius(&self) -> f64 {
        match self.shape {
            HousingShape::Cylinder { radius_m, length_m } => radius_m.hypot(0.5 * length_m),
            HousingShape::Box { size_m } => {
                0.5 * (size_m[0].powi(2) + size_m[1].powi(2) + size_m[2].powi(2)).sqrt()
            }
        }
    }
}

/// Points on the surface of a housing in its own frame, at most `h` apart.
fn surface_points(shape: &HousingShape, h: f64) -> Vec<Vec3> {
    let mut pts = Vec::new();
    let steps = |len: f64| (len / h).ceil().max(1.0) as usize;
    match *shape {
        HousingShape::Cylinder { radius_m, length_m } => {
            let na = steps(2.0 * std::f64::consts::PI * radius_m);
            let nz = steps(length_m);
            let nr = steps(radius_m);
            for i in 0..na {
                let a = 2.0 * std::f64::consts::PI * i as f64 / na as f64;
                for k in 0..=nz {
                    let z = -0.5 * length_m + length_m * k as f64 / nz as f64;
                    pts.push(Vec3::new(radius_m * a.cos(), radius_m * a.sin(), z));
                }
                for k in 0..nr {
                    let r = radius_m * k as f64 / nr as f64;
                    for z in [-0.5 * length_m, 0.5 * length_m] {
                        pts.push(Vec3::new(r * a.cos(), r * a.sin(), z));
                    }
                }
            }
        }
        HousingShape::Box { size_m } => {
            let n = [steps(size_m[0]), steps(size_m[1]), steps(size_m[2])];
            for i in 0..=n[0] {
                for j in 0..=n[1] {
                    for k in 0..=n[2] {
                        let on = [
                            i == 0 || i == n[0],
                            j == 0 || j == n[1],
                            k == 0 || k == n[2],
                        ];
                        if on.iter().any(|&b| b) {
                            pts.push(Vec3::new(
                                size_m[0] * (i as f64 / n[0] as f64 - 0.5),
                                size_m[1] * (j as f64 / n[1] as f64 - 0.5),
                                size_m[2] * (k as f64 / n[2] as f64 - 0.5),
                            ));
                        }
                    }
                }
            }
        }
    }
    pts
}

/// Independent check of a pose: `Err` names what is closer than `c`.
struct Independent<'a> {
    model: &'a ClearanceModel,
    mesh: &'a Mesh,
    led_points: Vec<Vec3>,
}

impl Independent<'_> {
    fn new<'a>(model: &'a ClearanceModel, mesh: &'a Mesh) -> Independent<'a> {
        Independent {
            model,
            mesh,
            led_points: surface_points(&model.light.shape, 1.5e-3),
        }
    }

    fn check(&self, s: &RigState) -> Result<(), String> {
        let c = self.model.clearance_m;
        let cam = place(&self.model.camera, &s.camera);
        let led = place(&self.model.light, &s.light);
        // housings: an upper estimate of their distance, from points of the
        // LED's surface in the camera housing's signed distance
        if (cam.centre - led.centre).norm() - cam.radius() - led.radius() < c {
            let d = self
                .led_points
                .iter()
                .map(|&p| cam.sdf(led.to_world(p)))
                .fold(f64::INFINITY, f64::min);
            if d < c {
                return Err(format!("housings {d} m apart"));
            }
        }
        let t = self.model.tank.unwrap();
        for (name, p) in [("camera", &cam), ("LED", &led)] {
            let walls = [
                (p.centre.x - t.min_m.x, -Vec3::X),
                (t.max_m[0] - p.centre.x, Vec3::X),
                (p.centre.y - t.min_m.y, -Vec3::Y),
                (t.max_m[1] - p.centre.y, Vec3::Y),
                (p.centre.z - t.min_m.z, -Vec3::Z),
            ];
            for (gap, n) in walls {
                let d = gap - p.extent(n);
                if d < c {
                    return Err(format!("{name} housing {d} m from a wall"));
                }
            }
        }
        for (which, name, dev) in [
            (distance::Device::Camera, "camera", &s.camera),
            (distance::Device::Light, "LED", &s.light),
        ] {
            // a housing far above the relief's top needs no query
            let top = self
                .mesh
                .vertices()
                .iter()
                .map(|v| v.z)
                .fold(f64::MIN, f64::max);
            let p = place(
                if which == distance::Device::Camera {
                    &self.model.camera
                } else {
                    &self.model.light
                },
                dev,
            );
            if p.centre.z - p.radius() > top + c {
                continue;
            }
            let d = self.model.mesh_distance_m(which, dev).unwrap();
            if d < c {
                return Err(format!("{name} housing {d} m from the mesh"));
            }
        }
        Ok(())
    }
}

fn random_device(rng: &mut ChaCha8Rng, near: Option<Vec3>, max_tilt: f64) -> DeviceState {
    let position_m = match near {
        None => Vec3::new(
            rng.gen_range(-0.42..0.42),
            rng.gen_range(-0.32..0.32),
            rng.gen_range(0.0..0.35),
        ),
        Some(c) => {
            c + Vec3::new(
                rng.gen_range(-0.12..0.12),
                rng.gen_range(-0.12..0.12),
                rng.gen_range(-0.06..0.06),
            )
        }
    };
    let tilted = rng.gen_bool(0.5);
    let direction = if tilted {
        direction_from_tilts(
            rng.gen_range(-max_tilt..max_tilt),
            rng.gen_range(-max_tilt..max_tilt),
        )
    } else {
        -Vec3::Z
    };
    DeviceState {
        position_m,
        direction,
    }
}

fn random_state(rng: &mut ChaCha8Rng) -> RigState {
    let camera = random_device(rng, None, 0.5);
    let light = random_device(rng, Some(camera.position_m), 0.8);
    RigState { camera, light }
}

/// A random move from `a`: both carriages by up to 15 cm, tilts kept or
/// changed.
fn random_target(rng: &mut ChaCha8Rng, a: &RigState) -> RigState {
    let mut step = |d: &DeviceState, max_tilt: f64| {
        let mut n = random_device(rng, Some(d.position_m), max_tilt);
        n.position_m = d.position_m
            + Vec3::new(
                rng.gen_range(-0.15..0.15),
                rng.gen_range(-0.15..0.15),
                rng.gen_range(-0.05..0.05),
            );
        if rng.gen_bool(0.5) {
            n.direction = d.direction;
        }
        n
    };
    RigState {
        camera: step(&a.camera, 0.5),
        light: step(&a.light, 0.8),
    }
}

#[test]
fn accepted_poses_are_clear_by_an_independent_distance() {
    let mesh = relief();
    let models = [default_model(&mesh), boxed_model(&mesh)];
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (mut accepted, mut refused) = (0, 0);
    for i in 0..10_000 {
        let model = &models[i % 2];
        let ind = Independent::new(model, &mesh);
        let s = random_state(&mut rng);
        match model.check_pose(&s) {
            Ok(()) => {
                accepted += 1;
                if let Err(e) = ind.check(&s) {
                    panic!("pose {i} accepted but {e}: {s:?}");
                }
            }
            Err(ClearanceError::TooClose { .. }) => refused += 1,
            Err(e) => panic!("pose {i}: {e}"),
        }
    }
    // both outcomes are exercised
    assert!(
        accepted > 2_000 && refused > 2_000,
        "{accepted} accepted, {refused} refused"
    );
}

#[test]
fn accepted_moves_are_clear_at_every_fine_sample() {
    let mesh = relief();
    let models = [default_model(&mesh), boxed_model(&mesh)];
    let inds = [
        Independent::new(&models[0], &mesh),
        Independent::new(&models[1], &mesh),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let (mut accepted, mut refused_along) = (0, 0);
    let mut n = 0;
    while n < 10_000 {
        let k = n % 2;
        let a = random_state(&mut rng);
        if models[k].check_pose(&a).is_err() {
            continue;
        }
        let b = random_target(&mut rng, &a);
        if models[k].check_pose(&b).is_err() {
            continue;
        }
        n += 1;
        let timing = if n % 3 == 0 {
            Timing::Independent
        } else {
            Timing::Together
        };
        match models[k].check_move(&a, &b, timing) {
            Ok(()) => {
                accepted += 1;
                let steps = 48;
                let grid: Vec<(f64, f64)> = match timing {
                    Timing::Together => (0..=steps)
                        .map(|i| (i as f64 / steps as f64, i as f64 / steps as f64))
                        .collect(),
                    Timing::Independent => (0..=16)
                        .flat_map(|i| (0..=16).map(move |j| (i as f64 / 16.0, j as f64 / 16.0)))
                        .collect(),
                };
                for (s, t) in grid {
                    let at = RigState {
                        camera: pose::lerp(&a.camera, &b.camera, s),
                        light: pose::lerp(&a.light, &b.light, t),
                    };
                    if let Err(e) = inds[k].check(&at) {
                        panic!(
                            "move {n} ({timing:?}) accepted but at ({s}, {t}) {e}: {a:?} -> {b:?}"
                        );
                    }
                }
            }
            Err(ClearanceError::TooClose { .. }) => refused_along += 1,
            Err(e) => panic!("move {n}: {e}"),
        }
    }
    // end poses are clear, so a refusal is a collision along the way
    assert!(
        accepted > 2_000 && refused_along > 500,
        "{accepted} accepted, {refused_along} refused along the way"
    );
}

// long: one test scenario: a light beside the camera, the straight move through it, the routed one, the detour without room, the joint move
#[test]
fn a_light_beside_the_camera_is_refused_and_the_move_through_it_too() {
    let mesh = relief();
    let m = default_model(&mesh);
    let down = -Vec3::Z;
    let dev = |x: f64, y: f64| DeviceState {
        position_m: Vec3::new(x, y, 0.2),
        direction: down,
    };
    // radii 29 + 16 mm, clearance 5 mm: centres 50 mm apart at least
    let at = |dx: f64| RigState {
        camera: dev(0.0, 0.0),
        light: dev(dx, 0.0),
    };
    assert!(matches!(
        m.check_pose(&at(0.02)),
        Err(ClearanceError::TooClose {
            pair: Pair::CameraLight,
            ..
        })
    ));
    assert!(m.check_pose(&at(0.0495)).is_err());
    assert!(m.check_pose(&at(0.0505)).is_ok());
    // from +6 cm to -6 cm straight through the camera: refused, though
    // both ends are clear; routed, it goes round in legs
    assert!(m
        .check_move(&at(0.06), &at(-0.06), Timing::Together)
        .is_err());
    let anywhere = |_: &RigState| true;
    let r = route(
        &m,
        &at(0.06),
        &at(-0.06),
        Timing::Together,
        false,
        &anywhere,
    )
    .unwrap();
    // the camera stays, so no leg order helps: a detour round it
    assert_eq!(r.waypoints.len(), 3, "{r:?}");
    for w in r.waypoints.windows(2) {
        assert!(m.check_move(&w[0], &w[1], Timing::Together).is_ok());
    }
    // without room for the detour: refused
    let nowhere = |s: &RigState| s.light.position_m.y.abs() + s.camera.position_m.y.abs() < 1e-9;
    assert!(route(&m, &at(0.06), &at(-0.06), Timing::Together, false, &nowhere).is_err());
    let from = RigState {
        camera: dev(0.0, 0.0),
        light: dev(0.06, 0.0),
    };
    let to = RigState {
        camera: dev(0.12, 0.0),
        light: dev(0.18, 0.0),
    };
    // camera and light move together 12 cm along x: the camera's path
    // crosses the light's start only if the light waits
    assert!(m.check_move(&from, &to, Timing::Together).is_ok());
    assert!(m.check_move(&from, &to, Timing::Independent).is_err());
    let r = route(&m, &from, &to, Timing::Independent, false, &anywhere).unwrap();
    assert_eq!(r.waypoints.len(), 2, "light first, then the camera");
    assert_eq!(r.waypoints[0].light, to.light);
    // out of the parking pose: both start on the same point
    let parked = RigState {
        camera: dev(0.0, 0.0),
        light: dev(0.0, 0.0),
    };
    assert!(route(&m, &parked, &from, Timing::Together, false, &anywhere).is_err());
    assert!(route(&m, &parked, &from, Timing::Together, true, &anywhere).is_ok());
    // the walls and the relief
    assert!(m
        .check_pose(&RigState {
            camera: dev(0.33, 0.0),
            light: dev(0.0, 0.1)
        })
        .is_err());
    let low = RigState {
        camera: DeviceState {
            position_m: Vec3::new(0.05, 0.0, 0.1),
            direction: down,
        },
        light: dev(0.0, 0.15),
    };
    assert!(matches!(
        m.check_pose(&low),
        Err(ClearanceError::TooClose {
            pair: Pair::CameraMesh,
            ..
        })
    ));
}

#[test]
fn bad_housings_are_refused_not_panicked_on() {
    let (c, l) = default_housings();
    let bad = Housing {
        shape: HousingShape::Cylinder {
            radius_m: f64::NAN,
            length_m: 0.1,
        },
        ..l
    };
    assert!(ClearanceModel::new(c, bad, None, None, 0.005).is_err());
    assert!(ClearanceModel::new(c, l, None, None, 0.0).is_err());
    let m = ClearanceModel::new(c, l, None, None, 0.005).unwrap();
    let s = RigState {
        camera: DeviceState {
            position_m: Vec3::new(f64::NAN, 0.0, 0.0),
            direction: -Vec3::Z,
        },
        light: DeviceState {
            position_m: Vec3::new(0.1, 0.0, 0.0),
            direction: -Vec3::Z,
        },
    };
    assert!(matches!(
        m.check_pose(&s),
        Err(ClearanceError::NotFinite(_))
    ));
}
