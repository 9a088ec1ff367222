//! Triangle meshes, validated on construction.
//!
//! Faces are counter-clockwise seen from their front side; the face normal
//! `(v1 - v0) x (v2 - v0)` points to the front (into the water).

use crate::math::Vec3;

/// Why a mesh was rejected. Every variant names the source (a file path or a
/// built-in scene name) and the offending element.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{source_name}: cannot read: {error}")]
    Io {
        source_name: String,
        #[source]
        error: std::io::Error,
    },
    #[error("{source_name}:{line}: {message}")]
    Parse {
        source_name: String,
        /// 1-based line (text formats) or 0 when not applicable.
        line: usize,
        message: String,
    },
    #[error("{source_name}: unsupported mesh format {extension:?} (expected .obj, .ply or .stl)")]
    UnsupportedFormat {
        source_name: String,
        extension: String,
    },
    #[error("{source_name}: the mesh has no faces")]
    Empty { source_name: String },
    #[error("{source_name}: vertex {vertex} is not finite ({value:?})")]
    NonFiniteVertex {
        source_name: String,
        vertex: usize,
        value: [f64; 3],
    },
    #[error("{source_name}: face {face} refers to vertex {index}, but there are only {vertex_count} vertices")]
    IndexOutOfRange {
        source_name: String,
        face: usize,
        index: i64,
        vertex_count: usize,
    },
    #[error(
        "{source_name}: face {face} is degenerate (vertices {indices:?}, area {area_m2:e} m^2)"
    )]
    DegenerateFace {
        source_name: String,
        face: usize,
        indices: [u32; 3],
        area_m2: f64,
    },
    /// A problem in a binary file, located by byte offset; the message names
    /// the element (vertex, face, facet) concerned.
    #[error("{source_name}: byte {offset}: {message}")]
    Binary {
        source_name: String,
        offset: usize,
        message: String,
    },
    /// A validation error from [`Mesh::new`] (whose face numbers count the
    /// triangles after fan triangulation) traced back to where the face is in
    /// the file, e.g. `line 12` or `face 3 of the PLY face element`.
    #[error("{error} (at {location})")]
    Located {
        location: String,
        error: Box<MeshError>,
    },
}

impl MeshError {
    /// The underlying error, looking through [`MeshError::Located`].
    pub fn root(&self) -> &MeshError {
        match self {
            MeshError::Located { error, .. } => error.root(),
            e => e,
        }
    }
}

/// A validated triangle mesh with per-face unit normals and areas.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    vertices: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    normals: Vec<Vec3>,
    areas_m2: Vec<f64>,
    clusters: Vec<FaceCluster>,
    sharpest_edge: Cached,
    steepest_face: Cached,
}

/// A value derived from the faces, computed on first use.
#[derive(Debug, Clone, Default)]
struct Cached(std::sync::OnceLock<f64>);

impl PartialEq for Cached {
    /// Derived from the faces, which the mesh compares.
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

/// Faces per [`FaceCluster`].
pub const FACE_CLUSTER: usize = 64;
// a cluster's corners index its vertices with a u8
const _: () = assert!(3 * FACE_CLUSTER <= 256);

/// A run of up to [`FACE_CLUSTER`] consecutive faces with their bounds and
/// the vertices they use, so that a pass that only needs the faces inside
/// some volume (a light's frustum) can skip whole runs.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceCluster {
    /// Index of the first face.
    pub first_face: usize,
    /// Bounds of the faces, metres.
    pub lo: Vec3,
    pub hi: Vec3,
    /// The vertices the faces use, each once.
    pub vertices: Vec<u32>,
    /// Each face's corners as indices into `vertices`.
    pub corners: Vec<[u8; 3]>,
}

/// The clusters of consecutive faces of a mesh.
fn clusters_of(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<FaceCluster> {
    faces
        .chunks(FACE_CLUSTER)
        .enumerate()
        .map(|(c, chunk)| {
            let mut used: Vec<u32> = chunk.iter().flatten().copied().collect();
            used.sort_unstable();
            used.dedup();
            // (at most 3 * FACE_CLUSTER = 192 vertices: a u8 each)
            let corners = chunk
                .iter()
                .map(|f| f.map(|v| used.binary_search(&v).map_or(0, |k| k as u8)))
                .collect();
            let (mut lo, mut hi) = (Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY));
            for &v in &used {
                let p = vertices[v as usize];
                lo = Vec3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z));
                hi = Vec3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z));
            }
            FaceCluster {
                first_face: c * FACE_CLUSTER,
                lo,
                hi,
                vertices: used,
                corners,
            }
        })
        .collect()
}

impl Mesh {
    /// Build and validate a mesh. `source_name` (a path or scene name) is
    /// used in error messages. Indices are taken as `i64` so that a negative
    /// or oversized index from a file is reported, not wrapped.
    pub fn new(
        vertices: Vec<Vec3>,
        faces: Vec<[i64; 3]>,
        source_name: &str,
    ) -> Result<Mesh, MeshError> {
        let name = || source_name.to_string();
        if faces.is_empty() {
            return Err(MeshError::Empty {
                source_name: name(),
            });
        }
        for (i, v) in vertices.iter().enumerate() {
            if !v.is_finite() {
                return Err(MeshError::NonFiniteVertex {
                    source_name: name(),
                    vertex: i,
                    value: v.to_array(),
                });
            }
        }
        let (lo, hi) = vertices.iter().fold(
            (Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY)),
            |(a, b), v| (a.min(*v), b.max(*v)),
        );
        let diag2 = (hi - lo).norm2().max(f64::MIN_POSITIVE);
        let n = vertices.len();
        let mut out_faces = Vec::with_capacity(faces.len());
        let mut normals = Vec::with_capacity(faces.len());
        let mut areas = Vec::with_capacity(faces.len());
        for (fi, f) in faces.iter().enumerate() {
            for &idx in f {
                if idx < 0 || idx as u64 >= n as u64 || idx > u32::MAX as i64 {
                    return Err(MeshError::IndexOutOfRange {
                        source_name: name(),
                        face: fi,
                        index: idx,
                        vertex_count: n,
                    });
                }
            }
            let f32_ = [f[0] as u32, f[1] as u32, f[2] as u32];
            let (a, b, c) = (
                vertices[f32_[0] as usize],
                vertices[f32_[1] as usize],
                vertices[f32_[2] as usize],
            );
            let cr = (b - a).cross(c - a);
            let area = 0.5 * cr.norm();
            let repeated = f32_[0] == f32_[1] || f32_[1] == f32_[2] || f32_[0] == f32_[2];
            if repeated || area.is_nan() || area <= 1e-14 * diag2 {
                return Err(MeshError::DegenerateFace {
                    source_name: name(),
                    face: fi,
                    indices: f32_,
                    area_m2: area,
                });
            }
            out_faces.push(f32_);
            normals.push(cr / (2.0 * area));
            areas.push(area);
        }
        let clusters = clusters_of(&vertices, &out_faces);
        Ok(Mesh {
            vertices,
            faces: out_faces,
            normals,
            areas_m2: areas,
            clusters,
            sharpest_edge: Cached::default(),
            steepest_face: Cached::default(),
        })
    }

    /// The largest angle between the normals of two faces that share an
    /// edge (a crease: a box's edges give pi/2, a smooth relief a few
    /// degrees), radians; 0 if no faces share an edge.
    pub fn sharpest_edge_rad(&self) -> f64 {
        *self.sharpest_edge.0.get_or_init(|| {
            let mut edges: std::collections::HashMap<(u32, u32), usize> =
                std::collections::HashMap::with_capacity(3 * self.faces.len() / 2);
            let mut min_cos = 1.0f64;
            for (f, t) in self.faces.iter().enumerate() {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    match edges.entry((a.min(b), a.max(b))) {
                        std::collections::hash_map::Entry::Occupied(e) => {
                            min_cos = min_cos.min(self.normals[*e.get()].dot(self.normals[f]));
                        }
                        std::collections::hash_map::Entry::Vacant(e) => {
                            e.insert(f);
                        }
                    }
                }
            }
            min_cos.clamp(-1.0, 1.0).acos()
        })
    }

    /// The largest angle between a face's normal and the mesh's
    /// area-weighted mean normal, radians: how far the surface turns from
    /// its general orientation (the built-in reliefs reach about 50
    /// degrees; a box standing on a floor, or a sphere, 90 and more).
    pub fn steepest_face_rad(&self) -> f64 {
        *self.steepest_face.0.get_or_init(|| {
            let mut mean = Vec3::ZERO;
            for (n, a) in self.normals.iter().zip(&self.areas_m2) {
                mean += *n * *a;
            }
            if mean.norm() <= 0.0 {
                return std::f64::consts::PI;
            }
            let up = mean.normalized();
            let min_cos = self.normals.iter().fold(1.0f64, |m, n| m.min(n.dot(up)));
            min_cos.clamp(-1.0, 1.0).acos()
        })
    }

    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    /// The faces in runs of [`FACE_CLUSTER`] (see [`FaceCluster`]).
    pub fn clusters(&self) -> &[FaceCluster] {
        &self.clusters
    }
    /// Unit face normals (front side).
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }
    /// Face areas, m^2.
    pub fn areas_m2(&self) -> &[f64] {
        &self.areas_m2
    }
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }
    /// The three corners of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }
    /// Centroid of face `f`.
    pub fn centroid(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.triangle(f);
        (a + b + c) / 3.0
    }
    /// Axis-aligned bounds (min, max), metres.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.vertices.iter().fold(
            (Vec3::splat(f64::INFINITY), Vec3::splat(f64::NEG_INFINITY)),
            |(a, b), v| (a.min(*v), b.max(*v)),
        )
    }
    /// Total area, m^2.
    pub fn total_area_m2(&self) -> f64 {
        self.areas_m2.iter().sum()
    }
    /// Append another mesh (its faces get ids after this mesh's).
    pub fn merged(&self, other: &Mesh) -> Mesh {
        let off = self.vertices.len() as u32;
        let mut m = self.clone();
        m.vertices.extend_from_slice(&other.vertices);
        m.faces.extend(
            other
                .faces
                .iter()
                .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
        );
        m.normals.extend_from_slice(&other.normals);
        m.areas_m2.extend_from_slice(&other.areas_m2);
        m.clusters = clusters_of(&m.vertices, &m.faces);
        m
    }
}

impl Vec3 {
    /// A vector with all three components `v`.
    pub const fn splat(v: f64) -> Vec3 {
        Vec3::new(v, v, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> (Vec<Vec3>, Vec<[i64; 3]>) {
        (
            vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn normals_and_areas() {
        let (v, f) = quad();
        let m = Mesh::new(v, f, "quad").unwrap();
        assert!((m.total_area_m2() - 1.0).abs() < 1e-12);
        assert!((m.normals()[0] - Vec3::Z).norm() < 1e-12);
    }

    #[test]
    fn clusters_cover_every_face_with_its_own_corners_and_bounds() {
        // a heightfield (shared vertices) merged with a soup (none shared)
        let grid = crate::scenes::heightfield(0.0, 0.0, 1.0, 1.0, 13, 11, |x, y| x * y, "grid");
        let soup = Mesh::new(
            (0..300)
                .map(|i| {
                    let t = i as f64;
                    Vec3::new(t.sin(), (1.3 * t).cos(), 0.01 * t + (i % 3) as f64)
                })
                .collect(),
            (0..100).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect(),
            "soup",
        )
        .unwrap();
        let m = grid.merged(&soup);
        let mut next = 0;
        for cl in m.clusters() {
            assert_eq!(cl.first_face, next);
            assert!(cl.corners.len() <= FACE_CLUSTER && !cl.corners.is_empty());
            for (k, c) in cl.corners.iter().enumerate() {
                let face = m.faces()[cl.first_face + k];
                assert_eq!(c.map(|i| cl.vertices[i as usize]), face);
                for v in face {
                    let p = m.vertices()[v as usize];
                    assert!(p.x >= cl.lo.x && p.y >= cl.lo.y && p.z >= cl.lo.z);
                    assert!(p.x <= cl.hi.x && p.y <= cl.hi.y && p.z <= cl.hi.z);
                }
            }
            next += cl.corners.len();
        }
        assert_eq!(next, m.face_count());
    }

    #[test]
    fn rejects_bad_input_by_name() {
        let (mut v, f) = quad();
        v[2].y = f64::NAN;
        let e = Mesh::new(v, f, "bad.obj").unwrap_err().to_string();
        assert!(e.contains("bad.obj") && e.contains("vertex 2"), "{e}");

        let (v, mut f) = quad();
        f[1][2] = 7;
        let e = Mesh::new(v, f, "bad.ply").unwrap_err().to_string();
        assert!(
            e.contains("bad.ply") && e.contains("face 1") && e.contains('7'),
            "{e}"
        );

        let (mut v, f) = quad();
        v[3] = Vec3::new(0.5, 0.5, 0.0); // face 1 collinear
        let e = Mesh::new(v, f, "flat.stl").unwrap_err().to_string();
        assert!(e.contains("face 1") && e.contains("degenerate"), "{e}");

        let (v, mut f) = quad();
        f[0] = [0, 0, 1];
        assert!(matches!(
            Mesh::new(v, f, "x").unwrap_err(),
            MeshError::DegenerateFace { face: 0, .. }
        ));
        assert!(Mesh::new(vec![], vec![], "e").is_err());
        let (v, mut f) = quad();
        f[0][0] = -1;
        assert!(matches!(
            Mesh::new(v, f, "x").unwrap_err(),
            MeshError::IndexOutOfRange {
                face: 0,
                index: -1,
                ..
            }
        ));
    }
}
