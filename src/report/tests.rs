//! Round trips of the report files through the project's readers and small
//! independent parsers.

use std::path::Path;

use super::*;
use crate::estimate::atlas::Atlas;
use crate::geometry::mesh_io::{parse_obj, parse_ply};
use crate::geometry::Mesh;
use crate::io::{read_exr_f32, read_npy, read_png};
use crate::math::Vec3;
use crate::scenes::primitives::{box_mesh, plane};

/// A floor with a box on it: boundary edges, pairs and single faces.
fn mesh() -> Mesh {
    plane(Vec3::ZERO, 0.2, 0.1, 6, 3).merged(&box_mesh(
        Vec3::new(0.02, 0.0, 0.021),
        Vec3::new(0.04, 0.03, 0.04),
        2,
    ))
}

/// A distinct albedo per face, some outside [0, 1] (clamped in the PNG).
fn face_albedo(n: usize) -> Vec<f64> {
    (0..n)
        .map(|f| -0.05 + 1.1 * ((f * 37) % n) as f64 / n as f64)
        .collect()
}

/// `vt` entries and `f v/vt` faces of an OBJ text (independent parser).
type ObjUv = (Vec<[f64; 2]>, Vec<[(usize, usize); 3]>, Vec<String>);

fn obj_uv(text: &str) -> ObjUv {
    let (mut vt, mut faces, mut other) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines() {
        let tok: Vec<&str> = line.split_whitespace().collect();
        match tok.first().copied() {
            Some("vt") => vt.push([tok[1].parse().unwrap(), tok[2].parse().unwrap()]),
            Some("f") => {
                assert_eq!(tok.len(), 4, "{line}");
                let corner = |s: &str| {
                    let (a, b) = s.split_once('/').unwrap();
                    (
                        a.parse::<usize>().unwrap() - 1,
                        b.parse::<usize>().unwrap() - 1,
                    )
                };
                faces.push([corner(tok[1]), corner(tok[2]), corner(tok[3])]);
            }
            Some(k) if k != "v" && k != "#" => other.push(line.to_string()),
            _ => {}
        }
    }
    (vt, faces, other)
}

#[test]
fn textured_obj_opens_with_the_right_texture_under_each_face() {
    let mesh = mesh();
    let atlas = Atlas::build(&mesh, 2e5).unwrap();
    let albedo = face_albedo(mesh.face_count());
    let texels = atlas.face_image(&albedo, 0.0);
    let dir = tempfile::tempdir().unwrap();
    let files = write_textured_obj(dir.path(), "scan", &mesh, &atlas, &texels).unwrap();
    assert_eq!(files.obj, dir.path().join("scan.obj"));

    // geometry through the project's own reader
    let text = std::fs::read_to_string(&files.obj).unwrap();
    let back = parse_obj(&text, "scan.obj").unwrap();
    assert_eq!(back.vertices(), mesh.vertices());
    assert_eq!(back.faces(), mesh.faces());

    // material and texture references resolve
    let (vt, faces, other) = obj_uv(&text);
    assert!(other.contains(&"mtllib scan.mtl".to_string()), "{other:?}");
    let mtl = std::fs::read_to_string(&files.mtl).unwrap();
    let map = mtl
        .lines()
        .find_map(|l| l.strip_prefix("map_Kd "))
        .expect("map_Kd");
    assert_eq!(dir.path().join(map), files.texture);
    let material = mtl.lines().find_map(|l| l.strip_prefix("newmtl ")).unwrap();
    assert!(other.contains(&format!("usemtl {material}")));

    // the texture: 16-bit grey; the texel under each face's centroid, found
    // from its vt with OBJ's upward v, holds that face's albedo
    let png = read_png(&files.texture).unwrap();
    assert_eq!((png.bit_depth, png.channels), (16, 1));
    assert_eq!(
        (png.width, png.height),
        (atlas.width() as usize, atlas.height() as usize)
    );
    assert_eq!(faces.len(), mesh.face_count());
    for (k, f) in faces.iter().enumerate() {
        for (c, &(v, _)) in f.iter().enumerate() {
            assert_eq!(v, mesh.faces()[k][c] as usize);
        }
        let uv: Vec<[f64; 2]> = f.iter().map(|&(_, t)| vt[t]).collect();
        assert!(uv.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
        let u = (uv[0][0] + uv[1][0] + uv[2][0]) / 3.0;
        let v = (uv[0][1] + uv[1][1] + uv[2][1]) / 3.0;
        let (i, j) = (
            (u * png.width as f64) as usize,
            ((1.0 - v) * png.height as f64) as usize,
        );
        let sample = png.samples[j * png.width + i];
        let want = (albedo[k].clamp(0.0, 1.0) * 65535.0).round() as u16;
        assert_eq!(sample, want, "face {k} at texel ({i}, {j})");
    }
}

/// Per-face records of the binary PLY: (albedo, sigma, quality, rgb).
fn ply_faces(bytes: &[u8]) -> Vec<(f32, f32, f32, [u8; 3])> {
    let end = b"end_header\n";
    let at = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&bytes[..at]).unwrap();
    assert!(header.contains("format binary_little_endian 1.0"));
    let count = |el: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {el} ")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (nv, nf) = (count("vertex"), count("face"));
    let props: Vec<&str> = header
        .lines()
        .skip_while(|l| !l.starts_with("element face"))
        .filter_map(|l| l.strip_prefix("property "))
        .collect();
    assert_eq!(
        props,
        [
            "list uchar int vertex_indices",
            "float albedo",
            "float sigma",
            "float quality",
            "uchar red",
            "uchar green",
            "uchar blue"
        ]
    );
    let mut p = at + nv * 24;
    let f32_at = |b: &[u8], p: usize| f32::from_le_bytes(b[p..p + 4].try_into().unwrap());
    let mut out = Vec::new();
    for _ in 0..nf {
        assert_eq!(bytes[p], 3);
        p += 13;
        out.push((
            f32_at(bytes, p),
            f32_at(bytes, p + 4),
            f32_at(bytes, p + 8),
            [bytes[p + 12], bytes[p + 13], bytes[p + 14]],
        ));
        p += 15;
    }
    assert_eq!(p, bytes.len(), "nothing after the last face");
    out
}

#[test]
fn face_ply_carries_albedo_sigma_and_colour() {
    let mesh = mesh();
    let albedo = face_albedo(mesh.face_count());
    let sigma: Vec<f64> = (0..mesh.face_count())
        .map(|f| 0.01 + 0.001 * f as f64)
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("faces.ply");
    write_face_ply(&path, &mesh, &albedo, &sigma).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let back = parse_ply(&bytes, "faces.ply").unwrap();
    assert_eq!(back.vertices(), mesh.vertices());
    assert_eq!(back.faces(), mesh.faces());
    for (k, (a, s, q, rgb)) in ply_faces(&bytes).into_iter().enumerate() {
        assert_eq!(a, albedo[k] as f32);
        assert_eq!(s, sigma[k] as f32);
        assert_eq!(q, s);
        // sRGB grey of the clamped albedo, computed here independently
        let x = albedo[k].clamp(0.0, 1.0);
        let enc = if x <= 0.0031308 {
            12.92 * x
        } else {
            1.055 * x.powf(1.0 / 2.4) - 0.055
        };
        let g = (255.0 * enc).round() as u8;
        assert_eq!(rgb, [g, g, g], "face {k}");
    }

    let e = write_face_ply(&path, &mesh, &albedo[1..], &sigma).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("albedo_per_face") && msg.contains(&mesh.face_count().to_string()));
    let mut bad = sigma.clone();
    bad[7] = f64::NAN;
    let msg = write_face_ply(&path, &mesh, &albedo, &bad)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("sigma_per_face") && msg.contains("face 7"),
        "{msg}"
    );
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

// long: one scenario: write the maps once, read each format back
#[test]
fn texture_maps_read_back_in_every_format() {
    let mesh = mesh();
    let atlas = Atlas::build(&mesh, 2e5).unwrap();
    let n = atlas.texel_count();
    let albedo: Vec<f32> = (0..n)
        .map(|t| ((t * 7919) % 1000) as f32 / 900.0 - 0.05)
        .collect();
    let sigma: Vec<f32> = (0..n)
        .map(|t| 0.001 + ((t * 31) % 97) as f32 * 0.003)
        .collect();
    let seen: Vec<bool> = (0..n).map(|t| t % 3 != 0).collect();
    let dir = tempfile::tempdir().unwrap();
    let maps = TextureMaps {
        albedo: &albedo,
        sigma: &sigma,
        seen: &seen,
    };
    let written = write_texture_maps(&dir.path().join("out"), "tex", &atlas, maps).unwrap();
    for p in &written {
        assert!(p.is_file(), "{p:?}");
    }
    let d = dir.path().join("out");
    let (w, h) = (atlas.width() as usize, atlas.height() as usize);

    assert_eq!(
        read_exr_f32(d.join("tex_albedo.exr")).unwrap(),
        (w, h, albedo.clone())
    );
    assert_eq!(
        read_exr_f32(d.join("tex_sigma.exr")).unwrap(),
        (w, h, sigma.clone())
    );

    let png = read_png(d.join("tex_albedo.png")).unwrap();
    assert_eq!(
        (png.bit_depth, png.channels, png.width, png.height),
        (16, 1, w, h)
    );
    for (t, &s) in png.samples.iter().enumerate() {
        let want = albedo[t].clamp(0.0, 1.0) as f64;
        assert!(
            (s as f64 / 65535.0 - want).abs() <= 0.5 / 65535.0 + 1e-7,
            "texel {t}"
        );
    }

    // sigma PNG: the scale from the JSON side file and from the PNG's text
    let meta = json(&d.join("tex_sigma.json"));
    let scale = meta["scale"].as_f64().unwrap();
    assert_eq!(meta["file"], "tex_sigma.png");
    let max = sigma.iter().fold(0.0f32, |m, &s| m.max(s)) as f64;
    assert!(
        scale >= max && scale < 1.01 * max,
        "{scale} for a maximum of {max}"
    );
    let raw = std::fs::read(d.join("tex_sigma.png")).unwrap();
    let key = format!("{SIGMA_SCALE_KEY}\0");
    let at = raw
        .windows(key.len())
        .position(|x| x == key.as_bytes())
        .expect("text chunk");
    // a tEXt chunk: length (4 bytes, big endian), "tEXt", key NUL value, CRC
    assert_eq!(&raw[at - 4..at], b"tEXt");
    let len = u32::from_be_bytes(raw[at - 8..at - 4].try_into().unwrap()) as usize;
    let text = std::str::from_utf8(&raw[at + key.len()..at + len]).unwrap();
    assert_eq!(text.parse::<f64>().unwrap(), scale);
    let png = read_png(d.join("tex_sigma.png")).unwrap();
    assert_eq!(png.bit_depth, 16);
    for (t, &s) in png.samples.iter().enumerate() {
        let back = s as f64 / 65535.0 * scale;
        assert!(
            (back - sigma[t] as f64).abs() <= 0.5 * scale / 65535.0 + 1e-7,
            "texel {t}"
        );
    }

    // NumPy arrays
    assert_eq!(
        read_npy::<f32>(d.join("tex_albedo.npy")).unwrap(),
        (w, h, albedo.clone())
    );
    assert_eq!(
        read_npy::<f32>(d.join("tex_sigma.npy")).unwrap(),
        (w, h, sigma.clone())
    );
    let (_, _, s) = read_npy::<u8>(d.join("tex_seen.npy")).unwrap();
    assert!(s.iter().zip(&seen).all(|(&a, &b)| (a == 1) == b));
    let (_, _, owner) = read_npy::<i32>(d.join("tex_texel_face.npy")).unwrap();
    for (t, &o) in owner.iter().enumerate() {
        assert_eq!(o, atlas.owner(t).map_or(-1, |f| f as i32));
    }
    let (cols, rows, uv) = read_npy::<f32>(d.join("tex_face_uv.npy")).unwrap();
    assert_eq!((cols, rows), (6, mesh.face_count()));
    for f in 0..mesh.face_count() {
        let want = atlas.uv_normalized(f);
        for c in 0..3 {
            assert_eq!(uv[6 * f + 2 * c], want[c][0] as f32);
            assert_eq!(uv[6 * f + 2 * c + 1], want[c][1] as f32);
        }
    }

    // bad input is named
    let short = TextureMaps {
        albedo: &[0.0; 3],
        ..maps
    };
    let msg = write_texture_maps(&d, "tex", &atlas, short)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("albedo") && msg.contains(&n.to_string()),
        "{msg}"
    );
    for stem in ["", "a/b", "with space"] {
        assert!(write_texture_maps(&d, stem, &atlas, maps)
            .unwrap_err()
            .to_string()
            .contains("stem"));
    }
}

#[test]
fn a_fusion_with_no_view_writes_the_prior_everywhere() {
    let mesh = mesh();
    let atlas = std::sync::Arc::new(Atlas::build(&mesh, 2e5).unwrap());
    let fusion = crate::estimate::atlas::TexelFusion::new(atlas.clone());
    let n = mesh.face_count();
    let dir = tempfile::tempdir().unwrap();
    let files = write_fusion_outputs(
        dir.path(),
        "prior",
        &mesh,
        &fusion,
        &vec![0.5; n],
        &vec![1.0 / 12f64.sqrt(); n],
    )
    .unwrap();
    assert_eq!(files.len(), 13);
    assert!(files.iter().all(|p| p.is_file()));
    let png = read_png(dir.path().join("prior_albedo.png")).unwrap();
    for (t, &s) in png.samples.iter().enumerate() {
        let want = if atlas.source(t).is_some() { 32768 } else { 0 };
        assert_eq!(s, want, "texel {t}");
    }
    let (_, _, seen) = read_npy::<u8>(dir.path().join("prior_seen.npy")).unwrap();
    assert!(seen.iter().all(|&s| s == 0));
}
