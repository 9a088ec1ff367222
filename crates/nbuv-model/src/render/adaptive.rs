//! Error-controlled evaluation of a smooth per-pixel quantity on a coarse
//! grid with bilinear interpolation.
//!
//! The image is tiled into cells of `step` pixels. A cell is filled by
//! interpolating its four corners only if (a) its corners are geometrically
//! compatible (the caller's test: same surface, similar normal, continuous
//! depth) and (b) the value computed at its centre agrees with the
//! interpolation within `rel_tol`. Otherwise the cell is split into four and
//! the test repeats, down to single pixels, which are evaluated exactly.
//! Discontinuities therefore cost evaluations along their length only.

use rayon::prelude::*;

/// Tolerances of the adaptive fill.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveParams {
    /// Coarse cell size, pixels (a power of two is best).
    pub step: usize,
    /// Relative tolerance of the centre check.
    pub rel_tol: f64,
    /// Absolute tolerance (same units as the values) below which
    /// differences are ignored.
    pub abs_tol: f64,
}

/// Evaluate `f(i, j)` over a `w` x `h` image, exactly where needed and by
/// interpolation elsewhere. `compatible(a, b)` says whether pixels `a` and
/// `b` (as `(i, j)`) lie on one smooth piece of the function.
pub fn adaptive_fill<F, C>(
    w: usize,
    h: usize,
    p: AdaptiveParams,
    f: F,
    compatible: C,
) -> (Vec<f64>, usize)
where
    F: Fn(usize, usize) -> f64 + Sync,
    C: Fn((usize, usize), (usize, usize)) -> bool + Sync,
{
    adaptive_fill_vec(
        w,
        h,
        p,
        |i, j| [f(i, j)],
        |_, v: [f64; 1]| v[0],
        |_| 0.0,
        compatible,
    )
}

/// The vector form of [`adaptive_fill`]: `f` returns `K` smooth components
/// (a value and, e.g., its derivatives), which are interpolated; `finish`
/// turns the (interpolated or exact) components into the pixel's value,
/// e.g. by a first-order correction for the pixel's own normal. The
/// check compares finished values; `slack(pixel)` adds a per-pixel absolute
/// tolerance (e.g. so that the error is judged against the whole image
/// value the quantity contributes to, not against the quantity alone).
#[allow(clippy::too_many_arguments)]
pub fn adaptive_fill_vec<const K: usize, F, P, S, C>(
    w: usize,
    h: usize,
    p: AdaptiveParams,
    f: F,
    finish: P,
    slack: S,
    compatible: C,
) -> (Vec<f64>, usize)
where
    F: Fn(usize, usize) -> [f64; K] + Sync,
    P: Fn((usize, usize), [f64; K]) -> f64 + Sync,
    S: Fn((usize, usize)) -> f64 + Sync,
    C: Fn((usize, usize), (usize, usize)) -> bool + Sync,
{
    let step = p.step.max(1);
    let mut out = vec![f64::NAN; w * h];
    if w == 0 || h == 0 {
        return (out, 0);
    }
    let xs: Vec<usize> = grid(w, step);
    let ys: Vec<usize> = grid(h, step);
    let nodes: Vec<[f64; K]> = ys
        .par_iter()
        .flat_map_iter(|&j| xs.iter().map(move |&i| (i, j)).collect::<Vec<_>>())
        .map(|(i, j)| f(i, j))
        .collect();
    let nx = xs.len();
    let ctx = Ctx {
        f: &f,
        finish: &finish,
        slack: &slack,
        compatible: &compatible,
        p,
        w,
    };
    // Tasks: each band of cells in halves (the refinement's cost is very
    // uneven across the image; smaller tasks balance the threads better).
    // Nodes on the seam between halves may be evaluated by both.
    let ncx = nx.saturating_sub(1).max(1);
    let halves = if ncx >= 8 { 2 } else { 1 };
    let bands: Vec<(usize, Vec<(usize, f64)>)> = (0..ys.len().saturating_sub(1).max(1) * halves)
        .into_par_iter()
        .map(|task| {
            let (cy, half) = (task / halves, task % halves);
            let mut writes = Vec::new();
            let mut memo = Memo::default();
            if ys.len() == 1 {
                if half == 0 {
                    for i in 0..w {
                        writes.push((ys[0] * w + i, finish((i, ys[0]), f(i, ys[0]))));
                    }
                }
                return (writes.len(), writes);
            }
            for cx in half * ncx / halves..(half + 1) * ncx / halves {
                let (i0, i1) = (xs[cx], *xs.get(cx + 1).unwrap_or(&xs[cx]));
                let (j0, j1) = (ys[cy], ys[cy + 1]);
                let corner = |a: usize, b: usize| nodes[(cy + b) * nx + (cx + a).min(nx - 1)];
                let c = [corner(0, 0), corner(1, 0), corner(0, 1), corner(1, 1)];
                ctx.fill_cell((i0, i1, j0, j1), c, &mut writes, &mut memo);
            }
            (memo.cache.len(), writes)
        })
        .collect();
    let mut evals = nodes.len();
    for (count, writes) in bands {
        evals += count;
        for (k, v) in writes {
            out[k] = v;
        }
    }
    (out, evals)
}

fn grid(n: usize, step: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).step_by(step).collect();
    if *v.last().unwrap() != n - 1 {
        v.push(n - 1);
    }
    v
}

/// Values evaluated within one band of cells: sub-cells and neighbours
/// share edge midpoints, which are evaluated once.
struct Memo<const K: usize> {
    cache: std::collections::HashMap<(usize, usize), [f64; K]>,
}

impl<const K: usize> Default for Memo<K> {
    fn default() -> Self {
        Memo {
            cache: std::collections::HashMap::new(),
        }
    }
}

struct Ctx<'a, F, P, S, C> {
    f: &'a F,
    finish: &'a P,
    slack: &'a S,
    compatible: &'a C,
    p: AdaptiveParams,
    w: usize,
}

impl<F, P, S, C> Ctx<'_, F, P, S, C> {
    // long: one recursive step of the adaptive fill (new nodes, the geometric and value checks, the sub-cells); the renderer's inner loop, a split waits for an A/B in benches/render.rs on an idle machine
    fn fill_cell<const K: usize>(
        &self,
        (i0, i1, j0, j1): (usize, usize, usize, usize),
        c: [[f64; K]; 4],
        out: &mut Vec<(usize, f64)>,
        memo: &mut Memo<K>,
    ) where
        F: Fn(usize, usize) -> [f64; K],
        P: Fn((usize, usize), [f64; K]) -> f64,
        S: Fn((usize, usize)) -> f64,
        C: Fn((usize, usize), (usize, usize)) -> bool,
    {
        let w = self.w;
        let (wi, wj) = (i1 - i0, j1 - j0);
        let corners = [(i0, j0), (i1, j0), (i0, j1), (i1, j1)];
        if wi <= 1 && wj <= 1 {
            for (k, &(i, j)) in corners.iter().enumerate() {
                out.push((j * w + i, (self.finish)((i, j), c[k])));
            }
            return;
        }
        let compatible = self.compatible;
        let (im, jm) = ((i0 + i1) / 2, (j0 + j1) / 2);
        let xs: Vec<usize> = if wi >= 2 {
            vec![i0, im, i1]
        } else {
            vec![i0, i1]
        };
        let ys: Vec<usize> = if wj >= 2 {
            vec![j0, jm, j1]
        } else {
            vec![j0, j1]
        };
        // The new nodes (centre and edge midpoints) serve both the check and,
        // if it fails, the four sub-cells.
        let mut vals = Vec::with_capacity(xs.len() * ys.len());
        let mut fresh = Vec::with_capacity(5);
        for &j in &ys {
            for &i in &xs {
                let known = corners.iter().position(|&q| q == (i, j));
                vals.push(match known {
                    Some(k) => c[k],
                    None => {
                        fresh.push((i, j, vals.len()));
                        *memo.cache.entry((i, j)).or_insert_with(|| (self.f)(i, j))
                    }
                });
            }
        }
        let frac = |i: usize, j: usize| {
            (
                (i - i0) as f64 / wi.max(1) as f64,
                (j - j0) as f64 / wj.max(1) as f64,
            )
        };
        let geometric_ok = corners.iter().all(|&a| compatible(corners[0], a))
            && compatible(corners[1], corners[2])
            && fresh
                .iter()
                .all(|&(i, j, _)| compatible(corners[0], (i, j)));
        if geometric_ok && c.iter().all(|v| v.iter().all(|x| x.is_finite())) {
            let finished: Vec<f64> = fresh
                .iter()
                .map(|&(i, j, k)| (self.finish)((i, j), vals[k]))
                .collect();
            let scale = corners
                .iter()
                .zip(&c)
                .map(|(&px, cv)| (self.finish)(px, *cv).abs())
                .chain(finished.iter().map(|v| v.abs()))
                .fold(0.0, f64::max);
            let all_match = fresh.iter().zip(&finished).all(|(&(i, j, _), &exact)| {
                let (u, v) = frac(i, j);
                let interp = (self.finish)((i, j), bilinear(&c, u, v));
                (exact - interp).abs()
                    <= self.p.rel_tol * scale + self.p.abs_tol + (self.slack)((i, j))
            });
            if all_match {
                // Accepted: interpolate through all the cell's exact nodes
                // (quadratic along each axis with three of them), which
                // removes the curvature bias of the bilinear chord.
                let ux: Vec<f64> = xs
                    .iter()
                    .map(|&i| (i - i0) as f64 / wi.max(1) as f64)
                    .collect();
                let vy: Vec<f64> = ys
                    .iter()
                    .map(|&j| (j - j0) as f64 / wj.max(1) as f64)
                    .collect();
                for j in j0..=j1 {
                    let (_, v) = frac(i0, j);
                    let bv = lagrange(&vy, v);
                    for i in i0..=i1 {
                        let (u, _) = frac(i, j0);
                        let bu = lagrange(&ux, u);
                        let mut val = [0.0; K];
                        for (b, wv) in bv.iter().enumerate().take(vy.len()) {
                            for (a, wu) in bu.iter().enumerate().take(ux.len()) {
                                let node = &vals[b * xs.len() + a];
                                for k in 0..K {
                                    val[k] += wu * wv * node[k];
                                }
                            }
                        }
                        out.push((j * w + i, (self.finish)((i, j), val)));
                    }
                }
                return;
            }
        }
        for b in 0..ys.len() - 1 {
            for a in 0..xs.len() - 1 {
                let v = |aa: usize, bb: usize| vals[(b + bb) * xs.len() + a + aa];
                self.fill_cell(
                    (xs[a], xs[a + 1], ys[b], ys[b + 1]),
                    [v(0, 0), v(1, 0), v(0, 1), v(1, 1)],
                    out,
                    memo,
                );
            }
        }
    }
}

/// Lagrange basis weights at `t` for the nodes `x` (two or three of them).
#[inline]
fn lagrange(x: &[f64], t: f64) -> [f64; 3] {
    let mut w = [0.0; 3];
    for a in 0..x.len() {
        let mut l = 1.0;
        for b in 0..x.len() {
            if a != b {
                l *= (t - x[b]) / (x[a] - x[b]);
            }
        }
        w[a] = l;
    }
    w
}

#[inline]
fn bilinear<const K: usize>(c: &[[f64; K]; 4], u: f64, v: f64) -> [f64; K] {
    let mut r = [0.0; K];
    for k in 0..K {
        let top = c[0][k] + (c[1][k] - c[0][k]) * u;
        let bot = c[2][k] + (c[3][k] - c[2][k]) * u;
        r[k] = top + (bot - top) * v;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_function_is_interpolated_within_tolerance() {
        let (w, h) = (101, 77);
        let f =
            |i: usize, j: usize| 1.0 + 0.3 * ((i as f64) * 0.02).sin() * ((j as f64) * 0.03).cos();
        let p = AdaptiveParams {
            step: 8,
            rel_tol: 1e-3,
            abs_tol: 0.0,
        };
        let (v, evals) = adaptive_fill(w, h, p, f, |_, _| true);
        for j in 0..h {
            for i in 0..w {
                let e = (v[j * w + i] - f(i, j)).abs();
                assert!(e < 2e-3, "({i},{j}) error {e}");
            }
        }
        assert!(
            evals < w * h / 4,
            "evaluations {evals} should be far fewer than {}",
            w * h
        );
    }

    #[test]
    fn discontinuity_is_resolved_exactly() {
        let (w, h) = (64, 48);
        // a step at i = 21 between two smooth pieces
        let f = |i: usize, j: usize| if i < 21 { 1.0 + 0.001 * j as f64 } else { 5.0 };
        let compat = |a: (usize, usize), b: (usize, usize)| (a.0 < 21) == (b.0 < 21);
        let p = AdaptiveParams {
            step: 8,
            rel_tol: 1e-3,
            abs_tol: 0.0,
        };
        let (v, _) = adaptive_fill(w, h, p, f, compat);
        for j in 0..h {
            for i in 0..w {
                assert!((v[j * w + i] - f(i, j)).abs() < 1e-9, "({i},{j})");
            }
        }
    }
}
