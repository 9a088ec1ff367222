//! The fast view predictor: per-face predicted quality `Q_k(v)` for a
//! candidate view from the mesh and the model alone (operating point
//! `rho_bar`), without rendering images.
//!
//! Camera side ([`CameraGeometry`], once per camera pose, reused for every
//! light): each front-facing face is sampled at 4 points (centroid and
//! three inner points); a sample counts if it projects into the image and
//! a ray from the camera reaches it. The face's pixel count is its exact
//! projected area in pixels (pinhole) times the fraction of samples seen,
//! so `gamma_k` is a smooth function of the pose. A coarse grid of image
//! rays gives the points at which the ambient term is evaluated.
//!
//! Light side ([`predict_quality`]): a light distance map of modest size;
//! per sample the direct irradiance D with its shadow test; per face the
//! backscatter B along the camera ray to its first seen sample (reduced
//! quadrature), interpolated from a grid of image rays where the range is
//! smooth; the ambient irradiance A at the grid points (reduced
//! quadrature) with its normal gradient, interpolated bilinearly to the
//! samples and corrected to first order for each face's normal. Then per
//! sample `E = (D + A) exp(-beta l_SC) / pi`, the pixel variance
//! `(rho_bar E + B + sigma_RN^2) / E^2` (no information where
//! `rho_bar E + B` reaches the full well), `m_k` their mean, and the
//! quality rule of [`crate::estimate::quality`].
//!
//! Lens distortion is ignored in the projected area (the simulated cameras
//! have none). Agreement with the full renderer is measured by a test
//! (`predictor_agrees_with_full_render`, see the README).

use std::f64::consts::PI;

use rayon::prelude::*;

use crate::estimate::patch_variance;
use crate::geometry::{Camera, Ray, SpotLight};
use crate::math::{floor_f64, Vec3};
use crate::optics::{
    ambient_irradiance_and_gradient, inscattered_radiance, AmbientQuadrature, LineQuadrature,
    Medium,
};
use crate::plan::model::{ScanModel, View};
use crate::render::LightMap;

/// Resolution of the predictor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictorSettings {
    /// Nodes of the ambient grid across and down the image.
    pub ambient_grid: (usize, usize),
    /// Quadrature of A at the grid nodes.
    pub ambient: AmbientQuadrature,
    /// Nodes of the backscatter grid across and down the image.
    pub backscatter_grid: (usize, usize),
    /// Quadrature of B at the grid nodes and at faces where B is not smooth.
    pub backscatter: LineQuadrature,
    /// Side of the light's distance map, texels.
    pub light_map_size: usize,
    /// Evaluate a face's light-side terms (direct and ambient irradiance,
    /// pixel variance) once, at its first seen sample, when all its samples
    /// lie on one side of the cone's edge and the light map classifies the
    /// first one without doubt (no shadow edge near it); else per sample.
    /// A face is a few pixels, so its samples' terms differ little there.
    /// Default true.
    pub shared_face_terms: bool,
}

impl Default for PredictorSettings {
    fn default() -> Self {
        // Chosen for speed at the accuracy of the 9 x 7 ambient grid (its
        // interpolation is about 1% of the gain on hills against a 17 x 13
        // grid). Against the earlier 8 x 6 ambient directions, 3 occlusion
        // probes, 6 (ambient) and 5 (backscatter) shadow probes per line, a
        // 21 x 16 backscatter grid and a 256-texel map, these change the
        // 288 or 40 candidates' gains by at most 0.08% (tank), 0.28%
        // (hills) and 1.1% (cube, where the 8 x 6 directions themselves are
        // 2.8% from 16 x 12), with the same choice.
        //
        // A's quadrature: 6 azimuths x 5 polar nodes, each ray cast to find
        // where the mesh cuts it, no silhouette probes. Against a converged
        // A (24 x 16 directions, 12 probes, 12-node lines) the gains are
        // within 0.23% (tank), 0.22% (hills) and 1.8% (cube) of it; with
        // 6 x 6 directions and 2 probes they were within 0.23%, 0.19% and
        // 1.5%, for 14-20% more time per decision, with the same choices.
        // 4 polar nodes would put 4% of a bump's faces more than 1% apart
        // between shared and per-sample face terms; 4 azimuths would be
        // 2.4% from the converged A on the cube.
        //
        // The light map: 64 texels a side. Surface points it cannot classify
        // are decided by exact rays, so against 128 texels the gains change
        // by at most 1e-5 (tank), 1e-4 (hills) and 0.37% (cube, through the
        // volumetric shadows), for 3-20% less time per decision.
        PredictorSettings {
            ambient_grid: (9, 7),
            backscatter_grid: (41, 31),
            ambient: AmbientQuadrature {
                n_phi: 6,
                n_delta: 5,
                line: LineQuadrature {
                    nodes: 4,
                    shadow_probes: 3,
                    bisection_steps: 6,
                    shadowed_probes: 0,
                },
                occlusion_probes: 0,
                occlusion_bisection: 0,
                occluded_rel_tol: 0.0,
                occluded_abs_tol: 0.0,
            },
            backscatter: LineQuadrature {
                nodes: 6,
                shadow_probes: 3,
                bisection_steps: 6,
                shadowed_probes: 0,
            },
            light_map_size: 64,
            shared_face_terms: true,
        }
    }
}

/// Samples per face.
const SAMPLES: usize = 4;
/// Barycentric coordinates of the samples.
const BARY: [[f64; 3]; SAMPLES] = [
    [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
    [4.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0],
    [1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0],
    [1.0 / 6.0, 1.0 / 6.0, 4.0 / 6.0],
];

#[derive(Debug, Clone, Copy)]
struct Sample {
    point: Vec3,
    range_m: f64,
    /// `exp(-beta range) / pi`: the camera side's factor of E.
    attenuation: f64,
    /// The four ambient-grid nodes around the sample's pixel and their
    /// bilinear weights.
    ambient_nodes: [(u32, f64); 4],
}

/// One face as the camera sees it.
#[derive(Debug, Clone)]
pub struct FaceView {
    /// Face index.
    pub face: u32,
    /// Projected area, pixels (whole triangle).
    pub area_px: f64,
    /// Unit camera ray to the first seen sample.
    first_dir: Vec3,
    /// The backscatter-grid nodes around the first seen sample with their
    /// weights: bilinear over those that see the surface at about the
    /// sample's range (B is smooth among them), 0 for the others; `None`:
    /// B is integrated along the face's own ray.
    backscatter_nodes: Option<[(u32, f64); 4]>,
    samples: Vec<Sample>,
}

impl FaceView {
    /// Expected number of pixels of the face: projected area times the
    /// fraction of samples seen.
    pub fn pixels(&self) -> f64 {
        self.area_px * self.samples.len() as f64 / SAMPLES as f64
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    point: Vec3,
    normal: Vec3,
    dir: Vec3,
    range_m: f64,
}

/// A regular grid of image rays and what they hit.
#[derive(Debug, Clone)]
struct Grid {
    nodes: Vec<Option<Node>>,
    w: usize,
    h: usize,
    du: f64,
    dv: f64,
}

impl Grid {
    fn cast(model: &ScanModel, camera: &Camera, size: (usize, usize)) -> Grid {
        let k = &camera.intrinsics;
        let (wp, hp) = (k.width as f64, k.height as f64);
        let (w, h) = (size.0.max(2), size.1.max(2));
        let du = (wp - 1.0) / (w - 1) as f64;
        let dv = (hp - 1.0) / (h - 1) as f64;
        let origin = camera.position();
        let nodes = (0..w * h)
            .into_par_iter()
            .map(|g| {
                let (u, v) = ((g % w) as f64 * du, (g / w) as f64 * dv);
                let dir = camera.ray_dir(u, v)?;
                let hit = model.bvh.cast(&Ray::new(origin, dir), f64::INFINITY)?;
                let mut normal = model.surface.mesh.normals()[hit.face as usize];
                if normal.dot(dir) > 0.0 {
                    normal = -normal;
                }
                Some(Node {
                    point: origin + dir * hit.t,
                    normal,
                    dir,
                    range_m: hit.t,
                })
            })
            .collect();
        Grid {
            nodes,
            w,
            h,
            du,
            dv,
        }
    }

    /// The four nodes around pixel (u, v) with their bilinear weights.
    fn around(&self, u: f64, v: f64) -> [(usize, f64); 4] {
        let fu = (u / self.du).clamp(0.0, (self.w - 1) as f64);
        let fv = (v / self.dv).clamp(0.0, (self.h - 1) as f64);
        let i0 = (floor_f64(fu) as usize).min(self.w - 2);
        let j0 = (floor_f64(fv) as usize).min(self.h - 2);
        let (tu, tv) = (fu - i0 as f64, fv - j0 as f64);
        let at = |di: usize, dj: usize| (j0 + dj) * self.w + i0 + di;
        [
            (at(0, 0), (1.0 - tu) * (1.0 - tv)),
            (at(1, 0), tu * (1.0 - tv)),
            (at(0, 1), (1.0 - tu) * tv),
            (at(1, 1), tu * tv),
        ]
    }
}

/// The camera side of a view: what each face looks like from the camera.
/// Everything here depends on the camera pose only, so one greedy decision
/// computes it once for all its candidate lights.
#[derive(Debug, Clone)]
pub struct CameraGeometry {
    /// Camera centre, world metres.
    pub origin: Vec3,
    /// Faces with at least one seen sample.
    pub faces: Vec<FaceView>,
    ambient_grid: Grid,
    backscatter_grid: Grid,
    /// Backscatter-grid nodes some face interpolates from.
    backscatter_used: Vec<bool>,
    /// Index of each face's first sample in the flat list of all samples.
    sample_offset: Vec<u32>,
}

impl CameraGeometry {
    /// Sample every face for `camera`.
    // long: the predictor's camera side, one pass over faces and their samples (projection, visibility, grids) on the planning decision's hot path; a split waits for an A/B in benches/plan.rs on an idle machine
    pub fn compute(model: &ScanModel, camera: &Camera, settings: &PredictorSettings) -> Self {
        let mesh = &model.surface.mesh;
        let bvh = model.bvh;
        let origin = camera.position();
        let k = &camera.intrinsics;
        let (w, h) = (k.width as f64, k.height as f64);
        let beta = model.medium.beta_per_m;
        let ambient_grid = Grid::cast(model, camera, settings.ambient_grid);
        let backscatter_grid = Grid::cast(model, camera, settings.backscatter_grid);
        let faces: Vec<FaceView> = (0..mesh.face_count())
            .into_par_iter()
            .with_min_len(256)
            .filter_map(|f| {
                let n = mesh.normals()[f];
                let tri = mesh.triangle(f);
                let c = (tri[0] + tri[1] + tri[2]) * (1.0 / 3.0);
                if n.dot(origin - c) <= 0.0 {
                    return None;
                }
                let mut px = [(0.0, 0.0); 3];
                for (i, p) in tri.iter().enumerate() {
                    let l = camera.pose.to_local(*p);
                    if l.z <= 1e-6 {
                        return None;
                    }
                    px[i] = (k.fx * l.x / l.z + k.cx, k.fy * l.y / l.z + k.cy);
                }
                let area_px = 0.5
                    * ((px[1].0 - px[0].0) * (px[2].1 - px[0].1)
                        - (px[2].0 - px[0].0) * (px[1].1 - px[0].1))
                        .abs();
                let mut samples = Vec::with_capacity(SAMPLES);
                for b in BARY {
                    let p = tri[0] * b[0] + tri[1] * b[1] + tri[2] * b[2];
                    let Some((u, v)) = camera.project(p) else {
                        continue;
                    };
                    if !(u >= -0.5 && v >= -0.5 && u < w - 0.5 && v < h - 0.5) {
                        continue;
                    }
                    let d = p - origin;
                    let r = d.norm();
                    if bvh.occluded(&Ray::new(origin, d / r), r * (1.0 - 1e-6) - 1e-7) {
                        continue;
                    }
                    samples.push((
                        Sample {
                            point: p,
                            range_m: r,
                            attenuation: (-beta * r).exp() / PI,
                            ambient_nodes: ambient_grid
                                .around(u, v)
                                .map(|(i, wgt)| (i as u32, wgt)),
                        },
                        (u, v),
                    ));
                }
                let (first, (u0, v0)) = *samples.first()?;
                // B interpolated from those of the four nodes around the
                // face that see the surface at about its range (B is smooth
                // among them), if they hold at least a quarter of the
                // bilinear weight; else integrated along the face's ray.
                // Against B integrated for every face, the gains are within
                // 0.12% (tank), 0.37% (hills) and 0.74% (cube), 0.03% more
                // than with all four nodes required, for 1 in 3 as many own
                // integrals.
                let around = backscatter_grid.around(u0, v0);
                let near = around.map(|(i, w)| {
                    let at_range = backscatter_grid.nodes[i]
                        .is_some_and(|n| (n.range_m - first.range_m).abs() < 0.03 * first.range_m);
                    (i as u32, if at_range { w } else { 0.0 })
                });
                let w_near: f64 = near.iter().map(|&(_, w)| w).sum();
                let backscatter_nodes = (w_near > 0.25).then(|| near.map(|(i, w)| (i, w / w_near)));
                Some(FaceView {
                    face: f as u32,
                    area_px,
                    first_dir: (first.point - origin) * (1.0 / first.range_m),
                    backscatter_nodes,
                    samples: samples.into_iter().map(|s| s.0).collect(),
                })
            })
            .collect();
        let mut backscatter_used = vec![false; backscatter_grid.nodes.len()];
        for fv in &faces {
            for &(i, w) in fv.backscatter_nodes.iter().flatten() {
                backscatter_used[i as usize] |= w > 0.0;
            }
        }
        let mut sample_offset = Vec::with_capacity(faces.len());
        let mut total = 0u32;
        for fv in &faces {
            sample_offset.push(total);
            total += fv.samples.len() as u32;
        }
        CameraGeometry {
            origin,
            faces,
            ambient_grid,
            backscatter_grid,
            backscatter_used,
            sample_offset,
        }
    }
}

/// What the predictor expects of one face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacePrediction {
    pub face: u32,
    /// Expected pixels with information (seen, unsaturated, lit at all).
    pub pixels: f64,
    /// m_k: mean per-pixel variance of rho_hat.
    pub mean_pixel_variance: f64,
    /// Q_k, per patch.
    pub q: f64,
}

/// Predicted per-patch quality of the faces a view sees, `(face, Q_k)`
/// (faces not listed: 0).
pub fn predict_quality(
    model: &ScanModel,
    geom: &CameraGeometry,
    light: &SpotLight,
    settings: &PredictorSettings,
) -> Vec<(u32, f64)> {
    predict_faces(model, geom, light, settings)
        .into_iter()
        .map(|p| (p.face, p.q))
        .collect()
}

/// [`predict_quality`] with the detail of each face.
pub fn predict_faces(
    model: &ScanModel,
    geom: &CameraGeometry,
    light: &SpotLight,
    settings: &PredictorSettings,
) -> Vec<FacePrediction> {
    let map = LightMap::build(light, &model.surface.mesh, settings.light_map_size)
        .with_neighbourhood_bounds();
    predict_faces_with_map(model, geom, light, settings, &map)
}

/// A light distance map that serves every light at `position` whose cone
/// lies within `half_angle_rad` of straight down (the map answers
/// visibility anywhere inside its extent; each light's own cone test is
/// applied separately). Its side grows with the extent so that texels keep
/// the angular size of a `settings.light_map_size` map of `light_half_angle_rad`.
pub fn shared_light_map(
    model: &ScanModel,
    position: Vec3,
    half_angle_rad: f64,
    light_half_angle_rad: f64,
    settings: &PredictorSettings,
) -> LightMap {
    let h = half_angle_rad.min(SpotLight::MAX_HALF_ANGLE_RAD);
    let envelope = SpotLight::new(position, -Vec3::Z, h, 1.0);
    let ratio = h.tan() / light_half_angle_rad.tan().max(1e-6);
    let size = ((settings.light_map_size as f64 * ratio.max(1.0)).ceil() as usize).min(4096);
    LightMap::build(&envelope, &model.surface.mesh, size).with_neighbourhood_bounds()
}

/// [`predict_faces`] with a prebuilt light map (see [`shared_light_map`]).
pub fn predict_faces_with_map(
    model: &ScanModel,
    geom: &CameraGeometry,
    light: &SpotLight,
    settings: &PredictorSettings,
    map: &LightMap,
) -> Vec<FacePrediction> {
    predict_faces_impl(model, geom, light, settings, map, None)
}

/// [`predict_faces_with_map`] for several lights at one position sharing
/// `map` (the paper's orientations): the shadow test and the direct term
/// without its cone depend only on the light's position, so they are
/// computed once per sample for all of `lights` (for samples inside any of
/// their cones). The result is that of [`predict_faces_with_map`] for each
/// light.
pub fn predict_faces_sharing(
    model: &ScanModel,
    geom: &CameraGeometry,
    lights: &[SpotLight],
    settings: &PredictorSettings,
    map: &LightMap,
) -> Vec<Vec<FacePrediction>> {
    let Some(first) = lights.first() else {
        return Vec::new();
    };
    if lights.iter().any(|l| l.position != first.position) {
        return lights
            .par_iter()
            .map(|l| predict_faces_with_map(model, geom, l, settings, map))
            .collect();
    }
    let mesh = &model.surface.mesh;
    let cones: Vec<Cone> = lights.iter().map(Cone::of).collect();
    let cones = &cones;
    let direct: Vec<f64> = geom
        .faces
        .par_iter()
        .with_min_len(256)
        .flat_map_iter(|fv| {
            let normal = mesh.normals()[fv.face as usize];
            fv.samples.iter().map(move |s| {
                let inside = lights
                    .iter()
                    .zip(cones)
                    .any(|(l, c)| c.contains(l, s.point));
                if inside && map.surface_lit(model.bvh, s.point, normal) {
                    Cone::unconed(first, &model.medium, s.point, normal)
                } else {
                    0.0
                }
            })
        })
        .collect();
    lights
        .par_iter()
        .map(|l| predict_faces_impl(model, geom, l, settings, map, Some(&direct)))
        .collect()
}

/// The predictor for one light; `direct`: per sample (flat, see
/// `CameraGeometry::sample_offset`) the lit direct term without its cone
/// from [`predict_faces_sharing`], else computed here.
// long: the predictor's light side, one pass (A and B at the grid nodes, then each face's samples) on the planning decision's hot path; a split waits for an A/B in benches/plan.rs on an idle machine
fn predict_faces_impl(
    model: &ScanModel,
    geom: &CameraGeometry,
    light: &SpotLight,
    settings: &PredictorSettings,
    map: &LightMap,
    direct: Option<&[f64]>,
) -> Vec<FacePrediction> {
    let mesh = &model.surface.mesh;
    let medium = &model.medium;
    // A and dA/dn at the grid nodes.
    let ag = &geom.ambient_grid;
    let nodes: Vec<Option<(f64, Vec3, Vec3)>> = ag
        .nodes
        .iter()
        .map(|n| {
            n.map(|n| {
                let (a, g) = ambient_irradiance_and_gradient(
                    light,
                    medium,
                    map,
                    model.bvh,
                    n.point,
                    n.normal,
                    settings.ambient,
                );
                (a, g, n.normal)
            })
        })
        .collect();
    let any: Vec<&(f64, Vec3, Vec3)> = nodes.iter().flatten().collect();
    let ambient_at = |around: &[(u32, f64); 4], normal: Vec3| -> f64 {
        let (mut s, mut ws) = (0.0, 0.0);
        for &(i, wgt) in around {
            if let Some((a, g, n)) = nodes[i as usize] {
                s += wgt * (a + (normal - n).dot(g)).max(0.0);
                ws += wgt;
            }
        }
        if ws > 1e-9 {
            s / ws
        } else if !any.is_empty() {
            any.iter()
                .map(|(a, g, n)| (a + (normal - *n).dot(*g)).max(0.0))
                .sum::<f64>()
                / any.len() as f64
        } else {
            0.0
        }
    };
    // B at the backscatter grid's nodes that some face interpolates from,
    // along their own rays.
    let bg = &geom.backscatter_grid;
    let b_nodes: Vec<f64> = bg
        .nodes
        .iter()
        .zip(&geom.backscatter_used)
        .map(|(n, &used)| match n {
            Some(n) if used => inscattered_radiance(
                light,
                medium,
                map,
                geom.origin,
                n.dir,
                n.range_m,
                settings.backscatter,
            ),
            _ => 0.0,
        })
        .collect();
    let rn = model.sensor.read_noise_e;
    let full = model.sensor.full_well_e;
    let rho_bar = model.rho_bar;
    let areas = mesh.areas_m2();
    let r_min = model.quality.r_min_px_per_m2;
    let eta = model.quality.eta;
    let cone = Cone::of(light);
    geom.faces
        .par_iter()
        .enumerate()
        .with_min_len(64)
        .filter_map(|(fi, fv)| {
            let f = fv.face as usize;
            let normal = mesh.normals()[f];
            let first = fv.samples[0];
            let b = match &fv.backscatter_nodes {
                Some(around) => around
                    .iter()
                    .map(|&(i, wgt)| wgt * b_nodes[i as usize])
                    .sum(),
                None => inscattered_radiance(
                    light,
                    medium,
                    map,
                    geom.origin,
                    fv.first_dir,
                    first.range_m,
                    settings.backscatter,
                ),
            };
            let offset = geom.sample_offset[fi] as usize;
            // the pixel variance at sample `s` given its direct irradiance
            // `d` (None: no information there)
            let sc = &model.scattering;
            let variance_at = |s: &Sample, d: f64| -> Option<(f64, f64)> {
                let e = sc.signal(d, ambient_at(&s.ambient_nodes, normal), s.attenuation);
                let b = sc.veil(b, rho_bar, e);
                if e.is_nan() || e <= 1e-3 || rho_bar * e + b >= full {
                    return None;
                }
                sc.pixel_variance(rho_bar, rn, e, b)
            };
            // the face's light-side terms once, at its first sample, if they
            // hold for all its samples (see `shared_face_terms`)
            let shared = (settings.shared_face_terms && fv.samples.len() > 1)
                .then(|| {
                    let inside = cone.contains(light, first.point);
                    let uniform = fv.samples[1..]
                        .iter()
                        .all(|s| cone.contains(light, s.point) == inside);
                    // (the same decision with shared shadow tests: where
                    // the map is sure, theirs is the map's)
                    let lit = if inside {
                        map.classify_surface(first.point, normal)?
                    } else {
                        false
                    };
                    uniform.then(|| match (lit, direct) {
                        (false, _) => 0.0,
                        (true, Some(direct)) => direct[offset],
                        (true, None) => Cone::unconed(light, medium, first.point, normal),
                    })
                })
                .flatten();
            let ((sum_var, sum_model), good) = match shared {
                Some(d) => {
                    let n = fv.samples.len();
                    let (v, m) = variance_at(&first, d)?;
                    ((n as f64 * v, n as f64 * m), n)
                }
                None => fv
                    .samples
                    .iter()
                    .enumerate()
                    .filter_map(|(j, s)| {
                        let d = if !cone.contains(light, s.point) {
                            0.0
                        } else if let Some(direct) = direct {
                            direct[offset + j]
                        } else if map.surface_lit(model.bvh, s.point, normal) {
                            Cone::unconed(light, medium, s.point, normal)
                        } else {
                            0.0
                        };
                        variance_at(s, d)
                    })
                    .fold(((0.0, 0.0), 0usize), |((sv, sm), n), (v, m)| {
                        ((sv + v, sm + m), n + 1)
                    }),
            };
            if good == 0 {
                return None;
            }
            let pixels = fv.area_px * good as f64 / SAMPLES as f64;
            let gamma = pixels / areas[f] / r_min;
            let m = sum_var / good as f64;
            // the model's error is one error for the whole face
            let v = patch_variance(m, gamma, eta) + sum_model / good as f64;
            (v.is_finite() && v > 0.0).then(|| FacePrediction {
                face: fv.face,
                pixels,
                mean_pixel_variance: m,
                q: 1.0 / v,
            })
        })
        .collect()
}

/// The light's cone with its cosine computed once per light.
#[derive(Debug, Clone, Copy)]
struct Cone {
    cos2_half_angle: f64,
}

impl Cone {
    fn of(light: &SpotLight) -> Self {
        Cone {
            cos2_half_angle: light.cos_half_angle().powi(2),
        }
    }

    /// Whether `s` lies inside the light's cone (as
    /// [`SpotLight::in_cone`], with the cosine computed once).
    #[inline]
    fn contains(&self, light: &SpotLight, s: Vec3) -> bool {
        let v = s - light.position;
        let along = v.dot(light.direction);
        along > 0.0 && along * along >= self.cos2_half_angle * v.norm2()
    }

    /// The direct irradiance of [`crate::optics::direct_irradiance`] at a
    /// lit point `s` with normal `n` inside the cone, without the cone
    /// test (the same formula).
    #[inline]
    fn unconed(light: &SpotLight, medium: &Medium, s: Vec3, n: Vec3) -> f64 {
        let v = light.position - s;
        let d2 = v.norm2();
        let d = d2.sqrt();
        let cos = n.dot(v) / d;
        if cos <= 0.0 {
            return 0.0;
        }
        light.c0 * cos * (-medium.beta_per_m * d).exp() / d2
    }
}

/// Predicted qualities of one view from scratch (camera side included).
pub fn predict_view(
    model: &ScanModel,
    view: &View,
    settings: &PredictorSettings,
) -> Vec<(u32, f64)> {
    let camera = view.camera(model.intrinsics);
    let geom = CameraGeometry::compute(model, &camera, settings);
    predict_quality(model, &geom, &view.light, settings)
}

/// A sparse `(face, Q)` list as a dense per-face vector.
pub fn densify(sparse: &[(u32, f64)], faces: usize) -> Vec<f64> {
    let mut q = vec![0.0; faces];
    for &(f, v) in sparse {
        q[f as usize] += v;
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::direct_irradiance;

    /// A 0.6 m square floor of `cells` x `cells` cells with a Gaussian bump
    /// of height `height_m` and width `sigma_m` at the origin, albedo 0.5.
    fn bump(cells: usize, height_m: f64, sigma_m: f64) -> crate::geometry::Surface {
        let mesh = crate::scenes::heightfield(
            -0.3,
            -0.3,
            0.6,
            0.6,
            cells,
            cells,
            |x, y| height_m * (-(x * x + y * y) / (2.0 * sigma_m * sigma_m)).exp(),
            "bump",
        );
        crate::geometry::Surface::new(mesh, crate::geometry::Albedo::Uniform(0.5))
    }

    #[test]
    fn shared_face_terms_agree_with_per_sample_terms() {
        use crate::geometry::{Bvh, Intrinsics};
        // a floor with a steep bump whose shadow and the cone's edge cross
        // the view
        let surface = bump(120, 0.12, 0.025);
        let bvh = Bvh::new(&surface.mesh);
        let k = Intrinsics::from_hfov(160, 120, 60f64.to_radians());
        let model = ScanModel::for_tests(&surface, &bvh, k);
        let c = Vec3::new(0.0, 0.0, 0.3);
        let light = SpotLight::new(c + Vec3::new(0.1, 0.0, 0.0), -Vec3::Z, 0.4, 20_000.0);
        let cam = View {
            camera_position_m: c,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light,
        }
        .camera(k);
        let per_sample = PredictorSettings {
            shared_face_terms: false,
            ..PredictorSettings::default()
        };
        let shared = PredictorSettings::default();
        let geom = CameraGeometry::compute(&model, &cam, &shared);
        let a = predict_faces(&model, &geom, &light, &per_sample);
        let b = predict_faces(&model, &geom, &light, &shared);
        let qa: std::collections::HashMap<u32, f64> = a.iter().map(|f| (f.face, f.q)).collect();
        // the bump shadows part of the view
        let dark = a.iter().filter(|f| f.mean_pixel_variance > 0.05).count();
        assert!(dark > 50, "faces in the bump's shadow: {dark}");
        let mut close = 0;
        for f in &b {
            if let Some(q) = qa.get(&f.face) {
                close += ((f.q - q).abs() < 1e-2 * q) as usize;
            }
        }
        assert!(
            close * 100 >= a.len() * 97,
            "{close} of {} faces within 1%",
            a.len()
        );
        let total = |v: &[FacePrediction]| v.iter().map(|f| (1.0 + f.q).ln()).sum::<f64>();
        let (ta, tb) = (total(&a), total(&b));
        assert!((ta - tb).abs() < 2e-3 * ta, "{ta} vs {tb}");
    }

    #[test]
    fn lights_sharing_a_position_predict_as_each_alone() {
        use crate::geometry::{Bvh, Intrinsics};
        // a floor with a steep bump that shadows part of the view
        let surface = bump(60, 0.15, 0.02);
        let bvh = Bvh::new(&surface.mesh);
        let k = Intrinsics::from_hfov(80, 60, 60f64.to_radians());
        let model = ScanModel::for_tests(&surface, &bvh, k);
        let c = Vec3::new(0.0, 0.0, 0.3);
        let s = PredictorSettings::default();
        let cam = View {
            camera_position_m: c,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: SpotLight::new(c, -Vec3::Z, 0.5, 1.0),
        }
        .camera(k);
        let geom = CameraGeometry::compute(&model, &cam, &s);
        let p = c + Vec3::new(0.12, 0.0, 0.0);
        let lights: Vec<SpotLight> = crate::plan::candidates::paper_orientations()
            .into_iter()
            .map(|d| SpotLight::new(p, d, 30f64.to_radians(), 20_000.0))
            .collect();
        let map = shared_light_map(&model, p, 55f64.to_radians(), 30f64.to_radians(), &s);
        let shared = predict_faces_sharing(&model, &geom, &lights, &s, &map);
        assert_eq!(shared.len(), lights.len());
        for (l, faces) in lights.iter().zip(&shared) {
            let alone = predict_faces_with_map(&model, &geom, l, &s, &map);
            assert!(alone.len() > 500, "{} faces", alone.len());
            assert_eq!(faces, &alone);
        }
        // the bump shadows samples that face the nadir light inside its cone
        let nadir = lights[0];
        let dark = geom
            .faces
            .iter()
            .flat_map(|f| f.samples.iter().map(move |x| (f.face, x.point)))
            .filter(|&(f, x)| {
                let n = model.surface.mesh.normals()[f as usize];
                nadir.in_cone(x) && n.dot(p - x) > 0.0 && !map.surface_lit(&bvh, x, n)
            })
            .count();
        assert!(dark > 10, "{dark} shadowed samples");
    }

    #[test]
    fn cone_direct_term_is_the_optics_direct_irradiance() {
        let medium = Medium::new(5.0, 0.6);
        let light = SpotLight::new(
            Vec3::new(0.05, -0.02, 0.3),
            Vec3::new(0.2, 0.1, -1.0),
            25f64.to_radians(),
            4000.0,
        );
        let cone = Cone::of(&light);
        let (mut inside, mut outside) = (0, 0);
        for i in 0..41 {
            for j in 0..41 {
                let s = Vec3::new(
                    -0.2 + 0.01 * i as f64,
                    -0.2 + 0.01 * j as f64,
                    0.002 * j as f64,
                );
                let n = Vec3::new(0.1 * (i as f64 - 20.0) / 20.0, 0.3, 1.0).normalized();
                let exact = direct_irradiance(&light, &medium, s, n, true);
                assert_eq!(cone.contains(&light, s), light.in_cone(s));
                if light.in_cone(s) {
                    assert_eq!(Cone::unconed(&light, &medium, s, n), exact, "at {s:?}");
                    inside += 1;
                } else {
                    assert_eq!(exact, 0.0);
                    outside += 1;
                }
            }
        }
        assert!(inside > 100 && outside > 100, "{inside} {outside}");
    }
}
