//! The report a lab user reads, of a small simulated scan: every PNG
//! decodes, every chart has its axis labels and colour bars (read from the
//! SVG's `<text>` elements), `report.html` names NBUV first, shows the
//! fused albedo, the context block and the warnings; and headless
//! Chromium renders it with every image loaded.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::util::nbuv;

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");

/// A 3-view scan at 160 px through the command line, shared by the tests.
fn run() -> &'static Path {
    static R: OnceLock<tempfile::TempDir> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let o = nbuv(
            dir.path(),
            &[
                "scan", "--rig", RIG, "--out", "run", "--width", "160", "--views", "3",
            ],
        );
        assert!(
            o.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        dir
    })
    .path()
    .join("run")
    .leak()
}

/// The text of every `<text>` element of an SVG (entities decoded).
fn svg_texts(path: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            let end = body.find("</text>")?;
            Some(
                body[..end]
                    .trim()
                    .replace("&lt;", "<")
                    .replace("&gt;", ">")
                    .replace("&quot;", "\"")
                    .replace("&amp;", "&"),
            )
        })
        .collect()
}

fn pngs_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            pngs_under(&p, out);
        } else if p.extension().is_some_and(|x| x == "png") {
            out.push(p);
        }
    }
}

// long: one scenario: one run, every chart of it checked
#[test]
fn every_png_of_a_run_decodes_and_every_chart_has_its_labels() {
    let d = run();
    let mut pngs = Vec::new();
    pngs_under(d, &mut pngs);
    assert!(pngs.len() >= 18, "{} PNGs", pngs.len());
    for p in &pngs {
        let img = nbuv::io::png::read_png(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(img.width > 0 && img.height > 0, "{}", p.display());
    }
    // per chart: the texts its SVG must hold (axes with units, colour
    // bars, legends, markers)
    let want: &[(&str, &[&str])] = &[
        (
            "path",
            &[
                "x (mm)",
                "y (mm)",
                "surface height z (mm)",
                "camera stop (number = view)",
                "light of view 0",
                "NBUV: camera stops and lights (3 views)",
                "0",
                "1",
                "2",
            ],
        ),
        ("gain", &["view", "predicted gain (nats)", "NBUV"]),
        (
            "sigma_maps",
            &[
                "x (mm)",
                "y (mm)",
                "sigma of the fused albedo",
                "sigma difference",
            ],
        ),
        (
            "sigma_histogram",
            &[
                "sigma of the fused albedo (log scale)",
                "faces per bin",
                "prior sigma 0.29 (face not seen)",
                "NBUV",
                "fixed baseline",
            ],
        ),
        (
            "albedo_maps",
            &[
                "x (mm)",
                "albedo",
                "true albedo",
                "NBUV: fused albedo (grey-pink: not seen)",
            ],
        ),
        (
            "albedo_perspective",
            &[
                "albedo",
                "NBUV: fused albedo, oblique view (grey-pink: not seen)",
            ],
        ),
        ("error_maps", &["albedo error", "|error| difference"]),
        (
            "views/nbuv_001_gains",
            &["predicted gain (nats)", "chosen light", "x (mm)"],
        ),
        (
            "views/nbuv_001_rho_hat",
            &["image x (px)", "image y (px)", "albedo estimate"],
        ),
    ];
    for (chart, texts) in want {
        assert!(d.join(format!("{chart}.png")).is_file(), "{chart}.png");
        let have = svg_texts(&d.join(format!("{chart}.svg")));
        for t in *texts {
            assert!(
                have.iter().any(|h| h == t),
                "{chart}.svg has no text {t:?}: {have:?}"
            );
        }
    }
    // integer view ticks only on the gain chart; the legend lists only
    // strategies with gains (the fixed baseline has none)
    let gain = svg_texts(&d.join("gain.svg"));
    assert!(!gain.iter().any(|t| t.contains("fixed")), "{gain:?}");
    for t in ["1", "2"] {
        assert!(gain.iter().any(|g| g == t), "view tick {t}: {gain:?}");
    }
    for t in ["0.5", "1.5", "2.5"] {
        assert!(!gain.iter().any(|g| g == t), "half-view tick {t}: {gain:?}");
    }
    // the rasters are embedded: the SVG opens without the PNG beside it
    let svg = std::fs::read_to_string(d.join("albedo_maps.svg")).unwrap();
    assert!(svg.contains("href=\"data:image/png;base64,"));
}

#[test]
fn the_report_names_nbuv_first_shows_the_albedo_context_and_warnings() {
    let d = run();
    let html = std::fs::read_to_string(d.join("report.html")).unwrap();
    let (n, f) = (
        html.find("<td><b>NBUV</b>").expect("NBUV row"),
        html.find("<td><b>fixed baseline</b>").expect("fixed row"),
    );
    assert!(n < f, "NBUV comes first");
    assert!(
        html.contains("% vs fixed"),
        "relative change against the baseline"
    );
    assert!(html.contains("entropy (nats)") && html.contains("albedo RMSE"));
    for img in [
        "albedo_maps.png",
        "albedo_perspective.png",
        "error_maps.png",
        "sigma_maps.png",
        "path.png",
        "gain.png",
    ] {
        assert!(html.contains(&format!("src=\"{img}\"")), "{img}");
    }
    assert!(html.contains("id=\"context\""));
    assert!(html.contains("SIMULATED"));
    assert!(html.contains("nbuv 0.1.0 (git "), "version and revision");
    assert!(html.contains("rig.toml"));
    assert!(html.contains("calibration: medium"));
    assert!(
        html.contains("descattering with the simulated truth"),
        "the warning that went only to stderr"
    );
    assert!(
        html.contains("Warnings (2)"),
        "medium and sensor fell back on the truth"
    );
    // every reference resolves inside the folder
    for key in ["href=\"", "src=\""] {
        for part in html.split(key).skip(1) {
            let target = &part[..part.find('"').unwrap()];
            assert!(d.join(target).exists(), "report links to missing {target}");
        }
    }
    // the run's log
    let log = std::fs::read_to_string(d.join("nbuv.log")).unwrap();
    assert!(
        log.contains("descattering with the simulated truth"),
        "{log}"
    );
    assert!(log.contains("version=nbuv 0.1.0"), "{log}");
    // the serial transcript: lines sent and received, time-stamped
    let serial = std::fs::read_to_string(d.join("serial.log")).unwrap();
    assert!(
        serial.lines().any(|l| l.contains("< Grbl 1.1h")),
        "{serial}"
    );
    assert!(serial.lines().any(|l| l.contains("> $I")), "{serial}");
    assert!(serial.lines().all(|l| l.starts_with("20")), "time stamps");
    // every capture: 3 views x 2 strategies x (lit, dark)
    let captures = std::fs::read_to_string(d.join("captures.log")).unwrap();
    assert_eq!(captures.lines().count(), 12, "{captures}");
    assert!(
        captures.contains("nbuv view 2: frames/nbuv_002_lit.npy"),
        "{captures}"
    );
    for f in ["serial.log", "captures.log", "nbuv.log"] {
        assert!(html.contains(&format!("href=\"{f}\"")), "report links {f}");
    }
}

/// Chromium's binary: `NBUV_CHROMIUM`, else `chromium` or
/// `chromium-browser` on the PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("NBUV_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
        .find(|p| p.is_file())
}

/// Run `cmd` to its end or for `limit` at most; stdout.
fn run_with_deadline(mut cmd: std::process::Command, limit: Duration) -> String {
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start chromium");
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
        s
    });
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "chromium exited with {status}");
            break;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    reader.join().unwrap()
}

#[test]
fn headless_chromium_renders_the_report_with_every_image_loaded() {
    let Some(bin) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI installs chromium (.ci/run): it must be there"
        );
        eprintln!(
            "skipped: no chromium on the PATH (apt-get install chromium, or set NBUV_CHROMIUM)"
        );
        return;
    };
    let d = run();
    let profile = tempfile::tempdir().unwrap();
    // a copy of the page that, once loaded, lists every image's decoded
    // size in the DOM that --dump-dom prints
    let html = std::fs::read_to_string(d.join("report.html")).unwrap();
    let probe = html.replace(
        "</body>",
        "<script>window.addEventListener('load',function(){var o=document.createElement('pre');\
         o.id='nbuv-probe';o.textContent=Array.from(document.images).map(function(i){\
         return i.getAttribute('src')+' '+(i.complete?i.naturalWidth:0)+'x'+(i.complete?i.naturalHeight:0);}).join('\\n');\
         document.body.appendChild(o);});</script></body>",
    );
    let probe_path = d.join("browser_probe.html");
    std::fs::write(&probe_path, probe).unwrap();
    let url = |p: &Path| format!("file://{}", std::fs::canonicalize(p).unwrap().display());
    let base = |c: &mut std::process::Command| {
        c.args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--allow-file-access-from-files",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()));
    };
    let mut dump = std::process::Command::new(&bin);
    base(&mut dump);
    dump.arg("--dump-dom").arg(url(&probe_path));
    let dom = run_with_deadline(dump, Duration::from_secs(120));
    let _ = std::fs::remove_file(&probe_path);
    let start = dom
        .find("id=\"nbuv-probe\"")
        .expect("the page loaded and ran its probe");
    let list = &dom[start..];
    let list = &list[list.find('>').unwrap() + 1..list.find("</pre>").unwrap()];
    let mut images = 0;
    for line in list.lines() {
        let (src, size) = line.rsplit_once(' ').unwrap();
        let (w, h) = size.split_once('x').unwrap();
        let (w, h): (u32, u32) = (w.parse().unwrap(), h.parse().unwrap());
        assert!(w > 0 && h > 0, "{src} did not load in the browser ({size})");
        assert!(d.join(src).is_file(), "{src}");
        images += 1;
    }
    assert!(images >= 10, "{images} images");
    eprintln!("chromium loaded all {images} images of report.html");

    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let mut cmd = std::process::Command::new(&bin);
    base(&mut cmd);
    cmd.arg("--window-size=1280,2200")
        .arg(format!("--screenshot={}", shot.display()))
        .arg(url(&d.join("report.html")));
    run_with_deadline(cmd, Duration::from_secs(120));
    let png = nbuv::io::png::read_png(&shot).expect("the screenshot decodes");
    assert_eq!((png.width, png.height), (1280, 2200));
    eprintln!("screenshot of report.html: {}", shot.display());
}
