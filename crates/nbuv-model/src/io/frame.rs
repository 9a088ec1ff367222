//! Writing a rendered view to a folder: one float32 EXR per component, the
//! same as NumPy `.npy` on request, a PNG preview and a JSON description.

use std::path::{Path, PathBuf};

use crate::io::{write_exr_f32, write_npy, write_png_gray8, OutputError};
use crate::optics::Exposure;
use crate::render::Frame;

/// One output array: file stem, description with units, values.
struct Component<'a> {
    stem: &'static str,
    what: &'static str,
    data: std::borrow::Cow<'a, [f32]>,
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Write `frame` and its noisy `exposure` into `dir` (created if needed).
/// Returns the files written. `metadata` is stored in `render.json` next
/// to a description of every file.
pub fn write_frame(
    dir: &Path,
    frame: &Frame,
    exposure: &Exposure,
    npy: bool,
    metadata: serde_json::Value,
) -> Result<Vec<PathBuf>, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.to_path_buf(),
        action: "create the output folder",
        source,
    })?;
    let mut out = Written::default();
    write_components(dir, frame, exposure, npy, &mut out)?;
    write_integer_buffers(dir, frame, exposure, npy, &mut out)?;
    write_preview(dir, frame, exposure, &mut out)?;
    let p = write_description(dir, frame, out.files, metadata)?;
    out.written.push(p);
    Ok(out.written)
}

/// The files written so far, and their descriptions for `render.json`.
#[derive(Default)]
struct Written {
    written: Vec<PathBuf>,
    files: serde_json::Map<String, serde_json::Value>,
}

/// The float components as EXR (and npy).
fn write_components(
    dir: &Path,
    frame: &Frame,
    exposure: &Exposure,
    npy: bool,
    out: &mut Written,
) -> Result<(), OutputError> {
    let (w, h) = (frame.width, frame.height);
    let comps = [
        Component { stem: "D", what: "direct irradiance D at the seen point (light units, before 1/pi and camera-path attenuation)", data: f32s(&frame.direct).into() },
        Component { stem: "A", what: "ambient irradiance A (single-scattered in-beam light) at the seen point, same units as D", data: f32s(&frame.ambient).into() },
        Component { stem: "B", what: "backscatter B, e-", data: f32s(&frame.backscatter).into() },
        Component { stem: "E", what: "signal E = (D + A) exp(-beta l_SC) / pi, e- per unit albedo", data: f32s(&frame.signal).into() },
        Component { stem: "I", what: "noise-free image I = rho E + B, e-", data: f32s(&frame.clean).into() },
        Component { stem: "I_noisy", what: "noisy image (photon + read noise, quantised, clipped at full well), e-", data: exposure.electrons.as_slice().into() },
        Component { stem: "albedo", what: "ground-truth albedo of the seen point (0 where nothing is seen)", data: f32s(&frame.albedo).into() },
        Component { stem: "depth", what: "camera-frame z of the seen point, m (NaN where nothing is seen)", data: frame.depth_m.as_slice().into() },
    ];
    for c in &comps {
        let p = dir.join(format!("{}.exr", c.stem));
        write_exr_f32(&p, w, h, &c.data)?;
        out.files.insert(format!("{}.exr", c.stem), c.what.into());
        out.written.push(p);
        if npy {
            let p = dir.join(format!("{}.npy", c.stem));
            write_npy(&p, w, h, &c.data)?;
            out.files.insert(format!("{}.npy", c.stem), c.what.into());
            out.written.push(p);
        }
    }
    Ok(())
}

/// The face index and saturation masks as EXR (and, with the raw counts, npy).
fn write_integer_buffers(
    dir: &Path,
    frame: &Frame,
    exposure: &Exposure,
    npy: bool,
    out: &mut Written,
) -> Result<(), OutputError> {
    let (w, h) = (frame.width, frame.height);
    let face_f: Vec<f32> = frame.face_id.iter().map(|&f| f as f32).collect();
    let p = dir.join("face_id.exr");
    write_exr_f32(&p, w, h, &face_f)?;
    out.files.insert(
        "face_id.exr".into(),
        "face index seen by each pixel, -1 for none (exact below 2^24 faces)".into(),
    );
    out.written.push(p);
    let sat: Vec<u8> = exposure.saturated.iter().map(|&s| s as u8).collect();
    let sat_f: Vec<f32> = sat.iter().map(|&s| s as f32).collect();
    let p = dir.join("saturated.exr");
    write_exr_f32(&p, w, h, &sat_f)?;
    out.files.insert(
        "saturated.exr".into(),
        "1 where the pixel reached the full well (no information)".into(),
    );
    out.written.push(p);
    if npy {
        for (name, res) in [
            (
                "face_id.npy",
                write_npy(dir.join("face_id.npy"), w, h, &frame.face_id),
            ),
            (
                "saturated.npy",
                write_npy(dir.join("saturated.npy"), w, h, &sat),
            ),
            ("dn.npy", write_npy(dir.join("dn.npy"), w, h, &exposure.dn)),
        ] {
            res?;
            out.files.insert(
                name.into(),
                "see the EXR of the same name; dn.npy: raw counts, DN".into(),
            );
            out.written.push(dir.join(name));
        }
    }
    Ok(())
}

/// The tone-mapped PNG preview of the noisy image.
fn write_preview(
    dir: &Path,
    frame: &Frame,
    exposure: &Exposure,
    out: &mut Written,
) -> Result<(), OutputError> {
    let (w, h) = (frame.width, frame.height);
    let p = dir.join("preview.png");
    write_png_gray8(
        &p,
        w,
        h,
        &crate::io::preview_gray8(&exposure.electrons, w, h),
    )?;
    out.files.insert(
        "preview.png".into(),
        "tone-mapped preview of I_noisy (99.5th percentile to white, sRGB)".into(),
    );
    out.written.push(p);
    Ok(())
}

/// `render.json`: the size, the layout, every file's description and the metadata.
fn write_description(
    dir: &Path,
    frame: &Frame,
    files: serde_json::Map<String, serde_json::Value>,
    metadata: serde_json::Value,
) -> Result<PathBuf, OutputError> {
    let (w, h) = (frame.width, frame.height);
    let json = serde_json::json!({
        "width": w,
        "height": h,
        "layout": "row-major, row 0 at the top; numpy arrays have shape (height, width)",
        "files": files,
        "metadata": metadata,
        "ambient_evaluations": frame.ambient_evaluations,
        "backscatter_evaluations": frame.backscatter_evaluations,
    });
    let p = dir.join("render.json");
    std::fs::write(&p, serde_json::to_string_pretty(&json).expect("json")).map_err(|source| {
        OutputError::Io {
            path: p.clone(),
            action: "write",
            source,
        }
    })?;
    Ok(p)
}
