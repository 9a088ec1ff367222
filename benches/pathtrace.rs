//! The path tracer's benchmark (a `--release` harness, not criterion: one
//! frame takes minutes): one 256 x 256 frame of the Mitsuba white sheet
//! (light 4 cm beside the camera, beta = 3 /m, omega = 0.9, g = 0.7) at
//! 1.5% per-pixel noise (the RMS over the lit pixels of the relative
//! standard error), box filter, timed; median of the runs.
//!
//! `cargo bench --bench pathtrace` (env: `NBUV_PT_SPP` samples per pixel,
//! default from a 64-sample pilot; `NBUV_PT_RUNS`, default 3).

use std::path::Path;

use nbuv::geometry::Bvh;
use nbuv::render::pathtrace::reference::{find_sheet_dir, load_setups};
use nbuv::render::pathtrace::{render_full, PathTraceSettings, PathTracedFrame, PixelFilter};
use nbuv::render::Scene;

/// Relative standard error over the lit pixels: (RMS, median).
fn noise(frame: &PathTracedFrame, lit: &[bool]) -> (f64, f64) {
    let mut r: Vec<f64> = (0..frame.image.len())
        .filter(|&k| lit[k])
        .map(|k| frame.std_error[k] / frame.image[k])
        .collect();
    r.sort_by(f64::total_cmp);
    let rms = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
    (rms, r[r.len() / 2])
}

fn env(name: &str) -> Option<usize> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

fn main() {
    let dir =
        find_sheet_dir(Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap_or_else(|e| panic!("{e}"));
    let setups = load_setups(&dir).expect("scene.json");
    let s = &setups[0];
    let refs = s.frames(&dir).expect("frames");
    let bvh = Bvh::new(&s.surface.mesh);
    let scene = Scene {
        surface: &s.surface,
        bvh: &bvh,
        medium: s.medium,
    };
    let settings = |spp: usize, seed: u64| PathTraceSettings {
        spp,
        passes: 16,
        seed,
        filter: PixelFilter::Box,
        ..PathTraceSettings::default()
    };
    let spp = env("NBUV_PT_SPP").unwrap_or_else(|| {
        let pilot = render_full(&scene, &s.camera, &s.light, &settings(64, 99)).unwrap();
        let (rms, _) = noise(&pilot, &refs.lit);
        let need = (rms * rms * 64.0 / (0.015 * 0.015)).ceil() as usize;
        let spp = need.div_ceil(16) * 16;
        println!(
            "pilot: 64 spp in {:.1} s, lit-pixel noise rms {:.2}% -> {spp} spp for 1.5%",
            pilot.seconds,
            100.0 * rms
        );
        spp
    });
    let runs = env("NBUV_PT_RUNS").unwrap_or(3);
    let mitsuba_mean = refs.ms.iter().sum::<f64>() / refs.ms.len() as f64;
    let mut seconds = Vec::new();
    for run in 0..runs {
        let f = render_full(&scene, &s.camera, &s.light, &settings(spp, run as u64 + 1)).unwrap();
        let (rms, median) = noise(&f, &refs.lit);
        let mean = f.image.iter().sum::<f64>() / f.image.len() as f64;
        println!(
            "run {run}: {spp} spp, {:.1} s, lit-pixel noise rms {:.2}% median {:.2}%, image mean / Mitsuba's - 1 = {:+.4}, {:.2} M segments/s",
            f.seconds,
            100.0 * rms,
            100.0 * median,
            mean / mitsuba_mean - 1.0,
            f.segments as f64 / f.seconds * 1e-6
        );
        seconds.push(f.seconds);
    }
    seconds.sort_by(f64::total_cmp);
    println!(
        "median of {runs}: {:.1} s for one 256 x 256 frame at {spp} spp (Mitsuba: {:.1} s at {} spp)",
        seconds[seconds.len() / 2],
        s.ms_seconds,
        s.ms_spp
    );
}
