//! The multiple-scattering fit against frames no nbuv code produced: the
//! four Mitsuba 3 sheet frames (every order of scattering, 4096 samples per
//! pixel) in `../shared/ref/mitsuba-sheet/`, turned into photoelectrons by a
//! camera constant with photon and read noise added.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use nbuv_model::render::pathtrace::reference::{find_sheet_dir, load_setups};

use super::super::{fit_medium, MediumFitOptions, OmegaFit, Sheet, SheetFrame};
use super::{fit_medium_multiple, MultipleOptions};

/// Camera constant, e- per W m^-2 sr^-1: the brightest pixel near 2e4 e-.
const CAMERA_E_PER_RADIANCE: f64 = 3000.0;

fn normal(rng: &mut impl Rng) -> f64 {
    // Box-Muller
    let (u, v): (f64, f64) = (rng.gen(), rng.gen());
    (-2.0 * (1.0 - u).ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// The Mitsuba frames as a rig would record them, and the truth.
fn mitsuba_frames(read_noise_e: f64) -> (Vec<SheetFrame>, nbuv_model::optics::Medium, f64) {
    let dir =
        find_sheet_dir(Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap_or_else(|e| panic!("{e}"));
    let setups = load_setups(&dir).unwrap();
    assert_eq!(setups.len(), 4);
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let k = CAMERA_E_PER_RADIANCE;
    let frames = setups
        .iter()
        .map(|s| {
            let f = s.frames(&dir).unwrap();
            let image_e =
                f.ms.iter()
                    .map(|&l| {
                        let e = k * l;
                        let sd = (e.max(0.0) + 2.0 * read_noise_e * read_noise_e).sqrt();
                        (e + sd * normal(&mut rng)) as f32
                    })
                    .collect();
            SheetFrame {
                camera: s.camera.clone(),
                light: s.light,
                image_e,
                relative_intensity: 1.0,
                saturated: vec![false; f.ms.len()],
                frames_averaged: 1,
                noise_var_e2: Some(smooth_mc_variance(&f.ms, &f.ms_std, f.width, k)),
            }
        })
        .collect();
    let truth_c0 = k * setups[0].light.c0;
    (frames, setups[0].medium, truth_c0)
}

/// Mitsuba's Monte Carlo variance per pixel, e-^2, from the median
/// relative spread and the median value over a 9 x 9 window: a pixel's own
/// spread (64 passes) is correlated with its value (a firefly raises both),
/// and weighting by it would bias the fit low.
fn smooth_mc_variance(ms: &[f64], std: &[f64], w: usize, k: f64) -> Vec<f32> {
    let h = ms.len() / w;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (0..ms.len())
        .map(|idx| {
            let (i, j) = ((idx % w) as i64, (idx / w) as i64);
            let mut rel = Vec::with_capacity(81);
            let mut val = Vec::with_capacity(81);
            for dj in -4..=4 {
                for di in -4..=4 {
                    let (x, y) = (i + di, j + dj);
                    if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                        continue;
                    }
                    let n = y as usize * w + x as usize;
                    if ms[n] > 0.0 {
                        rel.push(std[n] / ms[n]);
                        val.push(ms[n]);
                    }
                }
            }
            if rel.is_empty() {
                return 0.0;
            }
            (k * median(rel) * median(val)).powi(2) as f32
        })
        .collect()
}

fn sheet() -> Sheet {
    Sheet {
        center_m: [0.0; 3],
        half_size_m: [1.0, 1.0],
        albedo: 0.9,
    }
}

#[test]
fn the_mitsuba_sheet_frames_give_the_true_medium() {
    let opts = MediumFitOptions {
        initial_beta_per_m: 4.5,
        initial_g: 0.5,
        omega: OmegaFit::Fitted,
        ..MediumFitOptions::default()
    };
    let (frames, truth, truth_c0) = mitsuba_frames(opts.read_noise_e);
    let t0 = std::time::Instant::now();
    let fit = fit_medium_multiple(&sheet(), &frames, &opts, &MultipleOptions::default()).unwrap();
    let seconds = t0.elapsed().as_secs_f64();
    let single = fit_medium(&sheet(), &frames, &opts).unwrap();
    eprintln!(
        "multiple: beta {}, g {}, omega {:?}, C0/truth {:.4}, chi2 {:.2}, residual {:.2}%, {} iterations, {seconds:.1} s; warnings {:?}",
        fit.beta_per_m,
        fit.g,
        fit.omega,
        fit.c0.value / truth_c0,
        fit.reduced_chi2,
        100.0 * fit.residual_rms_relative,
        fit.iterations,
        fit.warnings
    );
    eprintln!(
        "single: beta {}, g {}, omega {:?}, C0/truth {:.4}, chi2 {:.2}, residual {:.2}%",
        single.beta_per_m,
        single.g,
        single.omega,
        single.c0.value / truth_c0,
        single.reduced_chi2,
        100.0 * single.residual_rms_relative
    );
    let omega = fit.omega.expect("omega fitted").value;
    assert!(
        (fit.beta_per_m.value / truth.beta_per_m - 1.0).abs() <= 0.05,
        "beta {}",
        fit.beta_per_m
    );
    assert!((fit.g.value - truth.g).abs() <= 0.05, "g {}", fit.g);
    assert!((omega - truth.omega).abs() <= 0.05, "omega {omega}");
    assert!(
        (fit.c0.value / truth_c0 - 1.0).abs() <= 0.05,
        "C0 {}",
        fit.c0
    );
    assert!(
        fit.reduced_chi2 <= 3.0,
        "reduced chi-square {}",
        fit.reduced_chi2
    );
    // the single-scatter model cannot describe these frames, and says so
    assert!(
        single.reduced_chi2 > 10.0,
        "single-scatter chi2 {}",
        single.reduced_chi2
    );
    assert!(!single.warnings.is_empty());
    // the model error behind the residual: small for the model that fits,
    // large for the one that does not
    eprintln!(
        "model error: multiple {:.4}, single {:.4}",
        fit.model_rel_error, single.model_rel_error
    );
    assert!(
        fit.model_rel_error < 0.02,
        "multiple: model error {}",
        fit.model_rel_error
    );
    assert!(
        single.model_rel_error > 0.05,
        "single: model error {}",
        single.model_rel_error
    );
}
