use nbuv::geometry::*;
use nbuv::math::Vec3;
use nbuv::optics::*;
use nbuv::render::*;
fn main() {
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
    let o = v.len() as i64;
    let (x0, x1, y0, y1, z1) = (-0.06, -0.02, -0.02, 0.02, 0.04);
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
    let mesh = Mesh::new(v, f, "t").unwrap();
    let surface = Surface::new(mesh.clone(), Albedo::Uniform(0.5));
    let bvh = Bvh::new(&mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: Medium::new(5.0, 0.6),
    };
    let (w, h) = (40u32, 30u32);
    let cam = Camera::new(
        Intrinsics::from_hfov(w, h, 60f64.to_radians()),
        Pose::look_at(Vec3::new(0.0, 0.0, 0.2), Vec3::ZERO, Vec3::Y),
    );
    let l = SpotLight::aimed_at(
        Vec3::new(0.06, 0.01, 0.2),
        Vec3::ZERO,
        35f64.to_radians(),
        5000.0,
    );
    let prim = PrimaryVisibility::compute(&cam, &bvh);
    let hp = prim.hit(13, 19).unwrap();
    let map = LightMap::build(&l, &mesh, 1024);
    let ex = ExactVisibility {
        bvh: &bvh,
        light_pos: l.position,
    };
    for (np, nd, ln, pr) in [
        (12, 8, 6, 12),
        (12, 64, 6, 12),
        (96, 8, 6, 12),
        (12, 8, 32, 48),
        (96, 64, 6, 12),
        (256, 64, 8, 24),
    ] {
        let q = AmbientQuadrature {
            n_phi: np,
            n_delta: nd,
            line: LineQuadrature {
                nodes: ln,
                shadow_probes: pr,
                bisection_steps: 12,
            },
            occlusion_probes: 8,
            occlusion_bisection: 12,
        };
        let a1 = ambient_irradiance(&l, &scene.medium, &map, &bvh, hp.point, hp.normal, q);
        let a2 = ambient_irradiance(&l, &scene.medium, &ex, &bvh, hp.point, hp.normal, q);
        println!("{np}x{nd}x{ln}x{pr}: map {a1:.3} exact {a2:.3}");
    }
    return;
    let mut fs = RenderSettings::default();
    if std::env::args().nth(1).as_deref() == Some("dense") {
        fs.ambient_grid.step = 1;
        fs.backscatter_grid.step = 1;
    }
    let fast = render(&scene, &cam, &l, &fs);
    let mut rs = RenderSettings::reference();
    rs.ambient = AmbientQuadrature::FINE;
    let slow = render(&scene, &cam, &l, &rs);
    for (name, a, b) in [
        ("D", &fast.direct, &slow.direct),
        ("A", &fast.ambient, &slow.ambient),
        ("B", &fast.backscatter, &slow.backscatter),
        ("I", &fast.clean, &slow.clean),
    ] {
        let mut worst = (0.0, 0usize);
        for k in 0..a.len() {
            let e = (a[k] - b[k]).abs() / b[k].abs().max(1e-300);
            if e > worst.0 && b[k] > 0.0 {
                worst = (e, k);
            }
        }
        let k = worst.1;
        println!(
            "{name}: worst {:.4} at ({},{}) fast {} slow {} lit {} {}",
            worst.0,
            k % w as usize,
            k / w as usize,
            a[k],
            b[k],
            fast.lit[k],
            slow.lit[k]
        );
    }
}
