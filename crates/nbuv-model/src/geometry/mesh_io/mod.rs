//! Reading and writing meshes: Wavefront OBJ, PLY (ASCII and binary) and STL
//! (ASCII and binary).
//!
//! Every parser takes the file's contents and a `source_name` (normally the
//! path as given, `path.display()`) that every error message starts with.
//! Parsers never panic: malformed, truncated or random input gives a
//! [`MeshError`] naming the line (text formats) or byte offset and element
//! (binary formats). The result is validated by [`Mesh::new`]; when that
//! rejects a face (out-of-range index, degenerate triangle) the error is
//! wrapped in [`MeshError::Located`] with the face's place in the file.
//!
//! Polygons with more than three vertices are fan-triangulated
//! (`v0 v1 v2`, `v0 v2 v3`, ...). Normals, colours and any other attributes
//! are ignored; texture coordinates are kept by [`load_mesh_with_uvs`]
//! (OBJ `vt`, PLY per-vertex `u v` or per-face `texcoord`).

mod obj;
mod ply;
mod stl;

pub use obj::{parse_obj, parse_obj_with_uvs, write_obj};
pub use ply::{parse_ply, parse_ply_with_uvs, write_ply_ascii, write_ply_binary};
pub use stl::{parse_stl, write_stl_binary};

use crate::geometry::mesh::{Mesh, MeshError};
use crate::math::Vec3;
use std::path::Path;

/// The mesh file formats, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Obj,
    Ply,
    Stl,
}

fn format_of(path: &Path, source_name: &str) -> Result<Format, MeshError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    match ext.to_ascii_lowercase().as_str() {
        "obj" => Ok(Format::Obj),
        "ply" => Ok(Format::Ply),
        "stl" => Ok(Format::Stl),
        _ => Err(MeshError::UnsupportedFormat {
            source_name: source_name.to_string(),
            extension: ext,
        }),
    }
}

/// Load a mesh, choosing the format by the (case-insensitive) extension:
/// `.obj`, `.ply` or `.stl`. Errors name the path as given.
pub fn load_mesh(path: &Path) -> Result<Mesh, MeshError> {
    let name = path.display().to_string();
    let format = format_of(path, &name)?;
    let bytes = std::fs::read(path).map_err(|error| MeshError::Io {
        source_name: name.clone(),
        error,
    })?;
    match format {
        Format::Obj => parse_obj(&String::from_utf8_lossy(&bytes), &name),
        Format::Ply => parse_ply(&bytes, &name),
        Format::Stl => parse_stl(&bytes, &name),
    }
}

/// Texture coordinates of a mesh, one `[u, v]` per triangle corner (index
/// like [`Mesh::faces`], corners in the face's order), in OBJ's convention:
/// `u` to the right from the image's left edge, `v` up from its bottom edge,
/// both 0..1 over the image.
pub type FaceUvs = Vec<[[f64; 2]; 3]>;

/// [`load_mesh`], also returning the mesh's texture coordinates when every
/// face has them (OBJ `vt` with `i/t` face references; PLY per-face
/// `texcoord` lists or per-vertex `u v`); STL has none.
pub fn load_mesh_with_uvs(path: &Path) -> Result<(Mesh, Option<FaceUvs>), MeshError> {
    let name = path.display().to_string();
    let format = format_of(path, &name)?;
    let bytes = std::fs::read(path).map_err(|error| MeshError::Io {
        source_name: name.clone(),
        error,
    })?;
    match format {
        Format::Obj => parse_obj_with_uvs(&String::from_utf8_lossy(&bytes), &name),
        Format::Ply => parse_ply_with_uvs(&bytes, &name),
        Format::Stl => parse_stl(&bytes, &name).map(|m| (m, None)),
    }
}

/// Save a mesh, choosing the format by the (case-insensitive) extension:
/// `.obj`, `.ply` (binary little endian, float64 vertices) or `.stl`
/// (binary; vertices rounded to f32).
pub fn save_mesh(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let name = path.display().to_string();
    let format = format_of(path, &name)?;
    let io_err = |error| MeshError::Io {
        source_name: name.clone(),
        error,
    };
    let file = std::fs::File::create(path).map_err(io_err)?;
    match format {
        Format::Obj => write_obj(mesh, file),
        Format::Ply => write_ply_binary(mesh, file),
        Format::Stl => write_stl_binary(mesh, file),
    }
    .map_err(io_err)
}

/// Build the mesh, tracing face errors back to the file: `origin(t)` is the
/// place in the file of triangle `t`.
fn build_mesh(
    vertices: Vec<Vec3>,
    faces: Vec<[i64; 3]>,
    source_name: &str,
    origin: impl Fn(usize) -> String,
) -> Result<Mesh, MeshError> {
    Mesh::new(vertices, faces, source_name).map_err(|e| match e {
        MeshError::IndexOutOfRange { face, .. } | MeshError::DegenerateFace { face, .. } => {
            MeshError::Located {
                location: origin(face),
                error: Box::new(e),
            }
        }
        e => e,
    })
}

/// Append the fan triangulation of `polygon` to `faces`, recording `origin`
/// for each triangle. The polygon must have at least three vertices.
fn fan(polygon: &[i64], faces: &mut Vec<[i64; 3]>, origins: &mut Vec<usize>, origin: usize) {
    for k in 1..polygon.len().saturating_sub(1) {
        faces.push([polygon[0], polygon[k], polygon[k + 1]]);
        origins.push(origin);
    }
}

/// `std::io::Error` for data a format cannot represent.
fn unrepresentable(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A closed tetrahedron plus a detached quad, vertices listed in the
    /// order faces first use them (so STL's vertex merging reproduces them)
    /// and exactly representable in f32 (so binary STL is lossless).
    pub(super) fn sample_mesh() -> Mesh {
        let v = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.5, 0.0),
            Vec3::new(1.25, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -0.75),
            Vec3::new(3.0, 3.0, 0.5),
            Vec3::new(4.0, 3.0, 0.5),
            Vec3::new(4.0, 4.0, 0.5),
            Vec3::new(3.0, 4.0, 0.5),
        ];
        let f = vec![
            [0, 1, 2],
            [0, 2, 3],
            [0, 3, 1],
            [1, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
        ];
        Mesh::new(v, f, "sample").unwrap()
    }

    /// A mesh whose coordinates need all 17 significant digits.
    fn awkward_mesh() -> Mesh {
        let v = vec![
            Vec3::new(0.1, 1.0 / 3.0, -2.5e-7),
            Vec3::new(12345.678901234567, -0.0, 1e-300),
            Vec3::new(std::f64::consts::PI, std::f64::consts::E, 6.02e5 + 1e-9),
        ];
        Mesh::new(v, vec![[0, 1, 2]], "awkward").unwrap()
    }

    fn assert_same(a: &Mesh, b: &Mesh) {
        assert_eq!(a.faces(), b.faces());
        assert_eq!(a.vertices().len(), b.vertices().len());
        for (p, q) in a.vertices().iter().zip(b.vertices()) {
            // Bit equality: -0.0 must stay -0.0.
            for i in 0..3 {
                assert_eq!(p[i].to_bits(), q[i].to_bits(), "{p:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn round_trip_through_every_writer() {
        for m in [sample_mesh(), awkward_mesh()] {
            let mut buf = Vec::new();
            write_obj(&m, &mut buf).unwrap();
            assert_same(
                &m,
                &parse_obj(std::str::from_utf8(&buf).unwrap(), "t.obj").unwrap(),
            );

            let mut buf = Vec::new();
            write_ply_ascii(&m, &mut buf).unwrap();
            assert!(buf.starts_with(b"ply\nformat ascii 1.0\n"));
            assert_same(&m, &parse_ply(&buf, "t.ply").unwrap());

            let mut buf = Vec::new();
            write_ply_binary(&m, &mut buf).unwrap();
            assert!(buf.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
            assert_same(&m, &parse_ply(&buf, "t.ply").unwrap());
        }
        // STL stores f32, so only the f32-exact mesh round-trips exactly.
        let m = sample_mesh();
        let mut buf = Vec::new();
        write_stl_binary(&m, &mut buf).unwrap();
        assert_eq!(buf.len(), 84 + 50 * 6);
        assert_same(&m, &parse_stl(&buf, "t.stl").unwrap());
    }

    #[test]
    fn ply_binary_layout_is_as_specified() {
        let m = sample_mesh();
        let mut buf = Vec::new();
        write_ply_binary(&m, &mut buf).unwrap();
        let text = String::from_utf8_lossy(&buf);
        let header_end = text.find("end_header\n").unwrap() + "end_header\n".len();
        let header = &text[..header_end];
        assert!(header.contains(
            "element vertex 8\nproperty double x\nproperty double y\nproperty double z\n"
        ));
        assert!(header.contains("element face 6\nproperty list uchar int vertex_indices\n"));
        // 8 vertices of 3 f64 + 6 faces of (u8 + 3 i32).
        assert_eq!(buf.len() - header_end, 8 * 24 + 6 * 13);
        let body = &buf[header_end..];
        assert_eq!(f64::from_le_bytes(body[24..32].try_into().unwrap()), 0.0);
        assert_eq!(f64::from_le_bytes(body[32..40].try_into().unwrap()), 1.5);
        let face1 = &body[8 * 24 + 13..8 * 24 + 26];
        assert_eq!(face1[0], 3);
        assert_eq!(i32::from_le_bytes(face1[5..9].try_into().unwrap()), 2);
        assert_eq!(i32::from_le_bytes(face1[9..13].try_into().unwrap()), 3);
    }

    #[test]
    fn save_and_load_by_extension() {
        let dir = tempfile::tempdir().unwrap();
        let m = sample_mesh();
        for name in ["a.obj", "b.PLY", "c.Stl"] {
            let p = dir.path().join(name);
            save_mesh(&m, &p).unwrap();
            assert_same(&m, &load_mesh(&p).unwrap());
        }
        let p = dir.path().join("d.off");
        let e = save_mesh(&m, &p).unwrap_err();
        assert!(matches!(&e, MeshError::UnsupportedFormat { extension, .. } if extension == "off"));
        std::fs::write(&p, b"OFF\n").unwrap();
        let e = load_mesh(&p).unwrap_err();
        assert!(e.to_string().contains("d.off"), "{e}");
        assert!(matches!(e, MeshError::UnsupportedFormat { .. }));
        let e = load_mesh(&dir.path().join("noext")).unwrap_err();
        assert!(
            matches!(&e, MeshError::UnsupportedFormat { extension, .. } if extension.is_empty())
        );

        let missing = dir.path().join("missing.obj");
        let e = load_mesh(&missing).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }));
        assert!(
            e.to_string().contains(&missing.display().to_string()),
            "{e}"
        );

        // Errors from a loaded file carry the path as given.
        let p = dir.path().join("bad.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n").unwrap();
        let e = load_mesh(&p).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}:4:", p.display())), "{e}");
    }

    /// Valid files of every flavour, used as seeds for the robustness test.
    fn seeds() -> Vec<(&'static str, Vec<u8>)> {
        let m = sample_mesh();
        let mut out = Vec::new();
        let mut b = Vec::new();
        write_obj(&m, &mut b).unwrap();
        b.extend_from_slice(b"f 1/1/1 -3//2 -2/4\nf 5 6 7 8\nvt 0 0\n");
        out.push(("obj", b));
        let mut b = Vec::new();
        write_ply_ascii(&m, &mut b).unwrap();
        out.push(("ply", b));
        let mut b = Vec::new();
        write_ply_binary(&m, &mut b).unwrap();
        out.push(("ply", b));
        out.push(("ply", ply::tests::big_endian_sample()));
        let mut b = Vec::new();
        write_stl_binary(&m, &mut b).unwrap();
        out.push(("stl", b.clone()));
        b[..5].copy_from_slice(b"solid");
        out.push(("stl", b));
        out.push(("stl", stl::tests::ASCII_STL.as_bytes().to_vec()));
        out
    }

    fn parse(kind: &str, bytes: &[u8]) -> Result<Mesh, MeshError> {
        match kind {
            "obj" => parse_obj(&String::from_utf8_lossy(bytes), "fuzz.x"),
            "ply" => parse_ply(bytes, "fuzz.x"),
            _ => parse_stl(bytes, "fuzz.x"),
        }
    }

    fn check(kind: &str, bytes: &[u8]) {
        let r = std::panic::catch_unwind(|| parse(kind, bytes));
        match r {
            Err(_) => panic!(
                "{kind} parser panicked on {:?}",
                String::from_utf8_lossy(bytes)
            ),
            Ok(Err(e)) => {
                let msg = e.to_string();
                assert!(
                    msg.starts_with("fuzz.x"),
                    "{kind}: error lacks the source: {msg}"
                );
            }
            Ok(Ok(_)) => {}
        }
    }

    #[test]
    fn parsers_survive_truncated_mutated_and_random_input() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for (kind, seed) in seeds() {
            assert!(parse(kind, &seed).is_ok(), "{kind} seed does not parse");
            // Every truncation.
            for n in 0..seed.len() {
                check(kind, &seed[..n]);
            }
            // Random byte mutations.
            for _ in 0..300 {
                let mut b = seed.clone();
                for _ in 0..rng.gen_range(1..6) {
                    let i = rng.gen_range(0..b.len());
                    b[i] = match rng.gen_range(0..4) {
                        0 => rng.gen(),
                        1 => b' ',
                        2 => b'\n',
                        _ => b"-09.e/"[rng.gen_range(0..6)],
                    };
                }
                check(kind, &b);
            }
        }
        // Pure noise, and noise behind each format's magic.
        for len in [0usize, 1, 5, 83, 84, 85, 134, 200, 1000] {
            for _ in 0..20 {
                let noise: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
                for kind in ["obj", "ply", "stl"] {
                    check(kind, &noise);
                }
                let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
                b.extend_from_slice(&noise);
                check("ply", &b);
                let mut b = b"solid x\n".to_vec();
                b.extend_from_slice(&noise);
                check("stl", &b);
            }
        }
    }
}
