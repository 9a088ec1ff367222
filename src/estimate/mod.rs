//! Estimation: descattering, per-face quality, fusion and information gain
//! (DESIGN.md section 3).

pub mod atlas;
