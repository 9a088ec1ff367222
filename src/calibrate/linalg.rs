//! Small dense linear algebra for the fits (a handful of parameters).

/// Solve the symmetric positive-definite system `a x = b` (row-major `n` x
/// `n`) by Cholesky; `None` if `a` is not positive definite.
pub fn solve_spd(a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let l = cholesky(a, n)?;
    // forward: l y = b
    let mut y = vec![0.0; n];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * y[k];
        }
        y[i] = s / l[i * n + i];
    }
    // backward: l^T x = y
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    Some(x)
}

/// Inverse of a symmetric positive-definite matrix, `None` if singular.
pub fn inverse_spd(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        let x = solve_spd(a, &e)?;
        for r in 0..n {
            inv[r * n + c] = x[r];
        }
    }
    Some(inv)
}

fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    if a.len() != n * n {
        return None;
    }
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Weighted linear least squares: minimise `sum w_i (y_i - sum_k x_ik p_k)^2`
/// for rows `x` of `m` regressors. Returns the parameters and the inverse
/// of the normal matrix (their covariance when `w = 1 / variance`).
pub fn weighted_lstsq(x: &[Vec<f64>], y: &[f64], w: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let m = x.first()?.len();
    let mut ata = vec![0.0; m * m];
    let mut aty = vec![0.0; m];
    for ((row, &yi), &wi) in x.iter().zip(y).zip(w) {
        for a in 0..m {
            aty[a] += wi * row[a] * yi;
            for b in 0..m {
                ata[a * m + b] += wi * row[a] * row[b];
            }
        }
    }
    let p = solve_spd(&ata, &aty)?;
    let cov = inverse_spd(&ata, m)?;
    Some((p, cov))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_known_system() {
        // a = m^T m for an invertible m, so SPD; x chosen, b = a x.
        let a = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let x = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[i * 3 + j] * x[j]).sum())
            .collect();
        let got = solve_spd(&a, &b).unwrap();
        for k in 0..3 {
            assert!((got[k] - x[k]).abs() < 1e-12);
        }
        let inv = inverse_spd(&a, 3).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let v: f64 = (0..3).map(|k| a[i * 3 + k] * inv[k * 3 + j]).sum();
                assert!((v - f64::from(i == j)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn rejects_an_indefinite_matrix() {
        assert!(solve_spd(&[1.0, 2.0, 2.0, 1.0], &[1.0, 1.0]).is_none());
    }

    #[test]
    fn line_fit_recovers_slope_and_intercept() {
        let xs: Vec<Vec<f64>> = (0..10).map(|i| vec![1.0, i as f64]).collect();
        let ys: Vec<f64> = (0..10).map(|i| 3.0 - 0.5 * i as f64).collect();
        let (p, _) = weighted_lstsq(&xs, &ys, &[1.0; 10]).unwrap();
        assert!((p[0] - 3.0).abs() < 1e-12 && (p[1] + 0.5).abs() < 1e-12);
    }
}
