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
    /// Adaptive refinement of the azimuth rule where occluder silhouettes
    /// cross the beam (points in the shadow of, or beside, an occluder): an
    /// azimuth step (an arc, outside the cone) whose silhouettes and
    /// curvature could make it err by more than this fraction of A (plus
    /// `azimuth_abs_tol`) is halved, up to [`AZIMUTH_MAX_DEPTH`] times,
    /// while halving changes it by more than that. 0: off.
    pub azimuth_rel_tol: f64,
    /// An absolute tolerance (A's units) added to `azimuth_rel_tol`'s: a
    /// renderer passes the share of the pixel's other light it allows.
    pub azimuth_abs_tol: f64,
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
        // Off: on the tank relief it costs 1.8x per frame (see the README
        // and `ACCURATE`).
        azimuth_rel_tol: 0.0,
        azimuth_abs_tol: 0.0,
    };
    /// The default with the azimuthal refinement at silhouettes: beside a
    /// large occluder it takes A's error from ~3% to under 0.1% of the
    /// pixel value (see the README).
    pub const ACCURATE: AmbientQuadrature = AmbientQuadrature {
        azimuth_rel_tol: 2e-3,
        ..AmbientQuadrature::DEFAULT
    };
    /// Fine settings for reference evaluations.
    pub const FINE: AmbientQuadrature = AmbientQuadrature {
        n_phi: 96,
        n_delta: 48,
        line: LineQuadrature::BACKSCATTER,
        occlusion_probes: 32,
        occlusion_bisection: 20,
        azimuth_rel_tol: 0.0,
        azimuth_abs_tol: 0.0,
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
    // The polar integral at azimuth phi, and the strength of the occluder
    // silhouettes found in it (0: none).
    let per_phi = |phi: f64| -> ([f64; 4], f64) {
        let mut edge_strength = 0.0f64;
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
            // an edge whose unblocked side still awaits its first node
            let mut pending_edge = false;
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
                    // the integrand next to the edge on its unblocked side
                    if pending_edge {
                        edge_strength = edge_strength.max(first.abs());
                    }
                    if free {
                        edge_strength = edge_strength.max(last.abs());
                    }
                    pending_edge = !free;
                    start = edge;
                    prev_b = bk;
                }
                prev_d = dk;
            }
            let free = !prev_b;
            let (v, first, _) = piece(start, b0, free);
            add_into(&mut total, v);
            if pending_edge {
                edge_strength = edge_strength.max(first.abs());
            }
        }
        // The size of the jumps silhouettes put into the polar integrand,
        // times the polar range: a bound on how much the azimuth's value can
        // change as the silhouettes move.
        (total, edge_strength * (hi - lo))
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
        // periodic trapezoid rule over the whole circle
        let n_phi = q.n_phi.max(1);
        let dphi = 2.0 * PI / n_phi as f64;
        let node = |i: usize| per_phi((i as f64 + 0.5) * dphi);
        let mut sum = [0.0; 4];
        if q.azimuth_rel_tol <= 0.0 {
            for i in 0..n_phi {
                add_into(&mut sum, node(i).0.map(|x| x * dphi));
            }
            return finish(sum);
        }
        let nodes: Vec<([f64; 4], f64)> = (0..n_phi).map(node).collect();
        for (v, _) in &nodes {
            add_into(&mut sum, v.map(|x| x * dphi));
        }
        if nodes.iter().any(|v| v.1 > 0.0) {
            // Refine the steps beside strong silhouettes. Where a kink lies
            // in a step, the trapezoid's error is about dphi |second
            // difference| / 8, and at most dphi (silhouette strength) / 8:
            // a step is refined if both exceed the tolerance, its trapezoid
            // (v_i + v_i+1) dphi / 2 replaced by the adaptive one (on the
            // tank relief and beside a box, a per-step tolerance of the
            // point's whole tolerance measured as accurate as a share of it,
            // for less work).
            let tol = q.azimuth_rel_tol * sum[0].abs() + q.azimuth_abs_tol;
            let at = |k: usize| nodes[k % n_phi].0[0];
            let second = |i: usize| (at(i + n_phi - 1) - 2.0 * at(i) + at(i + 1)).abs();
            for i in 0..n_phi {
                let j = (i + 1) % n_phi;
                let ((vi, si), (vj, sj)) = (nodes[i], nodes[j]);
                if dphi * si.max(sj) / 8.0 <= tol || dphi * second(i).max(second(j)) / 8.0 <= tol {
                    continue;
                }
                let a0 = (i as f64 + 0.5) * dphi;
                let coarse = trapezoid(vi, vj, dphi);
                let fine = refine_trapezoid(&per_phi, (a0, a0 + dphi), (vi, vj), coarse, tol);
                for k in 0..4 {
                    sum[k] += fine[k] - coarse[k];
                }
            }
        }
        return finish(sum);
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
        // Gauss–Legendre in t, phi = a0 + (b0 - a0)(1 - cos(pi t)) / 2
        let g = |t: f64| {
            let (st, ct) = (PI * t).sin_cos();
            let phi = a0 + (b0 - a0) * 0.5 * (1.0 - ct);
            let (v, strength) = per_phi(phi);
            (v.map(|v| v * (b0 - a0) * 0.5 * PI * st), strength)
        };
        let (whole, strength) = gauss_panel(arc_rule, (0.0, 1.0), &g);
        // as for the periodic rule: silhouettes may change the arc's value
        // by up to (strength) (arc width); refined if a share of that
        // exceeds the arc's tolerance
        let tol = q.azimuth_rel_tol * whole[0].abs() + 0.5 * q.azimuth_abs_tol;
        let arc = if q.azimuth_rel_tol > 0.0 && strength * (b0 - a0) / 8.0 > tol {
            refine_gauss(arc_rule, &g, (0.0, 1.0), whole, tol)
        } else {
            whole
        };
        add_into(&mut total, arc);
    }
    finish(total)
}

/// Most halvings of an azimuth step by [`AmbientQuadrature::azimuth_rel_tol`].
pub const AZIMUTH_MAX_DEPTH: usize = 4;

/// Trapezoid `(fa + fb) h / 2`.
fn trapezoid(fa: [f64; 4], fb: [f64; 4], h: f64) -> [f64; 4] {
    let mut t = [0.0; 4];
    for k in 0..4 {
        t[k] = 0.5 * h * (fa[k] + fb[k]);
    }
    t
}

/// The integral over `(a, b)` of `f` (its first component judged) by the
/// trapezoid rule halved while a halving changes it by more than `tol`
/// (split between the halves), at most [`AZIMUTH_MAX_DEPTH`] times;
/// `coarse` is the trapezoid over `(a, b)` from the end values `(fa, fb)`.
fn refine_trapezoid(
    f: &dyn Fn(f64) -> ([f64; 4], f64),
    (a, b): (f64, f64),
    (fa, fb): ([f64; 4], [f64; 4]),
    coarse: [f64; 4],
    tol: f64,
) -> [f64; 4] {
    let mut total = [0.0; 4];
    let mut stack = vec![(a, b, fa, fb, coarse, tol, AZIMUTH_MAX_DEPTH)];
    while let Some((a, b, fa, fb, coarse, tol, depth)) = stack.pop() {
        let m = 0.5 * (a + b);
        let (fm, _) = f(m);
        let (left, right) = (trapezoid(fa, fm, m - a), trapezoid(fm, fb, b - m));
        let mut fine = left;
        add_into(&mut fine, right);
        if depth <= 1 || (fine[0] - coarse[0]).abs() <= tol {
            add_into(&mut total, fine);
        } else {
            stack.push((a, m, fa, fm, left, 0.5 * tol, depth - 1));
            stack.push((m, b, fm, fb, right, 0.5 * tol, depth - 1));
        }
    }
    total
}

/// `rule` over `(a, b)` of `g`, and the largest silhouette strength a node
/// reported.
fn gauss_panel(
    rule: &crate::optics::quadrature::UnitRule,
    (a, b): (f64, f64),
    g: &dyn Fn(f64) -> ([f64; 4], f64),
) -> ([f64; 4], f64) {
    let mut sil = 0.0f64;
    let s = rule.integrate_vec(a, b, |t| {
        let (v, si) = g(t);
        sil = sil.max(si);
        v
    });
    (s, sil)
}

/// The integral over `(a, b)` of `g` by `rule` on panels halved while a
/// halving changes a panel's value by more than `tol` (split between the
/// halves), at most [`AZIMUTH_MAX_DEPTH`] times; `whole` is the one-panel
/// value.
fn refine_gauss(
    rule: &crate::optics::quadrature::UnitRule,
    g: &dyn Fn(f64) -> ([f64; 4], f64),
    (a, b): (f64, f64),
    whole: [f64; 4],
    tol: f64,
) -> [f64; 4] {
    let mut total = [0.0; 4];
    let mut stack = vec![(a, b, whole, tol, AZIMUTH_MAX_DEPTH)];
    while let Some((a, b, whole, tol, depth)) = stack.pop() {
        let m = 0.5 * (a + b);
        let (left, _) = gauss_panel(rule, (a, m), g);
        let (right, _) = gauss_panel(rule, (m, b), g);
        let mut fine = left;
        add_into(&mut fine, right);
        if depth <= 1 || (fine[0] - whole[0]).abs() <= tol {
            add_into(&mut total, fine);
        } else {
            stack.push((a, m, left, 0.5 * tol, depth - 1));
            stack.push((m, b, right, 0.5 * tol, depth - 1));
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::beam::Unoccluded;

    fn light() -> SpotLight {
        SpotLight::new(Vec3::new(0.05, 0.0, 0.2), -Vec3::Z, 30f64.to_radians(), 1.0)
    }

    #[test]
    fn azimuthal_refinement_integrates_a_kink() {
        // a kink at 0.3 in (0, 1): the integral is (0.3^2 + 0.7^2) / 2
        let exact = 0.29;
        let f = |x: f64| ([(x - 0.3).abs(), 1.0, 0.0, 0.0], 1.0);
        let (fa, fb) = (f(0.0).0, f(1.0).0);
        let coarse = trapezoid(fa, fb, 1.0);
        let fine = refine_trapezoid(&f, (0.0, 1.0), (fa, fb), coarse, 1e-6);
        // 2^AZIMUTH_MAX_DEPTH steps: the kink's step errs by at most
        // (slope jump) h^2 / 8
        let h = 0.5f64.powi(AZIMUTH_MAX_DEPTH as i32);
        assert!((coarse[0] - exact).abs() > 0.2);
        assert!(
            (fine[0] - exact).abs() <= 2.0 * h * h / 8.0 + 1e-12,
            "{}",
            fine[0]
        );
        // the smooth component is integrated exactly
        assert!((fine[1] - 1.0).abs() < 1e-12);
        // a loose tolerance stops at the first halving
        let once = refine_trapezoid(&f, (0.0, 1.0), (fa, fb), coarse, 1.0);
        assert!((once[0] - 0.5 * (0.5 * (0.3 + 0.2) + 0.5 * (0.2 + 0.7))).abs() < 1e-12);

        let rule = unit_rule(6);
        let (whole, strength) = gauss_panel(rule, (0.0, 1.0), &f);
        assert_eq!(strength, 1.0);
        let refined = refine_gauss(rule, &f, (0.0, 1.0), whole, 1e-7);
        let (e_whole, e_refined) = ((whole[0] - exact).abs(), (refined[0] - exact).abs());
        assert!(e_refined < e_whole / 20.0, "{e_refined} vs {e_whole}");
        assert!((refined[1] - 1.0).abs() < 1e-12);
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
                azimuth_rel_tol: 0.0,
                azimuth_abs_tol: 0.0,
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
