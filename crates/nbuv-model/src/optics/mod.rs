//! The image-formation model (design notes section 2): the medium, the HG
//! phase function, direct and ambient irradiance, backscatter, and the
//! sensor. Radiometric quantities are in photoelectrons (e-), with the
//! camera constant folded into the light's `c0`.

pub mod beam;
pub mod medium;
pub mod quadrature;
pub mod sensor;
pub mod surface_light;

pub use beam::{
    cone_interval, inscattered_radiance, LightVisibility, LineQuadrature, Unoccluded, VisRay,
};
pub use medium::{hg_phase, Medium};
pub use sensor::{Exposure, Sensor};
pub use surface_light::{
    ambient_irradiance, ambient_irradiance_and_gradient, direct_irradiance, AmbientQuadrature,
    NoOccluder, Occluder,
};
