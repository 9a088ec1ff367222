//! Scene files (TOML) for `nbuv render`: camera, light, medium, sensor and
//! surface. Raw serde structs are checked into a [`SceneSpec`]; every error
//! names the file and the field (and, for syntax errors, the line).
//! Relative paths (mesh, intrinsics) resolve against the scene file's
//! folder. Angles are in degrees in the file, radians inside.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::geometry::{
    load_intrinsics, load_mesh, Albedo, Camera, Distortion, Intrinsics, Pose, SpotLight, Surface,
};
use crate::limits;
use crate::math::Vec3;
use crate::optics::{Medium, Sensor};
use crate::render::{AdaptiveParams, OccluderRefinement, RenderSettings};
use crate::scenes;

/// Why a scene file was rejected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneFileError {
    #[error("{path}: cannot read: {error}")]
    Io {
        path: String,
        #[source]
        error: std::io::Error,
    },
    /// Not TOML, or not a scene file (an unknown key, a value of the wrong
    /// type): the dotted key and its line; the source is the TOML error.
    #[error("{path}{}{}: {}", line.map(|l| format!(": line {l}")).unwrap_or_default(), field.as_ref().map(|f| format!(": field `{f}`")).unwrap_or_default(), source.message())]
    Syntax {
        path: String,
        line: Option<usize>,
        field: Option<String>,
        #[source]
        source: Box<toml::de::Error>,
    },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: String,
        field: String,
        message: String,
    },
    #[error("{path}: field `surface.mesh`: {0}", path = .1)]
    Mesh(#[source] crate::geometry::MeshError, String),
    #[error("{path}: field `camera.intrinsics_file`: {0}", path = .1)]
    Intrinsics(#[source] crate::geometry::CameraFileError, String),
}

impl SceneFileError {
    /// A TOML or serde error at the dotted key `e.path()`, with its line.
    fn parse(path: &Path, text: &str, e: serde_path_to_error::Error<toml::de::Error>) -> Self {
        let field = e.path().to_string();
        let source = e.into_inner();
        let line = source
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        SceneFileError::Syntax {
            path: path.display().to_string(),
            line,
            field: (!field.is_empty() && field != "." && field != "?").then_some(field),
            source: Box::new(source),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    camera: RawCamera,
    light: RawLight,
    medium: Medium,
    #[serde(default)]
    sensor: Sensor,
    surface: RawSurface,
    #[serde(default)]
    render: RawRender,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    position_m: [f64; 3],
    look_at_m: Option<[f64; 3]>,
    direction: Option<[f64; 3]>,
    up: Option<[f64; 3]>,
    intrinsics_file: Option<PathBuf>,
    width: Option<u32>,
    height: Option<u32>,
    hfov_deg: Option<f64>,
    fx: Option<f64>,
    fy: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    distortion: Option<Distortion>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLight {
    position_m: [f64; 3],
    look_at_m: Option<[f64; 3]>,
    direction: Option<[f64; 3]>,
    half_angle_deg: f64,
    c0: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSurface {
    builtin: Option<String>,
    mesh: Option<PathBuf>,
    plane: Option<RawPlane>,
    #[serde(rename = "box")]
    box_: Option<RawBox>,
    albedo: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlane {
    #[serde(default)]
    center_m: [f64; 3],
    size_m: [f64; 2],
    #[serde(default = "default_cells")]
    cells: [usize; 2],
}

fn default_cells() -> [usize; 2] {
    [1, 1]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    center_m: [f64; 3],
    size_m: [f64; 3],
    #[serde(default = "one")]
    subdivisions: usize,
    /// Add a floor plane under the box, this many metres on a side.
    floor_size_m: Option<f64>,
}

fn one() -> usize {
    1
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawRender {
    seed: Option<u64>,
    light_map_size: Option<usize>,
    ambient_step_px: Option<usize>,
    backscatter_step_px: Option<usize>,
    rel_tol: Option<f64>,
    brute_force: Option<bool>,
    /// Refinement of A beside large occluders (`OccluderRefinement`):
    /// absent = automatic (meshes with creases), true = always, false =
    /// never.
    silhouette_refinement: Option<bool>,
}

/// A validated scene.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    pub camera: Camera,
    pub light: SpotLight,
    pub medium: Medium,
    pub sensor: Sensor,
    pub surface: Surface,
    /// Where the surface came from (built-in name, mesh path, primitive).
    pub surface_source: String,
    pub settings: RenderSettings,
    /// Seed of the sensor noise. Default 1.
    pub seed: u64,
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::from_array(a)
}

impl SceneSpec {
    /// Read and validate a scene file.
    pub fn load(path: &Path) -> Result<SceneSpec, SceneFileError> {
        let text = std::fs::read_to_string(path).map_err(|error| SceneFileError::Io {
            path: path.display().to_string(),
            error,
        })?;
        SceneSpec::parse(&text, path)
    }

    /// Parse scene text; `path` names the file in errors and anchors
    /// relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<SceneSpec, SceneFileError> {
        let raw: RawScene = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| SceneFileError::parse(path, text, e))?;
        let ctx = Ctx {
            path: path.display().to_string(),
            base: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
        };
        let camera = ctx.camera(&raw.camera)?;
        let light = ctx.light(&raw.light)?;
        raw.medium.validate().map_err(|m| ctx.field("medium", m))?;
        raw.sensor.validate().map_err(|m| ctx.field("sensor", m))?;
        let (surface, surface_source) = ctx.surface(&raw.surface)?;
        let settings = ctx.render_settings(&raw.render)?;
        Ok(SceneSpec {
            camera,
            light,
            medium: raw.medium,
            sensor: raw.sensor,
            surface,
            surface_source,
            settings,
            seed: raw.render.seed.unwrap_or(1),
        })
    }
}

/// The scene file being checked: its name for errors, its folder for
/// relative paths.
struct Ctx {
    path: String,
    base: PathBuf,
}

impl Ctx {
    fn field(&self, f: &str, m: impl Into<String>) -> SceneFileError {
        SceneFileError::Field {
            path: self.path.clone(),
            field: f.to_string(),
            message: m.into(),
        }
    }

    /// `[camera]`: its pose and its intrinsics.
    fn camera(&self, c: &RawCamera) -> Result<Camera, SceneFileError> {
        let cam_pos = v3(c.position_m);
        let up = c.up.map(v3).unwrap_or(Vec3::Y);
        let pose = match (c.look_at_m, c.direction) {
            (Some(t), None) => Pose::look_at(cam_pos, v3(t), up),
            (None, Some(d)) => Pose::looking(cam_pos, v3(d), up),
            (None, None) => Pose::looking(cam_pos, -Vec3::Z, up),
            (Some(_), Some(_)) => {
                return Err(self.field("camera", "give either look_at_m or direction, not both"))
            }
        };
        limits::point_m(c.position_m).map_err(|m| self.field("camera.position_m", m))?;
        if !pose.rotation.determinant().is_finite() {
            return Err(self.field(
                "camera",
                "look_at_m, direction and up must be finite and not parallel",
            ));
        }
        let intrinsics = match &c.intrinsics_file {
            Some(file) => {
                if c.width.is_some() || c.hfov_deg.is_some() || c.fx.is_some() {
                    return Err(self.field(
                        "camera.intrinsics_file",
                        "give either an intrinsics file or inline width/height/fx.., not both",
                    ));
                }
                let full = self.base.join(file);
                load_intrinsics(&full)
                    .map_err(|e| SceneFileError::Intrinsics(e, self.path.clone()))?
            }
            None => self.inline_intrinsics(c)?,
        };
        intrinsics.validate().map_err(|m| self.field("camera", m))?;
        Ok(Camera::new(intrinsics, pose))
    }

    /// Width, height and either the field of view or the focal length.
    fn inline_intrinsics(&self, c: &RawCamera) -> Result<Intrinsics, SceneFileError> {
        let w = c
            .width
            .ok_or_else(|| self.field("camera.width", "missing (or give intrinsics_file)"))?;
        let h = c
            .height
            .ok_or_else(|| self.field("camera.height", "missing"))?;
        let mut k = match (c.hfov_deg, c.fx) {
            (Some(fov), None) => {
                if !(fov > 0.0 && fov < 179.0) {
                    return Err(
                        self.field("camera.hfov_deg", format!("must be in (0, 179), got {fov}"))
                    );
                }
                Intrinsics::from_hfov(w, h, fov.to_radians())
            }
            (None, Some(fx)) => Intrinsics {
                fx,
                fy: c.fy.unwrap_or(fx),
                cx: c.cx.unwrap_or(0.5 * (w as f64 - 1.0)),
                cy: c.cy.unwrap_or(0.5 * (h as f64 - 1.0)),
                width: w,
                height: h,
                distortion: Distortion::default(),
            },
            _ => return Err(self.field("camera", "give exactly one of hfov_deg or fx")),
        };
        if let Some(d) = c.distortion {
            k.distortion = d;
        }
        Ok(k)
    }

    /// `[light]`: where it is and which way it points.
    fn light(&self, l: &RawLight) -> Result<SpotLight, SceneFileError> {
        let lp = v3(l.position_m);
        let dir = match (l.look_at_m, l.direction) {
            (Some(t), None) => v3(t) - lp,
            (None, Some(d)) => v3(d),
            (None, None) => -Vec3::Z,
            _ => return Err(self.field("light", "give either look_at_m or direction, not both")),
        };
        if !dir.is_finite() || dir.norm() <= 0.0 {
            return Err(self.field("light.direction", "must be a non-zero vector"));
        }
        let light = SpotLight::new(lp, dir, l.half_angle_deg.to_radians(), l.c0);
        light.validate().map_err(|m| self.field("light", m))?;
        Ok(light)
    }

    /// `[surface]`: exactly one of a built-in scene, a mesh file, a plane
    /// or a box; with where it came from.
    fn surface(&self, s: &RawSurface) -> Result<(Surface, String), SceneFileError> {
        let given = [
            s.builtin.is_some(),
            s.mesh.is_some(),
            s.plane.is_some(),
            s.box_.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if given != 1 {
            return Err(self.field("surface", "give exactly one of builtin, mesh, plane or box"));
        }
        if let Some(a) = s.albedo {
            if !(0.0..=1.0).contains(&a) {
                return Err(self.field("surface.albedo", format!("must be in [0, 1], got {a}")));
            }
        }
        let uniform = Albedo::Uniform(s.albedo.unwrap_or(0.5));
        if let Some(name) = &s.builtin {
            let b = scenes::builtin(name).ok_or_else(|| {
                self.field(
                    "surface.builtin",
                    format!(
                        "unknown scene {name:?}; built-in scenes are {}",
                        scenes::BUILTIN_NAMES.join(", ")
                    ),
                )
            })?;
            let albedo = if s.albedo.is_some() {
                uniform
            } else {
                b.surface.albedo.clone()
            };
            Ok((
                Surface::new(b.surface.mesh, albedo),
                format!("builtin:{name}"),
            ))
        } else if let Some(m) = &s.mesh {
            let full = self.base.join(m);
            let mesh = load_mesh(&full).map_err(|e| SceneFileError::Mesh(e, self.path.clone()))?;
            Ok((Surface::new(mesh, uniform), full.display().to_string()))
        } else if let Some(pl) = &s.plane {
            Ok((Surface::new(self.plane(pl)?, uniform), "plane".into()))
        } else {
            let bx = s.box_.as_ref().expect("one surface kind is given");
            Ok((Surface::new(self.box_mesh(bx)?, uniform), "box".into()))
        }
    }

    fn plane(&self, pl: &RawPlane) -> Result<crate::geometry::Mesh, SceneFileError> {
        for v in pl.size_m {
            limits::size_m(v).map_err(|m| self.field("surface.plane.size_m", m))?;
        }
        limits::point_m(pl.center_m).map_err(|m| self.field("surface.plane.center_m", m))?;
        if pl.cells[0] == 0
            || pl.cells[1] == 0
            || pl.cells[0].saturating_mul(pl.cells[1]) > limits::MESH_CELLS_MAX
        {
            return Err(self.field(
                "surface.plane.cells",
                format!(
                    "must be at least 1 each and at most {} in all, got {:?}",
                    limits::MESH_CELLS_MAX,
                    pl.cells
                ),
            ));
        }
        Ok(scenes::plane(
            v3(pl.center_m),
            pl.size_m[0],
            pl.size_m[1],
            pl.cells[0],
            pl.cells[1],
        ))
    }

    fn box_mesh(&self, bx: &RawBox) -> Result<crate::geometry::Mesh, SceneFileError> {
        for v in bx.size_m {
            limits::size_m(v).map_err(|m| self.field("surface.box.size_m", m))?;
        }
        limits::point_m(bx.center_m).map_err(|m| self.field("surface.box.center_m", m))?;
        if bx.subdivisions == 0
            || bx.subdivisions.saturating_mul(bx.subdivisions) > limits::MESH_CELLS_MAX / 6
        {
            return Err(self.field(
                "surface.box.subdivisions",
                format!("must be 1 to 816, got {}", bx.subdivisions),
            ));
        }
        let mut mesh = scenes::box_mesh(v3(bx.center_m), v3(bx.size_m), bx.subdivisions);
        if let Some(fs) = bx.floor_size_m {
            limits::size_m(fs).map_err(|m| self.field("surface.box.floor_size_m", m))?;
            let z0 = bx.center_m[2] - 0.5 * bx.size_m[2];
            let cells = ((fs / 0.02).ceil() as usize).clamp(1, 400);
            let floor = scenes::plane(
                Vec3::new(bx.center_m[0], bx.center_m[1], z0),
                fs,
                fs,
                cells,
                cells,
            );
            mesh = floor.merged(&mesh);
        }
        Ok(mesh)
    }

    /// `[render]`: the renderer's settings over the defaults.
    fn render_settings(&self, r: &RawRender) -> Result<RenderSettings, SceneFileError> {
        let mut settings = if r.brute_force.unwrap_or(false) {
            RenderSettings::reference()
        } else {
            RenderSettings::default()
        };
        if !settings.brute_force {
            settings.occluders = match r.silhouette_refinement {
                None => OccluderRefinement::Auto,
                Some(true) => OccluderRefinement::Always,
                Some(false) => OccluderRefinement::Never,
            };
        }
        let step = |v: Option<usize>, name: &str, d: AdaptiveParams| match v {
            None => Ok(d),
            Some(0) => Err(self.field(name, "must be at least 1")),
            Some(s) => Ok(AdaptiveParams { step: s, ..d }),
        };
        settings.ambient_grid = step(
            r.ambient_step_px,
            "render.ambient_step_px",
            settings.ambient_grid,
        )?;
        settings.backscatter_grid = step(
            r.backscatter_step_px,
            "render.backscatter_step_px",
            settings.backscatter_grid,
        )?;
        if let Some(t) = r.rel_tol {
            if !(t > 0.0 && t < 1.0) {
                return Err(self.field("render.rel_tol", format!("must be in (0, 1), got {t}")));
            }
            settings.ambient_grid.rel_tol = t;
            settings.backscatter_grid.rel_tol = t;
        }
        if let Some(n) = r.light_map_size {
            if !(16..=8192).contains(&n) {
                return Err(self.field(
                    "render.light_map_size",
                    format!("must be in 16..=8192, got {n}"),
                ));
            }
            settings.light_map_size = n;
        }
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::AmbientQuadrature;

    const GOOD: &str = r#"
[camera]
position_m = [0.0, 0.0, 0.2]
look_at_m = [0.0, 0.0, 0.0]
width = 64
height = 48
hfov_deg = 60

[light]
position_m = [0.06, 0.0, 0.2]
direction = [0.0, 0.0, -1.0]
half_angle_deg = 30
c0 = 10000

[medium]
beta_per_m = 5.0
g = 0.6

[surface]
plane = { size_m = [0.5, 0.4], cells = [10, 8] }
albedo = 0.7
"#;

    #[test]
    fn good_scene_parses() {
        let s = SceneSpec::parse(GOOD, Path::new("scene.toml")).unwrap();
        assert_eq!(s.camera.intrinsics.width, 64);
        assert!((s.light.half_angle_rad - 30f64.to_radians()).abs() < 1e-12);
        assert_eq!(s.medium.omega, 1.0);
        assert_eq!(s.sensor, Sensor::default());
        assert_eq!(s.surface.mesh.face_count(), 160);
        assert!(matches!(s.surface.albedo, Albedo::Uniform(v) if v == 0.7));
    }

    #[test]
    fn silhouette_refinement_selects_when_occluders_are_refined() {
        let s = SceneSpec::parse(GOOD, Path::new("scene.toml")).unwrap();
        assert_eq!(s.settings.ambient, AmbientQuadrature::DEFAULT);
        assert_eq!(s.settings.occluders, OccluderRefinement::Auto);
        // a flat plane has no creases: automatic means off
        assert!(!s.settings.refines_occluders(&s.surface.mesh));
        for (value, mode) in [
            ("true", OccluderRefinement::Always),
            ("false", OccluderRefinement::Never),
        ] {
            let text = format!("{GOOD}\n[render]\nsilhouette_refinement = {value}\n");
            let s = SceneSpec::parse(&text, Path::new("scene.toml")).unwrap();
            assert_eq!(s.settings.occluders, mode);
        }
        let on = format!("{GOOD}\n[render]\nsilhouette_refinement = true\n");
        let s = SceneSpec::parse(&on, Path::new("scene.toml")).unwrap();
        let resolved = s.settings.resolved(&s.surface.mesh);
        assert!(resolved.ambient.occluded_rel_tol > 0.0);
        assert!(resolved.light_map_size >= crate::render::OCCLUDED_LIGHT_MAP);
    }

    #[test]
    fn errors_name_the_file_and_field() {
        let bad = GOOD.replace("half_angle_deg = 30", "half_angle_deg = 95");
        let e = SceneSpec::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.toml") && e.contains("light") && e.contains("half_angle"),
            "{e}"
        );

        let bad = GOOD.replace("g = 0.6", "g = 1.5");
        let e = SceneSpec::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("medium") && e.contains("g must be"), "{e}");

        let bad = GOOD.replace("beta_per_m = 5.0", "beta_per_m = 5.0\nbetta = 1");
        let e = SceneSpec::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.toml") && e.contains("betta") && e.contains("line"),
            "{e}"
        );

        let bad = GOOD.replace(
            "plane = { size_m = [0.5, 0.4], cells = [10, 8] }",
            "builtin = \"moon\"",
        );
        let e = SceneSpec::parse(&bad, Path::new("s.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("surface.builtin") && e.contains("hills"), "{e}");

        let bad = GOOD.replace(
            "plane = { size_m = [0.5, 0.4], cells = [10, 8] }",
            "mesh = \"missing.ply\"",
        );
        let e = SceneSpec::parse(&bad, Path::new("dir/s.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing.ply") && e.contains("surface.mesh"),
            "{e}"
        );
    }
}
