//! `nbuv render --physics full`: the path tracer's outputs present and
//! loadable, the same seed giving the same image, and bad flags refused by
//! name.

use crate::util::{nbuv, tempdir};

const SCENE: &str = r#"
[camera]
position_m = [0.0, 0.0, 0.2]
look_at_m = [0.0, 0.0, 0.0]
width = 32
height = 24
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

fn exr(dir: &std::path::Path, name: &str) -> Vec<f32> {
    let (w, h, v) = nbuv::io::read_exr_f32(dir.join(name)).unwrap();
    assert_eq!((w, h), (32, 24), "{name}");
    v
}

#[test]
fn full_physics_writes_the_image_its_error_and_its_single_scatter_part() {
    let dir = tempdir();
    std::fs::write(dir.path().join("scene.toml"), SCENE).unwrap();
    let run = |out: &str, seed: &str| {
        let o = nbuv(
            dir.path(),
            &[
                "render",
                "--scene",
                "scene.toml",
                "--out",
                out,
                "--physics",
                "full",
                "--spp",
                "16",
                "--seed",
                seed,
                "--npy",
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("a", "3");
    run("b", "3");
    run("c", "4");
    let a = dir.path().join("a");
    let (i, se, single) = (
        exr(&a, "I.exr"),
        exr(&a, "I_std_error.exr"),
        exr(&a, "I_single.exr"),
    );
    exr(&a, "I_single_std_error.exr");
    exr(&a, "I_noisy.exr");
    let npy: Vec<f32> = nbuv::io::read_npy(a.join("I.npy")).unwrap().2;
    assert_eq!(npy, i);
    // every order of scattering holds at least the single-scatter part, and
    // in water of beta = 5 /m, omega = 1 clearly more
    let (sum_i, sum_s): (f64, f64) = (
        i.iter().map(|&x| x as f64).sum(),
        single.iter().map(|&x| x as f64).sum(),
    );
    assert!(sum_i > 1.5 * sum_s && sum_s > 0.0, "{sum_i} vs {sum_s}");
    assert!(se.iter().zip(&i).all(|(s, v)| *s >= 0.0 && *s < *v + 1e-3));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("render.json")).unwrap()).unwrap();
    assert_eq!(json["physics"], "full");
    assert_eq!(json["metadata"]["spp"], 16);
    assert_eq!(json["metadata"]["passes"], 16);
    // the seed decides the image
    assert_eq!(i, exr(&dir.path().join("b"), "I.exr"));
    assert_ne!(i, exr(&dir.path().join("c"), "I.exr"));
}

#[test]
fn bad_path_tracer_flags_are_named() {
    let dir = tempdir();
    std::fs::write(dir.path().join("scene.toml"), SCENE).unwrap();
    for (args, what) in [
        (vec!["--physics", "full", "--spp", "17"], "--spp 17"),
        (vec!["--physics", "full", "--spp", "0"], "spp"),
        (
            vec!["--physics", "full", "--spp", "16", "--passes", "3"],
            "passes",
        ),
        (vec!["--physics", "fuul"], "unknown physics"),
        (vec!["--spp", "16"], "--physics full"),
        (
            vec!["--physics", "full", "--pixel-filter", "gauss"],
            "pixel filter",
        ),
    ] {
        let mut all = vec!["render", "--scene", "scene.toml", "--out", "x"];
        all.extend(args.iter());
        let o = nbuv(dir.path(), &all);
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(what) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
}
