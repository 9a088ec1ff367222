//! Random directions and distances: free flight in the medium,
//! Henyey–Greenstein and cosine (Lambertian) directions, and the glow
//! distribution around the direction to the light, with the densities the
//! path weights need.

use std::f64::consts::PI;

use rand::Rng;

use crate::math::Vec3;
use crate::optics::hg_phase;

/// Half-angle of the glow distribution around the direction to the light,
/// radians: directions within it are drawn with the angle `delta` to the
/// light uniform in `[0, GLOW_HALF_ANGLE_RAD]`.
pub const GLOW_HALF_ANGLE_RAD: f64 = 0.3;

/// `cos(GLOW_HALF_ANGLE_RAD)`, rounded down (directions with a larger
/// cosine get the exact test).
const COS_GLOW_HALF_ANGLE: f64 = 0.955_336_489_125_606 - 1e-12;

/// A uniform number in (0, 1] (safe under a logarithm).
#[inline]
pub fn unit_open(rng: &mut impl Rng) -> f64 {
    1.0 - rng.gen::<f64>()
}

/// A free-flight distance with density `beta exp(-beta t)`, metres
/// (infinite in clear water).
#[inline]
pub fn free_flight(beta_per_m: f64, rng: &mut impl Rng) -> f64 {
    free_flight_at(beta_per_m, rng.gen())
}

/// [`free_flight`] from the uniform number `u` in [0, 1).
#[inline]
pub fn free_flight_at(beta_per_m: f64, u: f64) -> f64 {
    if beta_per_m > 0.0 {
        -(1.0 - u).ln() / beta_per_m
    } else {
        f64::INFINITY
    }
}

/// The unit vector at polar angle `acos(cos)` and azimuth `phi` about unit
/// axis `w`.
#[inline]
pub fn around(w: Vec3, cos: f64, phi: f64) -> Vec3 {
    let (e1, e2) = w.orthonormal_basis();
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let (s, c) = phi.sin_cos();
    w * cos + (e1 * c + e2 * s) * sin
}

/// A direction from the Henyey–Greenstein phase function about the unit
/// direction `w` (the cosine to `w` has density `2 pi P_HG(g, cos)`), from
/// two uniform numbers.
#[inline]
pub fn sample_hg(g: f64, w: Vec3, [u, v]: [f64; 2]) -> Vec3 {
    let cos = if g.abs() < 1e-4 {
        1.0 - 2.0 * u
    } else {
        let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
        ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
    };
    around(w, cos, 2.0 * PI * v)
}

/// A cosine-distributed direction about the unit normal `n` (density
/// `cos / pi`), from two uniform numbers.
#[inline]
pub fn sample_cosine(n: Vec3, [u, v]: [f64; 2]) -> Vec3 {
    around(n, u.sqrt(), 2.0 * PI * v)
}

/// A direction from the glow distribution about the unit direction to the
/// light `w_l`: angle `delta` to it uniform in `[0, GLOW_HALF_ANGLE_RAD]`,
/// azimuth uniform (see [`glow_pdf`]); from two uniform numbers.
#[inline]
pub fn sample_glow(w_l: Vec3, [u, v]: [f64; 2]) -> Vec3 {
    let delta = GLOW_HALF_ANGLE_RAD * u;
    around(w_l, delta.cos(), 2.0 * PI * v)
}

/// Density (per steradian) of [`sample_glow`] at unit direction `w`:
/// `1 / (2 pi delta_max sin delta)` inside the glow cone, 0 outside.
#[inline]
pub fn glow_pdf(w_l: Vec3, w: Vec3) -> f64 {
    let cos = w.dot(w_l);
    if cos < COS_GLOW_HALF_ANGLE {
        // outside the glow cone (most law directions): no atan2 needed
        return 0.0;
    }
    let sin = w.cross(w_l).norm();
    let delta = sin.atan2(cos);
    if delta >= GLOW_HALF_ANGLE_RAD || sin <= 0.0 {
        // (sin = 0: the direction straight at the light, density infinite;
        // drawn with probability 0)
        return if sin <= 0.0 && cos > 0.0 {
            f64::INFINITY
        } else {
            0.0
        };
    }
    1.0 / (2.0 * PI * GLOW_HALF_ANGLE_RAD * sin)
}

/// How a vertex scatters and how its new directions are drawn: the
/// scattering law `f` (Henyey–Greenstein about the incoming travel
/// direction in the water; `rho cos / pi` on a Lambertian surface), which
/// draws the direction the path continues in, and `glow` further
/// directions from the glow about the direction to the light, which only
/// gather light (next-event estimates along them). Light found along a
/// direction `w` either way is weighted by the balance heuristic of the
/// two: `f(w) / (p_law(w) + glow p_glow(w))` ([`ScatterLaw::eval`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScatterLaw {
    pub kind: LawKind,
    /// Unit direction from the vertex to the light.
    pub w_l: Vec3,
    /// Glow directions drawn at the vertex (0: none).
    pub glow: f64,
}

/// The scattering law of a vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LawKind {
    /// Water: HG with anisotropy `g` about the travel direction `w_in`.
    Medium { g: f64, w_in: Vec3 },
    /// A Lambertian surface: unit normal `n`, albedo `rho`.
    Surface { n: Vec3, rho: f64 },
}

/// A direction drawn at a vertex, with the law's value there, the density
/// of the strategy that drew it and the summed density of all strategies
/// (per steradian).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scattered {
    pub dir: Vec3,
    pub f: f64,
    /// Density of the strategy that drew `dir` (the law's, or the glow's).
    pub pdf: f64,
    /// `p_law + glow p_glow` at `dir`: the balance heuristic's denominator.
    pub pdf_all: f64,
}

impl Scattered {
    /// `f / pdf`: the weight of a path that continues along `dir`; 0 where
    /// the law vanishes.
    #[inline]
    pub fn weight(&self) -> f64 {
        ratio(self.f, self.pdf)
    }

    /// `f / pdf_all`: the weight of light gathered along `dir` (balance
    /// heuristic over the law's and the glow's directions).
    #[inline]
    pub fn gather_weight(&self) -> f64 {
        ratio(self.f, self.pdf_all)
    }
}

#[inline]
fn ratio(f: f64, pdf: f64) -> f64 {
    if f > 0.0 && pdf > 0.0 && pdf.is_finite() {
        f / pdf
    } else {
        0.0
    }
}

impl ScatterLaw {
    /// The scattering cosine toward unit `dir` in the water (`w_in . dir`),
    /// `None` on a surface.
    #[inline]
    pub fn cos_in(&self, dir: Vec3) -> Option<f64> {
        match self.kind {
            LawKind::Medium { w_in, .. } => Some(w_in.dot(dir)),
            LawKind::Surface { .. } => None,
        }
    }

    /// The law's value `f(dir)` and the summed density `p_law + glow
    /// p_glow` at unit `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> (f64, f64) {
        let (f, law_pdf) = self.eval_law(dir);
        (f, law_pdf + self.glow_part(dir))
    }

    #[inline]
    fn eval_law(&self, dir: Vec3) -> (f64, f64) {
        match self.kind {
            LawKind::Medium { g, w_in } => {
                let p = hg_phase(g, w_in.dot(dir));
                (p, p)
            }
            LawKind::Surface { n, rho } => {
                let c = n.dot(dir).max(0.0) / PI;
                (rho * c, c)
            }
        }
    }

    #[inline]
    fn glow_part(&self, dir: Vec3) -> f64 {
        if self.glow > 0.0 {
            self.glow * glow_pdf(self.w_l, dir)
        } else {
            0.0
        }
    }

    /// Draw the direction the path continues in from the law.
    #[inline]
    pub fn sample(&self, rng: &mut impl Rng) -> Scattered {
        self.sample_at(rng.gen())
    }

    /// [`ScatterLaw::sample`] from two uniform numbers.
    #[inline]
    pub fn sample_at(&self, [u, v]: [f64; 2]) -> Scattered {
        let dir = match self.kind {
            LawKind::Medium { g, w_in } => sample_hg(g, w_in, [u, v]),
            LawKind::Surface { n, .. } => sample_cosine(n, [u, v]),
        };
        let (f, pdf) = self.eval_law(dir);
        Scattered {
            dir,
            f,
            pdf,
            pdf_all: pdf + self.glow_part(dir),
        }
    }

    /// Draw a direction from the glow about the light (two uniform numbers).
    #[inline]
    pub fn sample_glow_at(&self, [u, v]: [f64; 2]) -> Scattered {
        let dir = sample_glow(self.w_l, [u, v]);
        let (f, law_pdf) = self.eval_law(dir);
        let pdf = glow_pdf(self.w_l, dir);
        Scattered {
            dir,
            f,
            pdf,
            pdf_all: law_pdf + self.glow * pdf,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Continuing along the law's directions with weight `f / p_law`
    /// integrates the law (importance sampling is unbiased), and gathering
    /// along one law and one glow direction with the balance-heuristic
    /// weight `f / (p_law + p_glow)` integrates it too: for `h = 1` the
    /// law's normalisation, for `h = cos to an axis` its mean cosine.
    #[test]
    fn law_and_balance_heuristic_weights_integrate_the_scattering_laws() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let w_in = Vec3::new(0.0, 0.6, -0.8);
        let w_l = Vec3::new(0.3, -0.2, 0.9).normalized();
        let g = 0.7;
        let n = 400_000;
        let check =
            |law: ScatterLaw, axis: Vec3, norm: f64, mean_cos: f64, rng: &mut ChaCha8Rng| {
                let (mut c0, mut c1, mut m0, mut m1) = (0.0, 0.0, 0.0, 0.0);
                for _ in 0..n {
                    let s = law.sample(rng);
                    c0 += s.weight();
                    c1 += s.weight() * s.dir.dot(axis);
                    let t = law.sample_glow_at(rng.gen());
                    m0 += s.gather_weight() + t.gather_weight();
                    m1 += s.gather_weight() * s.dir.dot(axis) + t.gather_weight() * t.dir.dot(axis);
                }
                for (what, v0, v1) in [("law", c0, c1), ("balance", m0, m1)] {
                    let (v0, v1) = (v0 / n as f64 / norm, v1 / n as f64 / norm);
                    assert!((v0 - 1.0).abs() < 0.01, "{what}: normalisation {v0}");
                    assert!((v1 - mean_cos).abs() < 0.01, "{what}: mean cosine {v1}");
                }
            };
        let hg = ScatterLaw {
            kind: LawKind::Medium { g, w_in },
            w_l,
            glow: 1.0,
        };
        check(hg, w_in, 1.0, g, &mut rng);
        // int cos/pi dw = 1 over the hemisphere, int cos^2/pi dw = 2/3
        let lambert = ScatterLaw {
            kind: LawKind::Surface {
                n: Vec3::Z,
                rho: 0.8,
            },
            w_l,
            glow: 1.0,
        };
        check(lambert, Vec3::Z, 0.8, 2.0 / 3.0, &mut rng);
    }

    #[test]
    fn glow_density_integrates_to_one_and_matches_its_samples() {
        let w_l = Vec3::new(0.2, 0.1, -0.97).normalized();
        // Integrate the density over the sphere in delta, phi.
        let m = 20_000;
        let mut total = 0.0;
        for k in 0..m {
            let delta = PI * (k as f64 + 0.5) / m as f64;
            let dir = around(w_l, delta.cos(), 0.3);
            total += glow_pdf(w_l, dir) * 2.0 * PI * delta.sin() * PI / m as f64;
        }
        assert!((total - 1.0).abs() < 2e-3, "{total}");
        // the early-out threshold lies just below the cone's cosine
        assert!(COS_GLOW_HALF_ANGLE <= GLOW_HALF_ANGLE_RAD.cos());
        assert!(COS_GLOW_HALF_ANGLE > GLOW_HALF_ANGLE_RAD.cos() - 1e-9);
        // Samples: delta uniform on [0, delta_max] has mean delta_max / 2.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 100_000;
        let mean: f64 = (0..n)
            .map(|_| sample_glow(w_l, rng.gen()).dot(w_l).clamp(-1.0, 1.0).acos())
            .sum::<f64>()
            / n as f64;
        assert!((mean - GLOW_HALF_ANGLE_RAD / 2.0).abs() < 0.002, "{mean}");
    }

    #[test]
    fn free_flight_has_mean_one_over_beta() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = 200_000;
        let mean: f64 = (0..n).map(|_| free_flight(4.0, &mut rng)).sum::<f64>() / n as f64;
        assert!((mean - 0.25).abs() < 0.003, "{mean}");
        assert_eq!(free_flight(0.0, &mut rng), f64::INFINITY);
    }
}
