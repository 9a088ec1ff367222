//! Small PNG plots (scatter and line series with labelled axes), written
//! without a plotting library: a raster canvas, a 5 x 7 pixel font, linear
//! or logarithmic axes.

use std::path::Path;

use super::png::write_png_rgb8;
use super::OutputError;

/// A raster image, RGB8, row-major.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// 5 x 7 glyphs: 7 rows of 5 cells per character, row after row ('#' = ink).
fn glyph(c: char) -> Option<&'static str> {
    Some(match c.to_ascii_uppercase() {
        '0' => " ### #   ##  ### # ###  ##   # ### ",
        '1' => "  #   ##    #    #    #    #   ### ",
        '2' => " ### #   #    #   #   #   #   #####",
        '3' => "#####   #   #     #     ##   # ### ",
        '4' => "   #   ##  # # #  # #####   #    # ",
        '5' => "######    ####     #    ##   # ### ",
        '6' => "  ##  #   #    #### #   ##   # ### ",
        '7' => "#####    #   #   #   #    #    #   ",
        '8' => " ### #   ##   # ### #   ##   # ### ",
        '9' => " ### #   ##   # ####    #   #  ##  ",
        'A' => " ### #   ##   #######   ##   ##   #",
        'B' => "#### #   ##   ##### #   ##   ##### ",
        'C' => " ### #   ##    #    #    #   # ### ",
        'D' => "###  #  # #   ##   ##   ##  # ###  ",
        'E' => "######    #    #### #    #    #####",
        'F' => "######    #    #### #    #    #    ",
        'G' => " ### #   ##    # ####   ##   # ####",
        'H' => "#   ##   ##   #######   ##   ##   #",
        'I' => " ###   #    #    #    #    #   ### ",
        'J' => "  ###   #    #    #    # #  #  ##  ",
        'K' => "#   ##  # # #  ##   # #  #  # #   #",
        'L' => "#    #    #    #    #    #    #####",
        'M' => "#   ### ### # ##   ##   ##   ##   #",
        'N' => "#   ##   ###  ## # ##  ###   ##   #",
        'O' => " ### #   ##   ##   ##   ##   # ### ",
        'P' => "#### #   ##   ##### #    #    #    ",
        'Q' => " ### #   ##   ##   ## # ##  #  ## #",
        'R' => "#### #   ##   ##### # #  #  # #   #",
        'S' => " #####    #     ###     #    ##### ",
        'T' => "#####  #    #    #    #    #    #  ",
        'U' => "#   ##   ##   ##   ##   ##   # ### ",
        'V' => "#   ##   ##   ##   ##   # # #   #  ",
        'W' => "#   ##   ##   ## # ## # ## # # # # ",
        'X' => "#   ##   # # #   #   # # #   ##   #",
        'Y' => "#   ##   # # #   #    #    #    #  ",
        'Z' => "#####    #   #   #   #   #    #####",
        '.' => "                          ##   ##  ",
        ',' => "                     ##    #   #   ",
        '-' => "               #####               ",
        '+' => "       #    #  #####  #    #       ",
        '/' => "    #    #   #   #   #   #    #    ",
        '(' => "   #   #   #    #    #     #     # ",
        ')' => " #     #     #    #    #   #   #   ",
        ':' => "      ##   ##        ##   ##       ",
        '%' => "##   ##  #   #   #   #   #  ##   ##",
        '=' => "          #####     #####          ",
        '^' => "  #   # # #   #                    ",
        '_' => "                              #####",
        '*' => "     # # # ### ##### ### # # #     ",
        ' ' => "                                   ",
        _ => return None,
    })
}

impl Canvas {
    /// A white canvas.
    pub fn new(width: usize, height: usize) -> Self {
        Canvas {
            width,
            height,
            rgb: vec![255; width * height * 3],
        }
    }

    /// A canvas filled with `bg`.
    pub fn filled(width: usize, height: usize, bg: [u8; 3]) -> Self {
        Canvas {
            width,
            height,
            rgb: bg
                .iter()
                .copied()
                .cycle()
                .take(width * height * 3)
                .collect(),
        }
    }

    /// A filled disc of radius `r` pixels centred on (x, y).
    pub fn disc(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.set(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }

    /// Paste `other` with its top-left corner at (x0, y0).
    pub fn blit(&mut self, other: &Canvas, x0: usize, y0: usize) {
        for y in 0..other.height {
            for x in 0..other.width {
                let k = 3 * (y * other.width + x);
                let c = [other.rgb[k], other.rgb[k + 1], other.rgb[k + 2]];
                self.set((x0 + x) as i64, (y0 + y) as i64, c);
            }
        }
    }

    /// Set one pixel (ignored outside).
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let k = 3 * (y as usize * self.width + x as usize);
            self.rgb[k..k + 3].copy_from_slice(&c);
        }
    }

    /// A straight line (Bresenham).
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let (mut x0, mut y0) = (a.0.round() as i64, a.1.round() as i64);
        let (x1, y1) = (b.0.round() as i64, b.1.round() as i64);
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let mut err = dx + dy;
        for _ in 0..10_000 {
            self.set(x0, y0, c);
            if x0 == x1 && y0 == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x0 += sx;
            }
            if e2 <= dx {
                err += dx;
                y0 += sy;
            }
        }
    }

    /// A filled square of side `2 r + 1` centred on (x, y).
    pub fn dot(&mut self, x: f64, y: f64, r: i64, c: [u8; 3]) {
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        for j in -r..=r {
            for i in -r..=r {
                self.set(cx + i, cy + j, c);
            }
        }
    }

    /// Text with its top-left corner at (x, y), 6 pixels per character.
    pub fn text(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        for (n, ch) in s.chars().enumerate() {
            let Some(g) = glyph(ch).or_else(|| glyph('*')) else {
                continue;
            };
            for (k, cell) in g.chars().enumerate() {
                if cell == '#' {
                    self.set(x + 6 * n as i64 + (k % 5) as i64, y + (k / 5) as i64, c);
                }
            }
        }
    }

    /// Text rotated a quarter turn (reading upwards), bottom-left at (x, y).
    pub fn text_up(&mut self, x: i64, y: i64, s: &str, c: [u8; 3]) {
        for (n, ch) in s.chars().enumerate() {
            let Some(g) = glyph(ch).or_else(|| glyph('*')) else {
                continue;
            };
            for (k, cell) in g.chars().enumerate() {
                if cell == '#' {
                    let (gx, gy) = ((k % 5) as i64, (k / 5) as i64);
                    self.set(x + gy, y - 6 * n as i64 - gx, c);
                }
            }
        }
    }

    /// Write as an RGB PNG.
    pub fn write_png(&self, path: impl AsRef<Path>) -> Result<(), OutputError> {
        write_png_rgb8(path, self.width, self.height, &self.rgb)
    }
}

/// One data series of a plot.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    pub name: &'a str,
    pub points: &'a [(f64, f64)],
    pub color: [u8; 3],
    /// Join the points with lines (else dots).
    pub line: bool,
}

/// A plot's frame and labels.
#[derive(Debug, Clone)]
pub struct PlotSpec<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub width: usize,
    pub height: usize,
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// `v` on an axis' own scale: its log10 on a log axis.
fn scaled(log: bool, v: f64) -> f64 {
    if log {
        v.log10()
    } else {
        v
    }
}

/// Whether a point can be drawn: finite, and positive on a log axis.
fn plottable(spec: &PlotSpec, p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && (!spec.log_x || p.0 > 0.0) && (!spec.log_y || p.1 > 0.0)
}

/// The axes' ranges on their own scales (x0, x1, y0, y1): the drawable
/// points' extent (the unit square without any), widened to at least 1
/// where it is flat, plus a margin of 4% in x and 6% in y.
fn axis_ranges(spec: &PlotSpec, series: &[Series]) -> (f64, f64, f64, f64) {
    let tx = |v: f64| scaled(spec.log_x, v);
    let ty = |v: f64| scaled(spec.log_y, v);
    let ok = |p: &(f64, f64)| plottable(spec, p);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for p in s.points.iter().filter(|p| ok(p)) {
            x0 = x0.min(tx(p.0));
            x1 = x1.max(tx(p.0));
            y0 = y0.min(ty(p.1));
            y1 = y1.max(ty(p.1));
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    if y1 - y0 < 1e-12 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let (mx, my) = (0.04 * (x1 - x0), 0.06 * (y1 - y0));
    (x0 - mx, x1 + mx, y0 - my, y1 + my)
}

/// The axis lines, the title and the axis labels around the plot area
/// (`left`, `top`, width `pw`, height `ph`, in pixels).
fn draw_frame(
    c: &mut Canvas,
    spec: &PlotSpec,
    (left, top, pw, ph): (f64, f64, f64, f64),
    ink: [u8; 3],
) {
    let h = c.height;
    c.line((left, top), (left, top + ph), ink);
    c.line((left, top + ph), (left + pw, top + ph), ink);
    c.text(left as i64, 8, spec.title, ink);
    let xl = spec.x_label;
    c.text(
        (left + pw / 2.0) as i64 - 3 * xl.len() as i64,
        h as i64 - 16,
        xl,
        ink,
    );
    c.text_up(
        6,
        (top + ph / 2.0) as i64 + 3 * spec.y_label.len() as i64,
        spec.y_label,
        ink,
    );
}

/// Draw the series on labelled axes (ranges from the data; log axes drop
/// non-positive values) and write a PNG.
pub fn xy_plot(
    path: impl AsRef<Path>,
    spec: &PlotSpec,
    series: &[Series],
) -> Result<(), OutputError> {
    let tx = |v: f64| scaled(spec.log_x, v);
    let ty = |v: f64| scaled(spec.log_y, v);
    let ok = |p: &(f64, f64)| plottable(spec, p);
    let (x0, x1, y0, y1) = axis_ranges(spec, series);
    let (w, h) = (spec.width.max(200), spec.height.max(150));
    let (left, right, top, bottom) = (70.0, 20.0, 30.0, 45.0);
    let pw = w as f64 - left - right;
    let ph = h as f64 - top - bottom;
    let px = |v: f64| left + (tx(v) - x0) / (x1 - x0) * pw;
    let py = |v: f64| top + (y1 - ty(v)) / (y1 - y0) * ph;
    let mut c = Canvas::new(w, h);
    let (ink, grid) = ([0, 0, 0], [225, 225, 225]);
    // ticks and grid: 5 per axis, at round values in the axis' own scale
    for k in 0..=5 {
        let fx = x0 + (x1 - x0) * k as f64 / 5.0;
        let fy = y0 + (y1 - y0) * k as f64 / 5.0;
        let sx = left + pw * k as f64 / 5.0;
        let sy = top + ph - ph * k as f64 / 5.0;
        c.line((sx, top), (sx, top + ph), grid);
        c.line((left, sy), (left + pw, sy), grid);
        let vx = if spec.log_x { 10f64.powf(fx) } else { fx };
        let vy = if spec.log_y { 10f64.powf(fy) } else { fy };
        let lx = fmt_tick(vx);
        c.text(
            sx as i64 - 3 * lx.len() as i64,
            (top + ph) as i64 + 6,
            &lx,
            ink,
        );
        let ly = fmt_tick(vy);
        c.text(
            left as i64 - 6 - 6 * ly.len() as i64,
            sy as i64 - 3,
            &ly,
            ink,
        );
    }
    draw_frame(&mut c, spec, (left, top, pw, ph), ink);
    for (n, s) in series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| ok(p))
            .map(|p| (px(p.0), py(p.1)))
            .collect();
        if s.line {
            for win in pts.windows(2) {
                c.line(win[0], win[1], s.color);
            }
        } else {
            for &(x, y) in &pts {
                c.dot(x, y, 1, s.color);
            }
        }
        // legend
        let ly = top as i64 + 6 + 12 * n as i64;
        let lx = (left + pw) as i64 - 6 * s.name.len() as i64 - 22;
        c.dot(lx as f64 + 5.0, ly as f64 + 3.0, 2, s.color);
        c.text(lx + 14, ly, s.name, ink);
    }
    c.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_five_by_seven() {
        for ch in "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ.,-+/():%=^_* ".chars() {
            assert_eq!(glyph(ch).map(|g| g.len()), Some(35), "glyph {ch:?}");
        }
    }

    #[test]
    fn a_plot_is_written_and_the_series_lands_where_it_should() {
        let dir = tempfile::tempdir().unwrap();
        let pts: Vec<(f64, f64)> = (1..=50).map(|i| (i as f64, (i * i) as f64)).collect();
        let spec = PlotSpec {
            title: "PTC",
            x_label: "mean DN",
            y_label: "variance DN^2",
            log_x: true,
            log_y: true,
            width: 400,
            height: 300,
        };
        let path = dir.path().join("p.png");
        xy_plot(
            &path,
            &spec,
            &[Series {
                name: "tiles",
                points: &pts,
                color: [200, 0, 0],
                line: false,
            }],
        )
        .unwrap();
        let img = crate::io::png::read_png(&path).unwrap();
        assert_eq!((img.width, img.height), (400, 300));
        // y = x^2 on log-log axes is a straight line: red dots lie on the
        // diagonal of the plot area (ignoring the legend in the top right)
        let mut red = 0;
        for y in 60..255 {
            for x in 75..380 {
                let k = 3 * (y * 400 + x);
                if img.samples[k] == 200 && img.samples[k + 1] == 0 {
                    red += 1;
                }
            }
        }
        assert!(red > 100, "red pixels {red}");
    }
}
