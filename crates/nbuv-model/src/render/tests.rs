//! Physics tests of the renderer against analytic limits, scaling laws and
//! the brute-force reference.

use super::*;
use crate::geometry::{Albedo, Intrinsics, Mesh, Pose};
use crate::optics::cone_interval;

/// A floor grid (size 0.4 x 0.3 m) and, optionally, a box 4 cm tall on it.
fn floor_and_box(with_box: bool) -> Mesh {
    floor_with_box(with_box.then_some((-0.06, -0.02, -0.02, 0.02, 0.04)))
}

/// A 40 x 30 cm floor and, optionally, a box `(x0, x1, y0, y1, height)`
/// standing on it, metres.
fn floor_with_box(bx: Option<(f64, f64, f64, f64, f64)>) -> Mesh {
    let (nx, ny) = (20usize, 15usize);
    let mut v = Vec::new();
    let mut f = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            v.push(Vec3::new(
                -0.2 + 0.4 * i as f64 / nx as f64,
                -0.15 + 0.3 * j as f64 / ny as f64,
                0.0,
            ));
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            let a = (j * (nx + 1) + i) as i64;
            let b = a + 1;
            let c = a + (nx + 1) as i64;
            let d = c + 1;
            f.push([a, b, d]);
            f.push([a, d, c]);
        }
    }
    if let Some((x0, x1, y0, y1, z1)) = bx {
        let o = v.len() as i64;
        for &(x, y, z) in &[
            (x0, y0, 0.0),
            (x1, y0, 0.0),
            (x1, y1, 0.0),
            (x0, y1, 0.0),
            (x0, y0, z1),
            (x1, y0, z1),
            (x1, y1, z1),
            (x0, y1, z1),
        ] {
            v.push(Vec3::new(x, y, z));
        }
        // top and four sides, outward
        for q in [
            [4, 5, 6, 7],
            [0, 1, 5, 4],
            [1, 2, 6, 5],
            [2, 3, 7, 6],
            [3, 0, 4, 7],
        ] {
            f.push([o + q[0], o + q[1], o + q[2]]);
            f.push([o + q[0], o + q[2], o + q[3]]);
        }
    }
    Mesh::new(v, f, "test scene").unwrap()
}

fn camera(w: u32, h: u32) -> Camera {
    Camera::new(
        Intrinsics::from_hfov(w, h, 60f64.to_radians()),
        Pose::look_at(Vec3::new(0.0, 0.0, 0.2), Vec3::ZERO, Vec3::Y),
    )
}

fn light(c0: f64) -> SpotLight {
    SpotLight::aimed_at(
        Vec3::new(0.06, 0.01, 0.2),
        Vec3::new(0.0, 0.0, 0.0),
        35f64.to_radians(),
        c0,
    )
}

fn render_simple(
    mesh: &Mesh,
    albedo: Albedo,
    medium: Medium,
    l: &SpotLight,
    s: &RenderSettings,
    w: u32,
    h: u32,
) -> Frame {
    let surface = Surface::new(mesh.clone(), albedo);
    let bvh = Bvh::new(mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    render(&scene, &camera(w, h), l, s)
}

#[test]
fn clear_water_gives_inverse_square_and_cosine_law() {
    let mesh = floor_and_box(false);
    let l = light(1000.0);
    let f = render_simple(
        &mesh,
        Albedo::Uniform(0.5),
        Medium::clear(),
        &l,
        &RenderSettings::default(),
        64,
        48,
    );
    let cam = camera(64, 48);
    let mut seen = 0;
    for j in 0..48 {
        for i in 0..64 {
            let k = j * 64 + i;
            assert_eq!(f.backscatter[k], 0.0);
            assert_eq!(f.ambient[k], 0.0);
            // independent: intersect the pixel ray with the plane z = 0
            let d = cam.ray_dir(i as f64, j as f64).unwrap();
            let t = -cam.position().z / d.z;
            let s = cam.position() + d * t;
            let v = l.position - s;
            let expect_d = if l.in_cone(s) {
                l.c0 * v.z / v.norm().powi(3)
            } else {
                0.0
            };
            assert!(
                (f.direct[k] - expect_d).abs() <= 1e-12 * expect_d.max(1e-300),
                "D at ({i},{j})"
            );
            assert!((f.signal[k] - expect_d / PI).abs() <= 1e-12 * expect_d.max(1e-300));
            assert!((f.clean[k] - 0.5 * expect_d / PI).abs() <= 1e-12 * expect_d.max(1e-300));
            if expect_d > 0.0 {
                seen += 1;
            }
        }
    }
    assert!(seen > 500, "most of the floor lit: {seen}");
}

#[test]
fn outside_the_cone_direct_and_backscatter_vanish() {
    let mesh = floor_and_box(false);
    // a narrow cone aimed away: most pixels outside
    let l = SpotLight::aimed_at(
        Vec3::new(0.06, 0.0, 0.2),
        Vec3::new(0.12, 0.0, 0.0),
        10f64.to_radians(),
        1000.0,
    );
    let medium = Medium::new(5.0, 0.6);
    let f = render_simple(
        &mesh,
        Albedo::Uniform(0.5),
        medium,
        &l,
        &RenderSettings::default(),
        48,
        36,
    );
    let cam = camera(48, 36);
    let (mut outside_px, mut inside_px) = (0, 0);
    for j in 0..36 {
        for i in 0..48 {
            let k = j * 48 + i;
            let d = cam.ray_dir(i as f64, j as f64).unwrap();
            let t = -cam.position().z / d.z;
            let s = cam.position() + d * t;
            if !l.in_cone(s) {
                assert_eq!(f.direct[k], 0.0, "D outside cone at ({i},{j})");
                outside_px += 1;
            } else {
                inside_px += 1;
            }
            // B is zero exactly when the camera ray misses the cone
            match cone_interval(&l, cam.position(), d, t) {
                None => assert_eq!(f.backscatter[k], 0.0, "B at ({i},{j})"),
                Some(_) => assert!(f.backscatter[k] > 0.0),
            }
        }
    }
    assert!(outside_px > 100 && inside_px > 10);
}

#[test]
fn doubling_c0_doubles_every_light_term_and_rho_scales_only_the_surface() {
    let mesh = floor_and_box(true);
    let medium = Medium::new(5.0, 0.6);
    let s = RenderSettings::default();
    let f1 = render_simple(
        &mesh,
        Albedo::Uniform(0.4),
        medium,
        &light(1000.0),
        &s,
        48,
        36,
    );
    let f2 = render_simple(
        &mesh,
        Albedo::Uniform(0.4),
        medium,
        &light(2000.0),
        &s,
        48,
        36,
    );
    let f3 = render_simple(
        &mesh,
        Albedo::Uniform(0.8),
        medium,
        &light(1000.0),
        &s,
        48,
        36,
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300);
    for k in 0..f1.clean.len() {
        assert!(close(f2.direct[k], 2.0 * f1.direct[k]));
        assert!(close(f2.ambient[k], 2.0 * f1.ambient[k]));
        assert!(close(f2.backscatter[k], 2.0 * f1.backscatter[k]));
        assert!(
            close(f3.backscatter[k], f1.backscatter[k]),
            "B does not depend on rho"
        );
        assert!(
            close(f3.signal[k], f1.signal[k]),
            "E does not depend on rho"
        );
        assert!(close(
            f3.clean[k] - f3.backscatter[k],
            2.0 * (f1.clean[k] - f1.backscatter[k])
        ));
    }
}

#[test]
fn ambient_lights_the_shadow_and_grows_with_beta() {
    let mesh = floor_and_box(true);
    let l = light(1000.0);
    let s = RenderSettings::default();
    let mut prev: Option<f64> = None;
    for beta in [0.05, 0.1, 0.2, 0.4] {
        let f = render_simple(
            &mesh,
            Albedo::Uniform(0.5),
            Medium::new(beta, 0.6),
            &l,
            &s,
            64,
            48,
        );
        // pixels on the floor, inside the cone, in the box's shadow
        let shadow: Vec<usize> = (0..f.clean.len())
            .filter(|&k| !f.lit[k] && f.face_id[k] >= 0 && f.face_id[k] < 600 && f.direct[k] == 0.0)
            .filter(|&k| {
                let (i, j) = (k % 64, k / 64);
                let d = camera(64, 48).ray_dir(i as f64, j as f64).unwrap();
                let p = Vec3::new(0.0, 0.0, 0.2) + d * (-0.2 / d.z);
                l.in_cone(p)
            })
            .collect();
        assert!(
            shadow.len() > 10,
            "the box casts a shadow in view: {}",
            shadow.len()
        );
        let mean_a = shadow.iter().map(|&k| f.ambient[k]).sum::<f64>() / shadow.len() as f64;
        assert!(
            shadow.iter().all(|&k| f.ambient[k] > 0.0),
            "A > 0 everywhere in the shadow"
        );
        if let Some(p) = prev {
            assert!(
                mean_a > 1.5 * p,
                "A grows ~linearly with beta at small beta: {mean_a} vs {p}"
            );
        }
        prev = Some(mean_a);
    }
}

#[test]
fn backscatter_converges_under_refinement() {
    let l = light(1000.0);
    let medium = Medium::new(5.0, 0.6);
    let cam = camera(64, 48);
    let vis = crate::optics::Unoccluded;
    for (i, j) in [(5usize, 5usize), (32, 24), (60, 40)] {
        let d = cam.ray_dir(i as f64, j as f64).unwrap();
        let r = -0.2 / d.z;
        let at = |n| {
            let q = LineQuadrature {
                nodes: n,
                shadow_probes: 0,
                bisection_steps: 0,
                shadowed_probes: 0,
            };
            inscattered_radiance(&l, &medium, &vis, cam.position(), d, r, q)
        };
        let reference = at(64);
        let mut prev = f64::INFINITY;
        for n in [2, 4, 8, 16] {
            let e = (at(n) - reference).abs() / reference;
            assert!(
                e <= prev || e < 1e-12,
                "pixel ({i},{j}) n={n}: {e} after {prev}"
            );
            prev = e;
        }
        assert!(prev < 1e-6, "16 nodes converged: {prev}");
    }
}

#[test]
fn fast_path_matches_brute_force_away_from_shadow_edges() {
    let mesh = floor_and_box(true);
    let l = light(5000.0);
    let medium = Medium::new(5.0, 0.6);
    let (w, h) = (80u32, 60u32);
    let fast = render_simple(
        &mesh,
        Albedo::Uniform(0.5),
        medium,
        &l,
        &RenderSettings::default(),
        w,
        h,
    );
    // Same quadrature, but every pixel evaluated exactly with exact shadow
    // rays: isolates the fast path's approximations (coarse grid,
    // interpolation, distance map).
    let reference = RenderSettings {
        brute_force: true,
        ..RenderSettings::default()
    };
    let slow = render_simple(&mesh, Albedo::Uniform(0.5), medium, &l, &reference, w, h);
    let (w, h) = (w as usize, h as usize);
    let mut worst = 0.0f64;
    let mut worst_at = String::new();
    let mut compared = 0;
    for j in 2..h - 2 {
        for i in 2..w - 2 {
            // skip pixels within 2 px of a shadow edge or a depth/face jump
            let near_edge = (j - 2..=j + 2).any(|jj| {
                (i - 2..=i + 2).any(|ii| {
                    let k2 = jj * w + ii;
                    slow.lit[k2] != slow.lit[j * w + i]
                        || (slow.depth_m[k2] - slow.depth_m[j * w + i]).abs() > 1e-3
                })
            });
            if near_edge {
                continue;
            }
            let k = j * w + i;
            let e = (fast.clean[k] - slow.clean[k]).abs() / slow.clean[k];
            if e > worst {
                worst = e;
                worst_at = format!(
                    "({i},{j}): A {} vs {}, B {} vs {}, D {} vs {}",
                    fast.ambient[k],
                    slow.ambient[k],
                    fast.backscatter[k],
                    slow.backscatter[k],
                    fast.direct[k],
                    slow.direct[k]
                );
            }
            compared += 1;
        }
    }
    assert!(compared > w * h / 2, "compared {compared}");
    assert!(
        worst < 5e-3,
        "worst relative difference {worst} at {worst_at}"
    );
    let sf: f64 = fast.clean.iter().sum();
    let ss: f64 = slow.clean.iter().sum();
    assert!((sf - ss).abs() < 1e-3 * ss, "image sums {sf} vs {ss}");
}

/// The fast path against brute force (same quadrature, every pixel exact,
/// exact shadow rays) on the tank's faceted relief, where A is flat-shaded
/// and jumps at every face edge: the interpolation of A's vector
/// irradiance must reproduce those jumps, within 0.5% per pixel away from
/// shadow and depth edges and 0.1% on the image sum.
#[test]
fn fast_path_matches_brute_force_on_the_faceted_tank() {
    let tank = crate::scenes::builtin("tank").unwrap();
    let bvh = Bvh::new(&tank.surface.mesh);
    let scene = Scene {
        surface: &tank.surface,
        bvh: &bvh,
        medium: Medium::new(5.0, 0.6),
    };
    // the ridge's steep faceted flank, half in the beam
    let cam = Camera::new(
        Intrinsics::from_hfov(96, 72, 30f64.to_radians()),
        Pose::looking(Vec3::new(-0.06, 0.0, 0.20), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(
        Vec3::new(0.06, 0.0, 0.20),
        -Vec3::Z,
        30f64.to_radians(),
        1e4,
    );
    let fast = render(&scene, &cam, &light, &RenderSettings::default());
    let reference = RenderSettings {
        brute_force: true,
        ..RenderSettings::default()
    };
    let slow = render(&scene, &cam, &light, &reference);
    let (w, h) = (fast.width, fast.height);
    // the view holds faces of many orientations
    let normals: std::collections::HashSet<i32> = fast.face_id.iter().copied().collect();
    assert!(normals.len() > 200, "faces in view: {}", normals.len());
    let mut worst = 0.0f64;
    let mut worst_at = String::new();
    let mut compared = 0;
    for j in 2..h - 2 {
        for i in 2..w - 2 {
            let k = j * w + i;
            let near_edge = (j - 2..=j + 2).any(|jj| {
                (i - 2..=i + 2).any(|ii| {
                    let k2 = jj * w + ii;
                    slow.lit[k2] != slow.lit[k] || (slow.depth_m[k2] - slow.depth_m[k]).abs() > 2e-3
                })
            });
            if near_edge || slow.clean[k] <= 0.0 {
                continue;
            }
            let e = (fast.clean[k] - slow.clean[k]).abs() / slow.clean[k];
            if e > worst {
                worst = e;
                worst_at = format!(
                    "({i},{j}): A {} vs {}, D {} vs {}",
                    fast.ambient[k], slow.ambient[k], fast.direct[k], slow.direct[k]
                );
            }
            compared += 1;
        }
    }
    // the fast path must have interpolated most pixels
    assert!(
        fast.ambient_evaluations * 3 < w * h * 2,
        "exact A evaluations {} of {}",
        fast.ambient_evaluations,
        w * h
    );
    assert!(compared > w * h / 3, "compared {compared}");
    assert!(
        worst < 5e-3,
        "worst relative difference {worst} at {worst_at}"
    );
    let sf: f64 = fast.clean.iter().sum();
    let ss: f64 = slow.clean.iter().sum();
    assert!((sf - ss).abs() < 1e-3 * ss, "image sums {sf} vs {ss}");
}

/// The default renderer against a converged quadrature (brute force, 24 x 16
/// directions with silhouette splitting, fine line integrals) on the tank's
/// self-shadowing relief: the quantities the design aims at, per pixel and
/// on the image sum.
#[test]
fn default_render_matches_converged_quadrature_on_the_tank() {
    let tank = crate::scenes::builtin("tank").unwrap();
    let bvh = Bvh::new(&tank.surface.mesh);
    let scene = Scene {
        surface: &tank.surface,
        bvh: &bvh,
        medium: Medium::new(5.0, 0.6),
    };
    let cam = Camera::new(
        Intrinsics::from_hfov(120, 90, 60f64.to_radians()),
        Pose::looking(Vec3::new(0.0, 0.0, 0.20), -Vec3::Z, Vec3::Y),
    );
    let light = SpotLight::new(
        Vec3::new(0.06, 0.0, 0.20),
        -Vec3::Z,
        30f64.to_radians(),
        1e4,
    );
    let mut converged = RenderSettings {
        brute_force: true,
        ..RenderSettings::default()
    };
    converged.ambient = AmbientQuadrature {
        n_phi: 24,
        n_delta: 16,
        line: LineQuadrature {
            nodes: 12,
            shadow_probes: 24,
            bisection_steps: 16,
            shadowed_probes: 0,
        },
        occlusion_probes: 8,
        occlusion_bisection: 12,
        occluded_rel_tol: 0.0,
        occluded_abs_tol: 0.0,
    };
    let reference = render(&scene, &cam, &light, &converged);
    let fast = render(&scene, &cam, &light, &RenderSettings::default());
    let mut errs: Vec<f64> = (0..fast.clean.len())
        .filter(|&k| reference.clean[k] > 0.0)
        .map(|k| (fast.clean[k] - reference.clean[k]).abs() / reference.clean[k])
        .collect();
    assert!(errs.len() > 9000);
    errs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let p99 = errs[errs.len() * 99 / 100];
    let median = errs[errs.len() / 2];
    let sf: f64 = fast.clean.iter().sum();
    let sr: f64 = reference.clean.iter().sum();
    assert!(median < 5e-4, "median {median}");
    assert!(p99 < 5e-3, "99th percentile {p99}");
    assert!((sf - sr).abs() < 1e-3 * sr, "image sums {sf} vs {sr}");
}

/// Monte-Carlo estimate of A at a surface point, independent of the
/// renderer's quadrature: the volume integral sampled in spherical
/// coordinates about the light (direction uniform in the cone, distance
/// uniform up to the exact first surface), with exact visibility rays back
/// to the point. Finite variance where no lit water touches the point (it
/// is in shadow). Returns (mean, standard error).
fn monte_carlo_ambient(
    l: &SpotLight,
    m: &Medium,
    bvh: &Bvh,
    s: Vec3,
    n: Vec3,
    samples: usize,
    seed: u64,
) -> (f64, f64) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (e1, e2) = l.direction.orthonormal_basis();
    let cos_c = l.cos_half_angle();
    let solid_angle = 2.0 * PI * (1.0 - cos_c);
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..samples {
        let cos_a = 1.0 - rng.gen::<f64>() * (1.0 - cos_c);
        let sin_a = (1.0 - cos_a * cos_a).sqrt();
        let psi = 2.0 * PI * rng.gen::<f64>();
        let w = l.direction * cos_a + (e1 * psi.cos() + e2 * psi.sin()) * sin_a;
        let t_sh = bvh
            .cast(&Ray::new(l.position, w), 10.0)
            .map_or(10.0, |h| h.t);
        let t = rng.gen::<f64>() * t_sh;
        let z = l.position + w * t;
        let v = z - s;
        let d = v.norm();
        let cosn = n.dot(v) / d;
        let mut value = 0.0;
        if cosn > 0.0 {
            let o = s + n * 1e-7;
            let to_z = z - o;
            let dz = to_z.norm();
            if !bvh.occluded(&Ray::new(o, to_z / dz), dz) {
                let cos_t = w.dot(-v / d);
                value = m.scattering_per_m()
                    * l.c0
                    * m.phase(cos_t)
                    * (-m.beta_per_m * (t + d)).exp()
                    * cosn
                    / (d * d)
                    * solid_angle
                    * t_sh;
            }
        }
        sum += value;
        sum2 += value * value;
    }
    let mean = sum / samples as f64;
    let var = (sum2 / samples as f64 - mean * mean).max(0.0);
    (mean, (var / samples as f64).sqrt())
}

/// Monte-Carlo estimate of B along a camera ray: distance uniform on
/// [0, r_hit], exact cone membership and exact shadow rays.
#[allow(clippy::too_many_arguments)]
fn monte_carlo_backscatter(
    l: &SpotLight,
    m: &Medium,
    bvh: &Bvh,
    o: Vec3,
    u: Vec3,
    r_hit: f64,
    samples: usize,
    seed: u64,
) -> (f64, f64) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..samples {
        let r = rng.gen::<f64>() * r_hit;
        let p = o + u * r;
        let mut value = 0.0;
        if l.in_cone(p) {
            let v = p - l.position;
            let d = v.norm();
            if !bvh.occluded(&Ray::new(l.position, v / d), d) {
                value = m.scattering_per_m()
                    * l.c0
                    * m.phase(-v.dot(u) / d)
                    * (-m.beta_per_m * (d + r)).exp()
                    / (d * d)
                    * r_hit;
            }
        }
        sum += value;
        sum2 += value * value;
    }
    let mean = sum / samples as f64;
    let var = (sum2 / samples as f64 - mean * mean).max(0.0);
    (mean, (var / samples as f64).sqrt())
}

#[test]
fn backscatter_agrees_with_independent_monte_carlo() {
    let mesh = floor_and_box(true);
    let l = light(5000.0);
    let medium = Medium::new(5.0, 0.6);
    let (w, h) = (80usize, 60usize);
    let f = render_simple(
        &mesh,
        Albedo::Uniform(0.5),
        medium,
        &l,
        &RenderSettings::default(),
        w as u32,
        h as u32,
    );
    let bvh = Bvh::new(&mesh);
    let cam = camera(w as u32, h as u32);
    let prim = PrimaryVisibility::compute(&cam, &bvh);
    for (n, &(i, j)) in [(10usize, 10usize), (40, 30), (70, 50), (20, 45)]
        .iter()
        .enumerate()
    {
        let k = j * w + i;
        let hp = prim.hit(i, j).unwrap();
        let (mc, se) = monte_carlo_backscatter(
            &l,
            &medium,
            &bvh,
            cam.position(),
            prim.dirs[k].unwrap(),
            hp.range_m,
            400_000,
            100 + n as u64,
        );
        let got = f.backscatter[k];
        assert!(
            (got - mc).abs() < 4.0 * se + 2e-3 * mc,
            "B at ({i},{j}): render {got}, Monte Carlo {mc} +- {se}"
        );
    }
}

/// A at a pixel's surface point by the converged quadrature (96 x 48
/// directions) with exact visibility rays.
fn converged_ambient(
    l: &SpotLight,
    medium: &Medium,
    bvh: &Bvh,
    exact: &ExactVisibility,
    hp: &crate::render::PixelHit,
) -> f64 {
    crate::optics::ambient_irradiance(
        l,
        medium,
        exact,
        bvh,
        hp.point,
        hp.normal,
        AmbientQuadrature::FINE,
    )
}

/// Right beside a large occluder (floor points in a 4 cm box's shadow,
/// inside the cone, where A is the whole surface signal), with the default
/// settings (which refine A beside the box: its edges are creases): the
/// rendered pixel differs from one whose A is the converged quadrature
/// (96 x 48 directions, exact visibility rays) by under 0.5% of the pixel
/// value, and A agrees with an independent Monte-Carlo estimate within its
/// error.
#[test]
fn ambient_in_shadow_agrees_with_independent_monte_carlo() {
    let mesh = floor_and_box(true);
    let l = light(5000.0);
    let medium = Medium::new(5.0, 0.6);
    let (w, h) = (80usize, 60usize);
    let settings = RenderSettings::default();
    assert!(settings.refines_occluders(&mesh));
    let f = render_simple(
        &mesh,
        Albedo::Uniform(0.5),
        medium,
        &l,
        &settings,
        w as u32,
        h as u32,
    );
    let bvh = Bvh::new(&mesh);
    let cam = camera(w as u32, h as u32);
    let prim = PrimaryVisibility::compute(&cam, &bvh);
    let exact = ExactVisibility::new(&bvh, l.position);
    // floor pixels in the box's shadow, away from its edges
    let shadowed: Vec<usize> = (2..h - 2)
        .flat_map(|j| (2..w - 2).map(move |i| j * w + i))
        .filter(|&k| {
            let (i, j) = (k % w, k / w);
            f.face_id[k] >= 0
                && f.face_id[k] < 600
                && l.in_cone(prim.hit(i, j).unwrap().point)
                && (j - 2..=j + 2).all(|jj| (i - 2..=i + 2).all(|ii| !f.lit[jj * w + ii]))
        })
        .collect();
    assert!(
        shadowed.len() >= 6,
        "shadowed pixels in view: {}",
        shadowed.len()
    );
    for (n, &k) in shadowed
        .iter()
        .step_by(shadowed.len() / 6)
        .take(6)
        .enumerate()
    {
        let hp = prim.hit(k % w, k / w).unwrap();
        let converged = converged_ambient(&l, &medium, &bvh, &exact, hp);
        // the pixel with the converged A in place of the rendered one
        // (D = 0 here; signal = A exp(-beta l_SC) / pi)
        let to_e = f.signal[k] / f.ambient[k];
        let pixel_error = 0.5 * (f.ambient[k] - converged).abs() * to_e / f.clean[k];
        assert!(
            pixel_error < 5e-3,
            "pixel {k}: A {} vs converged {converged}: {pixel_error:.2e} of the pixel",
            f.ambient[k]
        );
        let (mc, se) =
            monte_carlo_ambient(&l, &medium, &bvh, hp.point, hp.normal, 400_000, n as u64);
        let got = f.ambient[k];
        assert!(
            (got - mc).abs() < 4.0 * se + 5e-3 * mc,
            "A at pixel {k}: render {got}, Monte Carlo {mc} +- {se}"
        );
    }
}

// long: one test scenario: a tall box, its floor pixels against the converged quadrature in shadow and Monte Carlo beside it
/// Beside and in the shadow of a tall box (8 cm, 5 cm from the light's
/// axis), the default renderer against an independent Monte-Carlo estimate
/// of A with exact visibility rays: within 0.5% of the pixel (plus the
/// estimate's error) at floor pixels in the cone in its shadow and outside
/// the cone beside it. Without the refinement the same pixels are off by
/// several percent (here the window of light between the box's silhouette
/// corners that twelve azimuths step over).
#[test]
fn a_tall_box_is_refined_to_the_monte_carlo_ambient() {
    let mesh = floor_with_box(Some((-0.03, 0.01, -0.03, 0.01, 0.08)));
    assert!(mesh.sharpest_edge_rad() > crate::render::CREASE_RAD);
    let l = SpotLight::aimed_at(
        Vec3::new(0.05, 0.0, 0.2),
        Vec3::ZERO,
        20f64.to_radians(),
        5000.0,
    );
    let medium = Medium::new(5.0, 0.6);
    let (w, h) = (80usize, 60usize);
    let render_with = |occluders| {
        let settings = RenderSettings {
            occluders,
            ..RenderSettings::default()
        };
        render_simple(
            &mesh,
            Albedo::Uniform(0.5),
            medium,
            &l,
            &settings,
            w as u32,
            h as u32,
        )
    };
    let f = render_with(crate::render::OccluderRefinement::Auto);
    let plain = render_with(crate::render::OccluderRefinement::Never);
    let bvh = Bvh::new(&mesh);
    let cam = camera(w as u32, h as u32);
    let prim = PrimaryVisibility::compute(&cam, &bvh);
    // floor pixels away from the box and from shadow edges, in the cone
    // in the box's shadow and outside the cone beside it
    let pick = |in_cone: bool| -> Vec<usize> {
        (3..h - 3)
            .flat_map(|j| (3..w - 3).map(move |i| j * w + i))
            .filter(|&k| {
                let (i, j) = (k % w, k / w);
                f.face_id[k] >= 0
                    && f.face_id[k] < 600
                    && l.in_cone(prim.hit(i, j).unwrap().point) == in_cone
                    && (j - 2..=j + 2).all(|jj| {
                        (i - 2..=i + 2).all(|ii| {
                            let q = jj * w + ii;
                            f.face_id[q] < 600 && !f.lit[q]
                        })
                    })
            })
            .collect()
    };
    let (shadowed, outside) = (pick(true), pick(false));
    assert!(
        shadowed.len() >= 20 && outside.len() >= 20,
        "{} shadowed, {} outside the cone",
        shadowed.len(),
        outside.len()
    );
    let exact = ExactVisibility::new(&bvh, l.position);
    let mut worst_plain = 0.0f64;
    // in the shadow: against the converged quadrature (the Monte-Carlo
    // estimator's variance is large where little of the beam is seen)
    for &k in shadowed.iter().step_by(shadowed.len() / 6).take(6) {
        let hp = prim.hit(k % w, k / w).unwrap();
        let converged = converged_ambient(&l, &medium, &bvh, &exact, hp);
        // the pixel's error per unit error of A (D = 0 here)
        let per_a = 0.5 * f.signal[k] / f.ambient[k] / f.clean[k];
        let err = (f.ambient[k] - converged).abs() * per_a;
        assert!(
            err < 5e-3,
            "pixel {k}: A {} vs converged {converged}: {err:.2e} of the pixel",
            f.ambient[k]
        );
        worst_plain = worst_plain.max((plain.ambient[k] - converged).abs() * per_a);
    }
    // outside the cone beside the box: against Monte Carlo (where the
    // converged Gauss azimuths are themselves 0.5-3% off)
    for (n, &k) in outside
        .iter()
        .step_by(outside.len() / 6)
        .take(6)
        .enumerate()
    {
        let hp = prim.hit(k % w, k / w).unwrap();
        let (mc, se) = monte_carlo_ambient(
            &l,
            &medium,
            &bvh,
            hp.point,
            hp.normal,
            400_000,
            40 + n as u64,
        );
        let per_a = 0.5 * f.signal[k] / f.ambient[k] / f.clean[k];
        let err = (f.ambient[k] - mc).abs() * per_a;
        assert!(
            err < 5e-3 + 4.0 * se * per_a,
            "pixel {k}: A {} vs Monte Carlo {mc} +- {se}: {err:.2e} of the pixel",
            f.ambient[k]
        );
    }
    assert!(
        worst_plain > 2e-2,
        "without the refinement: {worst_plain:.2e}"
    );
}

/// The automatic refinement beside occluders is on for meshes with creases
/// (a box's edges) or faces that stand up from the surface (a dome), and
/// off for the low built-in reliefs, whose benchmark speed it would cost.
#[test]
fn occluders_are_refined_where_the_mesh_has_creases_or_steep_faces() {
    let s = RenderSettings::default();
    for name in ["tank", "hills"] {
        let scene = crate::scenes::builtin(name).unwrap();
        let sharpest = scene.surface.mesh.sharpest_edge_rad();
        assert!(sharpest < 20f64.to_radians(), "{name}: {sharpest}");
        let steepest = scene.surface.mesh.steepest_face_rad();
        assert!(steepest < 55f64.to_radians(), "{name}: {steepest}");
        assert!(!s.refines_occluders(&scene.surface.mesh));
    }
    let cube = crate::scenes::builtin("cube").unwrap();
    assert!((cube.surface.mesh.sharpest_edge_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert!(s.refines_occluders(&cube.surface.mesh));
    assert!(!RenderSettings::fast().refines_occluders(&cube.surface.mesh));
    // a flat floor alone has none; with a box on it, the box's edges
    assert!(floor_and_box(false).sharpest_edge_rad() < 1e-6);
    assert!(floor_and_box(false).steepest_face_rad() < 1e-6);
    assert!(floor_and_box(true).steepest_face_rad() > 89f64.to_radians());
    // a smooth dome (no creases) standing up from the floor is refined too
    let dome = crate::scenes::heightfield(
        -0.05,
        -0.05,
        0.1,
        0.1,
        100,
        100,
        |x, y| 0.06 * (-(x * x + y * y) / (2.0 * 0.015f64.powi(2))).exp(),
        "dome",
    );
    assert!(dome.sharpest_edge_rad() < crate::render::CREASE_RAD);
    assert!(s.refines_occluders(&dome));
    assert!((floor_and_box(true).sharpest_edge_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    let resolved = s.resolved(&floor_and_box(true));
    assert!(resolved.ambient.occluded_rel_tol > 0.0);
    assert!(resolved.light_map_size >= crate::render::OCCLUDED_LIGHT_MAP);
    assert_eq!(s.resolved(&floor_and_box(false)), s);
}
