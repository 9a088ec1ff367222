//! Estimation (design notes section 3): descattering of one frame, per-face
//! quality of a view, scalar per-face maximum-likelihood fusion (and the
//! plain-averaging baseline), and the information gain of a candidate view.
//!
//! Units: albedo is dimensionless in [0, 1]; variances are of albedo;
//! qualities `Q = 1 / sigma^2` are per patch (a patch is `1 / R_min` m^2 of
//! surface, see [`quality`]).

pub mod atlas;
pub mod descatter;
pub mod descatter_multiple;
pub mod fusion;
pub mod gain;
pub mod quality;

pub use descatter::{descatter, Conditioning, DescatterOptions, Descattered};
pub use descatter_multiple::{descatter_multiple, MultipleDescatterOptions};
pub use fusion::{AveragingFusion, FaceFusion, Q_PRIOR, RHO_PRIOR};
pub use gain::{entropy_sum, information_gain, total_uncertainty};
pub use quality::{patch_variance, FaceQuality, QualityParams, ViewQuality};

/// Why an estimation step was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EstimateError {
    /// Two buffers of one frame disagree in size.
    #[error("{what} has {len} samples, but the frame is {width} x {height} = {expected}")]
    SizeMismatch {
        what: &'static str,
        len: usize,
        width: usize,
        height: usize,
        expected: usize,
    },
    /// A per-face buffer does not match the mesh.
    #[error("{what} has {len} entries, but the mesh has {faces} faces")]
    FaceCountMismatch {
        what: &'static str,
        len: usize,
        faces: usize,
    },
    /// A parameter is out of its range.
    #[error("parameter `{name}` = {value}: {message}")]
    BadParameter {
        name: &'static str,
        value: f64,
        message: &'static str,
    },
}

pub(crate) fn check_len(
    what: &'static str,
    len: usize,
    width: usize,
    height: usize,
) -> Result<(), EstimateError> {
    if len != width * height {
        return Err(EstimateError::SizeMismatch {
            what,
            len,
            width,
            height,
            expected: width * height,
        });
    }
    Ok(())
}
