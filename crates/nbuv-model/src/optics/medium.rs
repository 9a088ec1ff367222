//! The scattering medium and the Henyey–Greenstein phase function.

use std::f64::consts::PI;

/// A homogeneous scattering medium.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Medium {
    /// Extinction coefficient beta, 1/m.
    pub beta_per_m: f64,
    /// Henyey–Greenstein anisotropy g in (-1, 1); the mean scattering cosine.
    pub g: f64,
    /// Single-scattering albedo omega in [0, 1] (scattering / extinction).
    /// Default 1: the paper folds all extinction into scattering.
    #[serde(default = "default_omega")]
    pub omega: f64,
}

fn default_omega() -> f64 {
    1.0
}

impl Medium {
    pub fn new(beta_per_m: f64, g: f64) -> Self {
        Medium {
            beta_per_m,
            g,
            omega: 1.0,
        }
    }

    /// Clear water: no extinction, no scattering.
    pub fn clear() -> Self {
        Medium::new(0.0, 0.0)
    }

    /// Scattering coefficient beta * omega, 1/m.
    #[inline]
    pub fn scattering_per_m(&self) -> f64 {
        self.beta_per_m * self.omega
    }

    /// Henyey–Greenstein phase function, 1/sr, for the cosine of the angle
    /// between the incoming light's travel direction and the scattered
    /// direction.
    #[inline]
    pub fn phase(&self, cos_theta: f64) -> f64 {
        hg_phase(self.g, cos_theta)
    }

    /// Check the parameters; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let beta_max = crate::limits::BETA_MAX_PER_M;
        if !(self.beta_per_m.is_finite() && (0.0..=beta_max).contains(&self.beta_per_m)) {
            return Err(format!(
                "beta_per_m must be in [0, {beta_max}] /m, got {}",
                self.beta_per_m
            ));
        }
        if !(self.g.is_finite() && self.g > -1.0 && self.g < 1.0) {
            return Err(format!("g must be in (-1, 1), got {}", self.g));
        }
        if !(self.omega.is_finite() && (0.0..=1.0).contains(&self.omega)) {
            return Err(format!("omega must be in [0, 1], got {}", self.omega));
        }
        Ok(())
    }
}

/// P_HG(g, cos th) = (1 - g^2) / (4 pi (1 + g^2 - 2 g cos th)^1.5), 1/sr.
#[inline]
pub fn hg_phase(g: f64, cos_theta: f64) -> f64 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    (1.0 - g * g) / (4.0 * PI * denom * denom.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::quadrature::unit_rule;

    /// Integrals over the sphere reduce to 2 pi * integral over mu = cos th in
    /// [-1, 1]; split at mu = 1 - 1e-3 region to resolve the forward peak.
    fn sphere_integral(f: impl Fn(f64) -> f64) -> f64 {
        let r = unit_rule(64);
        let mut s = 0.0;
        // graded panels toward mu = 1 where HG peaks
        let edges = [
            -1.0, 0.0, 0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 1.0,
        ];
        for w in edges.windows(2) {
            s += r.integrate(w[0], w[1], &f);
        }
        2.0 * PI * s
    }

    #[test]
    fn hg_normalised_and_mean_cosine_is_g() {
        for g in [-0.5, 0.0, 0.3, 0.6, 0.8, 0.9] {
            let norm = sphere_integral(|mu| hg_phase(g, mu));
            assert!((norm - 1.0).abs() < 1e-9, "g={g}: integral {norm}");
            let mean = sphere_integral(|mu| mu * hg_phase(g, mu));
            assert!((mean - g).abs() < 1e-9, "g={g}: mean cosine {mean}");
        }
        // isotropic limit is 1/(4 pi)
        assert!((hg_phase(0.0, 0.3) - 1.0 / (4.0 * PI)).abs() < 1e-15);
    }

    #[test]
    fn medium_validation_names_field() {
        assert!(Medium::new(5.0, 0.6).validate().is_ok());
        assert!(Medium::new(-1.0, 0.6)
            .validate()
            .unwrap_err()
            .contains("beta"));
        assert!(Medium::new(1.0, 1.0).validate().unwrap_err().contains('g'));
    }
}
