//! Photon transfer: the sensor's conversion gain K (e-/DN), read noise,
//! black level and full well from pairs of frames.
//!
//! Each pair is two frames of the same scene at the same exposure. The
//! frames are cut into tiles; per tile the mean signal (above black) is
//! the mean of the pair, and the temporal variance is half the variance of
//! their difference, which cancels fixed pattern and any non-uniform
//! illumination. Below saturation
//!
//! `var_DN = mean_DN / K + (sigma_RN / K)^2 + 1/12`
//!
//! (shot noise, read noise, quantisation), so a weighted line through the
//! tiles' (mean, variance) points gives K from its slope. The read noise
//! comes from dark pairs, where the line's intercept is measured directly
//! and precisely. The full well is where the variance stops growing: the
//! signal of the PTC's peak.

use serde::{Deserialize, Serialize};

use super::linalg::weighted_lstsq;
use super::{CalibrationError, Estimate};

/// Two frames of the same scene at the same exposure, DN (raw, or with a
/// black level already subtracted: the fit then reports what is left of it).
#[derive(Debug, Clone)]
pub struct FramePair {
    pub width: usize,
    pub a: Vec<f32>,
    pub b: Vec<f32>,
}

impl FramePair {
    /// A pair of raw 16-bit frames.
    pub fn from_raw(width: usize, a: &[u16], b: &[u16]) -> Self {
        FramePair {
            width,
            a: a.iter().map(|&v| v as f32).collect(),
            b: b.iter().map(|&v| v as f32).collect(),
        }
    }
}

/// How the photon transfer curve is measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PtcOptions {
    /// Tile side, pixels. Default 16.
    pub tile: usize,
    /// Values at or above this are saturated (tiles touching it are left
    /// out), DN. Default 65535.
    pub max_dn: f64,
    /// Points above this fraction of the PTC peak's signal are left out of
    /// the line fit (the curve bends before it breaks). Default 0.7.
    pub linear_fraction: f64,
}

impl Default for PtcOptions {
    fn default() -> Self {
        PtcOptions {
            tile: 16,
            max_dn: 65535.0,
            linear_fraction: 0.7,
        }
    }
}

/// One point of the photon transfer curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PtcPoint {
    /// Mean signal above black, DN.
    pub mean_dn: f64,
    /// Temporal variance, DN^2.
    pub variance_dn2: f64,
    /// Pixels in the tile.
    pub pixels: usize,
}

/// The measured sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorCalibration {
    /// Conversion gain K, e- per DN.
    pub gain_e_per_dn: Estimate,
    /// Read noise, e- RMS.
    pub read_noise_e: Estimate,
    /// Black level (offset), DN.
    pub black_level_dn: Estimate,
    /// Full-well capacity, e- (signal at the PTC's peak).
    pub full_well_e: f64,
    /// The curve's points (mean, variance per tile; dark tiles included).
    pub points: Vec<PtcPoint>,
    /// Points used for the line fit.
    pub points_fitted: usize,
    /// Reasons to distrust the numbers.
    pub warnings: Vec<String>,
}

fn check_pair(p: &FramePair, k: usize) -> Result<usize, CalibrationError> {
    if p.width == 0
        || p.a.len() != p.b.len()
        || !p.a.len().is_multiple_of(p.width)
        || p.a.is_empty()
    {
        return Err(CalibrationError::Input(format!(
            "pair {k}: frames of {} and {} values do not form images {} wide",
            p.a.len(),
            p.b.len(),
            p.width
        )));
    }
    Ok(p.a.len() / p.width)
}

/// Per-tile (mean, variance) of a pair; tiles touching `max_dn` are left out.
fn tile_stats(p: &FramePair, black: f64, opts: &PtcOptions) -> Vec<PtcPoint> {
    let h = p.a.len() / p.width;
    let t = opts.tile.max(2);
    let mut out = Vec::new();
    for ty in (0..h.saturating_sub(t - 1)).step_by(t) {
        for tx in (0..p.width.saturating_sub(t - 1)).step_by(t) {
            let (mut sum, mut dsum, mut d2sum) = (0.0, 0.0, 0.0);
            let mut saturated = false;
            for j in ty..ty + t {
                for i in tx..tx + t {
                    let k = j * p.width + i;
                    let (a, b) = (p.a[k], p.b[k]);
                    saturated |= a as f64 >= opts.max_dn || b as f64 >= opts.max_dn;
                    sum += a as f64 + b as f64;
                    let d = a as f64 - b as f64;
                    dsum += d;
                    d2sum += d * d;
                }
            }
            if saturated {
                continue;
            }
            let n = (t * t) as f64;
            let var_d = (d2sum - dsum * dsum / n) / (n - 1.0);
            out.push(PtcPoint {
                mean_dn: sum / (2.0 * n) - black,
                variance_dn2: 0.5 * var_d,
                pixels: t * t,
            });
        }
    }
    out
}

/// Measure the sensor from dark pairs (no light) and flat pairs at several
/// exposures (any smooth illumination works: the tiles are local).
pub fn photon_transfer(
    darks: &[FramePair],
    flats: &[FramePair],
    opts: &PtcOptions,
) -> Result<SensorCalibration, CalibrationError> {
    if darks.is_empty() {
        return Err(CalibrationError::Input(
            "no dark pairs (LED off): they give the black level and the read noise".into(),
        ));
    }
    if flats.len() < 2 {
        return Err(CalibrationError::Input(format!(
            "{} flat pairs: at least two exposure levels are needed",
            flats.len()
        )));
    }
    for (k, p) in darks.iter().chain(flats).enumerate() {
        check_pair(p, k)?;
    }
    let dark = DarkStats::measure(darks, opts)?;
    let points: Vec<PtcPoint> = flats
        .iter()
        .flat_map(|p| tile_stats(p, dark.black, opts))
        .collect();
    let mut warnings = Vec::new();
    if dark.zeros as f64 > 0.001 * dark.n as f64 {
        warnings.push(format!(
            "{:.1}% of the dark pixels read the lowest code: the black level clips the read noise, so \
             black level and read noise are biased; raise the camera's black level (offset)",
            100.0 * dark.zeros as f64 / dark.n as f64
        ));
    }
    let (peak, linear) = linear_part(&points, dark.var, opts)?;
    let line = LineFit::fit(&linear)?;
    let k = 1.0 / line.coef[1];
    let k_se = line.slope_se / (line.coef[1] * line.coef[1]);
    if line.red > 3.0 {
        warnings.push(format!(
            "the PTC points scatter {:.1} times more than photon statistics allow: \
             flicker, a moving scene, or exposure not repeatable",
            line.red.sqrt()
        ));
    }
    let read_noise = dark.read_noise_e(k, k_se, &mut warnings);
    // The line's intercept should agree with the dark variance.
    let icpt_se = (line.cov[0] * line.red).sqrt();
    if (line.coef[0] - dark.var).abs() > 5.0 * icpt_se.max(dark.var_se) + 1.0 {
        warnings.push(format!(
            "the PTC intercept ({:.1} DN^2) disagrees with the dark variance ({:.1} \
             DN^2): offset drift or a light leak in the dark frames",
            line.coef[0], dark.var
        ));
    }
    let black_level_dn = Estimate::new(dark.black, dark.black_sd / (dark.n as f64).sqrt());
    let mut all = dark.points;
    all.extend(points);
    Ok(SensorCalibration {
        gain_e_per_dn: Estimate::new(k, k_se),
        read_noise_e: read_noise,
        black_level_dn,
        full_well_e: peak.mean_dn * k,
        points: all,
        points_fitted: linear.len(),
        warnings,
    })
}

/// What the dark pairs give: the black level, the read noise's variance.
struct DarkStats {
    /// Mean of all dark pixels, DN, and their spread.
    black: f64,
    black_sd: f64,
    /// Dark pixels, and how many read the lowest code.
    n: usize,
    zeros: usize,
    /// Per-tile statistics.
    points: Vec<PtcPoint>,
    /// Temporal variance, all tiles pooled, DN^2, and its standard error.
    var: f64,
    var_se: f64,
}

impl DarkStats {
    fn measure(darks: &[FramePair], opts: &PtcOptions) -> Result<DarkStats, CalibrationError> {
        // Black level: mean of all dark pixels.
        let (mut s, mut s2, mut n) = (0.0, 0.0, 0usize);
        for p in darks {
            for &v in p.a.iter().chain(&p.b) {
                s += v as f64;
                s2 += (v as f64).powi(2);
                n += 1;
            }
        }
        let black = s / n as f64;
        // A black level too low clips the read noise: values pile up at the
        // smallest code.
        let lowest = darks
            .iter()
            .flat_map(|p| p.a.iter().chain(&p.b))
            .fold(f32::INFINITY, |m, &v| m.min(v));
        let zeros = darks
            .iter()
            .flat_map(|p| p.a.iter().chain(&p.b))
            .filter(|&&v| v <= lowest)
            .count();
        let black_sd = ((s2 / n as f64 - black * black).max(0.0)).sqrt();
        // Read noise: dark temporal variance, all tiles pooled.
        let points: Vec<PtcPoint> = darks
            .iter()
            .flat_map(|p| tile_stats(p, black, opts))
            .collect();
        if points.is_empty() {
            return Err(CalibrationError::NotEnoughData(
                "the dark frames are smaller than one tile".into(),
            ));
        }
        let dark_px: usize = points.iter().map(|p| p.pixels).sum();
        let var = points
            .iter()
            .map(|p| p.variance_dn2 * p.pixels as f64)
            .sum::<f64>()
            / dark_px as f64;
        Ok(DarkStats {
            black,
            black_sd,
            n,
            zeros,
            points,
            var,
            var_se: var * (2.0 / dark_px as f64).sqrt(),
        })
    }

    /// Read noise from the dark variance (minus quantisation), in e- at
    /// gain `k` (e-/DN, standard error `k_se`).
    fn read_noise_e(&self, k: f64, k_se: f64, warnings: &mut Vec<String>) -> Estimate {
        let rn_dn2 = self.var - 1.0 / 12.0;
        if rn_dn2 <= 0.0 {
            warnings.push("dark variance at the quantisation floor: read noise below 1 DN".into());
        }
        let rn_dn = rn_dn2.max(0.0).sqrt();
        let rn_e = rn_dn * k;
        // d(rn_e) = k d(rn_dn) + rn_dn dk; d(rn_dn) = d(var) / (2 rn_dn)
        let rn_se =
            ((k * self.var_se / (2.0 * rn_dn.max(1e-9))).powi(2) + (rn_dn * k_se).powi(2)).sqrt();
        Estimate::new(rn_e, rn_se)
    }
}

/// The curve's peak (the tile with the largest variance marks the onset of
/// saturation) and the flat tiles on its linear part.
fn linear_part(
    points: &[PtcPoint],
    dark_var: f64,
    opts: &PtcOptions,
) -> Result<(PtcPoint, Vec<PtcPoint>), CalibrationError> {
    let peak = points
        .iter()
        .max_by(|a, b| a.variance_dn2.total_cmp(&b.variance_dn2))
        .copied()
        .ok_or_else(|| CalibrationError::NotEnoughData("no unsaturated flat tiles".into()))?;
    if peak.mean_dn < 20.0 * dark_var.sqrt().max(1.0) {
        return Err(CalibrationError::NotEnoughData(format!(
            "the brightest flat tile is {:.1} DN above black, against {:.1} DN of read noise: \
             are the flats lit?",
            peak.mean_dn,
            dark_var.sqrt()
        )));
    }
    let linear: Vec<PtcPoint> = points
        .iter()
        .filter(|p| p.mean_dn > 0.0 && p.mean_dn <= opts.linear_fraction * peak.mean_dn)
        .copied()
        .collect();
    if linear.len() < 3 {
        return Err(CalibrationError::NotEnoughData(format!(
            "{} flat tiles on the linear part of the curve; take flats at lower exposures",
            linear.len()
        )));
    }
    Ok((peak, linear))
}

/// The line var = mean / K + c through the linear tiles.
struct LineFit {
    /// Intercept (DN^2) and slope (DN), and their covariance (row-major).
    coef: Vec<f64>,
    cov: Vec<f64>,
    /// The slope's standard error, scaled by the scatter.
    slope_se: f64,
    /// Reduced chi-square, at least 1.
    red: f64,
}

impl LineFit {
    /// Weighted by the variance of a sample variance, 2 var^2 / (n - 1),
    /// then refitted once with the fitted line's variance (less biased
    /// than the measured one).
    fn fit(linear: &[PtcPoint]) -> Result<LineFit, CalibrationError> {
        let x: Vec<Vec<f64>> = linear.iter().map(|p| vec![1.0, p.mean_dn]).collect();
        let y: Vec<f64> = linear.iter().map(|p| p.variance_dn2).collect();
        let mut w: Vec<f64> = linear
            .iter()
            .map(|p| (p.pixels as f64 - 1.0) / (2.0 * p.variance_dn2.max(1e-6).powi(2)))
            .collect();
        let (mut coef, mut cov) =
            weighted_lstsq(&x, &y, &w).ok_or_else(|| CalibrationError::Fit("PTC line".into()))?;
        for (wi, p) in w.iter_mut().zip(linear) {
            let v = (coef[0] + coef[1] * p.mean_dn).max(1e-6);
            *wi = (p.pixels as f64 - 1.0) / (2.0 * v * v);
        }
        if let Some((c2, v2)) = weighted_lstsq(&x, &y, &w) {
            coef = c2;
            cov = v2;
        }
        let slope = coef[1];
        if slope.is_nan() || slope <= 0.0 {
            return Err(CalibrationError::Fit(format!(
                "the variance does not grow with the signal (slope {slope:.3e} DN): are the flats lit?"
            )));
        }
        // Scatter about the line beyond what the weights expect inflates errors.
        let chi2: f64 = linear
            .iter()
            .zip(&w)
            .map(|(p, wi)| wi * (p.variance_dn2 - coef[0] - coef[1] * p.mean_dn).powi(2))
            .sum();
        let red = (chi2 / (linear.len() as f64 - 2.0)).max(1.0);
        Ok(LineFit {
            slope_se: (cov[3] * red).sqrt(),
            coef,
            cov,
            red,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::Sensor;

    /// A smooth, non-uniform illumination scaled to `level` e- at its peak.
    fn field(w: usize, h: usize, level: f64) -> Vec<f64> {
        (0..w * h)
            .map(|k| {
                let (x, y) = ((k % w) as f64 / w as f64, (k / w) as f64 / h as f64);
                level * (0.55 + 0.45 * (-((x - 0.4).powi(2) + (y - 0.5).powi(2)) * 3.0).exp())
            })
            .collect()
    }

    fn pair(s: &Sensor, clean: &[f64], w: usize, seed: u64) -> FramePair {
        FramePair {
            width: w,
            a: s.expose(clean, w, seed)
                .dn
                .iter()
                .map(|&v| v as f32)
                .collect(),
            b: s.expose(clean, w, seed + 1)
                .dn
                .iter()
                .map(|&v| v as f32)
                .collect(),
        }
    }

    fn measure(sensor: &Sensor) -> SensorCalibration {
        let (w, h) = (320, 240);
        let darks = vec![pair(sensor, &vec![0.0; w * h], w, 1)];
        let flats: Vec<FramePair> = [0.01, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9, 1.1, 1.4]
            .iter()
            .enumerate()
            .map(|(k, &f)| {
                pair(
                    sensor,
                    &field(w, h, f * sensor.full_well_e),
                    w,
                    10 + 2 * k as u64,
                )
            })
            .collect();
        photon_transfer(&darks, &flats, &PtcOptions::default()).unwrap()
    }

    #[test]
    fn recovers_gain_read_noise_and_black_level() {
        for sensor in [
            // a real camera keeps a black level so that read noise is not
            // clipped at 0 DN
            Sensor {
                black_level_dn: 100.0,
                ..Sensor::default()
            },
            Sensor {
                gain_e_per_dn: 2.5,
                read_noise_e: 6.0,
                black_level_dn: 512.0,
                full_well_e: 40_000.0,
                bit_depth: 14,
            },
            Sensor {
                gain_e_per_dn: 0.6,
                read_noise_e: 20.0,
                black_level_dn: 200.0,
                full_well_e: 20_000.0,
                bit_depth: 16,
            },
        ] {
            let c = measure(&sensor);
            let msg = format!(
                "{sensor:?}: K {} RN {} black {} FW {}",
                c.gain_e_per_dn, c.read_noise_e, c.black_level_dn, c.full_well_e
            );
            assert!(
                (c.gain_e_per_dn.value / sensor.gain_e_per_dn - 1.0).abs() < 0.03,
                "{msg}"
            );
            assert!(
                (c.read_noise_e.value / sensor.read_noise_e - 1.0).abs() < 0.05,
                "{msg}"
            );
            assert!(
                (c.black_level_dn.value - sensor.black_level_dn).abs() < 0.5,
                "{msg}"
            );
            assert!(c.gain_e_per_dn.covers(sensor.gain_e_per_dn, 4.0), "{msg}");
            // the peak of the curve lies at the full well, within the
            // spread of the exposure ladder
            assert!(
                (c.full_well_e / sensor.full_well_e - 1.0).abs() < 0.3,
                "{msg}"
            );
            assert!(c.warnings.is_empty(), "{msg}: {:?}", c.warnings);
        }
    }

    #[test]
    fn unlit_flats_and_bad_sizes_are_errors() {
        let s = Sensor::default();
        let (w, h) = (64, 48);
        let dark = pair(&s, &vec![0.0; w * h], w, 1);
        let e = photon_transfer(
            std::slice::from_ref(&dark),
            &[dark.clone(), dark.clone()],
            &PtcOptions::default(),
        );
        assert!(e.is_err());
        let mut bad = dark.clone();
        bad.b.pop();
        let e = photon_transfer(
            &[bad],
            &[dark.clone(), dark.clone()],
            &PtcOptions::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("pair 0"), "{e}");
        assert!(photon_transfer(&[], &[dark.clone(), dark], &PtcOptions::default()).is_err());
    }
}
