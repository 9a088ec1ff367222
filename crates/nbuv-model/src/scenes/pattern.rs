//! A deterministic procedural albedo with fine detail: a smooth background,
//! bands of stripes (periods of a few mm to 2 cm), round spots (radius 5 to
//! 10 mm) and one dark rectangular patch, all inside [0.05, 0.95]. It is
//! the ground truth against which a fused albedo is scored, so it has
//! detail at every scale the planner and the fusion care about.
//!
//! The pattern is a function of two surface coordinates `(u, v)` in metres;
//! floors use world `(x, y)`; vertical faces use a horizontal coordinate and
//! `z` (see the `cube` scene). No random numbers are drawn at run time:
//! spots come from a fixed hash of their lattice cell and the seed.

use std::f64::consts::TAU;
use std::sync::Arc;

use crate::geometry::surface::Albedo;
use crate::math::Vec3;

/// Parameters of the procedural albedo. [`PatternSpec::with_patch`] gives
/// the defaults the built-in scenes use.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PatternSpec {
    /// Name reported with the albedo.
    pub name: String,
    /// Mean albedo of the background.
    pub base: f64,
    /// Amplitude of the smooth background variation (wavelengths 0.2-0.3 m).
    pub base_variation: f64,
    /// Stripe periods, m, one per stripe band, cycled.
    pub stripe_periods_m: Vec<f64>,
    /// Half the peak-to-peak albedo swing of the stripes.
    pub stripe_amplitude: f64,
    /// Width of a stripe band along `v`, m.
    pub band_width_m: f64,
    /// Distance between the starts of consecutive stripe bands along `v`, m.
    pub band_pitch_m: f64,
    /// Side of the square lattice cells that hold at most one spot each, m.
    pub spot_cell_m: f64,
    /// Smallest and largest spot radius, m (at most half a cell).
    pub spot_radius_m: (f64, f64),
    /// Fraction of lattice cells holding a spot.
    pub spot_fraction: f64,
    /// Albedo of dark and of bright spots (half of the spots each, on average).
    pub spot_albedo: (f64, f64),
    /// The dark rectangle `[u_min, v_min, u_max, v_max]`, m.
    pub dark_patch_m: [f64; 4],
    /// Albedo inside the dark rectangle.
    pub dark_albedo: f64,
    /// Seed of the spot layout.
    pub seed: u64,
}

/// Lowest and highest albedo the pattern ever returns.
pub const ALBEDO_RANGE: (f64, f64) = (0.05, 0.95);

impl PatternSpec {
    /// The built-in scenes' pattern with the dark rectangle at `dark_patch_m`
    /// (`[u_min, v_min, u_max, v_max]`, m) and spots laid out by `seed`.
    pub fn with_patch(name: &str, dark_patch_m: [f64; 4], seed: u64) -> Self {
        PatternSpec {
            name: name.to_string(),
            base: 0.5,
            base_variation: 0.08,
            stripe_periods_m: vec![0.004, 0.006, 0.010, 0.014, 0.020],
            stripe_amplitude: 0.2,
            band_width_m: 0.05,
            band_pitch_m: 0.13,
            spot_cell_m: 0.035,
            spot_radius_m: (0.005, 0.010),
            spot_fraction: 0.6,
            spot_albedo: (0.22, 0.88),
            dark_patch_m,
            dark_albedo: 0.10,
            seed,
        }
    }

    /// The albedo at surface coordinates `(u_m, v_m)`, in [`ALBEDO_RANGE`].
    pub fn value(&self, u_m: f64, v_m: f64) -> f64 {
        let [pu0, pv0, pu1, pv1] = self.dark_patch_m;
        if (pu0..=pu1).contains(&u_m) && (pv0..=pv1).contains(&v_m) {
            return self.dark_albedo.clamp(ALBEDO_RANGE.0, ALBEDO_RANGE.1);
        }
        let a = match self.spot_at(u_m, v_m) {
            Some(spot) => spot,
            None => {
                let smooth = self.base
                    + self.base_variation
                        * (TAU * u_m / 0.29 + 0.7).sin()
                        * (TAU * v_m / 0.21 + 0.3).cos();
                smooth + self.stripes(u_m, v_m)
            }
        };
        a.clamp(ALBEDO_RANGE.0, ALBEDO_RANGE.1)
    }

    /// Stripe term: zero outside the bands; inside band `b` a smoothed
    /// square wave of period `stripe_periods_m[b % len]` whose direction
    /// turns by 45 degrees from band to band.
    fn stripes(&self, u: f64, v: f64) -> f64 {
        if self.stripe_periods_m.is_empty() || self.band_pitch_m <= 0.0 {
            return 0.0;
        }
        let band = (v / self.band_pitch_m).floor();
        if v - band * self.band_pitch_m >= self.band_width_m {
            return 0.0;
        }
        let b = band as i64;
        let period =
            self.stripe_periods_m[b.rem_euclid(self.stripe_periods_m.len() as i64) as usize];
        let angle = std::f64::consts::FRAC_PI_4 * b.rem_euclid(4) as f64;
        let w = u * angle.cos() + v * angle.sin();
        const SHARPNESS: f64 = 3.0;
        self.stripe_amplitude * (SHARPNESS * (TAU * w / period).sin()).tanh() / SHARPNESS.tanh()
    }

    /// The spot covering `(u, v)`, if any: each lattice cell holds at most
    /// one disc lying wholly inside the cell, so only one cell is checked.
    fn spot_at(&self, u: f64, v: f64) -> Option<f64> {
        let c = self.spot_cell_m;
        if c <= 0.0 || self.spot_fraction <= 0.0 {
            return None;
        }
        let (i, j) = ((u / c).floor(), (v / c).floor());
        let mut h = hash3(self.seed, i as i64, j as i64);
        let mut next = || {
            h = splitmix64(h);
            (h >> 11) as f64 / (1u64 << 53) as f64
        };
        if next() >= self.spot_fraction {
            return None;
        }
        let (r0, r1) = self.spot_radius_m;
        let r = (r0 + (r1 - r0) * next()).min(0.5 * c);
        let cu = i * c + r + (c - 2.0 * r) * next();
        let cv = j * c + r + (c - 2.0 * r) * next();
        let bright = next() < 0.5;
        let (du, dv) = (u - cu, v - cv);
        (du * du + dv * dv <= r * r).then_some(if bright {
            self.spot_albedo.1
        } else {
            self.spot_albedo.0
        })
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn hash3(seed: u64, i: i64, j: i64) -> u64 {
    splitmix64(splitmix64(splitmix64(seed) ^ i as u64) ^ (j as u64).rotate_left(32))
}

/// The pattern as a procedural albedo over world `(x, y)` (for floors and
/// heightfields; `z` is ignored).
pub fn albedo_pattern(spec: &PatternSpec) -> Albedo {
    let s = spec.clone();
    Albedo::Procedural {
        name: spec.name.clone(),
        f: Arc::new(move |p: Vec3| s.value(p.x, p.y)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> PatternSpec {
        PatternSpec::with_patch("t", [0.10, 0.20, 0.16, 0.25], 7)
    }

    #[test]
    fn dark_patch_is_exactly_where_asked() {
        let s = spec();
        for (u, v) in [(0.10, 0.20), (0.13, 0.22), (0.16, 0.25), (0.1001, 0.2499)] {
            assert_eq!(s.value(u, v), 0.10, "({u}, {v})");
        }
        // Nothing else in the pattern goes below 0.2 (darkest: dark spots 0.22,
        // background 0.5 - 0.08 - 0.2 = 0.22).
        for k in 0..20_000 {
            let (u, v) = (
                -0.5 + (k % 200) as f64 * 0.005,
                -0.5 + (k / 200) as f64 * 0.005,
            );
            let inside = (0.10..=0.16).contains(&u) && (0.20..=0.25).contains(&v);
            if !inside {
                assert!(s.value(u, v) >= 0.2 - 1e-12, "({u}, {v}) {}", s.value(u, v));
            }
        }
    }

    #[test]
    fn values_stay_in_range_and_repeat() {
        let s = spec();
        let t = spec();
        for k in 0..40_000 {
            let (u, v) = (
                -1.0 + (k % 200) as f64 * 0.0101,
                -1.0 + (k / 200) as f64 * 0.0099,
            );
            let a = s.value(u, v);
            assert!((0.05..=0.95).contains(&a), "({u}, {v}) {a}");
            assert_eq!(a, t.value(u, v), "deterministic");
        }
    }

    #[test]
    fn stripes_have_the_band_period() {
        // Spots and background switched off: pure stripes, band 0 (v in
        // [0, 0.05)) runs along u with period 4 mm, so a(u) = a(u + 4 mm) and
        // a(u + 2 mm) mirrors a(u) around the mean.
        let mut s = spec();
        s.spot_fraction = 0.0;
        s.base_variation = 0.0;
        s.dark_patch_m = [9.0, 9.0, 9.0, 9.0];
        for k in 0..50 {
            let u = 0.0123 + k as f64 * 0.0007;
            let a = s.value(u, 0.01);
            assert!((a - s.value(u + 0.004, 0.01)).abs() < 1e-9);
            assert!((a - 0.5 + (s.value(u + 0.002, 0.01) - 0.5)).abs() < 1e-9);
        }
        // Peak of the smoothed square wave at a quarter period: 0.5 + 0.2.
        assert!((s.value(0.001, 0.01) - 0.7).abs() < 1e-12);
        // Between bands (v in [0.05, 0.13)) there are no stripes.
        assert_eq!(s.value(0.001, 0.08), 0.5);
        // Band 1 (v in [0.13, 0.18)) runs at 45 degrees with period 6 mm:
        // constant along (1, -1).
        let a = s.value(0.02, 0.15);
        assert!((a - s.value(0.023, 0.147)).abs() < 1e-9);
    }

    #[test]
    fn spots_are_round_with_the_given_radii() {
        // Background switched off: everything not 0.5 is a spot.
        let mut s = spec();
        s.base_variation = 0.0;
        s.stripe_periods_m.clear();
        s.dark_patch_m = [9.0, 9.0, 9.0, 9.0];
        let step = 0.0005;
        let (mut spots, mut cells) = (0, 0);
        for ci in 0..10 {
            for cj in 0..10 {
                cells += 1;
                let (mut n, mut su, mut sv, mut val) = (0usize, 0.0, 0.0, 0.5);
                for a in 0..70 {
                    for b in 0..70 {
                        let u = ci as f64 * 0.035 + (a as f64 + 0.5) * step;
                        let v = cj as f64 * 0.035 + (b as f64 + 0.5) * step;
                        let x = s.value(u, v);
                        if x != 0.5 {
                            assert!(x == 0.22 || x == 0.88, "{x}");
                            n += 1;
                            su += u;
                            sv += v;
                            val = x;
                        }
                    }
                }
                if n == 0 {
                    continue;
                }
                spots += 1;
                let r = (n as f64 * step * step / std::f64::consts::PI).sqrt();
                assert!((0.0048..=0.0102).contains(&r), "radius {r}");
                // Round: every sampled point of that value lies within r of the centroid.
                let (cu, cv) = (su / n as f64, sv / n as f64);
                for a in 0..70 {
                    for b in 0..70 {
                        let u = ci as f64 * 0.035 + (a as f64 + 0.5) * step;
                        let v = cj as f64 * 0.035 + (b as f64 + 0.5) * step;
                        if s.value(u, v) == val {
                            let d = ((u - cu).powi(2) + (v - cv).powi(2)).sqrt();
                            assert!(d <= r + 2.0 * step, "d {d} r {r}");
                        }
                    }
                }
            }
        }
        // spot_fraction 0.6 of 100 cells: a binomial(100, 0.6) count.
        assert!((40..=80).contains(&spots), "{spots} of {cells}");
    }

    #[test]
    fn albedo_uses_world_x_y() {
        let s = spec();
        let a = albedo_pattern(&s);
        let p = Vec3::new(0.013, -0.21, 0.4);
        assert_eq!(a.at(p, 0), s.value(0.013, -0.21));
        assert_eq!(a.at(Vec3::new(0.13, 0.22, 0.0), 3), 0.10);
    }
}
