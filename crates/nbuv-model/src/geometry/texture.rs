//! An albedo texture over a mesh, looked up by the mesh's own texture
//! coordinates: the ground truth of a relief whose albedo is known as an
//! image (e.g. the texture `nbuv texture` writes, or a printed pattern).
//!
//! Conventions (OBJ's, as MeshLab and Blender use them): `u` runs right
//! from the image's left edge, `v` up from its bottom edge. Texel (column
//! i, row j, row 0 at the top) covers `[i, i + 1] x [j, j + 1]` in texel
//! coordinates `(x, y) = (u W, (1 - v) H)`; the texture is sampled
//! bilinearly between texel centres and clamped at the edges.

use std::path::Path;

use crate::geometry::mesh_io::FaceUvs;
use crate::geometry::surface::mean_over_triangle;
use crate::geometry::Mesh;
use crate::io::{read_gray_image, OutputError};

/// A one-channel albedo image.
#[derive(Debug, Clone, PartialEq)]
pub struct AlbedoTexture {
    pub width: usize,
    pub height: usize,
    /// Albedo per texel, row 0 at the top.
    pub data: Vec<f32>,
}

impl AlbedoTexture {
    /// Read an albedo image: 16-bit PNG or TIFF as `sample / 65535` (as
    /// nbuv writes them), 8-bit as `sample / 255`, float files (EXR, `.npy`
    /// float32) as they are. Values must be finite.
    pub fn load(path: &Path) -> Result<AlbedoTexture, OutputError> {
        let img = read_gray_image(path)?;
        let scale = img.integer_max.map_or(1.0, |m| 1.0 / m);
        let data: Vec<f32> = img.data.iter().map(|&v| v * scale).collect();
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return Err(OutputError::invalid(
                path,
                format!(
                    "texel (column {}, row {}) is not finite",
                    k % img.width,
                    k / img.width
                ),
            ));
        }
        Ok(AlbedoTexture {
            width: img.width,
            height: img.height,
            data,
        })
    }

    /// Bilinear albedo at texture coordinates `(u, v)`.
    pub fn sample(&self, u: f64, v: f64) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        let x = (u * w - 0.5).clamp(0.0, w - 1.0);
        let y = ((1.0 - v) * h - 0.5).clamp(0.0, h - 1.0);
        let (i0, j0) = (x.floor() as usize, y.floor() as usize);
        let (i1, j1) = ((i0 + 1).min(self.width - 1), (j0 + 1).min(self.height - 1));
        let (fx, fy) = (x - i0 as f64, y - j0 as f64);
        let at = |i: usize, j: usize| self.data[j * self.width + i] as f64;
        (at(i0, j0) * (1.0 - fx) + at(i1, j0) * fx) * (1.0 - fy)
            + (at(i0, j1) * (1.0 - fx) + at(i1, j1) * fx) * fy
    }

    /// Mean albedo of every face of `mesh` over its UV triangle (`uvs`,
    /// one per face), by the same 16-point rule as
    /// [`crate::geometry::Surface::face_mean_albedo`].
    pub fn face_means(&self, mesh: &Mesh, uvs: &FaceUvs) -> Result<Vec<f64>, String> {
        if uvs.len() != mesh.face_count() {
            return Err(format!(
                "{} faces have texture coordinates, the mesh has {}",
                uvs.len(),
                mesh.face_count()
            ));
        }
        Ok(uvs
            .iter()
            .map(|[a, b, c]| {
                mean_over_triangle(|s, t| {
                    self.sample(
                        a[0] + (b[0] - a[0]) * s + (c[0] - a[0]) * t,
                        a[1] + (b[1] - a[1]) * s + (c[1] - a[1]) * t,
                    )
                })
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    #[test]
    fn lookup_follows_the_obj_convention_and_averages_faces() {
        // 4 x 2 texels: top row 0.1 0.2 0.3 0.4, bottom row 0.5 ... 0.8
        let tex = AlbedoTexture {
            width: 4,
            height: 2,
            data: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
        };
        // the centre of the top-left texel: u = 1/8, v = 1 - 1/4
        assert!((tex.sample(0.125, 0.75) - 0.1).abs() < 1e-6);
        // bottom-right texel centre
        assert!((tex.sample(0.875, 0.25) - 0.8).abs() < 1e-6);
        // half way between the two top-left texel centres
        assert!((tex.sample(0.25, 0.75) - 0.15).abs() < 1e-6);
        // beyond the edge: clamped
        assert!((tex.sample(-1.0, 2.0) - 0.1).abs() < 1e-6);
        // a face over a linear ramp in u: its mean is the ramp at the
        // UV centroid (the rule is exact for linear functions)
        let ramp = AlbedoTexture {
            width: 64,
            height: 1,
            data: (0..64).map(|i| (i as f32 + 0.5) / 64.0).collect(),
        };
        let mesh = Mesh::new(
            vec![
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
            "t",
        )
        .unwrap();
        let uvs = vec![[[0.2, 0.5], [0.8, 0.5], [0.2, 0.6]]];
        let m = ramp.face_means(&mesh, &uvs).unwrap();
        assert!((m[0] - (0.2 + 0.8 + 0.2) / 3.0).abs() < 1e-6, "{m:?}");
        assert!(ramp.face_means(&mesh, &vec![]).is_err());
    }

    #[test]
    fn sixteen_bit_files_read_as_albedo() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("albedo.png");
        crate::io::write_png_gray16(&p, 2, 1, &[0, 65535]).unwrap();
        let t = AlbedoTexture::load(&p).unwrap();
        assert_eq!(t.data, vec![0.0, 1.0]);
        let p = dir.path().join("albedo.npy");
        crate::io::write_npy(&p, 2, 1, &[0.25f32, f32::NAN]).unwrap();
        let e = AlbedoTexture::load(&p).unwrap_err().to_string();
        assert!(e.contains("albedo.npy") && e.contains("column 1"), "{e}");
    }
}
