//! Mesh primitives for the built-in scenes: a horizontal grid, a
//! heightfield and a closed, subdivided box. All faces are counter-clockwise
//! seen from the front (the water side): up for floors, outward for boxes.

use std::collections::HashMap;

use crate::geometry::mesh::Mesh;
use crate::math::Vec3;

/// Collects vertices (merged when they coincide to 1 nm) and faces.
#[derive(Debug, Default)]
pub(crate) struct MeshBuilder {
    vertices: Vec<Vec3>,
    faces: Vec<[i64; 3]>,
    index: HashMap<[i64; 3], i64>,
}

/// Vertex merge resolution, m.
const MERGE_QUANTUM_M: f64 = 1e-9;

impl MeshBuilder {
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Index of the vertex at `p`, added if no vertex lies within 1 nm grid.
    pub(crate) fn vertex(&mut self, p: Vec3) -> i64 {
        let key = [
            (p.x / MERGE_QUANTUM_M).round() as i64,
            (p.y / MERGE_QUANTUM_M).round() as i64,
            (p.z / MERGE_QUANTUM_M).round() as i64,
        ];
        let next = self.vertices.len() as i64;
        *self.index.entry(key).or_insert_with(|| {
            self.vertices.push(p);
            next
        })
    }

    /// A quad `a b c d`, counter-clockwise seen from its front, as the two
    /// triangles `a b c` and `a c d`.
    pub(crate) fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
        let (a, b, c, d) = (
            self.vertex(a),
            self.vertex(b),
            self.vertex(c),
            self.vertex(d),
        );
        self.faces.push([a, b, c]);
        self.faces.push([a, c, d]);
    }

    /// Validate into a mesh; the primitives only produce valid faces, so a
    /// failure is a bug (or absurd arguments) and panics with the reason.
    pub(crate) fn build(self, name: &str) -> Mesh {
        Mesh::new(self.vertices, self.faces, name)
            .unwrap_or_else(|e| panic!("built-in mesh {name:?} is invalid: {e}"))
    }
}

fn check_grid(what: &str, size_x_m: f64, size_y_m: f64, cells_x: usize, cells_y: usize) {
    assert!(
        size_x_m > 0.0 && size_y_m > 0.0 && size_x_m.is_finite() && size_y_m.is_finite(),
        "{what}: sizes must be positive and finite, got {size_x_m} x {size_y_m} m"
    );
    assert!(
        cells_x > 0 && cells_y > 0,
        "{what}: needs at least one cell per axis, got {cells_x} x {cells_y}"
    );
}

/// A horizontal grid centred on `center`, `size_x_m` x `size_y_m`, with
/// `cells_x` x `cells_y` cells of two triangles each, facing +z.
///
/// # Panics
/// If a size is not positive or a cell count is zero.
pub fn plane(center: Vec3, size_x_m: f64, size_y_m: f64, cells_x: usize, cells_y: usize) -> Mesh {
    check_grid("plane", size_x_m, size_y_m, cells_x, cells_y);
    let z = center.z;
    heightfield(
        center.x - 0.5 * size_x_m,
        center.y - 0.5 * size_y_m,
        size_x_m,
        size_y_m,
        cells_x,
        cells_y,
        |_, _| z,
        "plane",
    )
}

/// A heightfield `z = h(x, y)` over `[x0_m, x0_m + size_x_m] x [y0_m, y0_m +
/// size_y_m]` (metres) sampled at the corners of `cells_x` x `cells_y` cells;
/// each cell is two triangles, all facing up (+z component of the normal
/// positive). Vertex `(i, j)` (column `i`, row `j`) has index
/// `j * (cells_x + 1) + i`.
///
/// # Panics
/// If a size is not positive, a cell count is zero or `h` is not finite.
#[allow(clippy::too_many_arguments)]
pub fn heightfield(
    x0_m: f64,
    y0_m: f64,
    size_x_m: f64,
    size_y_m: f64,
    cells_x: usize,
    cells_y: usize,
    h: impl Fn(f64, f64) -> f64,
    name: &str,
) -> Mesh {
    check_grid(name, size_x_m, size_y_m, cells_x, cells_y);
    let nx = cells_x + 1;
    let mut vertices = Vec::with_capacity(nx * (cells_y + 1));
    for j in 0..=cells_y {
        let y = y0_m + size_y_m * j as f64 / cells_y as f64;
        for i in 0..=cells_x {
            let x = x0_m + size_x_m * i as f64 / cells_x as f64;
            vertices.push(Vec3::new(x, y, h(x, y)));
        }
    }
    let mut faces = Vec::with_capacity(2 * cells_x * cells_y);
    for j in 0..cells_y {
        for i in 0..cells_x {
            let v00 = (j * nx + i) as i64;
            let v10 = v00 + 1;
            let v01 = v00 + nx as i64;
            let v11 = v01 + 1;
            // Counter-clockwise seen from above.
            faces.push([v00, v10, v11]);
            faces.push([v00, v11, v01]);
        }
    }
    Mesh::new(vertices, faces, name)
        .unwrap_or_else(|e| panic!("heightfield {name:?} is invalid: {e}"))
}

/// Add the faces of an axis-aligned box to `b`, each face split into
/// `n` x `n` cells, normals outward. `skip_bottom` leaves out the -z face
/// (a box resting on a floor).
pub(crate) fn add_box(b: &mut MeshBuilder, center: Vec3, size: Vec3, n: usize, skip_bottom: bool) {
    // Lattice coordinate k in 0..=n along `axis`; computed one way only so
    // that the faces meeting at an edge share bit-identical vertices.
    let coord = |axis: usize, k: usize| -> f64 {
        center.axis(axis) - 0.5 * size.axis(axis) + size.axis(axis) * k as f64 / n as f64
    };
    for axis in 0..3 {
        for side in [0, n] {
            if skip_bottom && axis == 2 && side == 0 {
                continue;
            }
            // e_u x e_v = e_axis: (u, v) counter-clockwise seen from +axis.
            let (mut u, mut v) = ((axis + 1) % 3, (axis + 2) % 3);
            if side == 0 {
                std::mem::swap(&mut u, &mut v);
            }
            let point = |p: usize, q: usize| {
                let mut c = [0.0; 3];
                c[axis] = coord(axis, side);
                c[u] = coord(u, p);
                c[v] = coord(v, q);
                Vec3::from_array(c)
            };
            for p in 0..n {
                for q in 0..n {
                    b.quad(
                        point(p, q),
                        point(p + 1, q),
                        point(p + 1, q + 1),
                        point(p, q + 1),
                    );
                }
            }
        }
    }
}

/// A closed axis-aligned box centred on `center` with edge lengths `size`
/// (metres), each face split into `subdivisions` x `subdivisions` cells of
/// two triangles; normals point outward and vertices are shared, so every
/// edge belongs to exactly two faces.
///
/// # Panics
/// If a size is not positive or `subdivisions` is zero.
pub fn box_mesh(center: Vec3, size: Vec3, subdivisions: usize) -> Mesh {
    assert!(
        size.x > 0.0 && size.y > 0.0 && size.z > 0.0 && size.is_finite(),
        "box_mesh: sizes must be positive, got {size:?}"
    );
    assert!(
        subdivisions > 0,
        "box_mesh: subdivisions must be at least 1"
    );
    let mut b = MeshBuilder::new();
    add_box(&mut b, center, size, subdivisions, false);
    b.build("box")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Undirected edge -> number of faces using it, and directed edge counts.
    #[allow(clippy::type_complexity)]
    pub(crate) fn edge_counts(
        m: &Mesh,
    ) -> (HashMap<(u32, u32), usize>, HashMap<(u32, u32), usize>) {
        let mut undirected = HashMap::new();
        let mut directed = HashMap::new();
        for f in m.faces() {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *undirected.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                *directed.entry((a, b)).or_insert(0) += 1;
            }
        }
        (undirected, directed)
    }

    #[test]
    fn plane_faces_up_with_exact_area_and_bounds() {
        let m = plane(Vec3::new(1.0, -2.0, -0.5), 0.6, 0.3, 6, 3);
        assert_eq!(m.face_count(), 2 * 6 * 3);
        assert_eq!(m.vertices().len(), 7 * 4);
        assert!((m.total_area_m2() - 0.18).abs() < 1e-12);
        for n in m.normals() {
            assert!((*n - Vec3::Z).norm() < 1e-12, "{n:?}");
        }
        let (lo, hi) = m.bounds();
        assert!((lo - Vec3::new(0.7, -2.15, -0.5)).norm() < 1e-12, "{lo:?}");
        assert!((hi - Vec3::new(1.3, -1.85, -0.5)).norm() < 1e-12, "{hi:?}");
        // Every cell has area 0.1 * 0.1 = 0.01, split in two.
        for a in m.areas_m2() {
            assert!((a - 0.005).abs() < 1e-12);
        }
    }

    #[test]
    fn tilted_heightfield_has_analytic_area_and_normal() {
        // z = 0.3 x - 0.2 y + 0.05: area factor sqrt(1 + 0.3^2 + 0.2^2),
        // normal (-0.3, 0.2, 1) / sqrt(1.13).
        let m = heightfield(
            -0.1,
            0.2,
            0.5,
            0.4,
            10,
            7,
            |x, y| 0.3 * x - 0.2 * y + 0.05,
            "tilt",
        );
        let k = 1.13f64.sqrt();
        assert!(
            (m.total_area_m2() - 0.2 * k).abs() < 1e-12,
            "{}",
            m.total_area_m2()
        );
        let n0 = Vec3::new(-0.3, 0.2, 1.0) / k;
        for n in m.normals() {
            assert!((*n - n0).norm() < 1e-12, "{n:?}");
        }
        let (lo, hi) = m.bounds();
        assert!((lo.x + 0.1).abs() < 1e-12 && (hi.x - 0.4).abs() < 1e-12);
        assert!((lo.y - 0.2).abs() < 1e-12 && (hi.y - 0.6).abs() < 1e-12);
        // Vertex (i, j) = (3, 2) sits at x = -0.1 + 0.15, y = 0.2 + 0.4 * 2 / 7.
        let v = m.vertices()[2 * 11 + 3];
        assert!((v.x - 0.05).abs() < 1e-12 && (v.y - (0.2 + 0.8 / 7.0)).abs() < 1e-12);
    }

    #[test]
    fn bumpy_heightfield_faces_up_everywhere() {
        let m = heightfield(
            -0.5,
            -0.5,
            1.0,
            1.0,
            40,
            40,
            |x, y| 0.3 * (-(x * x + y * y) / 0.02).exp() - 0.1 * (20.0 * x).sin(),
            "bumps",
        );
        assert!(m.normals().iter().all(|n| n.z > 0.0));
        assert!(m.total_area_m2() > 1.0);
    }

    #[test]
    fn box_is_closed_with_outward_normals_and_analytic_area() {
        let (c, s, n) = (Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.4, 0.2, 0.1), 3);
        let m = box_mesh(c, s, n);
        assert_eq!(m.face_count(), 6 * 2 * n * n);
        // Shared vertices: the surface points of a 4 x 4 x 4 lattice.
        assert_eq!(m.vertices().len(), 4 * 4 * 4 - 2 * 2 * 2);
        let area = 2.0 * (0.4 * 0.2 + 0.2 * 0.1 + 0.1 * 0.4);
        assert!((m.total_area_m2() - area).abs() < 1e-12);
        let (undirected, directed) = edge_counts(&m);
        assert!(
            undirected.values().all(|&k| k == 2),
            "every edge in two faces"
        );
        // Consistent orientation: each directed edge once, and its reverse too.
        for (&(a, b), &k) in &directed {
            assert_eq!(k, 1);
            assert_eq!(directed.get(&(b, a)), Some(&1));
        }
        let mut volume = 0.0;
        for f in 0..m.face_count() {
            let nrm = m.normals()[f];
            assert!((m.centroid(f) - c).dot(nrm) > 0.0, "face {f} points inward");
            // Axis-aligned unit normals.
            assert!((nrm.x.abs() + nrm.y.abs() + nrm.z.abs() - 1.0).abs() < 1e-12);
            volume += m.centroid(f).dot(nrm) * m.areas_m2()[f] / 3.0;
        }
        assert!((volume - 0.4 * 0.2 * 0.1).abs() < 1e-12, "{volume}");
        let (lo, hi) = m.bounds();
        assert!((lo - Vec3::new(-0.1, -0.3, 0.25)).norm() < 1e-12);
        assert!((hi - Vec3::new(0.3, -0.1, 0.35)).norm() < 1e-12);
    }

    #[test]
    fn builder_merges_coincident_vertices() {
        let mut b = MeshBuilder::new();
        let i = b.vertex(Vec3::new(0.14, 0.0, 0.0));
        let j = b.vertex(Vec3::new(-0.8 + 0.02 * 47.0, 0.0, 0.0)); // 0.14 up to rounding
        let k = b.vertex(Vec3::new(0.14 + 1e-6, 0.0, 0.0));
        assert_eq!(i, j);
        assert_ne!(i, k);
    }

    #[test]
    #[should_panic(expected = "at least one cell")]
    fn plane_rejects_zero_cells() {
        plane(Vec3::ZERO, 1.0, 1.0, 0, 3);
    }
}
