//! A run's plots and its `report.html`, for a scan and for a fusion of
//! frames from disk alike: `path.png` (cameras and lights over the mesh),
//! `gain.png` (predicted gain per view, when the views were planned),
//! `sigma_histogram.png` and `sigma_maps.png` (per-face sigma).

use std::path::Path;

use super::top_view::{positions_png, sigma_png, PathPanel};
use crate::fuse::StrategySummary;
use crate::geometry::Mesh;
use crate::io::OutputError;

/// One view as the plots and the report show it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunView {
    pub view: usize,
    /// World x, y of the camera and of the light, m.
    pub camera_xy_m: [f64; 2],
    pub light_xy_m: [f64; 2],
    /// Camera and light positions as the report's table gives them.
    pub camera_label: String,
    pub light_label: String,
    pub predicted_gain: Option<f64>,
    /// The view's frame, as a link from the run directory.
    pub frame_href: String,
    /// Stem of the view's `_rho_hat.exr` and `_sigma.exr`, from the run
    /// directory.
    pub stem: String,
}

/// One strategy of a run.
pub struct RunStrategy<'a> {
    pub name: &'a str,
    pub summary: &'a StrategySummary,
    /// Per-face fused sigma.
    pub sigma: &'a [f64],
    pub views: &'a [RunView],
}

/// What the report's header says.
pub struct RunHeader<'a> {
    /// e.g. "nbuv scan".
    pub title: &'a str,
    /// One line under the title, e.g. the rig file and the scanned faces.
    pub subtitle: String,
    /// Header of the position columns, e.g. "camera mm".
    pub camera_column: &'a str,
    pub light_column: &'a str,
    /// Further files to link, `(href, text)`, e.g. `("summary.json",
    /// "summary.json")`.
    pub links: Vec<(&'a str, &'a str)>,
}

const COLORS: [[u8; 3]; 4] = [[220, 40, 30], [40, 90, 200], [30, 160, 60], [200, 140, 0]];

/// Write the run's plots into `out`; returns the file names written.
pub fn write_run_plots(
    out: &Path,
    mesh: &Mesh,
    scanned: &[bool],
    strategies: &[RunStrategy],
) -> Result<Vec<&'static str>, OutputError> {
    use crate::io::plot::{xy_plot, PlotSpec, Series};
    let spec = |title, x, y, log_y| PlotSpec {
        title,
        x_label: x,
        y_label: y,
        log_x: false,
        log_y,
        width: 640,
        height: 420,
    };
    let mut written = Vec::new();
    let panels: Vec<PathPanel> = strategies
        .iter()
        .map(|s| PathPanel {
            name: s.name.to_string(),
            stops: s
                .views
                .iter()
                .map(|v| (v.camera_xy_m, v.light_xy_m))
                .collect(),
        })
        .collect();
    positions_png(&out.join("path.png"), mesh, &panels)?;
    written.push("path.png");
    let gains: Vec<(String, Vec<(f64, f64)>)> = strategies
        .iter()
        .map(|s| {
            (
                s.name.to_uppercase(),
                s.views
                    .iter()
                    .filter_map(|v| v.predicted_gain.map(|g| (v.view as f64, g)))
                    .collect(),
            )
        })
        .collect();
    if gains.iter().any(|(_, p)| !p.is_empty()) {
        let series: Vec<Series> = gains
            .iter()
            .enumerate()
            .map(|(i, (n, p))| Series {
                name: n,
                points: p,
                color: COLORS[i % 4],
                line: true,
            })
            .collect();
        xy_plot(
            out.join("gain.png"),
            &spec(
                "PREDICTED GAIN OF THE CHOSEN LIGHT",
                "VIEW",
                "GAIN NATS",
                false,
            ),
            &series,
        )?;
        written.push("gain.png");
    }
    sigma_histogram(out, scanned, strategies)?;
    written.push("sigma_histogram.png");
    let sg: Vec<(&str, &[f64])> = strategies.iter().map(|s| (s.name, s.sigma)).collect();
    sigma_png(&out.join("sigma_maps.png"), mesh, &sg)?;
    written.push("sigma_maps.png");
    Ok(written)
}

/// Histogram of the per-face sigma over the scanned faces (log bins).
fn sigma_histogram(
    out: &Path,
    scanned: &[bool],
    strategies: &[RunStrategy],
) -> Result<(), OutputError> {
    use crate::io::plot::{xy_plot, PlotSpec, Series};
    let bins: Vec<f64> = (0..=40)
        .map(|i| 10f64.powf(-3.0 + 2.5 * i as f64 / 40.0))
        .collect();
    let hist: Vec<(String, Vec<(f64, f64)>)> = strategies
        .iter()
        .map(|s| {
            let mut c = vec![0.0f64; bins.len() - 1];
            for (f, &v) in s.sigma.iter().enumerate() {
                if scanned[f] {
                    if let Some(b) = bins.windows(2).position(|w| v >= w[0] && v < w[1]) {
                        c[b] += 1.0;
                    }
                }
            }
            let pts = c
                .iter()
                .enumerate()
                .map(|(b, &k)| ((bins[b] * bins[b + 1]).sqrt(), k.max(0.5)))
                .collect();
            (s.name.to_uppercase(), pts)
        })
        .collect();
    let series: Vec<Series> = hist
        .iter()
        .enumerate()
        .map(|(i, (n, p))| Series {
            name: n,
            points: p,
            color: COLORS[i % 4],
            line: true,
        })
        .collect();
    let spec = PlotSpec {
        title: "PER-FACE SIGMA OVER THE SCANNED FACES",
        x_label: "SIGMA",
        y_label: "FACES",
        log_x: true,
        log_y: true,
        width: 640,
        height: 420,
    };
    xy_plot(out.join("sigma_histogram.png"), &spec, &series)
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |r| format!("{r:.digits$}"))
}

/// A self-contained `report.html` linking the run's outputs.
pub fn write_run_report(
    out: &Path,
    header: &RunHeader,
    strategies: &[RunStrategy],
    plots: &[&str],
) -> std::io::Result<()> {
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{0}</title>\
         <style>body{{font-family:sans-serif;margin:2em}}td,th{{padding:4px 10px;border-bottom:1px solid #ddd}}</style>\
         </head><body><h1>{0}</h1><p>{1}</p>",
        header.title, header.subtitle
    );
    html += "<table><tr><th>strategy</th><th>total uncertainty U</th><th>entropy</th><th>albedo RMSE</th>\
             <th>albedo bias</th><th>z mean</th><th>z std</th><th>outputs</th></tr>";
    for s in strategies {
        let (name, st) = (s.name, s.summary);
        html += &format!(
            "<tr><td>{name}</td><td>{:.3}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>\
             <a href=\"{name}.obj\">textured mesh (OBJ)</a> &middot; <a href=\"{name}_albedo.png\">albedo</a> &middot; \
             <a href=\"{name}_sigma.png\">sigma</a> &middot; <a href=\"{name}_faces.ply\">PLY</a></td></tr>",
            st.total_uncertainty,
            st.entropy,
            fmt_opt(st.albedo_rmse, 4),
            fmt_opt(st.albedo_bias, 4),
            fmt_opt(st.z_mean, 2),
            fmt_opt(st.z_std, 2),
        );
    }
    html += "</table><h2>Plots</h2><p>";
    for p in plots {
        html += &format!("<img src=\"{p}\" alt=\"{p}\"> ");
    }
    html += "</p><p>";
    html += &plots
        .iter()
        .map(|p| format!("<a href=\"{p}\">{p}</a>"))
        .collect::<Vec<_>>()
        .join(" &middot; ");
    html += "</p><h2>Views</h2><p>";
    html += &header
        .links
        .iter()
        .map(|(href, text)| format!("<a href=\"{href}\">{text}</a>"))
        .collect::<Vec<_>>()
        .join(" &middot; ");
    html += "</p>";
    for s in strategies {
        html += &format!(
            "<h3>{}</h3><table><tr><th>view</th><th>{}</th><th>{}</th><th>predicted gain</th><th>frame</th></tr>",
            s.name, header.camera_column, header.light_column
        );
        for v in s.views {
            html += &format!(
                "<tr><td>{view}</td><td>{camera}</td><td>{light}</td><td>{gain}</td><td><a href=\"{frame}\">frame</a> &middot; \
                 <a href=\"{stem}_rho_hat.exr\">rho_hat</a> &middot; <a href=\"{stem}_sigma.exr\">sigma</a></td></tr>",
                view = v.view,
                camera = v.camera_label,
                light = v.light_label,
                gain = fmt_opt(v.predicted_gain, 1),
                frame = v.frame_href,
                stem = v.stem,
            );
        }
        html += "</table>";
    }
    html += "</body></html>\n";
    std::fs::write(out.join("report.html"), html)
}
