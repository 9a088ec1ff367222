//! Light arriving at a surface point: the direct irradiance D and the
//! ambient irradiance A (single-scattered in-beam light).

use std::cell::Cell;
use std::f64::consts::PI;

use crate::geometry::light::SpotLight;
use crate::math::Vec3;
use crate::optics::beam::{
    cone_interval_of, inscattered_radiance_on, ConeRay, LightVisibility, LineQuadrature,
};
use crate::optics::medium::Medium;
use crate::optics::quadrature::{add_into, unit_rule};

/// Distance a ray travels before it meets the mesh (`vis(z, s)` of the
/// ambient integral).
pub trait Occluder: Sync {
    /// Distance from `origin` along unit `dir` to the first surface hit, or
    /// `t_max` if none is closer.
    fn free_distance(&self, origin: Vec3, dir: Vec3, t_max: f64) -> f64;
    /// Whether anything is met before `t_max` (may stop at the first hit).
    fn blocked(&self, origin: Vec3, dir: Vec3, t_max: f64) -> bool {
        self.free_distance(origin, dir, t_max) < t_max
    }
}

/// No surface blocks anything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoOccluder;

impl Occluder for NoOccluder {
    fn free_distance(&self, _origin: Vec3, _dir: Vec3, t_max: f64) -> f64 {
        t_max
    }
}

/// Direct irradiance at surface point `s` with unit normal `n`:
/// `D = C0 cone(s) vis max(0, n.w_l) exp(-beta l_LS) / l_LS^2`, in the
/// light's units (e- m^2/sr times 1/m^2). `lit` is the mesh shadow test
/// `vis(s, l)`, decided by the caller.
#[inline]
pub fn direct_irradiance(light: &SpotLight, medium: &Medium, s: Vec3, n: Vec3, lit: bool) -> f64 {
    if !lit || !light.in_cone(s) {
        return 0.0;
    }
    let v = light.position - s;
    let d2 = v.norm2();
    let d = d2.sqrt();
    let cos = n.dot(v) / d;
    if cos <= 0.0 {
        return 0.0;
    }
    light.c0 * cos * (-medium.beta_per_m * d).exp() / d2
}

/// How the ambient hemisphere integral is evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmbientQuadrature {
    /// Azimuth steps (trapezoid rule, periodic) around the direction to the
    /// light.
    pub n_phi: usize,
    /// Gauss–Legendre nodes in the polar angle from the direction to the
    /// light, up to the local horizon.
    pub n_delta: usize,
    /// The line integral along each direction.
    pub line: LineQuadrature,
    /// Probes per polar-angle piece that look for occluder silhouettes
    /// (0: none; the rule then assumes a continuous integrand).
    pub occlusion_probes: usize,
    /// Bisection steps that locate each silhouette between probes.
    pub occlusion_bisection: usize,
    /// Redo the point at twice the direction resolution when a silhouette is
    /// found and the embedded half-resolution azimuth rule disagrees by
    /// more than 2% (points in the shadow of, or beside, an occluder).
    pub refine_at_silhouettes: bool,
}

impl AmbientQuadrature {
    /// Default used by the renderer (see the README for its measured error).
    pub const DEFAULT: AmbientQuadrature = AmbientQuadrature {
        n_phi: 12,
        n_delta: 8,
        line: LineQuadrature::AMBIENT,
        // Silhouette splitting: on the tank relief it takes the worst pixel
        // error against a converged quadrature from 9% to 1.3% (p99 from
        // 5.2% to 0.17%); more directions without it do worse.
        occlusion_probes: 6,
        occlusion_bisection: 10,
        // Off: on the tank relief it costs 1.8x per frame; it halves the
        // error right beside a large occluder (see the README).
        refine_at_silhouettes: false,
    };
    /// Fine settings for reference evaluations.
    pub const FINE: AmbientQuadrature = AmbientQuadrature {
        n_phi: 96,
        n_delta: 48,
        line: LineQuadrature::BACKSCATTER,
        occlusion_probes: 32,
        occlusion_bisection: 20,
        refine_at_silhouettes: false,
    };
}

/// Ambient irradiance at surface point `s` with unit normal `n`: the light
/// scattered once by the water of the beam onto `s`,
///
/// `A = int_{n.w > 0} (n.w) L(s, w) dw`,
///
/// where `L(s, w)` is the single-scattered radiance arriving from direction
/// `w` ([`inscattered_radiance`](crate::optics::inscattered_radiance) along the ray from `s`, cut where the ray
/// meets the mesh: `vis(z, s)`). This is the design's volume integral
/// `int beta omega P C0 cone vis exp(-beta(l_Lz + l_zS)) (n.w) vis /
/// (l_Lz^2 l_zS^2) dV` written in spherical coordinates about `s`
/// (`dV = r^2 dr dw`, so `1/l_zS^2` cancels).
///
/// Directions are parametrised by the polar angle `delta` from the
/// direction to the light and an azimuth `phi` about it: the in-scattered
/// radiance peaks like `1/delta` toward the source, and `sin(delta)` of the
/// solid angle element cancels it. For each azimuth the polar angle runs
/// from 0 to the local horizon `n.w = 0`, found analytically, so the
/// integrand is smooth there.
pub fn ambient_irradiance(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    occluder: &dyn Occluder,
    s: Vec3,
    n: Vec3,
    q: AmbientQuadrature,
) -> f64 {
    ambient_irradiance_and_gradient(light, medium, vis, occluder, s, n, q).0
}

/// [`ambient_irradiance`] and its gradient with respect to the normal,
/// `dA/dn = int_{n.w > 0} w L(s, w) dw` (the horizon term vanishes because
/// the integrand is zero there). `A(n') ~ A(n) + (n' - n) . dA/dn` lets a
/// renderer interpolate A across faces of different orientation.
pub fn ambient_irradiance_and_gradient(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    occluder: &dyn Occluder,
    s: Vec3,
    n: Vec3,
    q: AmbientQuadrature,
) -> (f64, Vec3) {
    let silhouette = Cell::new(false);
    let azimuth_error = Cell::new(0.0);
    let first = ambient_pass(
        light,
        medium,
        vis,
        occluder,
        s,
        n,
        q,
        &silhouette,
        &azimuth_error,
    );
    if q.refine_at_silhouettes
        && silhouette.get()
        && azimuth_error.get() > REFINE_REL_ERROR * first.0.abs()
    {
        // An occluder's silhouette crosses the beam as seen from s: the
        // direction integrand has a jump curve in two dimensions, which
        // the base resolution resolves poorly; redo at twice the resolution.
        let fine = AmbientQuadrature {
            n_phi: 2 * q.n_phi,
            n_delta: 2 * q.n_delta,
            refine_at_silhouettes: false,
            ..q
        };
        return ambient_pass(
            light,
            medium,
            vis,
            occluder,
            s,
            n,
            fine,
            &Cell::new(false),
            &Cell::new(0.0),
        );
    }
    first
}

/// Estimated relative azimuthal error above which a point with a silhouette
/// is redone at twice the resolution.
const REFINE_REL_ERROR: f64 = 2e-2;

/// One evaluation of A and dA/dn at a fixed resolution; sets `silhouette`
/// if an occluder silhouette was found among the beam's directions.
#[allow(clippy::too_many_arguments)]
fn ambient_pass(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    occluder: &dyn Occluder,
    s: Vec3,
    n: Vec3,
    q: AmbientQuadrature,
    silhouette: &Cell<bool>,
    azimuth_error: &Cell<f64>,
) -> (f64, Vec3) {
    if medium.scattering_per_m() <= 0.0 || light.c0 <= 0.0 {
        return (0.0, Vec3::ZERO);
    }
    let to_l = light.position - s;
    let dist_l = to_l.norm();
    let w0 = to_l / dist_l;
    let (e1, e2) = w0.orthonormal_basis();
    let a = n.dot(w0);
    let (n1, n2) = (n.dot(e1), n.dot(e2));
    // Rays leave s just above the surface.
    let origin = s + n * 1e-7;
    let cos_c = light.cos_half_angle();
    let s_in_cone = (-w0).dot(light.direction) >= cos_c;
    // The cone's quadratic along rays from `origin` (see `cone_interval`):
    // the parts that do not depend on the direction.
    let c2 = cos_c * cos_c;
    let o_l = origin - light.position;
    let od = o_l.dot(light.direction);
    let k_cone = od * od - c2 * o_l.norm2();
    let (w0d, ow0) = (w0.dot(light.direction), o_l.dot(w0));
    // Longest useful ray: far beyond the beam's extent near s.
    let rule = unit_rule(q.n_delta);
    let per_phi = |phi: f64| -> [f64; 4] {
        let mut total = [0.0; 4];
        let (sp, cp) = phi.sin_cos();
        let b = cp * n1 + sp * n2;
        let u = e1 * cp + e2 * sp;
        let (ud_c, ou) = (u.dot(light.direction), o_l.dot(u));
        // the ray toward delta against the cone, as far as `far`
        let far = 4.0 * dist_l + 1.0;
        let in_cone = |sd: f64, cd: f64| {
            let wd = cd * w0d + sd * ud_c;
            let ow = cd * ow0 + sd * ou;
            cone_interval_of(
                ConeRay {
                    a: wd * wd - c2,
                    b: 2.0 * (od * wd - c2 * ow),
                    k: k_cone,
                    od,
                    wd,
                },
                far,
            )
        };
        // n.w(delta) = a cos(delta) + b sin(delta); positive range in [0, pi]
        let zero = a.atan2(-b); // root in (-pi, pi]
        let (lo, hi) = if a >= 0.0 {
            (0.0, if zero > 0.0 { zero } else { PI })
        } else {
            let z = zero + PI;
            (z.clamp(0.0, PI), PI)
        };
        // The rays from s in this azimuth's half-plane sweep, seen from the
        // light, the angles (delta, pi] from w0, where pi is the direction
        // back to s. The cone's section by the half-plane is the wedge
        // [alpha_c - h, alpha_c + h]. Unless s is inside the cone (the wedge
        // holds pi), a ray meets the beam only for delta < alpha_c + h, and
        // its far end goes to infinity from delta = alpha_c - h on: split
        // the rule at both so that it integrates smooth pieces.
        let mut breaks = [lo, hi, hi];
        if !s_in_cone {
            let wd = w0.dot(light.direction);
            let ud = u.dot(light.direction);
            let rr = (wd * wd + ud * ud).sqrt();
            if rr < cos_c {
                return [0.0; 4];
            }
            let alpha_c = ud.atan2(wd);
            let h = (cos_c / rr).min(1.0).acos();
            let top = (alpha_c + h).min(hi);
            if top <= lo {
                return [0.0; 4];
            }
            breaks = [lo, (alpha_c - h).clamp(lo, top), top];
        }
        // The integrand at delta; `free` says the probes found this piece
        // of the azimuth unblocked up to the beam's far side, so the ray
        // needs no cast to find where the mesh cuts it.
        let f = |delta: f64, free: bool| -> [f64; 4] {
            let (sd, cd) = delta.sin_cos();
            let w = w0 * cd + u * sd;
            let cosn = a * cd + b * sd;
            if cosn <= 0.0 {
                return [0.0; 4];
            }
            let Some((r0, r1)) = in_cone(sd, cd) else {
                return [0.0; 4];
            };
            let r_max = if free {
                r1
            } else {
                occluder.free_distance(origin, w, r1)
            };
            if r_max <= r0 {
                return [0.0; 4];
            }
            let l =
                sd * inscattered_radiance_on(light, medium, vis, origin, w, (r0, r_max), q.line);
            [cosn * l, w.x * l, w.y * l, w.z * l]
        };
        // Whether the ray toward delta meets the mesh inside the beam: where
        // this flips, the integrand jumps (an occluder's silhouette seen from
        // s), so the rule is split there too.
        let blocked = |delta: f64| -> bool {
            let (sd, cd) = delta.sin_cos();
            let w = w0 * cd + u * sd;
            match in_cone(sd, cd) {
                Some((_, r1)) => occluder.blocked(origin, w, r1),
                None => false,
            }
        };
        for win in breaks.windows(2) {
            let (a0, b0) = (win[0], win[1]);
            if b0 <= a0 {
                continue;
            }
            let np = q.occlusion_probes;
            if np < 2 {
                add_into(&mut total, rule.integrate_vec(a0, b0, |d| f(d, false)));
                continue;
            }
            // Probes just inside the start (toward the light, where the
            // integrand peaks) and at the midpoints of np equal steps. Nodes
            // of a sub-interval the probes found unblocked need no cast,
            // except beyond the last probe (toward the horizon, where the
            // relief itself may cut the rays unseen by any probe).
            let step = (b0 - a0) / np as f64;
            let probe_at = |m: usize| -> f64 {
                if m == 0 {
                    a0 + 1e-3 * (b0 - a0)
                } else {
                    a0 + (m as f64 - 0.5) * step
                }
            };
            let last_probe = probe_at(np);
            let f = |d: f64, free: bool| f(d, free && d <= last_probe);
            let mut start = a0;
            let mut prev_d = probe_at(0);
            let mut prev_b = blocked(prev_d);
            for m in 1..np + 1 {
                let dk = probe_at(m);
                let bk = blocked(dk);
                if bk != prev_b {
                    silhouette.set(true);
                    let (mut lo_d, mut hi_d) = (prev_d, dk);
                    for _ in 0..q.occlusion_bisection {
                        let mid = 0.5 * (lo_d + hi_d);
                        if blocked(mid) == prev_b {
                            lo_d = mid;
                        } else {
                            hi_d = mid;
                        }
                    }
                    let edge = 0.5 * (lo_d + hi_d);
                    let free = !prev_b;
                    add_into(&mut total, rule.integrate_vec(start, edge, |d| f(d, free)));
                    start = edge;
                    prev_b = bk;
                }
                prev_d = dk;
            }
            let free = !prev_b;
            add_into(&mut total, rule.integrate_vec(start, b0, |d| f(d, free)));
        }
        total
    };
    // Azimuths whose half-plane meets the cone: |u(phi).d| >= kappa, where
    // u(phi).d = rho cos(phi - phi_d). Outside s's own cone section the
    // integrand vanishes like a square root at the arc ends; Gauss–Legendre
    // under phi = a + (b - a)(1 - cos(pi t))/2 is smooth there.
    let (d1, d2) = (e1.dot(light.direction), e2.dot(light.direction));
    let rho = (d1 * d1 + d2 * d2).sqrt();
    let kk = cos_c * cos_c - w0.dot(light.direction).powi(2);
    let finish = |v: [f64; 4]| (v[0], Vec3::new(v[1], v[2], v[3]));
    if s_in_cone || kk <= 0.0 || rho <= 0.0 {
        let dphi = 2.0 * PI / q.n_phi as f64;
        let mut sum = [0.0; 4];
        let mut even = [0.0; 4];
        for i in 0..q.n_phi {
            let v = per_phi((i as f64 + 0.5) * dphi);
            add_into(&mut sum, v);
            if i % 2 == 0 {
                add_into(&mut even, v);
            }
        }
        // the even nodes alone are the half-resolution periodic rule: their
        // disagreement estimates the azimuthal error
        if q.n_phi.is_multiple_of(2) {
            azimuth_error.set(((sum[0] - 2.0 * even[0]) * dphi).abs());
        }
        return finish(sum.map(|v| v * dphi));
    }
    let kappa = kk.sqrt() / rho;
    if kappa >= 1.0 {
        return (0.0, Vec3::ZERO);
    }
    let phi_d = d2.atan2(d1);
    let half = kappa.acos();
    let arc_rule = unit_rule(q.n_phi.div_ceil(2).max(4));
    let mut total = [0.0; 4];
    for centre in [phi_d, phi_d + PI] {
        let (a0, b0) = (centre - half, centre + half);
        add_into(
            &mut total,
            arc_rule.integrate_vec(0.0, 1.0, |t| {
                let (st, ct) = (PI * t).sin_cos();
                let phi = a0 + (b0 - a0) * 0.5 * (1.0 - ct);
                per_phi(phi).map(|v| v * (b0 - a0) * 0.5 * PI * st)
            }),
        );
    }
    finish(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::beam::Unoccluded;

    fn light() -> SpotLight {
        SpotLight::new(Vec3::new(0.05, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0)
    }

    #[test]
    fn direct_is_inverse_square_and_cosine_in_clear_water() {
        let l = light();
        let m = Medium::clear();
        let s = Vec3::new(0.1, 0.05, 0.0);
        let v = l.position - s;
        let d = direct_irradiance(&l, &m, s, Vec3::Z, true);
        let expect = l.c0 * (v.z / v.norm()) / v.norm2();
        assert!((d - expect).abs() < 1e-14 * expect);
        // tilted normal
        let n = Vec3::new(0.3, 0.0, 1.0).normalized();
        let d2 = direct_irradiance(&l, &m, s, n, true);
        assert!((d2 - l.c0 * n.dot(v) / v.norm().powi(3)).abs() < 1e-14 * d2);
        // shadowed, outside the cone, facing away
        assert_eq!(direct_irradiance(&l, &m, s, Vec3::Z, false), 0.0);
        assert_eq!(
            direct_irradiance(&l, &m, Vec3::new(0.5, 0.0, 0.0), Vec3::Z, true),
            0.0
        );
        assert_eq!(direct_irradiance(&l, &m, s, -Vec3::Z, true), 0.0);
    }

    /// Independent evaluation of the design's volume integral in spherical
    /// coordinates about the light (`dV = t^2 dt dw`, the `1/l_Lz^2` cancels),
    /// water being the half-space z > 0 above a plane with normal +z. For a
    /// point outside the spot the integrand is smooth, so a tensor
    /// Gauss rule converges.
    fn light_centred_volume(l: &SpotLight, m: &Medium, s: Vec3, n: Vec3) -> f64 {
        let ra = unit_rule(48);
        let rt = unit_rule(48);
        let (e1, e2) = l.direction.orthonormal_basis();
        let n_psi = 256;
        let mut total = 0.0;
        for ip in 0..n_psi {
            let psi = (ip as f64 + 0.5) * 2.0 * PI / n_psi as f64;
            let (sp, cp) = psi.sin_cos();
            total += ra.integrate(0.0, l.half_angle_rad, |alpha| {
                let (sa, ca) = alpha.sin_cos();
                let w = l.direction * ca + (e1 * cp + e2 * sp) * sa;
                // water ends at z = 0
                let t_max = if w.z < 0.0 { -l.position.z / w.z } else { 10.0 };
                // panels graded toward the far end where the ray meets the floor
                let mut acc = 0.0;
                for (a, b) in [(0.0, 0.5), (0.5, 0.8), (0.8, 0.95), (0.95, 1.0)] {
                    acc += rt.integrate(a * t_max, b * t_max, |t| {
                        let z = l.position + w * t;
                        let zs = s - z;
                        let ds = zs.norm();
                        let cosn = n.dot(-zs) / ds;
                        if cosn <= 0.0 {
                            return 0.0;
                        }
                        let cos_t = w.dot(zs) / ds;
                        m.phase(cos_t) * (-m.beta_per_m * (t + ds)).exp() * cosn / (ds * ds)
                    });
                }
                acc * sa
            });
        }
        m.scattering_per_m() * l.c0 * total * 2.0 * PI / n_psi as f64
    }

    #[test]
    fn ambient_matches_brute_force_volume_integral() {
        let l = light();
        let m = Medium::new(5.0, 0.6);
        // a point outside the spot, where the light-centred integrand is smooth
        let s = Vec3::new(-0.12, 0.03, 0.0);
        let fast = ambient_irradiance(
            &l,
            &m,
            &Unoccluded,
            &NoOccluder,
            s,
            Vec3::Z,
            AmbientQuadrature::FINE,
        );
        let slow = light_centred_volume(&l, &m, s, Vec3::Z);
        assert!(fast > 0.0);
        assert!((fast - slow).abs() < 1e-3 * slow, "{fast} vs {slow}");
    }

    #[test]
    fn ambient_converges_under_refinement() {
        let l = light();
        let m = Medium::new(5.0, 0.6);
        let s = Vec3::new(0.06, 0.01, 0.0); // lit, near the axis
        let fine = ambient_irradiance(
            &l,
            &m,
            &Unoccluded,
            &NoOccluder,
            s,
            Vec3::Z,
            AmbientQuadrature::FINE,
        );
        let mut prev_err = f64::INFINITY;
        for (np, nd) in [(8, 6), (16, 10), (32, 20)] {
            let q = AmbientQuadrature {
                n_phi: np,
                n_delta: nd,
                line: LineQuadrature::BACKSCATTER,
                occlusion_probes: 0,
                occlusion_bisection: 0,
                refine_at_silhouettes: false,
            };
            let v = ambient_irradiance(&l, &m, &Unoccluded, &NoOccluder, s, Vec3::Z, q);
            let err = (v - fine).abs() / fine;
            assert!(
                err < prev_err.max(1e-6),
                "refinement {np}x{nd}: error {err} after {prev_err}"
            );
            prev_err = err;
        }
        assert!(prev_err < 2e-3, "32x20 within 0.2% of fine: {prev_err}");
        let d = direct_irradiance(&l, &m, s, Vec3::Z, true);
        // At beta = 5 /m, g = 0.6 the ambient term is a sizeable fraction of D.
        assert!(fine > 0.05 * d, "A = {fine}, D = {d}");
    }
}
