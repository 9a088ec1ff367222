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
fn relief(textured: bool) -> (Surface, Vec<bool>) {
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
        albedo.push(if textured { levels[h] } else { 0.55 });
        let (fu, fv) = (u - u.floor(), v - v.floor());
        inner.push((0.25..0.75).contains(&fu) && (0.25..0.75).contains(&fv));
    }
    (Surface::new(mesh, Albedo::PerFace(Arc::new(albedo))), inner)
}

struct Scores {
    bias: f64,
    rmse_lit_uniform: f64,
    rmse_all: f64,
    z_std: f64,
    faces: usize,
}

fn scores(fusion: &FaceFusion, truth: &[f64], lit_uniform: &[bool]) -> Scores {
    let (rho, sigma) = (fusion.rho_ml(), fusion.sigma_ml());
    let (mut se_a, mut n_a, mut se_l, mut n_l) = (0.0, 0, 0.0, 0);
    let mut z = Vec::new();
    let mut bias = 0.0;
    for f in 0..truth.len() {
        if fusion.q_sum[f] <= 0.0 {
            continue;
        }
        let e = rho[f] - truth[f];
        se_a += e * e;
        bias += e;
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
        bias: bias / n_a.max(1) as f64,
        rmse_lit_uniform: (se_l / n_l.max(1) as f64).sqrt(),
        rmse_all: (se_a / n_a.max(1) as f64).sqrt(),
        z_std: (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt(),
        faces: n_a,
    }
}

// long: one experiment (ignored): the views rendered, the truth path traced, descattered, fused and scored against the truth
fn run(
    medium: Medium,
    width: u32,
    spp: usize,
    model_rel_error: f64,
    textured: bool,
) -> (Scores, Scores) {
    let (surface, inner) = relief(textured);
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
            std::env::var("C0").map_or(5e3, |v| v.parse().unwrap()),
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
        let vq = ViewQuality::from_frame(&frame.face_id, &d, areas, &quality).unwrap();
        if std::env::var("DEBUG").is_ok() {
            let (mut s, mut s2, mut n, mut z2) = (0.0, 0.0, 0.0, 0.0);
            for (f, q) in vq.faces.iter().enumerate() {
                if q.q > 0.0 && inner[f] && q.pixels >= 3 {
                    let e = q.rho_hat - truth[f];
                    s += e;
                    s2 += e * e;
                    z2 += e * e * q.q;
                    n += 1.0;
                }
            }
            eprintln!(
                "view {t}: {n} inner faces: mean err {:+.4} rms {:.4} mean z2 {:.2}",
                s / n,
                (s2 / n).sqrt(),
                z2 / n
            );
        }
        multi.add_view(&vq).unwrap();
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
    if std::env::var("DEBUG").is_ok() {
        let (rho, sigma) = (multi.rho_ml(), multi.sigma_ml());
        let mut worst: Vec<(f64, usize)> = (0..nf)
            .filter(|&f| lit_uniform[f] && multi.q_sum[f] > 0.0)
            .map(|f| ((rho[f] - truth[f]).abs(), f))
            .collect();
        worst.sort_by(|a, b| b.0.total_cmp(&a.0));
        let c = |f: usize| {
            let m = &surface.mesh;
            m.faces()[f]
                .iter()
                .fold(Vec3::ZERO, |a, &v| a + m.vertices()[v as usize])
                / 3.0
        };
        for &(e, f) in worst.iter().take(12) {
            eprintln!(
                "face {f} at ({:.3}, {:.3}, {:.4}) n {:?}: truth {:.2} fused {:.3} sigma {:.3} err {e:.3} px {}",
                c(f).x, c(f).y, c(f).z, surface.mesh.normals()[f], truth[f], rho[f], sigma[f], seen_px[f]
            );
        }
    }
    (
        scores(&multi, &truth, &lit_uniform),
        scores(&single, &truth, &lit_uniform),
    )
}

#[test]
#[ignore = "experiment: prints figures"]
fn experiment_relief_true_medium() {
    let textured = std::env::var("TEXTURED").map_or(true, |v| v != "0");
    let width: u32 = std::env::var("WIDTH").map_or(48, |v| v.parse().unwrap());
    let spp: usize = std::env::var("SPP").map_or(512, |v| v.parse().unwrap());
    let betas: Vec<f64> = std::env::var("BETAS").map_or(vec![3.0, 6.0], |v| {
        v.split(',').map(|b| b.parse().unwrap()).collect()
    });
    for beta in betas {
        let medium = Medium {
            beta_per_m: beta,
            g: 0.7,
            omega: 0.9,
        };
        let (m, s) = run(medium, width, spp, 0.0, textured);
        eprintln!(
            "beta {beta}: multiple bias {:+.4} RMSE lit-uniform {:.4} all {:.4} z-std {:.2} ({} faces); single bias {:+.4} {:.4} {:.4} z-std {:.2}",
            m.bias, m.rmse_lit_uniform, m.rmse_all, m.z_std, m.faces, s.bias, s.rmse_lit_uniform, s.rmse_all, s.z_std
        );
    }
}

#[test]
#[ignore = "experiment: prints figures"]
// long: one experiment (ignored): one view traced and descattered, its errors by distance to the border
fn experiment_one_view() {
    let (surface, _) = relief(false);
    let bvh = Bvh::new(&surface.mesh);
    let medium = Medium {
        beta_per_m: 3.0,
        g: 0.7,
        omega: 0.9,
    };
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    let intr = Intrinsics::from_hfov(48, 36, 60f64.to_radians());
    let x: f64 = std::env::var("X").map_or(0.0, |v| v.parse().unwrap());
    let camera = Camera::new(
        intr,
        Pose::looking(Vec3::new(x, 0.0, 0.20), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(
        Vec3::new(x + 0.06, 0.0, 0.20),
        -Vec3::Z,
        30f64.to_radians(),
        5e3,
    );
    let full = render_full(
        &scene,
        &camera,
        &light,
        &PathTraceSettings {
            spp: 1024,
            seed: 5,
            ..PathTraceSettings::default()
        },
    )
    .unwrap();
    let frame = render(&scene, &camera, &light, &RenderSettings::default());
    let view = multiple_view(
        &scene,
        &camera,
        &light,
        &frame,
        &MultipleSettings {
            stride_px: 6,
            spp: 1024,
            ..MultipleSettings::default()
        },
    )
    .unwrap();
    let sensor = Sensor::default();
    for noisy in [false, true] {
        let image: Vec<f32> = if noisy {
            sensor.expose(&full.image, full.width, 9).electrons
        } else {
            full.image.iter().map(|&v| v as f32).collect()
        };
        let sat: Vec<bool> = image
            .iter()
            .map(|&v| v as f64 >= sensor.full_well_e)
            .collect();
        let opts = MultipleDescatterOptions::new(DescatterOptions::new(0.5, 13.1));
        let d = descatter_multiple(&image, &view, &sat, &opts).unwrap();
        let (mut s, mut s2, mut n, mut z2) = (0.0, 0.0, 0.0, 0.0);
        let mut maxi = 0f64;
        for k in 0..image.len() {
            if d.valid[k] && frame.lit[k] {
                let r = d.rho_hat[k] as f64;
                s += r;
                s2 += (r - 0.55) * (r - 0.55);
                z2 += (r - 0.55).powi(2) / d.variance[k] as f64;
                n += 1.0;
                maxi = maxi.max(full.image[k]);
            }
        }
        let (w, h) = (48usize, 36usize);
        let mut ring = [(0.0, 0.0); 4];
        for k in 0..image.len() {
            if d.valid[k] && frame.lit[k] {
                let (i, j) = (k % w, k / w);
                let edge = i.min(j).min(w - 1 - i).min(h - 1 - j).min(3);
                ring[edge].0 += d.rho_hat[k] as f64 - 0.55;
                ring[edge].1 += 1.0;
            }
        }
        eprintln!(
            "mean err by distance to the border (0, 1, 2, >=3 px): {:?}",
            ring.iter()
                .map(|(s, n)| format!("{:+.4} ({n})", s / n))
                .collect::<Vec<_>>()
        );
        eprintln!(
            "noisy {noisy}: lit px {n}: mean rho_hat {:.4} rms err {:.4} mean z2 {:.2} (photon-only var); max I {maxi:.0}",
            s / n,
            (s2 / n).sqrt(),
            z2 / n
        );
    }
}
