//! The charts of `nbuv simulate --out` (the same as a scan's, see
//! [`super::run_charts`]): `positions` (camera stops and lights over the
//! surface), `sigma` (per-face sigma per strategy and NBUV minus the
//! fixed baseline), `gain`, `sigma_histogram`, `albedo_maps` (the truth
//! and the fused albedo) and `error_maps`, each as PNG and SVG. The mesh
//! is rasterised from above by [`super::chart::raster_top_view`].

use std::path::{Path, PathBuf};

use super::run::RunView;
use super::run_charts::{nbuv_first, write_run_charts, ChartNames, StrategyMaps};
use super::ReportError;
use crate::geometry::Surface;
use crate::plan::simulate::SimReport;

/// Write the charts of a simulation of `surface` into `dir`; returns the
/// paths of their PNGs.
pub fn write_plots(
    dir: &Path,
    report: &SimReport,
    surface: &Surface,
) -> Result<Vec<PathBuf>, ReportError> {
    let mesh = &surface.mesh;
    let views: Vec<Vec<RunView>> = report
        .strategies
        .iter()
        .map(|s| {
            s.views
                .iter()
                .map(|v| RunView {
                    view: v.index,
                    camera_xy_m: [v.camera_position_m[0], v.camera_position_m[1]],
                    light_xy_m: [v.light_position_m[0], v.light_position_m[1]],
                    camera_label: String::new(),
                    light_label: String::new(),
                    predicted_gain: v.predicted_gain,
                    candidates: Vec::new(),
                    frame_href: String::new(),
                    stem: String::new(),
                })
                .collect()
        })
        .collect();
    let names: Vec<&str> = report.strategies.iter().map(|s| s.name.as_str()).collect();
    let maps: Vec<StrategyMaps> = nbuv_first(&names)
        .into_iter()
        .map(|i| StrategyMaps {
            name: &report.strategies[i].name,
            albedo: &report.strategies[i].rho,
            sigma: &report.strategies[i].sigma,
            views: &views[i],
        })
        .collect();
    let scanned: Vec<bool> = (0..mesh.face_count())
        .map(|f| report.strategies.iter().any(|s| s.q_sum[f] > 0.0))
        .collect();
    let truth: Vec<f64> = (0..mesh.face_count())
        .map(|f| surface.face_mean_albedo(f))
        .collect();
    let charts = write_run_charts(
        dir,
        ChartNames {
            path: "positions",
            sigma_maps: "sigma",
        },
        mesh,
        &scanned,
        &maps,
        Some(&truth),
        false,
    )?;
    Ok(charts
        .charts
        .iter()
        .map(|c| dir.join(format!("{c}.png")))
        .collect())
}
