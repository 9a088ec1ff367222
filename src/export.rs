//! `nbuv export RUN`: a recorded scan as frame sets on disk, so that it
//! can be re-fused elsewhere (`nbuv fuse --frames`) and the two routes
//! checked against each other. Writes into the export folder, per strategy
//! `STRATEGY.toml` (a frame-set manifest, `docs/frames.md`) with its frames
//! in e- (`frames/*_lit.npy`, `*_dark.npy`, float32), the calibration the
//! scan fused with (`medium.toml`, `sensor.toml`) and the mesh: `truth.obj`
//! with its albedo texture `truth_albedo.png` when the scan had a ground
//! truth, `mesh.obj` otherwise (coordinates exact either way).

use std::path::{Path, PathBuf};

use crate::config::RigConfig;
use crate::estimate::atlas::Atlas;
use crate::plan::model::r_min_from_nadir;
use crate::plan::View;
use crate::scan::{entry_relative_power, inputs, journal_limits, Inputs, JournalEntry, ScanError};

/// Texel density of the exported truth texture, texels/m^2 (lowered if
/// the atlas would exceed 4096 x 4096).
pub const TRUTH_TEXELS_PER_M2: f64 = 2.0e6;

fn io(path: &Path) -> impl Fn(std::io::Error) -> ScanError + '_ {
    move |e| ScanError::io_from(path.display().to_string(), e)
}

/// Export the scan recorded in `run` (with the rig `config` it ran with)
/// into `out`; returns the manifests written.
pub fn export_run(config: &RigConfig, run: &Path, out: &Path) -> Result<Vec<PathBuf>, ScanError> {
    let plan = config.scan.as_ref().ok_or_else(|| {
        ScanError::config(format!("{}: no [scan] section", config.path.display()))
    })?;
    let inp = inputs(config, plan)?;
    let journal_path = run.join("journal.jsonl");
    let replay = crate::journal::read(&journal_path, &journal_limits(config))?;
    for w in replay.warnings(&journal_path, None) {
        crate::warnings::warn(w.to_string());
    }
    // the first record of each view (as a resumed scan uses it)
    let entries: Vec<JournalEntry> = replay
        .entries
        .iter()
        .filter(|e| std::ptr::eq(replay.find(&e.strategy, e.view).expect("itself"), *e))
        .cloned()
        .collect();
    if entries.is_empty() {
        return Err(ScanError::config(format!(
            "{}: no journalled view: not a recorded scan",
            run.join("journal.jsonl").display()
        )));
    }
    std::fs::create_dir_all(out.join("frames")).map_err(io(out))?;
    write_calibration(config, &inp, out)?;
    let (mesh_file, truth_file) = write_mesh(&inp, out)?;
    let r_min = r_min_from_nadir(&config.camera.intrinsics, plan.altitude_m, 0.25);
    let mut strategies: Vec<&str> = Vec::new();
    for e in &entries {
        if !strategies.contains(&e.strategy.as_str()) {
            strategies.push(&e.strategy);
        }
    }
    let mut manifests = Vec::new();
    for name in strategies {
        let mut views: Vec<&JournalEntry> = entries.iter().filter(|e| e.strategy == name).collect();
        views.sort_by_key(|e| e.view);
        let mut frames = Vec::new();
        for e in views {
            frames.push(export_view(config, &inp, run, out, e)?);
        }
        let mut doc = toml::map::Map::new();
        doc.insert("units".into(), "e-".into());
        doc.insert("sensor".into(), "sensor.toml".into());
        doc.insert("medium".into(), "medium.toml".into());
        doc.insert("mesh".into(), mesh_file.clone().into());
        if let Some(t) = &truth_file {
            doc.insert("truth_texture".into(), t.clone().into());
        }
        doc.insert("camera".into(), intrinsics_table(&config.camera.intrinsics));
        let mut fusion = toml::map::Map::new();
        fusion.insert("rho_bar".into(), 0.5.into());
        fusion.insert("r_min_px_per_m2".into(), r_min.into());
        fusion.insert(
            "mask".into(),
            match plan.mask {
                crate::fuse::PixelMask::None => "none",
                crate::fuse::PixelMask::AmbientOnly => "ambient-only",
            }
            .into(),
        );
        fusion.insert("model".into(), config.medium.model.name().into());
        doc.insert("fusion".into(), fusion.into());
        doc.insert("frame".into(), toml::Value::Array(frames));
        let text = format!(
            "# The {name} views of the scan in {}, exported by `nbuv export`: frames in e-\n\
             # (lit and dark), camera and light at the positions the controller reported.\n\
             # Re-fuse with `nbuv fuse --frames {name}.toml --out DIR`.\n{}",
            run.display(),
            toml::to_string(&doc).map_err(|e| ScanError::io_from(format!("{name}.toml"), e))?
        );
        let path = out.join(format!("{name}.toml"));
        std::fs::write(&path, text).map_err(io(&path))?;
        manifests.push(path);
    }
    Ok(manifests)
}

/// One view: its frames in e- into `out/frames`, its `[[frame]]` table.
fn export_view(
    config: &RigConfig,
    inp: &Inputs,
    run: &Path,
    out: &Path,
    e: &JournalEntry,
) -> Result<toml::Value, ScanError> {
    for file in [&e.lit_file, &e.dark_file] {
        let (w, h, dn) = crate::io::read_npy::<f32>(run.join(file))
            .map_err(|x| ScanError::io_from("frame", x))?;
        let electrons: Vec<f32> = dn
            .iter()
            .map(|&v| (v as f64 * inp.e_per_dn) as f32)
            .collect();
        crate::io::write_npy(out.join(file), w, h, &electrons)
            .map_err(|x| ScanError::io_from("exported frame", x))?;
    }
    let g = &config.geometry;
    let pose = View {
        camera_position_m: g.camera_at(e.camera_mm_reported).position(),
        camera_forward: g.camera_direction,
        camera_up: g.camera_up,
        light: g.light_at(e.light_mm_reported),
    }
    .camera_pose();
    let light = g.light_at(e.light_mm_reported);
    let rows: Vec<toml::Value> = pose
        .rotation
        .rows
        .iter()
        .map(|r| vec3(r.to_array()))
        .collect();
    let mut camera = toml::map::Map::new();
    camera.insert("position_m".into(), vec3(pose.position.to_array()));
    camera.insert("R_world_from_cam".into(), toml::Value::Array(rows));
    let mut l = toml::map::Map::new();
    l.insert("position_m".into(), vec3(light.position.to_array()));
    l.insert("direction".into(), vec3(light.direction.to_array()));
    l.insert(
        "half_angle_deg".into(),
        light.half_angle_rad.to_degrees().into(),
    );
    l.insert(
        "relative_power".into(),
        entry_relative_power(config, e).into(),
    );
    let mut f = toml::map::Map::new();
    f.insert("image".into(), e.lit_file.clone().into());
    f.insert("dark".into(), e.dark_file.clone().into());
    f.insert("exposure_s".into(), e.exposure_s.into());
    f.insert("frames_averaged".into(), (e.frames_averaged as i64).into());
    f.insert("camera".into(), camera.into());
    f.insert("light".into(), l.into());
    Ok(f.into())
}

fn vec3(v: [f64; 3]) -> toml::Value {
    toml::Value::Array(v.iter().map(|&x| x.into()).collect())
}

fn intrinsics_table(k: &crate::geometry::Intrinsics) -> toml::Value {
    let mut c = toml::map::Map::new();
    c.insert("width".into(), i64::from(k.width).into());
    c.insert("height".into(), i64::from(k.height).into());
    for (n, v) in [("fx", k.fx), ("fy", k.fy), ("cx", k.cx), ("cy", k.cy)] {
        c.insert(n.into(), v.into());
    }
    if !k.distortion.is_zero() {
        let d = k.distortion;
        let mut t = toml::map::Map::new();
        for (n, v) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            t.insert(n.into(), v.into());
        }
        c.insert("distortion".into(), t.into());
    }
    c.into()
}

/// `medium.toml` and `sensor.toml` with the values the scan fused with.
fn write_calibration(config: &RigConfig, inp: &Inputs, out: &Path) -> Result<(), ScanError> {
    let m = inp.medium;
    let medium = format!(
        "# The medium the scan in question fused with (nbuv export).\n\
         [medium]\nbeta_per_m = {:?}\ng = {:?}\nomega = {:?}\nc0 = {:?}\nexposure_s = {:?}\n\n\
         [cone]\nhalf_angle_deg = {:?}\n",
        m.beta_per_m,
        m.g,
        m.omega,
        inp.c0,
        config.camera.exposure_s,
        config.geometry.light_half_angle_rad.to_degrees()
    );
    let p = out.join("medium.toml");
    std::fs::write(&p, medium).map_err(io(&p))?;
    let s = inp.sensor;
    let sensor = format!(
        "# The sensor the scan fused with (nbuv export); the exported frames are in e-.\n\
         [sensor]\ngain_e_per_dn = {:?}\nread_noise_e = {:?}\nfull_well_e = {:?}\n",
        inp.e_per_dn, s.read_noise_e, s.full_well_e
    );
    let p = out.join("sensor.toml");
    std::fs::write(&p, sensor).map_err(io(&p))
}

/// The scan's mesh: `truth.obj` + texture when its albedo is the truth,
/// else `mesh.obj`. Returns the mesh file and the texture file (names in
/// `out`).
fn write_mesh(inp: &Inputs, out: &Path) -> Result<(String, Option<String>), ScanError> {
    let mesh = &inp.surface.mesh;
    if inp.albedo_is_truth {
        let atlas = Atlas::build(mesh, TRUTH_TEXELS_PER_M2)
            .map_err(|e| ScanError::compute_from("truth texture atlas", e))?;
        let albedo = crate::report::surface_texels(&inp.surface, &atlas);
        let files = crate::report::write_textured_obj(out, "truth", mesh, &atlas, &albedo)
            .map_err(|e| ScanError::io_from("truth texture", e))?;
        let name = |p: &Path| {
            p.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into())
        };
        Ok((name(&files.obj), Some(name(&files.texture))))
    } else {
        let p = out.join("mesh.obj");
        crate::geometry::save_mesh(mesh, &p).map_err(|e| ScanError::io_from("mesh.obj", e))?;
        Ok(("mesh.obj".into(), None))
    }
}
