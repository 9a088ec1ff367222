//! Camera intrinsics from calibration files: OpenCV `FileStorage` YAML (as
//! written by `cv::FileStorage` and OpenCV's calibration samples) and ROS
//! `camera_info` YAML (as written by `camera_calibration` and
//! `camera_info_manager`).
//!
//! Only the pinhole model with OpenCV's five distortion coefficients
//! (k1 k2 p1 p2 k3) is supported: longer coefficient vectors are accepted
//! when the extra coefficients are zero, and rejected otherwise.

use crate::geometry::camera::{Distortion, Intrinsics};
use serde_norway::{Mapping, Value};
use std::path::Path;

/// Why a calibration file was rejected. Every variant names the source (a
/// path or other name) and, where there is one, the field.
#[derive(Debug, thiserror::Error)]
pub enum CameraFileError {
    #[error("{source_name}: cannot read: {error}")]
    Io {
        source_name: String,
        #[source]
        error: std::io::Error,
    },
    #[error("{source_name}: unsupported camera file format: {message}")]
    UnsupportedFormat {
        source_name: String,
        message: String,
    },
    /// The text is not YAML; the message gives the line and column.
    #[error("{source_name}: invalid YAML: {message}")]
    Yaml {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: missing key `{key}`")]
    MissingKey { source_name: String, key: String },
    #[error("{source_name}: `{field}` must be {expected}, got {rows}x{cols}")]
    MatrixSize {
        source_name: String,
        field: String,
        expected: String,
        rows: u64,
        cols: u64,
    },
    /// A value of the wrong type, non-numeric matrix data, a data length that
    /// does not match rows x cols, or a matrix the model cannot represent.
    #[error("{source_name}: `{field}`: {message}")]
    InvalidValue {
        source_name: String,
        field: String,
        message: String,
    },
    #[error("{source_name}: `{field}`: unsupported distortion: {message}")]
    UnsupportedDistortion {
        source_name: String,
        field: String,
        message: String,
    },
    /// The parameters were read but fail [`Intrinsics::validate`].
    #[error("{source_name}: invalid intrinsics: {message}")]
    Invalid {
        source_name: String,
        message: String,
    },
}

/// Load intrinsics from a calibration file, detecting the format: OpenCV
/// `FileStorage` YAML if the file starts with a `%YAML` directive or uses
/// `!!opencv-matrix` tags, ROS `camera_info` YAML otherwise. OpenCV XML
/// files are rejected with [`CameraFileError::UnsupportedFormat`].
pub fn load_intrinsics(path: &Path) -> Result<Intrinsics, CameraFileError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|error| CameraFileError::Io {
        source_name: name.clone(),
        error,
    })?;
    let head = text.trim_start_matches('\u{feff}').trim_start();
    let is_xml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"))
        || head.starts_with('<');
    if is_xml {
        return Err(CameraFileError::UnsupportedFormat {
            source_name: name,
            message: "OpenCV XML is not supported; save the calibration as YAML".to_string(),
        });
    }
    if head.starts_with("%YAML") || text.contains("!!opencv-") {
        parse_opencv_yaml(&text, &name)
    } else {
        parse_ros_camera_info(&text, &name)
    }
}

/// Parse OpenCV `FileStorage` YAML: `%YAML:1.0` (or `%YAML 1.0`), an
/// optional `---`, `image_width`, `image_height`, and `!!opencv-matrix`
/// matrices `camera_matrix` (3x3) and `distortion_coefficients` (a 1xN or
/// Nx1 vector: k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]],
/// missing ones taken as 0; any non-zero coefficient after k3 is an error).
/// Other keys (`calibration_time`, `nr_of_frames`, `avg_reprojection_error`,
/// extrinsics, ...) are ignored. Keys are matched exactly or, failing that,
/// case-insensitively (older samples wrote `Camera_Matrix`, `image_Width`).
pub fn parse_opencv_yaml(text: &str, source_name: &str) -> Result<Intrinsics, CameraFileError> {
    let doc = load_yaml(&opencv_to_plain_yaml(text), source_name)?;
    let f = Fields {
        doc: &doc,
        source_name,
    };
    let model = match f.get("distortion_model") {
        Some(v) => Some(f.string(v, "distortion_model")?),
        None => None,
    };
    build(&f, model.as_deref())
}

/// Parse ROS `camera_info` YAML: `image_width`, `image_height`,
/// `camera_matrix: {rows: 3, cols: 3, data: [...]}`, `distortion_model`
/// (`plumb_bob`, or `rational_polynomial` if k4 k5 k6 are zero; assumed
/// `plumb_bob` when absent, as ROS does) and `distortion_coefficients: {rows,
/// cols, data}`. `camera_name`, `rectification_matrix` and
/// `projection_matrix` are ignored.
pub fn parse_ros_camera_info(text: &str, source_name: &str) -> Result<Intrinsics, CameraFileError> {
    let doc = load_yaml(text, source_name)?;
    let f = Fields {
        doc: &doc,
        source_name,
    };
    let model = match f.get("distortion_model") {
        Some(v) => f.string(v, "distortion_model")?,
        None => "plumb_bob".to_string(),
    };
    build(&f, Some(&model))
}

/// Turn OpenCV's YAML dialect into YAML serde_norway accepts, keeping the line
/// numbers: the `%YAML:1.0` directive (a YAML 1.0 directive with a colon,
/// which libyaml rejects) becomes a comment, and the `!!opencv-matrix` /
/// `!!opencv-nd-matrix` tags are dropped (the mappings stay).
fn opencv_to_plain_yaml(text: &str) -> String {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = String::with_capacity(text.len() + 8);
    for line in text.lines() {
        if line.trim_start().starts_with("%YAML") {
            out.push('#');
            out.push_str(line);
        } else {
            let mut rest = line;
            while let Some(at) = rest.find("!!opencv-") {
                out.push_str(&rest[..at]);
                let tag_len = rest[at..]
                    .find(|c: char| c.is_whitespace())
                    .unwrap_or(rest.len() - at);
                rest = &rest[at + tag_len..];
            }
            out.push_str(rest);
        }
        out.push('\n');
    }
    out
}

fn load_yaml(text: &str, source_name: &str) -> Result<Mapping, CameraFileError> {
    let value: Value = serde_norway::from_str(text).map_err(|e| CameraFileError::Yaml {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })?;
    match value {
        Value::Mapping(m) => Ok(m),
        other => Err(CameraFileError::Yaml {
            source_name: source_name.to_string(),
            message: format!(
                "the document must be a mapping of keys, found {}",
                kind_of(&other)
            ),
        }),
    }
}

fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "nothing",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Sequence(_) => "a list",
        Value::Mapping(_) => "a mapping",
        Value::Tagged(_) => "a tagged value",
    }
}

/// A row-major matrix read from `{rows, cols, data}`.
struct Matrix {
    rows: u64,
    cols: u64,
    data: Vec<f64>,
}

/// Field access with errors naming the source and the field.
struct Fields<'a> {
    doc: &'a Mapping,
    source_name: &'a str,
}

impl<'a> Fields<'a> {
    fn invalid(&self, field: &str, message: String) -> CameraFileError {
        CameraFileError::InvalidValue {
            source_name: self.source_name.to_string(),
            field: field.to_string(),
            message,
        }
    }

    /// `key` in `map`, matched exactly or else case-insensitively.
    fn lookup<'m>(map: &'m Mapping, key: &str) -> Option<&'m Value> {
        map.get(key).or_else(|| {
            map.iter()
                .find(|(k, _)| k.as_str().is_some_and(|k| k.eq_ignore_ascii_case(key)))
                .map(|(_, v)| v)
        })
    }

    fn get(&self, key: &str) -> Option<&'a Value> {
        Self::lookup(self.doc, key)
    }

    fn require(&self, key: &str) -> Result<&'a Value, CameraFileError> {
        self.get(key).ok_or_else(|| CameraFileError::MissingKey {
            source_name: self.source_name.to_string(),
            key: key.to_string(),
        })
    }

    fn string(&self, v: &Value, field: &str) -> Result<String, CameraFileError> {
        match untag(v) {
            Value::String(s) => Ok(s.clone()),
            other => Err(self.invalid(
                field,
                format!("expected a string, found {}", kind_of(other)),
            )),
        }
    }

    fn number(&self, v: &Value, field: &str) -> Result<f64, CameraFileError> {
        let v = untag(v);
        let n = match v {
            Value::Number(n) => n.as_f64(),
            Value::String(s) => s.trim().parse().ok(),
            _ => None,
        };
        n.ok_or_else(|| {
            let shown = match v {
                Value::String(s) => format!("{s:?}"),
                other => kind_of(other).to_string(),
            };
            self.invalid(field, format!("expected a number, found {shown}"))
        })
    }

    /// A non-negative integer (`640`, `640.` and `"640"` all accepted).
    fn uint(&self, v: &Value, field: &str) -> Result<u64, CameraFileError> {
        if let Some(u) = untag(v).as_u64() {
            return Ok(u);
        }
        let x = self.number(v, field)?;
        if x >= 0.0 && x.fract() == 0.0 && x <= u64::MAX as f64 {
            Ok(x as u64)
        } else {
            Err(self.invalid(field, format!("expected a non-negative integer, found {x}")))
        }
    }

    fn image_size(&self, key: &str) -> Result<u32, CameraFileError> {
        let v = self.uint(self.require(key)?, key)?;
        u32::try_from(v).map_err(|_| self.invalid(key, format!("{v} pixels is too large")))
    }

    fn matrix(&self, key: &str) -> Result<Matrix, CameraFileError> {
        let Value::Mapping(m) = untag(self.require(key)?) else {
            return Err(self.invalid(
                key,
                "expected a matrix with rows, cols and data".to_string(),
            ));
        };
        let part = |name: &str| {
            Self::lookup(m, name).ok_or_else(|| CameraFileError::MissingKey {
                source_name: self.source_name.to_string(),
                key: format!("{key}.{name}"),
            })
        };
        let rows = self.uint(part("rows")?, &format!("{key}.rows"))?;
        let cols = self.uint(part("cols")?, &format!("{key}.cols"))?;
        let field = format!("{key}.data");
        let Value::Sequence(items) = untag(part("data")?) else {
            return Err(self.invalid(&field, "expected a list of numbers".to_string()));
        };
        let data = items
            .iter()
            .enumerate()
            .map(|(i, v)| self.number(v, &format!("{field}[{i}]")))
            .collect::<Result<Vec<f64>, _>>()?;
        if rows.checked_mul(cols) != Some(data.len() as u64) {
            return Err(self.invalid(
                &field,
                format!("has {} values, but the matrix is {rows}x{cols}", data.len()),
            ));
        }
        Ok(Matrix { rows, cols, data })
    }
}

fn untag(v: &Value) -> &Value {
    match v {
        Value::Tagged(t) => untag(&t.value),
        v => v,
    }
}

const COEFFICIENT_NAMES: [&str; 14] = [
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
];

/// Read the intrinsics; `model` is the ROS distortion model, if any.
// long: the camera file's fields in order (image size, camera matrix, distortion coefficients by model), each a checked read with its own located error
fn build(f: &Fields, model: Option<&str>) -> Result<Intrinsics, CameraFileError> {
    let width = f.image_size("image_width")?;
    let height = f.image_size("image_height")?;

    let k = f.matrix("camera_matrix")?;
    if (k.rows, k.cols) != (3, 3) {
        return Err(CameraFileError::MatrixSize {
            source_name: f.source_name.to_string(),
            field: "camera_matrix".to_string(),
            expected: "3x3".to_string(),
            rows: k.rows,
            cols: k.cols,
        });
    }
    let k = k.data;
    if k[1] != 0.0 {
        return Err(f.invalid(
            "camera_matrix",
            format!(
                "skew (row 0, column 1) is {}; only zero skew is supported",
                k[1]
            ),
        ));
    }
    if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(f.invalid(
            "camera_matrix",
            format!(
                "not a pinhole camera matrix: expected [fx 0 cx; 0 fy cy; 0 0 1], rows 1 and 2 are [{} {} {}; {} {} {}]",
                k[3], k[4], k[5], k[6], k[7], k[8]
            ),
        ));
    }

    let d = f.matrix("distortion_coefficients")?;
    if d.rows != 1 && d.cols != 1 && !d.data.is_empty() {
        return Err(CameraFileError::MatrixSize {
            source_name: f.source_name.to_string(),
            field: "distortion_coefficients".to_string(),
            expected: "a 1xN or Nx1 vector".to_string(),
            rows: d.rows,
            cols: d.cols,
        });
    }
    let unsupported = |field: &str, message: String| CameraFileError::UnsupportedDistortion {
        source_name: f.source_name.to_string(),
        field: field.to_string(),
        message,
    };
    let max_len = match model {
        None => COEFFICIENT_NAMES.len(),
        Some("plumb_bob") => 5,
        Some("rational_polynomial") => 8,
        Some(other) => {
            return Err(unsupported(
                "distortion_model",
                format!(
                    "model {other:?} is not supported (only plumb_bob, and rational_polynomial with k4 = k5 = k6 = 0)"
                ),
            ))
        }
    };
    if d.data.len() > max_len {
        return Err(CameraFileError::MatrixSize {
            source_name: f.source_name.to_string(),
            field: "distortion_coefficients".to_string(),
            expected: match model {
                Some(m) => format!("at most {max_len} coefficients for {m}"),
                None => format!("at most {max_len} coefficients"),
            },
            rows: d.rows,
            cols: d.cols,
        });
    }
    for (i, &c) in d.data.iter().enumerate().skip(5) {
        if c != 0.0 {
            return Err(unsupported(
                "distortion_coefficients",
                format!(
                    "coefficient {} ({}) is {c}; only k1 k2 p1 p2 k3 are supported",
                    i, COEFFICIENT_NAMES[i]
                ),
            ));
        }
    }
    let c = |i: usize| d.data.get(i).copied().unwrap_or(0.0);
    let intrinsics = Intrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        width,
        height,
        distortion: Distortion {
            k1: c(0),
            k2: c(1),
            p1: c(2),
            p2: c(3),
            k3: c(4),
        },
    };
    intrinsics
        .validate()
        .map_err(|message| CameraFileError::Invalid {
            source_name: f.source_name.to_string(),
            message,
        })?;
    Ok(intrinsics)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cv::FileStorage` output of OpenCV 4's calibration sample
    /// (samples/cpp/calibration.cpp, `saveCameraParams`), abbreviated
    /// extrinsics.
    const OPENCV_CALIBRATION: &str = r#"%YAML:1.0
---
calibration_time: "Tue 12 Mar 2024 10:21:14 AM CET"
nr_of_frames: 14
image_width: 640
image_height: 480
board_width: 9
board_height: 6
square_size: 2.5000000372529030e-02
# flags:  +zero_tangent_dist
flags: 8
fisheye_model: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.3591573396163199e+02, 0., 3.4228315473308373e+02, 0.,
       5.3591573396163199e+02, 2.3557082909788173e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -2.6637260909660682e-01, -3.8588898922304653e-02,
       1.7831947042852964e-03, -2.8122100441115472e-04,
       2.3839153080878486e-01 ]
avg_reprojection_error: 3.9259098975581364e-01
per_view_reprojection_errors: !!opencv-matrix
   rows: 2
   cols: 1
   dt: f
   data: [ 1.92965463e-01, 1.88710704e-01 ]
extrinsic_parameters: !!opencv-matrix
   rows: 2
   cols: 6
   dt: d
   data: [ 1.6820861231146486e-01, 2.7426238263617420e-01,
       1.5263356081954447e-02, -6.4066314101328893e+00,
       -3.3574312497018738e+00, 3.4285616963479283e+01,
       4.1376106941420106e-01, 6.4991825073024193e-01,
       -1.3383458389587074e+00, -4.6941773712074519e+00,
       4.4123698830534022e+00, 3.2478497470012637e+01 ]
"#;

    /// The layout of the older calibration tutorial's `out_camera_data.yml`
    /// (capitalised keys, three-digit exponents as MSVC builds print them, no
    /// `---`), abbreviated.
    const OPENCV_TUTORIAL_OLD: &str = r#"%YAML:1.0
calibration_Time: "08/19/11 20:44:38"
nrOfFrames: 8
image_Width: 640
image_Height: 480
board_Width: 9
board_Height: 6
square_Size: 50.
FixAspectRatio: 1.
# flags:  +fix_aspectRatio +fix_principal_point +zero_tangent_dist
flagValue: 14
Camera_Matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 6.5746697810243404e+002, 0., 3.1950000000000000e+002, 0.,
       6.5746697810243404e+002, 2.3950000000000000e+002, 0., 0., 1. ]
Distortion_Coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -4.1802327018241026e-001, 5.0715243805833121e-001, 0., 0.,
       -5.7843596847939704e-001 ]
Avg_Reprojection_Error: 3.8441346462381665e-001
Per_View_Reprojection_Errors: !!opencv-matrix
   rows: 2
   cols: 1
   dt: f
   data: [ 5.04357755e-001, 4.85754758e-001 ]
Image_points: !!opencv-matrix
   rows: 1
   cols: 2
   dt: "2f"
   data: [ 5.58494690e+002, 3.55650085e+002, 5.13314697e+002,
       3.59107666e+002 ]
"#;

    /// `ost.yaml` as written by ROS camera_calibration (cameracalibrator.py).
    const ROS_OST: &str = "image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [ 580.46715,    0.     ,  315.27153,
            0.     ,  576.62721,  247.47257,
            0.     ,    0.     ,    1.     ]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.134462, -0.311908, 0.002304, 0.003083, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [ 1.,  0.,  0.,
          0.,  1.,  0.,
          0.,  0.,  1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [ 587.73773,    0.     ,  316.77307,    0.     ,
            0.     ,  585.66626,  248.29638,    0.     ,
            0.     ,    0.     ,    1.     ,    0.     ]
";

    /// As written by camera_info_manager / camera_calibration_parsers
    /// (yaml-cpp emitter), with an 8-coefficient rational model whose extra
    /// terms are zero.
    const ROS_INFO_MANAGER: &str = "image_width: 1280
image_height: 720
camera_name: head_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [912.4451904296875, 0, 641.2318725585938, 0, 911.8109741210938, 362.0830078125, 0, 0, 1]
distortion_model: rational_polynomial
distortion_coefficients:
  rows: 1
  cols: 8
  data: [0.0913, -0.1891, 0.00041, -0.00022, 0.0814, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [912.4451904296875, 0, 641.2318725585938, 0, 0, 911.8109741210938, 362.0830078125, 0, 0, 0, 1, 0]
";

    #[test]
    fn opencv_calibration_sample() {
        let k = parse_opencv_yaml(OPENCV_CALIBRATION, "out_camera_data.yml").unwrap();
        assert_eq!((k.width, k.height), (640, 480));
        assert_eq!(k.fx, 535.915733961632);
        assert_eq!(k.fy, 535.915733961632);
        assert_eq!(k.cx, 342.28315473308373);
        assert_eq!(k.cy, 235.57082909788173);
        assert_eq!(
            k.distortion,
            Distortion {
                k1: -0.2663726090966068,
                k2: -0.03858889892230465,
                p1: 0.0017831947042852964,
                p2: -0.0002812210044111547,
                k3: 0.23839153080878486,
            }
        );
    }

    #[test]
    fn opencv_old_tutorial_layout() {
        let k = parse_opencv_yaml(OPENCV_TUTORIAL_OLD, "old.yml").unwrap();
        assert_eq!((k.width, k.height), (640, 480));
        assert_eq!((k.fx, k.cx, k.cy), (657.466978102434, 319.5, 239.5));
        assert_eq!(k.distortion.k1, -0.41802327018241026);
        assert_eq!(k.distortion.k2, 0.5071524380583312);
        assert_eq!(k.distortion.k3, -0.578435968479397);
        assert_eq!((k.distortion.p1, k.distortion.p2), (0.0, 0.0));
    }

    #[test]
    fn opencv_directive_variants_and_vector_shapes() {
        let body = |d: &str| {
            format!(
                "image_width: 100\nimage_height: 80\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 90., 0., 49.5, 0., 91., 39.5, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n{d}"
            )
        };
        let four =
            "   rows: 1\n   cols: 4\n   dt: d\n   data: [ -1.0e-01, 1.0e-02, 1.0e-03, 2.0e-03 ]\n";
        for head in ["%YAML:1.0\n---\n", "%YAML 1.0\n---\n", "%YAML:1.0\n"] {
            let k = parse_opencv_yaml(&(head.to_string() + &body(four)), "v.yml").unwrap();
            assert_eq!(k.fx, 90.0);
            assert_eq!(
                k.distortion,
                Distortion {
                    k1: -0.1,
                    k2: 0.01,
                    p1: 0.001,
                    p2: 0.002,
                    k3: 0.0
                }
            );
        }
        // 1x8 with zero k4..k6 is fine; 1x14 with a non-zero s1 is not.
        let eight = "   rows: 1\n   cols: 8\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0.001, 0., 0., 0. ]\n";
        let k = parse_opencv_yaml(&format!("%YAML:1.0\n---\n{}", body(eight)), "v.yml").unwrap();
        assert_eq!(k.distortion.k3, 0.001);
        let fourteen = "   rows: 14\n   cols: 1\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0.001, 0., 0., 0., 0.003, 0., 0., 0., 0., 0. ]\n";
        let e =
            parse_opencv_yaml(&format!("%YAML:1.0\n---\n{}", body(fourteen)), "s.yml").unwrap_err();
        assert!(
            matches!(&e, CameraFileError::UnsupportedDistortion { field, .. } if field == "distortion_coefficients"),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.starts_with("s.yml: ") && msg.contains("coefficient 8 (s1) is 0.003"),
            "{msg}"
        );
        let k4 = "   rows: 1\n   cols: 8\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0.001, 0.2, 0., 0. ]\n";
        let e = parse_opencv_yaml(&format!("%YAML:1.0\n{}", body(k4)), "k4.yml").unwrap_err();
        assert!(e.to_string().contains("(k4) is 0.2"), "{e}");
    }

    #[test]
    fn ros_camera_calibration_ost() {
        let k = parse_ros_camera_info(ROS_OST, "ost.yaml").unwrap();
        assert_eq!((k.width, k.height), (640, 480));
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy),
            (580.46715, 576.62721, 315.27153, 247.47257)
        );
        assert_eq!(
            k.distortion,
            Distortion {
                k1: 0.134462,
                k2: -0.311908,
                p1: 0.002304,
                p2: 0.003083,
                k3: 0.0
            }
        );
    }

    #[test]
    fn ros_camera_info_manager_rational_with_zero_extras() {
        let k = parse_ros_camera_info(ROS_INFO_MANAGER, "head_camera.yaml").unwrap();
        assert_eq!((k.width, k.height), (1280, 720));
        assert_eq!(k.fx, 912.4451904296875);
        assert_eq!(k.cy, 362.0830078125);
        assert_eq!(k.distortion.k3, 0.0814);

        let e = parse_ros_camera_info(
            &ROS_INFO_MANAGER.replace("0.0814, 0, 0, 0]", "0.0814, 0.5, 0, 0]"),
            "r.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(e, CameraFileError::UnsupportedDistortion { .. }),
            "{e}"
        );
        assert!(e.to_string().contains("(k4) is 0.5"), "{e}");
    }

    #[test]
    fn ros_without_distortion_model_is_plumb_bob() {
        let text = ROS_OST.replace("distortion_model: plumb_bob\n", "");
        let k = parse_ros_camera_info(&text, "old.yaml").unwrap();
        assert_eq!(k.distortion.k2, -0.311908);
    }

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn load_detects_the_format() {
        let dir = tempfile::tempdir().unwrap();
        let a = load_intrinsics(&write(dir.path(), "a.yml", OPENCV_CALIBRATION)).unwrap();
        assert_eq!(a.cx, 342.28315473308373);
        let b = load_intrinsics(&write(dir.path(), "b.yaml", ROS_OST)).unwrap();
        assert_eq!(b.cx, 315.27153);
        // The ROS file fed to the OpenCV parser (and vice versa) still reads:
        // the structure is the same apart from the directive and tags.
        assert_eq!(parse_opencv_yaml(ROS_OST, "x").unwrap(), b);

        let p = write(
            dir.path(),
            "c.xml",
            "<?xml version=\"1.0\"?>\n<opencv_storage>\n",
        );
        let e = load_intrinsics(&p).unwrap_err();
        assert!(matches!(e, CameraFileError::UnsupportedFormat { .. }));
        assert!(e.to_string().contains("c.xml"), "{e}");

        let missing = dir.path().join("missing.yaml");
        let e = load_intrinsics(&missing).unwrap_err();
        assert!(matches!(e, CameraFileError::Io { .. }));
        assert!(
            e.to_string().contains(&missing.display().to_string()),
            "{e}"
        );

        // Errors from a loaded file name the path as given.
        let p = write(
            dir.path(),
            "d.yaml",
            &ROS_OST.replace("image_height: 480\n", ""),
        );
        let e = load_intrinsics(&p).unwrap_err().to_string();
        assert_eq!(e, format!("{}: missing key `image_height`", p.display()));
    }

    #[test]
    fn missing_keys_are_named() {
        let e =
            parse_ros_camera_info(&ROS_OST.replace("camera_matrix:", "K:"), "m.yaml").unwrap_err();
        assert!(matches!(&e, CameraFileError::MissingKey { key, .. } if key == "camera_matrix"));
        assert_eq!(e.to_string(), "m.yaml: missing key `camera_matrix`");

        let e = parse_ros_camera_info(&ROS_OST.replace("  cols: 5\n", ""), "m.yaml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "m.yaml: missing key `distortion_coefficients.cols`"
        );

        let e = parse_opencv_yaml(
            &OPENCV_CALIBRATION.replace("distortion_coefficients", "dist_coeffs"),
            "m.yml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "m.yml: missing key `distortion_coefficients`"
        );
    }

    #[test]
    fn wrong_sizes_are_named() {
        let e = parse_ros_camera_info(
            &ROS_OST.replacen("rows: 3\n  cols: 3\n  data: [ 580.46715,    0.     ,  315.27153,\n            0.     ,  576.62721,  247.47257,\n", "rows: 2\n  cols: 3\n  data: [ 580.46715,    0.     ,  315.27153,\n", 1),
            "s.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(&e, CameraFileError::MatrixSize { field, rows: 2, cols: 3, .. } if field == "camera_matrix"),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "s.yaml: `camera_matrix` must be 3x3, got 2x3"
        );

        // Data length does not match rows x cols.
        let e = parse_ros_camera_info(
            &ROS_OST.replace("0.003083, 0.000000]", "0.003083]"),
            "s.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(&e, CameraFileError::InvalidValue { field, .. } if field == "distortion_coefficients.data"),
            "{e}"
        );
        assert!(
            e.to_string()
                .contains("has 4 values, but the matrix is 1x5"),
            "{e}"
        );

        // plumb_bob has five coefficients.
        let e = parse_ros_camera_info(
            &ROS_OST.replace(
                "cols: 5\n  data: [0.134462,",
                "cols: 6\n  data: [0, 0.134462,",
            ),
            "s.yaml",
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                CameraFileError::MatrixSize {
                    rows: 1,
                    cols: 6,
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string()
                .contains("at most 5 coefficients for plumb_bob"),
            "{e}"
        );

        // A 2x4 "vector".
        let e = parse_opencv_yaml(
            &OPENCV_CALIBRATION.replace(
                "   rows: 5\n   cols: 1\n   dt: d\n   data: [ -2.66",
                "   rows: 2\n   cols: 3\n   dt: d\n   data: [ 0.0, -2.66",
            ),
            "v.yml",
        )
        .unwrap_err();
        assert!(
            matches!(&e, CameraFileError::MatrixSize { field, rows: 2, cols: 3, .. } if field == "distortion_coefficients"),
            "{e}"
        );
    }

    #[test]
    fn bad_values_are_named() {
        let e = parse_ros_camera_info(&ROS_OST.replace("576.62721", "fy"), "n.yaml").unwrap_err();
        assert!(
            matches!(&e, CameraFileError::InvalidValue { field, .. } if field == "camera_matrix.data[4]"),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "n.yaml: `camera_matrix.data[4]`: expected a number, found \"fy\""
        );

        let e = parse_ros_camera_info(
            &ROS_OST.replace("image_width: 640", "image_width: wide"),
            "n.yaml",
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("n.yaml: `image_width`: expected a number"),
            "{e}"
        );
        let e = parse_ros_camera_info(
            &ROS_OST.replace("image_width: 640", "image_width: 640.5"),
            "n.yaml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("non-negative integer"), "{e}");

        let e = parse_ros_camera_info(&ROS_OST.replace("plumb_bob", "equidistant"), "f.yaml")
            .unwrap_err();
        assert!(
            matches!(&e, CameraFileError::UnsupportedDistortion { field, .. } if field == "distortion_model"),
            "{e}"
        );
        assert!(
            e.to_string().starts_with(
                "f.yaml: `distortion_model`: unsupported distortion: model \"equidistant\""
            ),
            "{e}"
        );

        let e = parse_ros_camera_info(
            &ROS_OST.replace(
                "data: [ 580.46715,    0.     ,",
                "data: [ 580.46715,    0.5    ,",
            ),
            "k.yaml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("skew"), "{e}");

        let e = parse_ros_camera_info("image_width: [640\n", "y.yaml").unwrap_err();
        assert!(matches!(e, CameraFileError::Yaml { .. }));
        let msg = e.to_string();
        assert!(
            msg.starts_with("y.yaml: invalid YAML: ") && msg.contains("line"),
            "{msg}"
        );
        let e = parse_ros_camera_info("- 1\n- 2\n", "y.yaml").unwrap_err();
        assert!(e.to_string().contains("must be a mapping"), "{e}");
    }

    #[test]
    fn validation_failures_include_the_message() {
        let e = parse_ros_camera_info(&ROS_OST.replace("580.46715", "-580.46715"), "v.yaml")
            .unwrap_err();
        assert!(matches!(e, CameraFileError::Invalid { .. }));
        let msg = e.to_string();
        assert!(
            msg.starts_with("v.yaml: invalid intrinsics: fx must be a positive"),
            "{msg}"
        );

        let e = parse_ros_camera_info(
            &ROS_OST.replace("image_height: 480", "image_height: 0"),
            "v.yaml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("image size must be positive"), "{e}");

        // Wildly non-invertible distortion.
        let e = parse_ros_camera_info(
            &ROS_OST.replace("[0.134462, -0.311908,", "[5.0, -40.0,"),
            "v.yaml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("not invertible"), "{e}");
    }

    #[test]
    fn opencv_preprocessing_keeps_line_numbers() {
        let out = opencv_to_plain_yaml(
            "%YAML:1.0\n---\nm: !!opencv-matrix\n   rows: 1\nn: !!opencv-nd-matrix\n",
        );
        assert_eq!(out, "#%YAML:1.0\n---\nm: \n   rows: 1\nn: \n");
        let e = parse_opencv_yaml(
            "%YAML:1.0\n---\nimage_width: 640\nimage_height: [480\n",
            "l.yml",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("line 4") || e.to_string().contains("line 5"),
            "{e}"
        );
    }
}
