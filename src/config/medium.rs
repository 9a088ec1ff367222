//! `[medium]`: the image model that descatters the frames, `model =
//! "single" | "multiple"` (default `multiple`: real water scatters many
//! times), with the multiple model's trace settings, and the model error
//! to assume when the calibration file does not give one.

use serde::Deserialize;

use super::{named, FieldError};
use crate::render::multiple::{ImageModel, ImageModelKind, MultipleSettings};

/// Fine pixels per side of a traced block when `[medium] stride_px` is not
/// given (40 x 30 blocks at 640 x 480).
pub const DEFAULT_STRIDE_PX: usize = 16;
/// Paths per traced block when `[medium] spp` is not given.
pub const DEFAULT_MODEL_SPP: usize = 256;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMedium {
    #[serde(default, deserialize_with = "named")]
    model: ImageModelKind,
    stride_px: Option<usize>,
    spp: Option<usize>,
    model_rel_error: Option<f64>,
}

/// The validated `[medium]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MediumConfig {
    pub model: ImageModel,
    /// Relative error of the model's image when the medium file has none
    /// (`[fit] model_rel_error`, written by `nbuv calibrate medium`).
    pub model_rel_error: Option<f64>,
}

impl Default for MediumConfig {
    /// `model = "multiple"` at the default stride and paths.
    fn default() -> Self {
        MediumConfig {
            model: ImageModel::Multiple(MultipleSettings {
                stride_px: DEFAULT_STRIDE_PX,
                spp: DEFAULT_MODEL_SPP,
                passes: 16,
                ..MultipleSettings::default()
            }),
            model_rel_error: None,
        }
    }
}

impl TryFrom<&RawMedium> for MediumConfig {
    type Error = FieldError;

    fn try_from(m: &RawMedium) -> Result<Self, FieldError> {
        let model = match m.model {
            ImageModelKind::Single => {
                if let Some((field, _)) = [("stride_px", m.stride_px), ("spp", m.spp)]
                    .into_iter()
                    .find(|(_, v)| v.is_some())
                {
                    return Err(FieldError::new(
                        format!("medium.{field}"),
                        "applies to the multiple-scattering model: set model = \"multiple\" or drop it",
                    ));
                }
                ImageModel::Single
            }
            ImageModelKind::Multiple => {
                let spp = m.spp.unwrap_or(DEFAULT_MODEL_SPP);
                let settings = MultipleSettings {
                    stride_px: m.stride_px.unwrap_or(DEFAULT_STRIDE_PX),
                    spp,
                    passes: crate::render::pathtrace::PathTraceSettings::default_passes(spp)
                        .unwrap_or(1),
                    ..MultipleSettings::default()
                };
                settings.validate().map_err(|e| {
                    let field = e.split_whitespace().next().unwrap_or("model");
                    FieldError::new(format!("medium.{field}"), e)
                })?;
                ImageModel::Multiple(settings)
            }
        };
        if let Some(e) = m.model_rel_error {
            if !(e.is_finite() && (0.0..1.0).contains(&e)) {
                return Err(FieldError::new(
                    "medium.model_rel_error",
                    format!("must be in [0, 1) (a fraction of the image), got {e}"),
                ));
            }
        }
        Ok(MediumConfig {
            model,
            model_rel_error: m.model_rel_error,
        })
    }
}
