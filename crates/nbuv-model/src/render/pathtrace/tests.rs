//! Tests of the path tracer against exact limits: no scattering in the
//! water (omega -> 0), energy conservation in a closed box, and
//! reproducibility.

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::*;
use crate::geometry::{Albedo, Bvh, Camera, Intrinsics, Mesh, Pose, SpotLight, Surface};
use crate::math::Vec3;
use crate::optics::Medium;
use crate::render::Scene;
use crate::scenes::plane;

/// The Mitsuba sheet set-up at a small size: camera 0.20 m above a white
/// sheet, light 4 cm beside it, 30-degree cone.
fn sheet(omega: f64, width: u32) -> (Surface, Medium, Camera, SpotLight) {
    let surface = Surface::new(plane(Vec3::ZERO, 2.0, 2.0, 1, 1), Albedo::Uniform(0.9));
    let medium = Medium {
        beta_per_m: 3.0,
        g: 0.7,
        omega,
    };
    let camera = Camera::new(
        Intrinsics::from_hfov(width, width, 60f64.to_radians()),
        Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(Vec3::new(0.04, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0);
    (surface, medium, camera, light)
}

fn render_sheet(omega: f64, width: u32, settings: &PathTraceSettings) -> PathTracedFrame {
    let (surface, medium, camera, light) = sheet(omega, width);
    let bvh = Bvh::new(&surface.mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    render_full(&scene, &camera, &light, settings).unwrap()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Standard error of the image mean from the per-pixel standard errors
/// (pixels are independent).
fn mean_std_error(se: &[f64]) -> f64 {
    se.iter().map(|s| s * s).sum::<f64>().sqrt() / se.len() as f64
}

#[test]
fn without_scattering_in_the_water_the_full_image_is_the_single_scatter_image() {
    let settings = PathTraceSettings {
        spp: 16,
        passes: 4,
        ..PathTraceSettings::default()
    };
    // omega = 0: the sheet cannot see itself, so the only light is D.
    let f = render_sheet(0.0, 24, &settings);
    assert!(mean(&f.image) > 0.1, "{}", mean(&f.image));
    assert_eq!(f.image, f.single);

    // omega -> 0: the rest (second and higher orders) vanishes with omega,
    // below the noise at omega = 1e-4, while at omega = 0.9 it is more than
    // the single-scatter image itself.
    let settings = PathTraceSettings {
        spp: 64,
        passes: 8,
        ..PathTraceSettings::default()
    };
    let small = render_sheet(1e-4, 24, &settings);
    let (full, single) = (mean(&small.image), mean(&small.single));
    let noise = mean_std_error(&small.std_error) + mean_std_error(&small.single_std_error);
    assert!(
        (full - single).abs() < 3.0 * noise + 1e-3 * single,
        "omega = 1e-4: full {full} single {single} (noise {noise})"
    );
    let mut lit = 0;
    for k in 0..small.image.len() {
        if small.single[k] > 0.0 {
            lit += 1;
            let d = small.image[k] - small.single[k];
            let s = small.std_error[k] + small.single_std_error[k];
            assert!(
                d.abs() <= 5.0 * s + 1e-3 * single,
                "pixel {k}: full {} single {} (se {s})",
                small.image[k],
                small.single[k]
            );
        }
    }
    assert!(lit > 200, "{lit}");
    let turbid = render_sheet(0.9, 24, &settings);
    let ratio = mean(&turbid.image) / mean(&turbid.single);
    assert!(ratio > 2.0, "omega = 0.9: full / single {ratio}");
}

/// A closed box `[-s, s]^3` whose faces look inward.
fn inward_box(s: f64) -> Mesh {
    let c = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { -s } else { s },
            if i & 2 == 0 { -s } else { s },
            if i & 4 == 0 { -s } else { s },
        )
    };
    let vertices: Vec<Vec3> = (0..8).map(c).collect();
    // each quad counter-clockwise seen from inside
    let quads: [[u32; 4]; 6] = [
        [0, 1, 3, 2], // z = -s, normal +z
        [4, 6, 7, 5], // z = +s, normal -z
        [0, 4, 5, 1], // y = -s, normal +y
        [2, 3, 7, 6], // y = +s, normal -y
        [0, 2, 6, 4], // x = -s, normal +x
        [1, 5, 7, 3], // x = +s, normal -x
    ];
    let faces: Vec<[i64; 3]> = quads
        .iter()
        .flat_map(|q| {
            [
                [q[0] as i64, q[1] as i64, q[2] as i64],
                [q[0] as i64, q[2] as i64, q[3] as i64],
            ]
        })
        .collect();
    let m = Mesh::new(vertices, faces, "inward box").unwrap();
    for (f, n) in m.normals().iter().enumerate() {
        assert!(m.centroid(f).dot(*n) < 0.0, "face {f} must look inward");
    }
    m
}

/// The radiance leaving a wall point drawn uniformly by area, seen from
/// 1 um in front of it (attenuated by exp(-beta 1e-6)).
fn wall_radiance(tracer: &Tracer, mesh: &Mesh, rng: &mut ChaCha8Rng) -> f64 {
    let areas = mesh.areas_m2();
    let mut pick = rng.gen::<f64>() * mesh.total_area_m2();
    let mut f = 0;
    while f + 1 < areas.len() && pick >= areas[f] {
        pick -= areas[f];
        f += 1;
    }
    let [a, b, c] = mesh.triangle(f);
    let (mut u, mut v) = (rng.gen::<f64>(), rng.gen::<f64>());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    let p = a + (b - a) * u + (c - a) * v;
    let nrm = mesh.normals()[f];
    tracer.radiance(p + nrm * 1e-6, -nrm, rng).full
}

/// Energy conservation, exact: in a closed box of grey Lambertian walls
/// (albedo rho) filled with water that scatters but does not absorb
/// (omega = 1), every watt the light emits, `c0 2 pi (1 - cos theta_c)`,
/// is finally absorbed by the walls: `(1 - rho) int E dA`. A wall's
/// outgoing radiance is `rho E / pi`, so the mean of the path tracer's
/// radiance leaving uniformly drawn wall points, times
/// `pi (1 - rho) / rho` and the walls' area, is the emitted power.
#[test]
fn a_closed_box_of_lossless_water_absorbs_what_the_light_emits() {
    let mesh = inward_box(0.25);
    let rho = 0.5;
    let surface = Surface::new(mesh, Albedo::Uniform(rho));
    let bvh = Bvh::new(&surface.mesh);
    let medium = Medium {
        beta_per_m: 2.0,
        g: 0.7,
        omega: 1.0,
    };
    let light = SpotLight::new(
        Vec3::new(0.05, -0.02, 0.1),
        Vec3::new(0.2, 0.0, -1.0),
        40f64.to_radians(),
        3.0,
    );
    let emitted = light.c0 * 2.0 * PI * (1.0 - light.half_angle_rad.cos());
    let mesh = &surface.mesh;
    let total_area = mesh.total_area_m2();
    for glow in [0, 1] {
        let settings = PathTraceSettings {
            glow_samples: glow,
            ..PathTraceSettings::default()
        };
        let tracer = Tracer::new(&bvh, &surface.albedo, medium, &light, &settings);
        // chunks of samples on their own streams, in parallel, summed in order
        let (chunks, per_chunk) = (16u64, 62_500);
        let sums: Vec<(f64, f64)> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                let mut rng = ChaCha8Rng::seed_from_u64(11);
                rng.set_stream(c);
                let (mut sum, mut sum2) = (0.0, 0.0);
                for _ in 0..per_chunk {
                    let l = wall_radiance(&tracer, mesh, &mut rng);
                    sum += l;
                    sum2 += l * l;
                }
                (sum, sum2)
            })
            .collect();
        let n = (chunks * per_chunk) as f64;
        let (sum, sum2) = sums
            .iter()
            .fold((0.0, 0.0), |(a, b), (s, s2)| (a + s, b + s2));
        let m = sum / n;
        let se = ((sum2 / n - m * m) / (n - 1.0)).sqrt();
        let scale = PI * (1.0 - rho) / rho * total_area;
        let absorbed = m * scale;
        let se = se * scale;
        assert!(
            (absorbed - emitted).abs() < 4.0 * se && se < 0.006 * emitted,
            "glow {glow}: absorbed {absorbed} +- {se} W, emitted {emitted} W"
        );
        println!(
            "glow {glow}: absorbed {absorbed:.5} +- {se:.5} W, emitted {emitted:.5} W ({:+.2} se)",
            (absorbed - emitted) / se
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_image_on_any_number_of_threads() {
    let settings = PathTraceSettings {
        spp: 8,
        passes: 2,
        filter: PixelFilter::Box,
        seed: 42,
        ..PathTraceSettings::default()
    };
    let on = |threads: usize, s: &PathTraceSettings| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render_sheet(0.9, 20, s))
    };
    let one = on(1, &settings);
    let three = on(3, &settings);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.image), bits(&three.image));
    assert_eq!(bits(&one.std_error), bits(&three.std_error));
    assert_eq!(bits(&one.single), bits(&three.single));
    assert_eq!(one.segments, three.segments);
    let other = on(
        2,
        &PathTraceSettings {
            seed: 43,
            ..settings
        },
    );
    assert_ne!(bits(&one.image), bits(&other.image));
}

#[test]
fn bad_settings_are_refused_by_name() {
    let ok = PathTraceSettings::default();
    assert!(ok.validate().is_ok());
    let cases = [
        (PathTraceSettings { spp: 0, ..ok }, "spp"),
        (PathTraceSettings { passes: 1, ..ok }, "passes"),
        (
            PathTraceSettings {
                spp: 10,
                passes: 4,
                ..ok
            },
            "spp",
        ),
        (PathTraceSettings { max_order: 0, ..ok }, "max_order"),
        (
            PathTraceSettings {
                glow_samples: MAX_GLOW_SAMPLES + 1,
                ..ok
            },
            "glow_samples",
        ),
    ];
    for (s, name) in cases {
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains(&format!("`{name}`")), "{e}");
    }
    assert_eq!(PathTraceSettings::default_passes(256), Some(16));
    assert_eq!(PathTraceSettings::default_passes(24), Some(12));
    assert_eq!(PathTraceSettings::default_passes(17), None);
    // a bad medium is named too
    let (surface, mut medium, camera, light) = sheet(0.5, 8);
    medium.g = 1.0;
    let bvh = Bvh::new(&surface.mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    let e = render_full(&scene, &camera, &light, &ok)
        .unwrap_err()
        .to_string();
    assert!(e.contains("medium") && e.contains('g'), "{e}");
}
