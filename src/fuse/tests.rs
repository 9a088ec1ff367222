//! The shared fusion: the ambient-only mask, frames averaged, outputs.

use std::path::Path;

use super::*;
use crate::estimate::QualityParams;
use crate::geometry::{Bvh, Intrinsics};
use crate::scene_file::SceneSpec;

/// The box on the floor of `scenes/box-on-floor.toml` at 96 x 72: the box
/// casts a shadow on the floor, part of the floor is outside the beam.
fn box_scene() -> SceneSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/box-on-floor.toml");
    let mut spec = SceneSpec::load(&path).unwrap();
    spec.camera.intrinsics = Intrinsics::from_hfov(96, 72, 60f64.to_radians());
    spec
}

// long: one scenario: a rendered view, the mask against an independent count
#[test]
fn the_ambient_only_mask_drops_exactly_the_pixels_without_direct_light() {
    let spec = box_scene();
    let bvh = Bvh::new(&spec.surface.mesh);
    let settings = RenderSettings::fast();
    let scene = Scene {
        surface: &spec.surface,
        bvh: &bvh,
        medium: spec.medium,
    };
    let frame = render(&scene, &spec.camera, &spec.light, &settings);
    let none = vec![false; frame.clean.len()];
    let kept = PixelMask::None.excluded(&frame, &none);
    assert!(kept.iter().all(|&e| !e));
    let ex = PixelMask::AmbientOnly.excluded(&frame, &none);
    let seen = |k: usize| frame.face_id[k] >= 0;
    // every seen pixel in a cast shadow or outside the cone is left out
    // (D = 0 there), every directly lit one is kept
    let dark: Vec<usize> = (0..ex.len())
        .filter(|&k| seen(k) && !frame.lit[k])
        .collect();
    assert!(
        dark.len() > 50,
        "the scene has shadow: {} pixels",
        dark.len()
    );
    assert!(dark.iter().all(|&k| ex[k]));
    // directly lit pixels are dropped only at grazing light (D under 5%
    // of D + A), a few at most
    let lit: Vec<usize> = (0..ex.len()).filter(|&k| frame.lit[k]).collect();
    let lit_dropped: Vec<usize> = lit.iter().copied().filter(|&k| ex[k]).collect();
    assert!(
        lit_dropped.len() * 50 < lit.len(),
        "{} of {}",
        lit_dropped.len(),
        lit.len()
    );
    for &k in &lit_dropped {
        let (d, a) = (frame.direct[k], frame.ambient[k]);
        assert!(
            d < AMBIENT_ONLY_DIRECT_FRACTION * (d + a),
            "pixel {k}: D {d} A {a}"
        );
    }
    // saturated pixels stay excluded under either mask
    let mut sat = none.clone();
    let lit_px = (0..ex.len()).find(|&k| frame.lit[k]).unwrap();
    sat[lit_px] = true;
    assert!(PixelMask::AmbientOnly.excluded(&frame, &sat)[lit_px]);
    assert!(PixelMask::None.excluded(&frame, &sat)[lit_px]);

    // fused: with the mask, faces seen only in the dark get no information
    let model = |mask| {
        let m = ScanModel::new(
            &spec.surface,
            &bvh,
            spec.medium,
            spec.sensor,
            spec.camera.intrinsics,
            0.5,
            QualityParams::new(2.0e4),
        );
        FuseSetup::new(m, settings, mask).unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let image: Vec<f32> = frame.clean.iter().map(|&v| v as f32).collect();
    let mut informed = Vec::new();
    for mask in [PixelMask::None, PixelMask::AmbientOnly] {
        let setup = model(mask);
        let mut f = Fusion::new(&setup);
        f.add_view(
            &setup,
            &ViewFrame {
                name: "box",
                camera: spec.camera.clone(),
                light: spec.light,
                width: 96,
                height: 72,
                image_e: &image,
                saturated: &none,
                frames_averaged: 1,
                stem: "v",
            },
            dir.path(),
        )
        .unwrap();
        informed.push(f.faces.q_sum.iter().filter(|&&q| q > 0.0).count());
        // the noise-free image descatters to the true albedo where kept
        let rho = f.faces.rho_ml();
        for (k, &q) in f.faces.q_sum.iter().enumerate() {
            if q > 1e3 {
                assert!((rho[k] - 0.5).abs() < 0.02, "face {k}: {}", rho[k]);
            }
        }
    }
    assert!(informed[1] < informed[0], "{informed:?}");
    assert!(informed[1] > 0, "{informed:?}");
}

#[test]
fn averaged_frames_divide_the_variance_and_outputs_are_written() {
    let spec = box_scene();
    let bvh = Bvh::new(&spec.surface.mesh);
    let settings = RenderSettings::fast();
    let m = ScanModel::new(
        &spec.surface,
        &bvh,
        spec.medium,
        spec.sensor,
        spec.camera.intrinsics,
        0.5,
        QualityParams::new(2.0e4),
    );
    let setup = FuseSetup::new(m, settings, PixelMask::None).unwrap();
    let scene = Scene {
        surface: &spec.surface,
        bvh: &bvh,
        medium: spec.medium,
    };
    let frame = render(&scene, &spec.camera, &spec.light, &settings);
    let image: Vec<f32> = frame.clean.iter().map(|&v| v as f32).collect();
    let none = vec![false; image.len()];
    let dir = tempfile::tempdir().unwrap();
    let mut q = Vec::new();
    for n in [1usize, 4] {
        let mut f = Fusion::new(&setup);
        let view = ViewFrame {
            name: "box",
            camera: spec.camera.clone(),
            light: spec.light,
            width: 96,
            height: 72,
            image_e: &image,
            saturated: &none,
            frames_averaged: n,
            stem: "v",
        };
        f.add_view(&setup, &view, dir.path()).unwrap();
        q.push(f.faces.q_sum.clone());
        if n == 4 {
            let files = f
                .write_outputs(dir.path(), "box", &spec.surface.mesh)
                .unwrap();
            assert!(files.iter().all(|p| p.exists()));
            let (w, h, table) =
                crate::io::read_npy::<f64>(dir.path().join("box_faces.npy")).unwrap();
            assert_eq!((w, h), (2, spec.surface.mesh.face_count()));
            let (rho, sigma) = (f.faces.rho_ml(), f.faces.sigma_ml());
            for k in 0..h {
                assert_eq!((table[2 * k], table[2 * k + 1]), (rho[k], sigma[k]));
            }
        }
    }
    // four frames averaged: four times the information on every face seen
    for (a, b) in q[0].iter().zip(&q[1]) {
        assert!((b - 4.0 * a).abs() <= 1e-9 * b.abs().max(1.0), "{a} {b}");
    }
    // a frame of the wrong size is refused by name
    let mut f = Fusion::new(&setup);
    let e = f
        .add_view(
            &setup,
            &ViewFrame {
                name: "small.npy",
                camera: spec.camera.clone(),
                light: spec.light,
                width: 95,
                height: 72,
                image_e: &image[..95 * 72],
                saturated: &none[..95 * 72],
                frames_averaged: 1,
                stem: "v",
            },
            dir.path(),
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("small.npy") && e.contains("95 x 72"), "{e}");
}
