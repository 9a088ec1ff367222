//! `nbuv calibrate intrinsics`: import, validation against the rig's camera,
//! and the written file used by `rig.toml`.

use crate::util::{nbuv, tempdir};

const ROS: &str = "image_width: 640
image_height: 480
camera_name: tank_cam
camera_matrix:
  rows: 3
  cols: 3
  data: [600.5, 0, 321.25, 0, 601.5, 238.75, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.12, 0.03, 0.001, -0.002, 0.0]
";

#[test]
fn intrinsics_import_writes_a_file_the_rig_can_use() {
    let dir = tempdir();
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");
    std::fs::write(dir.path().join("cam.yaml"), ROS).unwrap();
    let out = nbuv(
        dir.path(),
        &[
            "calibrate",
            "intrinsics",
            "--rig",
            rig,
            "--import",
            "cam.yaml",
            "--out",
            "intr.toml",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let k = nbuv::config::load_intrinsics_any(&dir.path().join("intr.toml")).unwrap();
    assert_eq!((k.width, k.height), (640, 480));
    assert!((k.fx - 600.5).abs() < 1e-12 && (k.cy - 238.75).abs() < 1e-12);
    assert!((k.distortion.k1 + 0.12).abs() < 1e-12 && (k.distortion.p2 + 0.002).abs() < 1e-12);

    // a calibration for another image size is refused, naming both sizes
    std::fs::write(
        dir.path().join("small.yaml"),
        ROS.replace("image_width: 640", "image_width: 320"),
    )
    .unwrap();
    let out = nbuv(
        dir.path(),
        &[
            "calibrate",
            "intrinsics",
            "--rig",
            rig,
            "--import",
            "small.yaml",
            "--out",
            "x.toml",
        ],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("320 x 480") && err.contains("640 x 480"),
        "{err}"
    );
    assert!(!dir.path().join("x.toml").exists());
}
