//! The path tracer and the image-formation model against Mitsuba 3's frames
//! of the white sheet (`../shared/ref/mitsuba-sheet`, see [`reference`]).
//!
//! CI runs every eighth row of 8 x 8 tiles (128 tiles) of the four
//! set-ups at 256 samples per pixel (the tolerance comes from both renderers'
//! standard errors); the whole frames at the benchmark's noise run in the
//! ignored test `full_frames_against_mitsuba` (`cargo test --release --lib
//! full_frames_against_mitsuba -- --ignored --nocapture`).

use std::path::{Path, PathBuf};

use super::reference::{find_sheet_dir, load_setups, SheetFrames, SheetSetup};
use super::*;
use crate::geometry::{Bvh, Camera};
use crate::render::{render, PrimaryVisibility, RenderSettings, Scene};

/// Tile side, pixels.
const TILE: usize = 8;

fn sheet_dir() -> PathBuf {
    find_sheet_dir(Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap_or_else(|e| panic!("{e}"))
}

/// The camera that renders rows `first..first + rows` of `camera`'s image.
fn rows_of(camera: &Camera, first: usize, rows: usize) -> Camera {
    let mut c = camera.clone();
    c.intrinsics.cy -= first as f64;
    c.intrinsics.height = rows as u32;
    c
}

/// The image-formation model's single-scatter image `rho/pi D exp(-beta
/// l_SC) + B` (no A) of a set-up, full frame, pixel centres.
fn model_single(setup: &SheetSetup) -> Vec<f64> {
    let bvh = Bvh::new(&setup.surface.mesh);
    let scene = Scene {
        surface: &setup.surface,
        bvh: &bvh,
        medium: setup.medium,
    };
    let frame = render(
        &scene,
        &setup.camera,
        &setup.light,
        &RenderSettings::default(),
    );
    let primary = PrimaryVisibility::compute(&setup.camera, &bvh);
    let beta = setup.medium.beta_per_m;
    (0..frame.clean.len())
        .map(|k| {
            let surface = primary.hits[k].map_or(0.0, |hp| {
                frame.albedo[k] * frame.direct[k] * (-beta * hp.range_m).exp()
                    / std::f64::consts::PI
            });
            surface + frame.backscatter[k]
        })
        .collect()
}

/// Path trace the rows of the tile rows `bands` (each `TILE` high) of a
/// set-up; returns the frame of those rows stacked in order.
fn trace_bands(
    setup: &SheetSetup,
    bands: &[usize],
    settings: &PathTraceSettings,
) -> PathTracedFrame {
    let bvh = Bvh::new(&setup.surface.mesh);
    let scene = Scene {
        surface: &setup.surface,
        bvh: &bvh,
        medium: setup.medium,
    };
    let mut out: Option<PathTracedFrame> = None;
    for &b in bands {
        let cam = rows_of(&setup.camera, b * TILE, TILE);
        let f = render_full(&scene, &cam, &setup.light, settings).unwrap();
        match &mut out {
            None => out = Some(f),
            Some(o) => {
                o.height += f.height;
                o.image.extend(f.image);
                o.std_error.extend(f.std_error);
                o.single.extend(f.single);
                o.single_std_error.extend(f.single_std_error);
                o.segments += f.segments;
                o.seconds += f.seconds;
            }
        }
    }
    out.expect("at least one band")
}

/// What one set-up's comparison measured (printed whole: some fields are
/// only read by `Debug`).
#[derive(Debug)]
#[allow(dead_code)]
struct Figures {
    stem: String,
    /// Path tracer's mean over the compared rows / Mitsuba's - 1.
    mean_rel: f64,
    /// Its standard error (relative).
    mean_rel_se: f64,
    tiles: usize,
    /// Tiles whose means differ by more than 3 combined standard errors.
    tiles_over_3se: usize,
    /// The worst tile, in combined standard errors.
    worst_tile_z: f64,
    /// Path tracer's single-scatter part against the model's D + B on the
    /// inner lit pixels of the compared rows: worst and mean relative
    /// difference, and the worst in the path tracer's standard errors.
    ss_worst_rel: f64,
    ss_mean_rel: f64,
    ss_worst_z: f64,
    /// Where: column, row, path tracer, model, Mitsuba.
    ss_worst_at: (usize, usize, f64, f64, f64),
    lit_pixels: usize,
    /// The model's D + B against Mitsuba's `_ss` over the whole frame:
    /// image means and inner lit pixels' means (relative differences), and
    /// the worst inner lit pixel.
    model_vs_mitsuba_image: f64,
    model_vs_mitsuba_lit: f64,
    model_vs_mitsuba_worst: f64,
    /// Median relative standard error of the path tracer's lit pixels.
    median_pixel_noise: f64,
    seconds: f64,
    segments_per_path: f64,
}

/// Whether the pixel and its 8 neighbours are lit (the pixel's square lies
/// inside the lit spot, so box and centre sampling agree).
fn inner_lit(lit: &[bool], w: usize, h: usize, k: usize) -> bool {
    let (i, j) = ((k % w) as i64, (k / w) as i64);
    (-1..=1).all(|dj| {
        (-1..=1).all(|di| {
            let (x, y) = (i + di, j + dj);
            x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && lit[(y as usize) * w + x as usize]
        })
    })
}

// long: one comparison against Mitsuba's reference: tiles, single scatter on inner lit pixels, the whole frame, in that order
fn compare(
    setup: &SheetSetup,
    refs: &SheetFrames,
    bands: &[usize],
    settings: &PathTraceSettings,
) -> Figures {
    let (w, h) = (refs.width, refs.height);
    let pt = trace_bands(setup, bands, settings);
    // the reference pixels of the compared rows, in the same order
    let rows: Vec<usize> = bands
        .iter()
        .flat_map(|b| b * TILE..(b + 1) * TILE)
        .collect();
    let pick = |v: &[f64]| -> Vec<f64> {
        rows.iter()
            .flat_map(|&j| v[j * w..(j + 1) * w].iter().copied())
            .collect()
    };
    let (ms, ms_std) = (pick(&refs.ms), pick(&refs.ms_std));
    let n = ms.len();
    assert_eq!(pt.image.len(), n);
    let sum = |v: &[f64]| v.iter().sum::<f64>();
    let var_sum = |v: &[f64]| v.iter().map(|s| s * s).sum::<f64>();
    let mean_rel = sum(&pt.image) / sum(&ms) - 1.0;
    let mean_rel_se = (var_sum(&pt.std_error) + var_sum(&ms_std)).sqrt() / sum(&ms);

    // tiles
    let (mut tiles, mut over, mut worst) = (0, 0, 0.0f64);
    for band in 0..bands.len() {
        for ti in 0..w / TILE {
            let idx: Vec<usize> = (0..TILE)
                .flat_map(|dj| (0..TILE).map(move |di| (band * TILE + dj) * w + ti * TILE + di))
                .collect();
            let t = |v: &[f64]| idx.iter().map(|&k| v[k]).sum::<f64>();
            let tv = |v: &[f64]| idx.iter().map(|&k| v[k] * v[k]).sum::<f64>();
            let z = (t(&pt.image) - t(&ms)) / (tv(&pt.std_error) + tv(&ms_std)).sqrt();
            tiles += 1;
            if z.abs() > 3.0 {
                over += 1;
            }
            worst = worst.max(z.abs());
        }
    }

    // single scatter against the model on inner lit pixels
    let model = model_single(setup);
    let (mut ss_worst, mut ss_sum, mut ss_z, mut lit_n) = (0.0f64, 0.0, 0.0f64, 0);
    let mut noise = Vec::new();
    let mut ss_at = (0, 0, 0.0, 0.0, 0.0);
    for (r, &j) in rows.iter().enumerate() {
        for i in 0..w {
            let k = j * w + i;
            if !inner_lit(&refs.lit, w, h, k) {
                continue;
            }
            let q = r * w + i;
            let d = pt.single[q] / model[k] - 1.0;
            if d.abs() > ss_worst {
                ss_worst = d.abs();
                ss_at = (i, j, pt.single[q], model[k], refs.ss[k]);
            }
            ss_sum += d;
            ss_z = ss_z.max((pt.single[q] - model[k]).abs() / pt.single_std_error[q]);
            lit_n += 1;
            noise.push(pt.std_error[q] / pt.image[q]);
        }
    }
    noise.sort_by(f64::total_cmp);

    // the model against Mitsuba's single scattering, whole frame
    // (the inner lit pixels: at the spot's edge box and centre differ)
    let inner: Vec<bool> = (0..w * h).map(|k| inner_lit(&refs.lit, w, h, k)).collect();
    let lit_mean = |v: &[f64]| {
        let (s, c) = v
            .iter()
            .zip(&inner)
            .filter(|(_, &l)| l)
            .fold((0.0, 0), |(s, c), (x, _)| (s + x, c + 1));
        s / c as f64
    };
    let mut mv_worst = 0.0f64;
    for k in 0..w * h {
        if inner[k] {
            mv_worst = mv_worst.max((model[k] / refs.ss[k] - 1.0).abs());
        }
    }
    let paths = (n * settings.spp) as f64;
    Figures {
        stem: setup.stem.clone(),
        mean_rel,
        mean_rel_se,
        tiles,
        tiles_over_3se: over,
        worst_tile_z: worst,
        ss_worst_rel: ss_worst,
        ss_mean_rel: ss_sum / lit_n as f64,
        ss_worst_z: ss_z,
        ss_worst_at: ss_at,
        lit_pixels: lit_n,
        model_vs_mitsuba_image: sum(&model) / sum(&refs.ss) - 1.0,
        model_vs_mitsuba_lit: lit_mean(&model) / lit_mean(&refs.ss) - 1.0,
        model_vs_mitsuba_worst: mv_worst,
        median_pixel_noise: noise[noise.len() / 2],
        seconds: pt.seconds,
        segments_per_path: pt.segments as f64 / paths,
    }
}

/// The Done-when checks over a set of figures.
fn check(figures: &[Figures]) {
    for f in figures {
        println!("{f:?}");
    }
    let tiles: usize = figures.iter().map(|f| f.tiles).sum();
    let over: usize = figures.iter().map(|f| f.tiles_over_3se).sum();
    println!("tiles over 3 combined standard errors: {over} of {tiles}");
    for f in figures {
        assert!(
            f.mean_rel.abs() < 0.01,
            "{}: image mean {:+.4} off Mitsuba's",
            f.stem,
            f.mean_rel
        );
        assert!(
            f.ss_worst_rel < 5e-3,
            "{}: single-scatter part {:.4} off the model's D + B",
            f.stem,
            f.ss_worst_rel
        );
        assert!(
            f.model_vs_mitsuba_image.abs() < 1e-3 && f.model_vs_mitsuba_lit.abs() < 1e-3,
            "{}: the model's D + B off Mitsuba's single scattering: image {:+.2e}, lit {:+.2e}",
            f.stem,
            f.model_vs_mitsuba_image,
            f.model_vs_mitsuba_lit
        );
        assert!(
            f.lit_pixels > 1000,
            "{}: {} lit pixels",
            f.stem,
            f.lit_pixels
        );
    }
    assert!(
        over as f64 <= 0.01 * tiles as f64,
        "{over} of {tiles} tiles beyond 3 combined standard errors"
    );
}

#[test]
fn the_path_tracer_matches_mitsuba_on_the_four_sheet_setups() {
    let dir = sheet_dir();
    let setups = load_setups(&dir).unwrap();
    assert_eq!(setups.len(), 4);
    let settings = PathTraceSettings {
        spp: 256,
        passes: 16,
        filter: PixelFilter::Box,
        seed: 2024,
        ..PathTraceSettings::default()
    };
    // every eighth row of tiles (rows 0-7, 64-71, 128-135, 192-199)
    let bands: Vec<usize> = (0..32).step_by(8).collect();
    let figures: Vec<Figures> = setups
        .iter()
        .map(|s| compare(s, &s.frames(&dir).unwrap(), &bands, &settings))
        .collect();
    check(&figures);
}

#[test]
#[ignore = "whole frames at the benchmark's noise: minutes; run with --ignored"]
fn full_frames_against_mitsuba() {
    let dir = sheet_dir();
    let setups = load_setups(&dir).unwrap();
    let spp = std::env::var("NBUV_PT_SPP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let settings = PathTraceSettings {
        spp,
        passes: 16,
        filter: PixelFilter::Box,
        seed: 7,
        ..PathTraceSettings::default()
    };
    let bands: Vec<usize> = (0..32).collect();
    let figures: Vec<Figures> = setups
        .iter()
        .map(|s| compare(s, &s.frames(&dir).unwrap(), &bands, &settings))
        .collect();
    check(&figures);
}

#[test]
fn a_missing_reference_folder_is_named() {
    let e = find_sheet_dir(Path::new("/")).unwrap_err().to_string();
    assert!(e.contains("shared/ref/mitsuba-sheet"), "{e}");
}
