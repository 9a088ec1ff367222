//! The PLY header, read by `ply-rs-bw`, with the line numbers and the
//! messages the crate does not give.
//!
//! The crate parses the header with a PEG grammar and reports a failing line
//! as "Couldn't parse line" with the grammar's expectations. We keep its
//! line number and, on that error path only, say what is wrong with the line
//! ([`describe_line`]: unknown keyword, format, type, a count that is not an
//! integer...). The crate's [`Header`] has no line numbers, so
//! [`HeaderLines`] records where the format line, each element and each
//! property are declared, for the checks made after the crate's parse
//! (version, list count types, the vertex and face properties).

use crate::geometry::mesh::MeshError;
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{Encoding, Header, PropertyType, ScalarType};

/// Where the header declares things (1-based lines).
#[derive(Debug, Default)]
pub(super) struct HeaderLines {
    pub format: usize,
    /// Per element: its line and its properties' lines.
    pub elements: Vec<(usize, Vec<usize>)>,
    /// The `end_header` line (the body starts on the next line).
    pub end: usize,
}

/// The header's line index: lines up to `end_header` (or the end of the
/// text), by their first word.
fn header_lines(bytes: &[u8]) -> HeaderLines {
    let mut out = HeaderLines::default();
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = i + 1;
        let first = raw
            .split(|b| b.is_ascii_whitespace())
            .find(|w| !w.is_empty())
            .unwrap_or(b"");
        match first {
            b"format" => out.format = line,
            b"element" => out.elements.push((line, Vec::new())),
            b"property" => {
                if let Some((_, props)) = out.elements.last_mut() {
                    props.push(line);
                }
            }
            b"end_header" => {
                out.end = line;
                break;
            }
            _ => {}
        }
        out.end = line;
    }
    out
}

/// A read header: the crate's, its line index and where the body starts.
pub(super) struct ReadHeader {
    pub header: Header,
    pub lines: HeaderLines,
    pub body_start: usize,
}

/// Read the header with `ply-rs-bw`, then check what the crate accepts but
/// the reader cannot use: a version other than 1.0, repeated element or
/// property names (the crate keeps the last), a list with a float count.
pub(super) fn read_header<E: ply_rs_bw::ply::PropertyAccess>(
    parser: &Parser<E>,
    bytes: &[u8],
    source_name: &str,
) -> Result<ReadHeader, MeshError> {
    let mut reader = Reader::new(bytes);
    let result = parser.read_header(&mut reader);
    let consumed = bytes.len() - reader.get_ref().len();
    let header = result.map_err(|e| header_error(&e, bytes, consumed, source_name))?;
    let lines = header_lines(bytes);
    let err = |line: usize, message: String| MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    };
    if (header.version.major, header.version.minor) != (1, 0) {
        return Err(err(
            lines.format,
            format!(
                "unsupported PLY version \"{}.{}\" (expected 1.0)",
                header.version.major, header.version.minor
            ),
        ));
    }
    if header.elements.len() != lines.elements.len() {
        return Err(err(
            lines.end,
            "two elements have the same name".to_string(),
        ));
    }
    for (el, (line, props)) in header.elements.values().zip(&lines.elements) {
        if el.properties.len() != props.len() {
            return Err(err(
                *line,
                format!("element {:?} has two properties of the same name", el.name),
            ));
        }
        for (p, &pline) in el.properties.values().zip(props) {
            if let PropertyType::List(ScalarType::Float | ScalarType::Double, _) = &p.data_type {
                return Err(err(
                    pline,
                    format!("list {:?} has a non-integer count type", p.name),
                ));
            }
        }
    }
    Ok(ReadHeader {
        header,
        lines,
        body_start: consumed,
    })
}

/// The crate's header error, with its line and what is wrong with it.
fn header_error(e: &ParseError, bytes: &[u8], consumed: usize, source_name: &str) -> MeshError {
    let newlines = bytes[..consumed].iter().filter(|&&b| b == b'\n').count();
    let line = e.line().unwrap_or(newlines.max(1));
    let text = bytes
        .split(|&b| b == b'\n')
        .nth(line.saturating_sub(1))
        .map(|l| String::from_utf8_lossy(l).into_owned());
    let crate_message = e.to_string();
    let crate_first = crate_message.lines().next().unwrap_or("").to_string();
    let message = if crate_first.contains("while reading magic number") {
        "not a PLY file (no complete first line)".to_string()
    } else if line == 1 && e.line().is_some() {
        "not a PLY file: the first line must be \"ply\"".to_string()
    } else if crate_first.contains("missing 'end_header'") {
        "file truncated in the header: no end_header line".to_string()
    } else if crate_first.contains("No format line") {
        return MeshError::Parse {
            source_name: source_name.to_string(),
            line: header_lines(bytes).end,
            message: "the header has no format line".to_string(),
        };
    } else if e.kind() == std::io::ErrorKind::InvalidData && e.line().is_none() {
        "header line is not text".to_string()
    } else {
        text.as_deref()
            .and_then(describe_line)
            .unwrap_or_else(|| format!("malformed header line ({crate_first})"))
    };
    MeshError::Parse {
        source_name: source_name.to_string(),
        line,
        message,
    }
}

/// The PLY scalar type names.
const TYPES: [&str; 16] = [
    "char", "int8", "uchar", "uint8", "short", "int16", "ushort", "uint16", "int", "int32", "uint",
    "uint32", "float", "float32", "double", "float64",
];

/// What is wrong with a header line the grammar refused (`None` if we
/// cannot tell better than the grammar).
fn describe_line(line: &str) -> Option<String> {
    let t: Vec<&str> = line.split_whitespace().collect();
    let ty =
        |name: &str| (!TYPES.contains(&name)).then(|| format!("unknown property type {name:?}"));
    match t.as_slice() {
        [] => Some("blank line in the header".to_string()),
        ["format", enc, version] => {
            if !["ascii", "binary_little_endian", "binary_big_endian"].contains(enc) {
                Some(format!("unknown PLY format {enc:?}"))
            } else {
                Some(format!(
                    "unsupported PLY version {version:?} (expected 1.0)"
                ))
            }
        }
        ["element", name, count] => Some(match count.parse::<u64>() {
            Err(_) => format!("element {name:?} count {count:?} is not a non-negative integer"),
            Ok(_) => format!("element name {name:?} is not an identifier"),
        }),
        ["property", "list", count, item, name] => ty(count)
            .or_else(|| ty(item))
            .or_else(|| Some(format!("property name {name:?} is not an identifier"))),
        ["property", t, name] => {
            ty(t).or_else(|| Some(format!("property name {name:?} is not an identifier")))
        }
        ["format" | "element" | "property", ..] => {
            Some(format!("malformed {} line {line:?}", t[0]))
        }
        [kw, ..] if !["comment", "obj_info", "ply", "end_header"].contains(kw) => {
            Some(format!("unknown header keyword {kw:?}"))
        }
        _ => None,
    }
}

/// The encoding as the reader uses it: `None` for ASCII, else big endian?
pub(super) fn big_endian(header: &Header) -> Option<bool> {
    match header.encoding {
        Encoding::Ascii => None,
        Encoding::BinaryBigEndian => Some(true),
        Encoding::BinaryLittleEndian => Some(false),
    }
}
