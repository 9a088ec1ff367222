//! Tests of the atlas layout and the per-texel fusion.

#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::*;
use crate::geometry::{Bvh, Camera, Intrinsics, Mesh, Pose};
use crate::math::Vec3;
use crate::render::PrimaryVisibility;
use crate::scenes::primitives::{box_mesh, heightfield, plane};

/// An irregular mesh: a jittered, bumpy grid plus slivers and faces far
/// smaller than one texel at 1e5 texels/m^2 (texel 3.2 mm).
fn irregular_mesh(seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let bumps = heightfield(
        -0.1,
        -0.1,
        0.2,
        0.2,
        17,
        13,
        |x, y| 0.02 * (40.0 * x).sin() * (33.0 * y).cos(),
        "bumps",
    );
    let mut vertices: Vec<Vec3> = bumps
        .vertices()
        .iter()
        .map(|v| {
            *v + Vec3::new(
                rng.gen_range(-0.003..0.003),
                rng.gen_range(-0.003..0.003),
                0.0,
            )
        })
        .collect();
    let mut faces: Vec<[i64; 3]> = bumps.faces().iter().map(|f| f.map(|i| i as i64)).collect();
    for k in 0..40 {
        let base = Vec3::new(0.3 + 0.01 * k as f64, 0.0, 0.0);
        let n = vertices.len() as i64;
        let (a, b, c) = if k % 2 == 0 {
            // sliver: 3 cm long, 0.1 mm wide
            (
                base,
                base + Vec3::new(0.03, 0.0, 0.0),
                base + Vec3::new(0.015, 1e-4, 0.0),
            )
        } else {
            // tiny: 0.5 mm sides, 1/80 of a texel
            (
                base,
                base + Vec3::new(5e-4, 0.0, 1e-4),
                base + Vec3::new(0.0, 5e-4, 0.0),
            )
        };
        vertices.extend([a, b, c]);
        faces.push([n, n + 1, n + 2]);
    }
    Mesh::new(vertices, faces, "irregular").unwrap()
}

fn test_meshes() -> Vec<(&'static str, Mesh, f64)> {
    vec![
        ("irregular", irregular_mesh(3), 1e5),
        (
            "cube",
            crate::scenes::builtin("cube").unwrap().surface.mesh,
            3e4,
        ),
        (
            "tank",
            crate::scenes::builtin("tank").unwrap().surface.mesh,
            2e5,
        ),
    ]
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn faces_keep_their_shape_and_area_up_to_the_density() {
    for (name, mesh, density) in test_meshes() {
        let atlas = Atlas::build(&mesh, density).unwrap();
        assert_eq!(atlas.texels_per_m2(), density, "{name}: no reduction");
        let scale = density.sqrt();
        for f in 0..mesh.face_count() {
            let t = mesh.triangle(f);
            let uv = atlas.uv_texels(f);
            for e in 0..3 {
                let l3 = (t[(e + 1) % 3] - t[e]).norm() * scale;
                let l2 = dist2(uv[(e + 1) % 3], uv[e]);
                assert!(
                    (l2 - l3).abs() <= 1e-9 * l3.max(1.0),
                    "{name} face {f} edge {e}: {l2} texels vs {l3}"
                );
            }
            let a2 = 0.5
                * ((uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
                    - (uv[1][1] - uv[0][1]) * (uv[2][0] - uv[0][0]))
                    .abs();
            let expected = mesh.areas_m2()[f] * density;
            assert!(
                (a2 - expected).abs() <= 1e-8 * expected.max(1.0),
                "{name} face {f}: UV area {a2} texels, 3D area x density {expected}"
            );
            // texel rounding: centres inside the triangle number its area
            // within about half a texel along its perimeter
            let perimeter: f64 = (0..3).map(|e| dist2(uv[(e + 1) % 3], uv[e])).sum();
            let n = atlas.face_texels(f).len() as f64;
            assert!(
                (n - a2).abs() <= 0.75 * perimeter + 1.5,
                "{name} face {f}: {n} texels for an area of {a2}"
            );
        }
    }
}

#[test]
fn triangles_do_not_overlap_and_lie_inside_the_image() {
    const SUB: usize = 4;
    for (name, mesh, density) in test_meshes() {
        let atlas = Atlas::build(&mesh, density).unwrap();
        let (w, h) = (atlas.width() as usize, atlas.height() as usize);
        assert!(
            (w as f64 / h as f64) < 2.0 && (h as f64 / w as f64) < 2.0,
            "{name}: {w} x {h} is not square-ish"
        );
        let mut claimed = vec![u32::MAX; w * h * SUB * SUB];
        for f in 0..mesh.face_count() {
            for c in atlas.uv_normalized(f) {
                assert!(
                    (0.0..=1.0).contains(&c[0]) && (0.0..=1.0).contains(&c[1]),
                    "{name} face {f}: uv {c:?}"
                );
            }
            let t = atlas.uv_texels(f);
            let lo = [0, 1].map(|k| t.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min));
            let hi = [0, 1].map(|k| t.iter().map(|c| c[k]).fold(f64::NEG_INFINITY, f64::max));
            let s = SUB as f64;
            for j in (lo[1] * s).floor() as usize..=((hi[1] * s).ceil() as usize).min(h * SUB - 1) {
                for i in
                    (lo[0] * s).floor() as usize..=((hi[0] * s).ceil() as usize).min(w * SUB - 1)
                {
                    let p = [(i as f64 + 0.5) / s, (j as f64 + 0.5) / s];
                    let b = layout::barycentric2(&t, p);
                    if b.iter().all(|&x| x > 1e-9) {
                        let cell = &mut claimed[j * w * SUB + i];
                        assert!(
                            *cell == u32::MAX,
                            "{name}: faces {} and {f} overlap at {p:?}",
                            *cell
                        );
                        *cell = f as u32;
                    }
                }
            }
        }
        // chart boxes are disjoint, inside the image, and hold their
        // triangles with the gutter all round
        let mut boxes = vec![false; w * h];
        let g = atlas.gutter_texels() as f64;
        for (ci, c) in atlas.charts().iter().enumerate() {
            assert!(c.x + c.width <= atlas.width() && c.y + c.height <= atlas.height());
            for j in c.y..c.y + c.height {
                for i in c.x..c.x + c.width {
                    let cell = &mut boxes[j as usize * w + i as usize];
                    assert!(!*cell, "{name}: chart {ci} overlaps another at ({i}, {j})");
                    *cell = true;
                }
            }
            for &f in c.faces.iter().filter(|&&f| f != NONE) {
                assert_eq!(atlas.face_chart(f as usize), ci);
                for p in atlas.uv_texels(f as usize) {
                    assert!(
                        p[0] - c.x as f64 >= g - 1e-9
                            && (c.x + c.width) as f64 - p[0] >= g - 1e-9
                            && p[1] - c.y as f64 >= g - 1e-9
                            && (c.y + c.height) as f64 - p[1] >= g - 1e-9,
                        "{name}: face {f} corner {p:?} within the gutter of chart {c:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn bilinear_samples_inside_a_face_read_only_its_chart() {
    for (name, mesh, density) in test_meshes() {
        let atlas = Atlas::build(&mesh, density).unwrap();
        let w = atlas.width() as usize;
        for f in 0..mesh.face_count() {
            let chart = atlas.face_chart(f);
            let t = atlas.uv_texels(f);
            for b in [
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.5, 0.5, 0.0],
                [0.0, 0.5, 0.5],
                [0.5, 0.0, 0.5],
                [1.0 / 3.0; 3],
            ] {
                let x = b[0] * t[0][0] + b[1] * t[1][0] + b[2] * t[2][0];
                let y = b[0] * t[0][1] + b[1] * t[1][1] + b[2] * t[2][1];
                // the 2 x 2 texels bilinear filtering reads at (x, y)
                let (i0, j0) = ((x - 0.5).floor() as usize, (y - 0.5).floor() as usize);
                for (i, j) in [(i0, j0), (i0 + 1, j0), (i0, j0 + 1), (i0 + 1, j0 + 1)] {
                    let src = atlas.source(j * w + i).unwrap_or_else(|| {
                        panic!("{name} face {f}: texel ({i}, {j}) has no value")
                    });
                    let owner = atlas.owner(src as usize).expect("sources are owned");
                    assert_eq!(
                        atlas.face_chart(owner as usize),
                        chart,
                        "{name} face {f}: texel ({i}, {j}) shows another chart"
                    );
                }
            }
            // the texel a point maps to is owned within the chart
            let t = atlas.texel_at(f, 1.0 / 3.0, 1.0 / 3.0) as usize;
            let owner = atlas.owner(t).unwrap();
            assert_eq!(atlas.face_chart(owner as usize), chart);
        }
    }
}

#[test]
fn grid_cells_pair_into_one_chart_and_pack_densely() {
    let mesh = plane(Vec3::ZERO, 0.2, 0.2, 20, 20);
    let atlas = Atlas::build(&mesh, 1.5e5).unwrap();
    assert_eq!(atlas.charts().len(), 400);
    for c in atlas.charts() {
        assert_eq!(
            c.faces[0] / 2,
            c.faces[1] / 2,
            "a cell's two triangles: {c:?}"
        );
    }
    let owned: usize = (0..mesh.face_count())
        .map(|f| atlas.face_texels(f).len())
        .sum();
    let efficiency = owned as f64 / atlas.texel_count() as f64;
    // cells of 3.9 x 3.9 texels in boxes of 8 x 8 (gutter 2)
    assert!(efficiency > 0.2, "{efficiency}");
    let tank = crate::scenes::builtin("tank").unwrap().surface.mesh;
    let atlas = Atlas::build(&tank, 2e6).unwrap();
    let owned: usize = (0..tank.face_count())
        .map(|f| atlas.face_texels(f).len())
        .sum();
    let efficiency = owned as f64 / atlas.texel_count() as f64;
    // 12 texels per face on average, gutter-dominated (measured 0.24)
    assert!(efficiency > 0.2, "tank at 2e6 texels/m^2: {efficiency}");
}

#[test]
fn oversized_atlases_shrink_or_fail_clearly() {
    let tank = crate::scenes::builtin("tank").unwrap().surface.mesh;
    let mut options = AtlasOptions::new(1e9);
    options.max_side_texels = 1024;
    let atlas = Atlas::build_with(&tank, &options).unwrap();
    assert!(atlas.width() <= 1024 && atlas.height() <= 1024);
    assert!(atlas.texels_per_m2() < 1e9);
    assert_eq!(atlas.requested_texels_per_m2(), 1e9);
    // and not needlessly small: at least a third of the allowed area
    assert!(
        atlas.texel_count() > 1024 * 1024 / 3,
        "{}",
        atlas.texel_count()
    );

    options.overflow = OverflowPolicy::Error;
    let e = Atlas::build_with(&tank, &options).unwrap_err();
    assert!(
        matches!(e, AtlasError::TooLarge { max_side: 1024, .. }),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("max_side_texels") && msg.contains("1024"),
        "{msg}"
    );

    options.max_side_texels = 256; // 24 000 charts of at least 25 texels
    let e = Atlas::build_with(&tank, &options).unwrap_err();
    assert!(matches!(e, AtlasError::TooManyFaces { .. }), "{e}");
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Atlas::build(&tank, bad).unwrap_err(),
            AtlasError::InvalidDensity { .. }
        ));
    }
    let mut options = AtlasOptions::new(1e5);
    options.gutter_texels = 0;
    assert!(Atlas::build_with(&tank, &options)
        .unwrap_err()
        .to_string()
        .contains("gutter_texels"));
}

// ---------------------------------------------------------------- fusion

/// A 0.2 m x 0.2 m floor of 20 x 20 cells, each cell (two triangles) of
/// its own albedo in [0.1, 0.9].
struct Floor {
    mesh: Mesh,
    bvh: Bvh,
    cell_albedo: Vec<f64>,
}

impl Floor {
    fn new() -> Floor {
        let mesh = plane(Vec3::ZERO, 0.2, 0.2, 20, 20);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let cell_albedo = (0..400).map(|_| rng.gen_range(0.1..0.9)).collect();
        Floor {
            bvh: Bvh::new(&mesh),
            mesh,
            cell_albedo,
        }
    }
    fn truth(&self, face: u32) -> f64 {
        self.cell_albedo[face as usize / 2]
    }
}

fn down_camera(x: f64, y: f64, z: f64, width: u32, height: u32) -> Camera {
    Camera::new(
        Intrinsics::from_hfov(width, height, 40f64.to_radians()),
        Pose::looking(Vec3::new(x, y, z), -Vec3::Z, Vec3::Y),
    )
}

/// A synthetic descattered frame: truth of the seen face plus Gaussian
/// noise of the given per-pixel variance; 5% of the pixels invalid.
struct Synthetic {
    width: u32,
    height: u32,
    rho: Vec<f32>,
    var: Vec<f32>,
    valid: Vec<bool>,
    /// Face seen by each pixel (independent BVH ray cast).
    face: Vec<Option<u32>>,
}

impl Synthetic {
    fn new(
        camera: &Camera,
        bvh: &Bvh,
        truth: impl Fn(u32) -> f64,
        variance: impl Fn(usize, usize) -> f64,
        seed: u64,
    ) -> Synthetic {
        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        let primary = PrimaryVisibility::compute_ray_cast(camera, bvh);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = (w * h) as usize;
        let (mut rho, mut var, mut valid, mut face) =
            (vec![0f32; n], vec![0f32; n], vec![false; n], vec![None; n]);
        for p in 0..n {
            let v = variance(p % w as usize, p / w as usize);
            let z: f64 = StandardNormal.sample(&mut rng);
            let drop = rng.gen_bool(0.05);
            if let Some(hit) = primary.hits[p] {
                face[p] = Some(hit.face);
                rho[p] = (truth(hit.face) + v.sqrt() * z) as f32;
                var[p] = v as f32;
                valid[p] = !drop;
            } else {
                rho[p] = f32::NAN; // never read: not valid
            }
        }
        Synthetic {
            width: w,
            height: h,
            rho,
            var,
            valid,
            face,
        }
    }
    fn view(&self) -> FrameView<'_> {
        FrameView {
            width: self.width,
            height: self.height,
            rho_hat: &self.rho,
            variance: &self.var,
            valid: &self.valid,
        }
    }
}

fn varying(width: u32) -> impl Fn(usize, usize) -> f64 {
    move |i, _| 0.002 * (1.0 + 2.0 * i as f64 / width as f64)
}

#[test]
fn one_view_puts_every_pixel_into_its_own_chart() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let camera = down_camera(0.01, -0.005, 0.3, 160, 120);
    let frame = Synthetic::new(&camera, &floor.bvh, |f| floor.truth(f), varying(160), 1);
    let options = FusionOptions {
        inform_unsampled_texels: false,
        ..FusionOptions::default()
    };
    let mut fusion = TexelFusion::with_options(Arc::clone(&atlas), options).unwrap();
    let stats = fusion.add_view(&camera, &floor.bvh, frame.view()).unwrap();
    // conservation per chart: the weights that reached a chart's texels are
    // those of the pixels that saw its faces (faces from an independent ray
    // cast)
    let charts = atlas.charts().len();
    let (mut want_w, mut want_wr) = (vec![0.0; charts], vec![0.0; charts]);
    let mut used = 0;
    for p in 0..frame.rho.len() {
        if let (true, Some(f)) = (frame.valid[p], frame.face[p]) {
            let c = atlas.face_chart(f as usize);
            want_w[c] += 1.0 / frame.var[p] as f64;
            want_wr[c] += frame.rho[p] as f64 / frame.var[p] as f64;
            used += 1;
        }
    }
    assert!(
        (stats.pixels_used as i64 - used as i64).abs() <= used as i64 / 1000,
        "{} vs {used}",
        stats.pixels_used
    );
    for (c, chart) in atlas.charts().iter().enumerate() {
        let (mut w, mut wr) = (0.0, 0.0);
        for &f in chart.faces.iter().filter(|&&f| f != NONE) {
            for &t in atlas.face_texels(f as usize) {
                let (a, b) = fusion.texel_sums(t as usize);
                w += a;
                wr += b;
            }
        }
        // rasterised visibility may flip a pixel on a shared edge
        let tol = 2.0 / 0.002 + 1e-9 * want_w[c];
        assert!(
            (w - want_w[c]).abs() <= tol,
            "chart {c}: {w} vs {}",
            want_w[c]
        );
        assert!((wr - want_wr[c]).abs() <= tol, "chart {c}");
    }
}

/// z = (fused - truth) / sigma over the texels seen, from the ML estimate
/// (no prior pull): (mean, std, count).
fn z_scores(fusion: &TexelFusion, atlas: &Atlas, floor: &Floor) -> (f64, f64, usize) {
    let albedo = fusion.albedo_ml();
    let mut z = Vec::new();
    for t in 0..atlas.texel_count() {
        let Some(f) = atlas.owner(t) else { continue };
        let (w, _) = fusion.texel_sums(t);
        if w > 0.0 {
            z.push((albedo[t] as f64 - floor.truth(f)) * w.sqrt());
        }
    }
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt(), z.len())
}

#[test]
fn fused_texels_are_unbiased_with_the_predicted_sigma() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    let mut rmse_after = Vec::new();
    let positions = [
        (0.0, 0.0, 0.3),
        (0.02, 0.01, 0.28),
        (-0.015, 0.02, 0.32),
        (0.01, -0.02, 0.3),
        (-0.02, -0.01, 0.29),
        (0.0, 0.015, 0.31),
        (0.015, 0.0, 0.3),
        (-0.01, 0.005, 0.3),
    ];
    for (k, &(x, y, z)) in positions.iter().enumerate() {
        let camera = down_camera(x, y, z, 160, 120);
        let frame = Synthetic::new(
            &camera,
            &floor.bvh,
            |f| floor.truth(f),
            varying(160),
            100 + k as u64,
        );
        fusion.add_view(&camera, &floor.bvh, frame.view()).unwrap();
        // texels in the central 6 x 6 cm, seen by every view
        let albedo = fusion.albedo_ml();
        let sigma = fusion.sigma();
        let (mut se, mut predicted, mut n) = (0.0, 0.0, 0.0);
        for t in 0..atlas.texel_count() {
            let Some((f, p)) = atlas.texel_point(t) else {
                continue;
            };
            if p.x.abs() < 0.03 && p.y.abs() < 0.03 {
                se += (albedo[t] as f64 - floor.truth(f)).powi(2);
                predicted += (sigma[t] as f64).powi(2);
                n += 1.0;
            }
        }
        rmse_after.push(((se / n).sqrt(), (predicted / n).sqrt()));
        let (mean, std, count) = z_scores(&fusion, &atlas, &floor);
        assert!(count > 3000, "{count}");
        assert!(mean.abs() < 0.06, "after {} views: mean z {mean}", k + 1);
        assert!(
            (0.94..1.06).contains(&std),
            "after {} views: std z {std}",
            k + 1
        );
    }
    let (first, last) = (rmse_after[0], rmse_after[7]);
    // eight views of about equal quality: error down by about sqrt(8)
    assert!(last.0 < first.0 / 2.3, "{rmse_after:?}");
    for (rmse, predicted) in rmse_after {
        // with the prior, predicted sigma slightly under the ML error
        assert!(
            (rmse / predicted - 1.0).abs() < 0.12,
            "rmse {rmse} vs predicted {predicted}"
        );
    }
}

#[test]
fn two_views_fuse_by_inverse_variance() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let cam_a = down_camera(0.0, 0.0, 0.3, 160, 120);
    let cam_b = down_camera(0.03, 0.01, 0.25, 160, 120);
    let a = Synthetic::new(&cam_a, &floor.bvh, |f| floor.truth(f), |_, _| 0.004, 5);
    let b = Synthetic::new(&cam_b, &floor.bvh, |f| floor.truth(f), varying(160), 6);
    let alone = |cam: &Camera, s: &Synthetic| {
        let mut f = TexelFusion::new(Arc::clone(&atlas));
        f.add_view(cam, &floor.bvh, s.view()).unwrap();
        f
    };
    let (fa, fb) = (alone(&cam_a, &a), alone(&cam_b, &b));
    let mut ab = TexelFusion::new(Arc::clone(&atlas));
    ab.add_view(&cam_a, &floor.bvh, a.view()).unwrap();
    ab.add_view(&cam_b, &floor.bvh, b.view()).unwrap();
    let mut ba = TexelFusion::new(Arc::clone(&atlas));
    ba.add_view(&cam_b, &floor.bvh, b.view()).unwrap();
    ba.add_view(&cam_a, &floor.bvh, a.view()).unwrap();
    let (albedo, sigma) = (ab.albedo(), ab.sigma());
    let (albedo_ba, sigma_ba) = (ba.albedo(), ba.sigma());
    let (alb_a, sig_a, alb_b, sig_b) = (fa.albedo(), fa.sigma(), fb.albedo(), fb.sigma());
    let q0 = 12.0;
    let mut both = 0;
    for t in 0..atlas.texel_count() {
        if atlas.owner(t).is_none() {
            continue;
        }
        // each view alone, as information and estimate, from its own
        // outputs: Q_i = 1/sigma_i^2, the view's own weight Q_i - q0
        let (qa, qb) = (
            1.0 / (sig_a[t] as f64).powi(2),
            1.0 / (sig_b[t] as f64).powi(2),
        );
        let (wa, wb) = (qa - q0, qb - q0);
        let (ra, rb) = (
            (alb_a[t] as f64 * qa - q0 * 0.5) / wa.max(1e-300),
            (alb_b[t] as f64 * qb - q0 * 0.5) / wb.max(1e-300),
        );
        let q = q0 + wa + wb;
        let expect_sigma = 1.0 / q.sqrt();
        let mut num = q0 * 0.5;
        if wa > 1e-3 {
            num += wa * ra;
        }
        if wb > 1e-3 {
            num += wb * rb;
        }
        let expect_albedo = num / q;
        assert!(
            (sigma[t] as f64 - expect_sigma).abs() < 1e-5 * expect_sigma,
            "texel {t}: sigma {} vs {expect_sigma}",
            sigma[t]
        );
        assert!(
            (albedo[t] as f64 - expect_albedo).abs() < 2e-4,
            "texel {t}: albedo {} vs {expect_albedo}",
            albedo[t]
        );
        assert!(
            (albedo[t] - albedo_ba[t]).abs() < 1e-6,
            "order does not matter"
        );
        assert!((sigma[t] - sigma_ba[t]).abs() < 1e-6 * sigma[t]);
        if wa > 1e-3 && wb > 1e-3 {
            both += 1;
        }
    }
    assert!(both > 2000, "{both} texels seen by both views");
}

#[test]
fn a_noisier_copy_of_a_view_adds_a_quarter_of_its_information() {
    // the same camera and pixels with four times the variance: each texel's
    // information grows by exactly a quarter of the first view's
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let cam = down_camera(0.005, 0.0, 0.3, 160, 120);
    let a = Synthetic::new(&cam, &floor.bvh, |f| floor.truth(f), varying(160), 8);
    let mut b = Synthetic::new(&cam, &floor.bvh, |f| floor.truth(f), varying(160), 9);
    b.valid = a.valid.clone();
    for v in &mut b.var {
        *v *= 4.0;
    }
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    fusion.add_view(&cam, &floor.bvh, a.view()).unwrap();
    let w1: Vec<f64> = (0..atlas.texel_count())
        .map(|t| fusion.texel_sums(t).0)
        .collect();
    fusion.add_view(&cam, &floor.bvh, b.view()).unwrap();
    let mut checked = 0;
    for (t, &w1t) in w1.iter().enumerate() {
        let w = fusion.texel_sums(t).0;
        assert!(
            (w - 1.25 * w1t).abs() <= 1e-9 * w,
            "texel {t}: {w} vs 1.25 x {w1t}"
        );
        checked += (w1t > 0.0) as usize;
    }
    assert!(checked > 3000);
}

#[test]
fn unseen_texels_keep_the_prior_and_the_view_leaves_no_holes() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    // view footprint at 0.3 m: 0.218 m x 0.164 m, the floor 0.2 x 0.2 m
    let cam = down_camera(0.0, 0.0, 0.3, 160, 120);
    let a = Synthetic::new(&cam, &floor.bvh, |f| floor.truth(f), varying(160), 2);
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    fusion.add_view(&cam, &floor.bvh, a.view()).unwrap();
    let (albedo, sigma, seen) = (fusion.albedo(), fusion.sigma(), fusion.seen());
    let half_h = 0.3 * (20f64.to_radians()).tan() * 120.0 / 160.0;
    let (mut unseen, mut inside) = (0, 0);
    for t in 0..atlas.texel_count() {
        let Some((_, p)) = atlas.texel_point(t) else {
            continue;
        };
        if p.y.abs() > half_h + 0.004 {
            assert!(!seen[t], "texel {t} at {p:?} is outside the view");
            assert_eq!(albedo[t], 0.5);
            assert!((sigma[t] as f64 - 1.0 / 12f64.sqrt()).abs() < 1e-7);
            unseen += 1;
        } else if p.y.abs() < half_h - 0.004 {
            assert!(seen[t], "texel {t} at {p:?} is in the view");
            assert!((sigma[t] as f64) < 0.1);
            inside += 1;
        }
    }
    assert!(unseen > 500 && inside > 3000, "{unseen} {inside}");
}

#[test]
fn a_coarse_view_informs_every_texel_it_covers() {
    // 0.8 m up: about 0.3 pixels per texel
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let cam = down_camera(0.0, 0.0, 0.8, 160, 120);
    let a = Synthetic::new(&cam, &floor.bvh, |f| floor.truth(f), |_, _| 0.003, 3);
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    let stats = fusion.add_view(&cam, &floor.bvh, a.view()).unwrap();
    assert!(
        stats.texels_from_nearest_pixel > stats.texels_from_pixels,
        "{stats:?}"
    );
    let seen = fusion.seen();
    let albedo = fusion.albedo_ml();
    let (mut n, mut holes, mut near) = (0, 0, 0);
    for t in 0..atlas.texel_count() {
        let Some((f, _)) = atlas.texel_point(t) else {
            continue;
        };
        n += 1;
        if !seen[t] {
            holes += 1;
        } else if (albedo[t] as f64 - floor.truth(f)).abs() < 4.0 * 0.003f64.sqrt() {
            near += 1;
        }
    }
    // every texel is seen (5% of the pixels are invalid, so a texel whose
    // pixel and its chart's neighbours all dropped out may stay empty)
    assert!(holes * 200 < n, "{holes} of {n} texels not seen");
    // the pixel chosen for a texel sees its own cell nearly always
    assert!(
        near as f64 > 0.97 * (n - holes) as f64,
        "{near} of {}",
        n - holes
    );
    // the paper's penalty divides each pixel's weight by exp(eta (1/gamma -
    // 1)) of its face, gamma = pixels / (area x density): where both faces
    // of a cell have the same pixel count (independent ray cast) the
    // penalised weights are the plain ones over that factor
    let mut penalised = TexelFusion::with_options(
        Arc::clone(&atlas),
        FusionOptions {
            undersampling_eta: 10.0,
            ..FusionOptions::default()
        },
    )
    .unwrap();
    penalised.add_view(&cam, &floor.bvh, a.view()).unwrap();
    let mut count = vec![0usize; floor.mesh.face_count()];
    for (p, f) in a.face.iter().enumerate() {
        if let (Some(f), true) = (f, a.valid[p]) {
            count[*f as usize] += 1;
        }
    }
    let (mut checked, mut matched, mut penalty_max) = (0, 0, 0.0f64);
    for c in atlas.charts() {
        let [f0, f1] = c.faces.map(|f| f as usize);
        if count[f0] != count[f1] || count[f0] == 0 {
            continue;
        }
        let gamma = count[f0] as f64 / (floor.mesh.areas_m2()[f0] * atlas.texels_per_m2());
        let factor = if gamma < 1.0 {
            (10.0 * (1.0 / gamma - 1.0)).exp()
        } else {
            1.0
        };
        penalty_max = penalty_max.max(factor);
        for &t in atlas.face_texels(f0).iter().chain(atlas.face_texels(f1)) {
            let (w0, _) = fusion.texel_sums(t as usize);
            let (w10, _) = penalised.texel_sums(t as usize);
            checked += 1;
            matched += ((w10 * factor - w0).abs() <= 1e-9 * w0) as usize;
        }
    }
    assert!(penalty_max > 10.0, "{penalty_max}");
    assert!(
        checked > 500 && matched * 100 >= checked * 97,
        "{matched} of {checked}"
    );
}

/// Whether the segment from `a` to `b` meets the axis-aligned box
/// `[lo, hi]` (slab test).
fn segment_meets_box(a: Vec3, b: Vec3, lo: Vec3, hi: Vec3) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return false;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    t0 <= t1
}

#[test]
fn texels_hidden_behind_a_box_stay_unseen() {
    let floor = plane(Vec3::ZERO, 0.3, 0.3, 30, 30);
    let (centre, size) = (Vec3::new(0.0, 0.0, 0.0255), Vec3::new(0.05, 0.05, 0.05));
    let mesh = floor.merged(&box_mesh(centre, size, 3));
    let bvh = Bvh::new(&mesh);
    let atlas = Arc::new(Atlas::build(&mesh, 1e5).unwrap());
    let cam = Camera::new(
        Intrinsics::from_hfov(200, 150, 60f64.to_radians()),
        Pose::look_at(Vec3::new(-0.15, -0.1, 0.2), Vec3::ZERO, Vec3::Z),
    );
    let a = Synthetic::new(&cam, &bvh, |_| 0.4, |_, _| 0.003, 4);
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    fusion.add_view(&cam, &bvh, a.view()).unwrap();
    let seen = fusion.seen();
    let (lo, hi) = (centre - size * 0.5, centre + size * 0.5);
    let m = Vec3::splat(0.004);
    let (mut hidden, mut visible) = (0, 0);
    for t in 0..atlas.texel_count() {
        let Some((f, p)) = atlas.texel_point(t) else {
            continue;
        };
        if f as usize >= floor.face_count() || p.x.abs() > 0.145 || p.y.abs() > 0.145 {
            continue; // the box's own faces, the floor's rim
        }
        let Some((u, v)) = cam.project(p) else {
            continue;
        };
        if u < 3.0 || v < 3.0 || u > 196.0 || v > 146.0 {
            continue;
        }
        let c = cam.position();
        if segment_meets_box(c, p, lo + m, hi - m) {
            assert!(!seen[t], "texel {t} at {p:?} is behind the box");
            hidden += 1;
        } else if !segment_meets_box(c, p, lo - m, hi + m) {
            assert!(seen[t], "texel {t} at {p:?} is in plain view");
            visible += 1;
        }
    }
    assert!(hidden > 100 && visible > 2000, "{hidden} {visible}");
}

#[test]
fn bad_frames_are_rejected_by_name() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1e5).unwrap());
    let cam = down_camera(0.0, 0.0, 0.3, 16, 12);
    let mut fusion = TexelFusion::new(Arc::clone(&atlas));
    let (rho, var, valid) = (vec![0.5f32; 192], vec![0.01f32; 191], vec![true; 192]);
    let e = fusion
        .add_view(
            &cam,
            &floor.bvh,
            FrameView {
                width: 16,
                height: 12,
                rho_hat: &rho,
                variance: &var,
                valid: &valid,
            },
        )
        .unwrap_err();
    assert!(
        e.to_string().contains("variance") && e.to_string().contains("191"),
        "{e}"
    );
    let e = fusion
        .add_view(
            &cam,
            &floor.bvh,
            FrameView {
                width: 12,
                height: 16,
                rho_hat: &rho,
                variance: &rho,
                valid: &valid,
            },
        )
        .unwrap_err();
    assert!(matches!(e, FusionError::CameraMismatch { .. }), "{e}");
    let other = Bvh::new(&plane(Vec3::ZERO, 0.2, 0.2, 3, 3));
    let e = fusion
        .add_view(
            &cam,
            &other,
            FrameView {
                width: 16,
                height: 12,
                rho_hat: &rho,
                variance: &rho,
                valid: &valid,
            },
        )
        .unwrap_err();
    assert!(matches!(e, FusionError::MeshMismatch { .. }), "{e}");
    // same face count, moved vertices
    let shifted = Bvh::new(&plane(Vec3::new(0.001, 0.0, 0.0), 0.2, 0.2, 20, 20));
    let e = fusion
        .add_view(
            &cam,
            &shifted,
            FrameView {
                width: 16,
                height: 12,
                rho_hat: &rho,
                variance: &rho,
                valid: &valid,
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("another mesh"), "{e}");
    assert_eq!(fusion.view_count(), 0);
    let bad = FusionOptions {
        q_prior: 0.0,
        ..FusionOptions::default()
    };
    assert!(TexelFusion::with_options(Arc::clone(&atlas), bad)
        .unwrap_err()
        .to_string()
        .contains("q_prior"));
}

#[test]
fn a_precomputed_ray_cast_visibility_gives_the_same_fusion() {
    let floor = Floor::new();
    let atlas = Arc::new(Atlas::build(&floor.mesh, 1.5e5).unwrap());
    let cam = down_camera(0.004, -0.003, 0.3, 160, 120);
    let a = Synthetic::new(&cam, &floor.bvh, |f| floor.truth(f), varying(160), 21);
    let mut inner = TexelFusion::new(Arc::clone(&atlas));
    inner.add_view(&cam, &floor.bvh, a.view()).unwrap();
    let primary = PrimaryVisibility::compute_ray_cast(&cam, &floor.bvh);
    let mut given = TexelFusion::new(Arc::clone(&atlas));
    given
        .add_view_with_primary(&cam, &floor.bvh, &primary, a.view())
        .unwrap();
    let (mut same, mut seen) = (0, 0);
    for t in 0..atlas.texel_count() {
        let (x, y) = (inner.texel_sums(t), given.texel_sums(t));
        if x.0 > 0.0 || y.0 > 0.0 {
            seen += 1;
            same += ((x.0 - y.0).abs() <= 1e-9 * x.0 && (x.1 - y.1).abs() <= 1e-9 * x.0.max(1.0))
                as usize;
        }
    }
    // rasterised and ray-cast visibility differ only at exact edge ties
    assert!(seen > 3000 && same * 1000 >= seen * 995, "{same} of {seen}");
    let other =
        PrimaryVisibility::compute_ray_cast(&down_camera(0.0, 0.0, 0.3, 80, 60), &floor.bvh);
    let e = given
        .add_view_with_primary(&cam, &floor.bvh, &other, a.view())
        .unwrap_err();
    assert!(e.to_string().contains("primary visibility"), "{e}");
}
