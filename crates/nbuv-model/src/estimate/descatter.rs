//! Descattering of one frame (paper, "Least Noisy Descattered
//! Reflectivity"): per pixel
//!
//! `rho_hat = (I - B) / E`, `sigma^2 = (rho_bar E + B + sigma_RN^2) / E^2`,
//!
//! with `I` the measured image, `B` the backscatter and `E` the signal per
//! unit albedo (all e-), `rho_bar` the operating-point albedo. Saturated
//! pixels and pixels without signal (nothing seen, or `E` below
//! [`DescatterOptions::min_signal_e`]) are masked: `valid = false`,
//! `rho_hat = 0`, `variance = +inf` (inverse-variance weight 0). No output
//! is ever NaN.
//!
//! The paper's numerical conditioning for real frames ([`Conditioning`],
//! off by default) replaces `E` by
//! `E~ = ((E * h_E)(1 - w) + (I * h_I) w) * h_T`, Gaussian kernels `h`,
//! `w = 1` where `rho_hat > 1`.

use super::{check_len, EstimateError};

/// Gaussian kernel widths of the numerical conditioning, pixels (standard
/// deviations; 0 disables a kernel).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Conditioning {
    /// Smoothing of the modelled signal E, px.
    pub sigma_e_px: f64,
    /// Smoothing of the image I used where `rho_hat > 1`, px.
    pub sigma_i_px: f64,
    /// Final smoothing of the blend, px.
    pub sigma_t_px: f64,
}

impl Default for Conditioning {
    fn default() -> Self {
        Conditioning {
            sigma_e_px: 1.0,
            sigma_i_px: 2.0,
            sigma_t_px: 1.0,
        }
    }
}

/// Options of [`descatter`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DescatterOptions {
    /// Operating-point albedo rho_bar used in the variance, in (0, 1].
    pub rho_bar: f64,
    /// Read noise sigma_RN, e- RMS.
    pub read_noise_e: f64,
    /// Pixels whose signal E (e- per unit albedo) is at or below this are
    /// unlit and masked. Default 1e-3 e-.
    pub min_signal_e: f64,
    /// The paper's numerical conditioning (for real frames); `None`: off.
    pub conditioning: Option<Conditioning>,
}

impl DescatterOptions {
    /// Options for a sensor with read noise `read_noise_e` at operating
    /// point `rho_bar`, no conditioning.
    pub fn new(rho_bar: f64, read_noise_e: f64) -> Self {
        DescatterOptions {
            rho_bar,
            read_noise_e,
            min_signal_e: 1e-3,
            conditioning: None,
        }
    }

    fn validate(&self) -> Result<(), EstimateError> {
        let bad = |name, value, message| {
            Err(EstimateError::BadParameter {
                name,
                value,
                message,
            })
        };
        if !(self.rho_bar.is_finite() && self.rho_bar > 0.0 && self.rho_bar <= 1.0) {
            return bad("rho_bar", self.rho_bar, "must be in (0, 1]");
        }
        if !(self.read_noise_e.is_finite() && self.read_noise_e >= 0.0) {
            return bad("read_noise_e", self.read_noise_e, "must be >= 0");
        }
        if !(self.min_signal_e.is_finite() && self.min_signal_e >= 0.0) {
            return bad("min_signal_e", self.min_signal_e, "must be >= 0");
        }
        if let Some(c) = self.conditioning {
            for (name, v) in [
                ("conditioning.sigma_e_px", c.sigma_e_px),
                ("conditioning.sigma_i_px", c.sigma_i_px),
                ("conditioning.sigma_t_px", c.sigma_t_px),
            ] {
                if !(v.is_finite() && (0.0..=64.0).contains(&v)) {
                    return bad(name, v, "must be in [0, 64] pixels");
                }
            }
        }
        Ok(())
    }
}

/// A descattered frame, row-major `width` x `height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Descattered {
    pub width: usize,
    pub height: usize,
    /// Descattered albedo `(I - B) / E` (0 where not valid).
    pub rho_hat: Vec<f32>,
    /// Its modelled variance `(rho_bar E + B + sigma_RN^2) / E^2`
    /// (+inf where not valid).
    pub variance: Vec<f32>,
    /// False for saturated, unlit or unseen pixels.
    pub valid: Vec<bool>,
    /// The part of `variance` from the image model's own error (0 where
    /// none is counted). It is shared by the pixels of a face in one view,
    /// so it does not average down over them as the noise does
    /// ([`super::ViewQuality::from_frame`]).
    pub model_variance: Vec<f32>,
}

/// Per-pixel variance of the descattered albedo for signal `e` and
/// backscatter `b` (e-), `(rho_bar e + b + rn^2) / e^2`.
#[inline]
pub fn pixel_variance(rho_bar: f64, read_noise_e: f64, e: f64, b: f64) -> f64 {
    (rho_bar * e + b.max(0.0) + read_noise_e * read_noise_e) / (e * e)
}

/// Descatter one frame. `image_e`: measured image, e-; `backscatter_e` and
/// `signal_e`: the model's B and E for the frame's view (e-, e- per unit
/// albedo); `saturated`: pixels at the full well.
pub fn descatter(
    width: usize,
    height: usize,
    image_e: &[f32],
    backscatter_e: &[f64],
    signal_e: &[f64],
    saturated: &[bool],
    opts: &DescatterOptions,
) -> Result<Descattered, EstimateError> {
    opts.validate()?;
    check_len("the image", image_e.len(), width, height)?;
    check_len("the backscatter B", backscatter_e.len(), width, height)?;
    check_len("the signal E", signal_e.len(), width, height)?;
    check_len("the saturation mask", saturated.len(), width, height)?;
    let n = width * height;
    let usable = |k: usize| {
        let (e, b, i) = (signal_e[k], backscatter_e[k], image_e[k] as f64);
        !saturated[k] && e.is_finite() && b.is_finite() && i.is_finite() && e > opts.min_signal_e
    };
    let mask: Vec<bool> = (0..n).map(usable).collect();
    let signal: Vec<f64> = match opts.conditioning {
        None => signal_e.to_vec(),
        Some(c) => condition_signal(width, height, image_e, backscatter_e, signal_e, &mask, c),
    };
    let mut rho_hat = vec![0f32; n];
    let mut variance = vec![f32::INFINITY; n];
    let mut valid = vec![false; n];
    for k in 0..n {
        let e = signal[k];
        if !(mask[k] && e.is_finite() && e > opts.min_signal_e) {
            continue;
        }
        let b = backscatter_e[k];
        let r = (image_e[k] as f64 - b) / e;
        let v = pixel_variance(opts.rho_bar, opts.read_noise_e, e, b);
        if r.is_finite() && v.is_finite() && (v as f32).is_finite() {
            rho_hat[k] = r as f32;
            variance[k] = v as f32;
            valid[k] = true;
        }
    }
    Ok(Descattered {
        width,
        height,
        rho_hat,
        variance,
        valid,
        model_variance: vec![0.0; n],
    })
}

/// The paper's conditioned signal `E~` over the usable pixels.
fn condition_signal(
    width: usize,
    height: usize,
    image_e: &[f32],
    backscatter_e: &[f64],
    signal_e: &[f64],
    mask: &[bool],
    c: Conditioning,
) -> Vec<f64> {
    let n = width * height;
    let e_s = masked_blur(width, height, signal_e, mask, c.sigma_e_px);
    let img: Vec<f64> = image_e.iter().map(|&v| v as f64).collect();
    let i_s = masked_blur(width, height, &img, mask, c.sigma_i_px);
    let blend: Vec<f64> = (0..n)
        .map(|k| {
            if !mask[k] {
                return signal_e[k];
            }
            let rho = (img[k] - backscatter_e[k]) / signal_e[k];
            if rho > 1.0 {
                i_s[k]
            } else {
                e_s[k]
            }
        })
        .collect();
    masked_blur(width, height, &blend, mask, c.sigma_t_px)
}

/// Normalised Gaussian convolution restricted to `mask` (pixels outside it
/// neither contribute nor change). Separable, truncated at 3 sigma.
pub fn masked_blur(
    width: usize,
    height: usize,
    data: &[f64],
    mask: &[bool],
    sigma_px: f64,
) -> Vec<f64> {
    if sigma_px <= 0.0 {
        return data.to_vec();
    }
    let r = (3.0 * sigma_px).ceil() as isize;
    let kernel: Vec<f64> = (-r..=r)
        .map(|d| (-(d * d) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let pass = |src: &[f64], wsrc: &[f64], horizontal: bool| -> (Vec<f64>, Vec<f64>) {
        let mut out = vec![0.0; width * height];
        let mut wout = vec![0.0; width * height];
        for y in 0..height {
            for x in 0..width {
                let (mut s, mut w) = (0.0, 0.0);
                for (ki, kv) in kernel.iter().enumerate() {
                    let d = ki as isize - r;
                    let (xx, yy) = if horizontal {
                        (x as isize + d, y as isize)
                    } else {
                        (x as isize, y as isize + d)
                    };
                    if xx < 0 || yy < 0 || xx >= width as isize || yy >= height as isize {
                        continue;
                    }
                    let k = yy as usize * width + xx as usize;
                    s += kv * src[k];
                    w += kv * wsrc[k];
                }
                out[y * width + x] = s;
                wout[y * width + x] = w;
            }
        }
        (out, wout)
    };
    let w0: Vec<f64> = mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
    let d0: Vec<f64> = data
        .iter()
        .zip(mask)
        .map(|(&v, &m)| if m { v } else { 0.0 })
        .collect();
    let (d1, w1) = pass(&d0, &w0, true);
    let (d2, w2) = pass(&d1, &w1, false);
    (0..width * height)
        .map(|k| {
            if mask[k] && w2[k] > 0.0 {
                d2[k] / w2[k]
            } else {
                data[k]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::Sensor;

    #[test]
    fn noise_free_frame_recovers_albedo_exactly() {
        let (w, h) = (4, 3);
        let e: Vec<f64> = (0..12).map(|k| 1000.0 + 100.0 * k as f64).collect();
        let b: Vec<f64> = (0..12).map(|k| 50.0 * k as f64).collect();
        let rho: Vec<f64> = (0..12).map(|k| 0.1 + 0.05 * k as f64).collect();
        let img: Vec<f32> = (0..12).map(|k| (rho[k] * e[k] + b[k]) as f32).collect();
        let d = descatter(
            w,
            h,
            &img,
            &b,
            &e,
            &[false; 12],
            &DescatterOptions::new(0.5, 13.1),
        )
        .unwrap();
        for k in 0..12 {
            assert!(d.valid[k]);
            assert!((d.rho_hat[k] as f64 - rho[k]).abs() < 1e-5);
            // independent: (0.5 E + B + 13.1^2) / E^2
            let v = (0.5 * e[k] + b[k] + 171.61) / (e[k] * e[k]);
            assert!((d.variance[k] as f64 / v - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn masked_pixels_never_nan() {
        let img = [f32::NAN, 100.0, 24000.0, 5.0, 7.0];
        let b = [0.0, 10.0, 10.0, f64::NAN, 0.0];
        let e = [100.0, 0.0, 100.0, 100.0, 1e-9];
        let sat = [false, false, true, false, false];
        let d = descatter(5, 1, &img, &b, &e, &sat, &DescatterOptions::new(0.5, 13.1)).unwrap();
        assert_eq!(d.valid, vec![false; 5]);
        assert!(d.rho_hat.iter().all(|v| *v == 0.0));
        assert!(d.variance.iter().all(|v| v.is_infinite() && *v > 0.0));
    }

    #[test]
    fn size_mismatch_is_an_error_naming_the_buffer() {
        let err = descatter(
            2,
            2,
            &[0.0; 4],
            &[0.0; 3],
            &[1.0; 4],
            &[false; 4],
            &DescatterOptions::new(0.5, 1.0),
        )
        .unwrap_err();
        assert!(err.to_string().contains("backscatter"), "{err}");
        let err = descatter(
            1,
            1,
            &[0.0],
            &[0.0],
            &[1.0],
            &[false],
            &DescatterOptions::new(1.5, 1.0),
        )
        .unwrap_err();
        assert!(err.to_string().contains("rho_bar"), "{err}");
    }

    /// The modelled variance at rho_bar = rho matches the scatter of rho_hat
    /// over many noisy exposures of the same pixel.
    #[test]
    fn variance_matches_monte_carlo_scatter() {
        let sensor = Sensor::default();
        let (e, b, rho) = (3000.0, 1500.0, 0.4);
        let n = 40_000;
        let clean = vec![rho * e + b; n];
        let x = sensor.expose(&clean, 200, 11);
        let d = descatter(
            200,
            n / 200,
            &x.electrons,
            &vec![b; n],
            &vec![e; n],
            &x.saturated,
            &DescatterOptions::new(rho, sensor.read_noise_e),
        )
        .unwrap();
        let m = d.rho_hat.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let var = d
            .rho_hat
            .iter()
            .map(|&v| (v as f64 - m).powi(2))
            .sum::<f64>()
            / (n - 1) as f64;
        let model = (rho * e + b + 13.1f64.powi(2)) / (e * e);
        assert!((m - rho).abs() < 3e-3, "mean {m}");
        assert!((var / model - 1.0).abs() < 0.03, "var {var} model {model}");
    }

    #[test]
    fn conditioning_caps_albedo_where_the_model_is_too_dark() {
        // A model that underestimates E by 3x in one region: rho_hat > 1 there.
        let (w, h) = (20, 10);
        let n = w * h;
        let true_e = 2000.0;
        let e: Vec<f64> = (0..n)
            .map(|k| if k % w < 10 { true_e } else { true_e / 3.0 })
            .collect();
        let img: Vec<f32> = (0..n).map(|_| (0.6 * true_e) as f32).collect();
        let b = vec![0.0; n];
        let plain = descatter(
            w,
            h,
            &img,
            &b,
            &e,
            &vec![false; n],
            &DescatterOptions::new(0.5, 13.1),
        )
        .unwrap();
        assert!(plain.rho_hat[15] > 1.5);
        let mut opts = DescatterOptions::new(0.5, 13.1);
        opts.conditioning = Some(Conditioning::default());
        let c = descatter(w, h, &img, &b, &e, &vec![false; n], &opts).unwrap();
        // deep inside the bad region E~ is the image itself: rho_hat <= 1
        assert!(
            c.rho_hat[5 * w + 17] <= 1.0 + 1e-6,
            "{}",
            c.rho_hat[5 * w + 17]
        );
        // deep inside the good region nothing changes
        assert!((c.rho_hat[5 * w + 2] - 0.6).abs() < 1e-4);
        assert!(c.rho_hat.iter().chain(&c.variance).all(|v| !v.is_nan()));
    }
}
