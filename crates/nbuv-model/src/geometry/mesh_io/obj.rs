//! Wavefront OBJ: `v` and `f` statements; everything else is ignored.

use super::{build_mesh, fan, FaceUvs};
use crate::geometry::mesh::{Mesh, MeshError};
use crate::math::Vec3;
use std::io::Write;

/// Parse an OBJ file's text.
///
/// Reads `v x y z [w]` (up to four further numbers, such as `w` or vertex
/// colours, are accepted and ignored) and `f` with `i`, `i/t`, `i//n` or
/// `i/t/n` references, 1-based or negative (relative to the vertices defined
/// so far). Polygons are fan-triangulated. Comments (`#` to the end of the
/// line), blank lines and all other statements (`vt`, `vn`, `o`, `g`, `s`,
/// `usemtl`, `mtllib`, `l`, ...) are ignored. Errors give the 1-based line.
pub fn parse_obj(text: &str, source_name: &str) -> Result<Mesh, MeshError> {
    parse_obj_with_uvs(text, source_name).map(|(m, _)| m)
}

/// [`parse_obj`], also keeping the texture coordinates: `vt u [v [w]]`
/// statements and the `t` of `i/t` and `i/t/n` face references. The UVs
/// come back per triangle corner ([`FaceUvs`]) when every face corner has
/// one, `None` when none or only some do.
// long: one pass over the OBJ's lines, one short arm per statement (v, vt, f, the ignored ones), sharing the line-numbered error
pub fn parse_obj_with_uvs(
    text: &str,
    source_name: &str,
) -> Result<(Mesh, Option<FaceUvs>), MeshError> {
    let err = |line: usize, message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut tex: Vec<[f64; 2]> = Vec::new();
    let mut faces: Vec<[i64; 3]> = Vec::new();
    let mut face_tex: Vec<[i64; 3]> = Vec::new();
    // Line of each triangle, for error messages.
    let mut lines: Vec<usize> = Vec::new();
    let mut scratch: Vec<usize> = Vec::new();
    let mut polygon: Vec<i64> = Vec::new();
    let mut polygon_tex: Vec<i64> = Vec::new();
    let mut all_textured = true;

    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" => vertices.push(parse_vertex(tokens).map_err(|m| err(line, m))?),
            "vt" => tex.push(parse_uv(tokens).map_err(|m| err(line, m))?),
            "f" => {
                polygon.clear();
                polygon_tex.clear();
                for tok in tokens {
                    let (v, t) =
                        parse_ref(tok, vertices.len(), tex.len()).map_err(|m| err(line, m))?;
                    polygon.push(v);
                    match t {
                        Some(t) => polygon_tex.push(t),
                        None => all_textured = false,
                    }
                }
                if polygon.len() < 3 {
                    return Err(err(
                        line,
                        format!("a face needs at least 3 vertices, found {}", polygon.len()),
                    ));
                }
                fan(&polygon, &mut faces, &mut lines, line);
                if polygon_tex.len() == polygon.len() {
                    fan(&polygon_tex, &mut face_tex, &mut scratch, line);
                }
            }
            _ => {}
        }
    }
    // Positive indices may refer to vertices defined later, so check the
    // range only now, reporting the face's line and the index as written.
    let n = vertices.len() as i64;
    for (face, &line) in faces.iter().zip(&lines) {
        if let Some(&bad) = face.iter().find(|&&idx| idx >= n) {
            return Err(err(
                line,
                format!(
                    "vertex index {} is out of range: the file has {n} vertices",
                    bad + 1
                ),
            ));
        }
    }
    let uvs = if all_textured && !faces.is_empty() {
        let nt = tex.len() as i64;
        let mut out = Vec::with_capacity(face_tex.len());
        for (corners, &line) in face_tex.iter().zip(&lines) {
            if let Some(&bad) = corners.iter().find(|&&t| t >= nt) {
                return Err(err(
                    line,
                    format!(
                        "texture coordinate index {} is out of range: the file has {nt} vt lines",
                        bad + 1
                    ),
                ));
            }
            out.push(corners.map(|t| tex[t as usize]));
        }
        Some(out)
    } else {
        None
    };
    let mesh = build_mesh(vertices, faces, source_name, |t| {
        format!("line {}", lines[t])
    })?;
    Ok((mesh, uvs))
}

/// The numbers of a `v` statement: x y z and at most 4 more.
fn parse_vertex<'a>(tokens: impl Iterator<Item = &'a str>) -> Result<Vec3, String> {
    let mut xyz = [0.0; 3];
    let mut n = 0;
    for tok in tokens {
        let value: f64 = tok
            .parse()
            .map_err(|_| format!("vertex coordinate {tok:?} is not a number"))?;
        if n < 3 {
            if !value.is_finite() {
                return Err(format!("vertex coordinate {tok:?} is not finite"));
            }
            xyz[n] = value;
        }
        n += 1;
    }
    if !(3..=7).contains(&n) {
        return Err(format!(
            "a vertex needs x y z (and at most 4 more numbers), found {n} numbers"
        ));
    }
    Ok(Vec3::from_array(xyz))
}

/// The numbers of a `vt` statement: u [v [w]] (v defaults to 0).
fn parse_uv<'a>(tokens: impl Iterator<Item = &'a str>) -> Result<[f64; 2], String> {
    let mut uv = [0.0; 2];
    let mut n = 0;
    for tok in tokens {
        let value: f64 = tok
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("texture coordinate {tok:?} is not a finite number"))?;
        if n < 2 {
            uv[n] = value;
        }
        n += 1;
    }
    if !(1..=3).contains(&n) {
        return Err(format!(
            "a texture coordinate needs u [v [w]], found {n} numbers"
        ));
    }
    Ok(uv)
}

/// One face vertex reference `i`, `i/t`, `i//n` or `i/t/n`, returned as a
/// 0-based vertex index (which may still exceed the vertex count) and the
/// 0-based texture coordinate index if there is one.
fn parse_ref(tok: &str, defined: usize, defined_tex: usize) -> Result<(i64, Option<i64>), String> {
    let mut parts = tok.split('/');
    let first = parts.next().unwrap_or("");
    let mut rest = 0;
    let mut tex = None;
    for p in parts {
        rest += 1;
        if rest > 2 || (!p.is_empty() && p.parse::<i64>().is_err()) {
            return Err(format!(
                "face vertex {tok:?} is not of the form i, i/t, i//n or i/t/n"
            ));
        }
        if rest == 1 && !p.is_empty() {
            tex = Some(p);
        }
    }
    let idx: i64 = first
        .parse()
        .map_err(|_| format!("face vertex index {first:?} (in {tok:?}) is not an integer"))?;
    let v = resolve_index(idx, defined, tok, "vertex")?;
    let t = match tex {
        None => None,
        Some(t) => Some(resolve_index(
            t.parse().unwrap_or(0),
            defined_tex,
            tok,
            "texture coordinate",
        )?),
    };
    Ok((v, t))
}

/// A 1-based or negative (relative) OBJ index as a 0-based one.
fn resolve_index(idx: i64, defined: usize, tok: &str, what: &str) -> Result<i64, String> {
    match idx {
        0 => Err(format!(
            "face {what} index 0 (in {tok:?}) is invalid: OBJ indices start at 1"
        )),
        i if i > 0 => Ok(i - 1),
        i => {
            let resolved = defined as i64 + i;
            if resolved < 0 {
                Err(format!(
                    "relative face {what} index {i} refers before the first one ({defined} defined so far)"
                ))
            } else {
                Ok(resolved)
            }
        }
    }
}

/// Write `v` and `f` statements (1-based indices). Coordinates are written
/// with Rust's shortest round-trip formatting, so they read back exactly.
pub fn write_obj<W: Write>(mesh: &Mesh, w: W) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(w);
    writeln!(
        w,
        "# nbuv mesh: {} vertices, {} triangles",
        mesh.vertices().len(),
        mesh.face_count()
    )?;
    for v in mesh.vertices() {
        writeln!(w, "v {} {} {}", v.x, v.y, v.z)?;
    }
    for f in mesh.faces() {
        writeln!(
            w,
            "f {} {} {}",
            u64::from(f[0]) + 1,
            u64::from(f[1]) + 1,
            u64::from(f[2]) + 1
        )?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_negative_indices_and_slashes() {
        let text = "\
# exported by some tool
mtllib scene.mtl
o thing
v 0 0 0
v 1 0 0 1.0
v 1 1 0
v 0 1 0   # trailing comment
vt 0 0
vt 1 0
vt 1 1
vn 0 0 1

g quad
usemtl stone
s off
f 1/1/1 2/2/1 3/3/1 4/1/1
v 0 0 1
v\t1 0 1
v 1 1 1 0.5 0.5 0.5
f -3//1 -2//1 -1//1
f 5/1 6/3 4/2
l 1 2
";
        let m = parse_obj(text, "scene.obj").unwrap();
        assert_eq!(m.vertices().len(), 7);
        assert_eq!(m.vertices()[1], Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(m.vertices()[6], Vec3::new(1.0, 1.0, 1.0));
        // Quad 1 2 3 4 -> (0 1 2) (0 2 3); -3 -2 -1 after 7 vertices -> 4 5 6.
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 5, 3]]);
    }

    #[test]
    fn pentagon_is_fanned_and_forward_references_work() {
        let text = "f 1 2 3 4 5\nv 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\n";
        let m = parse_obj(text, "p.obj").unwrap();
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }

    #[test]
    fn crlf_line_endings() {
        let m = parse_obj("v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n", "w.obj").unwrap();
        assert_eq!(m.faces(), &[[0, 1, 2]]);
    }

    fn parse_err(text: &str) -> (usize, String) {
        match parse_obj(text, "bad.obj").unwrap_err() {
            e @ MeshError::Parse { line, .. } => {
                let msg = e.to_string();
                assert!(msg.starts_with(&format!("bad.obj:{line}: ")), "{msg}");
                (line, msg)
            }
            e => panic!("expected a parse error, got {e}"),
        }
    }

    #[test]
    fn errors_name_the_line() {
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        let (line, msg) = parse_err(&format!("{tri}f 1 2 0\n"));
        assert_eq!(line, 4);
        assert!(msg.contains("index 0"), "{msg}");

        let (line, msg) = parse_err("v 0 0 0\n# c\nv 1 zero 0\n");
        assert_eq!(line, 3);
        assert!(msg.contains("\"zero\""), "{msg}");

        let (line, msg) = parse_err("v 0 0\n");
        assert_eq!(line, 1);
        assert!(msg.contains("found 2 numbers"), "{msg}");

        let (line, msg) = parse_err("v 0 nan 0\n");
        assert_eq!(line, 1);
        assert!(msg.contains("not finite"), "{msg}");

        let (line, msg) = parse_err(&format!("{tri}\nf 1 2\n"));
        assert_eq!(line, 5);
        assert!(msg.contains("at least 3"), "{msg}");

        let (line, msg) = parse_err(&format!("{tri}f 1 2 -4\n"));
        assert_eq!(line, 4);
        assert!(msg.contains("-4"), "{msg}");

        let (line, msg) = parse_err(&format!("{tri}f 1 2 3\nf 1 3 9\n"));
        assert_eq!(line, 5);
        assert!(
            msg.contains("index 9") && msg.contains("3 vertices"),
            "{msg}"
        );

        let (line, msg) = parse_err(&format!("{tri}f 1/2/3/4 2 3\n"));
        assert_eq!(line, 4);
        assert!(msg.contains("1/2/3/4"), "{msg}");

        let (line, _) = parse_err(&format!("{tri}f 1/x 2 3\n"));
        assert_eq!(line, 4);
        let (line, _) = parse_err(&format!("{tri}f 1.5 2 3\n"));
        assert_eq!(line, 4);
    }

    #[test]
    fn mesh_validation_errors_are_located() {
        // Face on line 5 repeats a vertex: degenerate, reported with the line.
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 2\n";
        let e = parse_obj(text, "deg.obj").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("deg.obj: face 1 is degenerate"), "{msg}");
        assert!(msg.ends_with("(at line 5)"), "{msg}");
        assert!(matches!(
            e.root(),
            MeshError::DegenerateFace { face: 1, .. }
        ));

        let e = parse_obj("# nothing\nv 0 0 0\n", "empty.obj").unwrap_err();
        assert!(matches!(e, MeshError::Empty { .. }));
        assert!(e.to_string().contains("empty.obj"));
    }

    #[test]
    fn texture_coordinates_are_kept_per_corner() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
                    vt 0 0\nvt 0.5 0\nvt 0.5 0.25 0\nvt 0 0.25\n\
                    f 1/1 2/2/1 3/3 4/-1\n";
        let (m, uv) = parse_obj_with_uvs(text, "t.obj").unwrap();
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(
            uv.unwrap(),
            vec![
                [[0.0, 0.0], [0.5, 0.0], [0.5, 0.25]],
                [[0.0, 0.0], [0.5, 0.25], [0.0, 0.25]]
            ]
        );
        // a face without texture coordinates: none for the mesh
        let (_, uv) = parse_obj_with_uvs(&format!("{text}f 1 2 3\n"), "t.obj").unwrap();
        assert!(uv.is_none());
        // an index past the vt lines is an error with its line
        let e = parse_obj_with_uvs(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/7\n",
            "t.obj",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("t.obj:5") && e.contains("texture coordinate index 7"),
            "{e}"
        );
        let e = parse_obj_with_uvs("vt 0 nan\n", "t.obj")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.obj:1") && e.contains("\"nan\""), "{e}");
    }

    #[test]
    fn writer_output_is_plain_obj() {
        let m = Mesh::new(
            vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(0.5, 0.0, 0.0),
                Vec3::new(0.0, 0.25, -1.0),
            ],
            vec![[0, 1, 2]],
            "t",
        )
        .unwrap();
        let mut out = Vec::new();
        write_obj(&m, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let body: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
        assert_eq!(body, ["v 0 0 0", "v 0.5 0 0", "v 0 0.25 -1", "f 1 2 3"]);
    }
}
