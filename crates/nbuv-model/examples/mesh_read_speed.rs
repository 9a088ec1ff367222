//! Read speed of the mesh readers on a generated mesh of about 1e6
//! triangles (a 708 x 708 grid of quads, a bumpy height field), in each
//! format and flavour: PLY binary little endian, PLY ASCII, STL binary,
//! STL ASCII. Prints the median and the spread of `NBUV_REPEATS` (default 7)
//! parses of the in-memory file.
//!
//! `cargo run --release -p nbuv-model --example mesh_read_speed`

use nbuv_model::geometry::mesh_io::{
    parse_ply, parse_stl, write_ply_ascii, write_ply_binary, write_stl_binary,
};
use nbuv_model::geometry::Mesh;
use nbuv_model::math::Vec3;
use std::fmt::Write as _;
use std::time::Instant;

fn grid(n: usize) -> Mesh {
    let mut v = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f64 / n as f64, j as f64 / n as f64);
            v.push(Vec3::new(x, y, 0.05 * (7.0 * x).sin() * (5.0 * y).cos()));
        }
    }
    let mut f = Vec::with_capacity(2 * n * n);
    let at = |i: usize, j: usize| (j * (n + 1) + i) as i64;
    for j in 0..n {
        for i in 0..n {
            f.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            f.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    Mesh::new(v, f, "grid").expect("grid mesh")
}

fn ascii_stl(m: &Mesh) -> Vec<u8> {
    let mut s = String::from("solid grid\n");
    for t in 0..m.face_count() {
        let n = m.normals()[t];
        let _ = writeln!(s, "facet normal {} {} {}\nouter loop", n.x, n.y, n.z);
        for p in m.triangle(t) {
            let _ = writeln!(s, "vertex {} {} {}", p.x as f32, p.y as f32, p.z as f32);
        }
        s.push_str("endloop\nendfacet\n");
    }
    s.push_str("endsolid grid\n");
    s.into_bytes()
}

fn time(name: &str, bytes: &[u8], repeats: usize, parse: impl Fn(&[u8]) -> Mesh) {
    let mut ms: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            let m = parse(bytes);
            let e = t.elapsed().as_secs_f64() * 1e3;
            assert!(m.face_count() > 0);
            e
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "{name:<18} {:>6.1} MB  median {:>8.1} ms  (min {:.1}, max {:.1}, {repeats} runs)",
        bytes.len() as f64 / 1e6,
        ms[repeats / 2],
        ms[0],
        ms[repeats - 1]
    );
}

fn main() {
    let repeats: usize = std::env::var("NBUV_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    let m = grid(708);
    println!(
        "mesh: {} vertices, {} triangles",
        m.vertices().len(),
        m.face_count()
    );
    let mut ply_bin = Vec::new();
    write_ply_binary(&m, &mut ply_bin).unwrap();
    let mut ply_ascii = Vec::new();
    write_ply_ascii(&m, &mut ply_ascii).unwrap();
    let mut stl_bin = Vec::new();
    write_stl_binary(&m, &mut stl_bin).unwrap();
    let stl_ascii = ascii_stl(&m);
    time("PLY binary LE", &ply_bin, repeats, |b| {
        parse_ply(b, "g.ply").unwrap()
    });
    time("PLY ASCII", &ply_ascii, repeats, |b| {
        parse_ply(b, "g.ply").unwrap()
    });
    time("STL binary", &stl_bin, repeats, |b| {
        parse_stl(b, "g.stl").unwrap()
    });
    time("STL ASCII", &stl_ascii, repeats, |b| {
        parse_stl(b, "g.stl").unwrap()
    });
}
