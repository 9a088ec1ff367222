use nbuv::geometry::SpotLight;
use nbuv::math::Vec3;
use nbuv::optics::*;
fn main() {
    let l = SpotLight::new(Vec3::new(0.05, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0);
    let m = Medium::new(5.0, 0.6);
    for s in [Vec3::new(-0.12, 0.03, 0.0), Vec3::new(0.06, 0.01, 0.0)] {
        for (np, nd, ln) in [
            (24, 16, 8),
            (48, 24, 16),
            (96, 48, 24),
            (192, 96, 24),
            (384, 192, 32),
            (96, 48, 64),
        ] {
            let q = AmbientQuadrature {
                n_phi: np,
                n_delta: nd,
                line: LineQuadrature {
                    nodes: ln,
                    shadow_probes: 0,
                    bisection_steps: 0,
                },
            };
            let v = ambient_irradiance(&l, &m, &Unoccluded, &NoOccluder, s, Vec3::Z, q);
            println!("{s:?} {np}x{nd}x{ln}: {v:.10}");
        }
    }
}
