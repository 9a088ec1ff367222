//! Prints the reader's message for each malformed mesh file of a fixed list
//! (the comparison of readers in docs/performance.md, "Crate swaps").
//!
//! `cargo run --release -p nbuv-model --example mesh_errors`

use nbuv_model::geometry::mesh_io::{parse_ply, parse_stl};

const PLY: &str = "ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
property uchar red
element face 2
property list uchar int vertex_indices
end_header
0 0 0 1
1 0 0 2
1 1 0 3
0 1 0 4
3 0 1 2
3 0 2 3
";

const STL: &str = "solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 1 0 0
vertex 0 1 0
endloop
endfacet
endsolid t
";

fn bin_ply(body_cut: usize, nan: bool) -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for v in [
        [0f32, 0., 0.],
        [1., 0., 0.],
        [0., if nan { f32::NAN } else { 1. }, 0.],
    ] {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b.push(3);
    for i in [0i32, 1, 2] {
        b.extend_from_slice(&i.to_le_bytes());
    }
    b.truncate(b.len() - body_cut);
    b
}

// long: an example's table of broken PLY and STL files, each printed the same way
fn main() {
    let ply: Vec<(&str, Vec<u8>)> = vec![
        (
            "unknown type",
            PLY.replace("float y", "real y").into_bytes(),
        ),
        (
            "version 2.0",
            PLY.replace("ascii 1.0", "ascii 2.0").into_bytes(),
        ),
        (
            "unknown format",
            PLY.replace("format ascii", "format utf8").into_bytes(),
        ),
        (
            "count not an integer",
            PLY.replace("vertex 4", "vertex four").into_bytes(),
        ),
        (
            "no z property",
            PLY.replace("float z", "float w").into_bytes(),
        ),
        (
            "no end_header",
            PLY.as_bytes()[..PLY.find("end_header").unwrap()].to_vec(),
        ),
        (
            "not a number",
            PLY.replace("1 0 0 2", "1 zero 0 2").into_bytes(),
        ),
        (
            "value missing",
            PLY.replace("1 0 0 2", "1 0 0").into_bytes(),
        ),
        (
            "extra value",
            PLY.replace("1 0 0 2", "1 0 0 2 9").into_bytes(),
        ),
        (
            "uchar out of range",
            PLY.replace("1 0 0 2", "1 0 0 300").into_bytes(),
        ),
        (
            "inf vertex",
            PLY.replace("1 0 0 2", "1 inf 0 2").into_bytes(),
        ),
        (
            "two-vertex face",
            PLY.replace("3 0 2 3", "2 0 2").into_bytes(),
        ),
        (
            "index out of range",
            PLY.replace("3 0 2 3", "3 0 2 7").into_bytes(),
        ),
        (
            "ASCII truncated",
            PLY.as_bytes()[..PLY.find("3 0 2 3").unwrap()].to_vec(),
        ),
        (
            "data after the end",
            (PLY.to_string() + "1 2\n").into_bytes(),
        ),
        ("binary cut in vertices", bin_ply(20, false)),
        ("binary cut in a face list", bin_ply(3, false)),
        ("binary NaN vertex", bin_ply(0, true)),
    ];
    for (what, bytes) in ply {
        match parse_ply(&bytes, "m.ply") {
            Ok(_) => println!("PLY {what}: accepted"),
            Err(e) => println!("PLY {what}: {e}"),
        }
    }
    let mut bin = Vec::new();
    bin.extend_from_slice(&[0u8; 80]);
    bin.extend_from_slice(&1u32.to_le_bytes());
    for c in [0f32, 0., 1., 0., 0., 0., 1., 0., 0., f32::NAN, 1., 0.] {
        bin.extend_from_slice(&c.to_le_bytes());
    }
    bin.extend_from_slice(&[0, 0]);
    let stl: Vec<(&str, Vec<u8>)> = vec![
        ("binary NaN vertex", bin.clone()),
        ("binary truncated", bin[..bin.len() - 7].to_vec()),
        (
            "ASCII not a number",
            STL.replace("vertex 1 0 0", "vertex 1 zero 0").into_bytes(),
        ),
        (
            "ASCII no endsolid",
            STL.replace("endsolid t\n", "").into_bytes(),
        ),
        (
            "ASCII outer lop",
            STL.replace("outer loop", "outer lop").into_bytes(),
        ),
        ("ASCII upper case", STL.to_uppercase().into_bytes()),
    ];
    for (what, bytes) in stl {
        match parse_stl(&bytes, "m.stl") {
            Ok(_) => println!("STL {what}: accepted"),
            Err(e) => println!("STL {what}: {e}"),
        }
    }
    crate_ascii_stl(STL);
}

/// What `stl_io`'s own ASCII reader says for the same ASCII cases (why the
/// hand-written ASCII reader stays).
fn crate_ascii_stl(stl: &str) {
    for (what, text) in [
        (
            "ASCII not a number",
            stl.replace("vertex 1 0 0", "vertex 1 zero 0"),
        ),
        ("ASCII no endsolid", stl.replace("endsolid t\n", "")),
        ("ASCII outer lop", stl.replace("outer loop", "outer lop")),
        ("ASCII upper case", stl.to_uppercase()),
    ] {
        match stl_io::read_stl(&mut std::io::Cursor::new(text.into_bytes())) {
            Ok(_) => println!("stl_io {what}: accepted"),
            Err(e) => println!("stl_io {what}: {e}"),
        }
    }
}
