//! BVH build and ray-casting throughput on a seabed-like heightfield.
//!
//! Scene: 200 x 120 cells (48 000 triangles) over 0.6 m x 0.4 m with ~3 cm
//! of relief; a 640 x 480 pinhole camera (60 deg horizontal FOV) 0.2 m above
//! the centre looking straight down; a point light at (0.03, 0, 0.2).
//! Throughput is reported in rays per second (criterion "elem/s").
//!
//! Run: `cargo bench --bench bvh` (single-threaded).

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use nbuv::geometry::{Bvh, Camera, Intrinsics, Mesh, Pose, Ray};
use nbuv::math::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const W: u32 = 640;
const H: u32 = 480;
const LIGHT: Vec3 = Vec3::new(0.03, 0.0, 0.2);
/// Shadow-ray origins are lifted this far off the surface (towards the
/// light's side) to avoid self-intersection.
const SHADOW_OFFSET_M: f64 = 1e-6;

/// `nx` x `ny` cells over [-0.3, 0.3] x [-0.2, 0.2]: smooth ripples of
/// +-12 mm plus up to 6 mm of seeded noise.
fn heightfield(nx: usize, ny: usize) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let tau = std::f64::consts::TAU;
    let mut v = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            let x = -0.3 + 0.6 * i as f64 / nx as f64;
            let y = -0.2 + 0.4 * j as f64 / ny as f64;
            let z =
                0.012 * (tau * x / 0.17).sin() * (tau * y / 0.13).cos() + rng.gen_range(0.0..0.006);
            v.push(Vec3::new(x, y, z));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as i64;
    let mut f = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(v, f, "bench-heightfield").unwrap()
}

fn primary_rays() -> Vec<Ray> {
    let cam = Camera::new(
        Intrinsics::from_hfov(W, H, 60f64.to_radians()),
        Pose::look_at(Vec3::new(0.0, 0.0, 0.2), Vec3::ZERO, Vec3::Y),
    );
    cam.normalized_table()
        .into_iter()
        .map(|xy| {
            let (x, y) = xy.expect("no distortion");
            Ray::new(
                cam.position(),
                cam.pose.dir_to_world(Vec3::new(x, y, 1.0)).normalized(),
            )
        })
        .collect()
}

/// Shadow ray (and its length) from where `ray` hits the mesh.
#[inline]
fn shadow_ray(bvh: &Bvh, ray: &Ray, t: f64, face: u32) -> (Ray, f64) {
    let p = ray.at(t);
    let n = bvh.mesh().normals()[face as usize];
    let to_light = LIGHT - p;
    let n = if n.dot(to_light) >= 0.0 { n } else { -n };
    let o = p + n * SHADOW_OFFSET_M;
    let d = LIGHT - o;
    let dist = d.norm();
    (Ray::new(o, d / dist), dist)
}

fn bench(c: &mut Criterion) {
    let mesh = heightfield(200, 120);
    assert_eq!(mesh.face_count(), 48_000);
    let big = heightfield(320, 160);
    assert_eq!(big.face_count(), 102_400);

    let mut g = c.benchmark_group("bvh_build");
    g.sample_size(20);
    g.throughput(Throughput::Elements(mesh.face_count() as u64));
    g.bench_function("heightfield_48k_tris", |b| {
        b.iter(|| Bvh::new(black_box(&mesh)))
    });
    g.throughput(Throughput::Elements(big.face_count() as u64));
    g.bench_function("heightfield_102k_tris", |b| {
        b.iter(|| Bvh::new(black_box(&big)))
    });
    g.finish();

    let bvh = Bvh::new(&mesh);
    let rays = primary_rays();
    let shadows: Vec<(Ray, f64)> = rays
        .iter()
        .filter_map(|r| {
            bvh.cast(r, f64::INFINITY)
                .map(|h| shadow_ray(&bvh, r, h.t, h.face))
        })
        .collect();
    let lit = shadows.iter().filter(|(r, d)| !bvh.occluded(r, *d)).count();
    eprintln!(
        "bvh: {} nodes, depth {}; {} of {} primary rays hit, {} of those lit",
        bvh.node_count(),
        bvh.depth(),
        shadows.len(),
        rays.len(),
        lit
    );

    let mut g = c.benchmark_group("bvh_cast_640x480");
    g.sample_size(20);
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function("primary", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for r in &rays {
                if let Some(h) = bvh.cast(black_box(r), f64::INFINITY) {
                    acc += h.t;
                }
            }
            acc
        })
    });
    g.throughput(Throughput::Elements(shadows.len() as u64));
    g.bench_function("shadow_occluded", |b| {
        b.iter(|| {
            shadows
                .iter()
                .filter(|(r, d)| bvh.occluded(black_box(r), *d))
                .count()
        })
    });
    g.throughput(Throughput::Elements((rays.len() + shadows.len()) as u64));
    g.bench_function("primary_plus_shadow", |b| {
        b.iter(|| {
            let mut lit = 0usize;
            for r in &rays {
                if let Some(h) = bvh.cast(black_box(r), f64::INFINITY) {
                    let (s, d) = shadow_ray(&bvh, r, h.t, h.face);
                    lit += usize::from(!bvh.occluded(&s, d));
                }
            }
            lit
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
