//! A PLY mesh with per-face fused albedo and sigma (binary little endian).
//!
//! Face properties: `vertex_indices` (uchar count, int indices), `albedo`
//! and `sigma` (float), `quality` (float, = sigma: MeshLab colours and
//! filters by face quality) and `red green blue` (uchar, the albedo
//! sRGB-encoded as grey, for viewers that show face colours).

use std::io::Write;
use std::path::Path;

use super::{check_len, ReportError};
use crate::geometry::Mesh;
use crate::io::png::srgb_encode;

/// Write `path` with the mesh and one `albedo` and `sigma` per face.
/// Values must be finite (an unseen face carries the prior, not NaN).
pub fn write_face_ply(
    path: &Path,
    mesh: &Mesh,
    albedo_per_face: &[f64],
    sigma_per_face: &[f64],
) -> Result<(), ReportError> {
    let nf = mesh.face_count();
    check_len("albedo_per_face", albedo_per_face.len(), nf, "mesh face")?;
    check_len("sigma_per_face", sigma_per_face.len(), nf, "mesh face")?;
    for (what, values) in [
        ("albedo_per_face", albedo_per_face),
        ("sigma_per_face", sigma_per_face),
    ] {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(ReportError::invalid(
                what,
                format!(
                    "face {k} has the value {}, expected a finite number",
                    values[k]
                ),
            ));
        }
    }
    let header = format!(
        "ply\n\
         format binary_little_endian 1.0\n\
         comment nbuv fused albedo per face: albedo (linear), sigma (its standard deviation)\n\
         comment quality = sigma; red green blue = albedo sRGB-encoded\n\
         element vertex {}\n\
         property double x\n\
         property double y\n\
         property double z\n\
         element face {nf}\n\
         property list uchar int vertex_indices\n\
         property float albedo\n\
         property float sigma\n\
         property float quality\n\
         property uchar red\n\
         property uchar green\n\
         property uchar blue\n\
         end_header\n",
        mesh.vertices().len()
    );
    let mut body = Vec::with_capacity(header.len() + 24 * mesh.vertices().len() + 28 * nf);
    body.extend_from_slice(header.as_bytes());
    for v in mesh.vertices() {
        for c in [v.x, v.y, v.z] {
            body.extend_from_slice(&c.to_le_bytes());
        }
    }
    for (k, f) in mesh.faces().iter().enumerate() {
        body.push(3);
        for &i in f {
            // Mesh indices fit i32 for any mesh this program can hold in memory;
            // refuse rather than wrap otherwise.
            let i = i32::try_from(i).map_err(|_| {
                ReportError::invalid(
                    "the mesh",
                    format!("face {k} refers to vertex {i}, beyond PLY's int range"),
                )
            })?;
            body.extend_from_slice(&i.to_le_bytes());
        }
        let (a, s) = (albedo_per_face[k] as f32, sigma_per_face[k] as f32);
        body.extend_from_slice(&a.to_le_bytes());
        body.extend_from_slice(&s.to_le_bytes());
        body.extend_from_slice(&s.to_le_bytes());
        let grey = (255.0 * srgb_encode(albedo_per_face[k].clamp(0.0, 1.0))).round() as u8;
        body.extend_from_slice(&[grey, grey, grey]);
    }
    let mut file =
        std::fs::File::create(path).map_err(|e| ReportError::io(path, "create the file", e))?;
    file.write_all(&body)
        .map_err(|e| ReportError::io(path, "write the file", e))
}
