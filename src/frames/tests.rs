//! The manifest: conventions, conversions and every malformed input.

use std::path::PathBuf;

use super::*;
use crate::io::{write_npy, write_tiff_gray16};

const W: usize = 8;
const H: usize = 6;

/// A folder with a good manifest over two 8 x 6 frames: frame 0 uint16 DN
/// TIFF with a dark frame, frame 1 float32 without.
struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let lit: Vec<u16> = (0..W * H).map(|k| 1000 + 10 * k as u16).collect();
        write_tiff_gray16(d.join("v0.tiff"), W, H, &lit).unwrap();
        write_tiff_gray16(d.join("v0_dark.tiff"), W, H, &[100u16; W * H]).unwrap();
        write_npy(d.join("v1.npy"), W, H, &[500.0f32; W * H]).unwrap();
        std::fs::write(
            d.join("sensor.toml"),
            "[sensor]\ngain_e_per_dn = 2.0\nread_noise_e = 5.0\nfull_well_e = 4000.0\nblack_level_dn = 100.0\n",
        )
        .unwrap();
        std::fs::write(d.join("set.toml"), Self::good()).unwrap();
        Fixture { dir }
    }

    fn good() -> String {
        format!(
            r#"units = "dn"
sensor = "sensor.toml"

[camera]
width = {W}
height = {H}
fx = 10.0
fy = 10.0
cx = 3.5
cy = 2.5

[light]
direction = [0.0, 0.0, -1.0]
half_angle_deg = 30.0

[[frame]]
image = "v0.tiff"
dark = "v0_dark.tiff"
exposure_s = 0.02
camera = {{ position_m = [0.0, 0.0, 0.2], R_world_from_cam = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]] }}
light = {{ position_m = [0.05, 0.0, 0.2] }}

[[frame]]
image = "v1.npy"
exposure_s = 0.01
camera = {{ position_m = [0.03, 0.0, 0.2], look_at_m = [0.03, 0.0, 0.0], up = [1.0, 0.0, 0.0] }}
light = {{ position_m = [0.08, 0.0, 0.2], half_angle_deg = 25.0, relative_power = 0.5 }}
"#
        )
    }

    fn path(&self) -> PathBuf {
        self.dir.path().join("set.toml")
    }

    /// The manifest with `from` replaced by `to` (which must occur).
    fn with(&self, from: &str, to: &str) -> Result<FrameSet, FrameSetError> {
        let text = Self::good();
        assert!(text.contains(from), "{from}");
        let p = self.dir.path().join("bad.toml");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        FrameSet::load(&p)
    }
}

fn err_text(r: Result<FrameSet, FrameSetError>) -> String {
    r.expect_err("must be refused").to_string()
}

/// The error names the manifest, the frame (index and image) if any, and
/// the field.
fn assert_names(e: &str, frame: Option<(usize, &str)>, field: &str) {
    assert!(e.contains("bad.toml"), "no file: {e}");
    if let Some((k, image)) = frame {
        assert!(e.contains(&format!("frame {k} ({image})")), "no frame: {e}");
    }
    assert!(e.contains(field), "no field {field}: {e}");
}

#[test]
fn a_good_manifest_reads_with_its_conventions() {
    let f = Fixture::new();
    let set = FrameSet::load(f.path()).unwrap();
    assert_eq!(set.frames.len(), 2);
    assert_eq!(
        set.units,
        Units::Dn {
            gain_e_per_dn: 2.0,
            black_level_dn: 100.0
        }
    );
    assert_eq!((set.read_noise_e, set.full_well_e), (5.0, 4000.0));
    // relative paths against the manifest's folder
    assert_eq!(set.frames[0].image, f.dir.path().join("v0.tiff"));
    // frame 1 looks down with the image top toward world +x
    let p = set.frames[1].pose;
    assert!((p.forward() - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    assert!((p.up() - Vec3::X).norm() < 1e-12);
    // the light: defaults from [light], its own half-angle
    assert_eq!(set.frames[0].light.half_angle_rad, Some(30f64.to_radians()));
    assert_eq!(set.frames[1].light.half_angle_rad, Some(25f64.to_radians()));
    assert_eq!(set.frames[1].light.relative_power, 0.5);
    // DN with a dark frame: (lit - dark) x gain; the black level stays in
    // the dark frame. Without one: (value - black) x gain.
    let f0 = set.read_frame(0).unwrap();
    assert_eq!(f0.image_e[0], (1000.0 - 100.0) * 2.0);
    assert_eq!(f0.image_e[5], (1050.0 - 100.0) * 2.0);
    // saturated at 98% of the full well, black level off: (v - 100) 2 >= 3920
    let first_sat = (0..W * H).find(|&k| ((1000 + 10 * k) as f64 - 100.0) * 2.0 >= 3920.0);
    assert_eq!(f0.saturated.iter().position(|&s| s), first_sat);
    let f1 = set.read_frame(1).unwrap();
    assert_eq!(f1.image_e[0], (500.0 - 100.0) * 2.0);
}

#[test]
fn the_pixel_convention_is_opencvs() {
    // The reference frames' camera (../shared/ref/mitsuba-sheet/scene.json):
    // 256 x 256, fx = fy = 221.70250, cx = cy = 128 (pixel (i, j) has its
    // centre at (u, v) = (i, j)), at (0, 0, 0.2) with R_world_from_cam =
    // diag(1, -1, -1).
    let dir = tempfile::tempdir().unwrap();
    write_npy(dir.path().join("a.npy"), 256, 256, &vec![0f32; 256 * 256]).unwrap();
    let text = r#"units = "linear"
e_per_unit = 1.0e4
[camera]
width = 256
height = 256
fx = 221.7025033688163
fy = 221.7025033688163
cx = 128.0
cy = 128.0
[[frame]]
image = "a.npy"
exposure_s = 1.0
camera = { position_m = [0.0, 0.0, 0.2], R_world_from_cam = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]] }
light = { position_m = [0.04, 0.0, 0.2], direction = [0.0, 0.0, -1.0], half_angle_deg = 30.0 }
"#;
    let p = dir.path().join("m.toml");
    std::fs::write(&p, text).unwrap();
    let set = FrameSet::load(&p).unwrap();
    let cam = set.camera(0);
    let f = 221.7025033688163;
    // a sheet point 5 cm along world +x, 3 cm along +y, 0.2 m below:
    // camera x = +0.05, camera y = -0.03 (y down), z = 0.2
    let (u, v) = cam.project(Vec3::new(0.05, 0.03, 0.0)).unwrap();
    assert!((u - (128.0 + f * 0.25)).abs() < 1e-9, "u {u}");
    assert!((v - (128.0 - f * 0.15)).abs() < 1e-9, "v {v}");
    // the ray through the centre of pixel (column 200, row 40)
    let d = cam.ray_dir(200.0, 40.0).unwrap();
    let want = Vec3::new((200.0 - 128.0) / f, -(40.0 - 128.0) / f, -1.0).normalized();
    assert!((d - want).norm() < 1e-12, "{d:?} vs {want:?}");
    // the renderer's rays are the same: pixel (i, j) at (u, v) = (i, j)
    let table = cam.normalized_table();
    let (x, y) = table[40 * 256 + 200].unwrap();
    assert!((x - 72.0 / f).abs() < 1e-12 && (y + 88.0 / f).abs() < 1e-12);
    // linear units: value x e_per_unit
    assert_eq!(set.units, Units::Linear { e_per_unit: 1.0e4 });
}

#[test]
fn the_light_comes_from_the_calibration_when_the_manifest_leaves_it_out() {
    let f = Fixture::new();
    let set = FrameSet::load(f.path()).unwrap();
    let m = MediumValues {
        medium: crate::optics::Medium::new(3.0, 0.7),
        c0: 8000.0,
        exposure_s: Some(0.04),
        cone_half_angle_rad: Some(28f64.to_radians()),
        model_rel_error: None,
        fitted_with: None,
    };
    let l0 = set.light(0, Some(&m)).unwrap();
    assert_eq!(l0.c0, 8000.0 * (0.02 / 0.04));
    assert_eq!(l0.half_angle_rad, 30f64.to_radians(), "the manifest's wins");
    let l1 = set.light(1, Some(&m)).unwrap();
    assert_eq!(l1.c0, 8000.0 * (0.01 / 0.04) * 0.5);
    let e = set.light(0, None).unwrap_err().to_string();
    assert!(
        e.contains("frame 0 (v0.tiff)") && e.contains("light.c0"),
        "{e}"
    );
}

#[test]
// long: one table of broken manifests, each checked the same way
fn every_malformed_manifest_is_refused_by_file_frame_and_field() {
    let f = Fixture::new();
    // a missing field
    let e = err_text(f.with("exposure_s = 0.01\n", ""));
    assert_names(&e, Some((1, "v1.npy")), "exposure_s");
    // a vector of the wrong size
    let e = err_text(f.with("position_m = [0.08, 0.0, 0.2]", "position_m = [0.08, 0.0]"));
    assert_names(&e, Some((1, "v1.npy")), "light.position_m");
    assert!(e.contains("length"), "{e}");
    // unknown units
    let good = Fixture::good();
    let line = good[..good.find("units = \"dn\"").unwrap()]
        .matches('\n')
        .count()
        + 1;
    let e = err_text(f.with("units = \"dn\"", "units = \"photons\""));
    assert_names(&e, None, "units");
    assert!(
        e.contains("\"photons\"")
            && e.contains("\"e-\"")
            && e.contains("\"dn\"")
            && e.contains("\"linear\"")
            && e.contains(&format!(":{line}:")),
        "{e}"
    );
    // an unknown field
    let e = err_text(f.with("exposure_s = 0.02", "exposure_s = 0.02\nexposure_ms = 20"));
    assert_names(&e, Some((0, "v0.tiff")), "exposure_ms");
    // a NaN pose
    let e = err_text(f.with(
        "position_m = [0.03, 0.0, 0.2]",
        "position_m = [0.03, nan, 0.2]",
    ));
    assert_names(&e, Some((1, "v1.npy")), "camera.position_m");
    assert!(e.contains("finite"), "{e}");
    let e = err_text(f.with(
        "[0.0, -1.0, 0.0], [0.0, 0.0, -1.0]",
        "[0.0, nan, 0.0], [0.0, 0.0, -1.0]",
    ));
    assert_names(&e, Some((0, "v0.tiff")), "camera.R_world_from_cam");
    // not a rotation
    let e = err_text(f.with(
        "[0.0, -1.0, 0.0], [0.0, 0.0, -1.0]",
        "[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]",
    ));
    assert_names(&e, Some((0, "v0.tiff")), "camera.R_world_from_cam");
    // a missing file
    let e = err_text(f.with("image = \"v1.npy\"", "image = \"v9.npy\""));
    assert_names(&e, Some((1, "v9.npy")), "image");
    assert!(e.contains("no such file"), "{e}");
    let e = err_text(f.with("sensor = \"sensor.toml\"", "sensor = \"none.toml\""));
    assert_names(&e, None, "sensor");
    // dn without a sensor file
    let e = err_text(f.with("sensor = \"sensor.toml\"\n", ""));
    assert_names(&e, None, "sensor");
    // linear without its scale
    let e = err_text(f.with(
        "units = \"dn\"\nsensor = \"sensor.toml\"",
        "units = \"linear\"",
    ));
    assert_names(&e, None, "e_per_unit");
    // a camera without fy; a pose given twice; up along the view
    let e = err_text(f.with("fy = 10.0\n", ""));
    assert_names(&e, None, "camera.fy");
    let e = err_text(f.with(
        "look_at_m = [0.03, 0.0, 0.0],",
        "look_at_m = [0.03, 0.0, 0.0], direction = [0.0, 0.0, -1.0],",
    ));
    assert_names(&e, Some((1, "v1.npy")), "camera");
    assert!(e.contains("exactly one"), "{e}");
    let e = err_text(f.with("up = [1.0, 0.0, 0.0]", "up = [0.0, 0.0, 1.0]"));
    assert_names(&e, Some((1, "v1.npy")), "camera.up");
    // a negative exposure, a cone too wide
    let e = err_text(f.with("exposure_s = 0.02", "exposure_s = -0.02"));
    assert_names(&e, Some((0, "v0.tiff")), "exposure_s");
    let e = err_text(f.with("half_angle_deg = 25.0", "half_angle_deg = 95.0"));
    assert_names(&e, Some((1, "v1.npy")), "light.half_angle_deg");
    // a TOML syntax error gives the line
    let e = err_text(f.with("exposure_s = 0.01", "exposure_s = = 0.01"));
    assert!(e.contains("bad.toml:"), "{e}");
}

/// A manifest that parses but names bad frames: the error comes when the
/// frame is read, naming the file, the frame and the field.
fn read_err(f: &Fixture, from: &str, to: &str, k: usize) -> String {
    let set = f.with(from, to).expect("the manifest itself is good");
    set.read_frame(k).expect_err("must be refused").to_string()
}

#[test]
fn bad_frames_are_refused_by_file_frame_and_field() {
    let f = Fixture::new();
    let d = f.dir.path();
    // a frame of the wrong shape
    write_npy(d.join("small.npy"), W - 1, H, &[1f32; (W - 1) * H]).unwrap();
    let e = read_err(&f, "image = \"v1.npy\"", "image = \"small.npy\"", 1);
    assert_names(&e, Some((1, "small.npy")), "image");
    assert!(e.contains("7 x 6") && e.contains("8 x 6"), "{e}");
    // a dark frame of another size
    write_tiff_gray16(d.join("dark_big.tiff"), W, H + 1, &[0u16; W * (H + 1)]).unwrap();
    let e = read_err(&f, "dark = \"v0_dark.tiff\"", "dark = \"dark_big.tiff\"", 0);
    assert_names(&e, Some((0, "v0.tiff")), "dark");
    assert!(e.contains("8 x 7"), "{e}");
    // non-finite pixels
    let mut v = vec![1f32; W * H];
    v[2 * W + 3] = f32::NAN;
    v[7] = f32::INFINITY;
    write_npy(d.join("nan.npy"), W, H, &v).unwrap();
    let e = read_err(&f, "image = \"v1.npy\"", "image = \"nan.npy\"", 1);
    assert_names(&e, Some((1, "nan.npy")), "image");
    assert!(
        e.contains("column 7, row 0") && e.contains("2 pixels"),
        "{e}"
    );
    // not an image; a colour image
    std::fs::write(d.join("junk.tiff"), b"not a tiff").unwrap();
    let e = read_err(&f, "image = \"v1.npy\"", "image = \"junk.tiff\"", 1);
    assert_names(&e, Some((1, "junk.tiff")), "image");
    crate::io::write_png_rgb8(d.join("rgb.png"), W, H, &[0u8; 3 * W * H]).unwrap();
    let e = read_err(&f, "image = \"v1.npy\"", "image = \"rgb.png\"", 1);
    assert_names(&e, Some((1, "rgb.png")), "image");
    // a file removed after the manifest was read
    let set = FrameSet::load(f.path()).unwrap();
    std::fs::remove_file(d.join("v1.npy")).unwrap();
    let e = set.read_frame(1).unwrap_err().to_string();
    assert!(
        e.contains("set.toml") && e.contains("frame 1 (v1.npy)") && e.contains("image"),
        "{e}"
    );
}

#[test]
fn sixteen_bit_frames_at_their_largest_value_are_saturated() {
    let f = Fixture::new();
    let d = f.dir.path();
    let mut lit = vec![1200u16; W * H];
    lit[3] = 65535;
    write_tiff_gray16(d.join("v0.tiff"), W, H, &lit).unwrap();
    std::fs::write(
        d.join("sensor.toml"),
        "[sensor]\ngain_e_per_dn = 0.5\nread_noise_e = 5.0\nfull_well_e = 1.0e9\n",
    )
    .unwrap();
    let set = FrameSet::load(f.path()).unwrap();
    let fr = set.read_frame(0).unwrap();
    assert_eq!(fr.saturated.iter().filter(|&&s| s).count(), 1);
    assert!(fr.saturated[3]);
}
