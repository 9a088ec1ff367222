//! Simple raster plots of a simulation, written as 8-bit RGB PNG:
//!
//! - `positions.png`: a top view (x right, y up) of the surface (grey by
//!   height) per strategy, one panel under the other in the order of the
//!   report; camera positions red, lights yellow, a line from each camera
//!   to its light, the v(0) light cyan;
//! - `sigma.png`: the per-face sigma of each strategy side by side, on one
//!   logarithmic colour scale from the smallest sigma of the run (dark
//!   blue) to the prior's 0.29 (yellow).

use std::path::Path;

use crate::geometry::Mesh;
use crate::io::{write_png_rgb8, OutputError};
use crate::plan::simulate::SimReport;

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize, bg: [u8; 3]) -> Self {
        Canvas {
            w,
            h,
            px: bg.iter().copied().cycle().take(w * h * 3).collect(),
        }
    }
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let k = 3 * (y as usize * self.w + x as usize);
            self.px[k..k + 3].copy_from_slice(&c);
        }
    }
    fn disc(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.set(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }
    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            self.set(
                (a.0 + (b.0 - a.0) * t).round() as i64,
                (a.1 + (b.1 - a.1) * t).round() as i64,
                c,
            );
        }
    }
    /// Paste `other` at (x0, y0).
    fn blit(&mut self, other: &Canvas, x0: usize, y0: usize) {
        for y in 0..other.h {
            for x in 0..other.w {
                let k = 3 * (y * other.w + x);
                self.set(
                    (x0 + x) as i64,
                    (y0 + y) as i64,
                    [other.px[k], other.px[k + 1], other.px[k + 2]],
                );
            }
        }
    }
}

/// World x-y to panel pixels.
struct Frame2 {
    x0: f64,
    y1: f64,
    scale: f64,
}

impl Frame2 {
    fn new(mesh: &Mesh, width_px: usize) -> (Self, usize) {
        let (lo, hi) = mesh.bounds();
        let scale = width_px as f64 / (hi.x - lo.x).max(1e-9);
        let h = ((hi.y - lo.y) * scale).ceil() as usize;
        (
            Frame2 {
                x0: lo.x,
                y1: hi.y,
                scale,
            },
            h.max(1),
        )
    }
    fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.x0) * self.scale, (self.y1 - y) * self.scale)
    }
}

/// Fill every face's footprint (x-y) with `colour(face)`, lowest faces
/// first so that tops cover what lies under them.
fn paint_faces(c: &mut Canvas, mesh: &Mesh, f2: &Frame2, colour: &dyn Fn(usize) -> [u8; 3]) {
    let mut order: Vec<usize> = (0..mesh.face_count()).collect();
    order.sort_by(|&a, &b| mesh.centroid(a).z.total_cmp(&mesh.centroid(b).z));
    for f in order {
        if mesh.normals()[f].z <= 0.05 {
            continue; // not seen from above
        }
        let t = mesh.triangle(f);
        let p: Vec<(f64, f64)> = t.iter().map(|v| f2.to_px(v.x, v.y)).collect();
        let (xa, xb) = (
            p.iter().map(|q| q.0).fold(f64::MAX, f64::min),
            p.iter().map(|q| q.0).fold(f64::MIN, f64::max),
        );
        let (ya, yb) = (
            p.iter().map(|q| q.1).fold(f64::MAX, f64::min),
            p.iter().map(|q| q.1).fold(f64::MIN, f64::max),
        );
        let col = colour(f);
        for y in ya.floor() as i64..=yb.ceil() as i64 {
            for x in xa.floor() as i64..=xb.ceil() as i64 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let e = |a: (f64, f64), b: (f64, f64)| {
                    (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)
                };
                let (e0, e1, e2) = (e(p[0], p[1]), e(p[1], p[2]), e(p[2], p[0]));
                let inside =
                    (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0);
                // footprints smaller than a pixel still mark their pixel
                if inside || (xb - xa < 1.5 && yb - ya < 1.5) {
                    c.set(x, y, col);
                }
            }
        }
    }
}

/// A colour map from dark blue (0) through green to yellow (1).
fn colour_map(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = (255.0 * (1.5 * t - 0.5).clamp(0.0, 1.0)) as u8;
    let g = (255.0 * (0.1 + 0.9 * t)) as u8;
    let b = (255.0 * (0.6 * (1.0 - t) + 0.1)) as u8;
    [r, g, b]
}

/// Write `positions.png` and `sigma.png` into `dir`; returns their paths.
pub fn write_plots(
    dir: &Path,
    report: &SimReport,
    mesh: &Mesh,
) -> Result<Vec<std::path::PathBuf>, OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, "create the folder", e))?;
    let panel_w = 480;
    let (f2, panel_h) = Frame2::new(mesh, panel_w);
    let (lo, hi) = mesh.bounds();
    let zspan = (hi.z - lo.z).max(1e-9);
    let mut base = Canvas::new(panel_w, panel_h, [0, 0, 0]);
    paint_faces(&mut base, mesh, &f2, &|f| {
        let g = (60.0 + 150.0 * (mesh.centroid(f).z - lo.z) / zspan) as u8;
        [g, g, g]
    });

    let gap = 6;
    let ns = report.strategies.len().max(1);
    let mut pos = Canvas::new(panel_w, ns * panel_h + (ns - 1) * gap, [255, 255, 255]);
    for (i, s) in report.strategies.iter().enumerate() {
        let mut p = Canvas::new(panel_w, panel_h, [0, 0, 0]);
        p.blit(&base, 0, 0);
        for v in &s.views {
            let c = f2.to_px(v.camera_position_m[0], v.camera_position_m[1]);
            let l = f2.to_px(v.light_position_m[0], v.light_position_m[1]);
            p.line(c, l, [200, 200, 200]);
            p.disc(c.0, c.1, 4.0, [230, 30, 30]);
        }
        // lights on top (a fixed baseline puts a light where the next
        // camera is)
        for (t, v) in s.views.iter().enumerate() {
            let l = f2.to_px(v.light_position_m[0], v.light_position_m[1]);
            let colour = if t == 0 { [0, 220, 220] } else { [255, 220, 0] };
            p.disc(l.0, l.1, 2.5, colour);
        }
        pos.blit(&p, 0, i * (panel_h + gap));
    }
    let p1 = dir.join("positions.png");
    write_png_rgb8(&p1, pos.w, pos.h, &pos.px)?;

    let prior = (1.0f64 / crate::estimate::Q_PRIOR).sqrt();
    let smin = report
        .strategies
        .iter()
        .flat_map(|s| s.sigma.iter().copied())
        .filter(|v| *v > 0.0)
        .fold(prior, f64::min);
    let (la, lb) = (smin.log10(), prior.log10());
    let mut sig = Canvas::new(ns * panel_w + (ns - 1) * gap, panel_h, [255, 255, 255]);
    for (i, s) in report.strategies.iter().enumerate() {
        let mut p = Canvas::new(panel_w, panel_h, [0, 0, 0]);
        paint_faces(&mut p, mesh, &f2, &|f| {
            let t = if lb > la {
                (s.sigma[f].log10() - la) / (lb - la)
            } else {
                1.0
            };
            colour_map(t)
        });
        sig.blit(&p, i * (panel_w + gap), 0);
    }
    let p2 = dir.join("sigma.png");
    write_png_rgb8(&p2, sig.w, sig.h, &sig.px)?;
    Ok(vec![p1, p2])
}
