//! Outputs of a fusion that open in common tools: texture maps (16-bit PNG,
//! float32 EXR, NumPy), a textured mesh (OBJ + MTL + PNG, for MeshLab,
//! Blender, three.js) and a PLY with per-face albedo and sigma.
//!
//! - [`write_texture_maps`]: `STEM_albedo.png` (16-bit grey, linear albedo
//!   `sample / 65535`, clamped to [0, 1]), `STEM_albedo.exr`,
//!   `STEM_sigma.exr`, `STEM_sigma.png` (16-bit, `sigma = sample / 65535 *
//!   scale`, the scale in the PNG's text chunk and in `STEM_sigma.json`),
//!   and `STEM_albedo.npy`, `STEM_sigma.npy` (float32), `STEM_seen.npy`
//!   (uint8), `STEM_texel_face.npy` (int32 face owning each texel, -1 for
//!   gutters and background), `STEM_face_uv.npy` (float32, one row per
//!   face: `u0 v0 u1 v1 u2 v2` in OBJ convention). Arrays are `(height,
//!   width)`, row 0 at the top of the image.
//! - [`write_textured_obj`]: `STEM.obj`, `STEM.mtl`, `STEM_albedo.png`.
//! - [`write_face_ply`]: binary PLY with per-face `albedo`, `sigma`,
//!   `quality` (= sigma, MeshLab colours by it) and `red green blue`.
//! - [`write_fusion_outputs`]: all of the above (PLY as `STEM_faces.ply`)
//!   from a [`crate::estimate::atlas::TexelFusion`] and per-face values.

pub mod chart;
pub mod context;
pub mod maps;
pub mod ply_faces;
pub mod run;
pub mod run_charts;
pub mod textured_mesh;
pub mod top_view;

use std::path::PathBuf;

use crate::io::OutputError;

pub use maps::{albedo_png16, write_albedo_png, write_texture_maps, TextureMaps, SIGMA_SCALE_KEY};
pub use ply_faces::write_face_ply;
pub use textured_mesh::{write_textured_obj, TexturedObjFiles};

use std::path::Path;

use crate::estimate::atlas::TexelFusion;
use crate::geometry::Mesh;

/// Write everything a fusion has to show into `dir`: the texture maps and
/// atlas arrays ([`write_texture_maps`]), the textured mesh
/// ([`write_textured_obj`]) and `STEM_faces.ply` with the caller's per-face
/// albedo and sigma ([`write_face_ply`]). Returns the paths written.
pub fn write_fusion_outputs(
    dir: &Path,
    stem: &str,
    mesh: &Mesh,
    fusion: &TexelFusion,
    albedo_per_face: &[f64],
    sigma_per_face: &[f64],
) -> Result<Vec<PathBuf>, ReportError> {
    let atlas = fusion.atlas();
    let (albedo, sigma, seen) = (fusion.albedo(), fusion.sigma(), fusion.seen());
    let maps = TextureMaps {
        albedo: &albedo,
        sigma: &sigma,
        seen: &seen,
    };
    let mut files = write_texture_maps(dir, stem, atlas, maps)?;
    let obj = write_textured_obj(dir, stem, mesh, atlas, &albedo)?;
    files.extend([obj.obj, obj.mtl]);
    let ply = dir.join(format!("{stem}_faces.ply"));
    write_face_ply(&ply, mesh, albedo_per_face, sigma_per_face)?;
    files.push(ply);
    Ok(files)
}

/// The albedo of `surface` on every texel of `atlas` (at the texel's
/// point on its face), gutters filled from their charts: a ground-truth
/// texture.
pub fn surface_texels(
    surface: &crate::geometry::Surface,
    atlas: &crate::estimate::atlas::Atlas,
) -> Vec<f32> {
    let owned: Vec<f32> = (0..atlas.texel_count())
        .map(|t| {
            atlas
                .texel_point(t)
                .map_or(0.0, |(f, p)| surface.albedo.at(p, f) as f32)
        })
        .collect();
    atlas.fill_gutters(&owned, 0.0)
}

/// Why writing a report file failed. Every variant names the file or the
/// input concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{}: cannot {action}: {source}", .path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A chart that could not be drawn.
    #[error("{}: cannot draw the chart: {source}", .path.display())]
    Chart {
        path: PathBuf,
        #[source]
        source: crate::report::chart::ChartError,
    },
    /// An input that cannot be written as asked (wrong length, a value that
    /// is not finite, a bad file stem).
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
}

impl ReportError {
    pub(crate) fn io(path: &std::path::Path, action: &'static str, source: std::io::Error) -> Self {
        ReportError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        ReportError::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }
}

/// Check that `stem` is a plain file name stem (no path separators, no
/// whitespace, which MTL file references do not survive, not empty).
pub(crate) fn check_stem(stem: &str) -> Result<(), ReportError> {
    let bad = stem.is_empty()
        || stem == "."
        || stem == ".."
        || stem
            .chars()
            .any(|c| c == '/' || c == '\\' || c.is_whitespace() || c.is_control());
    if bad {
        return Err(ReportError::invalid(
            format!("file stem {stem:?}"),
            "must be a non-empty file name without path separators or whitespace",
        ));
    }
    Ok(())
}

/// Check that a per-item slice has `expected` entries.
pub(crate) fn check_len(
    what: &str,
    len: usize,
    expected: usize,
    per: &str,
) -> Result<(), ReportError> {
    if len != expected {
        return Err(ReportError::invalid(
            what,
            format!("has {len} values, expected {expected} (one per {per})"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
