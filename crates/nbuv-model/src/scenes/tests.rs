//! Tests of the built-in scenes. Expected values come from the scene
//! specifications (sizes, heights, counts), not from the code under test.

use super::primitives::tests::edge_counts;
use super::*;

fn near(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// Height of the vertex nearest to `(x, y)`.
fn height_near(mesh: &Mesh, x: f64, y: f64) -> f64 {
    mesh.vertices()
        .iter()
        .min_by(|a, b| {
            let da = (a.x - x).powi(2) + (a.y - y).powi(2);
            let db = (b.x - x).powi(2) + (b.y - y).powi(2);
            da.total_cmp(&db)
        })
        .unwrap()
        .z
}

/// Albedo sampled every 1 mm over `[x0, x1] x [y0, y1]` at height `z(x, y)`,
/// as rows along x.
fn albedo_grid(
    albedo: &Albedo,
    [x0, y0, x1, y1]: [f64; 4],
    z: impl Fn(f64, f64) -> f64,
) -> Vec<Vec<f64>> {
    let step = 0.001;
    let nx = ((x1 - x0) / step).round() as usize;
    let ny = ((y1 - y0) / step).round() as usize;
    (0..ny)
        .map(|j| {
            let y = y0 + (j as f64 + 0.5) * step;
            (0..nx)
                .map(|i| {
                    let x = x0 + (i as f64 + 0.5) * step;
                    albedo.at(Vec3::new(x, y, z(x, y)), 0)
                })
                .collect()
        })
        .collect()
}

/// Number of `tile` x `tile` sample windows and how many of them have an
/// albedo range above `swing`.
fn windows_with_swing(grid: &[Vec<f64>], tile: usize, swing: f64) -> (usize, usize) {
    let (mut total, mut hits) = (0, 0);
    for tj in 0..grid.len() / tile {
        for ti in 0..grid[0].len() / tile {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for row in &grid[tj * tile..(tj + 1) * tile] {
                for &a in &row[ti * tile..(ti + 1) * tile] {
                    lo = lo.min(a);
                    hi = hi.max(a);
                }
            }
            total += 1;
            if hi - lo > swing {
                hits += 1;
            }
        }
    }
    (total, hits)
}

/// The common albedo requirements on a sampled footprint: in [0.05, 0.95],
/// a swing of more than 0.3 within 3 cm in at least half the windows and
/// within 1 cm somewhere, and one dark (~0.1) rectangle at least 4 cm on a
/// side.
fn check_albedo_detail(name: &str, grid: &[Vec<f64>]) {
    for row in grid {
        for &a in row {
            assert!(
                (0.05..=0.95).contains(&a),
                "{name}: albedo {a} out of range"
            );
        }
    }
    let (total, hits) = windows_with_swing(grid, 30, 0.3);
    assert!(
        hits * 2 >= total,
        "{name}: only {hits} of {total} 3 cm windows vary by > 0.3"
    );
    let (_, fine) = windows_with_swing(grid, 10, 0.3);
    assert!(fine > 0, "{name}: no 1 cm window varies by > 0.3");

    // The dark patch: every sample below 0.15 lies in one filled rectangle.
    let (mut i0, mut i1, mut j0, mut j1, mut n, mut sum) = (usize::MAX, 0, usize::MAX, 0, 0, 0.0);
    for (j, row) in grid.iter().enumerate() {
        for (i, &a) in row.iter().enumerate() {
            if a < 0.15 {
                (i0, i1, j0, j1) = (i0.min(i), i1.max(i), j0.min(j), j1.max(j));
                n += 1;
                sum += a;
            }
        }
    }
    assert!(n > 0, "{name}: no dark patch");
    let (w, h) = (i1 - i0 + 1, j1 - j0 + 1);
    assert!(w >= 40 && h >= 40, "{name}: dark patch only {w} x {h} mm");
    assert!(
        w <= 150 && h <= 150,
        "{name}: dark region {w} x {h} mm is not one patch"
    );
    assert!(
        n * 100 >= 99 * w * h,
        "{name}: dark region {w} x {h} mm is not filled ({n})"
    );
    assert!(
        near(sum / n as f64, 0.1, 0.02),
        "{name}: dark patch mean {}",
        sum / n as f64
    );
}

/// Per-face checks: every face's mean albedo and the albedo at every vertex
/// are inside [0.05, 0.95].
fn check_albedo_on_mesh(scene: &BuiltinScene) {
    let s = &scene.surface;
    for f in 0..s.mesh.face_count() {
        let m = s.face_mean_albedo(f);
        assert!(
            (0.05..=0.95).contains(&m),
            "{}: face {f} mean {m}",
            scene.name
        );
        for p in s.mesh.triangle(f) {
            let a = s.albedo.at(p, f as u32);
            assert!(
                (0.05..=0.95).contains(&a),
                "{}: face {f} at {p:?}: {a}",
                scene.name
            );
        }
    }
}

/// Uniform spacing of the path along x at the given altitude and y = 0.
fn check_straight_path(setup: &ReferenceSetup, views: usize, altitude_m: f64, spacing_m: f64) {
    assert_eq!(setup.view_count, views);
    assert_eq!(setup.camera_positions_m.len(), views);
    assert_eq!(setup.altitude_m, altitude_m);
    for (i, p) in setup.camera_positions_m.iter().enumerate() {
        assert!(
            near(p.z, altitude_m, 1e-12) && p.y == 0.0,
            "view {i}: {p:?}"
        );
        if i > 0 {
            let d = p.x - setup.camera_positions_m[i - 1].x;
            assert!(near(d, spacing_m, 1e-12), "view {i}: step {d}");
        }
    }
}

#[test]
fn builtin_names_resolve() {
    assert_eq!(BUILTIN_NAMES, ["hills", "cube", "tank"]);
    for &name in BUILTIN_NAMES {
        let s = builtin(name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(s.name, name);
        assert!(s.surface.mesh.face_count() < 60_000, "{name}");
        assert!(matches!(s.surface.albedo, Albedo::Procedural { .. }));
    }
    assert!(builtin("sphere").is_none());
    assert!(builtin("").is_none());
}

#[test]
fn hills_mesh_matches_the_specification() {
    let s = hills();
    let m = &s.surface.mesh;
    assert_eq!(m.face_count(), 2 * 200 * 100);
    let (lo, hi) = m.bounds();
    assert!(
        near(lo.x, -0.6, 1e-12) && near(hi.x, 0.6, 1e-12),
        "{lo:?} {hi:?}"
    );
    assert!(
        near(lo.y, -0.3, 1e-12) && near(hi.y, 0.3, 1e-12),
        "{lo:?} {hi:?}"
    );
    assert!(lo.z >= 0.0 && lo.z < 1e-3, "floor at z = 0: {}", lo.z);
    // The highest hill is 0.15 m.
    assert!(near(hi.z, 0.15, 1e-3), "{}", hi.z);
    // Cells of 6 mm: each triangle 0.006^2 / 2 in plan view.
    for f in 0..m.face_count() {
        let n = m.normals()[f];
        let plan_area = m.areas_m2()[f] * n.z;
        assert!(near(plan_area, 0.5 * 0.006 * 0.006, 1e-12), "face {f}");
    }
    // Hills of 0.12, 0.15 and 0.10 m at (-0.32, 0.06), (0.02, -0.07), (0.33, 0.08).
    for (x, y, h) in [(-0.32, 0.06, 0.12), (0.02, -0.07, 0.15), (0.33, 0.08, 0.10)] {
        let z = height_near(m, x, y);
        assert!(near(z, h, 1e-3), "hill at ({x}, {y}): {z}");
        // A hill, not a plateau: 20 cm away in x the floor is back near 0
        // (unless that is another hill's foot).
        assert!(height_near(m, x + 0.15, y + 0.2) < 0.2 * h, "({x}, {y})");
    }
    // Normals up everywhere; exactly up on the flat floor far from the hills.
    let mut flat = 0;
    for f in 0..m.face_count() {
        let n = m.normals()[f];
        assert!(n.z > 0.0, "face {f} faces down");
        if m.centroid(f).z < 1e-5 {
            assert!(n.z > 0.9999, "face {f}: {n:?}");
            flat += 1;
        }
    }
    assert!(flat > 1000, "{flat} flat faces");
}

#[test]
fn hills_setup_matches_the_paper() {
    let s = hills();
    assert_eq!(s.medium, (5.0, 0.6));
    check_straight_path(&s.setup, 8, 0.40, 0.12);
    assert_eq!(s.setup.initial_baseline_m, Vec3::new(0.02, 0.0, 0.0));
    assert_eq!(s.setup.fixed_baseline_m, Vec3::new(0.12, 0.0, 0.0));
    assert_eq!(s.setup.light_aim, LightAim::AtViewCentre);
    // Path centred over the floor; cameras and fixed-baseline lights stay over it.
    let first = s.setup.camera_positions_m[0].x;
    let last = s.setup.camera_positions_m[7].x;
    assert!(near(first + last, 0.0, 1e-12));
    assert!(first > -0.6 && last + 0.12 < 0.6);
}

#[test]
fn hills_albedo_has_detail_and_stays_in_range() {
    let s = hills();
    let grid = albedo_grid(&s.surface.albedo, [-0.6, -0.3, 0.6, 0.3], hills_height);
    check_albedo_detail("hills", &grid);
    check_albedo_on_mesh(&s);
}

#[test]
fn cube_mesh_matches_the_specification() {
    let s = cube();
    let m = &s.surface.mesh;
    let (lo, hi) = m.bounds();
    assert!((lo - Vec3::new(-0.8, -0.6, 0.0)).norm() < 1e-12, "{lo:?}");
    assert!((hi - Vec3::new(0.8, 0.6, 0.28)).norm() < 1e-12, "{hi:?}");
    let center = Vec3::new(0.0, 0.0, 0.14);
    let (mut cube_faces, mut cube_area, mut top_area) = (0, 0.0, 0.0);
    let (mut floor_faces, mut floor_area) = (0, 0.0);
    for f in 0..m.face_count() {
        let (c, n, a) = (m.centroid(f), m.normals()[f], m.areas_m2()[f]);
        // 2 cm cells everywhere: every triangle is half of 0.02^2.
        assert!(near(a, 0.0002, 1e-12), "face {f}: {a}");
        if c.z > 1e-9 {
            cube_faces += 1;
            cube_area += a;
            assert!((c - center).dot(n) > 0.0, "cube face {f} points inward");
            assert!(n.z > -0.5, "the cube has no bottom face");
            if n.z > 0.5 {
                assert!(near(c.z, 0.28, 1e-12));
                top_area += a;
            }
        } else {
            floor_faces += 1;
            floor_area += a;
            assert!((n - Vec3::Z).norm() < 1e-12, "floor face {f}: {n:?}");
            assert!(
                c.x.abs() > 0.14 || c.y.abs() > 0.14,
                "floor face {f} under the cube"
            );
        }
    }
    // Cube: 5 faces of 14 x 14 cells; floor: 80 x 60 cells less 14 x 14.
    assert_eq!(cube_faces, 5 * 14 * 14 * 2);
    assert_eq!(floor_faces, (80 * 60 - 14 * 14) * 2);
    assert!(near(cube_area, 5.0 * 0.28 * 0.28, 1e-9));
    assert!(near(top_area, 0.28 * 0.28, 1e-9));
    assert!(near(floor_area, 1.6 * 1.2 - 0.28 * 0.28, 1e-9));
    // The cube sits on the floor without a crack: the only edges with one
    // face are on the floor's outer rim.
    let (undirected, _) = edge_counts(m);
    let v = m.vertices();
    let rim = |p: Vec3| near(p.x.abs(), 0.8, 1e-12) || near(p.y.abs(), 0.6, 1e-12);
    for (&(a, b), &k) in &undirected {
        let (pa, pb) = (v[a as usize], v[b as usize]);
        if k == 1 {
            assert!(rim(pa) && rim(pb), "open edge {pa:?} - {pb:?}");
        } else {
            assert_eq!(k, 2, "edge {pa:?} - {pb:?} in {k} faces");
        }
    }
}

#[test]
fn cube_setup_matches_the_paper() {
    let s = cube();
    assert_eq!(s.medium, (2.5, 0.6));
    check_straight_path(&s.setup, 6, 0.84, 0.16);
    assert_eq!(s.setup.fixed_baseline_m, Vec3::new(0.34, 0.0, 0.0));
    let xs: Vec<f64> = s.setup.camera_positions_m.iter().map(|p| p.x).collect();
    assert!(
        xs[0] < -0.14 && xs[5] > 0.14,
        "the path passes over the cube: {xs:?}"
    );
    assert!(xs[5] + 0.34 < 0.8, "lights stay over the floor");
}

#[test]
fn cube_albedo_has_detail_on_floor_and_sides() {
    let s = cube();
    let a = &s.surface.albedo;
    let grid = albedo_grid(a, [-0.8, -0.6, 0.8, 0.6], |_, _| 0.0);
    check_albedo_detail("cube floor", &grid);
    check_albedo_on_mesh(&s);
    // Each side face (x = +-0.14 or y = +-0.14) varies with z and in
    // itself by > 0.3, and no two sides carry the same texture.
    let sides: [fn(f64, f64) -> Vec3; 4] = [
        |t, z| Vec3::new(0.14, t, z),
        |t, z| Vec3::new(-0.14, t, z),
        |t, z| Vec3::new(t, 0.14, z),
        |t, z| Vec3::new(t, -0.14, z),
    ];
    let mut samples = Vec::new();
    for side in sides {
        let mut vals = Vec::new();
        let mut varies_with_z = false;
        for i in 0..140 {
            let t = -0.1395 + i as f64 * 0.002;
            let column: Vec<f64> = (0..140)
                .map(|k| a.at(side(t, 0.001 + k as f64 * 0.002), 0))
                .collect();
            varies_with_z |= column.iter().any(|&x| (x - column[0]).abs() > 0.1);
            vals.extend(column);
        }
        let (lo, hi) = vals
            .iter()
            .fold((1.0f64, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
        assert!(varies_with_z, "side texture is constant along z");
        assert!(
            hi - lo > 0.3 && lo >= 0.05 && hi <= 0.95,
            "side range {lo}..{hi}"
        );
        samples.push(vals);
    }
    for i in 0..4 {
        for j in 0..i {
            assert_ne!(samples[i], samples[j], "sides {i} and {j} repeat");
        }
    }
}

#[test]
fn tank_mesh_matches_the_specification() {
    let s = tank();
    let m = &s.surface.mesh;
    assert_eq!(m.face_count(), 2 * 200 * 120);
    let (lo, hi) = m.bounds();
    assert!(near(lo.x, -0.25, 1e-12) && near(hi.x, 0.25, 1e-12));
    assert!(near(lo.y, -0.15, 1e-12) && near(hi.y, 0.15, 1e-12));
    let relief = hi.z - lo.z;
    assert!((0.03..=0.05).contains(&relief), "relief {relief} m");
    assert!(m.normals().iter().all(|n| n.z > 0.0), "normals up");
    // A pit about 12 mm deep near (0.07, 0.01).
    let deepest = m
        .vertices()
        .iter()
        .min_by(|a, b| a.z.total_cmp(&b.z))
        .unwrap();
    assert!(deepest.z < -0.010 && deepest.z > -0.013, "{deepest:?}");
    assert!(
        near(deepest.x, 0.07, 0.01) && near(deepest.y, 0.01, 0.01),
        "{deepest:?}"
    );
    // A ridge along (-0.20, -0.11) - (0.02, 0.11), 24 mm high: high on its
    // crest a quarter of the way along, low 3 cm to either side.
    let (cx, cy) = (-0.145, -0.055);
    assert!(height_near(m, cx, cy) > 0.02, "{}", height_near(m, cx, cy));
    let off = 0.03 / 2f64.sqrt();
    assert!(height_near(m, cx + off, cy - off) < 0.004);
    assert!(height_near(m, cx - off, cy + off) < 0.004);
    // Bumps of 32, 28 and 18 mm.
    for (x, y, h) in [
        (-0.16, 0.07, 0.032),
        (0.13, -0.08, 0.028),
        (0.18, 0.09, 0.018),
    ] {
        assert!(near(height_near(m, x, y), h, 1e-3), "bump at ({x}, {y})");
    }
    // The rim of the model is back at the base level.
    assert!(near(height_near(m, -0.25, -0.15), 0.0, 1e-4));
    assert!(near(height_near(m, 0.25, 0.15), 0.0, 1e-3));
}

#[test]
fn tank_setup_matches_the_paper() {
    let s = tank();
    assert_eq!(s.medium, (5.0, 0.6));
    check_straight_path(&s.setup, 11, 0.20, 0.03);
    assert_eq!(s.setup.fixed_baseline_m, Vec3::new(0.06, 0.0, 0.0));
    assert_eq!(s.setup.light_aim, LightAim::StraightDown);
    let p = &s.setup.camera_positions_m;
    assert!(p[0].x > -0.25 && p[10].x + 0.06 < 0.25, "over the model");
}

#[test]
fn tank_albedo_has_detail_and_stays_in_range() {
    let s = tank();
    let grid = albedo_grid(&s.surface.albedo, [-0.25, -0.15, 0.25, 0.15], tank_height);
    check_albedo_detail("tank", &grid);
    check_albedo_on_mesh(&s);
}

#[test]
fn scenes_are_deterministic() {
    for &name in BUILTIN_NAMES {
        let (a, b) = (builtin(name).unwrap(), builtin(name).unwrap());
        assert_eq!(a.surface.mesh, b.surface.mesh);
        assert_eq!(a.setup, b.setup);
        for k in 0..2000 {
            let p = Vec3::new(-0.2 + k as f64 * 0.0002, 0.1 - k as f64 * 0.0001, 0.0);
            assert_eq!(a.surface.albedo.at(p, 0), b.surface.albedo.at(p, 0));
        }
    }
}
