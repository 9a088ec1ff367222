//! The multiple-scattering view model against the path tracer's full
//! images (independent paths, another seed, every pixel traced).

use std::sync::Arc;

use super::*;
use crate::geometry::{Albedo, Bvh, Intrinsics, Pose, Surface};
use crate::math::Vec3;
use crate::optics::Medium;
use crate::render::pathtrace::render_full;
use crate::render::{render, RenderSettings};
use crate::scenes::plane;

/// A checker of `size_m` squares, albedo `lo` and `hi`.
fn checker(size_m: f64, lo: f64, hi: f64) -> Albedo {
    Albedo::Procedural {
        name: "checker".into(),
        f: Arc::new(move |p: Vec3| {
            let (a, b) = ((p.x / size_m).floor() as i64, (p.y / size_m).floor() as i64);
            if (a + b).rem_euclid(2) == 0 {
                lo
            } else {
                hi
            }
        }),
    }
}

/// A Gaussian average of `rho` in the image, weighted by `weight`
/// (standard deviation `sigma_px`; 0: `rho` itself).
fn neighbourhood(rho: &[f64], weight: &[f64], w: usize, h: usize, sigma_px: f64) -> Vec<f64> {
    use crate::estimate::descatter::masked_blur;
    let all = vec![true; rho.len()];
    let rw: Vec<f64> = rho.iter().zip(weight).map(|(a, b)| a * b).collect();
    let num = masked_blur(w, h, &rw, &all, sigma_px);
    let den = masked_blur(w, h, weight, &all, sigma_px);
    num.iter()
        .zip(&den)
        .zip(rho)
        .map(|((n, d), r)| if *d > 0.0 { n / d } else { *r })
        .collect()
}

struct Case {
    truth: crate::render::pathtrace::PathTracedFrame,
    frame: Frame,
    view: MultipleView,
}

fn case(albedo: Albedo, medium: Medium, width: u32, spp: usize) -> Case {
    let mesh = plane(Vec3::ZERO, 2.0, 2.0, 1, 1);
    case_on(mesh, albedo, medium, width, spp, 0.0)
}

fn case_on(
    mesh: crate::geometry::Mesh,
    albedo: Albedo,
    medium: Medium,
    width: u32,
    spp: usize,
    x: f64,
) -> Case {
    let surface = Surface::new(mesh, albedo);
    let bvh = Bvh::new(&surface.mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    let camera = Camera::new(
        Intrinsics::from_hfov(width, width, 60f64.to_radians()),
        Pose::looking(Vec3::new(x, 0.0, 0.2), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(
        Vec3::new(x + 0.04, 0.0, 0.2),
        -Vec3::Z,
        30f64.to_radians(),
        1.0,
    );
    let truth = render_full(
        &scene,
        &camera,
        &light,
        &PathTraceSettings {
            spp,
            seed: 77,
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
            stride_px: 4,
            spp,
            ..MultipleSettings::default()
        },
    )
    .unwrap();
    Case { truth, frame, view }
}

/// Mean of (model - truth)^2 / (both Monte Carlo variances) over the seen
/// pixels, lit and unlit, and the RMS relative difference.
fn chi2(c: &Case, rho_bar: &[f64]) -> [f64; 4] {
    let f = &c.frame;
    let model = c.view.image(&f.albedo, rho_bar);
    let mut acc = [[0.0; 3]; 2];
    for k in 0..model.len() {
        if f.face_id[k] < 0 {
            continue;
        }
        let d = model[k] - c.truth.image[k];
        let var = c.truth.std_error[k].powi(2)
            + c.view.backscatter_var[k]
            + (f.albedo[k].powi(2)) * c.view.signal_var[k]
            + rho_bar[k].powi(2) * c.view.blur_var[k];
        let a = &mut acc[usize::from(!f.lit[k])];
        a[0] += d * d / var;
        a[1] += (d / c.truth.image[k]).powi(2);
        a[2] += 1.0;
    }
    [
        acc[0][0] / acc[0][2],
        (acc[0][1] / acc[0][2]).sqrt(),
        acc[1][0] / acc[1][2].max(1.0),
        (acc[1][1] / acc[1][2].max(1.0)).sqrt(),
    ]
}

const WATER: Medium = Medium {
    beta_per_m: 3.0,
    g: 0.7,
    omega: 0.9,
};

#[test]
#[ignore = "experiment: prints figures"]
fn experiment_sheet_uniform_and_checker() {
    for (name, albedo) in [
        ("uniform 0.5", Albedo::Uniform(0.5)),
        ("checker 2 cm", checker(0.02, 0.2, 0.8)),
        ("checker 8 cm", checker(0.08, 0.2, 0.8)),
    ] {
        let c = case(albedo, WATER, 48, 1024);
        let f = &c.frame;
        let rb = c.view.neighbourhood(&f.albedo, &c.view.signal, 0.5);
        let [cl, rl, cu, ru] = chi2(&c, &rb);
        eprintln!(
            "{name} traced kernel: chi2 lit {cl:.2} unlit {cu:.2}; rel RMS lit {rl:.4} unlit {ru:.4}"
        );
        for sigma in [0.0, 2.0, 4.0, 8.0, 16.0, 1e3] {
            let rb = neighbourhood(&f.albedo, &c.view.signal, f.width, f.height, sigma);
            let [cl, rl, cu, ru] = chi2(&c, &rb);
            eprintln!(
                "{name} sigma {sigma} px: chi2 lit {cl:.2} unlit {cu:.2}; rel RMS lit {rl:.4} unlit {ru:.4}"
            );
        }
    }
}

/// On a grey sheet the model's image agrees with the path tracer's
/// (independent paths, every pixel traced) within their Monte Carlo noise,
/// lit and unlit; on checkers of 2 and 8 cm too when the blur takes the
/// albedo of the blocks its traced light came from, and not when it takes
/// the pixel's own (which shows the blur is a real part of the image).
#[test]
fn the_model_image_agrees_with_the_path_tracer_on_a_sheet_and_a_checker() {
    let c = case(Albedo::Uniform(0.5), WATER, 32, 512);
    let [lit, _, unlit, _] = chi2(&c, &vec![0.5; c.frame.albedo.len()]);
    assert!(
        lit < 2.0 && unlit < 2.5,
        "uniform: chi2 lit {lit:.2} unlit {unlit:.2}"
    );
    for size_m in [0.02, 0.08] {
        let c = case(checker(size_m, 0.2, 0.8), WATER, 32, 512);
        let f = &c.frame;
        let traced = c.view.neighbourhood(&f.albedo, &c.view.signal, 0.5);
        let [lit, _, unlit, _] = chi2(&c, &traced);
        assert!(
            lit < 2.0 && unlit < 2.5,
            "checker {size_m} m: chi2 lit {lit:.2} unlit {unlit:.2}"
        );
        let [lit, ..] = chi2(&c, &f.albedo);
        assert!(
            lit > 5.0,
            "checker {size_m} m, blur of the pixel's own albedo: chi2 lit {lit:.2}"
        );
    }
}

#[test]
#[ignore = "experiment: prints figures"]
fn experiment_relief_image() {
    for beta in [3.0, 6.0] {
        let medium = Medium {
            beta_per_m: beta,
            ..WATER
        };
        let mesh = crate::scenes::heightfield(
            -0.25,
            -0.15,
            0.5,
            0.3,
            40,
            24,
            crate::scenes::tank_height,
            "relief",
        );
        let c = case_on(mesh, Albedo::Uniform(0.55), medium, 48, 1024, 0.0);
        let [cl, rl, cu, ru] = chi2(&c, &vec![0.55; c.frame.albedo.len()]);
        // mean relative difference, lit
        let f = &c.frame;
        let model = c.view.image(&f.albedo, &vec![0.55; f.albedo.len()]);
        let (mut s, mut n) = (0.0, 0.0);
        for (k, m) in model.iter().enumerate() {
            if f.face_id[k] >= 0 && f.lit[k] {
                s += (m - c.truth.image[k]) / c.truth.image[k];
                n += 1.0;
            }
        }
        eprintln!("relief beta {beta}: chi2 lit {cl:.2} unlit {cu:.2}; rel RMS lit {rl:.4} unlit {ru:.4}; mean rel lit {:+.4}", s / n);
    }
}
