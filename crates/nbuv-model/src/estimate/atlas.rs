//! The texture atlas and per-texel fusion (paper, appendix A).
//!
//! - [`Atlas`]: every mesh face a triangle in one texture image at
//!   `texels_per_m2` (R_min), with per-face UVs ([`layout`]).
//! - [`TexelFusion`]: per-texel inverse-variance fusion of descattered
//!   frames with the prior, giving the fused albedo and sigma per texel
//!   ([`fusion`]).
//!
//! ```no_run
//! # use std::sync::Arc;
//! # use nbuv_model::estimate::atlas::{Atlas, FrameView, TexelFusion};
//! # fn demo(mesh: &nbuv_model::geometry::Mesh, bvh: &nbuv_model::geometry::Bvh,
//! #         camera: &nbuv_model::geometry::Camera, rho: &[f32], var: &[f32], valid: &[bool])
//! #         -> Result<(), Box<dyn std::error::Error>> {
//! let atlas = Arc::new(Atlas::build(mesh, 2.0e6)?);
//! let mut fusion = TexelFusion::new(Arc::clone(&atlas));
//! let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
//! fusion.add_view(camera, bvh, FrameView { width, height, rho_hat: rho, variance: var, valid })?;
//! let (albedo, sigma, seen) = (fusion.albedo(), fusion.sigma(), fusion.seen());
//! # Ok(()) }
//! ```

pub mod fusion;
pub mod layout;

pub use fusion::{FrameView, FusionError, FusionOptions, TexelFusion, ViewStats};
pub use layout::{Atlas, AtlasError, AtlasOptions, Chart, OverflowPolicy, NONE};

#[cfg(test)]
mod tests;
