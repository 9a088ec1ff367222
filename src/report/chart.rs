//! Charts drawn with `plotters`, each written twice: `STEM.png` (bitmap
//! backend) and `STEM.svg` (SVG backend, text as `<text>` elements). The
//! font is bundled (`assets/fonts/DejaVuSans.ttf`, licence beside it) and
//! registered with plotters' `ab_glyph` renderer, so nothing depends on
//! the system's fonts.
//!
//! Raster content (a mesh seen from above, a frame) is drawn into the
//! bitmap as a bitmap element; into the SVG as an embedded PNG
//! (`<image href="data:image/png;base64,...">`) placed under the axes.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};

use super::ReportError;
use crate::geometry::Mesh;

/// The bundled font (DejaVu Sans, Bitstream Vera licence:
/// `assets/fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Font family every chart uses (the bundled font is registered under it).
pub const FAMILY: &str = "sans-serif";

fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // the bytes are the bundled TTF: parsing cannot fail at run time
        // unless the file in the repository is broken (a test draws text)
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
        let _ = plotters::style::register_font(FAMILY, FontStyle::Bold, FONT);
    });
}

/// Why a chart could not be drawn.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ChartError {
    /// plotters refused a drawing call. Its error is generic over the
    /// drawing backend and need not be `'static`, so its text is kept.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// A raster image whose pixels do not fill its declared size.
    #[error("raster image of {width} x {height} px: its buffer is too small")]
    RasterBuffer { width: u32, height: u32 },
    /// The SVG backend's output has no `<svg` element to embed images in.
    #[error("the SVG output has no <svg> element")]
    NoSvgElement,
    /// Encoding an embedded raster as PNG.
    #[error("PNG of an embedded raster: {0}")]
    Png(#[source] ::png::EncodingError),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for ChartError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        ChartError::Draw(e.to_string())
    }
}

/// Raster images a chart places, by backend: drawn directly into a bitmap,
/// collected for an SVG.
pub struct Rasters {
    vector: bool,
    placed: Vec<Placed>,
}

struct Placed {
    x: i32,
    y: i32,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Rasters {
    /// Place `rgb` (`width * height * 3` bytes, row 0 on top) with its top
    /// left corner at backend pixel `(x, y)`.
    pub fn place<DB: DrawingBackend>(
        &mut self,
        root: &DrawingArea<DB, Shift>,
        (x, y): (i32, i32),
        (width, height): (u32, u32),
        rgb: Vec<u8>,
    ) -> Result<(), ChartError> {
        if width == 0 || height == 0 {
            return Ok(());
        }
        if self.vector {
            self.placed.push(Placed {
                x,
                y,
                width,
                height,
                rgb,
            });
            return Ok(());
        }
        // the element's position is relative to the area it is drawn on
        let (bx, by) = root.get_base_pixel();
        let el = plotters::element::BitMapElement::<_>::with_owned_buffer(
            (x - bx, y - by),
            (width, height),
            rgb,
        )
        .ok_or(ChartError::RasterBuffer { width, height })?;
        root.draw(&el)?;
        Ok(())
    }
}

/// Something drawn on a chart's root area, the same on either backend.
pub trait Draw {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError>;
}

/// Write `DIR/STEM.png` and `DIR/STEM.svg` of `chart`, `width x height`
/// pixels. Returns the two paths.
pub fn write_chart(
    dir: &Path,
    stem: &str,
    (width, height): (u32, u32),
    chart: &impl Draw,
) -> Result<[PathBuf; 2], ReportError> {
    ensure_font();
    let png = dir.join(format!("{stem}.png"));
    let svg_path = dir.join(format!("{stem}.svg"));
    let fail = |path: &Path, source: ChartError| ReportError::Chart {
        path: path.to_path_buf(),
        source,
    };
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        let mut rasters = Rasters {
            vector: false,
            placed: Vec::new(),
        };
        let r: Result<(), ChartError> = (|| {
            root.fill(&WHITE)?;
            chart.draw(&root, &mut rasters)?;
            root.present()?;
            Ok(())
        })();
        r.map_err(|e| fail(&png, e))?;
    }
    crate::io::plot::Canvas {
        width: width as usize,
        height: height as usize,
        rgb: buf,
    }
    .write_png(&png)?;
    let mut svg = String::new();
    let mut rasters = Rasters {
        vector: true,
        placed: Vec::new(),
    };
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        let r: Result<(), ChartError> = (|| {
            root.fill(&WHITE)?;
            chart.draw(&root, &mut rasters)?;
            root.present()?;
            Ok(())
        })();
        r.map_err(|e| fail(&svg_path, e))?;
    }
    let svg = embed_rasters(svg, &rasters.placed).map_err(|e| fail(&svg_path, e))?;
    std::fs::write(&svg_path, svg).map_err(|e| ReportError::io(&svg_path, "write the file", e))?;
    Ok([png, svg_path])
}

/// Insert the rasters as `<image>` elements right after the background
/// (the first element after `<svg ...>`), so that axes and markers drawn
/// later lie on top.
fn embed_rasters(svg: String, placed: &[Placed]) -> Result<String, ChartError> {
    if placed.is_empty() {
        return Ok(svg);
    }
    let open = svg
        .find("<svg")
        .and_then(|i| svg[i..].find('>').map(|j| i + j + 1))
        .ok_or(ChartError::NoSvgElement)?;
    // after the background <rect .../> if it comes first
    let rest = &svg[open..];
    let at = match rest.trim_start().starts_with("<rect") {
        true => rest.find("/>").map_or(open, |j| open + j + 2),
        false => open,
    };
    let mut images = String::new();
    for p in placed {
        let data = png_bytes(p.width, p.height, &p.rgb)?;
        images += &format!(
            "\n<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" preserveAspectRatio=\"none\" style=\"image-rendering:pixelated\" href=\"data:image/png;base64,{}\"/>",
            p.x,
            p.y,
            p.width,
            p.height,
            base64(&data)
        );
    }
    let mut out = svg;
    out.insert_str(at, &images);
    Ok(out)
}

/// An 8-bit RGB PNG in memory.
fn png_bytes(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, ChartError> {
    let mut out = Vec::new();
    let mut enc = ::png::Encoder::new(&mut out, width, height);
    enc.set_color(::png::ColorType::Rgb);
    enc.set_depth(::png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(ChartError::Png)?;
    w.write_image_data(rgb).map_err(ChartError::Png)?;
    w.finish().map_err(ChartError::Png)?;
    Ok(out)
}

/// Standard base64 (RFC 4648) with padding.
pub(crate) fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// How values map to colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Palette {
    /// Dark blue through green to yellow (perceptually uniform).
    Viridis,
    /// Black to white, sRGB-encoded (an albedo looks as it would).
    Grey,
    /// Blue (negative) through white (0) to red (positive).
    Diverging,
}

/// A value range and its palette, linear or logarithmic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourScale {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
    pub palette: Palette,
}

impl ColourScale {
    /// Position of `v` in the range, 0..1 (clamped; NaN gives 0).
    pub fn t(&self, v: f64) -> f64 {
        let t = if self.log {
            let (a, b) = (self.lo.max(1e-300).ln(), self.hi.max(1e-300).ln());
            (v.max(1e-300).ln() - a) / (b - a)
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
    pub fn rgb(&self, v: f64) -> [u8; 3] {
        let t = self.t(v);
        match self.palette {
            Palette::Viridis => {
                let c: RGBColor = ViridisRGB.get_color(t as f32);
                [c.0, c.1, c.2]
            }
            Palette::Grey => {
                let g = (255.0 * crate::io::png::srgb_encode(t)).round() as u8;
                [g, g, g]
            }
            Palette::Diverging => {
                let s = 2.0 * t - 1.0;
                let (r, g, b) = if s < 0.0 {
                    let a = -s;
                    (1.0 - 0.85 * a, 1.0 - 0.6 * a, 1.0 - 0.1 * a)
                } else {
                    (1.0 - 0.1 * s, 1.0 - 0.75 * s, 1.0 - 0.8 * s)
                };
                [(255.0 * r) as u8, (255.0 * g) as u8, (255.0 * b) as u8]
            }
        }
    }
}

/// Colour of faces without data (not seen in any view).
pub const NO_DATA: [u8; 3] = [205, 195, 200];
/// Background of a top view (no surface).
pub const BACKGROUND: [u8; 3] = [255, 255, 255];

/// A vertical colour bar in `area` with its axis labelled `label`.
pub fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    label: &str,
    scale: &ColourScale,
    rasters: &mut Rasters,
) -> Result<(), ChartError> {
    let font = (FAMILY, 13).into_font();
    let mut b = ChartBuilder::on(area);
    b.margin_top(30)
        .margin_bottom(50)
        .margin_left(4)
        .margin_right(4)
        .y_label_area_size(0)
        .right_y_label_area_size(62);
    let fmt = |v: &f64| tick(*v);
    let draw_bar = |area: &DrawingArea<DB, Shift>,
                    (x0, y0, w, h): (i32, i32, u32, u32),
                    rasters: &mut Rasters|
     -> Result<(), ChartError> {
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for row in 0..h {
            let t = 1.0 - (row as f64 + 0.5) / h as f64;
            let v = if scale.log {
                (scale.lo.ln() + t * (scale.hi.ln() - scale.lo.ln())).exp()
            } else {
                scale.lo + t * (scale.hi - scale.lo)
            };
            let c = scale.rgb(v);
            for _ in 0..w {
                rgb.extend_from_slice(&c);
            }
        }
        rasters.place(area, (x0, y0), (w, h), rgb)
    };
    if scale.log {
        let mut c = b.build_cartesian_2d(0f64..1f64, (scale.lo..scale.hi).log_scale())?;
        let (xr, yr) = c.plotting_area().get_pixel_range();
        draw_bar(
            area,
            (
                xr.start,
                yr.start,
                (xr.end - xr.start) as u32,
                (yr.end - yr.start) as u32,
            ),
            rasters,
        )?;
        c.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(label)
            .y_label_formatter(&fmt)
            .axis_desc_style(font.clone())
            .label_style(font.clone())
            .draw()?;
    } else {
        let mut c = b.build_cartesian_2d(0f64..1f64, scale.lo..scale.hi)?;
        let (xr, yr) = c.plotting_area().get_pixel_range();
        draw_bar(
            area,
            (
                xr.start,
                yr.start,
                (xr.end - xr.start) as u32,
                (yr.end - yr.start) as u32,
            ),
            rasters,
        )?;
        c.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(label)
            .y_label_formatter(&fmt)
            .axis_desc_style(font.clone())
            .label_style(font.clone())
            .draw()?;
    }
    Ok(())
}

/// A tick label: as few digits as the value needs, no exponent between
/// 1e-3 and 1e5.
pub fn tick(v: f64) -> String {
    if v.abs() < 1e-12 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.0e}");
    }
    for d in 0..=4 {
        let s = format!("{v:.d$}");
        if (s.parse::<f64>().unwrap_or(f64::NAN) - v).abs() <= 1e-9 * a.max(1.0) {
            return s;
        }
    }
    format!("{v:.4}")
}

/// World x-y extent of `mesh` in mm, widened so that its aspect matches
/// `px_w / px_h`, with a small margin.
pub fn extent_mm(mesh: &Mesh, extra_xy_m: &[[f64; 2]], px_w: f64, px_h: f64) -> [f64; 4] {
    let (lo, hi) = mesh.bounds();
    let (mut x0, mut x1, mut y0, mut y1) = (lo.x, hi.x, lo.y, hi.y);
    for p in extra_xy_m {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let pad = 0.03 * (x1 - x0).max(y1 - y0).max(1e-6);
    let (mut x0, mut x1, mut y0, mut y1) = (
        (x0 - pad) * 1e3,
        (x1 + pad) * 1e3,
        (y0 - pad) * 1e3,
        (y1 + pad) * 1e3,
    );
    let want = px_w / px_h.max(1.0);
    let (w, h) = (x1 - x0, y1 - y0);
    if w / h < want {
        let grow = (h * want - w) / 2.0;
        x0 -= grow;
        x1 += grow;
    } else {
        let grow = (w / want - h) / 2.0;
        y0 -= grow;
        y1 += grow;
    }
    [x0, x1, y0, y1]
}

/// Rasterise the mesh seen from above into `width x height` RGB pixels:
/// every face's footprint (x-y) filled with `colour(face)`, lowest faces
/// first so that tops cover what lies under them; faces not facing up are
/// skipped. `to_px` maps world x, y (m) to pixel coordinates.
pub fn raster_top_view(
    mesh: &Mesh,
    (width, height): (u32, u32),
    to_px: &dyn Fn(f64, f64) -> (f64, f64),
    colour: &dyn Fn(usize) -> [u8; 3],
) -> Vec<u8> {
    let (w, h) = (width as i64, height as i64);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for px in rgb.chunks_mut(3) {
        px.copy_from_slice(&BACKGROUND);
    }
    let mut order: Vec<usize> = (0..mesh.face_count()).collect();
    order.sort_by(|&a, &b| mesh.centroid(a).z.total_cmp(&mesh.centroid(b).z));
    for f in order {
        if mesh.normals()[f].z <= 0.05 {
            continue; // not seen from above
        }
        let t = mesh.triangle(f);
        let p: Vec<(f64, f64)> = t.iter().map(|v| to_px(v.x, v.y)).collect();
        let min = |k: fn(&(f64, f64)) -> f64| p.iter().map(k).fold(f64::MAX, f64::min);
        let max = |k: fn(&(f64, f64)) -> f64| p.iter().map(k).fold(f64::MIN, f64::max);
        let (xa, xb, ya, yb) = (min(|q| q.0), max(|q| q.0), min(|q| q.1), max(|q| q.1));
        let col = colour(f);
        let small = xb - xa < 1.5 && yb - ya < 1.5;
        for y in (ya.floor() as i64).max(0)..=(yb.ceil() as i64).min(h - 1) {
            for x in (xa.floor() as i64).max(0)..=(xb.ceil() as i64).min(w - 1) {
                let (qx, qy) = (x as f64 + 0.5, y as f64 + 0.5);
                let e = |a: (f64, f64), b: (f64, f64)| {
                    (b.0 - a.0) * (qy - a.1) - (b.1 - a.1) * (qx - a.0)
                };
                let (e0, e1, e2) = (e(p[0], p[1]), e(p[1], p[2]), e(p[2], p[0]));
                let inside =
                    (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0);
                // footprints smaller than a pixel still mark their pixel
                if inside || small {
                    let i = ((y * w + x) * 3) as usize;
                    rgb[i..i + 3].copy_from_slice(&col);
                }
            }
        }
    }
    rgb
}

/// A top view of `mesh` in `area`: axes x and y in mm (world), the faces
/// coloured by `colour`, `caption` above. Returns the chart for markers.
#[allow(clippy::type_complexity)]
pub fn top_view_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    mesh: &Mesh,
    extra_xy_m: &[[f64; 2]],
    caption: &str,
    colour: &dyn Fn(usize) -> [u8; 3],
    rasters: &mut Rasters,
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    ChartError,
> {
    let (w, h) = area.dim_in_pixel();
    // label areas and margins below: the plotting area's size
    let (pw, ph) = (w as f64 - 62.0 - 16.0, h as f64 - 44.0 - 30.0 - 8.0);
    let [x0, x1, y0, y1] = extent_mm(mesh, extra_xy_m, pw, ph);
    let font = (FAMILY, 14).into_font();
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FAMILY, 16).into_font())
        .margin(8)
        .x_label_area_size(44)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let (rw, rh) = ((xr.end - xr.start) as u32, (yr.end - yr.start) as u32);
    let sx = rw as f64 / (x1 - x0);
    let sy = rh as f64 / (y1 - y0);
    let to_px = |x: f64, y: f64| ((x * 1e3 - x0) * sx, (y1 - y * 1e3) * sy);
    let rgb = raster_top_view(mesh, (rw, rh), &to_px, colour);
    rasters.place(area, (xr.start, yr.start), (rw, rh), rgb)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (mm)")
        .y_desc("y (mm)")
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .axis_desc_style(font.clone())
        .label_style(font)
        .draw()?;
    Ok(chart)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), enc);
        }
    }

    #[test]
    fn ticks_use_as_few_digits_as_needed() {
        assert_eq!(tick(0.001), "0.001");
        assert_eq!(tick(0.01), "0.01");
        assert_eq!(tick(0.3), "0.3");
        assert_eq!(tick(3.0), "3");
        assert_eq!(tick(-12.5), "-12.5");
        assert_eq!(tick(0.0), "0");
    }

    #[test]
    fn colour_scales_clamp_and_order() {
        let s = ColourScale {
            lo: 0.01,
            hi: 1.0,
            log: true,
            palette: Palette::Viridis,
        };
        assert_eq!(s.t(0.1), 0.5);
        assert_eq!(s.t(100.0), 1.0);
        assert_eq!(s.t(f64::NAN), 0.0);
        let d = ColourScale {
            lo: -1.0,
            hi: 1.0,
            log: false,
            palette: Palette::Diverging,
        };
        assert_eq!(d.rgb(0.0), [255, 255, 255]);
        assert!(d.rgb(1.0)[0] > d.rgb(1.0)[2] && d.rgb(-1.0)[2] > d.rgb(-1.0)[0]);
    }
}

/// Rasterise the mesh in perspective into `width x height` RGB pixels, as
/// a camera at `eye` looking at `target` (z up) with a horizontal field of
/// view of `hfov_rad` sees it: a depth buffer per pixel, each face
/// coloured by `colour(face)` and shaded by the cosine between its normal
/// and the direction to the camera (so that the relief shows).
pub fn raster_perspective(
    mesh: &Mesh,
    (width, height): (u32, u32),
    eye: crate::math::Vec3,
    target: crate::math::Vec3,
    hfov_rad: f64,
    colour: &dyn Fn(usize) -> [u8; 3],
) -> Vec<u8> {
    use crate::math::Vec3;
    let (w, h) = (width as i64, height as i64);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for px in rgb.chunks_mut(3) {
        px.copy_from_slice(&BACKGROUND);
    }
    let mut depth = vec![f64::INFINITY; (w * h) as usize];
    let fwd = (target - eye).normalized();
    let right = fwd.cross(Vec3::new(0.0, 0.0, 1.0)).normalized();
    let up = right.cross(fwd);
    let f = width as f64 / 2.0 / (hfov_rad / 2.0).tan();
    let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
    let project = |p: Vec3| {
        let d = p - eye;
        let z = d.dot(fwd);
        (cx + f * d.dot(right) / z, cy - f * d.dot(up) / z, z)
    };
    for face in 0..mesh.face_count() {
        let t = mesh.triangle(face);
        let q: Vec<(f64, f64, f64)> = t.iter().map(|&v| project(v)).collect();
        if q.iter().any(|p| p.2 <= 1e-6) {
            continue; // behind the camera
        }
        let n = mesh.normals()[face];
        let to_eye = (eye - mesh.centroid(face)).normalized();
        let cos = n.dot(to_eye);
        if cos <= 0.0 {
            continue; // seen from behind
        }
        let shade = 0.45 + 0.55 * cos;
        let c = colour(face).map(|v| (v as f64 * shade).round().min(255.0) as u8);
        let (xa, xb) = (
            q.iter().map(|p| p.0).fold(f64::MAX, f64::min),
            q.iter().map(|p| p.0).fold(f64::MIN, f64::max),
        );
        let (ya, yb) = (
            q.iter().map(|p| p.1).fold(f64::MAX, f64::min),
            q.iter().map(|p| p.1).fold(f64::MIN, f64::max),
        );
        let area = (q[1].0 - q[0].0) * (q[2].1 - q[0].1) - (q[2].0 - q[0].0) * (q[1].1 - q[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        for y in (ya.floor() as i64).max(0)..=(yb.ceil() as i64).min(h - 1) {
            for x in (xa.floor() as i64).max(0)..=(xb.ceil() as i64).min(w - 1) {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let e = |a: (f64, f64, f64), b: (f64, f64, f64)| {
                    ((b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)) / area
                };
                // barycentric weights of the corners opposite each edge
                let (l0, l1, l2) = (e(q[1], q[2]), e(q[2], q[0]), e(q[0], q[1]));
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = l0 * q[0].2 + l1 * q[1].2 + l2 * q[2].2;
                let i = (y * w + x) as usize;
                if z < depth[i] {
                    depth[i] = z;
                    rgb[3 * i..3 * i + 3].copy_from_slice(&c);
                }
            }
        }
    }
    rgb
}

#[cfg(test)]
mod perspective_tests {
    use super::*;
    use crate::math::Vec3;

    #[test]
    fn a_square_seen_from_above_fills_the_middle_of_the_picture() {
        let mesh = Mesh::new(
            vec![
                Vec3::new(-0.1, -0.1, 0.0),
                Vec3::new(0.1, -0.1, 0.0),
                Vec3::new(0.1, 0.1, 0.0),
                Vec3::new(-0.1, 0.1, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
            "square",
        )
        .unwrap();
        // 1 m above, looking down a hair off vertical (so that "right" is defined)
        let rgb = raster_perspective(
            &mesh,
            (101, 101),
            Vec3::new(0.0, -1e-3, 1.0),
            Vec3::new(0.0, 0.0, 0.0),
            60f64.to_radians(),
            &|_| [200, 0, 0],
        );
        let at = |x: usize, y: usize| &rgb[3 * (y * 101 + x)..3 * (y * 101 + x) + 3];
        // the square's half width 0.1 m at 1 m: 0.1 * f px, f = 50.5 / tan(30 deg)
        let half_px = 0.1 * 50.5 / 30f64.to_radians().tan();
        assert!((half_px - 8.75).abs() < 0.01);
        assert_eq!(
            at(50, 50)[0],
            200,
            "the centre is the square, facing the camera"
        );
        assert_eq!(at(50 + 7, 50)[0], 200);
        assert_eq!(at(50 + 10, 50), &BACKGROUND, "outside the square");
        assert_eq!(at(5, 5), &BACKGROUND);
    }
}
