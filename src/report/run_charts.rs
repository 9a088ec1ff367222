//! The charts of a run (scan, fusion of frames from disk, simulation), each
//! as PNG and SVG ([`super::chart`]):
//!
//! - `path`: per strategy the camera stops (numbered by view) and lights
//!   over the surface coloured by height, axes in mm, a height colour bar;
//! - `gain`: the predicted gain of the chosen light per view (nats),
//!   integer view ticks, only strategies that have gains;
//! - `sigma_histogram`: per-face sigma over the scanned faces, log bins,
//!   counts on a linear axis (an empty bin is 0), the prior sigma marked;
//! - `sigma_maps`: per-face sigma per strategy (log colour scale from the
//!   run's smallest sigma to the prior; faces a strategy did not see in
//!   grey-pink), and NBUV minus the fixed baseline;
//! - `albedo_maps`: the fused albedo per strategy (and the truth, where
//!   known), one grey scale with its colour bar; `albedo_perspective` the
//!   same in an oblique perspective view, shaded so that the relief shows;
//! - `error_maps` (truth known): fused minus true albedo per strategy, and
//!   |error| of NBUV minus |error| of the baseline;
//! - per view with candidates `views/STEM_gains`: the candidate lights on
//!   a small map coloured by predicted gain, the chosen one ringed;
//! - per view `views/STEM_rho_hat`: the descattered frame.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::chart::{
    colour_bar, tick, top_view_panel, write_chart, ChartError, ColourScale, Draw, Palette, Rasters,
    FAMILY, NO_DATA,
};
use super::run::RunView;
use super::ReportError;
use crate::geometry::Mesh;

/// One strategy as the charts show it.
#[derive(Clone, Copy)]
pub struct StrategyMaps<'a> {
    pub name: &'a str,
    /// Per-face fused albedo and its sigma.
    pub albedo: &'a [f64],
    pub sigma: &'a [f64],
    pub views: &'a [RunView],
}

/// The prior's sigma of the albedo (an unseen face keeps it).
pub fn prior_sigma() -> f64 {
    (1.0 / crate::estimate::Q_PRIOR).sqrt()
}

/// Whether a face kept the prior (no view informed it).
fn unseen(sigma: f64) -> bool {
    sigma >= prior_sigma() * (1.0 - 1e-9)
}

/// Strategy display name: NBUV and fixed in the words of the report.
pub fn display_name(name: &str) -> String {
    match name {
        "nbuv" => "NBUV".into(),
        "fixed" => "fixed baseline".into(),
        n if n.starts_with("nbuv") => n.replacen("nbuv", "NBUV", 1),
        n => n.to_string(),
    }
}

/// Indices of `names` with NBUV strategies first, then the others in
/// their order.
pub fn nbuv_first(names: &[&str]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..names.len()).collect();
    idx.sort_by_key(|&i| !names[i].starts_with("nbuv"));
    idx
}

/// The NBUV strategy and the fixed baseline to compare it with: `nbuv`
/// (or the first `nbuv*`) and `fixed` (or the first `fixed*`).
pub fn nbuv_and_baseline(names: &[&str]) -> Option<(usize, usize)> {
    let pick = |exact: &str| {
        names
            .iter()
            .position(|n| *n == exact)
            .or_else(|| names.iter().position(|n| n.starts_with(exact)))
    };
    Some((pick("nbuv")?, pick("fixed")?))
}

const SERIES: [RGBColor; 4] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 80, 190),
    RGBColor(20, 140, 60),
    RGBColor(190, 120, 0),
];

fn font(size: u32) -> FontDesc<'static> {
    (FAMILY, size).into_font()
}

/// Split `root` into `n` equal columns left of a strip `bar_w` wide (or
/// two strips). Returns the columns and the strips.
#[allow(clippy::type_complexity)]
fn columns<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    n: usize,
    bars: usize,
    bar_w: u32,
) -> (Vec<DrawingArea<DB, Shift>>, Vec<DrawingArea<DB, Shift>>) {
    let (w, _) = root.dim_in_pixel();
    let (left, right) = root.split_horizontally(w.saturating_sub(bars as u32 * bar_w) as i32);
    let cols = left.split_evenly((1, n.max(1)));
    let strips = if bars > 1 {
        right.split_evenly((1, bars))
    } else {
        vec![right]
    };
    (cols, strips)
}

/// `path`: camera stops and lights per strategy over the surface.
struct PathChart<'a> {
    mesh: &'a Mesh,
    strategies: &'a [StrategyMaps<'a>],
}

impl Draw for PathChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let (lo, hi) = self.mesh.bounds();
        let scale = ColourScale {
            lo: lo.z * 1e3,
            hi: (hi.z * 1e3).max(lo.z * 1e3 + 1e-3),
            log: false,
            palette: Palette::Viridis,
        };
        let (w, _) = root.dim_in_pixel();
        let (left, bar) = root.split_horizontally(w as i32 - 110);
        let rows = left.split_evenly((self.strategies.len().max(1), 1));
        let mesh = self.mesh;
        let height = |f: usize| {
            let c = scale.rgb(mesh.centroid(f).z * 1e3);
            // lighten: markers must stand out
            c.map(|v| (v as u16 * 3 / 5 + 100) as u8)
        };
        let mut extra: Vec<[f64; 2]> = Vec::new();
        for s in self.strategies {
            for v in s.views {
                extra.push(v.camera_xy_m);
                extra.push(v.light_xy_m);
            }
        }
        for (s, area) in self.strategies.iter().zip(&rows) {
            let caption = format!(
                "{}: camera stops and lights ({} views)",
                display_name(s.name),
                s.views.len()
            );
            let chart = top_view_panel(area, mesh, &extra, &caption, &height, rasters)?;
            draw_views(chart, s.views)?;
        }
        colour_bar(&bar, "surface height z (mm)", &scale, rasters)
    }
}

/// One strategy's panel of the `path` chart: the camera path, its stops
/// (numbered by view), the lights, view 0's light marked, and the legend.
fn draw_views<'a, DB: DrawingBackend + 'a>(
    mut chart: ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    views: &[RunView],
) -> Result<(), ChartError> {
    let mm = |p: [f64; 2]| (p[0] * 1e3, p[1] * 1e3);
    chart.draw_series(views.iter().map(|v| {
        PathElement::new(
            vec![mm(v.camera_xy_m), mm(v.light_xy_m)],
            RGBColor(90, 90, 90).stroke_width(1),
        )
    }))?;
    chart
        .draw_series(LineSeries::new(
            views.iter().map(|v| mm(v.camera_xy_m)),
            RGBColor(200, 30, 30).mix(0.5).stroke_width(1),
        ))?
        .label("camera path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RGBColor(200, 30, 30)));
    chart
        .draw_series(
            views
                .iter()
                .map(|v| Circle::new(mm(v.camera_xy_m), 5, RGBColor(200, 30, 30).filled())),
        )?
        .label("camera stop (number = view)")
        .legend(|(x, y)| Circle::new((x + 8, y), 5, RGBColor(200, 30, 30).filled()));
    let lights: Vec<_> = views.iter().skip(1).map(|v| mm(v.light_xy_m)).collect();
    if !lights.is_empty() {
        chart
            .draw_series(
                lights
                    .iter()
                    .map(|p| TriangleMarker::new(*p, 6, RGBColor(250, 200, 0).filled())),
            )?
            .label("light")
            .legend(|(x, y)| TriangleMarker::new((x + 8, y), 6, RGBColor(250, 200, 0).filled()));
    }
    if let Some(v0) = views.first() {
        chart
            .draw_series(std::iter::once(Cross::new(
                mm(v0.light_xy_m),
                6,
                RGBColor(0, 160, 200).stroke_width(3),
            )))?
            .label("light of view 0")
            .legend(|(x, y)| Cross::new((x + 8, y), 6, RGBColor(0, 160, 200).stroke_width(3)));
    }
    chart.draw_series(views.iter().map(|v| {
        EmptyElement::at(mm(v.camera_xy_m))
            + Text::new(v.view.to_string(), (6, -18), font(13).color(&BLACK))
    }))?;
    chart
        .configure_series_labels()
        .label_font(font(12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// `gain`: predicted gain of the chosen light per view.
struct GainChart<'a> {
    series: Vec<(String, Vec<(f64, f64)>)>,
    _p: std::marker::PhantomData<&'a ()>,
}

impl Draw for GainChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let pts = self.series.iter().flat_map(|(_, p)| p.iter());
        let (mut v_max, mut g_max) = (1.0f64, 0.0f64);
        for &(v, g) in pts {
            v_max = v_max.max(v);
            g_max = g_max.max(g);
        }
        let v_max = v_max as i32;
        let mut chart = ChartBuilder::on(root)
            .caption("Predicted information gain of the chosen light", font(17))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(-1i32..v_max + 1, 0.0..(g_max * 1.1).max(1e-9))?;
        chart
            .configure_mesh()
            .x_desc("view")
            .y_desc("predicted gain (nats)")
            .x_labels((v_max as usize + 3).min(30))
            .x_label_formatter(&|v| match (0..=v_max).contains(v) {
                true => v.to_string(),
                false => String::new(),
            })
            .y_label_formatter(&|v| tick(*v))
            .axis_desc_style(font(14))
            .label_style(font(13))
            .light_line_style(WHITE)
            .draw()?;
        for (i, (name, p)) in self.series.iter().enumerate() {
            let p: Vec<(i32, f64)> = p.iter().map(|&(v, g)| (v as i32, g)).collect();
            let c = SERIES[i % SERIES.len()];
            chart
                .draw_series(LineSeries::new(p.iter().copied(), c.stroke_width(2)))?
                .label(display_name(name))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            chart.draw_series(p.iter().map(|&q| Circle::new(q, 4, c.filled())))?;
        }
        chart
            .configure_series_labels()
            .label_font(font(13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        Ok(())
    }
}

/// Log-spaced histogram bin edges from 1e-3 to 10^-0.5 (past the prior).
fn sigma_bins() -> Vec<f64> {
    (0..=40)
        .map(|i| 10f64.powf(-3.0 + 2.5 * i as f64 / 40.0))
        .collect()
}

/// Per-face sigma counts in `bins` over the scanned faces.
pub fn sigma_counts(bins: &[f64], sigma: &[f64], scanned: &[bool]) -> Vec<usize> {
    let mut c = vec![0usize; bins.len().saturating_sub(1)];
    for (f, &v) in sigma.iter().enumerate() {
        if scanned.get(f).copied().unwrap_or(false) {
            if let Some(b) = bins.windows(2).position(|w| v >= w[0] && v < w[1]) {
                c[b] += 1;
            }
        }
    }
    c
}

/// `sigma_histogram`.
struct HistogramChart<'a> {
    scanned: &'a [bool],
    strategies: &'a [StrategyMaps<'a>],
}

impl Draw for HistogramChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        _rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let bins = sigma_bins();
        let counts: Vec<Vec<usize>> = self
            .strategies
            .iter()
            .map(|s| sigma_counts(&bins, s.sigma, self.scanned))
            .collect();
        let c_max = counts.iter().flatten().copied().max().unwrap_or(0).max(1);
        let (x0, x1) = (bins[0], bins[bins.len() - 1]);
        let mut chart = ChartBuilder::on(root)
            .caption("Per-face sigma over the scanned faces", font(17))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d((x0..x1).log_scale(), 0.0..c_max as f64 * 1.12)?;
        chart
            .configure_mesh()
            .x_desc("sigma of the fused albedo (log scale)")
            .y_desc("faces per bin")
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| format!("{:.0}", v))
            .axis_desc_style(font(14))
            .label_style(font(13))
            .light_line_style(WHITE)
            .draw()?;
        for (i, (s, c)) in self.strategies.iter().zip(&counts).enumerate() {
            let col = SERIES[i % SERIES.len()];
            // a step outline through the bin edges, 0 where a bin is empty
            let mut pts = vec![(bins[0], 0.0)];
            for (b, &k) in c.iter().enumerate() {
                pts.push((bins[b], k as f64));
                pts.push((bins[b + 1], k as f64));
            }
            pts.push((x1, 0.0));
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                .label(display_name(s.name))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                });
        }
        let p = prior_sigma();
        chart
            .draw_series(DashedLineSeries::new(
                vec![(p, 0.0), (p, c_max as f64 * 1.12)],
                6,
                4,
                BLACK.stroke_width(1),
            ))?
            .label(format!("prior sigma {p:.2} (face not seen)"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
        chart.draw_series(std::iter::once(Text::new(
            format!("prior {p:.2}"),
            (p * 0.72, c_max as f64 * 1.08),
            font(12),
        )))?;
        chart
            .configure_series_labels()
            .label_font(font(13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        Ok(())
    }
}

/// A row of top-view maps, each `(caption, per-face value, scale index)`,
/// `None` values drawn as [`NO_DATA`], and one colour bar per scale.
struct MapsChart<'a> {
    mesh: &'a Mesh,
    panels: Vec<(String, Vec<Option<f64>>, usize)>,
    scales: Vec<(String, ColourScale)>,
}

impl Draw for MapsChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let (cols, bars) = columns(root, self.panels.len(), self.scales.len(), 110);
        for ((caption, values, si), area) in self.panels.iter().zip(&cols) {
            let scale = self.scales[*si].1;
            let colour = |f: usize| values[f].map_or(NO_DATA, |v| scale.rgb(v));
            top_view_panel(area, self.mesh, &[], caption, &colour, rasters)?;
        }
        for ((label, scale), area) in self.scales.iter().zip(&bars) {
            colour_bar(area, label, scale, rasters)?;
        }
        Ok(())
    }
}

/// Oblique perspective views of the surface, one panel per
/// `(caption, per-face albedo)`, shaded by the view angle.
struct PerspectiveChart<'a> {
    mesh: &'a Mesh,
    panels: Vec<(String, Vec<Option<f64>>)>,
    scale: ColourScale,
}

impl Draw for PerspectiveChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        use crate::math::Vec3;
        let (cols, bars) = columns(root, self.panels.len(), 1, 110);
        let (lo, hi) = self.mesh.bounds();
        let centre = (lo + hi) * 0.5;
        let diag = (hi - lo).norm().max(1e-6);
        let hfov = 40f64.to_radians();
        let dir = Vec3::new(0.3, -1.0, 0.9).normalized();
        let eye = centre + dir * (0.5 * diag / (hfov / 2.0).tan() * 1.1);
        for ((caption, values), area) in self.panels.iter().zip(&cols) {
            let chart = ChartBuilder::on(area)
                .caption(caption, font(15))
                .margin(8)
                .build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            let (w, h) = ((xr.end - xr.start) as u32, (yr.end - yr.start) as u32);
            let scale = self.scale;
            let colour = |f: usize| values[f].map_or(NO_DATA, |v| scale.rgb(v));
            let rgb =
                super::chart::raster_perspective(self.mesh, (w, h), eye, centre, hfov, &colour);
            rasters.place(area, (xr.start, yr.start), (w, h), rgb)?;
        }
        colour_bar(&bars[0], "albedo", &self.scale, rasters)
    }
}

/// Candidate lights of one view coloured by their predicted gain.
struct CandidatesChart<'a> {
    mesh: &'a Mesh,
    title: String,
    view: &'a RunView,
}

impl Draw for CandidatesChart<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let v = self.view;
        let gains: Vec<f64> = v.candidates.iter().map(|c| c.1).collect();
        let (g0, g1) = gains
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &g| (a.min(g), b.max(g)));
        let scale = ColourScale {
            lo: g0,
            hi: if g1 > g0 { g1 } else { g0 + 1e-9 },
            log: false,
            palette: Palette::Viridis,
        };
        let (w, _) = root.dim_in_pixel();
        let (left, bar) = root.split_horizontally(w as i32 - 110);
        let mut extra: Vec<[f64; 2]> = v.candidates.iter().map(|c| c.0).collect();
        extra.push(v.camera_xy_m);
        let grey = |_f: usize| [225u8, 225, 225];
        let mut chart = top_view_panel(&left, self.mesh, &extra, &self.title, &grey, rasters)?;
        let mm = |p: [f64; 2]| (p[0] * 1e3, p[1] * 1e3);
        chart
            .draw_series(v.candidates.iter().map(|(p, g)| {
                let c = scale.rgb(*g);
                Circle::new(mm(*p), 4, RGBColor(c[0], c[1], c[2]).filled())
            }))?
            .label("candidate light (colour = predicted gain)")
            .legend(|(x, y)| Circle::new((x + 8, y), 4, RGBColor(33, 145, 140).filled()));
        chart
            .draw_series(std::iter::once(Circle::new(
                mm(v.light_xy_m),
                8,
                BLACK.stroke_width(2),
            )))?
            .label("chosen light")
            .legend(|(x, y)| Circle::new((x + 8, y), 7, BLACK.stroke_width(2)));
        chart
            .draw_series(std::iter::once(Circle::new(
                mm(v.camera_xy_m),
                5,
                RGBColor(200, 30, 30).filled(),
            )))?
            .label("camera")
            .legend(|(x, y)| Circle::new((x + 8, y), 5, RGBColor(200, 30, 30).filled()));
        chart
            .configure_series_labels()
            .label_font(font(12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
        colour_bar(&bar, "predicted gain (nats)", &scale, rasters)
    }
}

/// A frame (row 0 on top) with pixel axes and a colour bar.
struct FrameChart {
    title: String,
    label: &'static str,
    width: usize,
    height: usize,
    values: Vec<f32>,
    scale: ColourScale,
}

impl Draw for FrameChart {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        rasters: &mut Rasters,
    ) -> Result<(), ChartError> {
        let (w, _) = root.dim_in_pixel();
        let (left, bar) = root.split_horizontally(w as i32 - 110);
        let mut chart = ChartBuilder::on(&left)
            .caption(&self.title, font(15))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..self.width as f64, self.height as f64..0f64)?;
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let (rw, rh) = ((xr.end - xr.start) as u32, (yr.end - yr.start) as u32);
        let mut rgb = Vec::with_capacity((rw * rh * 3) as usize);
        for y in 0..rh {
            let sy = ((y as f64 + 0.5) / rh as f64 * self.height as f64) as usize;
            for x in 0..rw {
                let sx = ((x as f64 + 0.5) / rw as f64 * self.width as f64) as usize;
                let v = self.values[sy.min(self.height - 1) * self.width + sx.min(self.width - 1)];
                let c = if v.is_finite() {
                    self.scale.rgb(v as f64)
                } else {
                    NO_DATA
                };
                rgb.extend_from_slice(&c);
            }
        }
        rasters.place(&left, (xr.start, yr.start), (rw, rh), rgb)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("image x (px)")
            .y_desc("image y (px)")
            .x_label_formatter(&|v| format!("{:.0}", v))
            .y_label_formatter(&|v| format!("{:.0}", v))
            .axis_desc_style(font(13))
            .label_style(font(12))
            .draw()?;
        colour_bar(&bar, self.label, &self.scale, rasters)
    }
}

/// What [`write_run_charts`] wrote, by stem (each as `.png` and `.svg`).
#[derive(Debug, Clone, Default)]
pub struct RunCharts {
    /// Whole-run charts, e.g. `"path"`, `"gain"`, in the report's order.
    pub charts: Vec<String>,
    /// Per `(strategy, view)` the stems of the candidates chart and the
    /// descattered frame, where written.
    pub per_view: Vec<(String, usize, Option<String>, Option<String>)>,
}

/// Names of the whole-run charts and the file stem each is written as
/// (`nbuv simulate --out` keeps its older `positions` and `sigma`).
#[derive(Debug, Clone, Copy)]
pub struct ChartNames {
    pub path: &'static str,
    pub sigma_maps: &'static str,
}

impl Default for ChartNames {
    fn default() -> Self {
        ChartNames {
            path: "path",
            sigma_maps: "sigma_maps",
        }
    }
}

/// Write every chart of a run into `out` (strategies in the given order:
/// pass them NBUV first); `truth` per face where known. The per-view
/// charts go to `out/views/` when `per_view` is set (their descattered
/// frames read from `out/STEM_rho_hat.exr`).
pub fn write_run_charts(
    out: &Path,
    names: ChartNames,
    mesh: &Mesh,
    scanned: &[bool],
    strategies: &[StrategyMaps],
    truth: Option<&[f64]>,
    per_view: bool,
) -> Result<RunCharts, ReportError> {
    std::fs::create_dir_all(out).map_err(|e| ReportError::io(out, "create the directory", e))?;
    let nf = mesh.face_count();
    for s in strategies {
        super::check_len(s.name, s.sigma.len(), nf, "mesh face")?;
        super::check_len(s.name, s.albedo.len(), nf, "mesh face")?;
    }
    super::check_len("the scanned mask", scanned.len(), nf, "mesh face")?;
    if let Some(t) = truth {
        super::check_len("the true albedo", t.len(), nf, "mesh face")?;
    }
    let (lo, hi) = mesh.bounds();
    let aspect = ((hi.y - lo.y) / (hi.x - lo.x).max(1e-9)).clamp(0.3, 3.0);
    let panel_w = 440u32;
    let names_v: Vec<&str> = strategies.iter().map(|s| s.name).collect();
    let run = RunChartsInput {
        out,
        mesh,
        scanned,
        strategies,
        nf,
        aspect,
        panel_w,
        panel_h: (panel_w as f64 * aspect) as u32 + 90,
        pair: nbuv_and_baseline(&names_v),
    };
    let mut charts = RunCharts::default();
    run.path_chart(names.path, &mut charts)?;
    run.gain_chart(&mut charts)?;
    run.sigma_charts(names.sigma_maps, &mut charts)?;
    run.albedo_charts(truth, &mut charts)?;
    if let Some(t) = truth {
        run.error_maps(t, &mut charts)?;
    }
    if per_view {
        run.per_view_charts(&mut charts)?;
    }
    Ok(charts)
}

/// The grey scale of albedo, 0 to 1.
const GREY: ColourScale = ColourScale {
    lo: 0.0,
    hi: 1.0,
    log: false,
    palette: Palette::Grey,
};

/// The largest magnitude among the known values (at least 1e-9): the
/// half-range of a diverging scale.
fn max_abs<'v>(values: impl Iterator<Item = &'v Option<f64>>) -> f64 {
    values
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-9)
}

/// A diverging scale from `-m` to `m`.
fn diverging(m: f64) -> ColourScale {
    ColourScale {
        lo: -m,
        hi: m,
        log: false,
        palette: Palette::Diverging,
    }
}

/// A panel of a maps chart: its caption, a value per face (`None`: not
/// seen), the colour bar it uses.
type Panel = (String, Vec<Option<f64>>, usize);

/// What every chart of [`write_run_charts`] draws from.
struct RunChartsInput<'a> {
    out: &'a Path,
    mesh: &'a Mesh,
    scanned: &'a [bool],
    strategies: &'a [StrategyMaps<'a>],
    nf: usize,
    /// Height over width of the mesh's footprint (clamped).
    aspect: f64,
    panel_w: u32,
    panel_h: u32,
    /// NBUV and the baseline, when both ran: their difference maps.
    pair: Option<(usize, usize)>,
}

impl RunChartsInput<'_> {
    /// Width and height of a maps chart of `panels` panels and `bars`
    /// colour bars.
    fn size(&self, panels: usize, bars: usize) -> (u32, u32) {
        (
            panels as u32 * self.panel_w + bars as u32 * 110,
            self.panel_h,
        )
    }

    /// The camera and light path of each strategy over the mesh.
    fn path_chart(&self, stem: &str, charts: &mut RunCharts) -> Result<(), ReportError> {
        let n = self.strategies.len().max(1) as u32;
        write_chart(
            self.out,
            stem,
            (720 + 110, n * (620.0 * self.aspect) as u32 + n * 90),
            &PathChart {
                mesh: self.mesh,
                strategies: self.strategies,
            },
        )?;
        charts.charts.push(stem.into());
        Ok(())
    }

    /// The predicted gain of each view (strategies that predict one).
    fn gain_chart(&self, charts: &mut RunCharts) -> Result<(), ReportError> {
        let gains: Vec<(String, Vec<(f64, f64)>)> = self
            .strategies
            .iter()
            .map(|s| {
                let p: Vec<(f64, f64)> = s
                    .views
                    .iter()
                    .filter_map(|v| v.predicted_gain.map(|g| (v.view as f64, g)))
                    .collect();
                (s.name.to_string(), p)
            })
            .filter(|(_, p)| !p.is_empty())
            .collect();
        if !gains.is_empty() {
            write_chart(
                self.out,
                "gain",
                (720, 440),
                &GainChart {
                    series: gains,
                    _p: std::marker::PhantomData,
                },
            )?;
            charts.charts.push("gain".into());
        }
        Ok(())
    }

    /// Sigma maps on one log scale from the run's smallest sigma to the
    /// prior (and NBUV minus the baseline), and the sigma histogram.
    fn sigma_charts(&self, stem: &str, charts: &mut RunCharts) -> Result<(), ReportError> {
        let strategies = self.strategies;
        let prior = prior_sigma();
        let s_min = strategies
            .iter()
            .flat_map(|s| s.sigma.iter().copied())
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold(prior, f64::min);
        let sig_scale = ColourScale {
            lo: s_min.min(prior * 0.5),
            hi: prior,
            log: true,
            palette: Palette::Viridis,
        };
        let mut panels: Vec<Panel> = strategies
            .iter()
            .map(|s| {
                (
                    format!("{}: sigma (grey-pink: not seen)", display_name(s.name)),
                    s.sigma.iter().map(|&v| (!unseen(v)).then_some(v)).collect(),
                    0,
                )
            })
            .collect();
        let mut scales = vec![("sigma of the fused albedo".to_string(), sig_scale)];
        if let Some((a, b)) = self.pair {
            let (sa, sb) = (strategies[a].sigma, strategies[b].sigma);
            let d: Vec<Option<f64>> = (0..self.nf)
                .map(|f| (!(unseen(sa[f]) && unseen(sb[f]))).then(|| sa[f] - sb[f]))
                .collect();
            let m = max_abs(d.iter());
            panels.push((
                format!(
                    "sigma {} minus {} (blue: NBUV more certain)",
                    display_name(strategies[a].name),
                    strategies[b].name
                ),
                d,
                1,
            ));
            scales.push(("sigma difference".to_string(), diverging(m)));
        }
        write_chart(
            self.out,
            stem,
            self.size(panels.len(), scales.len()),
            &MapsChart {
                mesh: self.mesh,
                panels,
                scales,
            },
        )?;
        charts.charts.push(stem.into());
        write_chart(
            self.out,
            "sigma_histogram",
            (720, 440),
            &HistogramChart {
                scanned: self.scanned,
                strategies,
            },
        )?;
        charts.charts.push("sigma_histogram".into());
        Ok(())
    }

    /// The fused albedo (and the truth), from above and oblique.
    fn albedo_charts(
        &self,
        truth: Option<&[f64]>,
        charts: &mut RunCharts,
    ) -> Result<(), ReportError> {
        let mut panels = Vec::new();
        if let Some(t) = truth {
            panels.push((
                "true albedo".to_string(),
                t.iter().map(|&v| Some(v)).collect::<Vec<_>>(),
                0,
            ));
        }
        for s in self.strategies {
            panels.push((
                format!(
                    "{}: fused albedo (grey-pink: not seen)",
                    display_name(s.name)
                ),
                (0..self.nf)
                    .map(|f| (!unseen(s.sigma[f])).then_some(s.albedo[f]))
                    .collect(),
                0,
            ));
        }
        let perspective: Vec<(String, Vec<Option<f64>>)> = panels
            .iter()
            .map(|(c, v, _)| {
                (
                    c.replace("fused albedo", "fused albedo, oblique view"),
                    v.clone(),
                )
            })
            .collect();
        write_chart(
            self.out,
            "albedo_maps",
            self.size(panels.len(), 1),
            &MapsChart {
                mesh: self.mesh,
                panels,
                scales: vec![("albedo".into(), GREY)],
            },
        )?;
        charts.charts.push("albedo_maps".into());
        write_chart(
            self.out,
            "albedo_perspective",
            (
                perspective.len() as u32 * self.panel_w + 110,
                (self.panel_w as f64 * 0.75) as u32 + 40,
            ),
            &PerspectiveChart {
                mesh: self.mesh,
                panels: perspective,
                scale: GREY,
            },
        )?;
        charts.charts.push("albedo_perspective".into());
        Ok(())
    }

    /// Fused minus true albedo per strategy (and NBUV's |error| minus the
    /// baseline's).
    fn error_maps(&self, t: &[f64], charts: &mut RunCharts) -> Result<(), ReportError> {
        let strategies = self.strategies;
        let err = |s: &StrategyMaps, f: usize| (!unseen(s.sigma[f])).then(|| s.albedo[f] - t[f]);
        let mut panels: Vec<Panel> = strategies
            .iter()
            .map(|s| {
                (
                    format!("{}: fused minus true albedo", display_name(s.name)),
                    (0..self.nf).map(|f| err(s, f)).collect(),
                    0,
                )
            })
            .collect();
        let m = max_abs(panels.iter().flat_map(|p| p.1.iter()));
        let mut scales = vec![("albedo error".to_string(), diverging(m))];
        if let Some((a, b)) = self.pair {
            let d: Vec<Option<f64>> = (0..self.nf)
                .map(|f| match (err(&strategies[a], f), err(&strategies[b], f)) {
                    (Some(x), Some(y)) => Some(x.abs() - y.abs()),
                    _ => None,
                })
                .collect();
            let m2 = max_abs(d.iter());
            panels.push((
                format!(
                    "|error| {} minus |error| {} (blue: NBUV closer)",
                    display_name(strategies[a].name),
                    strategies[b].name
                ),
                d,
                1,
            ));
            scales.push(("|error| difference".into(), diverging(m2)));
        }
        write_chart(
            self.out,
            "error_maps",
            self.size(panels.len(), scales.len()),
            &MapsChart {
                mesh: self.mesh,
                panels,
                scales,
            },
        )?;
        charts.charts.push("error_maps".into());
        Ok(())
    }

    /// Per view into `views/`: the candidates' gains and the descattered
    /// frame (where its EXR is in the run).
    fn per_view_charts(&self, charts: &mut RunCharts) -> Result<(), ReportError> {
        let views_dir = self.out.join("views");
        std::fs::create_dir_all(&views_dir)
            .map_err(|e| ReportError::io(&views_dir, "create the directory", e))?;
        for s in self.strategies {
            for v in s.views {
                let base = v.stem.rsplit('/').next().unwrap_or(&v.stem).to_string();
                let gains = if v.candidates.is_empty() {
                    None
                } else {
                    let stem = format!("{base}_gains");
                    write_chart(
                        &views_dir,
                        &stem,
                        (560, 430),
                        &CandidatesChart {
                            mesh: self.mesh,
                            title: format!(
                                "{} view {}: {} candidate lights",
                                display_name(s.name),
                                v.view,
                                v.candidates.len()
                            ),
                            view: v,
                        },
                    )?;
                    Some(format!("views/{stem}"))
                };
                let frame = self.frame_chart(&views_dir, s, v, &base)?;
                charts
                    .per_view
                    .push((s.name.to_string(), v.view, gains, frame));
            }
        }
        Ok(())
    }

    /// The descattered frame of view `v`, if its EXR is in the run.
    fn frame_chart(
        &self,
        views_dir: &Path,
        s: &StrategyMaps,
        v: &RunView,
        base: &str,
    ) -> Result<Option<String>, ReportError> {
        let exr = self.out.join(format!("{}_rho_hat.exr", v.stem));
        match crate::io::read_exr_f32(&exr) {
            Ok((iw, ih, values)) if iw > 0 && ih > 0 => {
                let stem = format!("{base}_rho_hat");
                write_chart(
                    views_dir,
                    &stem,
                    (520, ((400.0 * ih as f64 / iw as f64) as u32 + 80).min(900)),
                    &FrameChart {
                        title: format!(
                            "{} view {}: descattered albedo estimate",
                            display_name(s.name),
                            v.view
                        ),
                        label: "albedo estimate",
                        width: iw,
                        height: ih,
                        values,
                        scale: GREY,
                    },
                )?;
                Ok(Some(format!("views/{stem}")))
            }
            _ => Ok(None),
        }
    }
}
