//! The medium fit on 4 simulated white-sheet frames at 640 x 480 (target:
//! under 5 s on the 2-core machine). Frames are rendered once, outside the
//! measurement.

use criterion::{criterion_group, criterion_main, Criterion};
use nbuv::calibrate::medium::{fit_medium, MediumFitOptions, Sheet, SheetFrame};
use nbuv::geometry::{Albedo, Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
use nbuv::math::Vec3;
use nbuv::optics::{Medium, Sensor};
use nbuv::render::{render, RenderSettings, Scene};

fn frames() -> (Sheet, Vec<SheetFrame>) {
    let sheet = Sheet {
        center_m: [0.0, 0.0, 0.0],
        half_size_m: [0.3, 0.3],
        albedo: 0.9,
    };
    let mesh = nbuv::scenes::plane(Vec3::ZERO, 0.6, 0.6, 4, 4);
    let surface = Surface::new(mesh.clone(), Albedo::Uniform(0.9));
    let bvh = Bvh::new(&mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: Medium::new(5.0, 0.6),
    };
    let cam = Camera::new(
        Intrinsics::from_hfov(640, 480, 60f64.to_radians()),
        Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
    );
    let sensor = Sensor::default();
    let frames = [(0.03, 0.0), (0.07, 0.0), (0.11, 10.0), (0.15, 20.0)]
        .iter()
        .enumerate()
        .map(|(k, &(b, tilt)): (usize, &(f64, f64))| {
            let t = tilt.to_radians();
            let l = SpotLight::new(
                Vec3::new(b, 0.0, 0.2),
                Vec3::new(-t.sin(), 0.0, -t.cos()),
                30f64.to_radians(),
                8e4,
            );
            let f = render(&scene, &cam, &l, &RenderSettings::default());
            let e = f.expose(&sensor, k as u64);
            SheetFrame {
                camera: cam.clone(),
                light: l,
                image_e: e.electrons,
                saturated: e.saturated,
                frames_averaged: 1,
                relative_intensity: 1.0,
                noise_var_e2: None,
            }
        })
        .collect();
    (sheet, frames)
}

fn bench(c: &mut Criterion) {
    let (sheet, frames) = frames();
    let mut group = c.benchmark_group("calibrate");
    group.sample_size(10);
    group.bench_function("medium_fit_4_frames_640x480", |b| {
        b.iter(|| {
            fit_medium(&sheet, &frames, &MediumFitOptions::default())
                .expect("fit")
                .beta_per_m
                .value
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
