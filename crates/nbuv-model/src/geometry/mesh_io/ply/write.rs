//! The PLY writers: ASCII and binary little endian, float64 vertices.

use super::super::unrepresentable;
use crate::geometry::mesh::Mesh;
use std::io::Write;

fn write_header(mesh: &Mesh, w: &mut impl Write, format: &str) -> std::io::Result<()> {
    if mesh.vertices().len() > i32::MAX as usize {
        return Err(unrepresentable(format!(
            "{} vertices cannot be indexed by PLY int32 indices",
            mesh.vertices().len()
        )));
    }
    write!(
        w,
        "ply\nformat {format} 1.0\ncomment written by nbuv\n\
         element vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices().len(),
        mesh.face_count()
    )
}

/// Write an ASCII PLY: double vertices, `uchar int` index lists.
/// Coordinates are written so that they read back exactly.
pub fn write_ply_ascii<W: Write>(mesh: &Mesh, w: W) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(w);
    write_header(mesh, &mut w, "ascii")?;
    for v in mesh.vertices() {
        writeln!(w, "{} {} {}", v.x, v.y, v.z)?;
    }
    for f in mesh.faces() {
        writeln!(w, "3 {} {} {}", f[0], f[1], f[2])?;
    }
    w.flush()
}

/// Write a binary little-endian PLY: float64 vertices, `uchar int32` index
/// lists.
pub fn write_ply_binary<W: Write>(mesh: &Mesh, w: W) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(w);
    write_header(mesh, &mut w, "binary_little_endian")?;
    for v in mesh.vertices() {
        for c in v.to_array() {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    for f in mesh.faces() {
        w.write_all(&[3])?;
        for &i in f {
            // Fits: the vertex count was checked against i32::MAX.
            w.write_all(&(i as i32).to_le_bytes())?;
        }
    }
    w.flush()
}
