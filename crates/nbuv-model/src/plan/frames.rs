//! Rendered frames of planned views and what the estimator makes of them:
//! the real renderer, `Frame::expose` for the noise, descattering and the
//! per-face quality.

use crate::estimate::{descatter, DescatterOptions, Descattered, EstimateError, ViewQuality};
use crate::optics::Exposure;
use crate::plan::model::{ScanModel, View};
use crate::render::{render, Frame, RenderSettings, Scene};

/// Render a view with the full renderer.
pub fn render_view(model: &ScanModel, view: &View, settings: &RenderSettings) -> Frame {
    let scene = Scene {
        surface: model.surface,
        bvh: model.bvh,
        medium: model.medium,
    };
    render(
        &scene,
        &view.camera(model.intrinsics),
        &view.light,
        settings,
    )
}

/// Descatter a frame (with `exposure`: the noisy image; without: the
/// noise-free one, saturated where it reaches the full well) and compute
/// the per-face quality.
pub fn frame_quality(
    model: &ScanModel,
    frame: &Frame,
    exposure: Option<&Exposure>,
) -> Result<(Descattered, ViewQuality), EstimateError> {
    let opts = DescatterOptions::new(model.rho_bar, model.sensor.read_noise_e);
    let full = model.sensor.full_well_e;
    let (image, saturated): (Vec<f32>, Vec<bool>) = match exposure {
        Some(x) => (x.electrons.clone(), x.saturated.clone()),
        None => (
            frame.clean.iter().map(|&v| v as f32).collect(),
            frame.clean.iter().map(|&v| v >= full).collect(),
        ),
    };
    let d = descatter(
        frame.width,
        frame.height,
        &image,
        &frame.backscatter,
        &frame.signal,
        &saturated,
        &opts,
    )?;
    let q = ViewQuality::from_frame(
        &frame.face_id,
        &d,
        model.surface.mesh.areas_m2(),
        &model.quality,
    )?;
    Ok((d, q))
}
