//! The renderer: for one camera pose and one light state, per-pixel D, A,
//! B, E, the noise-free image I = rho E + B, and face-id and depth buffers.
//!
//! Fast path: primary visibility by BVH ray casting; surface shadows from
//! the light's distance map with exact shadow rays where it is ambiguous;
//! the smooth terms A and B evaluated on a coarse grid and refined where the
//! geometry or the values call for it ([`adaptive`]). The brute-force path
//! ([`RenderSettings::brute_force`]) evaluates every pixel exactly with
//! exact shadow rays and fine quadrature; tests compare the two.

pub mod adaptive;
pub mod light_map;
pub mod multiple;
pub mod pathtrace;
pub mod primary;
pub mod raster;

use std::f64::consts::PI;

use rayon::prelude::*;

use crate::geometry::{Bvh, Camera, Mesh, Ray, SpotLight, Surface};
use crate::math::Vec3;
use crate::optics::{
    ambient_irradiance_and_gradient, direct_irradiance, inscattered_radiance, AmbientQuadrature,
    Exposure, LightVisibility, LineQuadrature, Medium, Occluder, Sensor,
};
pub use adaptive::AdaptiveParams;
pub use light_map::{ExactVisibility, LightMap};
pub use primary::{PixelHit, PrimaryVisibility};

impl Occluder for Bvh {
    fn free_distance(&self, origin: Vec3, dir: Vec3, t_max: f64) -> f64 {
        self.cast(&Ray::new(origin, dir), t_max)
            .map_or(t_max, |h| h.t)
    }
    fn blocked(&self, origin: Vec3, dir: Vec3, t_max: f64) -> bool {
        self.occluded(&Ray::new(origin, dir), t_max)
    }
}

/// How a view is rendered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// Side of the light's distance map, texels. Default 1024.
    pub light_map_size: usize,
    /// Adaptive evaluation of the ambient term A.
    pub ambient_grid: AdaptiveParams,
    /// Adaptive evaluation of the backscatter B.
    pub backscatter_grid: AdaptiveParams,
    /// Tolerance of A's adaptive refinement relative to the rest of the
    /// pixel's image value (`D` and `B` for a white surface): A's error may
    /// use this fraction of it on top of `ambient_grid.rel_tol`. Default 2e-3.
    pub image_rel_tol: f64,
    /// Quadrature of A at each evaluated point.
    pub ambient: AmbientQuadrature,
    /// Quadrature of B along each evaluated camera ray.
    pub backscatter: LineQuadrature,
    /// Evaluate everything at every pixel with exact shadow rays and fine
    /// quadrature (slow; the reference for tests).
    pub brute_force: bool,
    /// When A is refined beside large occluders. Default
    /// [`OccluderRefinement::Auto`].
    pub occluders: OccluderRefinement,
}

/// When the renderer refines the ambient term A beside large occluders
/// (the quadrature's `occluded_rel_tol` set to
/// [`AmbientQuadrature::ACCURATE`]'s, and a light map of at least
/// [`OCCLUDED_LIGHT_MAP`] texels).
///
/// A box, a step, a cube or a sphere seen from the floor beside it hides
/// light in windows between its silhouettes that the default twelve
/// azimuths step over (measured: up to 20% of the pixel beside a box, 0.8%
/// beside a sphere). A low relief (the `tank` and `hills` scenes, whose
/// faces meet at under 20 degrees and turn at most about 50 degrees from
/// the general orientation) does not, and the refinement there costs time
/// (1.5-1.7x per frame) without changing A by more than its tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OccluderRefinement {
    /// Refine if the mesh has an edge sharper than [`CREASE_RAD`] or a face
    /// steeper than [`STEEP_RAD`] (a large occluder).
    #[default]
    Auto,
    /// Always refine.
    Always,
    /// Use the settings' quadrature as it is.
    Never,
}

/// An edge whose faces' normals differ by more than this (30 degrees) is a
/// crease, radians.
pub const CREASE_RAD: f64 = std::f64::consts::PI / 6.0;

/// A face whose normal turns more than this (60 degrees) from the mesh's
/// mean normal stands up from the surface (a wall, a sphere's side),
/// radians.
pub const STEEP_RAD: f64 = std::f64::consts::PI / 3.0;

/// The smallest light map used where occluders are refined, texels (the
/// volumetric shadow of a box edge seen from beside it: 1024 texels left
/// 3% of the pixel there, 2048 0.4%).
pub const OCCLUDED_LIGHT_MAP: usize = 2048;

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            light_map_size: 1024,
            ambient_grid: AdaptiveParams {
                step: 32,
                rel_tol: 3e-3,
                abs_tol: 0.0,
            },
            backscatter_grid: AdaptiveParams {
                step: 8,
                rel_tol: 1e-3,
                abs_tol: 0.0,
            },
            image_rel_tol: 2e-3,
            ambient: AmbientQuadrature::DEFAULT,
            backscatter: LineQuadrature::BACKSCATTER,
            brute_force: false,
            occluders: OccluderRefinement::Auto,
        }
    }
}

impl RenderSettings {
    /// Looser refinement of A than the default (p99 error of E about 0.2%,
    /// well under a frame's photon noise) for half the cost, and no
    /// refinement beside occluders: for frames that are descattered with E
    /// and B rendered by the same settings (simulations, the scan's model).
    pub fn fast() -> Self {
        let d = RenderSettings::default();
        RenderSettings {
            light_map_size: 512,
            ambient_grid: AdaptiveParams {
                rel_tol: 2e-2,
                ..d.ambient_grid
            },
            image_rel_tol: 2e-2,
            occluders: OccluderRefinement::Never,
            ..d
        }
    }

    /// The brute-force reference settings.
    pub fn reference() -> Self {
        RenderSettings {
            brute_force: true,
            ambient: AmbientQuadrature::FINE,
            light_map_size: 2048,
            occluders: OccluderRefinement::Never,
            ..RenderSettings::default()
        }
    }

    /// Whether these settings refine A beside the occluders of `mesh`.
    pub fn refines_occluders(&self, mesh: &Mesh) -> bool {
        match self.occluders {
            OccluderRefinement::Always => true,
            OccluderRefinement::Never => false,
            OccluderRefinement::Auto => {
                mesh.sharpest_edge_rad() > CREASE_RAD || mesh.steepest_face_rad() > STEEP_RAD
            }
        }
    }

    /// The settings a view of `mesh` is rendered with: those given, with
    /// the occluder refinement applied if it is on.
    pub fn resolved(&self, mesh: &Mesh) -> RenderSettings {
        if !self.refines_occluders(mesh) {
            return *self;
        }
        let tol = if self.ambient.occluded_rel_tol > 0.0 {
            self.ambient.occluded_rel_tol
        } else {
            AmbientQuadrature::ACCURATE.occluded_rel_tol
        };
        RenderSettings {
            light_map_size: self.light_map_size.max(OCCLUDED_LIGHT_MAP),
            ambient: AmbientQuadrature {
                occluded_rel_tol: tol,
                ..self.ambient
            },
            ..*self
        }
    }
}

/// A rendered view. Images are row-major, `width` x `height`; radiometric
/// values in e-.
#[derive(Debug, Clone)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    /// Direct irradiance at the seen surface point, before the 1/pi and the
    /// camera-path attenuation (light units: e- per unit `c0` geometry).
    pub direct: Vec<f64>,
    /// Ambient irradiance (single-scattered in-beam light), same units.
    pub ambient: Vec<f64>,
    /// Backscatter B along the pixel's ray, e-.
    pub backscatter: Vec<f64>,
    /// Signal E = (D + A) exp(-beta l_SC) / pi, e- per unit albedo.
    pub signal: Vec<f64>,
    /// Ground-truth albedo of the seen point (0 where nothing is seen).
    pub albedo: Vec<f64>,
    /// Noise-free image I = rho E + B, e-.
    pub clean: Vec<f64>,
    /// Face seen by each pixel, -1 for none.
    pub face_id: Vec<i32>,
    /// Camera-frame z of the seen point, metres (NaN for none).
    pub depth_m: Vec<f32>,
    /// Whether the seen point is directly lit (`vis(s, l)` and in the cone).
    pub lit: Vec<bool>,
    /// Exact evaluations of A spent (a cost measure).
    pub ambient_evaluations: usize,
    /// Exact evaluations of B spent.
    pub backscatter_evaluations: usize,
}

impl Frame {
    /// A noisy exposure of the clean image.
    pub fn expose(&self, sensor: &Sensor, seed: u64) -> Exposure {
        sensor.expose(&self.clean, self.width, seed)
    }
}

/// Everything of the scene that does not change between views.
pub struct Scene<'a> {
    pub surface: &'a Surface,
    pub bvh: &'a Bvh,
    pub medium: Medium,
}

/// The shadow test `vis(s, l)` for every pixel's surface point: true if the
/// point is inside the cone and the light reaches it. Uses the distance map
/// with exact rays where it is ambiguous, or (`map` = `None`) exact rays
/// everywhere.
pub fn surface_shadows(
    primary: &PrimaryVisibility,
    map: Option<&LightMap>,
    bvh: &Bvh,
    light: &SpotLight,
) -> Vec<bool> {
    // `SpotLight::in_cone` with the cosine taken once
    let c2 = light.cos_half_angle().powi(2);
    let in_cone = |p: Vec3| {
        let v = p - light.position;
        let along = v.dot(light.direction);
        along > 0.0 && along * along >= c2 * v.norm2()
    };
    primary
        .hits
        .par_iter()
        .with_min_len(primary.width)
        .map(|hit| match hit {
            Some(hp) if in_cone(hp.point) => match map {
                Some(m) => m.surface_lit(bvh, hp.point, hp.normal),
                None => light_map::exact_surface_lit(bvh, light.position, hp.point, hp.normal),
            },
            _ => false,
        })
        .collect()
}

/// Render one view.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    light: &SpotLight,
    settings: &RenderSettings,
) -> Frame {
    let primary = PrimaryVisibility::compute(camera, scene.bvh);
    render_with_primary(scene, camera, &primary, light, settings)
}

// long: the renderer's per-view pipeline (direct, backscatter, ambient, each with its closures for the adaptive fill); a split waits for an A/B in benches/render.rs on an idle machine
/// Render one view from a precomputed geometry pass (the primary visibility
/// depends only on the camera).
pub fn render_with_primary(
    scene: &Scene,
    camera: &Camera,
    primary: &PrimaryVisibility,
    light: &SpotLight,
    settings: &RenderSettings,
) -> Frame {
    let (w, h) = (primary.width, primary.height);
    let medium = &scene.medium;
    let bvh = scene.bvh;
    let settings = &settings.resolved(bvh.mesh());
    // The brute-force path needs no distance map: every shadow test is a ray.
    let map = (!settings.brute_force)
        .then(|| LightMap::build(light, bvh.mesh(), settings.light_map_size));
    let exact_vis;
    let vis: &dyn LightVisibility = match &map {
        Some(m) => m,
        None => {
            exact_vis = ExactVisibility::new(bvh, light.position);
            &exact_vis
        }
    };

    // Direct light and shadows, exactly per pixel.
    let lit = surface_shadows(primary, map.as_ref(), bvh, light);
    let direct: Vec<f64> = primary
        .hits
        .par_iter()
        .zip(lit.par_iter())
        .with_min_len(w)
        .map(|(hit, &lit)| match hit {
            Some(hp) if lit => direct_irradiance(light, medium, hp.point, hp.normal, true),
            _ => 0.0,
        })
        .collect();
    let lit: Vec<bool> = lit
        .iter()
        .zip(&direct)
        .map(|(&l, &d)| l && d > 0.0)
        .collect();

    let backscatter_at = |i: usize, j: usize| -> f64 {
        let k = j * w + i;
        let Some(dir) = primary.dirs[k] else {
            return 0.0;
        };
        let r_max = primary.hits[k].map_or(f64::INFINITY, |hp| hp.range_m);
        inscattered_radiance(
            light,
            medium,
            vis,
            primary.origin,
            dir,
            r_max,
            settings.backscatter,
        )
    };
    // B is smooth where the ray length is (both hit at similar range, or
    // both escape).
    let same_ray_kind = |a: (usize, usize), b: (usize, usize)| -> bool {
        match (primary.hit(a.0, a.1), primary.hit(b.0, b.1)) {
            (Some(p), Some(q)) => (p.range_m - q.range_m).abs() < 0.05 * p.range_m,
            (None, None) => true,
            _ => false,
        }
    };
    // A also needs similar normals, and the same side of a surface shadow
    // edge: A has a kink where the point stops seeing the light.
    let same_surface = |a: (usize, usize), b: (usize, usize)| -> bool {
        same_ray_kind(a, b)
            && lit[a.1 * w + a.0] == lit[b.1 * w + b.0]
            && match (primary.hit(a.0, a.1), primary.hit(b.0, b.1)) {
                (Some(p), Some(q)) => p.normal.dot(q.normal) > 0.9,
                _ => true,
            }
    };

    let beta = medium.beta_per_m;
    let albedo: Vec<f64> = primary
        .hits
        .par_iter()
        .map(|h| h.map_or(0.0, |hp| scene.surface.albedo.at(hp.point, hp.face)))
        .collect();
    // Camera-path factor exp(-beta l_SC) / pi that turns irradiance into e-.
    let to_e = |k: usize| primary.hits[k].map_or(0.0, |hp| (-beta * hp.range_m).exp() / PI);
    // A's refinement judges its error against the pixel's whole value: an
    // error dA changes I by rho dA to_e, allowed tol (rho D to_e + B). Taking
    // rho = 1 makes that independent of the albedo and conservative for any
    // rho <= 1. B keeps its own relative check.
    let tol_i = settings.image_rel_tol;
    let (backscatter, backscatter_evaluations) = if settings.brute_force {
        let b: Vec<f64> = (0..w * h)
            .into_par_iter()
            .map(|k| backscatter_at(k % w, k / w))
            .collect();
        (b, w * h)
    } else {
        adaptive::adaptive_fill_vec(
            w,
            h,
            settings.backscatter_grid,
            |i, j| [backscatter_at(i, j)],
            |_, v: [f64; 1]| v[0],
            |_| 0.0,
            same_ray_kind,
        )
    };
    let a_slack = |(i, j): (usize, usize)| {
        let k = j * w + i;
        let t = to_e(k);
        if t > 0.0 {
            tol_i * (direct[k] + backscatter[k] / t)
        } else {
            f64::INFINITY
        }
    };
    // A through its vector irradiance V = dA/dn = int w L(s, w) dw over the
    // hemisphere: A = n . V exactly for the normal V was computed with. A is
    // flat-shaded and jumps with the face normal at every face edge; V is
    // smooth in position across them (the normal enters V only through the
    // horizon, where the integrand is already small). Cells interpolate V,
    // and each pixel takes n . V for its own face normal. (Interpolating A
    // with a first-order normal correction instead leaves the covariance
    // of the corners' normals and V as an error, ~0.3% on faceted slopes,
    // which failed the refinement checks.)
    let ambient_at = |i: usize, j: usize| -> [f64; 3] {
        match primary.hit(i, j) {
            Some(hp) => {
                // the quadrature's azimuthal refinement may also use the
                // share of the pixel's other light that A's refinement
                // allows (see `a_slack`)
                let q = AmbientQuadrature {
                    occluded_abs_tol: a_slack((i, j)),
                    ..settings.ambient
                };
                let (_, v) = ambient_irradiance_and_gradient(
                    light, medium, vis, bvh, hp.point, hp.normal, q,
                );
                [v.x, v.y, v.z]
            }
            None => [0.0; 3],
        }
    };
    let ambient_finish = |(i, j): (usize, usize), v: [f64; 3]| -> f64 {
        match primary.hit(i, j) {
            Some(hp) => hp.normal.dot(Vec3::new(v[0], v[1], v[2])).max(0.0),
            None => 0.0,
        }
    };
    let (ambient, ambient_evaluations) = if settings.brute_force {
        let a: Vec<f64> = (0..w * h)
            .into_par_iter()
            .map(|k| ambient_finish((k % w, k / w), ambient_at(k % w, k / w)))
            .collect();
        (a, w * h)
    } else {
        adaptive::adaptive_fill_vec(
            w,
            h,
            settings.ambient_grid,
            ambient_at,
            ambient_finish,
            a_slack,
            same_surface,
        )
    };
    let signal: Vec<f64> = (0..w * h)
        .into_par_iter()
        .map(|k| (direct[k] + ambient[k]) * to_e(k))
        .collect();
    let clean: Vec<f64> = (0..w * h)
        .into_par_iter()
        .map(|k| albedo[k] * signal[k] + backscatter[k])
        .collect();
    Frame {
        width: w,
        height: h,
        direct,
        ambient,
        backscatter,
        signal,
        albedo,
        clean,
        face_id: primary.face_ids(),
        depth_m: primary.depth_z(camera.pose.forward()),
        lit,
        ambient_evaluations,
        backscatter_evaluations,
    }
}

#[cfg(test)]
mod tests;
