//! Equiangular sampling of a distance along a ray toward a point light
//! (Kulla & Fajardo 2012): on the ray `o + t d`, with `t*` the closest
//! approach to the light and `h` its distance, `t = t* + h tan(theta)` with
//! `theta` uniform between the ends of the interval. The density
//! `h / ((theta_b - theta_a) (h^2 + (t - t*)^2))` is proportional to
//! `1 / |p - l|^2`, the point source's falloff, which it cancels exactly.

use crate::math::Vec3;

/// One equiangular distance on `[a, b]` of the ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquiangularSample {
    /// Distance along the ray, metres, in `[a, b]`.
    pub t: f64,
    /// Distance from the sampled point to the light, metres.
    pub dist: f64,
    /// `1 / (pdf(t) |p - l|^2) = (theta_b - theta_a) / h`, 1/m: the
    /// estimate of the integral of `g(t) / |p - l|^2` is `g(t)` times this.
    pub inv_pdf_over_dist2: f64,
}

/// The equiangular set-up of one interval `[a, b]` of a ray: computed once,
/// it draws any number of distances (two `atan` saved per extra sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquiangularSegment {
    a: f64,
    b: f64,
    t_star: f64,
    h: f64,
    th_a: f64,
    dth: f64,
}

impl EquiangularSegment {
    /// The interval `[a, b]` (`a < b`, finite) of the ray `origin + t dir`
    /// (`dir` unit) toward `light`.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3, light: Vec3, (a, b): (f64, f64)) -> Self {
        let rel = light - origin;
        let t_star = rel.dot(dir);
        let h = (rel - dir * t_star).norm().max(1e-12);
        let th_a = ((a - t_star) / h).atan();
        let th_b = ((b - t_star) / h).atan();
        EquiangularSegment {
            a,
            b,
            t_star,
            h,
            th_a,
            dth: th_b - th_a,
        }
    }

    /// The distance drawn by the uniform number `u`.
    #[inline]
    pub fn sample(&self, u: f64) -> EquiangularSample {
        let th = self.th_a + u * self.dth;
        let t = (self.t_star + self.h * th.tan()).clamp(self.a, self.b);
        let off = t - self.t_star;
        EquiangularSample {
            t,
            dist: (self.h * self.h + off * off).sqrt(),
            inv_pdf_over_dist2: self.dth / self.h,
        }
    }

    /// The density (per metre) of `t`; 0 outside the interval.
    #[inline]
    pub fn pdf(&self, t: f64) -> f64 {
        if !(t >= self.a && t <= self.b) {
            return 0.0;
        }
        let off = t - self.t_star;
        self.h / (self.dth * (self.h * self.h + off * off))
    }
}

/// Draw `t` in `[a, b]` (`a < b`, finite) on the ray `origin + t dir`
/// (`dir` unit) equiangularly toward `light`, from the uniform number `u`.
#[inline]
pub fn sample_equiangular(
    origin: Vec3,
    dir: Vec3,
    light: Vec3,
    interval: (f64, f64),
    u: f64,
) -> EquiangularSample {
    EquiangularSegment::new(origin, dir, light, interval).sample(u)
}

/// The density (per metre) with which [`sample_equiangular`] on `[a, b]`
/// draws `t`; 0 outside the interval.
#[inline]
pub fn equiangular_pdf(origin: Vec3, dir: Vec3, light: Vec3, interval: (f64, f64), t: f64) -> f64 {
    if !(t >= interval.0 && t <= interval.1) {
        return 0.0;
    }
    EquiangularSegment::new(origin, dir, light, interval).pdf(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The estimator `f(t) / pdf(t)` averaged over uniform `u` is the
    /// integral of `f`; for `f = 1 / |p - l|^2` it is constant (zero
    /// variance), and for a smooth `f` it converges to a quadrature of it.
    #[test]
    fn equiangular_estimates_the_line_integral() {
        let o = Vec3::new(-0.3, 0.05, 0.1);
        let d = Vec3::new(1.0, 0.2, -0.1).normalized();
        let l = Vec3::new(0.1, 0.0, 0.2);
        let (a, b) = (0.05, 0.9);
        let f = |t: f64| {
            let p = o + d * t;
            (-3.0 * t).exp() * (1.0 + p.x) / (p - l).norm2()
        };
        // midpoint quadrature, fine
        let m = 200_000;
        let exact: f64 = (0..m)
            .map(|k| f(a + (b - a) * (k as f64 + 0.5) / m as f64))
            .sum::<f64>()
            * (b - a)
            / m as f64;
        let n = 20_000;
        let mut est = 0.0;
        for k in 0..n {
            let u = (k as f64 + 0.5) / n as f64;
            let s = sample_equiangular(o, d, l, (a, b), u);
            let p = o + d * s.t;
            assert!(((p - l).norm() - s.dist).abs() < 1e-12);
            assert!((a..=b).contains(&s.t));
            est += f(s.t) * s.dist * s.dist * s.inv_pdf_over_dist2;
            let pdf = equiangular_pdf(o, d, l, (a, b), s.t);
            assert!((pdf * s.inv_pdf_over_dist2 * s.dist * s.dist - 1.0).abs() < 1e-9);
        }
        est /= n as f64;
        assert!((est / exact - 1.0).abs() < 1e-6, "{est} vs {exact}");
    }
}
