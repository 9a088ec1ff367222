//! Frames from disk: `nbuv export` then `nbuv fuse --frames` reproduces a
//! scan; frames rendered by nbuv and written as 16-bit TIFF in DN fuse like
//! the same frames as `.npy` in e-, with the albedo RMSE against a texture;
//! `nbuv calibrate medium --frames` recovers the medium.

use std::path::Path;

use nbuv::geometry::{Bvh, Camera, Intrinsics, Pose, SpotLight, Surface};
use nbuv::math::Vec3;
use nbuv::optics::{Medium, Sensor};
use nbuv::render::{render, RenderSettings, Scene};

use crate::util::{nbuv, tempdir};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");

fn ok(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Per-face (albedo, sigma) of `DIR/NAME_faces.npy`.
fn faces(dir: &Path, name: &str) -> Vec<(f64, f64)> {
    let (w, h, t) = nbuv::io::read_npy::<f64>(dir.join(format!("{name}_faces.npy"))).unwrap();
    assert_eq!(w, 2);
    (0..h).map(|k| (t[2 * k], t[2 * k + 1])).collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

// long: one scenario: scan, export, re-fuse, compare face by face
#[test]
fn an_exported_scan_fuses_from_its_frames_to_the_same_faces() {
    let dir = tempdir();
    let d = dir.path();
    ok(&nbuv(
        d,
        &[
            "scan", "--rig", RIG, "--out", "run", "--width", "160", "--views", "3",
        ],
    ));
    ok(&nbuv(d, &["export", "run", "--out", "exp"]));
    for name in ["nbuv", "fixed"] {
        let out = format!("from_{name}");
        ok(&nbuv(
            d,
            &[
                "fuse",
                "--frames",
                &format!("exp/{name}.toml"),
                "--out",
                &out,
            ],
        ));
        let (scan, frames) = (faces(&d.join("run"), name), faces(&d.join(&out), name));
        assert_eq!(scan.len(), frames.len());
        let mut worst: f64 = 0.0;
        for ((a, sa), (b, sb)) in scan.iter().zip(&frames) {
            worst = worst.max((a - b).abs()).max((sa / sb - 1.0).abs());
        }
        eprintln!("{name}: scan and frames routes differ by {worst:e} at most");
        assert!(
            worst < 1e-9,
            "{name}: per-face albedo or sigma differ by {worst:e}"
        );
        // every output a scan writes
        for f in [
            "report.html",
            "summary.json",
            "path.png",
            "sigma_maps.png",
            "sigma_histogram.png",
            "albedo_maps.png",
            "error_maps.png",
            "nbuv.log",
        ] {
            assert!(d.join(&out).join(f).exists(), "{out}/{f}");
        }
        // frames from disk: the report says they are real, not simulated
        let html = std::fs::read_to_string(d.join(&out).join("report.html")).unwrap();
        assert!(html.contains("REAL: not simulated"), "{out}/report.html");
        assert!(!html.contains("SIMULATED"), "{out}/report.html");
        assert!(html.contains("frames from disk"), "{out}/report.html");
        for suffix in [
            ".obj",
            ".mtl",
            "_albedo.png",
            "_faces.ply",
            "_sigma.exr",
            "_albedo.npy",
        ] {
            assert!(
                d.join(&out).join(format!("{name}{suffix}")).exists(),
                "{name}{suffix}"
            );
        }
        assert!(d
            .join(&out)
            .join(format!("frames/{name}_002_rho_hat.exr"))
            .exists());
        // the truth came along as a texture: the summary has the albedo
        // error, close to the scan's against the procedural truth
        let s = json(&d.join(&out).join("summary.json"));
        let st = &s["strategies"][name];
        let (rmse, z) = (
            st["albedo_rmse"].as_f64().unwrap(),
            st["z_std"].as_f64().unwrap(),
        );
        assert!(rmse > 0.0 && rmse < 0.1, "{rmse}");
        assert!(
            z.is_finite() && st["albedo_bias"].as_f64().is_some(),
            "{st}"
        );
    }
    // a medium file out of range: fuse says to calibrate again, not to resume
    let rig = std::fs::read_to_string(RIG).unwrap();
    std::fs::write(d.join("rig.toml"), rig).unwrap();
    std::fs::create_dir_all(d.join("calibration")).unwrap();
    std::fs::write(
        d.join("calibration/medium.toml"),
        "[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 25053.0\nc0 = 5000.0\n",
    )
    .unwrap();
    let r = nbuv(d, &["fuse", "run", "--rig", "rig.toml"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("omega") && err.contains("nbuv calibrate medium"),
        "{err}"
    );
    assert!(!err.contains("--resume"), "{err}");
}

/// The tank seen by a camera 0.2 m above it whose image top is world +x
/// (the rig's camera turned by 90 degrees), the light 6 cm beside it.
fn rotated_view(x_m: f64) -> (Camera, SpotLight) {
    let k = Intrinsics::from_hfov(160, 120, 60f64.to_radians());
    let eye = Vec3::new(x_m, 0.0, 0.2);
    let cam = Camera::new(k, Pose::looking(eye, -Vec3::Z, Vec3::X));
    let light = SpotLight::new(
        Vec3::new(x_m, 0.06, 0.2),
        -Vec3::Z,
        30f64.to_radians(),
        5000.0,
    );
    (cam, light)
}

fn vec3(v: Vec3) -> String {
    format!("[{:?}, {:?}, {:?}]", v.x, v.y, v.z)
}

// long: one scenario: the same views as TIFF and as npy, fused and compared
#[test]
fn tiff_frames_in_dn_fuse_like_npy_frames_in_electrons() {
    let dir = tempdir();
    let d = dir.path();
    let tank = nbuv::scenes::builtin("tank").unwrap();
    let surface: &Surface = &tank.surface;
    // the truth as a texture over the mesh's own UVs
    let atlas = nbuv::estimate::atlas::Atlas::build(&surface.mesh, 2.0e6).unwrap();
    let texels = nbuv::report::surface_texels(surface, &atlas);
    nbuv::report::write_textured_obj(d, "truth", &surface.mesh, &atlas, &texels).unwrap();
    let bvh = Bvh::new(&surface.mesh);
    let medium = Medium::new(5.0, 0.6);
    let scene = Scene {
        surface,
        bvh: &bvh,
        medium,
    };
    let sensor = Sensor {
        gain_e_per_dn: 2.0,
        black_level_dn: 100.0,
        ..Sensor::default()
    };
    std::fs::write(
        d.join("sensor.toml"),
        "[sensor]\ngain_e_per_dn = 2.0\nread_noise_e = 13.1\nfull_well_e = 24000.0\nblack_level_dn = 100.0\n",
    )
    .unwrap();
    std::fs::write(
        d.join("medium.toml"),
        "[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 1.0\nc0 = 5000.0\nexposure_s = 0.05\n",
    )
    .unwrap();
    let k = Intrinsics::from_hfov(160, 120, 60f64.to_radians());
    let camera = format!(
        "[camera]\nwidth = 160\nheight = 120\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n",
        k.fx, k.fy, k.cx, k.cy
    );
    let mut tiff =
        format!("units = \"dn\"\nsensor = \"sensor.toml\"\nmedium = \"medium.toml\"\n{camera}");
    let mut npy = format!(
        "units = \"e-\"\nread_noise_e = 13.1\nfull_well_e = 24000.0\nmedium = \"medium.toml\"\n{camera}\
         [light]\ndirection = [0.0, 0.0, -1.0]\nhalf_angle_deg = 30.0\n"
    );
    for (i, x) in [-0.03, 0.0, 0.03].iter().enumerate() {
        let (cam, light) = rotated_view(*x);
        let frame = render(&scene, &cam, &light, &RenderSettings::fast());
        let lit = frame.expose(&sensor, 10 + i as u64);
        let dark = sensor.expose(&vec![0.0; frame.clean.len()], 160, 20 + i as u64);
        assert!(
            !lit.saturated.iter().any(|&s| s),
            "keep the frames below saturation"
        );
        nbuv::io::write_tiff_gray16(d.join(format!("v{i}.tiff")), 160, 120, &lit.dn).unwrap();
        nbuv::io::write_tiff_gray16(d.join(format!("v{i}_dark.tiff")), 160, 120, &dark.dn).unwrap();
        let e: Vec<f32> = lit
            .dn
            .iter()
            .zip(&dark.dn)
            .map(|(&l, &k)| ((l as f32 - k as f32) as f64 * 2.0) as f32)
            .collect();
        nbuv::io::write_npy(d.join(format!("v{i}.npy")), 160, 120, &e).unwrap();
        let r = cam.pose.rotation.rows;
        tiff += &format!(
            "\n[[frame]]\nimage = \"v{i}.tiff\"\ndark = \"v{i}_dark.tiff\"\nexposure_s = 0.05\n\
             camera = {{ position_m = {}, R_world_from_cam = [{}, {}, {}] }}\n\
             light = {{ position_m = {}, direction = [0.0, 0.0, -1.0], half_angle_deg = 30.0 }}\n",
            vec3(cam.position()),
            vec3(r[0]),
            vec3(r[1]),
            vec3(r[2]),
            vec3(light.position)
        );
        npy += &format!(
            "\n[[frame]]\nimage = \"v{i}.npy\"\nexposure_s = 0.05\n\
             camera = {{ position_m = {}, look_at_m = {}, up = [1.0, 0.0, 0.0] }}\n\
             light = {{ position_m = {} }}\n",
            vec3(cam.position()),
            vec3(cam.position() - Vec3::Z * 0.2),
            vec3(light.position)
        );
    }
    // nbuv's own frames scatter once: the single model descatters them
    let single = "\n[fusion]\nmodel = \"single\"\n";
    let (tiff, npy) = (
        tiff.replacen("\n[[frame]]", &format!("{single}\n[[frame]]"), 1),
        npy.replacen("\n[[frame]]", &format!("{single}\n[[frame]]"), 1),
    );
    std::fs::write(d.join("tiff.toml"), tiff).unwrap();
    std::fs::write(d.join("npy.toml"), npy).unwrap();
    for m in ["tiff", "npy"] {
        ok(&nbuv(
            d,
            &[
                "fuse",
                "--frames",
                &format!("{m}.toml"),
                "--mesh",
                "truth.obj",
                "--truth-texture",
                "truth_albedo.png",
                "--out",
                m,
            ],
        ));
    }
    let (a, b) = (faces(&d.join("tiff"), "tiff"), faces(&d.join("npy"), "npy"));
    let worst = a
        .iter()
        .zip(&b)
        .map(|((x, sx), (y, sy))| (x - y).abs().max((sx / sy - 1.0).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "DN TIFF and e- npy fuse apart by {worst:e}");
    // the albedo RMSE against the texture, and against the procedural
    // truth computed here: the camera's rotation was honoured
    let s = json(&d.join("tiff/summary.json"));
    let st = &s["strategies"]["tiff"];
    let rmse = st["albedo_rmse"].as_f64().unwrap();
    let (mut se, mut w) = (0.0, 0.0);
    let prior_sigma = (1.0f64 / 12.0).sqrt();
    for (f, &(rho, sigma)) in a.iter().enumerate() {
        if sigma < prior_sigma * (1.0 - 1e-9) {
            let area = surface.mesh.areas_m2()[f];
            se += area * (rho - surface.face_mean_albedo(f)).powi(2);
            w += area;
        }
    }
    let direct = (se / w).sqrt();
    eprintln!("albedo RMSE against the texture {rmse}, against the procedural truth {direct}");
    assert!(rmse < 0.1, "albedo RMSE {rmse} against the texture");
    assert!(
        (rmse - direct).abs() < 0.2 * direct + 0.002,
        "RMSE against the texture {rmse}, against the procedural truth {direct}"
    );
    assert!(st["z_mean"].as_f64().unwrap().abs() < 1.0, "{st}");
}

/// Four sheet frames rendered by nbuv (the rig's calibration states: the
/// camera 0.2 m above a white sheet, the light at 3-15 cm, one state at half
/// the exposure), exposed with photon and read noise, as 16-bit PNG in DN.
fn sheet_frames(d: &Path, truth: Medium, c0: f64) {
    let sheet = nbuv::scenes::plane(Vec3::ZERO, 0.5, 0.5, 4, 4);
    let surface = Surface::new(sheet.clone(), nbuv::geometry::Albedo::Uniform(0.9));
    let bvh = Bvh::new(&sheet);
    let scene = Scene {
        surface: &surface,
        bvh: &bvh,
        medium: truth,
    };
    nbuv::geometry::save_mesh(&sheet, &d.join("sheet.obj")).unwrap();
    let sensor = Sensor {
        black_level_dn: 64.0,
        ..Sensor::default()
    };
    std::fs::write(
        d.join("sensor.toml"),
        "[sensor]\ngain_e_per_dn = 1.0\nread_noise_e = 13.1\nfull_well_e = 24000.0\nblack_level_dn = 64.0\n",
    )
    .unwrap();
    let cam = Camera::new(
        Intrinsics::from_hfov(200, 150, 60f64.to_radians()),
        Pose::looking(Vec3::new(0.0, 0.0, 0.2), -Vec3::Z, Vec3::Y),
    );
    let k = cam.intrinsics;
    let mut m = format!(
        "units = \"dn\"\nsensor = \"sensor.toml\"\n\
         [camera]\nwidth = 200\nheight = 150\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n\
         [sheet]\ncenter_m = [0.0, 0.0, 0.0]\nhalf_size_m = [0.25, 0.25]\nalbedo = 0.9\n\
         [light]\nhalf_angle_deg = 30.0\n",
        k.fx, k.fy, k.cx, k.cy
    );
    let states = [
        (0.03, 0.0, 1.0),
        (0.07, 0.0, 1.0),
        (0.11, 10.0, 0.5),
        (0.15, 20.0, 1.0),
    ];
    for (i, &(b, tilt_deg, exposure)) in states.iter().enumerate() {
        let t = f64::to_radians(tilt_deg);
        let dir = Vec3::new(-t.sin(), 0.0, -t.cos());
        let light = SpotLight::new(
            Vec3::new(b, 0.0, 0.2),
            dir,
            30f64.to_radians(),
            c0 * exposure,
        );
        let f = render(&scene, &cam, &light, &RenderSettings::default());
        let lit = f.expose(&sensor, 300 + i as u64);
        let dark = sensor.expose(&vec![0.0; f.clean.len()], 200, 400 + i as u64);
        nbuv::io::write_png_gray16(d.join(format!("s{i}.png")), 200, 150, &lit.dn).unwrap();
        nbuv::io::write_png_gray16(d.join(format!("s{i}_dark.png")), 200, 150, &dark.dn).unwrap();
        m += &format!(
            "\n[[frame]]\nimage = \"s{i}.png\"\ndark = \"s{i}_dark.png\"\nexposure_s = {:?}\n\
             camera = {{ position_m = [0.0, 0.0, 0.2], direction = [0.0, 0.0, -1.0] }}\n\
             light = {{ position_m = [{b:?}, 0.0, 0.2], direction = {} }}\n",
            0.05 * exposure,
            vec3(dir)
        );
    }
    std::fs::write(d.join("sheet.toml"), m).unwrap();
}

fn medium_toml(path: &Path) -> toml::Table {
    std::fs::read_to_string(path).unwrap().parse().unwrap()
}

// long: one scenario: render the sheet, write a manifest, fit, compare with the truth
#[test]
fn calibrate_medium_from_frames_recovers_the_medium() {
    let dir = tempdir();
    let d = dir.path();
    let truth = Medium {
        beta_per_m: 5.0,
        g: 0.6,
        omega: 0.9,
    };
    let r: f64 = 0.2;
    let c0 = 12_000.0 / ((-2.0 * 5.0 * r).exp() / (r * r) / std::f64::consts::PI);
    sheet_frames(d, truth, c0);
    let field = |t: &toml::Table, k: &str| t["medium"][k].as_float().unwrap();
    // omega held at its true value
    ok(&nbuv(
        d,
        &[
            "calibrate",
            "medium",
            "--frames",
            "sheet.toml",
            "--omega",
            "0.9",
            "--out",
            "held/medium.toml",
        ],
    ));
    let held = medium_toml(&d.join("held/medium.toml"));
    let msg = format!("{held:?}");
    assert!(
        (field(&held, "beta_per_m") / 5.0 - 1.0).abs() < 0.02,
        "{msg}"
    );
    assert!((field(&held, "g") - 0.6).abs() < 0.03, "{msg}");
    assert!((field(&held, "c0") / c0 - 1.0).abs() < 0.02, "{msg}");
    assert_eq!(field(&held, "omega"), 0.9);
    assert_eq!(field(&held, "exposure_s"), 0.05);
    assert!(
        (held["cone"]["half_angle_deg"].as_float().unwrap() - 30.0).abs() < 0.1,
        "{msg}"
    );
    for f in [
        "medium_residual.exr",
        "medium_profile.csv",
        "medium_profile.png",
    ] {
        assert!(d.join("held").join(f).exists(), "{f}");
    }
    // omega fitted: inside [0, 1], the medium recovered all the same
    ok(&nbuv(
        d,
        &[
            "calibrate",
            "medium",
            "--frames",
            "sheet.toml",
            "--fit-omega",
            "--out",
            "fitted/medium.toml",
        ],
    ));
    let fitted = medium_toml(&d.join("fitted/medium.toml"));
    let msg = format!("{fitted:?}");
    for (what, t) in [("held", &held), ("fitted", &fitted)] {
        eprintln!(
            "omega {what}: beta {:+.2}%, g {:+.4}, C0 {:+.2}%, omega {}",
            100.0 * (field(t, "beta_per_m") / 5.0 - 1.0),
            field(t, "g") - 0.6,
            100.0 * (field(t, "c0") / c0 - 1.0),
            field(t, "omega")
        );
    }
    let omega = field(&fitted, "omega");
    assert!(
        (0.0..=1.0).contains(&omega) && (omega - 0.9).abs() < 0.05,
        "{msg}"
    );
    assert!(
        (field(&fitted, "beta_per_m") / 5.0 - 1.0).abs() < 0.02,
        "{msg}"
    );
    assert!((field(&fitted, "g") - 0.6).abs() < 0.03, "{msg}");
    assert!((field(&fitted, "c0") / c0 - 1.0).abs() < 0.03, "{msg}");
    // the fitted file is what fuse takes: the sheet fuses to its albedo
    ok(&nbuv(
        d,
        &[
            "fuse",
            "--frames",
            "sheet.toml",
            "--mesh",
            "sheet.obj",
            "--medium",
            "fitted/medium.toml",
            "--out",
            "fused",
        ],
    ));
    let f = faces(&d.join("fused"), "sheet");
    let seen: Vec<f64> = f
        .iter()
        .filter(|(_, s)| *s < 0.01)
        .map(|(a, _)| *a)
        .collect();
    assert!(!seen.is_empty());
    let mean = seen.iter().sum::<f64>() / seen.len() as f64;
    assert!((mean - 0.9).abs() < 0.02, "sheet albedo fused to {mean}");
    // a wrong omega range on the command line is refused
    let r = nbuv(
        d,
        &[
            "calibrate",
            "medium",
            "--frames",
            "sheet.toml",
            "--omega",
            "1.5",
        ],
    );
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--omega"));
}

/// `--model multiple` reaches the multiple-scattering fit (its physics is
/// tested on the Mitsuba frames in `src/calibrate/medium/multiple/tests.rs`):
/// the file records the model, the figures are finite and in range, and a
/// bad `--spp` is refused before anything is fitted.
#[test]
fn calibrate_medium_with_the_multiple_scattering_model() {
    let dir = tempdir();
    let d = dir.path();
    let truth = Medium {
        beta_per_m: 5.0,
        g: 0.6,
        omega: 0.9,
    };
    sheet_frames(d, truth, 2.0e4);
    let out = ok(&nbuv(
        d,
        &[
            "calibrate",
            "medium",
            "--frames",
            "sheet.toml",
            "--model",
            "multiple",
            "--spp",
            "64",
            "--fit-omega",
            "--out",
            "ms/medium.toml",
        ],
    ));
    assert!(out.contains("every order of scattering"), "{out}");
    let t = medium_toml(&d.join("ms/medium.toml"));
    assert_eq!(t["inputs"]["model"].as_str(), Some("multiple"), "{t:?}");
    let beta = t["medium"]["beta_per_m"].as_float().unwrap();
    let omega = t["medium"]["omega"].as_float().unwrap();
    assert!(beta.is_finite() && beta > 0.0, "{t:?}");
    assert!((0.0..=1.0).contains(&omega), "{t:?}");
    assert!(t["fit"]["reduced_chi2"].as_float().unwrap().is_finite());
    let bad = nbuv(
        d,
        &[
            "calibrate",
            "medium",
            "--frames",
            "sheet.toml",
            "--model",
            "multiple",
            "--spp",
            "1",
        ],
    );
    assert_eq!(bad.status.code(), Some(2), "{bad:?}");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--spp"));
    assert!(!d.join("calibration/medium.toml").exists());
}
