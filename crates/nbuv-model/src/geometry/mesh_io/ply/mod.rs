//! PLY (Stanford polygon file): ASCII, binary little endian and binary big
//! endian, version 1.0, read with `ply-rs-bw`.
//!
//! The crate parses the header and decodes each element item; this module
//! keeps the places and the checks the crate does not have: the line of
//! every ASCII item (blank lines skipped) and the byte offset of every
//! binary one, a binary element's size checked against the bytes left
//! before it is read (a huge declared count fails at once, without
//! allocating), extra values on an ASCII line, data after the last element,
//! and the mesh's own checks (finite vertices, polygons of three or more
//! vertices, `Mesh::new`'s index and area checks located at the face's
//! line or index). When the crate refuses a header line or an item, the
//! error keeps its line or offset and says what is wrong in our words
//! ([`header`], [`diagnose`]).

mod diagnose;
mod header;
mod item;
#[cfg(test)]
pub(super) mod tests;
mod write;

pub use write::{write_ply_ascii, write_ply_binary};

use super::{build_mesh, fan, FaceUvs};
use crate::geometry::mesh::{Mesh, MeshError};
use crate::math::Vec3;
use header::ReadHeader;
use item::{Item, VERTEX_UV_NAMES};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{ElementDef, PropertyType, ScalarType};

/// What an element is to the mesh.
#[derive(Debug, Clone, Copy)]
enum Role {
    /// The vertices, with the index in [`VERTEX_UV_NAMES`] of their texture
    /// coordinates if they have them.
    Vertex(Option<usize>),
    /// The faces, and whether they have a per-corner `texcoord` list
    /// (MeshLab's).
    Face(bool),
    Other,
}

fn is_int(t: &ScalarType) -> bool {
    !matches!(t, ScalarType::Float | ScalarType::Double)
}

fn role_of(el: &ElementDef, line: usize, source_name: &str) -> Result<Role, MeshError> {
    let err = |message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    let scalar = |name: &str| {
        el.properties
            .get(name)
            .is_some_and(|p| matches!(p.data_type, PropertyType::Scalar(_)))
    };
    match el.name.as_str() {
        "vertex" => {
            for axis in ["x", "y", "z"] {
                match el.properties.get(axis) {
                    None => return Err(err(format!("element \"vertex\" has no property {axis}"))),
                    Some(p) if !matches!(p.data_type, PropertyType::Scalar(_)) => {
                        return Err(err(format!(
                            "vertex property {axis} is a list, expected a number"
                        )))
                    }
                    Some(_) => {}
                }
            }
            let uv = VERTEX_UV_NAMES
                .iter()
                .position(|[u, v]| scalar(u) && scalar(v));
            Ok(Role::Vertex(uv))
        }
        "face" => {
            let Some(p) = el
                .properties
                .get("vertex_indices")
                .or_else(|| el.properties.get("vertex_index"))
            else {
                return Err(err(
                    "element \"face\" has no vertex_indices (or vertex_index) property".to_string(),
                ));
            };
            let texcoord = el
                .properties
                .get("texcoord")
                .is_some_and(|p| matches!(p.data_type, PropertyType::List(..)));
            match &p.data_type {
                PropertyType::List(_, item) if is_int(item) => Ok(Role::Face(texcoord)),
                PropertyType::List(..) => Err(err(format!(
                    "face property {} must have an integer item type",
                    p.name
                ))),
                PropertyType::Scalar(_) => {
                    Err(err(format!("face property {} must be a list", p.name)))
                }
            }
        }
        _ => Ok(Role::Other),
    }
}

/// The mesh data gathered from the items.
#[derive(Default)]
struct Collect {
    vertices: Vec<Vec3>,
    /// Per-vertex texture coordinates (zeros without them).
    vertex_uvs: Vec<[f64; 2]>,
    has_vertex_uvs: bool,
    faces: Vec<[i64; 3]>,
    /// Per-triangle-corner texture coordinates from the faces' `texcoord`.
    corner_uvs: FaceUvs,
    corners_complete: bool,
    has_texcoords: bool,
    /// Where each triangle's polygon is: its line (ASCII) or its index in
    /// the face element (binary).
    origins: Vec<usize>,
    polygon: Vec<i64>,
}

impl Collect {
    /// Take item `index` of an element of `role`, found at `origin`.
    fn add(&mut self, role: Role, item: &Item, index: usize, origin: usize) -> Result<(), String> {
        match role {
            Role::Vertex(uv) => {
                let xyz = item.xyz;
                if let Some(k) = xyz.iter().position(|c| !c.is_finite()) {
                    return Err(format!(
                        "vertex {} coordinate {} is not finite ({})",
                        self.vertices.len(),
                        ["x", "y", "z"][k],
                        xyz[k]
                    ));
                }
                let uv = uv.map_or([0.0; 2], |k| [item.uv[2 * k], item.uv[2 * k + 1]]);
                if uv.iter().any(|c| !c.is_finite()) {
                    return Err(format!(
                        "vertex {} texture coordinate is not finite ({uv:?})",
                        self.vertices.len()
                    ));
                }
                self.vertices.push(Vec3::from_array(xyz));
                self.vertex_uvs.push(uv);
            }
            Role::Face(_) => {
                item.polygon(&mut self.polygon);
                let n = self.polygon.len();
                if n < 3 {
                    return Err(format!(
                        "face {index} has {n} vertices, at least 3 are needed"
                    ));
                }
                fan(&self.polygon, &mut self.faces, &mut self.origins, origin);
                let t = &item.texcoord;
                if t.len() == 2 * n && t.iter().all(|c| c.is_finite()) {
                    let at = |k: usize| [t[2 * k], t[2 * k + 1]];
                    self.corner_uvs
                        .extend((1..n - 1).map(|k| [at(0), at(k), at(k + 1)]));
                } else {
                    self.corners_complete = false;
                }
            }
            Role::Other => {}
        }
        Ok(())
    }

    /// Note the role of the element about to be read.
    fn begin(&mut self, role: Role, count: usize) {
        match role {
            Role::Vertex(uv) => {
                self.vertices.reserve(count.min(1 << 16));
                self.has_vertex_uvs = uv.is_some();
            }
            Role::Face(t) => self.has_texcoords = t,
            Role::Other => {}
        }
    }
}

/// The first line of a crate error (the rest repeats the input).
fn short(e: &ply_rs_bw::parser::ParseError) -> String {
    e.to_string().lines().next().unwrap_or("").to_string()
}

/// Read an ASCII body: one item per non-blank line.
fn read_ascii(
    parser: &Parser<Item>,
    rh: &ReadHeader,
    roles: &[Role],
    bytes: &[u8],
    source_name: &str,
    c: &mut Collect,
) -> Result<(), MeshError> {
    let text = String::from_utf8_lossy(&bytes[rh.body_start..]);
    let first_line = rh.lines.end + 1;
    let mut lines = text.lines().enumerate();
    let mut line_no = rh.lines.end;
    let err = |line: usize, message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    for (el, &role) in rh.header.elements.values().zip(roles) {
        if el.properties.is_empty() {
            continue;
        }
        c.begin(role, el.count);
        for index in 0..el.count {
            let Some((i, line)) = lines.by_ref().find(|(_, l)| !l.trim().is_empty()) else {
                return Err(err(line_no, format!(
                    "file truncated: the header declares {} {:?} items, the file ends before item {index}",
                    el.count, el.name
                )));
            };
            line_no = first_line + i;
            let why = || diagnose::ascii_line(line, el, index);
            let item = parser.read_ascii_element(line, el).map_err(|e| {
                err(
                    line_no,
                    why().unwrap_or_else(|| {
                        format!("element {:?} item {index}: {}", el.name, short(&e))
                    }),
                )
            })?;
            if line
                .split_whitespace()
                .nth(el.properties.len() + item.list_values)
                .is_some()
            {
                let m = why().unwrap_or_else(|| "more values than the header declares".into());
                return Err(err(line_no, m));
            }
            c.add(role, &item, index, line_no)
                .map_err(|m| err(line_no, m))?;
        }
    }
    if let Some((i, _)) = lines.find(|(_, l)| !l.trim().is_empty()) {
        return Err(err(
            first_line + i,
            "unexpected data after the last element declared in the header".to_string(),
        ));
    }
    Ok(())
}

/// Read a binary body; bytes after the last element are ignored.
fn read_binary(
    parser: &Parser<Item>,
    rh: &ReadHeader,
    roles: &[Role],
    (bytes, big): (&[u8], bool),
    source_name: &str,
    c: &mut Collect,
) -> Result<(), MeshError> {
    let err = |offset: usize, message: String| MeshError::Binary {
        source_name: source_name.to_string(),
        offset,
        message,
    };
    let mut pos = rh.body_start;
    for (el, &role) in rh.header.elements.values().zip(roles) {
        if el.properties.is_empty() {
            continue;
        }
        let mut lists = false;
        let min: u64 = el
            .properties
            .values()
            .map(|p| match &p.data_type {
                PropertyType::Scalar(t) => diagnose::size(t) as u64,
                PropertyType::List(n, _) => {
                    lists = true;
                    diagnose::size(n) as u64
                }
            })
            .sum();
        let left = bytes.len() - pos;
        match (el.count as u64).checked_mul(min) {
            Some(total) if total <= left as u64 => {
                if matches!(role, Role::Other) && !lists {
                    pos += total as usize;
                    continue;
                }
            }
            _ => return Err(err(pos, format!(
                "file truncated: the header declares {} {:?} items of at least {min} bytes, only {left} bytes are left",
                el.count, el.name
            ))),
        }
        c.begin(role, el.count);
        let mut rest = &bytes[pos..];
        for index in 0..el.count {
            let start = bytes.len() - rest.len();
            let item = if big {
                parser.read_big_endian_element(&mut rest, el)
            } else {
                parser.read_little_endian_element(&mut rest, el)
            }
            .map_err(|e| {
                match diagnose::binary_item(&bytes[start..], el, index, big) {
                    Some((o, m)) => err(start + o, m),
                    None => err(
                        start,
                        format!("element {:?} item {index}: {}", el.name, short(&e)),
                    ),
                }
            })?;
            c.add(role, &item, index, index)
                .map_err(|m| err(start, m))?;
        }
        pos = bytes.len() - rest.len();
    }
    Ok(())
}

/// Parse a PLY file (ASCII, binary little or big endian, version 1.0).
///
/// The `vertex` element must have scalar `x`, `y` and `z` properties of any
/// type; its other properties are skipped. The `face` element must have a
/// list property `vertex_indices` (or `vertex_index`) with integer counts and
/// items; polygons are fan-triangulated and other face properties skipped.
/// Other elements (edges, materials, ...) are skipped. In binary files,
/// bytes after the last element are ignored; in ASCII files only blank lines
/// may follow it. ASCII numbers are plain decimals (`-1.5e3`; no `inf`,
/// `nan`, `.5` or `1.`), as `ply-rs-bw` reads them.
pub fn parse_ply(bytes: &[u8], source_name: &str) -> Result<Mesh, MeshError> {
    parse_ply_with_uvs(bytes, source_name).map(|(m, _)| m)
}

/// [`parse_ply`], also keeping the texture coordinates: the faces'
/// `texcoord` lists (u v per corner, as MeshLab writes them) if every face
/// has one, else the vertices' `u v` (or `s t`, `texture_u texture_v`,
/// `texture_s texture_t`) properties, per triangle corner; `None` without
/// either.
pub fn parse_ply_with_uvs(
    bytes: &[u8],
    source_name: &str,
) -> Result<(Mesh, Option<FaceUvs>), MeshError> {
    let parser = Parser::<Item>::new();
    let rh = header::read_header(&parser, bytes, source_name)?;
    if !rh.header.elements.contains_key("vertex") {
        return Err(MeshError::Parse {
            source_name: source_name.to_string(),
            line: rh.lines.end,
            message: "the header declares no vertex element".to_string(),
        });
    }
    let roles = rh
        .header
        .elements
        .values()
        .zip(&rh.lines.elements)
        .map(|(el, (line, _))| role_of(el, *line, source_name))
        .collect::<Result<Vec<_>, _>>()?;
    let mut c = Collect {
        corners_complete: true,
        ..Collect::default()
    };
    let located: fn(usize) -> String = match header::big_endian(&rh.header) {
        None => {
            read_ascii(&parser, &rh, &roles, bytes, source_name, &mut c)?;
            |o| format!("line {o}")
        }
        Some(big) => {
            read_binary(&parser, &rh, &roles, (bytes, big), source_name, &mut c)?;
            |o| format!("face {o} of the PLY face element")
        }
    };
    let uvs = if c.has_texcoords && c.corners_complete {
        Some(std::mem::take(&mut c.corner_uvs))
    } else if c.has_vertex_uvs {
        let v = &c.vertex_uvs;
        c.faces
            .iter()
            .map(|f| {
                let at = |i: i64| usize::try_from(i).ok().and_then(|i| v.get(i).copied());
                Some([at(f[0])?, at(f[1])?, at(f[2])?])
            })
            .collect::<Option<FaceUvs>>()
    } else {
        None
    };
    let origins = c.origins;
    let mesh = build_mesh(c.vertices, c.faces, source_name, |t| located(origins[t]))?;
    Ok((mesh, uvs))
}
