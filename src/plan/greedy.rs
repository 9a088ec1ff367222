//! Greedy NBUV: at a camera position, the light state with the largest
//! predicted information gain, by exhaustive (rayon-parallel) search.

use rayon::prelude::*;

use crate::estimate::information_gain;
use crate::geometry::SpotLight;
use crate::plan::model::ScanModel;
use crate::plan::predict::{predict_quality, CameraGeometry, PredictorSettings};

/// The outcome of one greedy decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    /// Index of the chosen candidate.
    pub index: usize,
    /// Its predicted gain, nats.
    pub gain: f64,
    /// Predicted gain of every candidate, nats.
    pub gains: Vec<f64>,
}

/// Predicted gain of a sparse quality list against the current `q_ml`.
pub fn sparse_gain(lambda: &[f64], q_ml: &[f64], q: &[(u32, f64)]) -> f64 {
    q.iter()
        .map(|&(f, v)| {
            let f = f as usize;
            information_gain(&lambda[f..=f], &q_ml[f..=f], &[v])
        })
        .sum()
}

/// The best of `candidates` seen from `geom` (the camera's geometry pass,
/// computed once for all candidates), given the current fused quality
/// `q_ml` (prior included). `None` if there are no candidates.
pub fn choose_light(
    model: &ScanModel,
    geom: &CameraGeometry,
    candidates: &[SpotLight],
    q_ml: &[f64],
    settings: &PredictorSettings,
) -> Option<Choice> {
    let gains: Vec<f64> = candidates
        .par_iter()
        .map(|l| {
            sparse_gain(
                &model.lambda,
                q_ml,
                &predict_quality(model, geom, l, settings),
            )
        })
        .collect();
    let (index, gain) =
        gains
            .iter()
            .copied()
            .enumerate()
            .fold(None, |best: Option<(usize, f64)>, (i, g)| match best {
                Some((_, bg)) if bg >= g => best,
                _ => Some((i, g)),
            })?;
    Some(Choice { index, gain, gains })
}
