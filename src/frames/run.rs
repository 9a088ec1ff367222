//! `nbuv fuse --frames`: descatter and fuse a frame set over a mesh with
//! the calibration files, through the scan's own fusion ([`crate::fuse`]),
//! and write what a scan writes: the textured mesh, the PLY and per-face
//! arrays with sigma, the maps, per-view `rho_hat`/`sigma` EXRs,
//! `summary.json` (with the albedo RMSE, bias and z-scores against a truth
//! texture), the plots and `report.html`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{FrameSet, FrameSetError};
use crate::calibrate::files::{read_medium_file, MediumValues};
use crate::calibrate::CalibrationError;
use crate::estimate::QualityParams;
use crate::fuse::{
    scanned_faces, FuseError, FuseSetup, Fusion, PixelMask, StrategySummary, ViewFrame,
};
use crate::geometry::{load_mesh_with_uvs, Albedo, AlbedoTexture, Bvh, MeshError, Ray, Surface};
use crate::io::OutputError;
use crate::optics::Sensor;
use crate::plan::ScanModel;
use crate::render::RenderSettings;
use crate::report::run::{write_run_plots, write_run_report, RunHeader, RunStrategy, RunView};

/// What to fuse and where to.
#[derive(Debug, Clone)]
pub struct FuseFramesOptions {
    pub manifest: PathBuf,
    /// The mesh (default: the manifest's `mesh`).
    pub mesh: Option<PathBuf>,
    /// The true albedo texture (default: the manifest's `truth_texture`).
    pub truth_texture: Option<PathBuf>,
    /// The medium calibration (default: the manifest's `medium`).
    pub medium: Option<PathBuf>,
    /// The run directory to write.
    pub out: PathBuf,
    /// Stem of the outputs (default: the manifest's file stem).
    pub name: Option<String>,
    /// Pixel mask (default: the manifest's `fusion.mask`).
    pub mask: Option<PixelMask>,
    pub render: RenderSettings,
    /// The image model (default: the manifest's `fusion.model`, else the
    /// one the medium file was fitted with, else `multiple`).
    pub model: Option<crate::render::multiple::ImageModelKind>,
}

/// Why a frame set could not be fused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FuseFramesError {
    #[error(transparent)]
    Manifest(#[from] FrameSetError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("truth texture: {0}")]
    Texture(#[source] OutputError),
    #[error("{path}: {source}", path = .path.display())]
    Medium {
        path: PathBuf,
        #[source]
        source: CalibrationError,
    },
    /// `--out` is a scan's run directory.
    #[error("{} holds a scan: choose another --out (`nbuv fuse {0}` re-fuses the scan itself)", .out.display())]
    OutHoldsScan { out: PathBuf },
    /// Neither `--mesh` nor the manifest's `mesh`.
    #[error("{}: no mesh: give --mesh or `mesh` in the manifest", .manifest.display())]
    NoMesh { manifest: PathBuf },
    /// No frame's optical axis meets the mesh, so the texture resolution
    /// cannot be chosen.
    #[error("{}: no frame's optical axis meets the mesh: give fusion.r_min_px_per_m2", .manifest.display())]
    NoResolution { manifest: PathBuf },
    /// A truth texture for a mesh without texture coordinates on every face.
    #[error(
        "{}: the mesh has no texture coordinates on every face, so the truth texture {} cannot be mapped \
         (an OBJ needs `vt` and `f v/t` references; a PLY `texcoord` or per-vertex u v)",
        .mesh.display(),
        .texture.display()
    )]
    NoTextureCoordinates { mesh: PathBuf, texture: PathBuf },
    /// The truth texture cannot be averaged over the mesh's faces.
    #[error("{}: {message}", .mesh.display())]
    TextureMapping { mesh: PathBuf, message: String },
    /// Neither `--medium` nor the manifest's `medium`.
    #[error("{}: no medium calibration: give `medium` in the manifest or --medium (`nbuv calibrate medium --frames` writes one)", .manifest.display())]
    NoMedium { manifest: PathBuf },
    /// The medium file named does not exist.
    #[error("{}: the medium file {} does not exist: calibrate the medium first (`nbuv calibrate medium --frames SHEET.toml`)", .manifest.display(), .medium.display())]
    MediumMissing { manifest: PathBuf, medium: PathBuf },
    /// The summary could not be serialised.
    #[error("summary.json: {0}")]
    Summary(#[source] serde_json::Error),
    #[error(transparent)]
    Fuse(#[from] FuseError),
    /// Nothing to report: no face seen, or a figure of merit not finite.
    #[error("no result: {0}")]
    NoResult(String),
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// `summary.json` of a fused frame set.
#[derive(Debug, Clone, Serialize)]
pub struct FramesSummary {
    pub manifest: String,
    pub mesh: String,
    pub medium: String,
    pub truth_texture: Option<String>,
    /// Texture resolution used, px/m^2.
    pub r_min_px_per_m2: f64,
    pub scanned_faces: usize,
    pub strategies: BTreeMap<String, StrategySummary>,
}

/// Fuse the frame set of `o.manifest` into `o.out`.
// long: the command's steps in order (manifest, mesh, medium, model, setup, views, summary), each a few lines sharing the run's paths and names
pub fn fuse_frames(o: &FuseFramesOptions) -> Result<FramesSummary, FuseFramesError> {
    let _warnings = crate::warnings::collect();
    let set = FrameSet::load(&o.manifest)?;
    if o.out.join("journal.jsonl").exists() {
        return Err(FuseFramesError::OutHoldsScan { out: o.out.clone() });
    }
    let mesh_path =
        o.mesh
            .clone()
            .or_else(|| set.mesh.clone())
            .ok_or_else(|| FuseFramesError::NoMesh {
                manifest: set.path.clone(),
            })?;
    let (mesh, uvs) = load_mesh_with_uvs(&mesh_path)?;
    let texture_path = o
        .truth_texture
        .clone()
        .or_else(|| set.truth_texture.clone());
    let truth = match &texture_path {
        None => None,
        Some(p) => Some(truth_per_face(p, &mesh, uvs.as_ref(), &mesh_path)?),
    };
    let (medium_path, medium) = medium(o, &set)?;
    let surface = Surface::new(
        mesh,
        match &truth {
            Some(t) => Albedo::PerFace(std::sync::Arc::new(t.clone())),
            None => Albedo::Uniform(0.5),
        },
    );
    let bvh = Bvh::new(&surface.mesh);
    let r_min = match set.r_min_px_per_m2 {
        Some(r) => r,
        None => default_r_min(&set, &bvh).ok_or_else(|| FuseFramesError::NoResolution {
            manifest: set.path.clone(),
        })?,
    };
    let sensor = Sensor {
        read_noise_e: set.read_noise_e,
        full_well_e: set.full_well_e,
        ..Sensor::default()
    };
    let model = ScanModel::new(
        &surface,
        &bvh,
        medium.medium,
        sensor,
        set.intrinsics,
        set.rho_bar,
        QualityParams::new(r_min),
    );
    let image_model = match o
        .model
        .or(set.model)
        .or(medium.fitted_with)
        .unwrap_or_default()
    {
        crate::render::multiple::ImageModelKind::Single => {
            crate::render::multiple::ImageModel::Single
        }
        crate::render::multiple::ImageModelKind::Multiple => {
            crate::config::MediumConfig::default().model
        }
    };
    let setup = FuseSetup::new(model, o.render, o.mask.unwrap_or(set.mask))
        .map_err(FuseError::from)?
        .with_image_model(image_model, medium.model_rel_error.unwrap_or(0.0));
    let name = match &o.name {
        Some(n) => n.clone(),
        None => o.manifest.file_stem().map_or_else(
            || "frames".into(),
            |s| s.to_string_lossy().replace(char::is_whitespace, "_"),
        ),
    };
    let frames_dir = o.out.join("frames");
    std::fs::create_dir_all(&frames_dir).map_err(|source| FuseFramesError::Io {
        path: frames_dir.clone(),
        source,
    })?;
    let (fusion, views, run_views) = fuse_all(&set, &setup, &medium, &name, &o.out)?;
    let scanned = scanned_faces(&[&fusion.faces]);
    if !scanned.contains(&true) {
        return Err(FuseFramesError::NoResult(format!(
            "{}: no face of the mesh {} was seen in any frame: check the camera poses and the mesh's units and placement",
            set.path.display(),
            mesh_path.display()
        )));
    }
    fusion.write_outputs(&o.out, &name, &surface.mesh)?;
    let mut summary = FramesSummary {
        manifest: set.path.display().to_string(),
        mesh: mesh_path.display().to_string(),
        medium: medium_path.display().to_string(),
        truth_texture: texture_path.map(|p| p.display().to_string()),
        r_min_px_per_m2: r_min,
        scanned_faces: scanned.iter().filter(|&&s| s).count(),
        strategies: BTreeMap::new(),
    };
    let s = StrategySummary::new(&fusion.faces, &scanned, truth.as_deref(), views);
    if let Some((field, v)) = s.non_finite() {
        return Err(FuseFramesError::NoResult(format!(
            "{field} is {v}: the frames, the mesh or the calibration hold values the estimator cannot use"
        )));
    }
    summary.strategies.insert(name.clone(), s);
    let context = run_context(&set, &medium_path);
    write_summary_and_report(
        &o.out,
        &summary,
        &name,
        &fusion,
        &scanned,
        &surface,
        &run_views,
        truth.as_deref(),
        context,
    )?;
    Ok(summary)
}

/// The truth texture's mean albedo per face (the mesh needs texture
/// coordinates on every face).
fn truth_per_face(
    texture: &Path,
    mesh: &crate::geometry::Mesh,
    uvs: Option<&crate::geometry::FaceUvs>,
    mesh_path: &Path,
) -> Result<Vec<f64>, FuseFramesError> {
    let uvs = uvs.ok_or_else(|| FuseFramesError::NoTextureCoordinates {
        mesh: mesh_path.to_path_buf(),
        texture: texture.to_path_buf(),
    })?;
    let tex = AlbedoTexture::load(texture).map_err(FuseFramesError::Texture)?;
    tex.face_means(mesh, uvs)
        .map_err(|message| FuseFramesError::TextureMapping {
            mesh: mesh_path.to_path_buf(),
            message,
        })
}

/// The medium calibration (`--medium`, or the manifest's), and its path.
fn medium(
    o: &FuseFramesOptions,
    set: &FrameSet,
) -> Result<(PathBuf, MediumValues), FuseFramesError> {
    let medium_path = o
        .medium
        .clone()
        .or_else(|| set.medium_file.clone())
        .ok_or_else(|| FuseFramesError::NoMedium {
            manifest: set.path.clone(),
        })?;
    let medium = read_medium_file(&medium_path)
        .map_err(|source| FuseFramesError::Medium {
            path: set.path.clone(),
            source,
        })?
        .ok_or_else(|| FuseFramesError::MediumMissing {
            manifest: set.path.clone(),
            medium: medium_path.clone(),
        })?;
    Ok((medium_path, medium))
}

/// What the report says of where the frames and calibrations came from.
fn run_context(set: &FrameSet, medium_path: &Path) -> crate::report::run::RunContext {
    let mut context = crate::report::run::RunContext::new(false);
    context.backends = vec![
        format!(
            "camera: frames from disk, as the manifest {} lists them (not rendered by nbuv)",
            set.path.display()
        ),
        "plotter: none driven by this run (camera and light poses from the manifest)".into(),
    ];
    context
        .calibration
        .push(crate::report::run::CalibrationNote::read(
            "medium",
            medium_path,
            "not found",
        ));
    if let Some(sensor) = &set.sensor_file {
        context
            .calibration
            .push(crate::report::run::CalibrationNote::read(
                "sensor",
                sensor,
                "not found",
            ));
    }
    context.warnings = crate::warnings::so_far();
    context
}

/// Read, descatter and fuse every frame; the views for the summary and
/// the report.
fn fuse_all(
    set: &FrameSet,
    setup: &FuseSetup,
    medium: &MediumValues,
    name: &str,
    out: &Path,
) -> Result<(Fusion, Vec<serde_json::Value>, Vec<RunView>), FuseFramesError> {
    let mut fusion = Fusion::new(setup);
    let (mut views, mut run_views) = (Vec::new(), Vec::new());
    let k = &set.intrinsics;
    for (i, spec) in set.frames.iter().enumerate() {
        let img = set.read_frame(i)?;
        let light = set.light(i, Some(medium))?;
        let stem = format!("frames/{name}_{i:03}");
        let image = spec.image.display().to_string();
        fusion.add_view(
            setup,
            &ViewFrame {
                name: &image,
                camera: set.camera(i),
                light,
                width: k.width as usize,
                height: k.height as usize,
                image_e: &img.image_e,
                saturated: &img.saturated,
                frames_averaged: spec.frames_averaged as usize,
                stem: &stem,
            },
            out,
        )?;
        let c = spec.pose.position;
        views.push(serde_json::json!({
            "view": i,
            "image": image,
            "dark": spec.dark.as_ref().map(|d| d.display().to_string()),
            "exposure_s": spec.exposure_s,
            "camera_position_m": c.to_array(),
            "light_position_m": light.position.to_array(),
            "light_direction": light.direction.to_array(),
            "light_half_angle_deg": light.half_angle_rad.to_degrees(),
            "c0": light.c0,
            "saturated_pixels": img.saturated.iter().filter(|&&s| s).count(),
        }));
        run_views.push(RunView {
            view: i,
            camera_xy_m: [c.x, c.y],
            light_xy_m: [light.position.x, light.position.y],
            camera_label: format!("{:.4}, {:.4}, {:.4}", c.x, c.y, c.z),
            light_label: format!(
                "{:.4}, {:.4}, {:.4}",
                light.position.x, light.position.y, light.position.z
            ),
            predicted_gain: None,
            candidates: Vec::new(),
            frame_href: relative_href(out, &spec.image),
            stem,
        });
    }
    Ok((fusion, views, run_views))
}

/// `summary.json`, the plots and `report.html`.
#[allow(clippy::too_many_arguments)]
fn write_summary_and_report(
    out: &Path,
    summary: &FramesSummary,
    name: &str,
    fusion: &Fusion,
    scanned: &[bool],
    surface: &Surface,
    run_views: &[RunView],
    truth: Option<&[f64]>,
    context: crate::report::run::RunContext,
) -> Result<(), FuseFramesError> {
    let io = |path: PathBuf| move |source| FuseFramesError::Io { path, source };
    let text = serde_json::to_string_pretty(summary).map_err(FuseFramesError::Summary)?;
    std::fs::write(out.join("summary.json"), text).map_err(io(out.join("summary.json")))?;
    let (sigma, albedo) = (fusion.faces.sigma_ml(), fusion.faces.rho_ml());
    let strategies = [RunStrategy {
        name,
        summary: &summary.strategies[name],
        albedo: &albedo,
        sigma: &sigma,
        views: run_views,
    }];
    let plots = write_run_plots(out, &surface.mesh, scanned, &strategies, truth)
        .map_err(FuseError::from)?;
    let header = RunHeader {
        title: "nbuv fuse --frames",
        subtitle: format!(
            "frames: {} &middot; mesh: {} &middot; medium: {} &middot; scanned faces: {}",
            summary.manifest, summary.mesh, summary.medium, summary.scanned_faces
        ),
        camera_column: "camera m",
        light_column: "light m",
        links: vec![("summary.json", "summary.json")],
        context,
    };
    write_run_report(out, &header, &strategies, &plots).map_err(io(out.join("report.html")))
}

/// A link from the run directory `out` to `file`: absolute, as a file URL
/// would need no more.
fn relative_href(out: &Path, file: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (o, f) = (abs(out), abs(file));
    match f.strip_prefix(&o) {
        Ok(rel) => rel.display().to_string(),
        Err(_) => format!("file://{}", f.display()),
    }
}

/// R_min when the manifest gives none: a quarter of the nadir resolution
/// `fx fy / d^2` at the median distance `d` from the cameras along their
/// optical axes to the mesh (the scan's rule at its altitude).
fn default_r_min(set: &FrameSet, bvh: &Bvh) -> Option<f64> {
    let mut d: Vec<f64> = set
        .frames
        .iter()
        .filter_map(|f| {
            bvh.cast(&Ray::new(f.pose.position, f.pose.forward()), f64::INFINITY)
                .map(|h| h.t)
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    Some(crate::plan::model::r_min_from_nadir(
        &set.intrinsics,
        median,
        0.25,
    ))
}
