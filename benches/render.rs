//! Renderer benchmarks on the built-in `tank` scene at 640 x 480:
//! the full D + A + B + E render, and the geometry pass (primary face ids
//! plus surface shadows: distance map and exact rays where it is ambiguous).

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
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
