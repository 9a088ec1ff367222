//! A run's charts and its `report.html`, for a scan, a fusion of frames
//! from disk and a simulation alike (the charts: [`super::run_charts`]).
//!
//! The report puts NBUV first: the headline figures with their units and
//! the change against the fixed baseline, the fused albedo as pictures,
//! the run's context (date, version, rig, simulated or real backends,
//! calibration files, every warning of the run), the charts and per view
//! the chosen light among the candidates and the descattered frame. Every
//! file it refers to lies in the run directory: the folder works offline.

use std::path::Path;

use super::run_charts::{
    display_name, nbuv_and_baseline, nbuv_first, write_run_charts, ChartNames, RunCharts,
    StrategyMaps,
};
use super::ReportError;
use crate::fuse::StrategySummary;
use crate::geometry::Mesh;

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
    /// The candidate lights the planner weighed: world x, y (m) and the
    /// predicted gain (nats); empty where the light was not chosen.
    pub candidates: Vec<([f64; 2], f64)>,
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
    /// Per-face fused albedo and sigma.
    pub albedo: &'a [f64],
    pub sigma: &'a [f64],
    pub views: &'a [RunView],
}

impl<'a> RunStrategy<'a> {
    fn maps(&self) -> StrategyMaps<'a> {
        StrategyMaps {
            name: self.name,
            albedo: self.albedo,
            sigma: self.sigma,
            views: self.views,
        }
    }
}

/// A calibration file the run used (or looked for).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationNote {
    /// e.g. "medium", "sensor".
    pub role: String,
    pub path: String,
    /// The file's modification time (UTC), or why there is none.
    pub date: String,
    /// The fit's quality as the file records it, or what was used instead.
    pub quality: String,
}

impl CalibrationNote {
    /// A note for `path`: its modification date if it exists.
    pub fn for_file(role: &str, path: &Path, quality: String) -> Self {
        let date = match std::fs::metadata(path).and_then(|m| m.modified()) {
            Ok(t) => t
                .duration_since(std::time::UNIX_EPOCH)
                .map_or("unknown".into(), |d| crate::io::time::iso8601(d.as_secs())),
            Err(_) => "not found".to_string(),
        };
        CalibrationNote {
            role: role.into(),
            path: path.display().to_string(),
            date,
            quality,
        }
    }
}

impl CalibrationNote {
    /// A note for the calibration file `path` as `nbuv calibrate` writes
    /// it: the date from its `[inputs] date` (else the file's time), the
    /// fit quality from `[fit]` (reduced chi^2, relative RMS residual,
    /// the fit's own warnings) or its standard errors. `missing` says
    /// what the run used instead when the file does not exist.
    pub fn read(role: &str, path: &Path, missing: &str) -> Self {
        let Ok(text) = std::fs::read_to_string(path) else {
            return CalibrationNote {
                role: role.into(),
                path: path.display().to_string(),
                date: "-".into(),
                quality: missing.into(),
            };
        };
        let doc: toml::Value = match text.parse::<toml::Table>() {
            Ok(t) => toml::Value::Table(t),
            Err(e) => {
                return CalibrationNote::for_file(role, path, format!("unreadable TOML: {e}"))
            }
        };
        let mut note = CalibrationNote::for_file(role, path, String::new());
        if let Some(d) = doc
            .get("inputs")
            .and_then(|i| i.get("date"))
            .and_then(|d| d.as_str())
        {
            note.date = d.to_string();
        }
        let num = |t: &toml::Value, k: &str| t.get(k).and_then(|v| v.as_float());
        let mut q = Vec::new();
        if let Some(fit) = doc.get("fit") {
            if let Some(c) = num(fit, "reduced_chi2") {
                q.push(format!("reduced chi^2 {c:.2}"));
            }
            if let Some(r) = num(fit, "residual_rms_relative") {
                q.push(format!("RMS residual {:.2} %", 100.0 * r));
            }
            if let Some(w) = fit.get("warnings").and_then(|w| w.as_array()) {
                for w in w.iter().filter_map(|w| w.as_str()) {
                    q.push(format!("fit warning: {w}"));
                }
            }
        }
        if q.is_empty() {
            if let Some(errs) = doc.get("standard_errors").and_then(|e| e.as_table()) {
                for (k, v) in errs {
                    if let (Some(val), Some(se)) = (num(v, "value"), num(v, "std_error")) {
                        q.push(format!(
                            "{k} {} \u{b1} {}",
                            super::chart::tick(val),
                            super::chart::tick(se)
                        ));
                    }
                }
            }
        }
        note.quality = if q.is_empty() {
            "no fit quality recorded".into()
        } else {
            q.join("; ")
        };
        note
    }
}

/// The run's context, as the report's context block gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunContext {
    /// When the report was written, UTC.
    pub date_utc: String,
    /// nbuv's version and git revision.
    pub version: String,
    pub rig: Option<String>,
    /// Whether the frames came from a simulation (rendered) or from real
    /// hardware / recorded frames.
    pub simulated: bool,
    /// The backends in words, e.g. "plotter: grbl on /dev/ttyUSB0".
    pub backends: Vec<String>,
    pub calibration: Vec<CalibrationNote>,
    /// Every warning of the run.
    pub warnings: Vec<String>,
}

/// nbuv's version and the git revision it was built from.
pub fn version_string() -> String {
    format!(
        "nbuv {} (git {})",
        env!("CARGO_PKG_VERSION"),
        env!("NBUV_GIT_REVISION")
    )
}

impl RunContext {
    /// A context dated now with this build's version.
    pub fn new(simulated: bool) -> Self {
        RunContext {
            date_utc: crate::io::time::now_utc(),
            version: version_string(),
            rig: None,
            simulated,
            backends: Vec::new(),
            calibration: Vec::new(),
            warnings: Vec::new(),
        }
    }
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
    pub context: RunContext,
}

/// The strategies NBUV first.
fn ordered<'s, 'a>(strategies: &'s [RunStrategy<'a>]) -> Vec<&'s RunStrategy<'a>> {
    let names: Vec<&str> = strategies.iter().map(|s| s.name).collect();
    nbuv_first(&names)
        .into_iter()
        .map(|i| &strategies[i])
        .collect()
}

/// Write the run's charts into `out` (see [`super::run_charts`]), with
/// the per-view charts; `truth` per face where known.
pub fn write_run_plots(
    out: &Path,
    mesh: &Mesh,
    scanned: &[bool],
    strategies: &[RunStrategy],
    truth: Option<&[f64]>,
) -> Result<RunCharts, ReportError> {
    let maps: Vec<StrategyMaps> = ordered(strategies).iter().map(|s| s.maps()).collect();
    write_run_charts(
        out,
        ChartNames::default(),
        mesh,
        scanned,
        &maps,
        truth,
        true,
    )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |r| format!("{r:.digits$}"))
}

/// Escape text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `value` and its change relative to `base` in percent, e.g. "12.3 (-31.0 % vs fixed)".
fn with_change(value: Option<f64>, base: Option<f64>, digits: usize, base_name: &str) -> String {
    match (value, base) {
        (Some(v), Some(b)) if b != 0.0 => format!(
            "{v:.digits$} <span class=\"chg\">({:+.1} % vs {base_name})</span>",
            100.0 * (v / b - 1.0)
        ),
        (Some(v), _) => format!("{v:.digits$}"),
        (None, _) => "-".into(),
    }
}

fn figure(stem: &str, caption: &str) -> String {
    format!(
        "<figure><a href=\"{stem}.svg\"><img src=\"{stem}.png\" alt=\"{stem}\"></a>\
         <figcaption>{caption} (<a href=\"{stem}.svg\">SVG</a>)</figcaption></figure>"
    )
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:1400px;color:#222}\
td,th{padding:4px 10px;border-bottom:1px solid #ddd;text-align:left;vertical-align:top}\
img{max-width:100%;height:auto}figure{margin:1em 0}figcaption{color:#555;font-size:90%}\
.chg{color:#555;font-size:90%}.warn{background:#fff4d6;border-left:4px solid #e0a000;padding:6px 10px}\
.ctx{background:#f4f6f8;padding:8px 14px}.ctx dt{font-weight:bold;float:left;width:12em;clear:left}\
.ctx dd{margin-left:13em}.views img{width:340px}.kind{font-weight:bold}";

/// The context block: date, version, rig, backends, calibration, warnings.
pub(crate) fn context_html(c: &RunContext) -> String {
    let mut h =
        String::from("<section class=\"ctx\" id=\"context\"><h2>Context of the run</h2><dl>");
    h += &format!("<dt>date (UTC)</dt><dd>{}</dd>", esc(&c.date_utc));
    h += &format!("<dt>software</dt><dd>{}</dd>", esc(&c.version));
    if let Some(r) = &c.rig {
        h += &format!("<dt>rig file</dt><dd>{}</dd>", esc(r));
    }
    h += &format!(
        "<dt>data</dt><dd class=\"kind\">{}</dd>",
        if c.simulated {
            "SIMULATED: frames rendered by nbuv's simulator, not taken by a real camera"
        } else {
            "REAL: not simulated; frames from real hardware or recorded on disk"
        }
    );
    for b in &c.backends {
        h += &format!("<dt>backend</dt><dd>{}</dd>", esc(b));
    }
    if c.calibration.is_empty() {
        h += "<dt>calibration</dt><dd>none used</dd>";
    }
    for n in &c.calibration {
        h += &format!(
            "<dt>calibration: {}</dt><dd>{} &middot; dated {} &middot; {}</dd>",
            esc(&n.role),
            esc(&n.path),
            esc(&n.date),
            esc(&n.quality)
        );
    }
    h += "</dl>";
    h += &format!("<h3>Warnings ({})</h3>", c.warnings.len());
    if c.warnings.is_empty() {
        h += "<p>none</p>";
    } else {
        h += "<ul>";
        for w in &c.warnings {
            h += &format!("<li class=\"warn\">{}</li>", esc(w));
        }
        h += "</ul>";
    }
    h + "</section>"
}

/// A self-contained `report.html` linking the run's outputs (every file
/// it names lies in `out`).
pub fn write_run_report(
    out: &Path,
    header: &RunHeader,
    strategies: &[RunStrategy],
    charts: &RunCharts,
) -> std::io::Result<()> {
    let strategies = ordered(strategies);
    let kind = if header.context.simulated {
        "simulated"
    } else {
        "real (not simulated)"
    };
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{0}</title><style>{STYLE}</style>\
         </head><body><h1>{0}</h1><p>{1}</p><p>Data: <span class=\"kind\">{kind}</span> &middot; {2}</p>",
        esc(header.title),
        header.subtitle,
        esc(&header.context.date_utc),
    );
    html += &result_table(&strategies);
    html += "<h2>The recovered albedo</h2>";
    let is_albedo = |c: &&String| c.contains("albedo") || c.contains("error");
    for c in charts.charts.iter().filter(is_albedo) {
        html += &figure(c, &caption(c));
    }
    html += &context_html(&header.context);
    html += "<h2>Charts</h2>";
    for c in charts.charts.iter().filter(|c| !is_albedo(c)) {
        html += &figure(c, &caption(c));
    }
    html += &views_html(out, header, &strategies, charts);
    html += "</body></html>\n";
    std::fs::write(out.join("report.html"), html)
}

/// The headline table: NBUV first, each figure's change against the
/// fixed baseline.
fn result_table(strategies: &[&RunStrategy]) -> String {
    let names: Vec<&str> = strategies.iter().map(|s| s.name).collect();
    let pair = nbuv_and_baseline(&names);
    let mut html = String::from(
        "<h2>Result</h2><table><tr><th>strategy</th>\
         <th>total uncertainty U<br>(sum of patches &times; sigma, albedo units)</th>\
         <th>entropy (nats)</th><th>albedo RMSE<br>(albedo units, vs truth)</th>\
         <th>albedo bias</th><th>z mean</th><th>z std</th><th>outputs</th></tr>",
    );
    let base = pair.map(|(_, b)| strategies[b]);
    for s in strategies {
        let (name, st) = (s.name, s.summary);
        let is_base = base.is_some_and(|b| b.name == name);
        let b = base.filter(|_| !is_base).map(|b| b.summary);
        let bn = base.map_or("", |b| b.name);
        html += &format!(
            "<tr><td><b>{}</b></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>\
             <a href=\"{name}.obj\">textured mesh (OBJ)</a> &middot; <a href=\"{name}_albedo.png\">albedo texture</a> &middot; \
             <a href=\"{name}_sigma.png\">sigma texture</a> &middot; <a href=\"{name}_faces.ply\">PLY</a></td></tr>",
            esc(&display_name(name)),
            with_change(Some(st.total_uncertainty), b.map(|b| b.total_uncertainty), 3, bn),
            match b {
                Some(b) => format!(
                    "{:.1} <span class=\"chg\">({:+.1} nats vs {bn})</span>",
                    st.entropy,
                    st.entropy - b.entropy
                ),
                None => format!("{:.1}", st.entropy),
            },
            with_change(st.albedo_rmse, b.and_then(|b| b.albedo_rmse), 4, bn),
            fmt_opt(st.albedo_bias, 4),
            fmt_opt(st.z_mean, 2),
            fmt_opt(st.z_std, 2),
        );
    }
    html += "</table><p>Lower is better for U, entropy and RMSE. z = (fused &minus; true albedo) / sigma: \
             mean 0 and std 1 when the sigmas are honest.</p>";
    html
}

/// The caption of chart `c` (its stem when it has none).
fn caption(c: &str) -> String {
    let captions = [
        ("albedo_maps", "Fused albedo per face, seen from above (x, y in mm); the truth where known."),
        ("albedo_perspective", "The same in an oblique perspective view of the relief (shaded by the view angle)."),
        ("error_maps", "Fused minus true albedo, and where NBUV is closer to the truth than the baseline."),
        ("sigma_maps", "Per-face sigma of the fused albedo, log colour scale up to the prior; NBUV minus the baseline."),
        ("path", "Camera stops (numbered by view) and lights over the surface, coloured by height."),
        ("gain", "Predicted information gain of the chosen light per view."),
        ("sigma_histogram", "Distribution of the per-face sigma over the scanned faces; the prior marked."),
        ("positions", "Camera stops and lights over the surface."),
        ("sigma", "Per-face sigma of the fused albedo."),
    ];
    captions
        .iter()
        .find(|(k, _)| *k == c)
        .map_or(c.to_string(), |(_, t)| t.to_string())
}

/// Per strategy, a row per view: poses, predicted gain, the candidates'
/// chart, the descattered frame and the files; the run's logs linked.
fn views_html(
    out: &Path,
    header: &RunHeader,
    strategies: &[&RunStrategy],
    charts: &RunCharts,
) -> String {
    let mut html = String::from("<h2>Views</h2><p>");
    let logs = [
        ("nbuv.log", "log (nbuv.log)"),
        ("serial.log", "serial transcript"),
        ("captures.log", "camera captures"),
    ];
    html += &header
        .links
        .iter()
        .copied()
        .chain(logs.into_iter().filter(|(f, _)| out.join(f).is_file()))
        .map(|(href, text)| format!("<a href=\"{href}\">{text}</a>"))
        .collect::<Vec<_>>()
        .join(" &middot; ");
    html += "</p>";
    for s in strategies {
        html += &format!(
            "<h3>{}</h3><table class=\"views\"><tr><th>view</th><th>{}</th><th>{}</th><th>predicted gain (nats)</th>\
             <th>chosen light among the candidates</th><th>descattered frame</th><th>files</th></tr>",
            esc(&display_name(s.name)),
            header.camera_column,
            header.light_column
        );
        for v in s.views {
            let pv = charts
                .per_view
                .iter()
                .find(|(n, k, _, _)| n == s.name && *k == v.view);
            let cell = |stem: Option<&String>| {
                stem.map_or("-".to_string(), |st| {
                    format!("<a href=\"{st}.svg\"><img src=\"{st}.png\" alt=\"{st}\"></a>")
                })
            };
            html += &format!(
                "<tr><td>{view}</td><td>{camera}</td><td>{light}</td><td>{gain}</td><td>{cands}</td><td>{frame_img}</td>\
                 <td><a href=\"{frame}\">frame</a> &middot; <a href=\"{stem}_rho_hat.exr\">rho_hat</a> &middot; \
                 <a href=\"{stem}_sigma.exr\">sigma</a></td></tr>",
                view = v.view,
                camera = v.camera_label,
                light = v.light_label,
                gain = fmt_opt(v.predicted_gain, 1),
                cands = cell(pv.and_then(|p| p.2.as_ref())),
                frame_img = cell(pv.and_then(|p| p.3.as_ref())),
                frame = v.frame_href,
                stem = v.stem,
            );
        }
        html += "</table>";
    }
    html
}
