//! Texture maps of an atlas: albedo and sigma as 16-bit PNG and float32
//! EXR, and the atlas arrays as NumPy files.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ::png::{BitDepth, ColorType, Encoder, ScaledFloat};

use super::{check_len, check_stem, ReportError};
use crate::estimate::atlas::Atlas;
use crate::io::{write_exr_f32, write_npy};

/// Text-chunk keyword of the sigma PNG that holds its scale
/// (`sigma = sample / 65535 * scale`).
pub const SIGMA_SCALE_KEY: &str = "nbuv:sigma_scale";

/// The per-texel maps to write, each [`Atlas::texel_count`] long, row-major
/// (as [`crate::estimate::atlas::TexelFusion`] returns them).
#[derive(Debug, Clone, Copy)]
pub struct TextureMaps<'a> {
    /// Fused albedo (linear).
    pub albedo: &'a [f32],
    /// Fused standard deviation of the albedo.
    pub sigma: &'a [f32],
    /// Whether any pixel informed the texel.
    pub seen: &'a [bool],
}

/// 16-bit samples of linear albedo: `round(clamp(a, 0, 1) * 65535)`; NaN
/// gives 0.
pub fn albedo_png16(albedo: &[f32]) -> Vec<u16> {
    albedo
        .iter()
        .map(|&a| {
            if a.is_nan() {
                0
            } else {
                (a.clamp(0.0, 1.0) as f64 * 65535.0).round() as u16
            }
        })
        .collect()
}

/// Write a 16-bit grey PNG with a gAMA chunk of 1.0 (linear samples) and
/// text chunks.
fn write_png16_linear(
    path: &Path,
    width: u32,
    height: u32,
    samples: &[u16],
    text: &[(&str, String)],
) -> Result<(), ReportError> {
    let file = File::create(path).map_err(|e| ReportError::io(path, "create the file", e))?;
    let encode_err = |e: ::png::EncodingError| {
        ReportError::Output(crate::io::OutputError::PngEncode {
            path: path.to_path_buf(),
            source: e,
        })
    };
    let mut encoder = Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(ColorType::Grayscale);
    encoder.set_depth(BitDepth::Sixteen);
    encoder.set_source_gamma(ScaledFloat::new(1.0));
    for (k, v) in text {
        encoder
            .add_text_chunk(k.to_string(), v.clone())
            .map_err(encode_err)?;
    }
    let mut writer = encoder.write_header().map_err(encode_err)?;
    let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_be_bytes()).collect();
    writer.write_image_data(&bytes).map_err(encode_err)?;
    writer.finish().map_err(encode_err)
}

/// Write the albedo texture `path` as a 16-bit linear grey PNG (see
/// [`albedo_png16`]).
pub fn write_albedo_png(path: &Path, atlas: &Atlas, albedo: &[f32]) -> Result<(), ReportError> {
    check_len(
        "the albedo texture",
        albedo.len(),
        atlas.texel_count(),
        "atlas texel",
    )?;
    write_png16_linear(
        path,
        atlas.width(),
        atlas.height(),
        &albedo_png16(albedo),
        &[
            (
                "Description",
                "nbuv fused albedo texture: linear albedo = sample / 65535 (clamped to [0, 1])"
                    .to_string(),
            ),
            ("Software", "nbuv".to_string()),
        ],
    )
}

/// The scale of the sigma PNG: the largest finite sigma rounded up to three
/// significant digits (1 if there is none).
fn sigma_scale(sigma: &[f32]) -> f64 {
    let max = sigma
        .iter()
        .filter(|s| s.is_finite())
        .fold(0.0f64, |m, &s| m.max(s as f64));
    if max <= 0.0 {
        return 1.0;
    }
    let e = 10f64.powi(max.log10().floor() as i32 - 2);
    (max / e).ceil() * e
}

/// Write every texture map and atlas array into `dir` (see the module docs
/// of [`crate::report`] for the files). Returns the paths written.
pub fn write_texture_maps(
    dir: &Path,
    stem: &str,
    atlas: &Atlas,
    maps: TextureMaps<'_>,
) -> Result<Vec<PathBuf>, ReportError> {
    check_stem(stem)?;
    let n = atlas.texel_count();
    check_len("the albedo texture", maps.albedo.len(), n, "atlas texel")?;
    check_len("the sigma texture", maps.sigma.len(), n, "atlas texel")?;
    check_len("the seen mask", maps.seen.len(), n, "atlas texel")?;
    std::fs::create_dir_all(dir).map_err(|e| ReportError::io(dir, "create the directory", e))?;
    let (w, h) = (atlas.width() as usize, atlas.height() as usize);
    let file = |suffix: &str| dir.join(format!("{stem}{suffix}"));
    let mut written = Vec::new();

    let p = file("_albedo.png");
    write_albedo_png(&p, atlas, maps.albedo)?;
    written.push(p);
    let p = file("_albedo.exr");
    write_exr_f32(&p, w, h, maps.albedo)?;
    written.push(p);
    let p = file("_sigma.exr");
    write_exr_f32(&p, w, h, maps.sigma)?;
    written.push(p);

    written.extend(write_sigma_png(dir, stem, atlas, maps.sigma)?);

    let p = file("_albedo.npy");
    write_npy(&p, w, h, maps.albedo)?;
    written.push(p);
    let p = file("_sigma.npy");
    write_npy(&p, w, h, maps.sigma)?;
    written.push(p);
    let seen: Vec<u8> = maps.seen.iter().map(|&s| s as u8).collect();
    let p = file("_seen.npy");
    write_npy(&p, w, h, &seen)?;
    written.push(p);
    let owner: Vec<i32> = (0..n)
        .map(|t| atlas.owner(t).map_or(-1, |f| f as i32))
        .collect();
    let p = file("_texel_face.npy");
    write_npy(&p, w, h, &owner)?;
    written.push(p);
    let uv: Vec<f32> = (0..atlas.face_count())
        .flat_map(|f| {
            atlas
                .uv_normalized(f)
                .into_iter()
                .flat_map(|c| [c[0] as f32, c[1] as f32])
        })
        .collect();
    let p = file("_face_uv.npy");
    write_npy(&p, 6, atlas.face_count(), &uv)?;
    written.push(p);
    Ok(written)
}

/// The sigma texture as a 16-bit PNG scaled to its maximum, and its
/// `_sigma.json` (the scale and encoding).
fn write_sigma_png(
    dir: &Path,
    stem: &str,
    atlas: &Atlas,
    sigma: &[f32],
) -> Result<[PathBuf; 2], ReportError> {
    let file = |suffix: &str| dir.join(format!("{stem}{suffix}"));
    let scale = sigma_scale(sigma);
    let samples: Vec<u16> = sigma
        .iter()
        .map(|&s| {
            if s.is_finite() {
                ((s as f64 / scale).clamp(0.0, 1.0) * 65535.0).round() as u16
            } else {
                u16::MAX
            }
        })
        .collect();
    let p = file("_sigma.png");
    write_png16_linear(
        &p,
        atlas.width(),
        atlas.height(),
        &samples,
        &[
            (SIGMA_SCALE_KEY, format!("{scale:e}")),
            (
                "Description",
                format!("nbuv fused albedo sigma: sigma = sample / 65535 * {scale:e}"),
            ),
            ("Software", "nbuv".to_string()),
        ],
    )?;
    let png = p.clone();
    let json = serde_json::json!({
        "file": format!("{stem}_sigma.png"),
        "quantity": "standard deviation of the fused albedo (linear albedo units)",
        "encoding": "sigma = sample / 65535 * scale",
        "scale": scale,
        "width": atlas.width(),
        "height": atlas.height(),
        "texels_per_m2": atlas.texels_per_m2(),
        "exr": format!("{stem}_sigma.exr"),
    });
    let p = file("_sigma.json");
    let text = serde_json::to_string_pretty(&json).expect("a JSON value serialises");
    std::fs::write(&p, text + "\n").map_err(|e| ReportError::io(&p, "write the file", e))?;
    Ok([png, p])
}
