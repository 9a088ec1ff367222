//! Light arriving at a surface point: the direct irradiance D and the
//! ambient irradiance A (single-scattered in-beam light).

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
    /// Beside a large occluder (its silhouettes, found by the polar probes,
    /// take more than [`OCCLUDED_GATE`] tolerances of light from A, or hide
    /// the light itself), the point is evaluated again with four times the
    /// azimuths and twice the polar and line-integral shadow probes, then
    /// doubled again, up to [`OCCLUDED_DOUBLINGS`] evaluations,
    /// while a doubling changes A by more than this fraction of A (plus
    /// `occluded_abs_tol`). 0: off.
    pub occluded_rel_tol: f64,
    /// An absolute tolerance (A's units) added to `occluded_rel_tol`'s: a
    /// renderer passes the share of the pixel's other light it allows.
    pub occluded_abs_tol: f64,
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
        // Off: the renderer turns it on for meshes with large occluders
        // (creases or steep faces, see `OccluderRefinement`); on the low
        // tank relief it costs 1.5-1.7x per frame and changes A by less
        // than its tolerance.
        occluded_rel_tol: 0.0,
        occluded_abs_tol: 0.0,
    };
    /// The default with the refinement beside large occluders: a point
    /// whose occluders take light is evaluated again with four, then eight
    /// and sixteen times the azimuths (and twice, four and eight times the
    /// probes) while that changes A by more than 0.2% (plus the pixel's
    /// share of D and B). Beside and in the shadow of a box it takes the
    /// pixel error from up to 20% to about 0.1-0.4% (see the README).
    pub const ACCURATE: AmbientQuadrature = AmbientQuadrature {
        occluded_rel_tol: 2e-3,
        ..AmbientQuadrature::DEFAULT
    };
    /// Fine settings for reference evaluations.
    pub const FINE: AmbientQuadrature = AmbientQuadrature {
        n_phi: 96,
        n_delta: 48,
        line: LineQuadrature::BACKSCATTER,
        occlusion_probes: 32,
        occlusion_bisection: 20,
        occluded_rel_tol: 0.0,
        occluded_abs_tol: 0.0,
    };

    /// Twice the azimuths, polar probes and first line-integral shadow
    /// probes (the rule beside a large occluder).
    pub fn doubled(self) -> AmbientQuadrature {
        AmbientQuadrature {
            n_phi: 2 * self.n_phi,
            occlusion_probes: 2 * self.occlusion_probes,
            line: LineQuadrature {
                shadow_probes: 2 * self.line.shadow_probes,
                ..self.line
            },
            ..self
        }
    }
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
    if medium.scattering_per_m() <= 0.0 || light.c0 <= 0.0 {
        return (0.0, Vec3::ZERO);
    }
    // (with the refinement on, the arcs by the trapezoid rule throughout)
    let robust = q.occluded_rel_tol > 0.0;
    let pass = |q: AmbientQuadrature| ambient_pass(light, medium, vis, occluder, s, n, q, robust);
    let (mut v, mut occluded) = pass(q);
    // Beside a large occluder the rule's directions are too few: evaluated
    // again with more directions and probes, while the occluder takes
    // enough light to matter and the last step changed A by more than the
    // tolerance. (Sample-based error estimates, such as the rule on every
    // other azimuth, do not work here: both alias the windows of light
    // between a box's silhouette corners alike.)
    if robust {
        let mut qk = q;
        for _ in 0..OCCLUDED_DOUBLINGS {
            let tol = q.occluded_rel_tol * v[0].abs() + q.occluded_abs_tol;
            if occluded <= OCCLUDED_GATE * tol {
                break;
            }
            // the first step to four times the azimuths: windows of light
            // between the occluder's silhouettes that twelve azimuths step
            // over, twenty-four often do too (and agree)
            qk = if qk.n_phi == q.n_phi {
                AmbientQuadrature {
                    n_phi: 4 * q.n_phi,
                    ..qk.doubled()
                }
            } else {
                qk.doubled()
            };
            let (finer, occ) = pass(qk);
            let change = (finer[0] - v[0]).abs();
            (v, occluded) = (finer, occ);
            if change <= tol {
                break;
            }
        }
    }
    (v[0], Vec3::new(v[1], v[2], v[3]))
}

/// Most evaluations after the first beside a large occluder
/// ([`AmbientQuadrature::occluded_rel_tol`]): 4, 8 and 16 times the
/// azimuths.
pub const OCCLUDED_DOUBLINGS: usize = 3;

/// A point's rule is doubled only where the light its occluders take
/// (estimated from the silhouettes its polar probes found) exceeds this
/// many tolerances.
pub const OCCLUDED_GATE: f64 = 1.0;

// long: the ambient quadrature's inner loop: the per-azimuth closures share the frame and cone terms set up once at the top; a split waits for an A/B in benches/render.rs on an idle machine
/// One evaluation of [`ambient_irradiance_and_gradient`] by the rule `q`:
/// A's integrand and the vector irradiance's, and the light the occluder
/// silhouettes found take from A (an estimate). `robust_arcs` integrates
/// the azimuth arcs of a point outside the cone by the trapezoid rule
/// instead of Gauss–Legendre (see there).
#[allow(clippy::too_many_arguments)]
fn ambient_pass(
    light: &SpotLight,
    medium: &Medium,
    vis: &dyn LightVisibility,
    occluder: &dyn Occluder,
    s: Vec3,
    n: Vec3,
    q: AmbientQuadrature,
    robust_arcs: bool,
) -> ([f64; 4], f64) {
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
    // The polar integral at azimuth phi (A's integrand and the vector
    // irradiance's), and an estimate of the light the occluder's blocked
    // runs take from it: each run's width times the integrand beside it.
    let per_phi = |phi: f64| -> ([f64; 4], f64) {
        let mut shadow = 0.0f64;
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
                return ([0.0; 4], 0.0);
            }
            let alpha_c = ud.atan2(wd);
            let h = (cos_c / rr).min(1.0).acos();
            let top = (alpha_c + h).min(hi);
            if top <= lo {
                return ([0.0; 4], 0.0);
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
            // a piece's integral and its first and last nodes' A integrand
            let piece = |a: f64, b: f64, free: bool| -> ([f64; 4], f64, f64) {
                let (mut first, mut last) = (None, 0.0);
                let s = rule.integrate_vec(a, b, |d| {
                    let v = f(d, free);
                    first.get_or_insert(v[0]);
                    last = v[0];
                    v
                });
                (s, first.unwrap_or(0.0), last)
            };
            let mut start = a0;
            let mut prev_d = probe_at(0);
            let mut prev_b = blocked(prev_d);
            // the blocked run in progress: where it began and the integrand
            // beside its start (0 at the window's start; unbounded where the
            // run hides the light itself, s being in the occluder's shadow)
            let start_size = if a0 <= 0.0 { f64::INFINITY } else { 0.0 };
            let mut run: Option<(f64, f64)> = prev_b.then_some((a0, start_size));
            // a run that ended at an edge, awaiting the integrand beside its end
            let mut closing: Option<(f64, f64, f64)> = None;
            for m in 1..np + 1 {
                let dk = probe_at(m);
                let bk = blocked(dk);
                if bk != prev_b {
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
                    let (v, first, last) = piece(start, edge, free);
                    add_into(&mut total, v);
                    if let Some((r0, j0, r1)) = closing.take() {
                        shadow += j0.max(first.abs()) * (r1 - r0);
                    }
                    if free {
                        run = Some((edge, last.abs()));
                    } else if let Some((r0, j0)) = run.take() {
                        closing = Some((r0, j0, edge));
                    }
                    start = edge;
                    prev_b = bk;
                }
                prev_d = dk;
            }
            let free = !prev_b;
            let (v, first, _) = piece(start, b0, free);
            add_into(&mut total, v);
            if let Some((r0, j0, r1)) = closing {
                shadow += j0.max(first.abs()) * (r1 - r0);
            }
            if let (Some((r0, j0)), true) = (run, prev_b) {
                shadow += j0 * (b0 - r0);
            }
        }
        (total, shadow)
    };
    // Azimuths whose half-plane meets the cone: |u(phi).d| >= kappa, where
    // u(phi).d = rho cos(phi - phi_d).
    let (d1, d2) = (e1.dot(light.direction), e2.dot(light.direction));
    let rho = (d1 * d1 + d2 * d2).sqrt();
    let kk = cos_c * cos_c - w0.dot(light.direction).powi(2);
    let mut total = [0.0; 4];
    let mut occluded = 0.0;
    if s_in_cone || kk <= 0.0 || rho <= 0.0 {
        // periodic trapezoid rule over the whole circle
        let n_phi = q.n_phi.max(1);
        let dphi = 2.0 * PI / n_phi as f64;
        for i in 0..n_phi {
            let (v, shadow) = per_phi((i as f64 + 0.5) * dphi);
            add_into(&mut total, v.map(|x| x * dphi));
            occluded += shadow * dphi;
        }
        return (total, occluded);
    }
    let kappa = kk.sqrt() / rho;
    if kappa >= 1.0 {
        return (total, occluded);
    }
    let phi_d = d2.atan2(d1);
    let half = kappa.acos();
    // Outside s's own cone section the integrand vanishes like a square
    // root at the arc ends; under phi = a + (b - a)(1 - cos(pi t)) / 2 it is
    // smooth there, and Gauss–Legendre in t integrates it. Beside a large
    // occluder (`robust_arcs`) the integrand jumps where silhouettes end, and
    // the trapezoid rule in t (which the substitution also suits: with its
    // Jacobian the integrand is even about both ends and zero there) errs
    // far less than Gauss–Legendre does across a jump (measured beside a
    // box: 0.85% of the pixel against 3.8%).
    let gauss = unit_rule(q.n_phi.div_ceil(2).max(4));
    let n_nodes = gauss.nodes.len();
    let h = 1.0 / (n_nodes + 1) as f64;
    // node k's parameter and weight
    let node = |k: usize| -> (f64, f64) {
        if robust_arcs {
            ((k + 1) as f64 * h, h)
        } else {
            (gauss.nodes[k], gauss.weights[k])
        }
    };
    for centre in [phi_d, phi_d + PI] {
        let (a0, b0) = (centre - half, centre + half);
        for (t, wt) in (0..n_nodes).map(node) {
            let (st, ct) = (PI * t).sin_cos();
            let phi = a0 + (b0 - a0) * 0.5 * (1.0 - ct);
            let weight = wt * (b0 - a0) * 0.5 * PI * st;
            let (v, shadow) = per_phi(phi);
            add_into(&mut total, v.map(|x| x * weight));
            occluded += shadow * weight;
        }
    }
    (total, occluded)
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
                occluded_rel_tol: 0.0,
                occluded_abs_tol: 0.0,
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
