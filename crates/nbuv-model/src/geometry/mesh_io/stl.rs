//! STL, binary and ASCII. Vertices with bit-identical coordinates are merged
//! so that faces share them.
//!
//! Binary files are read and written with `stl_io`. ASCII files keep the
//! reader below: `stl_io`'s ASCII reader gives no line numbers in its errors,
//! is case-sensitive (exporters write `FACET NORMAL`), reads one solid, one
//! triangle per facet and f32 coordinates; ours reads several solids,
//! polygons (fanned), f64, any case, and names the line of every error
//! (the comparison, case by case, is in docs/performance.md, "Crate swaps").

use super::{build_mesh, fan, unrepresentable};
use crate::geometry::mesh::{Mesh, MeshError};
use crate::math::Vec3;
use std::collections::HashMap;
use std::io::Write;

/// Merges bit-identical vertices.
#[derive(Default)]
struct Welder {
    vertices: Vec<Vec3>,
    index: HashMap<[u64; 3], i64>,
}

impl Welder {
    fn add(&mut self, v: Vec3) -> i64 {
        let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
        let next = self.vertices.len() as i64;
        *self.index.entry(key).or_insert_with(|| {
            self.vertices.push(v);
            next
        })
    }
}

/// Parse an STL file, binary or ASCII.
///
/// The file is binary if its size is exactly `84 + 50 * count`, where
/// `count` is the little-endian u32 at byte 80, even if it starts with
/// "solid" (as some binary exporters write); otherwise it must be ASCII
/// (`solid ... facet normal ... outer loop vertex ... endloop endfacet
/// endsolid`, keywords case-insensitive; several solids may follow each
/// other). Facet normals are ignored: the face orientation comes from the
/// vertex order. Vertices with bit-identical coordinates are merged.
pub fn parse_stl(bytes: &[u8], source_name: &str) -> Result<Mesh, MeshError> {
    let len = bytes.len() as u64;
    let declared = bytes
        .get(80..84)
        .and_then(|b| <[u8; 4]>::try_from(b).ok())
        .map(u32::from_le_bytes);
    let expected = declared.map(|c| 84 + 50 * u64::from(c));
    if expected == Some(len) {
        return parse_binary(bytes, source_name);
    }
    if starts_with_solid(bytes) {
        return parse_ascii(&String::from_utf8_lossy(bytes), source_name).map_err(|e| match (e, declared, expected) {
            (MeshError::Parse { source_name, line, message }, Some(count), Some(expected)) => MeshError::Parse {
                source_name,
                line,
                message: format!(
                    "{message} (the file starts with \"solid\" but is not valid ASCII STL; as binary STL its header declares {count} triangles, i.e. {expected} bytes, but the file has {len} bytes)"
                ),
            },
            (e, _, _) => e,
        });
    }
    let message = match (declared, expected) {
        (Some(count), Some(expected)) => format!(
            "binary STL size mismatch: the header declares {count} triangles, which needs {expected} bytes, but the file has {len} bytes (truncated or not an STL file)"
        ),
        _ => format!(
            "not an STL file: {len} bytes is shorter than a binary STL header (84 bytes) and it does not start with \"solid\""
        ),
    };
    Err(MeshError::Binary {
        source_name: source_name.to_string(),
        offset: if declared.is_some() { 80 } else { 0 },
        message,
    })
}

fn starts_with_solid(bytes: &[u8]) -> bool {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    let rest = &bytes[start..];
    rest.len() >= 5
        && rest[..5].eq_ignore_ascii_case(b"solid")
        && rest.get(5).is_none_or(|b| b.is_ascii_whitespace())
}

/// A binary STL whose size has been checked against its triangle count,
/// read with `stl_io` (which merges bit-identical vertices in the order of
/// first use, as the ASCII reader below does).
///
/// `stl_io` takes a file whose first line starts with "solid " for ASCII;
/// binary exporters often write "solid" in the 80-byte header, so for those
/// it reads a copy whose header is blanked (the size check in [`parse_stl`]
/// has already decided the file is binary; the copy costs one `memcpy` of the
/// file).
fn parse_binary(bytes: &[u8], source_name: &str) -> Result<Mesh, MeshError> {
    let blanked;
    let data = if bytes.starts_with(b"solid") {
        let mut copy = bytes.to_vec();
        copy[..80].fill(0);
        blanked = copy;
        &blanked[..]
    } else {
        bytes
    };
    let indexed =
        stl_io::read_stl(&mut std::io::Cursor::new(data)).map_err(|e| MeshError::Binary {
            source_name: source_name.to_string(),
            offset: 84,
            message: format!("cannot read the binary STL body: {e}"),
        })?;
    let mut faces = Vec::with_capacity(indexed.faces.len());
    for (t, f) in indexed.faces.iter().enumerate() {
        for (k, &i) in f.vertices.iter().enumerate() {
            let v = indexed.vertices[i].0;
            if !v.iter().all(|c| c.is_finite()) {
                return Err(MeshError::Binary {
                    source_name: source_name.to_string(),
                    offset: 84 + 50 * t + 12 + 12 * k,
                    message: format!(
                        "facet {t} vertex {k} is not finite ({}, {}, {})",
                        v[0], v[1], v[2]
                    ),
                });
            }
        }
        faces.push(f.vertices.map(|i| i as i64));
    }
    let vertices = indexed
        .vertices
        .iter()
        .map(|v| Vec3::new(v.0[0].into(), v.0[1].into(), v.0[2].into()))
        .collect();
    build_mesh(vertices, faces, source_name, |t| {
        format!("facet {t}, byte {}", 84 + 50 * t)
    })
}

/// Whitespace-separated tokens with their line numbers.
struct Tokens<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitWhitespace<'a>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.current.next() {
                return Some(t);
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            self.current = l.split_whitespace();
        }
    }

    /// Drop the rest of the current line (a solid's name).
    fn skip_line(&mut self) {
        self.current = "".split_whitespace();
    }
}

// long: the ASCII STL grammar in one place, kept over stl_io's (no line numbers, one solid, case-sensitive: docs/performance.md)
fn parse_ascii(text: &str, source_name: &str) -> Result<Mesh, MeshError> {
    let mut toks = Tokens {
        lines: text.lines().enumerate(),
        current: "".split_whitespace(),
        line: 0,
    };
    let err = |line: usize, message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    fn is(tok: &str, kw: &str) -> bool {
        tok.eq_ignore_ascii_case(kw)
    }
    fn expect(toks: &mut Tokens, kw: &str) -> Result<(), String> {
        match toks.next() {
            Some(t) if is(t, kw) => Ok(()),
            Some(t) => Err(format!("expected {kw:?}, found {t:?}")),
            None => Err(format!("unexpected end of file, expected {kw:?}")),
        }
    }
    fn number(toks: &mut Tokens, what: &str) -> Result<f64, String> {
        match toks.next() {
            Some(t) => t
                .parse()
                .map_err(|_| format!("{what}: {t:?} is not a number")),
            None => Err(format!("unexpected end of file in {what}")),
        }
    }

    let mut welder = Welder::default();
    let mut faces = Vec::new();
    let mut lines = Vec::new();
    let mut polygon = Vec::new();
    expect(&mut toks, "solid").map_err(|m| err(toks.line, m))?;
    toks.skip_line();
    let mut facet = 0usize;
    loop {
        let Some(tok) = toks.next() else {
            return Err(err(
                toks.line,
                "unexpected end of file: missing \"endsolid\" (truncated?)".to_string(),
            ));
        };
        if is(tok, "endsolid") {
            toks.skip_line();
            match toks.next() {
                None => break,
                Some(t) if is(t, "solid") => {
                    toks.skip_line();
                    continue;
                }
                Some(t) => {
                    return Err(err(toks.line, format!("expected \"solid\" or the end of the file after \"endsolid\", found {t:?}")));
                }
            }
        }
        if !is(tok, "facet") {
            return Err(err(
                toks.line,
                format!("expected \"facet\" or \"endsolid\", found {tok:?}"),
            ));
        }
        let facet_line = toks.line;
        let mut body = || -> Result<(), String> {
            expect(&mut toks, "normal")?;
            for _ in 0..3 {
                number(&mut toks, "facet normal")?;
            }
            expect(&mut toks, "outer")?;
            expect(&mut toks, "loop")?;
            polygon.clear();
            loop {
                match toks.next() {
                    Some(t) if is(t, "vertex") => {
                        let mut xyz = [0.0; 3];
                        for c in &mut xyz {
                            *c = number(&mut toks, "vertex")?;
                        }
                        let v = Vec3::from_array(xyz);
                        if !v.is_finite() {
                            return Err(format!(
                                "vertex ({}, {}, {}) is not finite",
                                v.x, v.y, v.z
                            ));
                        }
                        polygon.push(welder.add(v));
                    }
                    Some(t) if is(t, "endloop") => break,
                    Some(t) => {
                        return Err(format!("expected \"vertex\" or \"endloop\", found {t:?}"))
                    }
                    None => {
                        return Err("unexpected end of file in a facet (truncated?)".to_string())
                    }
                }
            }
            if polygon.len() < 3 {
                return Err(format!(
                    "facet {facet} has {} vertices, at least 3 are needed",
                    polygon.len()
                ));
            }
            expect(&mut toks, "endfacet")
        };
        body().map_err(|m| err(toks.line, m))?;
        fan(&polygon, &mut faces, &mut lines, facet_line);
        facet += 1;
    }
    build_mesh(welder.vertices, faces, source_name, |t| {
        format!("line {}", lines[t])
    })
}

/// Write a binary STL with `stl_io`: an 80-byte header (zeros), the
/// triangle count and one 50-byte record (normal, three vertices, zero
/// attribute) per triangle. Coordinates are rounded to f32; vertices that
/// overflow f32, or more than 2^32 - 1 triangles, are an error (checked
/// before anything is written).
pub fn write_stl_binary<W: Write>(mesh: &Mesh, mut w: W) -> std::io::Result<()> {
    if u32::try_from(mesh.face_count()).is_err() {
        return Err(unrepresentable(format!(
            "{} triangles exceed the binary STL limit of 2^32 - 1",
            mesh.face_count()
        )));
    }
    let f32s = |v: Vec3| v.to_array().map(|c| c as f32);
    for f in 0..mesh.face_count() {
        for (k, v) in mesh.triangle(f).iter().enumerate() {
            if let Some(c) = v.to_array().into_iter().find(|&c| !(c as f32).is_finite()) {
                return Err(unrepresentable(format!(
                    "face {f} vertex {k} coordinate {c} does not fit in an STL f32"
                )));
            }
        }
    }
    let triangles = (0..mesh.face_count()).map(|f| {
        let [a, b, c] = mesh.triangle(f);
        stl_io::Triangle {
            normal: stl_io::Normal::new(f32s(mesh.normals()[f])),
            vertices: [a, b, c].map(|v| stl_io::Vertex::new(f32s(v))),
        }
    });
    stl_io::write_stl(&mut w, triangles)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// The tetrahedron of the shared sample mesh, in the style of common
    /// exporters.
    pub(in crate::geometry::mesh_io) const ASCII_STL: &str = "solid tetra
  facet normal 0.000000e+00 0.000000e+00 -1.000000e+00
    outer loop
      vertex 0.000000e+00 0.000000e+00 0.000000e+00
      vertex 0.000000e+00 1.500000e+00 0.000000e+00
      vertex 1.250000e+00 0.000000e+00 0.000000e+00
    endloop
  endfacet
  facet normal 0 -1 0
    outer loop
      vertex 0 0 0
      vertex 1.25 0 0
      vertex 0 0 -0.75
    endloop
  endfacet
  facet normal -1 0 0
    outer loop
      vertex 0 0 0
      vertex 0 0 -0.75
      vertex 0 1.5 0
    endloop
  endfacet
  facet normal 0.4 0.3 -0.6
    outer loop
      vertex 0 1.5 0
      vertex 0 0 -0.75
      vertex 1.25 0 0
    endloop
  endfacet
endsolid tetra
";

    const TETRA_FACES: [[u32; 3]; 4] = [[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]];

    fn tetra_vertices() -> Vec<Vec3> {
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.5, 0.0),
            Vec3::new(1.25, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -0.75),
        ]
    }

    #[test]
    fn ascii_stl_merges_vertices() {
        let m = parse_stl(ASCII_STL.as_bytes(), "t.stl").unwrap();
        assert_eq!(m.vertices(), tetra_vertices().as_slice());
        assert_eq!(m.faces(), &TETRA_FACES);
        // Upper case, CRLF, two solids, a nameless endsolid.
        let text = ASCII_STL
            .replace("endsolid tetra\n", "endsolid\nsolid second\n")
            .to_uppercase()
            .replace('\n', "\r\n")
            + "FACET NORMAL 0 0 1\r\nOUTER LOOP\r\nVERTEX 5 5 5\r\nVERTEX 6 5 5\r\nVERTEX 0 1.5 0\r\nENDLOOP\r\nENDFACET\r\nENDSOLID second\r\n";
        let m = parse_stl(text.as_bytes(), "u.stl").unwrap();
        assert_eq!(m.vertices().len(), 6);
        assert_eq!(m.faces()[4], [4, 5, 1]);
    }

    /// A binary STL built by hand; the header starts with "solid" as some
    /// exporters write it.
    fn binary_tetra() -> Vec<u8> {
        let mut b = Vec::new();
        let mut header = [b' '; 80];
        header[..21].copy_from_slice(b"solid exported binary");
        b.extend_from_slice(&header);
        b.extend_from_slice(&4u32.to_le_bytes());
        let v = tetra_vertices();
        for f in TETRA_FACES {
            for _ in 0..3 {
                b.extend_from_slice(&0f32.to_le_bytes());
            }
            for i in f {
                for c in v[i as usize].to_array() {
                    b.extend_from_slice(&(c as f32).to_le_bytes());
                }
            }
            b.extend_from_slice(&0x1234u16.to_le_bytes());
        }
        b
    }

    #[test]
    fn binary_stl_starting_with_solid() {
        let b = binary_tetra();
        assert_eq!(b.len(), 84 + 4 * 50);
        let m = parse_stl(&b, "b.stl").unwrap();
        assert_eq!(m.vertices(), tetra_vertices().as_slice());
        assert_eq!(m.faces(), &TETRA_FACES);
    }

    #[test]
    fn binary_size_mismatch_is_reported() {
        let mut b = binary_tetra();
        b[..5].copy_from_slice(b"SOLXD");
        let e = parse_stl(&b[..b.len() - 7], "cut.stl").unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, MeshError::Binary { offset: 80, .. }));
        assert!(
            msg.starts_with("cut.stl: byte 80: binary STL size mismatch"),
            "{msg}"
        );
        assert!(
            msg.contains("4 triangles") && msg.contains("284 bytes") && msg.contains("277 bytes"),
            "{msg}"
        );

        // Starting with "solid", the ASCII attempt fails and the message
        // also explains the binary reading.
        let b = binary_tetra();
        let e = parse_stl(&b[..b.len() - 1], "cut2.stl").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("cut2.stl:"), "{msg}");
        assert!(
            msg.contains("declares 4 triangles") && msg.contains("283 bytes"),
            "{msg}"
        );

        let e = parse_stl(b"abc", "tiny.stl").unwrap_err().to_string();
        assert!(
            e.contains("tiny.stl") && e.contains("not an STL file"),
            "{e}"
        );
    }

    #[test]
    fn binary_nan_and_degenerate_facets_are_located() {
        let mut b = binary_tetra();
        // Facet 2, vertex 1, y.
        let o = 84 + 2 * 50 + 12 + 12 + 4;
        b[o..o + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = parse_stl(&b, "nan.stl").unwrap_err();
        assert!(
            matches!(&e, MeshError::Binary { offset, .. } if *offset == 84 + 100 + 24),
            "{e}"
        );
        assert!(
            e.to_string().contains("facet 2 vertex 1 is not finite"),
            "{e}"
        );

        let mut b = binary_tetra();
        // Make facet 3's last vertex equal its first.
        let first = 84 + 3 * 50 + 12;
        let rec: Vec<u8> = b[first..first + 12].to_vec();
        b[first + 24..first + 36].copy_from_slice(&rec);
        let e = parse_stl(&b, "deg.stl").unwrap_err();
        assert!(
            matches!(e.root(), MeshError::DegenerateFace { face: 3, .. }),
            "{e}"
        );
        assert!(e.to_string().ends_with("(at facet 3, byte 234)"), "{e}");
    }

    fn ascii_err(text: &str) -> (usize, String) {
        match parse_stl(text.as_bytes(), "bad.stl").unwrap_err() {
            e @ MeshError::Parse { line, .. } => {
                let msg = e.to_string();
                assert!(msg.starts_with(&format!("bad.stl:{line}: ")), "{msg}");
                (line, msg)
            }
            e => panic!("expected a parse error, got {e}"),
        }
    }

    #[test]
    fn ascii_errors_name_the_line() {
        let (line, msg) = ascii_err(&ASCII_STL.replace(
            "vertex 1.25 0 0\n      vertex 0 0 -0.75",
            "vertex 1.25 0 0\n      vertex 0 zero -0.75",
        ));
        assert_eq!(line, 13);
        assert!(msg.contains("\"zero\""), "{msg}");
        let (line, msg) = ascii_err(&ASCII_STL.replace("endsolid tetra\n", ""));
        assert_eq!(line, 29);
        assert!(msg.contains("endsolid"), "{msg}");
        // Cut inside line 7 (its indentation only).
        let (line, msg) = ascii_err(&ASCII_STL[..ASCII_STL.find("endloop").unwrap()]);
        assert_eq!(line, 7);
        assert!(msg.contains("truncated"), "{msg}");
        let (line, msg) =
            ascii_err(&ASCII_STL.replace("0 -1 0\n    outer loop", "0 -1 0\n    outer lop"));
        assert_eq!(line, 10);
        assert!(msg.contains("\"lop\""), "{msg}");
        let (line, msg) = ascii_err(&ASCII_STL.replace(
            "    endloop\n  endfacet\nendsolid",
            "      vertex 1 1\n    endloop\n  endfacet\nendsolid",
        ));
        assert_eq!(line, 29);
        assert!(msg.contains("\"endloop\" is not a number"), "{msg}");
        let (line, msg) = ascii_err("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n");
        assert_eq!(line, 6);
        assert!(msg.contains("2 vertices"), "{msg}");
        // Degenerate facet: the repeated vertex is merged, reported with the line.
        let e = parse_stl(
            ASCII_STL
                .replace(
                    "vertex 1.25 0 0\n      vertex 0 0 -0.75",
                    "vertex 1.25 0 0\n      vertex 0 0 0",
                )
                .as_bytes(),
            "deg.stl",
        )
        .unwrap_err();
        assert!(
            matches!(e.root(), MeshError::DegenerateFace { face: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().ends_with("(at line 9)"), "{e}");
    }
}
