//! Planning (design notes section 4): the fast view predictor, candidate
//! light states, greedy NBUV, the fixed-baseline scheme, path optimisation
//! by pattern search, and the simulation loop of `nbuv simulate`.
//!
//! Planning never touches hardware: it works on a [`model::ScanModel`] and
//! returns views.

pub mod candidates;
pub mod frames;
pub mod greedy;
pub mod model;
pub mod path;
pub mod predict;
pub mod simulate;

pub use candidates::{paper_288, rig_40, LightTemplate, TravelEnvelope};
pub use greedy::{choose_light, choose_light_lookahead, choose_light_penalised, Choice};
pub use model::{ScanModel, View};
pub use predict::{predict_quality, predict_view, CameraGeometry, PredictorSettings};
pub use simulate::{simulate, SimConfig, SimReport, StrategyResult};

/// Why a plan or simulation could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("unknown scene {0:?} (expected one of hills, cube, tank)")]
    UnknownScene(String),
    #[error("no candidate light state inside the travel envelope at camera position {0:?}")]
    NoCandidates([f64; 3]),
    #[error(transparent)]
    Estimate(#[from] crate::estimate::EstimateError),
    #[error(transparent)]
    Output(#[from] crate::io::OutputError),
    #[error("{0}")]
    Invalid(String),
}
