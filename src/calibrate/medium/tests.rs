//! The medium fit on simulated sheet frames: rendered by the renderer (its
//! adaptive fast path, not the fit's per-pixel model), exposed with photon
//! and read noise, dark frame subtracted.

use super::*;
use crate::geometry::{Albedo, Bvh, Intrinsics, Pose, Surface};
use crate::optics::Sensor;
use crate::render::{render, RenderSettings, Scene};

const SHEET_Z: f64 = 0.0;

fn sheet() -> Sheet {
    Sheet {
        center_m: [0.0, 0.0, SHEET_Z],
        half_size_m: [0.25, 0.25],
        albedo: 0.9,
    }
}

fn camera_at(x: f64) -> Camera {
    Camera::new(
        Intrinsics::from_hfov(240, 180, 60f64.to_radians()),
        Pose::looking(Vec3::new(x, 0.0, 0.20), -Vec3::Z, Vec3::Y),
    )
}

/// Light states: baselines along x, aimed straight down or tilted toward
/// the view's centre, 30 deg cone.
fn lights(c0: f64) -> Vec<SpotLight> {
    [(0.03, 0.0), (0.07, 0.0), (0.11, 10.0), (0.15, 20.0)]
        .iter()
        .map(|&(b, tilt_deg): &(f64, f64)| {
            let t = tilt_deg.to_radians();
            SpotLight::new(
                Vec3::new(b, 0.0, 0.20),
                Vec3::new(-t.sin(), 0.0, -t.cos()),
                30f64.to_radians(),
                c0,
            )
        })
        .collect()
}

fn simulate(medium: Medium, c0: f64, seed: u64, told_camera_x: f64) -> Vec<SheetFrame> {
    simulate_scaled(medium, c0, seed, told_camera_x, &[1.0; 4])
}

/// [`simulate`] with frame k's light at `scale[k]` times `c0` (a shorter
/// exposure, a dimmer LED), the fit told so by `relative_intensity`.
fn simulate_scaled(
    medium: Medium,
    c0: f64,
    seed: u64,
    told_camera_x: f64,
    scale: &[f64; 4],
) -> Vec<SheetFrame> {
    let sh = sheet();
    let mesh = crate::scenes::plane(Vec3::new(0.0, 0.0, SHEET_Z), 0.5, 0.5, 4, 4);
    let surface = Surface::new(mesh.clone(), Albedo::Uniform(sh.albedo));
    let bvh = Bvh::new(&mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium,
    };
    let sensor = Sensor::default();
    let cam = camera_at(0.0);
    lights(c0)
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let l = &SpotLight {
                c0: l.c0 * scale[k],
                ..*l
            };
            let f = render(&scene, &cam, l, &RenderSettings::default());
            let on = f.expose(&sensor, seed + 2 * k as u64);
            let off = sensor.expose(&vec![0.0; f.clean.len()], f.width, seed + 2 * k as u64 + 1);
            SheetFrame {
                camera: camera_at(told_camera_x),
                light: *l,
                image_e: on
                    .electrons
                    .iter()
                    .zip(&off.electrons)
                    .map(|(a, b)| a - b)
                    .collect(),
                saturated: on.saturated,
                frames_averaged: 1,
                relative_intensity: scale[k],
                noise_var_e2: None,
            }
        })
        .collect()
}

/// c0 that puts the brightest direct signal near half the full well.
fn c0_for(beta: f64) -> f64 {
    let r: f64 = 0.20;
    let e_per_c0 = (-2.0 * beta * r).exp() / (r * r) / PI;
    12_000.0 / e_per_c0
}

#[test]
fn recovers_the_medium_within_tolerance_and_its_errors_are_honest() {
    for (n, &(beta, g)) in [(2.5, 0.6), (5.0, 0.8), (5.0, 0.6), (2.5, 0.8)]
        .iter()
        .enumerate()
    {
        let truth = Medium::new(beta, g);
        let c0 = c0_for(beta);
        let frames = simulate(truth, c0, 100 + n as u64, 0.0);
        let fit = fit_medium(&sheet(), &frames, &MediumFitOptions::default()).unwrap();
        let msg = format!("truth beta {beta} g {g} c0 {c0:.1}: {fit:?}");
        assert!(fit.warnings.is_empty(), "{msg}");
        assert!(
            (fit.beta_per_m.value / beta - 1.0).abs() < 0.02,
            "beta: {msg}"
        );
        assert!((fit.g.value - g).abs() < 0.03, "g: {msg}");
        assert!((fit.c0.value / c0 - 1.0).abs() < 0.02, "c0: {msg}");
        assert!(fit.beta_per_m.covers(beta, 3.0), "beta SE: {msg}");
        assert!(fit.g.covers(g, 3.0), "g SE: {msg}");
        assert!(fit.c0.covers(c0, 3.0), "c0 SE: {msg}");
        assert!(fit.reduced_chi2 < 1.5, "chi2: {msg}");
    }
}

#[test]
fn omega_and_offset_can_be_fitted_too() {
    let truth = Medium {
        beta_per_m: 4.0,
        g: 0.7,
        omega: 0.8,
    };
    let c0 = c0_for(4.0);
    let mut frames = simulate(truth, c0, 7, 0.0);
    for f in &mut frames {
        for v in &mut f.image_e {
            *v += 40.0;
        }
    }
    let opts = MediumFitOptions {
        omega: OmegaFit::Fitted,
        fit_offset: true,
        ..MediumFitOptions::default()
    };
    let fit = fit_medium(&sheet(), &frames, &opts).unwrap();
    let msg = format!("{fit:?}");
    let omega = fit.omega.unwrap();
    let offset = fit.offset_e.unwrap();
    assert!(
        omega.covers(0.8, 3.0) && (omega.value - 0.8).abs() < 0.05,
        "{msg}"
    );
    assert!(offset.covers(40.0, 3.0), "{msg}");
    assert!(fit.beta_per_m.covers(4.0, 3.0), "{msg}");
    assert!(fit.g.covers(0.7, 3.0), "{msg}");
    assert_eq!(fit.parameters.len(), 5);
    // a correlation matrix: unit diagonal, symmetric, entries in [-1, 1]
    for a in 0..5 {
        assert!((fit.correlation[a * 5 + a] - 1.0).abs() < 1e-9);
        for b in 0..5 {
            let c = fit.correlation[a * 5 + b];
            assert!(c.abs() <= 1.0 + 1e-9 && (c - fit.correlation[b * 5 + a]).abs() < 1e-9);
        }
    }
}

#[test]
fn omega_held_at_a_value_and_frames_at_other_exposures() {
    // omega 0.9 held at the truth; one frame at half, one at 1.5 times
    // the light (exposure or LED power), the fit told so
    let truth = Medium {
        beta_per_m: 3.0,
        g: 0.7,
        omega: 0.9,
    };
    let c0 = c0_for(3.0);
    let frames = simulate_scaled(truth, c0, 21, 0.0, &[1.0, 0.5, 1.0, 1.5]);
    let opts = MediumFitOptions {
        omega: OmegaFit::Held(0.9),
        ..MediumFitOptions::default()
    };
    let fit = fit_medium(&sheet(), &frames, &opts).unwrap();
    let msg = format!("{fit:?}");
    assert!(fit.warnings.is_empty(), "{msg}");
    assert!((fit.beta_per_m.value / 3.0 - 1.0).abs() < 0.02, "{msg}");
    assert!((fit.g.value - 0.7).abs() < 0.03, "{msg}");
    assert!((fit.c0.value / c0 - 1.0).abs() < 0.02, "{msg}");
    assert_eq!(fit.medium().omega, 0.9);
    assert!(fit.omega.is_none() && fit.parameters.len() == 3, "{msg}");
    // held at 1 instead, the same frames fit worse
    let at_one = fit_medium(&sheet(), &frames, &MediumFitOptions::default()).unwrap();
    assert!(at_one.reduced_chi2 > fit.reduced_chi2, "{at_one:?}");
}

#[test]
fn noise_free_frames_with_empty_pixels_fit() {
    // a renderer's frames: no read noise, no photon noise, and pixels that
    // hold exactly 0 (here a dead column); they must not get infinite weight
    let truth = Medium::new(3.0, 0.7);
    let c0 = c0_for(3.0);
    let sh = sheet();
    let mesh = crate::scenes::plane(Vec3::new(0.0, 0.0, SHEET_Z), 0.5, 0.5, 4, 4);
    let surface = Surface::new(mesh.clone(), Albedo::Uniform(sh.albedo));
    let bvh = Bvh::new(&mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: truth,
    };
    let cam = camera_at(0.0);
    let frames: Vec<SheetFrame> = lights(c0)
        .iter()
        .map(|l| {
            let f = render(&scene, &cam, l, &RenderSettings::default());
            let mut image_e: Vec<f32> = f.clean.iter().map(|&v| v as f32).collect();
            for row in 0..f.height {
                image_e[row * f.width + 17] = 0.0;
            }
            SheetFrame {
                camera: cam.clone(),
                light: *l,
                saturated: vec![false; image_e.len()],
                image_e,
                frames_averaged: 1,
                relative_intensity: 1.0,
                noise_var_e2: None,
            }
        })
        .collect();
    let opts = MediumFitOptions {
        read_noise_e: 0.0,
        ..MediumFitOptions::default()
    };
    let fit = fit_medium(&sh, &frames, &opts).unwrap();
    assert!((fit.beta_per_m.value / 3.0 - 1.0).abs() < 0.01, "{fit:?}");
    assert!((fit.g.value - 0.7).abs() < 0.01, "{fit:?}");
    assert!((fit.c0.value / c0 - 1.0).abs() < 0.01, "{fit:?}");
}

#[test]
fn a_fitted_omega_stays_in_its_bounds() {
    // frames with 2.5 times the scattered light single scattering with
    // omega = 1 gives (as multiple scattering adds): unbounded, omega
    // came out far above 1 and medium.toml could not be used
    let excess = Medium {
        beta_per_m: 3.0,
        g: 0.7,
        omega: 2.5,
    };
    let frames = simulate(excess, c0_for(3.0), 31, 0.0);
    let opts = MediumFitOptions {
        omega: OmegaFit::Fitted,
        ..MediumFitOptions::default()
    };
    let fit = fit_medium(&sheet(), &frames, &opts).unwrap();
    let omega = fit.omega.unwrap();
    assert_eq!(omega.value, 1.0, "{fit:?}");
    assert!(omega.std_error.is_nan(), "{fit:?}");
    assert!(
        fit.warnings
            .iter()
            .any(|w| w.contains("omega ran into its bound")),
        "{fit:?}"
    );
    assert!(fit.medium().validate().is_ok());
    assert!(!fit.parameters.contains(&"omega".to_string()));
}

#[test]
fn a_wrong_pose_is_flagged() {
    let truth = Medium::new(5.0, 0.6);
    // frames taken with the camera at x = 0, the fit told x = 2 cm
    let frames = simulate(truth, c0_for(5.0), 11, 0.02);
    let fit = fit_medium(&sheet(), &frames, &MediumFitOptions::default()).unwrap();
    assert!(
        fit.warnings.iter().any(|w| w.contains("times the noise")),
        "{fit:?}"
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut frames = simulate(Medium::new(3.0, 0.6), c0_for(3.0), 3, 0.0);
    frames[0].image_e.pop();
    let e = fit_medium(&sheet(), &frames, &MediumFitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("frame 0"), "{e}");
    assert!(fit_medium(&sheet(), &[], &MediumFitOptions::default()).is_err());
    let dark = Sheet {
        albedo: 0.0,
        ..sheet()
    };
    assert!(fit_medium(&dark, &frames[1..], &MediumFitOptions::default()).is_err());
}

#[test]
fn model_image_reproduces_the_noise_free_render() {
    // The fit's model at the true parameters against the renderer's clean
    // image: an independent code path (adaptive grid vs exact per pixel).
    let truth = Medium::new(3.0, 0.7);
    let c0 = c0_for(3.0);
    let sh = sheet();
    let mesh = crate::scenes::plane(Vec3::new(0.0, 0.0, SHEET_Z), 0.5, 0.5, 4, 4);
    let surface = Surface::new(mesh.clone(), Albedo::Uniform(sh.albedo));
    let bvh = Bvh::new(&mesh);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: truth,
    };
    let cam = camera_at(0.0);
    let l = lights(c0)[1];
    let f = render(&scene, &cam, &l, &RenderSettings::default());
    let frame = SheetFrame {
        camera: cam,
        light: l,
        image_e: vec![0.0; f.clean.len()],
        saturated: vec![false; f.clean.len()],
        frames_averaged: 1,
        relative_intensity: 1.0,
        noise_var_e2: None,
    };
    let fit = MediumFit {
        beta_per_m: Estimate::new(3.0, 0.0),
        g: Estimate::new(0.7, 0.0),
        c0: Estimate::new(c0, 0.0),
        omega: None,
        held_omega: None,
        offset_e: None,
        parameters: vec![],
        correlation: vec![],
        residual_rms_e: 0.0,
        residual_rms_relative: 0.0,
        reduced_chi2: 1.0,
        model_rel_error: 0.0,
        pixels_used: 0,
        iterations: 0,
        warnings: vec![],
    };
    let m = model_image(&sh, &frame, &fit, &MediumFitOptions::default());
    let cam = frame.camera.clone();
    let mut worst: f64 = 0.0;
    for (k, (&a, &b)) in m.iter().zip(&f.clean).enumerate() {
        let (i, j) = (k % f.width, k / f.width);
        let p = cam.ray_dir(i as f64, j as f64).unwrap();
        let s = cam.position() + p * (0.20 / -p.z);
        let ang = (s - l.position).normalized().dot(l.direction).acos();
        if (ang - l.half_angle_rad).abs() < 1f64.to_radians() {
            continue; // the cone's edge
        }
        worst = worst.max((a as f64 / b - 1.0).abs());
    }
    assert!(worst < 5e-3, "worst relative difference {worst}");
}
