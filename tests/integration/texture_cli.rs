//! `nbuv texture`: the ground-truth textured mesh of a scene; outputs
//! present and loadable, bad input reported.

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
plane = { size_m = [0.2, 0.1], cells = [4, 2] }
albedo = 0.25
"#;

#[test]
fn texture_writes_a_textured_mesh_of_the_scene_albedo() {
    let dir = tempdir();
    std::fs::write(dir.path().join("scene.toml"), SCENE).unwrap();
    let out = nbuv(
        dir.path(),
        &[
            "texture",
            "--scene",
            "scene.toml",
            "--out",
            "tex",
            "--texels-per-m2",
            "1e5",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("texels/m^2") && stdout.contains("tex"),
        "{stdout}"
    );
    let d = dir.path().join("tex");
    let obj = std::fs::read_to_string(d.join("truth.obj")).unwrap();
    let mesh = nbuv::geometry::mesh_io::parse_obj(&obj, "truth.obj").unwrap();
    assert_eq!(mesh.face_count(), 16);
    assert_eq!(obj.lines().filter(|l| l.starts_with("vt ")).count(), 48);
    assert!(std::fs::read_to_string(d.join("truth.mtl"))
        .unwrap()
        .contains("map_Kd truth_albedo.png"));
    let png = nbuv::io::read_png(d.join("truth_albedo.png")).unwrap();
    assert_eq!(png.bit_depth, 16);
    // every texel of a chart shows the uniform albedo, the rest is 0
    let want = (0.25f64 * 65535.0).round() as u16;
    assert!(png.samples.iter().all(|&s| s == want || s == 0));
    assert!(png.samples.iter().filter(|&&s| s == want).count() > png.samples.len() / 4);
    let ply = std::fs::read(d.join("truth_faces.ply")).unwrap();
    assert_eq!(
        nbuv::geometry::mesh_io::parse_ply(&ply, "truth_faces.ply")
            .unwrap()
            .face_count(),
        16
    );
    let (_, _, albedo) = nbuv::io::read_exr_f32(d.join("truth_albedo.exr")).unwrap();
    assert!(albedo.iter().all(|&a| a == 0.25 || a == 0.0));

    let bad = nbuv(
        dir.path(),
        &["texture", "--scene", "scene.toml", "--texels-per-m2=-3"],
    );
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("texels_per_m2") && err.contains("-3"), "{err}");
}
