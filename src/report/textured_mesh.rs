//! A textured mesh: Wavefront OBJ with one texture coordinate per face
//! corner, its MTL and the albedo texture (16-bit PNG), as MeshLab, Blender
//! and three.js read them.
//!
//! Conventions: `vt u v` with `u = x / width`, `v = 1 - y / height` (OBJ's
//! v runs up from the image's bottom row; the PNG's row 0 is its top), face
//! `k`'s corners use `vt` entries `3k + 1 ..= 3k + 3`. The texture holds
//! linear albedo (`sample / 65535`): set its colour space to linear
//! ("Non-Color") in Blender to see albedo values rather than sRGB.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::maps::write_albedo_png;
use super::{check_len, check_stem, ReportError};
use crate::estimate::atlas::Atlas;
use crate::geometry::Mesh;

/// The files [`write_textured_obj`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TexturedObjFiles {
    pub obj: PathBuf,
    pub mtl: PathBuf,
    pub texture: PathBuf,
}

/// Name of the material in the MTL file.
pub const MATERIAL: &str = "nbuv_albedo";

/// Write `DIR/STEM.obj`, `DIR/STEM.mtl` and `DIR/STEM_albedo.png` (the
/// latter from `albedo_texels`, [`Atlas::texel_count`] values, gutters
/// filled, e.g. [`crate::estimate::atlas::TexelFusion::albedo`]).
pub fn write_textured_obj(
    dir: &Path,
    stem: &str,
    mesh: &Mesh,
    atlas: &Atlas,
    albedo_texels: &[f32],
) -> Result<TexturedObjFiles, ReportError> {
    check_stem(stem)?;
    check_len(
        "the mesh",
        mesh.face_count(),
        atlas.face_count(),
        "atlas face",
    )?;
    check_len(
        "the albedo texture",
        albedo_texels.len(),
        atlas.texel_count(),
        "atlas texel",
    )?;
    std::fs::create_dir_all(dir).map_err(|e| ReportError::io(dir, "create the directory", e))?;
    let texture_name = format!("{stem}_albedo.png");
    let files = TexturedObjFiles {
        obj: dir.join(format!("{stem}.obj")),
        mtl: dir.join(format!("{stem}.mtl")),
        texture: dir.join(&texture_name),
    };
    write_albedo_png(&files.texture, atlas, albedo_texels)?;

    write_mtl(&files.mtl, &texture_name)?;
    let path = &files.obj;
    let file =
        std::fs::File::create(path).map_err(|e| ReportError::io(path, "create the file", e))?;
    let mut w = std::io::BufWriter::new(file);
    write_obj(&mut w, stem, mesh, atlas).map_err(|e| ReportError::io(path, "write the file", e))?;
    Ok(files)
}

/// The material: the albedo texture as the diffuse map.
fn write_mtl(path: &Path, texture_name: &str) -> Result<(), ReportError> {
    let mtl = format!(
        "# nbuv fused albedo material\n\
         # {texture_name}: 16-bit grey, linear albedo = sample / 65535\n\
         newmtl {MATERIAL}\n\
         Ka 0 0 0\n\
         Kd 1 1 1\n\
         Ks 0 0 0\n\
         Ns 1\n\
         d 1\n\
         illum 1\n\
         map_Kd {texture_name}\n"
    );
    std::fs::write(path, mtl).map_err(|e| ReportError::io(path, "write the file", e))
}

/// The OBJ: vertices, each face's three texture coordinates, faces.
fn write_obj(w: &mut impl Write, stem: &str, mesh: &Mesh, atlas: &Atlas) -> std::io::Result<()> {
    writeln!(
        w,
        "# nbuv textured mesh: {} vertices, {} triangles, atlas {} x {} texels at {:e} texels/m^2",
        mesh.vertices().len(),
        mesh.face_count(),
        atlas.width(),
        atlas.height(),
        atlas.texels_per_m2()
    )?;
    writeln!(w, "mtllib {stem}.mtl")?;
    writeln!(w, "o {stem}")?;
    for v in mesh.vertices() {
        writeln!(w, "v {} {} {}", v.x, v.y, v.z)?;
    }
    for f in 0..mesh.face_count() {
        for [u, v] in atlas.uv_normalized(f) {
            writeln!(w, "vt {u} {v}")?;
        }
    }
    writeln!(w, "usemtl {MATERIAL}")?;
    writeln!(w, "s off")?;
    for (k, f) in mesh.faces().iter().enumerate() {
        let t = 3 * k as u64;
        writeln!(
            w,
            "f {}/{} {}/{} {}/{}",
            u64::from(f[0]) + 1,
            t + 1,
            u64::from(f[1]) + 1,
            t + 2,
            u64::from(f[2]) + 1,
            t + 3
        )?;
    }
    w.flush()
}
