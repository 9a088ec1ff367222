//! Quadrature rules used by the optics integrals.

use std::sync::OnceLock;

/// Gauss–Legendre nodes and weights on [-1, 1] for `n` points, computed by
/// Newton iteration on the Legendre recurrence (accurate to ~1e-15).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    assert!(n >= 1, "at least one node");
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let m = n.div_ceil(2);
    for i in 0..m {
        // Tricomi initial guess
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * z * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 1 { z } else { p1 };
            let pn1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pn1) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = -z;
        x[n - 1 - i] = z;
        let wi = 2.0 / ((1.0 - z * z) * dp * dp);
        w[i] = wi;
        w[n - 1 - i] = wi;
    }
    (x, w)
}

/// A cached Gauss–Legendre rule on [0, 1].
#[derive(Debug, Clone)]
pub struct UnitRule {
    pub nodes: Vec<f64>,
    pub weights: Vec<f64>,
}

impl UnitRule {
    pub fn new(n: usize) -> Self {
        let (x, w) = gauss_legendre(n);
        UnitRule {
            nodes: x.iter().map(|v| 0.5 * (v + 1.0)).collect(),
            weights: w.iter().map(|v| 0.5 * v).collect(),
        }
    }

    /// Integral of `f` over [a, b].
    #[inline]
    pub fn integrate(&self, a: f64, b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
        let h = b - a;
        let mut s = 0.0;
        for (x, w) in self.nodes.iter().zip(&self.weights) {
            s += w * f(a + h * x);
        }
        s * h
    }
}

impl UnitRule {
    /// Integral of the vector-valued `f` over [a, b].
    #[inline]
    pub fn integrate_vec<const K: usize>(
        &self,
        a: f64,
        b: f64,
        mut f: impl FnMut(f64) -> [f64; K],
    ) -> [f64; K] {
        let h = b - a;
        let mut s = [0.0; K];
        for (x, w) in self.nodes.iter().zip(&self.weights) {
            let v = f(a + h * x);
            for k in 0..K {
                s[k] += w * v[k];
            }
        }
        s.map(|v| v * h)
    }
}

/// Add `b` into `a` componentwise.
#[inline]
pub fn add_into<const K: usize>(a: &mut [f64; K], b: [f64; K]) {
    for k in 0..K {
        a[k] += b[k];
    }
}

/// Shared rules for common sizes (1..=64 points).
pub fn unit_rule(n: usize) -> &'static UnitRule {
    static RULES: OnceLock<Vec<UnitRule>> = OnceLock::new();
    let rules = RULES.get_or_init(|| (1..=64).map(UnitRule::new).collect());
    &rules[n.clamp(1, 64) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_is_exact_for_polynomials() {
        for n in [1usize, 2, 3, 5, 8, 16, 33, 64] {
            let (x, w) = gauss_legendre(n);
            let sw: f64 = w.iter().sum();
            assert!((sw - 2.0).abs() < 1e-13, "n={n} weights sum {sw}");
            // exact for degree 2n-1: integral of x^k over [-1,1]
            for k in 0..(2 * n) {
                let num: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(k as i32)).sum();
                let exact = if k % 2 == 1 {
                    0.0
                } else {
                    2.0 / (k as f64 + 1.0)
                };
                assert!((num - exact).abs() < 1e-12, "n={n} k={k}: {num} vs {exact}");
            }
        }
    }

    #[test]
    fn unit_rule_integrates_exp() {
        let r = unit_rule(12);
        let v = r.integrate(0.0, 2.0, f64::exp);
        assert!((v - (2f64.exp() - 1.0)).abs() < 1e-13);
    }
}
