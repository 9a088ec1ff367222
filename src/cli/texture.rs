//! `nbuv texture`: a scene's ground-truth albedo over a texture atlas.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::scene_file::SceneSpec;

#[derive(Debug, clap::Args)]
pub struct TextureArgs {
    /// Scene file (TOML); see README.md for the format.
    #[arg(long, default_value = "scenes/tank-v0.toml")]
    pub scene: PathBuf,
    /// Output folder (created if needed).
    #[arg(long, default_value = "out/texture")]
    pub out: PathBuf,
    /// Texel density R_min, texels per square metre (lowered automatically
    /// if the atlas would exceed 4096 x 4096 texels).
    #[arg(long, default_value_t = 2.0e6)]
    pub texels_per_m2: f64,
    /// File name stem of the outputs.
    #[arg(long, default_value = "truth")]
    pub stem: String,
}

pub fn texture_cmd(a: TextureArgs) -> Result<()> {
    use crate::estimate::atlas::Atlas;
    use crate::report::{write_face_ply, write_texture_maps, write_textured_obj, TextureMaps};
    let spec = SceneSpec::load(&a.scene)?;
    let surface = &spec.surface;
    let mesh = &surface.mesh;
    let atlas = Atlas::build(mesh, a.texels_per_m2)?;
    let owned: Vec<f32> = (0..atlas.texel_count())
        .map(|t| {
            atlas
                .texel_point(t)
                .map_or(0.0, |(f, p)| surface.albedo.at(p, f) as f32)
        })
        .collect();
    let albedo = atlas.fill_gutters(&owned, 0.0);
    let sigma = vec![0.0f32; albedo.len()];
    let seen: Vec<bool> = (0..albedo.len())
        .map(|t| atlas.source(t).is_some())
        .collect();
    let obj = write_textured_obj(&a.out, &a.stem, mesh, &atlas, &albedo)
        .with_context(|| format!("writing the textured mesh to {}", a.out.display()))?;
    let maps = TextureMaps {
        albedo: &albedo,
        sigma: &sigma,
        seen: &seen,
    };
    let mut files = write_texture_maps(&a.out, &a.stem, &atlas, maps)
        .with_context(|| format!("writing the texture maps to {}", a.out.display()))?;
    let face_albedo: Vec<f64> = (0..mesh.face_count())
        .map(|f| surface.face_mean_albedo(f))
        .collect();
    let ply = a.out.join(format!("{}_faces.ply", a.stem));
    write_face_ply(&ply, mesh, &face_albedo, &vec![0.0; mesh.face_count()])?;
    files.extend([obj.obj, obj.mtl, ply]);
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "atlas of {} ({} faces): {} x {} texels at {:.4e} texels/m^2{}",
        spec.surface_source,
        mesh.face_count(),
        atlas.width(),
        atlas.height(),
        atlas.texels_per_m2(),
        if atlas.texels_per_m2() < atlas.requested_texels_per_m2() {
            format!(
                " (lowered from {:.4e} to fit)",
                atlas.requested_texels_per_m2()
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(out, "wrote {} files to {}", files.len(), a.out.display());
    Ok(())
}
