//! Reading and checking a frame-set manifest.

use std::path::{Path, PathBuf};

use super::raw::{RawCamera, RawCameraPose, RawFrame, RawLight, RawManifest, RawSheet, UnitsKind};
use super::{FrameSet, FrameSetError, FrameSpec, LightSpec, Place, Units};
use crate::calibrate::files::{read_sensor_file, SensorValues};
use crate::calibrate::medium::Sheet;
use crate::fuse::PixelMask;
use crate::geometry::{Intrinsics, Pose, SpotLight};
use crate::math::Vec3;

/// The checks of one manifest: its path, text and folder.
struct Checker<'a> {
    path: &'a Path,
    base: PathBuf,
    /// Image file of each `[[frame]]` as written (for error messages).
    images: Vec<String>,
}

impl Checker<'_> {
    fn at(&self, frame: Option<usize>, field: &str) -> Place {
        Place {
            path: self.path.to_path_buf(),
            line: None,
            frame: frame.map(|k| (k, self.images.get(k).cloned().unwrap_or_default())),
            field: Some(field.to_string()),
        }
    }

    fn bad(&self, frame: Option<usize>, field: &str, message: impl Into<String>) -> FrameSetError {
        FrameSetError::Invalid {
            at: self.at(frame, field),
            message: message.into(),
        }
    }

    fn resolve(&self, p: &str) -> PathBuf {
        let p = PathBuf::from(p);
        if p.is_absolute() {
            p
        } else {
            self.base.join(p)
        }
    }

    /// A file that must exist now.
    fn existing(
        &self,
        frame: Option<usize>,
        field: &str,
        p: &str,
    ) -> Result<PathBuf, FrameSetError> {
        let path = self.resolve(p);
        if path.is_file() {
            Ok(path)
        } else {
            Err(self.bad(frame, field, format!("no such file: {}", path.display())))
        }
    }

    fn positive(&self, frame: Option<usize>, field: &str, v: f64) -> Result<f64, FrameSetError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.bad(frame, field, format!("must be a positive number, got {v}")))
        }
    }

    fn point(&self, frame: Option<usize>, field: &str, v: [f64; 3]) -> Result<Vec3, FrameSetError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(Vec3::from_array(v))
        } else {
            Err(self.bad(frame, field, format!("must be finite, got {v:?}")))
        }
    }

    fn unit(&self, frame: Option<usize>, field: &str, v: [f64; 3]) -> Result<Vec3, FrameSetError> {
        let p = self.point(frame, field, v)?;
        if p.norm() > 1e-12 {
            Ok(p.normalized())
        } else {
            Err(self.bad(frame, field, "must be a non-zero direction"))
        }
    }
}

impl FrameSet {
    /// Read and check the manifest at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<FrameSet, FrameSetError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| FrameSetError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Check the text of a manifest; `path` names it in errors and anchors
    /// relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<FrameSet, FrameSetError> {
        let mut c = Checker {
            path,
            base: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
            images: frame_images(text),
        };
        let raw: RawManifest = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| syntax_error(&c, text, e))?;
        c.images = raw.frame.iter().map(|f| f.image.clone()).collect();
        let intrinsics = camera(&c, &raw.camera)?;
        let (units, read_noise_e, full_well_e, sensor_file) = sensor(&c, &raw)?;
        let light_defaults = (
            match raw.light.direction {
                Some(d) => Some(c.unit(None, "light.direction", d)?),
                None => None,
            },
            match raw.light.half_angle_deg {
                Some(h) => Some(half_angle(&c, None, "light.half_angle_deg", h)?),
                None => None,
            },
        );
        let mut frames = Vec::with_capacity(raw.frame.len());
        for (k, f) in raw.frame.iter().enumerate() {
            frames.push(frame(&c, k, f, light_defaults)?);
        }
        if frames.is_empty() {
            return Err(c.bad(None, "frame", "no [[frame]]: list at least one frame"));
        }
        let f = &raw.fusion;
        let rho_bar = f.rho_bar.unwrap_or(0.5);
        if !(rho_bar > 0.0 && rho_bar <= 1.0) {
            return Err(c.bad(
                None,
                "fusion.rho_bar",
                format!("must be in (0, 1], got {rho_bar}"),
            ));
        }
        let r_min = match f.r_min_px_per_m2 {
            Some(r) => Some(c.positive(None, "fusion.r_min_px_per_m2", r)?),
            None => None,
        };
        let mask = match f.mask.as_deref() {
            None => PixelMask::None,
            Some(m) => m
                .parse()
                .map_err(|e: String| c.bad(None, "fusion.mask", e))?,
        };
        let model = match f.model.as_deref() {
            None => None,
            Some(m) => Some(
                m.parse()
                    .map_err(|e: String| c.bad(None, "fusion.model", e))?,
            ),
        };
        Ok(FrameSet {
            path: path.to_path_buf(),
            intrinsics,
            units,
            read_noise_e,
            full_well_e,
            sensor_file,
            medium_file: raw.medium.as_deref().map(|p| c.resolve(p)),
            mesh: raw.mesh.as_deref().map(|p| c.resolve(p)),
            truth_texture: raw.truth_texture.as_deref().map(|p| c.resolve(p)),
            sheet: match &raw.sheet {
                Some(s) => Some(sheet(&c, s)?),
                None => None,
            },
            rho_bar,
            r_min_px_per_m2: r_min,
            mask,
            model,
            frames,
        })
    }
}

/// The `image` of every `[[frame]]` table, if the text is TOML at all.
fn frame_images(text: &str) -> Vec<String> {
    let Ok(t) = text.parse::<toml::Table>() else {
        return Vec::new();
    };
    t.get("frame")
        .and_then(|f| f.as_array())
        .map(|a| {
            a.iter()
                .map(|f| {
                    f.get("image")
                        .and_then(|i| i.as_str())
                        .unwrap_or("?")
                        .to_string()
                })
                .collect()
        })
        .unwrap_or_default()
}

/// A TOML or serde error as a [`FrameSetError`]: the line, the frame (from
/// the path's `frame[k]`) and the field (the rest of the path).
fn syntax_error(
    c: &Checker,
    text: &str,
    e: serde_path_to_error::Error<toml::de::Error>,
) -> FrameSetError {
    let path = e.path().to_string();
    let inner = e.into_inner();
    let line = inner
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let (frame, field) = match path.strip_prefix("frame[") {
        Some(rest) => match rest.split_once(']') {
            Some((k, field)) => (
                k.parse::<usize>().ok(),
                field.trim_start_matches('.').to_string(),
            ),
            None => (None, path.clone()),
        },
        None => (None, path.clone()),
    };
    let field = (!field.is_empty() && field != "?").then_some(field);
    let mut at = c.at(frame, "");
    at.line = line;
    at.field = field;
    FrameSetError::Invalid {
        at,
        message: inner.message().trim().to_string(),
    }
}

fn camera(c: &Checker, k: &RawCamera) -> Result<Intrinsics, FrameSetError> {
    let explicit = (k.width, k.height, k.fx, k.fy, k.cx, k.cy);
    let intrinsics = match (&k.intrinsics, explicit) {
        (Some(file), (None, None, None, None, None, None)) => {
            if k.distortion.is_some() {
                return Err(c.bad(
                    None,
                    "camera.distortion",
                    "give the distortion in the intrinsics file, not beside it",
                ));
            }
            let p = c.existing(None, "camera.intrinsics", file)?;
            crate::config::load_intrinsics_any(&p)
                .map_err(|e| c.bad(None, "camera.intrinsics", e.to_string()))?
        }
        (Some(_), _) => {
            return Err(c.bad(
                None,
                "camera.intrinsics",
                "give either an intrinsics file or width, height, fx, fy, cx, cy, not both",
            ))
        }
        (None, (Some(width), Some(height), Some(fx), Some(fy), Some(cx), Some(cy))) => Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
            distortion: k.distortion.unwrap_or_default(),
        },
        (None, _) => {
            let missing: Vec<&str> = [
                ("width", k.width.is_none()),
                ("height", k.height.is_none()),
                ("fx", k.fx.is_none()),
                ("fy", k.fy.is_none()),
                ("cx", k.cx.is_none()),
                ("cy", k.cy.is_none()),
            ]
            .iter()
            .filter(|(_, m)| *m)
            .map(|(n, _)| *n)
            .collect();
            return Err(c.bad(
                None,
                &format!("camera.{}", missing[0]),
                format!(
                    "missing {}: give width, height, fx, fy, cx, cy (pixels, OpenCV convention) or an intrinsics file",
                    missing.join(", ")
                ),
            ));
        }
    };
    intrinsics
        .validate()
        .map_err(|m| c.bad(None, "camera", m))?;
    Ok(intrinsics)
}

/// Units, read noise, full well and the sensor file.
/// The pixel units, read noise and full well of the frames: from the
/// sensor file, or given in the manifest (not both).
fn sensor(
    c: &Checker,
    raw: &RawManifest,
) -> Result<(Units, f64, f64, Option<PathBuf>), FrameSetError> {
    let file = sensor_file(c, raw)?;
    let read_noise_e = match (&file, raw.read_noise_e) {
        (Some((_, v)), _) => v.read_noise_e,
        (None, Some(r)) if r.is_finite() && r >= 0.0 => r,
        (None, Some(r)) => {
            return Err(c.bad(None, "read_noise_e", format!("must be >= 0, got {r}")))
        }
        (None, None) => 0.0,
    };
    let full_well_e = match (&file, raw.full_well_e) {
        (Some((_, v)), _) => v.full_well_e,
        (None, Some(f)) => c.positive(None, "full_well_e", f)?,
        (None, None) => f64::INFINITY,
    };
    let units = units(c, raw, file.as_ref().map(|(_, v)| v))?;
    Ok((units, read_noise_e, full_well_e, file.map(|(p, _)| p)))
}

/// The manifest's sensor file and its values, if it names one.
fn sensor_file(
    c: &Checker,
    raw: &RawManifest,
) -> Result<Option<(PathBuf, SensorValues)>, FrameSetError> {
    Ok(match &raw.sensor {
        None => None,
        Some(p) => {
            let path = c.existing(None, "sensor", p)?;
            let values = read_sensor_file(&path)
                .map_err(|source| FrameSetError::Calibration {
                    at: c.at(None, "sensor"),
                    source: Box::new(source),
                })?
                .ok_or_else(|| {
                    c.bad(None, "sensor", format!("no such file: {}", path.display()))
                })?;
            for (field, given) in [
                ("read_noise_e", raw.read_noise_e.is_some()),
                ("full_well_e", raw.full_well_e.is_some()),
            ] {
                if given {
                    return Err(c.bad(
                        None,
                        field,
                        "given beside a sensor file: the sensor file's value is used; remove one",
                    ));
                }
            }
            Some((path, values))
        }
    })
}

/// `units`: e-, DN (with the sensor file's gain and black level) or any
/// linear unit (with `e_per_unit`).
fn units(
    c: &Checker,
    raw: &RawManifest,
    file: Option<&SensorValues>,
) -> Result<Units, FrameSetError> {
    if raw.e_per_unit.is_some() && raw.units != UnitsKind::Linear {
        return Err(c.bad(
            None,
            "e_per_unit",
            format!("only with units = \"linear\" (units are \"{}\")", raw.units),
        ));
    }
    Ok(match raw.units {
        UnitsKind::Electrons => Units::Linear { e_per_unit: 1.0 },
        UnitsKind::Linear => Units::Linear {
            e_per_unit: match raw.e_per_unit {
                Some(e) => c.positive(None, "e_per_unit", e)?,
                None => {
                    return Err(c.bad(
                        None,
                        "e_per_unit",
                        "missing: units = \"linear\" needs e_per_unit, the e- per unit of the pixel values",
                    ))
                }
            },
        },
        UnitsKind::Dn => match file {
            Some(v) => Units::Dn {
                gain_e_per_dn: v.gain_e_per_dn,
                black_level_dn: v.black_level_dn,
            },
            None => {
                return Err(c.bad(
                    None,
                    "sensor",
                    "missing: units = \"dn\" needs a sensor file with gain_e_per_dn (`nbuv calibrate sensor` writes one)",
                ))
            }
        },
    })
}

fn half_angle(c: &Checker, k: Option<usize>, field: &str, deg: f64) -> Result<f64, FrameSetError> {
    let r = deg.to_radians();
    if r > 0.0 && r <= SpotLight::MAX_HALF_ANGLE_RAD {
        Ok(r)
    } else {
        Err(c.bad(k, field, format!("must be in (0, 80] degrees, got {deg}")))
    }
}

fn frame(
    c: &Checker,
    k: usize,
    f: &RawFrame,
    (default_direction, default_half): (Option<Vec3>, Option<f64>),
) -> Result<FrameSpec, FrameSetError> {
    let image = c.existing(Some(k), "image", &f.image)?;
    let dark = match &f.dark {
        Some(d) => Some(c.existing(Some(k), "dark", d)?),
        None => None,
    };
    let exposure_s = c.positive(Some(k), "exposure_s", f.exposure_s)?;
    let frames_averaged = f.frames_averaged.unwrap_or(1);
    if frames_averaged == 0 {
        return Err(c.bad(Some(k), "frames_averaged", "must be at least 1"));
    }
    let pose = camera_pose(c, k, &f.camera)?;
    let light = light(c, k, &f.light, default_direction, default_half)?;
    Ok(FrameSpec {
        image,
        dark,
        exposure_s,
        frames_averaged,
        pose,
        light,
    })
}

fn camera_pose(c: &Checker, k: usize, p: &RawCameraPose) -> Result<Pose, FrameSetError> {
    let position = c.point(Some(k), "camera.position_m", p.position_m)?;
    let forward = match (p.r_world_from_cam, p.look_at_m, p.direction) {
        (Some(r), None, None) => {
            if p.up.is_some() {
                return Err(c.bad(
                    Some(k),
                    "camera.up",
                    "not with R_world_from_cam (the rotation fixes the image top)",
                ));
            }
            return Pose::from_r_world_from_cam(r, position)
                .map_err(|m| c.bad(Some(k), "camera.R_world_from_cam", m));
        }
        (None, Some(t), None) => {
            let t = c.point(Some(k), "camera.look_at_m", t)?;
            if (t - position).norm() < 1e-9 {
                return Err(c.bad(Some(k), "camera.look_at_m", "is the camera's own position"));
            }
            (t - position).normalized()
        }
        (None, None, Some(d)) => c.unit(Some(k), "camera.direction", d)?,
        _ => {
            return Err(c.bad(
                Some(k),
                "camera",
                "give exactly one of R_world_from_cam, look_at_m or direction",
            ))
        }
    };
    let up = c.unit(Some(k), "camera.up", p.up.unwrap_or([0.0, 1.0, 0.0]))?;
    if forward.cross(up).norm() < 1e-6 {
        return Err(c.bad(
            Some(k),
            "camera.up",
            "is parallel to the viewing direction: give the world direction of the image top",
        ));
    }
    Ok(Pose::looking(position, forward, up))
}

fn light(
    c: &Checker,
    k: usize,
    l: &RawLight,
    default_direction: Option<Vec3>,
    default_half: Option<f64>,
) -> Result<LightSpec, FrameSetError> {
    let position_m = c.point(Some(k), "light.position_m", l.position_m)?;
    let direction = match (l.direction, l.look_at_m, default_direction) {
        (Some(_), Some(_), _) => {
            return Err(c.bad(
                Some(k),
                "light.look_at_m",
                "give direction or look_at_m, not both",
            ))
        }
        (Some(d), None, _) => c.unit(Some(k), "light.direction", d)?,
        (None, Some(t), _) => {
            let t = c.point(Some(k), "light.look_at_m", t)?;
            if (t - position_m).norm() < 1e-9 {
                return Err(c.bad(Some(k), "light.look_at_m", "is the light's own position"));
            }
            (t - position_m).normalized()
        }
        (None, None, Some(d)) => d,
        (None, None, None) => {
            return Err(c.bad(
                Some(k),
                "light.direction",
                "missing: give the light's direction (or look_at_m) here or in [light]",
            ))
        }
    };
    let half_angle_rad = match l.half_angle_deg {
        Some(h) => Some(half_angle(c, Some(k), "light.half_angle_deg", h)?),
        None => default_half,
    };
    let c0 = match l.c0 {
        Some(v) => Some(c.positive(Some(k), "light.c0", v)?),
        None => None,
    };
    if c0.is_some() && l.relative_power.is_some() {
        return Err(c.bad(
            Some(k),
            "light.relative_power",
            "not with c0 (c0 is this frame's intensity; relative_power scales the calibration's)",
        ));
    }
    let relative_power = match l.relative_power {
        Some(p) => c.positive(Some(k), "light.relative_power", p)?,
        None => 1.0,
    };
    Ok(LightSpec {
        position_m,
        direction,
        half_angle_rad,
        c0,
        relative_power,
    })
}

fn sheet(c: &Checker, s: &RawSheet) -> Result<Sheet, FrameSetError> {
    c.point(None, "sheet.center_m", s.center_m)?;
    for v in s.half_size_m {
        c.positive(None, "sheet.half_size_m", v)?;
    }
    if !(s.albedo > 0.0 && s.albedo <= 1.5) {
        return Err(c.bad(
            None,
            "sheet.albedo",
            format!("must be in (0, 1.5], got {}", s.albedo),
        ));
    }
    Ok(Sheet {
        center_m: s.center_m,
        half_size_m: s.half_size_m,
        albedo: s.albedo,
    })
}
