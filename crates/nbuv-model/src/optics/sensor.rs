//! The sensor: photon (Poisson) and read (Gaussian) noise, gain, black
//! level, quantisation and full-well clipping.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

/// Sensor parameters. Defaults are the paper's simulation (Canon 60D data).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sensor {
    /// Read noise, e- RMS. Default 13.1.
    pub read_noise_e: f64,
    /// Full-well capacity, e-. Default 24 000.
    pub full_well_e: f64,
    /// Conversion gain K, e- per DN. Default 1.
    pub gain_e_per_dn: f64,
    /// Black level (offset), DN. Default 0.
    pub black_level_dn: f64,
    /// ADC bit depth. Default 16.
    pub bit_depth: u32,
}

impl Default for Sensor {
    fn default() -> Self {
        Sensor {
            read_noise_e: 13.1,
            full_well_e: 24_000.0,
            gain_e_per_dn: 1.0,
            black_level_dn: 0.0,
            bit_depth: 16,
        }
    }
}

/// A noisy exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct Exposure {
    /// Raw counts, DN (black level included).
    pub dn: Vec<u16>,
    /// Measured signal in e-: `(dn - black) * gain`.
    pub electrons: Vec<f32>,
    /// Pixels at or above the full well (or the ADC maximum): no information.
    pub saturated: Vec<bool>,
}

impl Sensor {
    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        use crate::limits::{positive, within};
        use crate::limits::{FULL_WELL_MAX_E, GAIN_MAX_E_PER_DN, READ_NOISE_MAX_E};
        within(self.read_noise_e, 0.0, READ_NOISE_MAX_E)
            .map_err(|m| format!("read_noise_e {m}"))?;
        positive(self.full_well_e, FULL_WELL_MAX_E).map_err(|m| format!("full_well_e {m}"))?;
        positive(self.gain_e_per_dn, GAIN_MAX_E_PER_DN)
            .map_err(|m| format!("gain_e_per_dn {m}"))?;
        if !(1..=16).contains(&self.bit_depth) {
            return Err(format!("bit_depth must be 1..=16, got {}", self.bit_depth));
        }
        let max_dn = ((1u32 << self.bit_depth) - 1) as f64;
        if !(self.black_level_dn.is_finite()
            && self.black_level_dn >= 0.0
            && self.black_level_dn < max_dn)
        {
            return Err(format!(
                "black_level_dn must be in [0, {max_dn}), got {}",
                self.black_level_dn
            ));
        }
        Ok(())
    }

    /// Noise variance of a pixel with expected signal `mean_e`, e-^2.
    pub fn variance_e2(&self, mean_e: f64) -> f64 {
        mean_e.max(0.0) + self.read_noise_e * self.read_noise_e
    }

    /// Expose a noise-free image (e- per pixel, row-major, `width` wide).
    /// The same `seed` gives the same image; each row draws from its own
    /// ChaCha8 stream, so the result does not depend on thread count.
    pub fn expose(&self, clean_e: &[f64], width: usize, seed: u64) -> Exposure {
        use rayon::prelude::*;
        let n = clean_e.len();
        let mut dn = vec![0u16; n];
        let mut saturated = vec![false; n];
        let max_dn = ((1u32 << self.bit_depth) - 1) as f64;
        let read = Normal::new(0.0, self.read_noise_e.max(0.0)).expect("finite read noise");
        dn.par_chunks_mut(width.max(1))
            .zip(saturated.par_chunks_mut(width.max(1)))
            .zip(clean_e.par_chunks(width.max(1)))
            .enumerate()
            .for_each(|(row, ((dn_row, sat_row), clean_row))| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(row as u64);
                for ((d, s), &mean) in dn_row.iter_mut().zip(sat_row.iter_mut()).zip(clean_row) {
                    let mean = if mean.is_finite() { mean.max(0.0) } else { 0.0 };
                    let photons = if mean > 0.0 {
                        Poisson::new(mean)
                            .map(|p| p.sample(&mut rng))
                            .unwrap_or(mean)
                    } else {
                        0.0
                    };
                    let mut e = photons + read.sample(&mut rng);
                    let mut sat = false;
                    if photons >= self.full_well_e {
                        e = self.full_well_e;
                        sat = true;
                    }
                    let v = (e / self.gain_e_per_dn + self.black_level_dn).round();
                    if v >= max_dn {
                        sat = true;
                    }
                    *d = v.clamp(0.0, max_dn) as u16;
                    *s = sat;
                }
            });
        let electrons = dn
            .iter()
            .map(|&d| ((d as f64 - self.black_level_dn) * self.gain_e_per_dn) as f32)
            .collect();
        Exposure {
            dn,
            electrons,
            saturated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_image_other_seed_differs() {
        let s = Sensor::default();
        let clean: Vec<f64> = (0..5000).map(|i| 100.0 + i as f64).collect();
        let a = s.expose(&clean, 100, 7);
        let b = s.expose(&clean, 100, 7);
        let c = s.expose(&clean, 100, 8);
        assert_eq!(a, b);
        assert_ne!(a.dn, c.dn);
    }

    #[test]
    fn noise_statistics_match_photon_plus_read() {
        let s = Sensor {
            gain_e_per_dn: 0.25,
            black_level_dn: 100.0,
            ..Sensor::default()
        };
        let mean = 2000.0;
        let clean = vec![mean; 200_000];
        let e = s.expose(&clean, 1000, 1);
        let n = e.electrons.len() as f64;
        let m: f64 = e.electrons.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var: f64 = e
            .electrons
            .iter()
            .map(|&v| (v as f64 - m).powi(2))
            .sum::<f64>()
            / (n - 1.0);
        // quantisation adds gain^2/12
        let expect = s.variance_e2(mean) + s.gain_e_per_dn.powi(2) / 12.0;
        assert!((m - mean).abs() < 0.5, "mean {m}");
        assert!(
            (var - expect).abs() < 0.02 * expect,
            "var {var} vs {expect}"
        );
    }

    #[test]
    fn full_well_clips_and_flags() {
        let s = Sensor::default();
        let e = s.expose(&[30_000.0, 100.0], 2, 3);
        assert!(e.saturated[0] && !e.saturated[1]);
        assert_eq!(e.electrons[0], 24_000.0);
    }
}
