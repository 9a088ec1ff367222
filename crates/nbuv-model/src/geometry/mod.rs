//! Geometry: poses, the camera, the spot light, meshes and ray casting.
//! Metres and radians throughout.

pub mod bvh;
pub mod camera;
pub mod camera_yaml;
pub mod light;
pub mod mesh;
pub mod mesh_io;
pub mod pose;
pub mod raycast;
pub mod surface;
pub mod texture;

pub use bvh::Bvh;
pub use camera::{Camera, Distortion, Intrinsics};
pub use camera_yaml::{load_intrinsics, CameraFileError};
pub use light::SpotLight;
pub use mesh::{Mesh, MeshError};
pub use mesh_io::{load_mesh, load_mesh_with_uvs, save_mesh, FaceUvs};
pub use pose::Pose;
pub use raycast::{Hit, Ray};
pub use surface::{Albedo, Surface};
pub use texture::AlbedoTexture;
