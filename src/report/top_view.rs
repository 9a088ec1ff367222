//! Top views of a run over the mesh (x right, y up), written as 8-bit RGB
//! PNG, shared by `nbuv simulate --out` and `nbuv scan`:
//!
//! - [`positions_png`]: the surface (grey by height) per strategy, one
//!   panel under the other; camera positions red, lights yellow, a line
//!   from each camera to its light, the v(0) light cyan;
//! - [`sigma_png`]: the per-face sigma of each strategy side by side, on
//!   one logarithmic colour scale from the smallest sigma of the run (dark
//!   blue) to the prior's 0.29 (yellow).

use std::path::{Path, PathBuf};

use crate::geometry::Mesh;
use crate::io::plot::Canvas;
use crate::io::OutputError;
use crate::plan::simulate::SimReport;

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

/// The panel's name, white on black, top left.
fn label(p: &mut Canvas, name: &str) {
    for y in 0..13 {
        for x in 0..(6 * name.len() as i64 + 5) {
            p.set(x, y, [0, 0, 0]);
        }
    }
    p.text(3, 3, &name.to_uppercase(), [255, 255, 255]);
}

/// Panel width, pixels.
const PANEL_W: usize = 480;
/// Gap between panels, pixels.
const GAP: usize = 6;

/// One strategy's path: per view the camera and light positions, world
/// x and y, m.
#[derive(Debug, Clone)]
pub struct PathPanel {
    pub name: String,
    pub stops: Vec<([f64; 2], [f64; 2])>,
}

/// Write the camera and light positions of every panel over the mesh
/// (one panel under the other) to `path`.
pub fn positions_png(path: &Path, mesh: &Mesh, panels: &[PathPanel]) -> Result<(), OutputError> {
    let (f2, panel_h) = Frame2::new(mesh, PANEL_W);
    let (lo, hi) = mesh.bounds();
    let zspan = (hi.z - lo.z).max(1e-9);
    let mut base = Canvas::filled(PANEL_W, panel_h, [0, 0, 0]);
    paint_faces(&mut base, mesh, &f2, &|f| {
        let g = (60.0 + 150.0 * (mesh.centroid(f).z - lo.z) / zspan) as u8;
        [g, g, g]
    });
    let ns = panels.len().max(1);
    let mut pos = Canvas::filled(PANEL_W, ns * panel_h + (ns - 1) * GAP, [255, 255, 255]);
    for (i, s) in panels.iter().enumerate() {
        let mut p = base.clone();
        for (c, l) in &s.stops {
            let (c, l) = (f2.to_px(c[0], c[1]), f2.to_px(l[0], l[1]));
            p.line(c, l, [200, 200, 200]);
            p.disc(c.0, c.1, 4.0, [230, 30, 30]);
        }
        // lights on top (a fixed baseline puts a light where the next
        // camera is)
        for (t, (_, l)) in s.stops.iter().enumerate() {
            let l = f2.to_px(l[0], l[1]);
            let colour = if t == 0 { [0, 220, 220] } else { [255, 220, 0] };
            p.disc(l.0, l.1, 2.5, colour);
        }
        label(&mut p, &s.name);
        pos.blit(&p, 0, i * (panel_h + GAP));
    }
    pos.write_png(path)
}

/// Write the per-face sigma of every `(name, sigma)` side by side to
/// `path`.
pub fn sigma_png(path: &Path, mesh: &Mesh, sigmas: &[(&str, &[f64])]) -> Result<(), OutputError> {
    let (f2, panel_h) = Frame2::new(mesh, PANEL_W);
    let prior = (1.0f64 / crate::estimate::Q_PRIOR).sqrt();
    let smin = sigmas
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .filter(|v| *v > 0.0)
        .fold(prior, f64::min);
    let (la, lb) = (smin.log10(), prior.log10());
    let ns = sigmas.len().max(1);
    let mut sig = Canvas::filled(ns * PANEL_W + (ns - 1) * GAP, panel_h, [255, 255, 255]);
    for (i, (name, sigma)) in sigmas.iter().enumerate() {
        let mut p = Canvas::filled(PANEL_W, panel_h, [0, 0, 0]);
        paint_faces(&mut p, mesh, &f2, &|f| {
            let t = if lb > la {
                (sigma[f].log10() - la) / (lb - la)
            } else {
                1.0
            };
            colour_map(t)
        });
        label(&mut p, name);
        sig.blit(&p, i * (PANEL_W + GAP), 0);
    }
    sig.write_png(path)
}

/// Write `positions.png` and `sigma.png` of a simulation into `dir`;
/// returns their paths.
pub fn write_plots(
    dir: &Path,
    report: &SimReport,
    mesh: &Mesh,
) -> Result<Vec<PathBuf>, OutputError> {
    std::fs::create_dir_all(dir).map_err(|e| OutputError::io(dir, "create the folder", e))?;
    let panels: Vec<PathPanel> = report
        .strategies
        .iter()
        .map(|s| PathPanel {
            name: s.name.to_string(),
            stops: s
                .views
                .iter()
                .map(|v| {
                    (
                        [v.camera_position_m[0], v.camera_position_m[1]],
                        [v.light_position_m[0], v.light_position_m[1]],
                    )
                })
                .collect(),
        })
        .collect();
    let p1 = dir.join("positions.png");
    positions_png(&p1, mesh, &panels)?;
    let sigmas: Vec<(&str, &[f64])> = report
        .strategies
        .iter()
        .map(|s| (s.name.as_ref(), s.sigma.as_slice()))
        .collect();
    let p2 = dir.join("sigma.png");
    sigma_png(&p2, mesh, &sigmas)?;
    Ok(vec![p1, p2])
}
