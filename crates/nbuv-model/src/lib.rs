//! nbuv-model: the model of "The Next Best Underwater View" (Sheinin &
//! Schechner), with no hardware in it.
//!
//! Geometry ([`geometry`]: poses, cameras, lights, meshes, ray casting), the
//! image-formation model in a scattering medium ([`optics`]), the renderer
//! ([`render`]), descattering and fusion ([`estimate`]), view planning and
//! the simulation loop ([`plan`]), the built-in scenes ([`scenes`]), small
//! linear algebra ([`math`]) and the file formats (EXR, NumPy, PNG: [`io`]).
//! Nothing here talks to a device; the only I/O is reading and writing files.

pub mod clearance;
pub mod estimate;
pub mod geometry;
pub mod io;
pub mod limits;
pub mod math;
pub mod optics;
pub mod plan;
pub mod render;
pub mod scenes;
