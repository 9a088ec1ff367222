//! Built-in scenes: the reference set-ups of the paper (`hills`, `cube`,
//! `tank`) as meshes with a detailed ground-truth albedo, the medium, and
//! the camera path and light baselines that the planning code starts from.
//!
//! World frame: metres, z up, the surface's base level at z = 0, cameras
//! above it looking straight down.

pub mod pattern;
pub mod primitives;

use std::sync::Arc;

use crate::geometry::mesh::Mesh;
use crate::geometry::surface::{Albedo, Surface};
use crate::math::Vec3;

pub use pattern::{albedo_pattern, PatternSpec, ALBEDO_RANGE};
pub use primitives::{box_mesh, heightfield, plane};

/// Names accepted by [`builtin`].
pub const BUILTIN_NAMES: &[&str] = &["hills", "cube", "tank"];

/// Where the light points in the reference set-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LightAim {
    /// Straight down (-z), like the camera.
    StraightDown,
    /// At the point where the camera's optical axis meets the surface.
    AtViewCentre,
}

/// The paper's acquisition set-up for a scene, as plain data for the
/// planning code. The camera looks straight down at every position.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReferenceSetup {
    /// Camera (and light) altitude above the surface's base level z = 0, m.
    pub altitude_m: f64,
    /// Camera positions of the path, world frame, m; index 0 is v(0).
    pub camera_positions_m: Vec<Vec3>,
    /// Light position minus camera position in the fixed-baseline scan, m.
    pub fixed_baseline_m: Vec3,
    /// Light position minus camera position at the initial view v(0), m.
    pub initial_baseline_m: Vec3,
    /// Number of views, `camera_positions_m.len()`.
    pub view_count: usize,
    /// Where the light points in the fixed-baseline scan.
    pub light_aim: LightAim,
}

/// A built-in scene: surface with ground-truth albedo, medium and set-up.
#[derive(Debug, Clone)]
pub struct BuiltinScene {
    pub name: &'static str,
    pub surface: Surface,
    /// `(beta_per_m, g)`: extinction coefficient [1/m] and Henyey-Greenstein
    /// anisotropy of the water.
    pub medium: (f64, f64),
    pub setup: ReferenceSetup,
}

/// The built-in scene called `name` (one of [`BUILTIN_NAMES`]).
pub fn builtin(name: &str) -> Option<BuiltinScene> {
    match name {
        "hills" => Some(hills()),
        "cube" => Some(cube()),
        "tank" => Some(tank()),
        _ => None,
    }
}

/// `n` camera positions at `altitude_m`, y = 0, uniformly spaced in x from
/// `x_first_m` to `x_last_m`.
fn straight_path(n: usize, x_first_m: f64, x_last_m: f64, altitude_m: f64) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let t = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.0
            };
            Vec3::new(x_first_m + (x_last_m - x_first_m) * t, 0.0, altitude_m)
        })
        .collect()
}

/// A Gaussian bump: `(x_m, y_m, height_m, sigma_m)`.
type Bump = (f64, f64, f64, f64);

fn gaussian(b: &Bump, x: f64, y: f64) -> f64 {
    let (cx, cy, h, s) = *b;
    h * (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * s * s)).exp()
}

/// The hills of the `hills` scene, `(x_m, y_m, height_m, sigma_m)`.
pub const HILLS: [Bump; 3] = [
    (-0.32, 0.06, 0.12, 0.07),
    (0.02, -0.07, 0.15, 0.08),
    (0.33, 0.08, 0.10, 0.06),
];

/// Height of the `hills` floor at `(x, y)`, m.
pub fn hills_height(x_m: f64, y_m: f64) -> f64 {
    HILLS.iter().map(|b| gaussian(b, x_m, y_m)).sum()
}

/// Paper simulation 1: a 1.2 m x 0.6 m floor (6 mm cells, 40 000 faces)
/// with three Gaussian hills 0.10-0.15 m high; a straight path along x,
/// 0.40 m up, 8 views 0.12 m apart; beta = 5 /m, g = 0.6; initial baseline
/// 2 cm, fixed baseline 12 cm along +x with the light aimed at the view
/// centre.
pub fn hills() -> BuiltinScene {
    let mesh = heightfield(-0.6, -0.3, 1.2, 0.6, 200, 100, hills_height, "hills");
    let spec = PatternSpec::with_patch("hills-albedo", [-0.20, -0.04, -0.12, 0.04], 0x4849_4c4c);
    let altitude_m = 0.40;
    let path = straight_path(8, -0.42, 0.42, altitude_m);
    BuiltinScene {
        name: "hills",
        surface: Surface::new(mesh, albedo_pattern(&spec)),
        medium: (5.0, 0.6),
        setup: ReferenceSetup {
            altitude_m,
            view_count: path.len(),
            camera_positions_m: path,
            fixed_baseline_m: Vec3::new(0.12, 0.0, 0.0),
            initial_baseline_m: Vec3::new(0.02, 0.0, 0.0),
            light_aim: LightAim::AtViewCentre,
        },
    }
}

/// Edge of the `cube` scene's cube, m.
pub const CUBE_EDGE_M: f64 = 0.28;

/// Paper simulation 2: a 0.28 m cube resting on a 1.6 m x 1.2 m floor,
/// both in 2 cm cells (the floor has no faces under the cube and shares
/// the cube's bottom edges); 6 views 0.84 m above the floor along x over
/// the cube; beta = 2.5 /m, g = 0.6; baseline 0.34 m along +x.
///
/// Albedo charts: the floor and the cube's top use world (x, y); the side
/// faces use (y, z) or (x, z), each offset so that no two faces repeat.
pub fn cube() -> BuiltinScene {
    let (edge, cell) = (CUBE_EDGE_M, 0.02);
    let (half_x, half_y) = (0.8, 0.6);
    let mut b = primitives::MeshBuilder::new();
    let (nx, ny) = (80usize, 60usize);
    let gx = |i: usize| -half_x + cell * i as f64;
    let gy = |j: usize| -half_y + cell * j as f64;
    for j in 0..ny {
        for i in 0..nx {
            let (cx, cy) = (gx(i) + 0.5 * cell, gy(j) + 0.5 * cell);
            if cx.abs() < 0.5 * edge && cy.abs() < 0.5 * edge {
                continue; // under the cube
            }
            b.quad(
                Vec3::new(gx(i), gy(j), 0.0),
                Vec3::new(gx(i + 1), gy(j), 0.0),
                Vec3::new(gx(i + 1), gy(j + 1), 0.0),
                Vec3::new(gx(i), gy(j + 1), 0.0),
            );
        }
    }
    let n = (edge / cell).round() as usize;
    primitives::add_box(
        &mut b,
        Vec3::new(0.0, 0.0, 0.5 * edge),
        Vec3::splat(edge),
        n,
        true,
    );
    let mesh: Mesh = b.build("cube");

    let spec = PatternSpec::with_patch("cube-albedo", [-0.36, -0.06, -0.24, 0.06], 0x4355_4245);
    let h = 0.5 * edge;
    let tol = 1e-6;
    let s = spec.clone();
    let f = move |p: Vec3| {
        let on_side = p.z > tol && p.z < edge - tol;
        if on_side && (p.x.abs() - h).abs() < tol && p.y.abs() <= h + tol {
            let offset = if p.x > 0.0 { 2.0 } else { 2.5 };
            s.value(p.y, p.z + offset)
        } else if on_side && (p.y.abs() - h).abs() < tol && p.x.abs() <= h + tol {
            let offset = if p.y > 0.0 { 3.0 } else { 3.5 };
            s.value(p.x, p.z + offset)
        } else {
            s.value(p.x, p.y)
        }
    };
    let albedo = Albedo::Procedural {
        name: spec.name.clone(),
        f: Arc::new(f),
    };
    let altitude_m = 0.84;
    let path = straight_path(6, -0.40, 0.40, altitude_m);
    BuiltinScene {
        name: "cube",
        surface: Surface::new(mesh, albedo),
        medium: (2.5, 0.6),
        setup: ReferenceSetup {
            altitude_m,
            view_count: path.len(),
            camera_positions_m: path,
            fixed_baseline_m: Vec3::new(0.34, 0.0, 0.0),
            initial_baseline_m: Vec3::new(0.34, 0.0, 0.0),
            light_aim: LightAim::AtViewCentre,
        },
    }
}

/// Bumps of the `tank` relief, `(x_m, y_m, height_m, sigma_m)`.
pub const TANK_BUMPS: [Bump; 3] = [
    (-0.16, 0.07, 0.032, 0.03),
    (0.13, -0.08, 0.028, 0.025),
    (0.18, 0.09, 0.018, 0.018),
];
/// The ridge of the `tank` relief: from `(x, y)` to `(x, y)`, height and
/// cross-section sigma, m.
pub const TANK_RIDGE: ((f64, f64), (f64, f64), f64, f64) =
    ((-0.20, -0.11), (0.02, 0.11), 0.024, 0.012);
/// The pit of the `tank` relief: centre, depth (positive down) and sigma, m.
pub const TANK_PIT: (f64, f64, f64, f64) = (0.07, 0.01, 0.012, 0.02);

/// Height of the `tank` relief at `(x, y)`, m (base level 0).
pub fn tank_height(x_m: f64, y_m: f64) -> f64 {
    let bumps: f64 = TANK_BUMPS.iter().map(|b| gaussian(b, x_m, y_m)).sum();
    let ((ax, ay), (bx, by), rh, rs) = TANK_RIDGE;
    let (dx, dy) = (bx - ax, by - ay);
    let t = (((x_m - ax) * dx + (y_m - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    let d2 = (x_m - ax - t * dx).powi(2) + (y_m - ay - t * dy).powi(2);
    let ridge = rh * (-d2 / (2.0 * rs * rs)).exp();
    let (px, py, pd, ps) = TANK_PIT;
    let pit = gaussian(&(px, py, pd, ps), x_m, y_m);
    bumps + ridge - pit
}

/// The paper's experiment: a 0.5 m x 0.3 m relief model (200 x 120 cells
/// of 2.5 mm, 48 000 faces) with three bumps, a ridge and a pit, about
/// 4.4 cm of relief; camera and light 0.20 m above the base level, both
/// facing straight down; 11 views (v(0) and 10 more) 3 cm apart along x;
/// fixed baseline 6 cm along +x, also used at v(0). The paper measured the
/// milky water's beta and g in situ and does not print them; the design
/// values beta = 5 /m, g = 0.6 stand in.
pub fn tank() -> BuiltinScene {
    let mesh = heightfield(-0.25, -0.15, 0.5, 0.3, 200, 120, tank_height, "tank");
    let spec = PatternSpec::with_patch("tank-albedo", [-0.06, 0.05, -0.01, 0.10], 0x5441_4e4b);
    let altitude_m = 0.20;
    let path = straight_path(11, -0.15, 0.15, altitude_m);
    BuiltinScene {
        name: "tank",
        surface: Surface::new(mesh, albedo_pattern(&spec)),
        medium: (5.0, 0.6),
        setup: ReferenceSetup {
            altitude_m,
            view_count: path.len(),
            camera_positions_m: path,
            fixed_baseline_m: Vec3::new(0.06, 0.0, 0.0),
            initial_baseline_m: Vec3::new(0.06, 0.0, 0.0),
            light_aim: LightAim::StraightDown,
        },
    }
}

#[cfg(test)]
mod tests;
