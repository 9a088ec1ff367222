//! Tests of the PLY reader: valid files of every flavour and the messages
//! for malformed ones.

use super::*;
use crate::math::Vec3;

/// Typed values for building binary bodies by hand.
#[derive(Clone, Copy)]
enum V {
    I8(i8),
    U8(u8),
    I16(i16),
    U32(u32),
    I32(i32),
    F32(f32),
    F64(f64),
}

fn encode(values: &[V], big: bool) -> Vec<u8> {
    let mut out = Vec::new();
    for &v in values {
        macro_rules! put {
            ($x:expr) => {
                out.extend_from_slice(&if big {
                    $x.to_be_bytes()
                } else {
                    $x.to_le_bytes()
                })
            };
        }
        match v {
            V::I8(x) => put!(x),
            V::U8(x) => put!(x),
            V::I16(x) => put!(x),
            V::U32(x) => put!(x),
            V::I32(x) => put!(x),
            V::F32(x) => put!(x),
            V::F64(x) => put!(x),
        }
    }
    out
}

const BINARY_HEADER: &str = "ply
format FORMAT 1.0
comment hand-made: extra vertex properties, an edge element, a quad
obj_info nothing to see
element vertex 5
property float32 x
property float y
property double z
property uchar red
property uint8 green
property char blue
property list uchar int16 neighbours
property float64 confidence
element edge 2
property int vertex1
property int32 vertex2
property ushort crease
element face 2
property uchar flags
property list uint8 uint32 vertex_index
property list uchar float texcoord
end_header
";

/// Vertices (x y z) and the body values for the hand-made binary file.
fn binary_values() -> Vec<V> {
    use V::*;
    let mut v = vec![];
    let xyz = [
        (0.0f32, 0.0f32, 0.0f64),
        (1.0, 0.0, 0.0),
        (1.0, 1.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.5, 0.5, 1.0),
    ];
    for (i, &(x, y, z)) in xyz.iter().enumerate() {
        v.extend([F32(x), F32(y), F64(z), U8(200), U8(100), I8(-5)]);
        // A list of i as many neighbours.
        v.push(U8(i as u8));
        v.extend((0..i).map(|k| I16(k as i16)));
        v.push(F64(0.25));
    }
    // Edges (two i32 and one u16 each; u16 encoded via two u8).
    v.extend([I32(0), I32(1), U8(0), U8(7)]);
    v.extend([I32(1), I32(2), U8(0), U8(9)]);
    // A quad (fanned into two triangles) and a triangle.
    v.extend([U8(1), U8(4), U32(0), U32(1), U32(2), U32(3)]);
    v.extend([
        U8(6),
        F32(0.0),
        F32(1.0),
        F32(0.5),
        F32(0.5),
        F32(1.0),
        F32(0.0),
    ]);
    v.extend([U8(0), U8(3), U32(0), U32(1), U32(4), U8(0)]);
    v
}

fn binary_sample(big: bool) -> Vec<u8> {
    let format = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = BINARY_HEADER.replace("FORMAT", format).into_bytes();
    b.extend(encode(&binary_values(), big));
    b
}

pub(in crate::geometry::mesh_io) fn big_endian_sample() -> Vec<u8> {
    binary_sample(true)
}

fn check_sample(m: &Mesh) {
    assert_eq!(
        m.vertices(),
        &[
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.5, 0.5, 1.0),
        ]
    );
    assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
}

#[test]
fn binary_both_endiannesses() {
    let le = binary_sample(false);
    let be = binary_sample(true);
    assert_ne!(le, be);
    check_sample(&parse_ply(&le, "le.ply").unwrap());
    check_sample(&parse_ply(&be, "be.ply").unwrap());
    // Reading with the wrong byte order must not silently succeed with
    // the same mesh.
    let mut swapped = BINARY_HEADER
        .replace("FORMAT", "binary_big_endian")
        .into_bytes();
    swapped.extend(encode(&binary_values(), false));
    if let Ok(m) = parse_ply(&swapped, "x.ply") {
        assert_ne!(m.vertices()[1], Vec3::new(1.0, 0.0, 0.0));
    }
}

#[test]
fn binary_with_crlf_header_and_trailing_bytes() {
    let mut b = BINARY_HEADER
        .replace("FORMAT", "binary_little_endian")
        .replace('\n', "\r\n")
        .into_bytes();
    b.extend(encode(&binary_values(), false));
    b.extend_from_slice(b"\n\n");
    check_sample(&parse_ply(&b, "crlf.ply").unwrap());
}

const ASCII_SAMPLE: &str = "ply
format ascii 1.0
comment written by hand
element vertex 5
property double x
property float y
property float z
property uchar red
property uchar green
property uchar blue
element material 1
property list uchar uchar name
property float shininess
element face 2
property list uchar int vertex_indices
property int flags
element edge 1
property int vertex1
property int vertex2
end_header
0 0 0 255 0 0
1.0 0 0 0 255 0

1 1 0 0 0 255
0 1 0 1 2 3
0.5 0.5 1e0 9 9 9
4 115 116 111 110 0.5
4 0 1 2 3 7
3 0 1 4 -1
0 4
";

#[test]
fn ascii_with_extra_properties_and_elements() {
    check_sample(&parse_ply(ASCII_SAMPLE.as_bytes(), "a.ply").unwrap());
    let crlf = ASCII_SAMPLE.replace('\n', "\r\n");
    check_sample(&parse_ply(crlf.as_bytes(), "a.ply").unwrap());
    // vertex_index is accepted as well as vertex_indices.
    let alt = ASCII_SAMPLE.replace("vertex_indices", "vertex_index");
    check_sample(&parse_ply(alt.as_bytes(), "a.ply").unwrap());
}

fn parse_line_err(text: &str) -> (usize, String) {
    match parse_ply(text.as_bytes(), "bad.ply").unwrap_err() {
        e @ MeshError::Parse { line, .. } => {
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("bad.ply:{line}: ")), "{msg}");
            (line, msg)
        }
        e => panic!("expected a parse error, got {e}"),
    }
}

#[test]
fn ascii_errors_name_the_line() {
    // Line 22 is the vertex "1.0 0 0 0 255 0"; break it.
    let (line, msg) =
        parse_line_err(&ASCII_SAMPLE.replace("1.0 0 0 0 255 0", "1.0 zero 0 0 255 0"));
    assert_eq!(line, 22);
    assert!(
        msg.contains("\"zero\"") && msg.contains("property y"),
        "{msg}"
    );

    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("4 0 1 2 3 7", "4 0 1 2 3"));
    assert_eq!(line, 28);
    assert!(msg.contains("before property flags"), "{msg}");

    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("0 1 0 1 2 3", "0 1 0 1 2 3 4"));
    assert_eq!(line, 25);
    assert!(msg.contains("extra value \"4\""), "{msg}");

    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("3 0 1 4 -1", "2 0 1 -1"));
    assert_eq!(line, 29);
    assert!(msg.contains("face 1 has 2 vertices"), "{msg}");

    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("0 4\n", "0 4\n1 2\n"));
    assert_eq!(line, 31);
    assert!(msg.contains("after the last element"), "{msg}");

    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("0.5 0.5 1e0", "0.5 inf 1e0"));
    assert_eq!(line, 26);
    assert!(
        msg.contains("item 4: property y: \"inf\" is not finite"),
        "{msg}"
    );
    // A plain number that overflows f64 is caught by the vertex check.
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("0.5 0.5 1e0", "0.5 1e999 1e0"));
    assert_eq!(line, 26);
    assert!(msg.contains("vertex 4 coordinate y is not finite"), "{msg}");
    // Numbers Rust reads but the PLY grammar does not, and values out of
    // their type's range, are named.
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("0.5 0.5 1e0", "0.5 .5 1e0"));
    assert_eq!(line, 26);
    assert!(msg.contains("property y: \".5\" is not a plain"), "{msg}");
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("1 1 0 0 0 255", "1 1 0 0 0 256"));
    assert_eq!(line, 24);
    assert!(
        msg.contains("property blue: \"256\" does not fit in a uchar"),
        "{msg}"
    );

    // Truncated body: the file ends inside the face element.
    let cut = &ASCII_SAMPLE[..ASCII_SAMPLE.find("3 0 1 4").unwrap()];
    let (_, msg) = parse_line_err(cut);
    assert!(
        msg.contains("truncated") && msg.contains("\"face\""),
        "{msg}"
    );
}

#[test]
fn header_errors_name_the_line() {
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("property float y", "property real y"));
    assert_eq!(line, 6);
    assert!(msg.contains("\"real\""), "{msg}");
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("ascii 1.0", "ascii 2.0"));
    assert_eq!(line, 2);
    assert!(msg.contains("version"), "{msg}");
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("format ascii", "format utf8"));
    assert_eq!(line, 2);
    assert!(msg.contains("utf8"), "{msg}");
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("property float z", "property float w"));
    assert_eq!(line, 4);
    assert!(msg.contains("no property z"), "{msg}");
    let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("vertex_indices", "corners"));
    assert_eq!(line, 14);
    assert!(msg.contains("vertex_indices"), "{msg}");
    let (line, _) =
        parse_line_err(&ASCII_SAMPLE.replace("list uchar int vertex", "list float int vertex"));
    assert_eq!(line, 15);
    let (line, msg) = parse_line_err(&ASCII_SAMPLE[..ASCII_SAMPLE.find("end_header").unwrap()]);
    assert_eq!(line, 20);
    assert!(msg.contains("no end_header"), "{msg}");
    let (line, msg) = parse_line_err("PLY\nformat ascii 1.0\nend_header\n");
    assert_eq!(line, 1);
    assert!(msg.contains("not a PLY file"), "{msg}");
    let (line, msg) = parse_line_err("ply\nelement vertex 0\nend_header\n");
    assert_eq!(line, 3);
    assert!(msg.contains("no format"), "{msg}");
}

#[test]
fn validation_errors_are_located() {
    // Face on line 29 refers to vertex 9 of 5.
    let e = parse_ply(
        ASCII_SAMPLE.replace("3 0 1 4 -1", "3 0 1 9 -1").as_bytes(),
        "r.ply",
    )
    .unwrap_err();
    assert!(
        matches!(
            e.root(),
            MeshError::IndexOutOfRange {
                face: 2,
                index: 9,
                ..
            }
        ),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.starts_with("r.ply: face 2 refers to vertex 9") && msg.ends_with("(at line 29)"),
        "{msg}"
    );

    // Binary: the quad's fan refers to a missing vertex 7.
    let mut vals = binary_values();
    let quad = vals.len() - 6 - 7 - 1;
    assert!(matches!(vals[quad], V::U32(3)));
    vals[quad] = V::U32(7);
    let mut b = BINARY_HEADER
        .replace("FORMAT", "binary_little_endian")
        .into_bytes();
    b.extend(encode(&vals, false));
    let e = parse_ply(&b, "q.ply").unwrap_err();
    assert!(
        matches!(
            e.root(),
            MeshError::IndexOutOfRange {
                face: 1,
                index: 7,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .ends_with("(at face 0 of the PLY face element)"),
        "{e}"
    );
}

#[test]
fn binary_truncation_is_reported_with_offset() {
    let full = binary_sample(false);
    let header_len = BINARY_HEADER
        .replace("FORMAT", "binary_little_endian")
        .len();
    // Cut inside the vertex element: caught before reading it.
    let e = parse_ply(&full[..header_len + 10], "t.ply").unwrap_err();
    match &e {
        MeshError::Binary {
            offset, message, ..
        } => {
            assert_eq!(*offset, header_len);
            assert!(
                message.contains("truncated") && message.contains("\"vertex\""),
                "{message}"
            );
        }
        _ => panic!("{e}"),
    }
    assert!(e.to_string().starts_with("t.ply: byte "), "{e}");
    // Cut inside the last face's index list.
    let e = parse_ply(&full[..full.len() - 3], "t.ply").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("element \"face\" item 1") && msg.contains("vertex_index"),
        "{msg}"
    );
    // A huge declared count fails fast, without allocating.
    let mut huge = BINARY_HEADER
        .replace("FORMAT", "binary_little_endian")
        .replace("element vertex 5", "element vertex 4000000000")
        .into_bytes();
    huge.extend_from_slice(&full[header_len..]);
    let e = parse_ply(&huge, "h.ply").unwrap_err();
    assert!(e.to_string().contains("4000000000"), "{e}");
    let huge_ascii = ASCII_SAMPLE.replace("element face 2", "element face 18446744073709551615");
    assert!(parse_ply(huge_ascii.as_bytes(), "h.ply").is_err());
}

#[test]
fn negative_list_count_is_an_error() {
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list char int vertex_indices\nend_header\n".to_vec();
    bytes.push(0xff); // count -1
    let e = parse_ply(&bytes, "n.ply").unwrap_err();
    assert!(e.to_string().contains("negative length"), "{e}");
}

#[test]
fn texture_coordinates_per_vertex_and_per_face_corner() {
    let per_vertex = "ply\nformat ascii 1.0\nelement vertex 4\n\
            property float x\nproperty float y\nproperty float z\n\
            property float s\nproperty float t\n\
            element face 1\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 0.5\n0 1 0 0 0.5\n4 0 1 2 3\n";
    let (m, uv) = parse_ply_with_uvs(per_vertex.as_bytes(), "v.ply").unwrap();
    assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3]]);
    assert_eq!(
        uv.unwrap(),
        vec![
            [[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]],
            [[0.0, 0.0], [1.0, 0.5], [0.0, 0.5]]
        ]
    );
    let per_face = "ply\nformat ascii 1.0\nelement vertex 3\n\
            property float x\nproperty float y\nproperty float z\n\
            element face 1\nproperty list uchar int vertex_indices\n\
            property list uchar float texcoord\nend_header\n\
            0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0.1 0.2 0.3 0.4 0.5 0.6\n";
    let (_, uv) = parse_ply_with_uvs(per_face.as_bytes(), "f.ply").unwrap();
    let uv = uv.unwrap();
    assert!((uv[0][2][1] - 0.6).abs() < 1e-6 && (uv[0][1][0] - 0.3).abs() < 1e-6);
    // neither: none
    let plain = "ply\nformat ascii 1.0\nelement vertex 4\n\
            property float x\nproperty float y\nproperty float z\n\
            element face 1\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    let (m, uv) = parse_ply_with_uvs(plain.as_bytes(), "p.ply").unwrap();
    assert_eq!(m.face_count(), 2);
    assert!(uv.is_none());
}
