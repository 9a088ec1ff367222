//! Information gain and the headline figures of a scan.
//!
//! Per patch the albedo estimate is Gaussian with variance `1 / Q^ML`, so
//! its differential entropy is `0.5 ln(2 pi e / Q^ML)` and a view that adds
//! quality `Q(v)` gains `0.5 ln(1 + Q(v) / Q^ML)` (paper eq. "IGupdate").
//! Summed over the `lambda_k` patches of every face:
//!
//! `IG(v) = sum_k lambda_k 0.5 ln(1 + Q_k(v) / Q_k^ML)`,
//! `H = sum_k lambda_k 0.5 ln(2 pi e / Q_k^ML)`,
//! `U = sum_k lambda_k sigma_k^ML` (the headline total uncertainty).

use std::f64::consts::{E, PI};

/// `sum_k lambda_k 0.5 ln(1 + q_view_k / q_ml_k)`, nats. Faces with
/// `q_view = 0` contribute nothing; `q_ml` must include the prior (> 0).
pub fn information_gain(lambda: &[f64], q_ml: &[f64], q_view: &[f64]) -> f64 {
    lambda
        .iter()
        .zip(q_ml)
        .zip(q_view)
        .filter(|((_, _), &qv)| qv > 0.0)
        .map(|((&l, &qm), &qv)| l * 0.5 * (qv / qm).ln_1p())
        .sum()
}

/// `sum_k lambda_k 0.5 ln(2 pi e / q_k)`, nats (the summed differential
/// entropy of the per-patch Gaussian estimates).
pub fn entropy_sum(lambda: &[f64], q: &[f64]) -> f64 {
    let c = (2.0 * PI * E).ln();
    lambda
        .iter()
        .zip(q)
        .map(|(&l, &q)| l * 0.5 * (c - q.ln()))
        .sum()
}

/// Entropy sum for per-patch standard deviations `sigma`.
pub fn entropy_sum_sigma(lambda: &[f64], sigma: &[f64]) -> f64 {
    let c = (2.0 * PI * E).ln();
    lambda
        .iter()
        .zip(sigma)
        .map(|(&l, &s)| l * 0.5 * (c + 2.0 * s.ln()))
        .sum()
}

/// `U = sum_k lambda_k sigma_k`.
pub fn total_uncertainty(lambda: &[f64], sigma: &[f64]) -> f64 {
    lambda.iter().zip(sigma).map(|(l, s)| l * s).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_equals_entropy_decrease() {
        let lambda = [3.0, 0.5, 10.0];
        let q0 = [12.0, 500.0, 40.0];
        let qv = [100.0, 0.0, 4000.0];
        let q1: Vec<f64> = q0.iter().zip(&qv).map(|(a, b)| a + b).collect();
        let ig = information_gain(&lambda, &q0, &qv);
        let dh = entropy_sum(&lambda, &q0) - entropy_sum(&lambda, &q1);
        assert!((ig - dh).abs() < 1e-12 * dh.abs());
        // hand value for the first face: 3 * 0.5 ln(112 / 12)
        let first = 1.5 * (112.0f64 / 12.0).ln();
        assert!((information_gain(&lambda[..1], &q0[..1], &qv[..1]) - first).abs() < 1e-12);
        // sigma form of the entropy agrees
        let s: Vec<f64> = q0.iter().map(|q| 1.0 / q.sqrt()).collect();
        assert!((entropy_sum_sigma(&lambda, &s) - entropy_sum(&lambda, &q0)).abs() < 1e-12);
        assert!((total_uncertainty(&[2.0, 4.0], &[0.5, 0.25]) - 2.0).abs() < 1e-15);
    }
}
