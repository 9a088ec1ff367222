//! `nbuv render`: outputs present and loadable, seeds reproducible, bad
//! input reported by file and field.

use crate::util::{nbuv, tempdir};

const SCENE: &str = r#"
[camera]
position_m = [0.0, 0.0, 0.2]
look_at_m = [0.0, 0.0, 0.0]
width = 48
height = 36
hfov_deg = 60.0

[light]
position_m = [0.05, 0.0, 0.2]
look_at_m = [0.0, 0.0, 0.0]
half_angle_deg = 35.0
c0 = 8000.0

[medium]
beta_per_m = 5.0
g = 0.6

[surface]
plane = { size_m = [0.6, 0.5], cells = [6, 5] }
albedo = 0.6
"#;

// long: one scenario: render twice, load every output, compare the noise
#[test]
fn render_writes_loadable_outputs_and_same_seed_same_noise() {
    let dir = tempdir();
    std::fs::write(dir.path().join("scene.toml"), SCENE).unwrap();
    let out = nbuv(
        dir.path(),
        &[
            "render",
            "--scene",
            "scene.toml",
            "--out",
            "a",
            "--npy",
            "--seed",
            "5",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in ["D", "A", "B", "E", "I", "I_noisy", "albedo", "depth"] {
        let (w, h, v) = nbuv::io::read_exr_f32(dir.path().join(format!("a/{name}.exr"))).unwrap();
        assert_eq!((w, h), (48, 36), "{name}");
        let n: Vec<f32> = nbuv::io::read_npy(dir.path().join(format!("a/{name}.npy")))
            .unwrap()
            .2;
        assert_eq!(v.len(), n.len());
        for (x, y) in v.iter().zip(&n) {
            assert!(
                x == y || (x.is_nan() && y.is_nan()),
                "{name}: exr and npy agree"
            );
        }
    }
    let png = nbuv::io::read_png(dir.path().join("a/preview.png")).unwrap();
    assert_eq!((png.width, png.height), (48, 36));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("a/render.json")).unwrap())
            .unwrap();
    assert_eq!(json["metadata"]["seed"], 5);
    // I = rho E + B holds in the files (rho = 0.6 everywhere on the plane)
    let (_, _, i) = nbuv::io::read_exr_f32(dir.path().join("a/I.exr")).unwrap();
    let (_, _, e) = nbuv::io::read_exr_f32(dir.path().join("a/E.exr")).unwrap();
    let (_, _, b) = nbuv::io::read_exr_f32(dir.path().join("a/B.exr")).unwrap();
    for k in 0..i.len() {
        let expect = 0.6 * e[k] as f64 + b[k] as f64;
        assert!(
            (i[k] as f64 - expect).abs() <= 1e-5 * expect.max(1.0),
            "pixel {k}"
        );
    }
    // same seed: identical noisy image; other seed: different
    let out = nbuv(
        dir.path(),
        &[
            "render",
            "--scene",
            "scene.toml",
            "--out",
            "b",
            "--seed",
            "5",
        ],
    );
    assert!(out.status.success());
    let out = nbuv(
        dir.path(),
        &[
            "render",
            "--scene",
            "scene.toml",
            "--out",
            "c",
            "--seed",
            "6",
        ],
    );
    assert!(out.status.success());
    let a = nbuv::io::read_exr_f32(dir.path().join("a/I_noisy.exr"))
        .unwrap()
        .2;
    let b = nbuv::io::read_exr_f32(dir.path().join("b/I_noisy.exr"))
        .unwrap()
        .2;
    let c = nbuv::io::read_exr_f32(dir.path().join("c/I_noisy.exr"))
        .unwrap()
        .2;
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_scene_is_reported_by_file_and_field() {
    let dir = tempdir();
    std::fs::write(
        dir.path().join("bad.toml"),
        SCENE.replace("g = 0.6", "g = 2.0"),
    )
    .unwrap();
    let out = nbuv(dir.path(), &["render", "--scene", "bad.toml", "--out", "x"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("medium") && err.contains('g'),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let out = nbuv(
        dir.path(),
        &["render", "--scene", "missing.toml", "--out", "x"],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.toml"));
}
