//! Writing a path-traced view to a folder (`nbuv render --physics full`):
//! the image with every order of scattering, its per-pixel standard error,
//! the single-scatter part and its standard error, the noisy exposure, as
//! float32 EXR (and NumPy `.npy` on request), a PNG preview and a JSON
//! description.

use std::path::{Path, PathBuf};

use crate::io::{write_exr_f32, write_npy, write_png_gray8, OutputError};
use crate::optics::Exposure;
use crate::render::pathtrace::PathTracedFrame;

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Write `frame` and its noisy `exposure` into `dir` (created if needed).
/// Returns the files written. `metadata` goes to `render.json` next to a
/// description of every file.
pub fn write_pathtraced(
    dir: &Path,
    frame: &PathTracedFrame,
    exposure: &Exposure,
    npy: bool,
    metadata: serde_json::Value,
) -> Result<Vec<PathBuf>, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.to_path_buf(),
        action: "create the output folder",
        source,
    })?;
    let (w, h) = (frame.width, frame.height);
    let sat: Vec<f32> = exposure.saturated.iter().map(|&s| s as u8 as f32).collect();
    let comps: [(&str, &str, Vec<f32>); 6] = [
        ("I", "noise-free image, every order of scattering (path traced), e- (the model's I units)", f32s(&frame.image)),
        ("I_std_error", "standard error of I per pixel (from the passes), e-", f32s(&frame.std_error)),
        ("I_single", "single-scatter part of I (surface lit directly + water along the ray: the model's rho E_D + B), e-", f32s(&frame.single)),
        ("I_single_std_error", "standard error of I_single per pixel, e-", f32s(&frame.single_std_error)),
        ("I_noisy", "noisy image (photon + read noise, quantised, clipped at full well), e-", exposure.electrons.clone()),
        ("saturated", "1 where the pixel reached the full well (no information)", sat),
    ];
    let mut written = Vec::new();
    let mut files = serde_json::Map::new();
    for (stem, what, data) in &comps {
        let p = dir.join(format!("{stem}.exr"));
        write_exr_f32(&p, w, h, data)?;
        files.insert(format!("{stem}.exr"), (*what).into());
        written.push(p);
        if npy {
            let p = dir.join(format!("{stem}.npy"));
            write_npy(&p, w, h, data)?;
            files.insert(format!("{stem}.npy"), (*what).into());
            written.push(p);
        }
    }
    if npy {
        let p = dir.join("dn.npy");
        write_npy(&p, w, h, &exposure.dn)?;
        files.insert("dn.npy".into(), "raw counts of I_noisy, DN".into());
        written.push(p);
    }
    let p = dir.join("preview.png");
    write_png_gray8(
        &p,
        w,
        h,
        &crate::io::preview_gray8(&exposure.electrons, w, h),
    )?;
    files.insert(
        "preview.png".into(),
        "tone-mapped preview of I_noisy (99.5th percentile to white, sRGB)".into(),
    );
    written.push(p);
    let json = serde_json::json!({
        "width": w,
        "height": h,
        "layout": "row-major, row 0 at the top; numpy arrays have shape (height, width)",
        "physics": "full",
        "files": files,
        "metadata": metadata,
        "segments": frame.segments,
    });
    let p = dir.join("render.json");
    std::fs::write(&p, serde_json::to_string_pretty(&json).expect("json")).map_err(|source| {
        OutputError::Io {
            path: p.clone(),
            action: "write",
            source,
        }
    })?;
    written.push(p);
    Ok(written)
}
