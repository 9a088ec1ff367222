//! Descattering and fusion with the multiple-scattering model on frames of
//! a textured relief path traced with every order of scattering.

use std::sync::Arc;

use super::*;
use crate::estimate::{descatter, FaceFusion, QualityParams, ViewQuality};
use crate::geometry::{Albedo, Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};
use crate::render::multiple::{multiple_view, MultipleSettings};
use crate::render::pathtrace::{render_full, PathTraceSettings};
use crate::render::{render, RenderSettings, Scene};
use crate::scenes::{heightfield, tank_height};

/// Side of the relief's texture patches, m.
const PATCH_M: f64 = 0.05;

/// The tank relief on a rough 1.25 cm grid, textured with 5 cm patches of
/// four albedos (per face, from each face's centroid). Returns the surface
/// and, per face, whether it lies well inside its patch (uniform texture
/// around it).
fn relief() -> (Surface, Vec<bool>) {
    let mesh = heightfield(-0.25, -0.15, 0.5, 0.3, 40, 24, tank_height, "relief");
    let levels = [0.25, 0.45, 0.65, 0.85];
    let (mut albedo, mut inner) = (Vec::new(), Vec::new());
    for f in mesh.faces() {
        let c = f
            .iter()
            .fold(Vec3::ZERO, |a, &v| a + mesh.vertices()[v as usize])
            / 3.0;
        let (u, v) = ((c.x + 0.25) / PATCH_M, (c.y + 0.15) / PATCH_M);
        let (a, b) = (u.floor() as i64, v.floor() as i64);
        let h = (a * 7 + b * 13 + (a * b) % 5).rem_euclid(4) as usize;
        albedo.push(levels[h]);
        let (fu, fv) = (u - u.floor(), v - v.floor());
        inner.push((0.25..0.75).contains(&fu) && (0.25..0.75).contains(&fv));
    }
    (Surface::new(mesh, Albedo::PerFace(Arc::new(albedo))), inner)
}

struct Scores {
    rmse_lit_uniform: f64,
    rmse_all: f64,
    z_std: f64,
    faces: usize,
}

fn scores(fusion: &FaceFusion, truth: &[f64], lit_uniform: &[bool]) -> Scores {
    let (rho, sigma) = (fusion.rho_ml(), fusion.sigma_ml());
    let (mut se_a, mut n_a, mut se_l, mut n_l) = (0.0, 0, 0.0, 0);
    let mut z = Vec::new();
    for f in 0..truth.len() {
        if fusion.q_sum[f] <= 0.0 {
            continue;
        }
        let e = rho[f] - truth[f];
        se_a += e * e;
        n_a += 1;
        if lit_uniform[f] {
            se_l += e * e;
            n_l += 1;
        }
        z.push(e / sigma[f]);
    }
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    Scores {
        rmse_lit_uniform: (se_l / n_l.max(1) as f64).sqrt(),
        rmse_all: (se_a / n_a.max(1) as f64).sqrt(),
        z_std: (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt(),
        faces: n_a,
    }
}

fn run(medium: Medium, width: u32, spp: usize, model_rel_error: f64) -> (Scores, Scores) {
    let (surface, inner) = relief();
    let truth: Vec<f64> = match &surface.albedo {
        Albedo::PerFace(v) => v.to_vec(),
        _ => unreachable!(),
    };
    let bvh = Bvh::new(&surface.mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    let intr = Intrinsics::from_hfov(width, width * 3 / 4, 60f64.to_radians());
    let sensor = Sensor::default();
    let areas = surface.mesh.areas_m2();
    let nf = areas.len();
    let quality = QualityParams::new(1.0 / (0.0125 * 0.0125 / 2.0));
    let mut multi = FaceFusion::new(areas.iter().map(|&a| quality.lambda(a)).collect());
    let mut single = multi.clone();
    let (mut lit_px, mut seen_px) = (vec![0u32; nf], vec![0u32; nf]);
    for (t, x) in (0..8).map(|t| (t, -0.12 + 0.24 * t as f64 / 7.0)) {
        let camera = Camera::new(
            intr,
            Pose::looking(Vec3::new(x, 0.0, 0.20), -Vec3::Z, Vec3::Y),
        );
        let light = SpotLight::new(
            Vec3::new(x + 0.06, 0.0, 0.20),
            -Vec3::Z,
            30f64.to_radians(),
            1e4,
        );
        let full = render_full(
            &scene,
            &camera,
            &light,
            &PathTraceSettings {
                spp,
                seed: 100 + t as u64,
                ..PathTraceSettings::default()
            },
        )
        .unwrap();
        let exposure = sensor.expose(&full.image, full.width, 200 + t as u64);
        let frame = render(&scene, &camera, &light, &RenderSettings::default());
        for k in 0..frame.face_id.len() {
            if frame.face_id[k] >= 0 {
                let f = frame.face_id[k] as usize;
                seen_px[f] += 1;
                lit_px[f] += u32::from(frame.lit[k]);
            }
        }
        let base = DescatterOptions::new(0.5, sensor.read_noise_e);
        let view = multiple_view(
            &scene,
            &camera,
            &light,
            &frame,
            &MultipleSettings {
                stride_px: 6,
                spp: 1024,
                seed: 300 + t as u64,
                ..MultipleSettings::default()
            },
        )
        .unwrap();
        let opts = MultipleDescatterOptions {
            blur_sigma_px: 8.0 * width as f64 / 48.0,
            model_rel_error,
            ..MultipleDescatterOptions::new(base)
        };
        // the truth's own Monte Carlo noise is measurement noise here
        let add_mc = |d: &mut Descattered, signal: &[f64]| {
            for (k, v) in d.variance.iter_mut().enumerate() {
                if d.valid[k] {
                    *v += (full.std_error[k].powi(2) / signal[k].powi(2)) as f32;
                }
            }
        };
        let mut d =
            descatter_multiple(&exposure.electrons, &view, &exposure.saturated, &opts).unwrap();
        add_mc(&mut d, &view.signal);
        multi
            .add_view(&ViewQuality::from_frame(&frame.face_id, &d, areas, &quality).unwrap())
            .unwrap();
        let mut d = descatter(
            frame.width,
            frame.height,
            &exposure.electrons,
            &frame.backscatter,
            &frame.signal,
            &exposure.saturated,
            &base,
        )
        .unwrap();
        add_mc(&mut d, &frame.signal);
        single
            .add_view(&ViewQuality::from_frame(&frame.face_id, &d, areas, &quality).unwrap())
            .unwrap();
    }
    let lit_uniform: Vec<bool> = (0..nf)
        .map(|f| inner[f] && seen_px[f] > 0 && lit_px[f] as f64 >= 0.9 * seen_px[f] as f64)
        .collect();
    (
        scores(&multi, &truth, &lit_uniform),
        scores(&single, &truth, &lit_uniform),
    )
}

#[test]
#[ignore = "experiment: prints figures"]
fn experiment_relief_true_medium() {
    for beta in [3.0, 6.0] {
        let medium = Medium {
            beta_per_m: beta,
            g: 0.7,
            omega: 0.9,
        };
        let (m, s) = run(medium, 48, 512, 0.0);
        eprintln!(
            "beta {beta}: multiple RMSE lit-uniform {:.4} all {:.4} z-std {:.2} ({} faces); single {:.4} {:.4} z-std {:.2}",
            m.rmse_lit_uniform, m.rmse_all, m.z_std, m.faces, s.rmse_lit_uniform, s.rmse_all, s.z_std
        );
    }
}
