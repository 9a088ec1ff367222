//! PLY (Stanford polygon file): ASCII, binary little endian and binary big
//! endian, version 1.0.

use super::{build_mesh, fan, unrepresentable, FaceUvs};
use crate::geometry::mesh::{Mesh, MeshError};
use crate::math::Vec3;
use std::io::Write;

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn from_name(name: &str) -> Option<Ty> {
        Some(match name {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }

    fn is_int(self) -> bool {
        !matches!(self, Ty::F32 | Ty::F64)
    }
}

/// A value read from the body.
#[derive(Debug, Clone, Copy)]
enum Num {
    Int(i64),
    Float(f64),
}

impl Num {
    fn as_f64(self) -> f64 {
        match self {
            Num::Int(i) => i as f64,
            Num::Float(f) => f,
        }
    }
}

#[derive(Debug)]
enum Kind {
    Scalar(Ty),
    List { count: Ty, item: Ty },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
    /// Header line declaring the element.
    line: usize,
}

impl Element {
    /// Bytes per item in binary files, not counting list items.
    fn min_binary_size(&self) -> u64 {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(t) => t.size() as u64,
                Kind::List { count, .. } => count.size() as u64,
            })
            .sum()
    }

    fn has_lists(&self) -> bool {
        self.props
            .iter()
            .any(|p| matches!(p.kind, Kind::List { .. }))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary { big_endian: bool },
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_start: usize,
    /// Number of header lines (the body starts on the next line).
    lines: usize,
}

fn parse_header(bytes: &[u8], source_name: &str) -> Result<Header, MeshError> {
    let err = |line: usize, message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    let mut pos = 0;
    let mut line_no = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(rel) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(err(
                line_no + 1,
                if line_no == 0 {
                    "not a PLY file (no complete first line)".to_string()
                } else {
                    "file truncated in the header: no end_header line".to_string()
                },
            ));
        };
        let raw = &bytes[pos..pos + rel];
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        pos += rel + 1;
        line_no += 1;
        let Ok(line) = std::str::from_utf8(raw) else {
            return Err(err(line_no, "header line is not text".to_string()));
        };
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if tokens != ["ply"] {
                return Err(err(
                    1,
                    "not a PLY file: the first line must be \"ply\"".to_string(),
                ));
            }
            continue;
        }
        match tokens.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                if tokens.len() != 3 {
                    return Err(err(line_no, format!("malformed format line {line:?}")));
                }
                encoding = Some(match tokens[1] {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Binary { big_endian: false },
                    "binary_big_endian" => Encoding::Binary { big_endian: true },
                    other => return Err(err(line_no, format!("unknown PLY format {other:?}"))),
                });
                if tokens[2] != "1.0" {
                    return Err(err(
                        line_no,
                        format!("unsupported PLY version {:?} (expected 1.0)", tokens[2]),
                    ));
                }
            }
            Some("element") => {
                if tokens.len() != 3 {
                    return Err(err(line_no, format!("malformed element line {line:?}")));
                }
                let count: u64 = tokens[2].parse().map_err(|_| {
                    err(
                        line_no,
                        format!(
                            "element {:?} count {:?} is not a non-negative integer",
                            tokens[1], tokens[2]
                        ),
                    )
                })?;
                elements.push(Element {
                    name: tokens[1].to_string(),
                    count,
                    props: Vec::new(),
                    line: line_no,
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(err(line_no, "property before any element".to_string()));
                };
                let ty = |name: &str| {
                    Ty::from_name(name)
                        .ok_or_else(|| err(line_no, format!("unknown property type {name:?}")))
                };
                let prop = match tokens.as_slice() {
                    ["property", "list", count, item, name] => {
                        let count = ty(count)?;
                        if !count.is_int() {
                            return Err(err(
                                line_no,
                                format!("list {name:?} has a non-integer count type"),
                            ));
                        }
                        Property {
                            name: name.to_string(),
                            kind: Kind::List {
                                count,
                                item: ty(item)?,
                            },
                        }
                    }
                    ["property", t, name] if *t != "list" => Property {
                        name: name.to_string(),
                        kind: Kind::Scalar(ty(t)?),
                    },
                    _ => return Err(err(line_no, format!("malformed property line {line:?}"))),
                };
                el.props.push(prop);
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(err(line_no, format!("unknown header keyword {other:?}")));
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(err(line_no, "the header has no format line".to_string()));
    };
    Ok(Header {
        encoding,
        elements,
        body_start: pos,
        lines: line_no,
    })
}

/// What an element is to the mesh.
#[derive(Debug, Clone, Copy)]
enum Role {
    /// Property indices of x, y and z, and of the texture coordinates u v
    /// if the vertices have them.
    Vertex([usize; 3], Option<[usize; 2]>),
    /// Property index of the vertex index list, and of the per-corner
    /// texture coordinate list (`texcoord`, MeshLab's) if there is one.
    Face(usize, Option<usize>),
    Other,
}

/// Names of per-vertex texture coordinates that PLY writers use.
const VERTEX_UV_NAMES: [[&str; 2]; 4] = [
    ["u", "v"],
    ["s", "t"],
    ["texture_u", "texture_v"],
    ["texture_s", "texture_t"],
];

fn role_of(el: &Element, source_name: &str) -> Result<Role, MeshError> {
    let err = |message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line: el.line,
        message,
    };
    match el.name.as_str() {
        "vertex" => {
            let mut xyz = [0; 3];
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                let Some(i) = el.props.iter().position(|p| p.name == *axis) else {
                    return Err(err(format!("element \"vertex\" has no property {axis}")));
                };
                if !matches!(el.props[i].kind, Kind::Scalar(_)) {
                    return Err(err(format!(
                        "vertex property {axis} is a list, expected a number"
                    )));
                }
                xyz[k] = i;
            }
            let scalar = |name: &str| {
                el.props
                    .iter()
                    .position(|p| p.name == name && matches!(p.kind, Kind::Scalar(_)))
            };
            let uv = VERTEX_UV_NAMES
                .iter()
                .find_map(|[u, v]| Some([scalar(u)?, scalar(v)?]));
            Ok(Role::Vertex(xyz, uv))
        }
        "face" => {
            let Some(i) = el
                .props
                .iter()
                .position(|p| p.name == "vertex_indices" || p.name == "vertex_index")
            else {
                return Err(err(
                    "element \"face\" has no vertex_indices (or vertex_index) property".to_string(),
                ));
            };
            let texcoord = el
                .props
                .iter()
                .position(|p| p.name == "texcoord" && matches!(p.kind, Kind::List { .. }));
            match el.props[i].kind {
                Kind::List { item, .. } if item.is_int() => Ok(Role::Face(i, texcoord)),
                Kind::List { .. } => Err(err(format!(
                    "face property {} must have an integer item type",
                    el.props[i].name
                ))),
                Kind::Scalar(_) => Err(err(format!(
                    "face property {} must be a list",
                    el.props[i].name
                ))),
            }
        }
        _ => Ok(Role::Other),
    }
}

/// Reads the values of the body, one element item at a time.
trait Body {
    /// Begin item `index` of `el`.
    fn start_item(&mut self, el: &Element, index: u64) -> Result<(), MeshError>;
    /// Read one value of property `prop`.
    fn value(&mut self, ty: Ty, prop: &str) -> Result<Num, MeshError>;
    /// Skip `n` values of type `ty` of property `prop`.
    fn skip(&mut self, ty: Ty, n: u64, prop: &str) -> Result<(), MeshError>;
    /// Finish the current item.
    fn end_item(&mut self) -> Result<(), MeshError>;
    /// Before reading element `el`: check it can fit; return `true` if it
    /// was skipped as a whole (binary elements of fixed-size items we do not
    /// need).
    fn begin_element(&mut self, el: &Element, needed: bool) -> Result<bool, MeshError>;
    /// The error for `message` at the current position.
    fn error(&self, message: String) -> MeshError;
    /// Where the current item is, as recorded for faces.
    fn origin(&self, index: u64) -> usize;
}

struct AsciiBody<'a> {
    source_name: &'a str,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    first_line: usize,
    line: usize,
    tokens: std::str::SplitWhitespace<'a>,
    /// "element \"vertex\" item 3", for messages.
    context: String,
}

impl Body for AsciiBody<'_> {
    fn start_item(&mut self, el: &Element, index: u64) -> Result<(), MeshError> {
        self.context = format!("element {:?} item {index}", el.name);
        for (i, line) in self.lines.by_ref() {
            let tokens = line.split_whitespace();
            if tokens.clone().next().is_some() {
                self.line = self.first_line + i;
                self.tokens = tokens;
                return Ok(());
            }
        }
        Err(self.error(format!(
            "file truncated: the header declares {} {:?} items, the file ends before item {index}",
            el.count, el.name
        )))
    }

    fn value(&mut self, ty: Ty, prop: &str) -> Result<Num, MeshError> {
        let Some(tok) = self.tokens.next() else {
            return Err(self.error(format!(
                "{}: the line ends before property {prop}",
                self.context
            )));
        };
        if ty.is_int() {
            tok.parse().map(Num::Int).map_err(|_| {
                self.error(format!(
                    "{}: property {prop}: {tok:?} is not an integer",
                    self.context
                ))
            })
        } else {
            tok.parse().map(Num::Float).map_err(|_| {
                self.error(format!(
                    "{}: property {prop}: {tok:?} is not a number",
                    self.context
                ))
            })
        }
    }

    fn skip(&mut self, ty: Ty, n: u64, prop: &str) -> Result<(), MeshError> {
        for _ in 0..n {
            self.value(ty, prop)?;
        }
        Ok(())
    }

    fn end_item(&mut self) -> Result<(), MeshError> {
        match self.tokens.next() {
            None => Ok(()),
            Some(tok) => Err(self.error(format!(
                "{}: unexpected extra value {tok:?} (more values than the header declares)",
                self.context
            ))),
        }
    }

    fn begin_element(&mut self, _el: &Element, _needed: bool) -> Result<bool, MeshError> {
        Ok(false)
    }

    fn error(&self, message: String) -> MeshError {
        MeshError::Parse {
            source_name: self.source_name.to_string(),
            line: self.line,
            message,
        }
    }

    fn origin(&self, _index: u64) -> usize {
        self.line
    }
}

impl AsciiBody<'_> {
    /// After the last element: only blank lines may follow.
    fn finish(&mut self) -> Result<(), MeshError> {
        for (i, line) in self.lines.by_ref() {
            if !line.trim().is_empty() {
                self.line = self.first_line + i;
                return Err(self.error(
                    "unexpected data after the last element declared in the header".to_string(),
                ));
            }
        }
        Ok(())
    }
}

struct BinaryBody<'a> {
    source_name: &'a str,
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
    context: String,
}

impl BinaryBody<'_> {
    fn take<const N: usize>(&mut self, prop: &str) -> Result<[u8; N], MeshError> {
        let bytes = self
            .pos
            .checked_add(N)
            .and_then(|end| self.data.get(self.pos..end))
            .and_then(|s| <[u8; N]>::try_from(s).ok());
        match bytes {
            Some(b) => {
                self.pos += N;
                Ok(b)
            }
            None => Err(self.error(format!(
                "file truncated: {}, property {prop} needs {N} bytes, {} left",
                self.context,
                self.data.len().saturating_sub(self.pos)
            ))),
        }
    }

    fn remaining(&self) -> u64 {
        self.data.len().saturating_sub(self.pos) as u64
    }
}

impl Body for BinaryBody<'_> {
    fn start_item(&mut self, el: &Element, index: u64) -> Result<(), MeshError> {
        self.context = format!("element {:?} item {index}", el.name);
        Ok(())
    }

    fn value(&mut self, ty: Ty, prop: &str) -> Result<Num, MeshError> {
        macro_rules! read {
            ($t:ty, $n:literal) => {{
                let b = self.take::<$n>(prop)?;
                if self.big_endian {
                    <$t>::from_be_bytes(b)
                } else {
                    <$t>::from_le_bytes(b)
                }
            }};
        }
        Ok(match ty {
            Ty::I8 => Num::Int(read!(i8, 1).into()),
            Ty::U8 => Num::Int(read!(u8, 1).into()),
            Ty::I16 => Num::Int(read!(i16, 2).into()),
            Ty::U16 => Num::Int(read!(u16, 2).into()),
            Ty::I32 => Num::Int(read!(i32, 4).into()),
            Ty::U32 => Num::Int(read!(u32, 4).into()),
            Ty::F32 => Num::Float(read!(f32, 4).into()),
            Ty::F64 => Num::Float(read!(f64, 8)),
        })
    }

    fn skip(&mut self, ty: Ty, n: u64, prop: &str) -> Result<(), MeshError> {
        let bytes = n.checked_mul(ty.size() as u64);
        match bytes {
            Some(b) if b <= self.remaining() => {
                self.pos += b as usize;
                Ok(())
            }
            _ => Err(self.error(format!(
                "file truncated: {}, list {prop} of {n} values needs more than the {} bytes left",
                self.context,
                self.remaining()
            ))),
        }
    }

    fn end_item(&mut self) -> Result<(), MeshError> {
        Ok(())
    }

    fn begin_element(&mut self, el: &Element, needed: bool) -> Result<bool, MeshError> {
        let item = el.min_binary_size();
        let total = el.count.checked_mul(item);
        match total {
            Some(t) if t <= self.remaining() => {
                if !needed && !el.has_lists() {
                    self.pos += t as usize;
                    return Ok(true);
                }
                Ok(false)
            }
            _ => Err(self.error(format!(
                "file truncated: the header declares {} {:?} items of at least {item} bytes, only {} bytes are left",
                el.count,
                el.name,
                self.remaining()
            ))),
        }
    }

    fn error(&self, message: String) -> MeshError {
        MeshError::Binary {
            source_name: self.source_name.to_string(),
            offset: self.pos,
            message,
        }
    }

    fn origin(&self, index: u64) -> usize {
        usize::try_from(index).unwrap_or(usize::MAX)
    }
}

/// The mesh data read from the body.
struct Parsed {
    vertices: Vec<Vec3>,
    /// Per-vertex texture coordinates, if the vertices have them.
    vertex_uvs: Option<Vec<[f64; 2]>>,
    faces: Vec<[i64; 3]>,
    /// Per-triangle-corner texture coordinates from the faces' `texcoord`
    /// lists, if every face has one of the right length.
    corner_uvs: Option<FaceUvs>,
    /// Where each triangle's polygon is: its line (ASCII) or its index in
    /// the face element (binary).
    origins: Vec<usize>,
}

/// Read every element of the body into vertices and triangles.
fn read_body(
    body: &mut impl Body,
    elements: &[Element],
    source_name: &str,
) -> Result<Parsed, MeshError> {
    let mut vertices = Vec::new();
    let mut vertex_uvs: Vec<[f64; 2]> = Vec::new();
    let mut has_vertex_uvs = false;
    let mut faces = Vec::new();
    let mut corner_uvs: FaceUvs = Vec::new();
    let mut corners_complete = true;
    let mut has_texcoords = false;
    let mut origins = Vec::new();
    let mut polygon: Vec<i64> = Vec::new();
    let mut texcoords: Vec<f64> = Vec::new();
    let roles = elements
        .iter()
        .map(|el| role_of(el, source_name))
        .collect::<Result<Vec<_>, _>>()?;
    for (el, &role) in elements.iter().zip(&roles) {
        if el.props.is_empty() || body.begin_element(el, !matches!(role, Role::Other))? {
            continue;
        }
        match role {
            Role::Vertex(_, uv) => {
                vertices.reserve(el.count.min(1 << 16) as usize);
                has_vertex_uvs = uv.is_some();
            }
            Role::Face(_, t) => has_texcoords = t.is_some(),
            Role::Other => {}
        }
        for index in 0..el.count {
            body.start_item(el, index)?;
            let mut xyz = [0.0; 3];
            let mut uv = [0.0; 2];
            polygon.clear();
            texcoords.clear();
            for (pi, p) in el.props.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(ty) => {
                        let v = body.value(ty, &p.name)?;
                        if let Role::Vertex(axes, uv_props) = role {
                            if let Some(k) = axes.iter().position(|&a| a == pi) {
                                xyz[k] = v.as_f64();
                            }
                            if let Some(k) = uv_props.and_then(|u| u.iter().position(|&a| a == pi))
                            {
                                uv[k] = v.as_f64();
                            }
                        }
                    }
                    Kind::List { count, item } => {
                        let n = match body.value(count, &p.name)? {
                            Num::Int(n) if n >= 0 => n as u64,
                            n => {
                                return Err(body.error(format!(
                                    "element {:?} item {index}: list {} has negative length {}",
                                    el.name,
                                    p.name,
                                    n.as_f64()
                                )))
                            }
                        };
                        if matches!(role, Role::Face(_, Some(t)) if t == pi) {
                            for _ in 0..n {
                                texcoords.push(body.value(item, &p.name)?.as_f64());
                            }
                        } else if matches!(role, Role::Face(f, _) if f == pi) {
                            for _ in 0..n {
                                if let Num::Int(i) = body.value(item, &p.name)? {
                                    polygon.push(i);
                                }
                            }
                            if polygon.len() < 3 {
                                return Err(body.error(format!(
                                    "face {index} has {n} vertices, at least 3 are needed"
                                )));
                            }
                        } else {
                            body.skip(item, n, &p.name)?;
                        }
                    }
                }
            }
            match role {
                Role::Vertex(..) => {
                    if let Some(k) = xyz.iter().position(|c| !c.is_finite()) {
                        return Err(body.error(format!(
                            "vertex {} coordinate {} is not finite ({})",
                            vertices.len(),
                            ["x", "y", "z"][k],
                            xyz[k]
                        )));
                    }
                    if uv.iter().any(|c| !c.is_finite()) {
                        return Err(body.error(format!(
                            "vertex {} texture coordinate is not finite ({uv:?})",
                            vertices.len()
                        )));
                    }
                    vertices.push(Vec3::from_array(xyz));
                    vertex_uvs.push(uv);
                }
                Role::Face(..) => {
                    fan(&polygon, &mut faces, &mut origins, body.origin(index));
                    if texcoords.len() == 2 * polygon.len()
                        && texcoords.iter().all(|c| c.is_finite())
                    {
                        let at = |k: usize| [texcoords[2 * k], texcoords[2 * k + 1]];
                        corner_uvs
                            .extend((1..polygon.len() - 1).map(|k| [at(0), at(k), at(k + 1)]));
                    } else {
                        corners_complete = false;
                    }
                }
                Role::Other => {}
            }
            body.end_item()?;
        }
    }
    Ok(Parsed {
        vertices,
        vertex_uvs: has_vertex_uvs.then_some(vertex_uvs),
        corner_uvs: (has_texcoords && corners_complete).then_some(corner_uvs),
        faces,
        origins,
    })
}

/// Parse a PLY file (ASCII, binary little or big endian, version 1.0).
///
/// The `vertex` element must have scalar `x`, `y` and `z` properties of any
/// type; its other properties are skipped. The `face` element must have a
/// list property `vertex_indices` (or `vertex_index`) with integer counts and
/// items; polygons are fan-triangulated and other face properties skipped.
/// Other elements (edges, materials, ...) are skipped. In binary files,
/// bytes after the last element are ignored; in ASCII files only blank lines
/// may follow it.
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
    let header = parse_header(bytes, source_name)?;
    if !header.elements.iter().any(|e| e.name == "vertex") {
        return Err(MeshError::Parse {
            source_name: source_name.to_string(),
            line: header.lines,
            message: "the header declares no vertex element".to_string(),
        });
    }
    let body_bytes = bytes.get(header.body_start..).unwrap_or(&[]);
    let (p, located): (Parsed, fn(usize) -> String) = match header.encoding {
        Encoding::Ascii => {
            let text = String::from_utf8_lossy(body_bytes);
            let mut body = AsciiBody {
                source_name,
                lines: text.lines().enumerate(),
                first_line: header.lines + 1,
                line: header.lines,
                tokens: "".split_whitespace(),
                context: String::new(),
            };
            let p = read_body(&mut body, &header.elements, source_name)?;
            body.finish()?;
            (p, |o| format!("line {o}"))
        }
        Encoding::Binary { big_endian } => {
            let mut body = BinaryBody {
                source_name,
                data: bytes,
                pos: header.body_start,
                big_endian,
                context: String::new(),
            };
            let p = read_body(&mut body, &header.elements, source_name)?;
            (p, |o| format!("face {o} of the PLY face element"))
        }
    };
    let uvs = match (&p.corner_uvs, &p.vertex_uvs) {
        (Some(c), _) => Some(c.clone()),
        (None, Some(v)) => p
            .faces
            .iter()
            .map(|f| {
                let at = |i: i64| usize::try_from(i).ok().and_then(|i| v.get(i).copied());
                Some([at(f[0])?, at(f[1])?, at(f[2])?])
            })
            .collect::<Option<FaceUvs>>(),
        (None, None) => None,
    };
    let origins = p.origins;
    let mesh = build_mesh(p.vertices, p.faces, source_name, |t| located(origins[t]))?;
    Ok((mesh, uvs))
}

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

#[cfg(test)]
pub(super) mod tests {
    use super::*;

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
        assert!(msg.contains("vertex 4 coordinate y is not finite"), "{msg}");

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
        let (line, msg) =
            parse_line_err(&ASCII_SAMPLE.replace("property float y", "property real y"));
        assert_eq!(line, 6);
        assert!(msg.contains("\"real\""), "{msg}");
        let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("ascii 1.0", "ascii 2.0"));
        assert_eq!(line, 2);
        assert!(msg.contains("version"), "{msg}");
        let (line, msg) = parse_line_err(&ASCII_SAMPLE.replace("format ascii", "format utf8"));
        assert_eq!(line, 2);
        assert!(msg.contains("utf8"), "{msg}");
        let (line, msg) =
            parse_line_err(&ASCII_SAMPLE.replace("property float z", "property float w"));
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
        let huge_ascii =
            ASCII_SAMPLE.replace("element face 2", "element face 18446744073709551615");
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
}
