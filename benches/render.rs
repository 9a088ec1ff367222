//! Renderer benchmarks on the built-in `tank` scene at 640 x 480:
//! the full D + A + B + E render, the geometry pass (primary face ids
//! plus surface shadows: distance map and exact rays where it is ambiguous),
//! and the multiple-scattering model of the view (the render plus the
//! traced parts on 40 x 30 blocks of 16 px, 256 paths each).

use criterion::{criterion_group, criterion_main, Criterion};
use nbuv::geometry::{Bvh, Camera, Intrinsics, Pose, SpotLight};
use nbuv::math::Vec3;
use nbuv::optics::Medium;
use nbuv::render::{
    render_with_primary, surface_shadows, LightMap, PrimaryVisibility, RenderSettings, Scene,
};

fn setup() -> (nbuv::scenes::BuiltinScene, Camera, SpotLight) {
    let tank = nbuv::scenes::builtin("tank").expect("tank");
    let cam = Camera::new(
        Intrinsics::from_hfov(640, 480, 60f64.to_radians()),
        Pose::looking(Vec3::new(0.0, 0.0, 0.20), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(
        Vec3::new(0.06, 0.0, 0.20),
        -Vec3::Z,
        30f64.to_radians(),
        1e4,
    );
    (tank, cam, light)
}

fn bench(c: &mut Criterion) {
    let (tank, cam, light) = setup();
    let bvh = Bvh::new(&tank.surface.mesh);
    let (beta, g) = tank.medium;
    let scene = Scene {
        surface: &tank.surface,
        bvh: &bvh,
        medium: Medium::new(beta, g),
    };
    let settings = RenderSettings::default();
    let mut group = c.benchmark_group("render_tank_640x480");
    group.sample_size(10);
    group.bench_function("geometry_pass", |b| {
        b.iter(|| {
            let primary = PrimaryVisibility::compute(&cam, &bvh);
            let map = LightMap::build(&light, bvh.mesh(), settings.light_map_size);
            let lit = surface_shadows(&primary, Some(&map), &bvh, &light);
            (primary.hits.len(), lit.len())
        })
    });
    group.bench_function("full_render", |b| {
        b.iter(|| {
            let primary = PrimaryVisibility::compute(&cam, &bvh);
            render_with_primary(&scene, &cam, &primary, &light, &settings)
                .clean
                .len()
        })
    });
    let ms_scene = Scene {
        medium: Medium {
            omega: 0.9,
            ..Medium::new(beta, g)
        },
        ..scene
    };
    let ms = nbuv::render::multiple::MultipleSettings {
        stride_px: 16,
        spp: 256,
        ..Default::default()
    };
    group.bench_function("multiple_model", |b| {
        b.iter(|| {
            let primary = PrimaryVisibility::compute(&cam, &bvh);
            let frame = render_with_primary(&ms_scene, &cam, &primary, &light, &settings);
            nbuv::render::multiple::multiple_view(&ms_scene, &cam, &light, &frame, &ms)
                .expect("valid settings")
                .signal
                .len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
